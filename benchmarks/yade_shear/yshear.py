# YADE side of the dembc/YADE direct interface shear comparison (issue 17, item 6; optional:
# dembc never imports YADE).  The dembc box-mode specimen exported by export_specimen.py is
# rebuilt in YADE 2023.02a and sheared like dembc's ShearRun (src/dem/scenarios/shear_run.py):
#
#   python benchmarks/yade_shear/export_specimen.py RUN            # -> RUN/yade/yade_input.*
#   DIR=RUN/yade [UMAX=2e-4] yade -n -x -j1 benchmarks/yade_shear/yshear.py
#   python benchmarks/yade_shear/compare.py RUN RUN/yade
#
# Environment: DIR (the export folder, required), OUT (results; default DIR), UMAX [m]
# (stop earlier than the run's u_max; the rows are dembc's first rows), HISTORY (1: start with dembc's contact shear forces
# and rolling moments, 0: fresh contacts), KW_EVERY (steps between refreshes of the top
# wall's contact stiffness K_w, 1), ROT_EVERY (steps between rotation increments, 500),
# TIMING (1: seconds per engine in yade_run.json, to split C++ from Python), CKPT_EVERY_S
# (seconds of wall time between checkpoints, 600; 0: none), SNAP_DU [m] (u_x between light
# snapshots yade_snap_KKK.npz of the grains' centres, displacements and rotations, for A(u_x);
# default the run's snapshot_du, 0: none; a resumed run keeps the spacing it started with).  A run stopped for any reason
# resumes from its last checkpoint when started again with the same DIR and OUT
# (yade_checkpoint.json names the saved simulation, written last and atomically).
#
# Contact law (dembc src/dem/kernels/pairs.py, walls.py = paper eqs 1-4):
#   CohFrictMat + Ip2_CohFrictMat_CohFrictMat_CohFrictPhys + Law2_ScGeom6D_CohFrictPhys_
#   CohesionMoment(useIncrementalForm=True, always_use_moment_law=True), isCohesive=False:
#   K_n = 2 E1R1 E2R2/(E1R1 + E2R2), K_s likewise with E nu (poisson = nu_c = K_s/K_n),
#   tan(min(phi1, phi2)) Coulomb cap, K_r = alphaKr K_s R1 R2 (alphaKr = beta, harmonic mean
#   of the two materials), |M| <= min(etaRoll1 R1, etaRoll2 R2) |F_n|, no twisting moment
#   (alphaKtw = 0) -- dembc's rolling_update exactly (YADE's incremental moment law).
#   Sphere-sphere: Ig2_Sphere_Sphere_ScGeom6D (objective velocity, avoidGranularRatcheting),
#   as dembc.  Leapfrog with Cundall damping per component, gravity damped with the rest
#   (dampGravity), density scaling as mass and inertia x s with gravity / s.
# Clumps (model "clumps"): the members are spheres 0..N-1 as above, each grain a YADE Clump of
#   its members (O.bodies.clump, ids N..N+G-1; members of one clump never interact).  YADE
#   places the clump's centre and principal frame from its members (grid integration of
#   the overlapping union, CLUMP_DISCRETIZATION cells per smallest radius, where dembc uses
#   2^20 Sobol points); its mass, principal inertia, velocity and spin are then set to
#   dembc's (the inertia tensor rotated into YADE's frame; yade_run.json records how far
#   YADE's centre and frame lie from dembc's).  NewtonIntegrator rotates clumps with its
#   exact aspherical scheme from the angular momentum (set from dembc's spin), as dembc's
#   integrate_bodies; no contact moments (the paper's
#   clumps), so the rolling law is off in the grain material.
# Walls: every wall is a thin Box (Ig2_Box_Sphere_ScGeom6D; half-thickness TH, far below any
#   overlap; the box lies behind the dembc surface), wider than the periodic width in y
#   (InsertionSortCollider.allowBiggerThanPeriod: no image shift in y, the walls are
#   invariant along y).  YADE's Box gives R1 = R2 = r where dembc's walls (YADE's facet
#   convention) use R_w = f_w r (f_w = 2): the box material has young = f_w E_w (so K_n =
#   2 f_w E_w E r/(f_w E_w + E) = dembc's, 4/3 E r), etaRoll = f_w eta_w (the cap is dembc's)
#   and alphaKr solving the harmonic mean for dembc's K_r = beta K_s f_w r^2 (for equal beta
#   that needs alphaKr -> infinity: ALPHA_BIG beta gives K_r to a relative 1/ALPHA_BIG).
#   Bottom: one box per straight segment of the saw-tooth polyline (collinear segments
#   merged, so flat faces have no internal edges); top: a box under z_top spanning the
#   bottom wall's length; lateral walls: boxes behind x_L and x_R with dembc's lower edge.
# Loading: lateral walls at (v, 0, 0) (lateral_walls = "follow": their z velocity is the top's
#   mean z velocity of the last history interval, as dembc); the top at v in x and on dembc's
#   servo in z every step (kernels/step.py servo_and_move): v_z = clip(g (F_z - F*)/(K_w dt),
#   +-vmax), K_w = sum of K_n of the top's contacts (-vmax without contacts); the bottom fixed.
#   History rows exactly at dembc's steps (chunk_steps: history_du, no sliver row), wall
#   forces averaged over each row's steps; residual samples at dembc's u_x points.
# Known differences (README.md):
#   * convex ridges: a sphere on a tooth tip touches the two flank boxes' edges and gets two
#     contacts where dembc (one local minimum of the distance) has one; a sphere in front of
#     a flank within ~sqrt(2 r U) of the tip also gets the neighbour's edge contact (YADE
#     facets do the same; shared/design/dem.md section 1.5).  Boxes rather than facets: a
#     facet mesh has internal edges (a rectangle's diagonal) whose edge contacts double the
#     force on a flat face as well; a box face has none;
#   * dembc re-projects the rotated shear force onto the tangent plane (O(dt^2)) and spins it
#     about the previous normal, YADE about the current one;
#   * rotations theta_y = integral of w_y dt are accumulated from orientation increments every
#     ROT_EVERY steps (dembc: every step), exact for rotations about a fixed axis;
#   * the servo's K_w is refreshed every KW_EVERY steps.
import json, math, os, sys, time

import numpy as np

DIR = os.environ.get('DIR')
if not DIR or not os.path.isfile(os.path.join(DIR, 'yade_input.json')):
    sys.stderr.write('yshear: set DIR to a folder written by export_specimen.py (yade_input.json, .npz)\n')
    sys.exit(2)
OUT = os.environ.get('OUT', DIR)
sp = json.load(open(os.path.join(DIR, 'yade_input.json')))
d = np.load(os.path.join(DIR, 'yade_input.npz'))
SH = sp['shear']
UMAX = float(os.environ.get('UMAX', SH['u_max']))
HISTORY = os.environ.get('HISTORY', '1') == '1'
KW_EVERY = max(1, int(os.environ.get('KW_EVERY', '1')))
ROT_EVERY = max(1, int(os.environ.get('ROT_EVERY', '500')))
TIMING = os.environ.get('TIMING', '0') == '1'
CKPT_EVERY_S = float(os.environ.get('CKPT_EVERY_S', '600'))
SNAP_DU = float(os.environ.get('SNAP_DU', SH.get('snapshot_du', 0.0)))
#: the collider's Verlet distance, negative: a fraction of the smallest radius (YADE's
#: convention).  Every pair within it is an interaction the loop visits each step: on the
#: quick box's clumps (R_n 0.5) -0.5 gave 117 592 interactions for 14 810 contacts and 22
#: steps/s, -0.15 66 236 and 24 steps/s, -0.05 55 697 and 25 steps/s (957 steps, one core)
VERLET = float(os.environ.get('VERLET', '-0.15' if sp['model'] == 'clumps' else '-0.5'))
#: the checkpoint's index file in OUT (it names the saved scene and arrays)
CKPT_META = 'yade_checkpoint.json'
if not 0 < UMAX <= SH['u_max'] + 1e-12:
    sys.stderr.write('yshear: UMAX = %g m must be in (0, u_max = %g]\n' % (UMAX, SH['u_max']))
    sys.exit(2)
os.makedirs(OUT, exist_ok=True)

#: box half-thickness as a fraction of r_min (overlaps stay below ~0.1 r; see the header)
TH_FRAC = 1e-3
#: alphaKr of a wall box when dembc's K_r needs an infinite one (relative K_r error 1/ALPHA_BIG)
ALPHA_BIG = 1e6
#: walls span the periodic width plus this many widths on each side (grains drift in y)
Y_MARGIN_WIDTHS = 20
#: the periodic cell is this many times the domain in x and z (no spurious images)
CELL_FACTOR = 3
#: time step [s] of the step that only creates the contacts
DRY_DT = 1e-30
#: round-off of u_x [m] (dembc U_TOL)
U_TOL = 1e-12
#: collinear saw-tooth segments: |cross| / length^2 below this are merged
COLLINEAR_TOL = 1e-9
#: grid cells per smallest member radius of YADE's clump mass integration (Clump::updateProperties)
CLUMP_DISCRETIZATION = 8

D, L, d50, h_g = sp['width'], sp['length'], sp['d50'], sp['h_g']
s_mass = sp['mass_scale']
rad = d['rad']
N = len(rad)                       # member spheres (= grains for spheres)
CLUMPS = sp['model'] == 'clumps'
BODY = np.asarray(d['body'], int)  # member -> grain
NG = int(sp['n_grains'])
#: YADE ids of the grains: the clumps N..N+NG-1, or the spheres themselves
GRAINS = list(range(N, N + NG)) if CLUMPS else list(range(N))
TH = TH_FRAC * float(rad.min())
W = sp['walls']
# ---- frame: all coordinates shifted so the domain lies inside the periodic cell
x_lo = min(W['bottom']['x_lo'], W['left']['x'])
x_hi = max(W['bottom']['x_hi'], W['right']['x'] + UMAX)
z_hi = max(W['left']['z_hi'], W['right']['z_hi'], W['top']['z']) + float(rad.max())
Ex, Ez = x_hi - x_lo, z_hi + 2 * float(rad.max())
SHIFT = Vector3(Ex - x_lo, 0.0, Ez)
O.periodic = True
O.cell.setBox(CELL_FACTOR * Ex, D, CELL_FACTOR * Ez)
O.dt = sp['dt']


def glob(v):
    """YADE position -> dembc coordinates."""
    return np.array([v[0] - SHIFT[0], v[1], v[2] - SHIFT[2]])


RESUME = CKPT_EVERY_S > 0 and os.path.isfile(os.path.join(OUT, CKPT_META))
if RESUME:   # the simulation and the Python-side state of the last checkpoint
    CK = json.load(open(os.path.join(OUT, CKPT_META)))
    CKA = np.load(os.path.join(OUT, CK['arrays']))
    O.load(os.path.join(OUT, CK['scene']))
    BOTTOM, TOP, LEFT, RIGHT = CK['bottom'], CK['top'], CK['left'], CK['right']
    n_real, matched = CK['contacts_start'], CK['histories_matched']
    servo_runner, rot_runner = O.engines[3], O.engines[5]
    WALL_OF = {i: 'bottom' for i in BOTTOM}
    WALL_OF.update({TOP: 'top', LEFT: 'left', RIGHT: 'right'})
    WALL_ID = {k: W[k]['id'] for k in W}
    assert isinstance(servo_runner, PyRunner) and isinstance(rot_runner, PyRunner)
    CLUMP_FIT = CK.get('clump_fit', {})
    SNAP_DU = CK.get('snap_du', SNAP_DU)   # the spacing the run started with
    print('resumed from %s at u_x = %.4f mm (step %d)' % (CK['scene'], 1e3 * CK['u_x'], CK['iter']))
else:
    # ---- materials
    def wall_material(m, f, g):
        """Box material reproducing dembc's wall (reference radius f r) against grain material g."""
        bh = 2 * m['beta'] * g['beta'] / (m['beta'] + g['beta']) if m['beta'] > 0 and g['beta'] > 0 else 0.0
        target = f * bh   # the harmonic mean of alphaKr that YADE's box (R = r) needs
        if target <= 0:
            a = 0.0
        elif target < 2 * g['beta'] * (1 - 1e-12):
            a = target * g['beta'] / (2 * g['beta'] - target)
        else:
            a = ALPHA_BIG * g['beta']
        eta = f * m['eta'] if m['eta'] >= 0 else -1.0
        return O.materials.append(CohFrictMat(
            young=f * m['E'], poisson=m['nu'], frictionAngle=math.radians(m['friction_deg']),
            density=m['density'], alphaKr=a, alphaKtw=0.0, etaRoll=eta, etaTwist=-1.0,
            momentRotationLaw=m['rolling'], isCohesive=False, fragile=True))


    G = sp['grain_material']
    grain = O.materials.append(CohFrictMat(
        young=G['E'], poisson=G['nu'], frictionAngle=math.radians(G['friction_deg']),
        density=G['density'], alphaKr=G['beta'], alphaKtw=0.0, etaRoll=G['eta'], etaTwist=-1.0,
        momentRotationLaw=G['rolling'], isCohesive=False, fragile=True))
    wmat = {k: wall_material(W[k]['material'], W[k]['radius_factor'], G) for k in W}

    # ---- grains (ids 0..N-1 = dembc member = grain index)
    x, bv, bw, bm, bI = d['x'], d['bv'], d['bw'], d['bm'], d['bI']
    for k in range(N):
        b = utils.sphere(tuple(Vector3(*x[k]) + SHIFT), float(rad[k]), material=grain)
        if not CLUMPS:   # a clump member's mass only places YADE's clump; set below
            b.state.mass = float(bm[k]) * s_mass
            b.state.inertia = Vector3(*bI[k]) * s_mass
            b.state.vel = Vector3(*bv[k])
            b.state.angVel = Vector3(*bw[k])
        O.bodies.append(b)

    CLUMP_FIT = {}
    if CLUMPS:
        def rotmat(q):
            """R of a unit quaternion (w, x, y, z), body frame to world."""
            w, a, b_, c = q
            return np.array([[1 - 2 * (b_ * b_ + c * c), 2 * (a * b_ - w * c), 2 * (a * c + w * b_)],
                             [2 * (a * b_ + w * c), 1 - 2 * (a * a + c * c), 2 * (b_ * c - w * a)],
                             [2 * (a * c - w * b_), 2 * (b_ * c + w * a), 1 - 2 * (a * a + b_ * b_)]])

        members = [[] for _ in range(NG)]
        for k in range(N):
            members[BODY[k]].append(k)
        com_off, offdiag = [], []
        for g in range(NG):
            cid = O.bodies.clump(members[g], CLUMP_DISCRETIZATION)
            assert cid == GRAINS[g], 'clump ids follow the members'
            st = O.bodies[cid].state
            o = st.ori                               # minieigen: (x, y, z, w) coefficients
            Ry = rotmat((o[3], o[0], o[1], o[2]))
            Iw = rotmat(d['bq'][g]) @ np.diag(d['bI'][g]) @ rotmat(d['bq'][g]).T
            Iy = Ry.T @ Iw @ Ry                      # dembc's inertia in YADE's clump frame
            offdiag.append(float(np.abs(Iy - np.diag(np.diag(Iy))).max() / np.diag(Iy).max()))
            com_off.append(float(np.linalg.norm(glob(st.pos) - d['bx'][g]) / rad[members[g]].max()))
            st.mass = float(bm[g]) * s_mass
            st.inertia = Vector3(*np.diag(Iy)) * s_mass
            st.vel = Vector3(*bv[g])
            st.angVel = Vector3(*bw[g])
            # NewtonIntegrator rotates an aspherical clump from its angular momentum, not
            # from angVel: without this the grains start the shear without their spin
            st.angMom = Vector3(*(Ry @ (np.diag(Iy) * s_mass * (Ry.T @ bw[g]))))
            for k in members[g]:                     # rigid-body velocity of the members
                r = Vector3(*x[k]) + SHIFT - st.pos
                O.bodies[k].state.vel = st.vel + st.angVel.cross(r)
                O.bodies[k].state.angVel = st.angVel
        CLUMP_FIT = {'centre_offset_max_rmax': max(com_off), 'centre_offset_median_rmax': float(np.median(com_off)),
                     'inertia_offdiag_max': max(offdiag), 'discretization': CLUMP_DISCRETIZATION}
        print('clumps: %d grains; YADE centre vs dembc: max %.3g, median %.3g member radii; '
              'inertia off-diagonal in YADE frame max %.3g' % (NG, max(com_off), float(np.median(com_off)), max(offdiag)))

    # ---- walls
    YW = (2 * Y_MARGIN_WIDTHS + 1) * D


    def add_box(centre, ext, angle, mat):
        return O.bodies.append(utils.box(center=tuple(Vector3(*centre) + SHIFT), extents=ext,
                                         orientation=Quaternion(Vector3(0, 1, 0), angle),
                                         fixed=True, material=mat, wire=True))


    def segments(px, pz):
        """The polyline with collinear neighbours merged: [(xa, za, xb, zb)]."""
        pts = [(px[0], pz[0])]
        for k in range(1, len(px) - 1):
            (ax, az), (bx_, bz_), (cx, cz) = pts[-1], (px[k], pz[k]), (px[k + 1], pz[k + 1])
            cr = (bx_ - ax) * (cz - az) - (bz_ - az) * (cx - ax)
            if abs(cr) > COLLINEAR_TOL * ((cx - ax) ** 2 + (cz - az) ** 2):
                pts.append((bx_, bz_))
        pts.append((px[-1], pz[-1]))
        return [(pts[k][0], pts[k][1], pts[k + 1][0], pts[k + 1][1]) for k in range(len(pts) - 1)]


    BOTTOM = []
    for xa, za, xb, zb in segments(d['bottom_x'], d['bottom_z']):
        ln = math.hypot(xb - xa, zb - za)
        nx, nz = -(zb - za) / ln, (xb - xa) / ln          # outward (upward) normal
        ang = -math.atan2(zb - za, xb - xa)               # box x -> the segment, box z -> the normal
        q = Quaternion(Vector3(0, 1, 0), ang)
        assert (q * Vector3(0, 0, 1) - Vector3(nx, 0, nz)).norm() < 1e-12
        BOTTOM.append(add_box((0.5 * (xa + xb) - TH * nx, 0.5 * D, 0.5 * (za + zb) - TH * nz),
                              (0.5 * ln, 0.5 * YW, TH), ang, wmat['bottom']))
    xt0, xt1 = W['bottom']['x_lo'], W['bottom']['x_hi']
    TOP = add_box((0.5 * (xt0 + xt1), 0.5 * D, W['top']['z'] + TH), (0.5 * (xt1 - xt0), 0.5 * YW, TH), 0.0,
                  wmat['top'])
    LAT = {}
    for k, side in (('left', -1), ('right', 1)):
        w = W[k]
        LAT[k] = add_box((w['x'] + side * TH, 0.5 * D, 0.5 * (w['z_lo'] + w['z_hi'])),
                         (TH, 0.5 * YW, 0.5 * (w['z_hi'] - w['z_lo'])), 0.0, wmat[k])
    LEFT, RIGHT = LAT['left'], LAT['right']
    WALL_OF = {i: 'bottom' for i in BOTTOM}
    WALL_OF.update({TOP: 'top', LEFT: 'left', RIGHT: 'right'})
    WALL_ID = {k: W[k]['id'] for k in W}

    collider = InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Box_Aabb()], verletDist=VERLET,
                                     allowBiggerThanPeriod=True)
    iloop = InteractionLoop([Ig2_Sphere_Sphere_ScGeom6D(updateRotations=False), Ig2_Box_Sphere_ScGeom6D()],
                            [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys()],
                            [Law2_ScGeom6D_CohFrictPhys_CohesionMoment(useIncrementalForm=True,
                                                                       always_use_moment_law=True)])
    servo_runner = PyRunner(iterPeriod=1, command='servo()', dead=True)
    g = sp['gravity']
    newton = NewtonIntegrator(damping=sp['damping'], gravity=Vector3(*g) / s_mass)
    rot_runner = PyRunner(iterPeriod=ROT_EVERY, command='accumulate_rotation()', dead=True)
    O.engines = [ForceResetter(), collider, iloop, servo_runner, newton, rot_runner]

    # ---- step 0: the contacts (at dt = DRY_DT nothing moves), then dembc's contact histories.
    # NewtonIntegrator must run in it: YADE's ForceResetter leaves the forces of steps without a
    # NewtonIntegrator run in the container (they were summed into the next step's, measured)
    O.dt = DRY_DT
    O.step()
    O.dt = sp['dt']
    n_real = {'pairs': 0, 'bottom': 0, 'top': 0, 'left': 0, 'right': 0}
    matched = {'pairs': 0, 'walls': 0}
    pair_hist = {}
    if HISTORY:
        for i, j, fs, mr in zip(d['p_i'], d['p_j'], d['p_fs'], d['p_mr']):
            pair_hist[(int(i), int(j))] = (fs, mr)
    wall_hist = {}
    for k in range(len(d['w_member'])):
        wall_hist.setdefault(int(d['w_member'][k]), []).append(k)
    used = set()
    inv_wall = {v: k for k, v in WALL_ID.items()}
    for I in O.interactions:
        if not I.isReal:
            continue
        a, b = I.id1, I.id2
        if a < N and b < N:
            n_real['pairs'] += 1
            fs = mr = None
            if (a, b) in pair_hist:
                fs, mr = pair_hist[(a, b)]
            elif (b, a) in pair_hist:
                fs, mr = pair_hist[(b, a)]
                fs, mr = -fs, -mr
            if fs is not None:
                matched['pairs'] += 1
            I.phys.shearForce = Vector3(*fs) if fs is not None else Vector3.Zero
            I.phys.moment_bending = Vector3(*mr) if mr is not None else Vector3.Zero
            continue
        wall, sph = (a, b) if a >= N else (b, a)
        assert I.id2 == sph, 'box-sphere interactions have the box as id1'
        name = WALL_OF[wall]
        n_real[name] += 1
        best, bd = None, 0.2 * float(rad[sph])   # the nearest dembc contact of this sphere and wall
        cp = glob(I.geom.contactPoint)
        for k in wall_hist.get(sph, []) if HISTORY else []:
            if k in used or inv_wall[int(d['w_wall'][k])] != name:
                continue
            dist = np.linalg.norm(cp - d['w_point'][k] - [0, D * round((cp[1] - d['w_point'][k][1]) / D), 0])
            if dist < bd:
                best, bd = k, dist
        if best is not None:
            used.add(best)
            matched['walls'] += 1
        I.phys.shearForce = Vector3(*d['w_fs'][best]) if best is not None else Vector3.Zero
        I.phys.moment_bending = Vector3(*d['w_mr'][best]) if best is not None else Vector3.Zero
    print('contacts at the start: YADE %s, dembc %s pairs %s walls; histories matched %s'
          % (n_real, sp['contacts']['pairs'], sp['contacts']['walls'], matched))

# ---- shearing
V = SH['velocity']
VMAX, GAIN, TARGET = SH['servo_vmax'], SH['servo_gain'], SH['target_force']
z_top0 = SH['z_top0']
if RESUME:
    top0 = Vector3(*CK['top0'])
    lat0 = {LEFT: Vector3(*CK['lat0'][0]), RIGHT: Vector3(*CK['lat0'][1])}
    X0 = CKA['X0']
    KW = [CK['kw']]
    first_step = CK['first_step']
else:
    O.bodies[TOP].state.vel = Vector3(V, 0, 0)
    for w in (LEFT, RIGHT):
        O.bodies[w].state.vel = Vector3(V, 0, 0)
    top0 = Vector3(O.bodies[TOP].state.pos)
    lat0 = {w: Vector3(O.bodies[w].state.pos) for w in (LEFT, RIGHT)}
    X0 = np.array([glob(O.bodies[k].state.pos) for k in GRAINS])
    KW = [0.0]
    first_step = {}
# checkpoints are taken right after a history row, where these sums are empty
ACC = {'sum': [Vector3.Zero] * 4, 'n': 0}   # top, left, right, bottom (Vector3: numpy is slow here)


def z_top():
    return O.bodies[TOP].state.pos[2] - TH - SHIFT[2]


def u_x():
    return O.bodies[TOP].state.pos[0] - top0[0]


TOP_STATE = O.bodies[TOP].state
DT = sp['dt']


def servo():
    """dembc's servo_and_move for the top (every step, after the contact forces)."""
    f = O.forces.f
    ft, fl, fr = f(TOP), f(LEFT), f(RIGHT)
    fb = Vector3.Zero
    for i in BOTTOM:
        fb += f(i)
    a = ACC['sum']
    ACC['sum'] = [a[0] + ft, a[1] + fl, a[2] + fr, a[3] + fb]
    ACC['n'] += 1
    if not first_step:
        first_step.update({'top': list(ft), 'left': list(fl), 'right': list(fr), 'bottom': list(fb)})
    if O.iter % KW_EVERY == 0 or KW[0] == 0.0:
        KW[0] = sum(i.phys.kn for i in O.interactions.withBody(TOP))
    vz = GAIN * (ft[2] - TARGET) / (KW[0] * DT) if KW[0] > 0 else -VMAX
    TOP_STATE.vel = Vector3(V, 0, min(max(vz, -VMAX), VMAX))


# rotation theta_y = integral of w_y dt, from orientation increments (world frame)
STATES = [O.bodies[k].state for k in GRAINS]
THETA = CKA['theta'].copy() if RESUME else np.zeros((NG, 3))


def orientations():
    """(N, 4) quaternions as (x, y, z, w), minieigen's coefficient order."""
    return np.array([tuple(st.ori) for st in STATES])


ORI = [CKA['ori'].copy() if RESUME else orientations()]


def accumulate_rotation():
    """theta += the rotation vector of q_now q_prev^-1 (world frame, angle in [0, pi])."""
    q, p = orientations(), ORI[0]
    v1, w1, v2, w2 = q[:, :3], q[:, 3], -p[:, :3], p[:, 3]
    w = w1 * w2 - np.einsum('ij,ij->i', v1, v2)
    v = w1[:, None] * v2 + w2[:, None] * v1 + np.cross(v1, v2)
    s = np.linalg.norm(v, axis=1)
    ang = 2 * np.arctan2(s, np.abs(w))
    scale = np.where(s > 0, ang * np.where(w < 0, -1.0, 1.0) / np.where(s > 0, s, 1.0), 0.0)
    THETA[:] += scale[:, None] * v
    ORI[0] = q


def chunk_steps(remaining, hist_steps):
    """dembc shear_run.chunk_steps: no sliver row at the end."""
    return max(int(remaining), 1) if remaining < 1.5 * hist_steps else int(hist_steps)


def contacts_now():
    """Real interactions: pairs (i, j, force on j, point, normal, moment on j, overlap) and
    wall contacts (member, dembc wall id, force on the sphere, point, normal, moment, overlap)."""
    P, Wc = [], []
    for I in O.interactions:
        if not I.isReal:
            continue
        F = I.phys.normalForce + I.phys.shearForce
        M = I.phys.moment_bending + I.phys.moment_twist
        row = (list(F), list(glob(I.geom.contactPoint)), list(I.geom.normal), list(M),
               I.geom.penetrationDepth)
        if I.id1 < N and I.id2 < N:
            P.append((I.id1, I.id2) + row)
        else:
            Wc.append((I.id2, WALL_ID[WALL_OF[I.id1]]) + row)
    return P, Wc


def grain_arrays():
    X = np.array([glob(O.bodies[k].state.pos) for k in GRAINS])
    return X, X - X0


def member_positions():
    return np.array([glob(O.bodies[k].state.pos) for k in range(N)])


def row():
    F = np.array([tuple(v) for v in ACC['sum']]) / max(ACC['n'], 1)
    ACC['sum'] = [Vector3.Zero] * 4
    ACC['n'] = 0
    ft, fl, fr, fb = F
    Nt = ft[2]
    T = -(ft[0] + fl[0] + fr[0])
    P, Wc = contacts_now()
    nc = np.zeros(NG)                # contacts per grain (a clump's members' summed)
    for p in P:
        nc[BODY[p[0]]] += 1
        nc[BODY[p[1]]] += 1
    for w in Wc:
        nc[BODY[w[0]]] += 1
    X = np.array([O.bodies[k].state.pos[0] - SHIFT[0] for k in GRAINS])
    xl = O.bodies[LEFT].state.pos[0] + TH - SHIFT[0]    # the boxes lie behind the walls' faces
    xr = O.bodies[RIGHT].state.pos[0] - TH - SHIFT[0]
    zt = z_top()
    return {'step': O.iter - STEP0, 'time': O.time - TIME0, 'u_x': u_x(),
            'phi_w_deg': math.degrees(math.atan2(T, Nt)) if Nt > 0 else float('nan'),
            'phi_bottom_deg': math.degrees(math.atan2(fb[0], -fb[2])) if fb[2] < 0 else float('nan'),
            'T': T, 'N': Nt, 'N_bottom': -fb[2], 'T_bottom': fb[0],
            'eps_v': (zt - z_top0) / (z_top0 - 0.5 * h_g), 'sigma_n_err': (Nt - TARGET) / TARGET,
            'coordination': float(nc.sum() / NG), 'z_top': zt,
            'leaked': int(np.sum((X < xl) | (X > xr))), 'pairs': len(P),
            'wall_contacts': len(Wc)}


def dump(path, k_sample):
    accumulate_rotation()
    X, U = grain_arrays()
    P, Wc = contacts_now()

    def cols(rows, n_int):
        return [np.array([r[c] for r in rows], dtype=int if c < n_int else float).reshape(len(rows), -1)
                for c in range(n_int + 5)]
    pi, pj, pf, pp, pn, pm, pu = cols(P, 2)
    wm, ww, wf, wp, wn, wmo, wu = cols(Wc, 2)
    wrap = np.mod(X[:, 1], D) - X[:, 1]
    X[:, 1] += wrap
    MX = member_positions()
    MX[:, 1] += wrap[BODY]           # a member stays beside its grain
    np.savez(path, X=X, u=U, theta=THETA.copy(), rad=rad, body=BODY, mx=MX,
             p_i=pi.ravel(), p_j=pj.ravel(), p_force=pf, p_point=pp, p_normal=pn, p_moment=pm,
             p_overlap=pu.ravel(), w_member=wm.ravel(), w_wall=ww.ravel(), w_force=wf,
             w_point=wp, w_normal=wn, w_moment=wmo, w_overlap=wu.ravel(), u_box=u_x(), x_mid=0.5 * L + (O.bodies[LEFT].state.pos[0] - lat0[LEFT][0]),
             z_top=z_top(), step=O.iter - STEP0, sample=k_sample)


servo_runner.dead = False
rot_runner.dead = False
STEP0, TIME0 = (CK['step0'], CK['time0']) if RESUME else (O.iter, O.time)
hist_steps = max(1, int(round(SH['history_du'] / (V * O.dt))))
lo, hi = SH['residual']
n_res = SH['residual_snapshots']
res_every = (hi - lo) / max(n_res - 1, 1)
samples = CK['samples'] if RESUME else 0
snaps = CK.get('snaps', 0) if RESUME else 0
rows = CK['rows'] if RESUME else []
# wall and CPU seconds of the earlier legs of a resumed run are carried in the checkpoint
t0 = time.time() - (CK['wall_s'] if RESUME else 0.0)
c0 = time.process_time() - (CK['cpu_s'] if RESUME else 0.0)
t_ckpt = time.time()
LEGS = CK['legs'] + 1 if RESUME else 1   # how many starts the run has taken so far


def write_atomic(path, write):
    """write(tmp) then rename: a reader never sees a half-written file."""
    tmp = path + '.tmp'
    write(tmp)
    os.replace(tmp, path)


def write_history(path):
    cols = list(rows[0].keys())

    def w(tmp):
        with open(tmp, 'w') as fh:
            fh.write(','.join(cols) + '\n')
            for r in rows:
                fh.write(','.join(repr(r[c]) for c in cols) + '\n')
    write_atomic(path, w)


def checkpoint():
    """Save the scene and the Python-side state; yade_checkpoint.json, written last, names them."""
    tag = '%012d' % O.iter
    scene, arrays = 'yade_ckpt_%s.yade.gz' % tag, 'yade_ckpt_%s.npz' % tag
    O.save(os.path.join(OUT, scene))
    np.savez(os.path.join(OUT, arrays), X0=X0, theta=THETA, ori=ORI[0])
    meta_path = os.path.join(OUT, CKPT_META)
    old = json.load(open(meta_path)) if os.path.isfile(meta_path) else None
    meta = {'scene': scene, 'arrays': arrays, 'iter': O.iter, 'u_x': u_x(), 'bottom': BOTTOM,
            'top': TOP, 'left': LEFT, 'right': RIGHT, 'contacts_start': n_real,
            'histories_matched': matched, 'top0': list(top0), 'lat0': [list(lat0[LEFT]), list(lat0[RIGHT])],
            'kw': KW[0], 'first_step': first_step, 'step0': STEP0, 'time0': TIME0,
            'samples': samples, 'snaps': snaps, 'snap_du': SNAP_DU, 'clump_fit': CLUMP_FIT, 'rows': rows, 'legs': LEGS, 'wall_s': time.time() - t0, 'cpu_s': time.process_time() - c0}

    def w(tmp):
        with open(tmp, 'w') as fh:
            json.dump(meta, fh)
    write_atomic(meta_path, w)
    write_history(os.path.join(OUT, 'yade_history.csv'))   # the rows so far, to look at
    if old and old['scene'] != scene:
        for f in (old['scene'], old['arrays']):
            if os.path.isfile(os.path.join(OUT, f)):
                os.remove(os.path.join(OUT, f))


if TIMING:
    O.timingEnabled = True
while True:
    u = u_x()
    if u >= UMAX - U_TOL:
        break
    n = chunk_steps(int(math.ceil((UMAX - u) / (V * O.dt))), hist_steps)
    zb, tb = O.bodies[TOP].state.pos[2], O.time
    O.run(n, True)
    if SH['lateral_walls'] == 'follow':
        vz = (O.bodies[TOP].state.pos[2] - zb) / max(O.time - tb, 1e-300)
        for w in (LEFT, RIGHT):
            O.bodies[w].state.vel = Vector3(V, 0, vz)
    u = u_x()
    rows.append(row())
    if lo - U_TOL <= u and u >= lo + samples * res_every - U_TOL and samples < n_res:
        dump(os.path.join(OUT, 'yade_state_%02d.npz' % samples), samples)
        samples += 1
    if SNAP_DU > 0 and u >= snaps * SNAP_DU - U_TOL:   # dembc's rule: snapshot k at its particles_k
        accumulate_rotation()
        Xs, Us = grain_arrays()
        np.savez(os.path.join(OUT, 'yade_snap_%03d.npz' % snaps), X=Xs, u=Us, theta=THETA.copy(),
                 u_box=u, x_mid=0.5 * L + (O.bodies[LEFT].state.pos[0] - lat0[LEFT][0]), step=O.iter - STEP0)
        snaps += 1
    if CKPT_EVERY_S > 0 and time.time() - t_ckpt >= CKPT_EVERY_S:
        checkpoint()
        t_ckpt = time.time()
    if len(rows) % 10 == 0:
        r = rows[-1]
        print('u_x %.4f mm  phi_w %.2f  eps_v %.3f %%  %.0f steps/s' % (
            1e3 * r['u_x'], r['phi_w_deg'], 100 * r['eps_v'], r['step'] / (time.time() - t0)))
wall, cpu = time.time() - t0, time.process_time() - c0
engine_s = {}
if TIMING:   # seconds per engine (yade.timing), to split the cost into C++ and Python
    engine_s = {(e.label or type(e).__name__ + ('.' + e.command if isinstance(e, PyRunner) else '')):
                e.execTime * 1e-9 for e in O.engines}
dump(os.path.join(OUT, 'yade_final.npz'), -1)
write_history(os.path.join(OUT, 'yade_history.csv'))
info = {'dir': os.path.abspath(DIR), 'u_max': UMAX, 'steps': O.iter - STEP0, 'wall_s': wall,
        'cpu_s': cpu, 'steps_per_s': (O.iter - STEP0) / wall, 'steps_per_cpu_s': (O.iter - STEP0) / cpu,
        'engine_s': engine_s, 'spheres': N, 'threads': O.numThreads,
        'history': HISTORY, 'kw_every': KW_EVERY, 'rot_every': ROT_EVERY,
        'model': sp['model'], 'grains': NG, 'clump_fit': CLUMP_FIT, 'snapshots': snaps,
        'box_half_thickness': TH, 'bottom_boxes': len(BOTTOM), 'residual_samples': samples,
        'contacts_start': n_real, 'contacts_start_dembc': sp['contacts'], 'histories_matched': matched,
        'legs': LEGS, 'first_step_wall_force': first_step, 'dembc_last_prep_wall_force': sp['wall_force']}
with open(os.path.join(OUT, 'yade_run.json'), 'w') as fh:
    json.dump(info, fh, indent=1)
# the run is complete: its checkpoint would only make a rerun resume near the end
meta_path = os.path.join(OUT, CKPT_META)
if os.path.isfile(meta_path):
    ck = json.load(open(meta_path))
    os.remove(meta_path)
    for f in (ck['scene'], ck['arrays']):
        if os.path.isfile(os.path.join(OUT, f)):
            os.remove(os.path.join(OUT, f))
print('YADE: %d steps in %.1f s, %.1f s CPU (%.0f steps/s, %.0f per CPU s, %d spheres, %d thread(s)), '
      '%d rows, %d residual samples' % (info['steps'], wall, cpu, info['steps_per_s'],
                                        info['steps_per_cpu_s'], N, O.numThreads, len(rows), samples))
if engine_s:
    print('engine seconds:', ', '.join('%s %.2f' % kv for kv in engine_s.items()))
