# YADE side of a dembc/YADE triaxial comparison (optional; dembc never imports YADE).
#
#   python benchmarks/yade_triax/export_specimen.py runs/yade_triax 3     # dembc consolidation
#   DIR=runs/yade_triax yade -n -x -j2 benchmarks/yade_triax/ytriax.py     # base E_c
#   DIR=runs/yade_triax EFAC=0.3333333333 yade -n -x -j2 benchmarks/yade_triax/ytriax.py
#
# The dembc-consolidated clump specimen (member spheres, clump masses, wall faces) in YADE:
# FrictMat + Cundall-Strack (the paper's law), the same dt, local damping and strain
# rate; lateral walls servo-held at sigma_c by dembc's servo law (every step), the top at
# constant speed to eps1 = 8 %.  Stresses are averaged over each history row, as in dembc.
# EFAC scales E_c (walls too) and re-equilibrates the same packing first (paired specimen).
# Walls are utils.wall planes (YADE K_n = E_c r at walls; dembc uses 4/3 E_c r: KW=4/3 matches it).
import json, math, os
from fractions import Fraction
import numpy as np
from yade import utils
DIR = os.environ.get('DIR', 'runs/yade_triax')
sp = json.load(open(os.path.join(DIR, 'specimen.json'))); d = np.load(os.path.join(DIR, 'specimen.npz'))
E, nu, mu = sp['E_c'] * float(os.environ.get('EFAC', '1')), sp['nu_c'], math.radians(sp['mu'])
grain = O.materials.append(FrictMat(young=E, poisson=nu, frictionAngle=mu, density=sp['density']))
# KW: the wall's K_n / (E_c r).  utils.wall gives 1; dembc's planes 4/3 (facet convention):
# with FrictPhys K_n = 2 E E_w r/(E + E_w), so E_w = KW E/(2 - KW)
KWF = float(Fraction(os.environ.get('KW', '1')))  # '1', '4/3', '1.2'
TAG = os.environ.get('EFAC', '1') + ('' if KWF == 1 else '_kw%.3f' % KWF)
wallm = O.materials.append(FrictMat(young=E * KWF / (2 - KWF), poisson=nu, frictionAngle=0.0, density=sp['density']))
x, rad, body, bm = d['x'], d['rad'], d['body'], d['bm']
order = np.argsort(body, kind='stable')
starts = np.searchsorted(body[order], np.arange(len(bm) + 1))
for b in range(len(bm)):
    idx = order[starts[b]:starts[b + 1]]
    cid = O.bodies.appendClumped([utils.sphere(tuple(x[i]), float(rad[i]), material=grain) for i in idx])[0]
    st = O.bodies[cid].state
    ratio = float(bm[b]) / st.mass
    st.mass = float(bm[b]); st.inertia = st.inertia * ratio
w = sp['walls']
ids = {}
for name, axis in (('left', 0), ('right', 0), ('front', 1), ('back', 1), ('bottom', 2), ('top', 2)):
    ids[name] = O.bodies.append(utils.wall(w[name], axis=axis, sense=0, material=wallm))
O.engines = [ForceResetter(), InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Wall_Aabb()], verletDist=0.1 * float(rad.min())),
             InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Wall_Sphere_ScGeom()], [Ip2_FrictMat_FrictMat_FrictPhys()],
                             [Law2_ScGeom_FrictPhys_CundallStrack()]),
             NewtonIntegrator(damping=sp['damping'], gravity=(0, 0, 0)),
             PyRunner(iterPeriod=1, command='servo()')]
O.dt = sp['dt']
AX = {'left': 0, 'right': 0, 'front': 1, 'back': 1, 'bottom': 2, 'top': 2}
def pos(n): return O.bodies[ids[n]].state.pos[AX[n]]
def dims(): return pos('right') - pos('left'), pos('back') - pos('front'), pos('top') - pos('bottom')
def kw(n):
    return sum(i.phys.kn for i in O.interactions.withBody(ids[n]) if i.isReal) or 1.0
# dembc's servo (kernels/step.py), every step: v = g (F - F*)/(K_w dt), clipped at vmax, with
# K_w the sum of the wall's contact stiffnesses (refreshed every 10 steps here, for speed).
# Consolidation g = 0.2; compression g = 0.6 and vmax = 3 v_top on the lateral walls.
SERVO = {'right': 0.2, 'back': 0.2, 'top': 0.2}; VMAX = [max(0.05 * sp['dims'][0] / (O.dt * 2e4), 0.05)]
VTOP = [0.0]; KW = {}; FSUM = [np.zeros(3), 0]
def servo():
    if O.iter % 10 == 1 or not KW:
        KW.update({n: kw(n) for n in ('right', 'back', 'top')})
    W, D, H = dims(); area = {'right': D * H, 'back': W * H, 'top': W * D}
    f = np.array([abs(O.forces.f(ids[n])[AX[n]]) for n in ('right', 'back', 'top')])
    FSUM[0] += f; FSUM[1] += 1
    for k, n in enumerate(('right', 'back', 'top')):
        v = [0, 0, 0]
        if n in SERVO:  # right, back, top: outward is +axis
            v[AX[n]] = max(-VMAX[0], min(VMAX[0], SERVO[n] * (f[k] - sp['sigma_c'] * area[n]) / (KW[n] * O.dt)))
        elif n == 'top':
            v[2] = -VTOP[0]
        O.bodies[ids[n]].state.vel = Vector3(*v)
def mean_stresses():
    """Wall stresses averaged over the steps since the last call (as dembc's history rows)."""
    W, D, H = dims()
    f = FSUM[0] / max(FSUM[1], 1); FSUM[0] = np.zeros(3); FSUM[1] = 0
    return f[0] / (D * H), f[1] / (W * H), f[2] / (W * D)
def stresses():
    W, D, H = dims()
    return (abs(O.forces.f(ids['right'])[0]) / (D * H), abs(O.forces.f(ids['back'])[1]) / (W * H),
            abs(O.forces.f(ids['top'])[2]) / (W * D))
O.run(20000, True)
W0, D0, H0 = dims(); V0 = W0 * D0 * H0
i0 = next(i for i in O.interactions.withBody(ids['bottom']) if i.isReal)
print('wall K_n/(E_c r) = %.4f' % (i0.phys.kn / (E * O.bodies[i0.id2 if i0.id1 == ids['bottom'] else i0.id1].shape.radius)))
print('equilibrated: stresses kPa', [round(s / 1e3, 1) for s in stresses()], 'e', V0 / sp['grain_volume'] - 1)
del SERVO['top']; VTOP[0] = sp['strain_rate'] * H0; SERVO.update(right=0.6, back=0.6); VMAX[0] = 3 * VTOP[0]
mean_stresses()
rows = []
dsteps = int(round(1e-3 * H0 / (VTOP[0] * O.dt)))
import time; t0 = time.time()
while True:
    W, D, H = dims(); e1 = (H0 - H) / H0
    sx, sy, sz = mean_stresses() if rows else stresses(); s3 = 0.5 * (sx + sy)
    rows.append((e1, (W * D * H - V0) / V0, sz, s3))
    if e1 >= 0.08: break
    O.run(dsteps, True)
a = np.array(rows)
np.savetxt(os.path.join(DIR, 'yade_history_E' + TAG + '.csv'), a, delimiter=',', header='eps1,eps_v,sigma1,sigma3', comments='')
phi = np.degrees(np.arcsin((a[:, 2] - a[:, 3]) / (a[:, 2] + a[:, 3])))
k = np.convolve(phi, np.ones(5) / 5, mode='same')
i = int(np.argmax(phi)); j = int(np.argmax(k[2:-2])) + 2
print('YADE: phi_max %.2f at eps1 %.2f %% (5-row mean: %.2f at %.2f %%), %d rows, %.0f s; sigma3 %.1f-%.1f kPa' % (phi[i], 100 * a[i, 0], k[j], 100 * a[j, 0], len(a), time.time() - t0, a[1:, 3].min() / 1e3, a[1:, 3].max() / 1e3))
