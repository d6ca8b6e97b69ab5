# YADE side of a dembc/YADE triaxial comparison (optional; dembc never imports YADE).
#
#   python benchmarks/yade_triax/export_specimen.py runs/yade_triax 3     # dembc consolidation
#   DIR=runs/yade_triax yade -n -x -j2 benchmarks/yade_triax/ytriax.py     # base E_c
#   DIR=runs/yade_triax EFAC=0.3333333333 yade -n -x -j2 benchmarks/yade_triax/ytriax.py
#
# The dembc-consolidated clump specimen (member spheres, clump masses, wall faces) in YADE:
# FrictMat + Cundall-Strack (the paper's law), the same dt, local damping and strain
# rate; lateral walls servo-held at sigma_c, the top at constant speed to eps1 = 8 %.
# EFAC scales E_c (walls too) and re-equilibrates the same packing first (paired specimen).
# Walls are utils.wall planes (YADE K_n = E_c r at walls; dembc uses 4/3 E_c r).
import json, math, os
import numpy as np
from yade import utils
DIR = os.environ.get('DIR', 'runs/yade_triax')
sp = json.load(open(os.path.join(DIR, 'specimen.json'))); d = np.load(os.path.join(DIR, 'specimen.npz'))
E, nu, mu = sp['E_c'] * float(os.environ.get('EFAC', '1')), sp['nu_c'], math.radians(sp['mu'])
grain = O.materials.append(FrictMat(young=E, poisson=nu, frictionAngle=mu, density=sp['density']))
wallm = O.materials.append(FrictMat(young=E, poisson=nu, frictionAngle=0.0, density=sp['density']))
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
             PyRunner(iterPeriod=10, command='servo()')]
O.dt = sp['dt']
AX = {'left': 0, 'right': 0, 'front': 1, 'back': 1, 'bottom': 2, 'top': 2}
def pos(n): return O.bodies[ids[n]].state.pos[AX[n]]
def dims(): return pos('right') - pos('left'), pos('back') - pos('front'), pos('top') - pos('bottom')
def kw(n):
    return sum(i.phys.kn for i in O.interactions.withBody(ids[n]) if i.isReal) or 1.0
SERVO = ['right', 'back', 'top']; VTOP = [0.0]
def servo():
    W, D, H = dims(); area = {'right': D * H, 'back': W * H, 'top': W * D}
    for n in ('right', 'back', 'top'):
        v = [0, 0, 0]
        if n in SERVO:
            F = abs(O.forces.f(ids[n])[AX[n]]); Ft = sp['sigma_c'] * area[n]
            # right, back, top: outward is +axis (the servo runs every 10 steps)
            v[AX[n]] = 0.3 * (F - Ft) / (kw(n) * 10 * O.dt)
            vmax = 0.05 * sp['dims'][0] / (O.dt * 2e4)
            v[AX[n]] = max(-vmax, min(vmax, v[AX[n]]))
        elif n == 'top':
            v[2] = -VTOP[0]
        O.bodies[ids[n]].state.vel = Vector3(*v)
def stresses():
    W, D, H = dims()
    return (abs(O.forces.f(ids['right'])[0]) / (D * H), abs(O.forces.f(ids['back'])[1]) / (W * H),
            abs(O.forces.f(ids['top'])[2]) / (W * D))
O.run(20000, True)
W0, D0, H0 = dims(); V0 = W0 * D0 * H0
print('equilibrated: stresses kPa', [round(s / 1e3, 1) for s in stresses()], 'e', V0 / sp['grain_volume'] - 1)
SERVO.remove('top'); VTOP[0] = sp['strain_rate'] * H0
rows = []
dsteps = int(round(1e-3 * H0 / (VTOP[0] * O.dt)))
import time; t0 = time.time()
while True:
    W, D, H = dims(); e1 = (H0 - H) / H0
    sx, sy, sz = stresses(); s3 = 0.5 * (sx + sy)
    rows.append((e1, (W * D * H - V0) / V0, sz, s3))
    if e1 >= 0.08: break
    O.run(dsteps, True)
a = np.array(rows)
np.savetxt(os.path.join(DIR, 'yade_history_E' + os.environ.get('EFAC', '1') + '.csv'), a, delimiter=',', header='eps1,eps_v,sigma1,sigma3', comments='')
phi = np.degrees(np.arcsin((a[:, 2] - a[:, 3]) / (a[:, 2] + a[:, 3])))
k = np.convolve(phi, np.ones(5) / 5, mode='same')
i = int(np.argmax(phi)); j = int(np.argmax(k[2:-2])) + 2
print('YADE: phi_max %.2f at eps1 %.2f %% (5-row mean: %.2f at %.2f %%), %d rows, %.0f s' % (phi[i], 100 * a[i, 0], k[j], 100 * a[j, 0], len(a), time.time() - t0))
