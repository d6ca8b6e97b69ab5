"""The particle set of a :class:`dem.system.System`: materials, spheres, clumps and walls
are collected in build-phase lists and finalized into the runtime arrays of
:mod:`dem.state` (the arrays the compiled step loop works on).

Every function takes the system as its first argument (``System`` binds them as
methods).  Adding particles or walls to a finalized system copies the runtime arrays
back into the lists first, so histories (contacts, rotations, displacements) are kept;
the next :func:`finalize` (explicit, or at the next run) rebuilds the arrays.
Units SI: positions and radii in m, masses in kg, inertia in kg m^2, velocities in m/s,
angular velocities in rad/s (global axes).
"""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np

from .engine import DT_TOLERANCE, chunks, rebuild, runaway_speed
from .geometry import wall_geometry, wall_state
from .materials import ContactModel, Material
from .quat import angular_momentum, random_quaternions, rotate
from .state import SLOTS, Bodies, Buffers, Contact, Members, Pairs, Scalars, WallRows, WallScratch, \
    WallState
from .walls import Plane, TriangleMesh, Wall

__all__ = ["add_material", "add_spheres", "add_bodies", "add_clumps", "add_wall", "wall_id",
           "set_material", "set_contact", "set_kinematic", "set_velocities", "scale_particles", "finalize",
           "n_bodies", "n_members", "from_state", "BODY_KEYS", "MEMBER_KEYS", "SKIN_FRACTION",
           "CLUMP_POINTS"]

#: build-phase lists of bodies and of members (``system._b``, ``system._mem``)
BODY_KEYS = ("x", "v", "q", "w", "m", "I", "flag", "nmem")
MEMBER_KEYS = ("pb", "rad", "mat")
#: default Verlet skin as a fraction of the smallest member radius (YADE's verletDist = 0.5)
SKIN_FRACTION = 0.5
#: Monte Carlo points for a clump template's union volume and inertia (dem.clumps' default)
CLUMP_POINTS = 2**20
#: relative tolerance for "isotropic inertia" when deciding that a body is a sphere
ISOTROPIC_RTOL = 1e-12
#: body flag bits (dem.state.Bodies.flag)
ASPHERICAL, KINEMATIC = 1, 2


def empty_lists() -> tuple[dict, dict]:
    """Empty build-phase lists (bodies, members)."""
    return {k: [] for k in BODY_KEYS}, {k: [] for k in MEMBER_KEYS}


# ---------------------------------------------------------------------- building
def add_material(s, material: Material) -> int:
    """Register a material; returns its id (a finalized system only extends its tables)."""
    if not isinstance(material, Material):
        raise ValueError("add_material expects a dem.materials.Material")
    s.materials.append(material)
    if s._ready:
        _contact_tables(s)
    return len(s.materials) - 1


def _check_material(s, mid):
    if not 0 <= int(mid) < len(s.materials):
        raise ValueError(f"material id {mid} is not registered (have {len(s.materials)})")


def _check_positions(s, x, what):
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{what}: positions contain NaN or inf")
    for d in range(3):
        L = s.period[d]
        if L > 0 and (np.any(x[:, d] < 0) or np.any(x[:, d] >= L)):
            k = int(np.flatnonzero((x[:, d] < 0) | (x[:, d] >= L))[0])
            raise ValueError(f"{what}: particle {k} at {'xyz'[d]} = {x[k, d]:.6g} m is outside "
                             f"the periodic cell [0, {L:.6g}) m")
        if s.domain is not None and L == 0:
            lo, hi = s.domain[0, d], s.domain[1, d]
            bad = (x[:, d] < lo) | (x[:, d] > hi)
            if np.any(bad):
                k = int(np.flatnonzero(bad)[0])
                raise ValueError(f"{what}: particle {k} at {'xyz'[d]} = {x[k, d]:.6g} m is "
                                 f"outside the domain [{lo:.6g}, {hi:.6g}] m")


def add_spheres(s, x, r, material=0, v=None, w=None) -> np.ndarray:
    """Add spheres at x (N,3) m with radii r (N,) m; returns their body ids."""
    x = np.atleast_2d(np.asarray(x, float))
    r = np.broadcast_to(np.asarray(r, float), (len(x),)).copy()
    _check_material(s, material)
    if np.any(~np.isfinite(r)) or np.any(r <= 0):
        raise ValueError("sphere radii must be finite and > 0")
    _check_positions(s, x, "add_spheres")
    rho = s.materials[material].density
    m = rho * 4.0 / 3.0 * np.pi * r ** 3
    I = 0.4 * m * r ** 2  # solid sphere: 2/5 m r^2
    n = len(x)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    return _append_bodies(s, x, v, w, q, m, np.repeat(I[:, None], 3, 1),
                          np.zeros(n, np.int64), np.zeros((n, 1, 3)),
                          r[:, None], np.full((n, 1), material))


def add_bodies(s, x, quat, mass, inertia, member_offsets, member_radii, material=0,
               v=None, w=None) -> np.ndarray:
    """Add rigid bodies of equal member count n_m (clumps).

    x (N,3) centres of mass; quat (N,4) body -> global; mass (N,); inertia (N,3)
    principal moments (kg m^2); member_offsets (N, n_m, 3) in the principal body
    frame; member_radii (N, n_m).  Bodies with one member at their centre and
    isotropic inertia are integrated as spheres, all others as aspherical bodies.
    """
    x = np.atleast_2d(np.asarray(x, float))
    n = len(x)
    quat = np.asarray(quat, float).reshape(n, 4)
    quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    mass = np.broadcast_to(np.asarray(mass, float), (n,)).copy()
    inertia = np.asarray(inertia, float).reshape(n, 3)
    off = np.asarray(member_offsets, float).reshape(n, -1, 3)
    rad = np.asarray(member_radii, float).reshape(n, -1)
    _check_material(s, material)
    _check_positions(s, x, "add_bodies")
    if np.any(mass <= 0) or np.any(inertia <= 0) or np.any(rad <= 0):
        raise ValueError("body masses, principal moments and member radii must be > 0")
    spherical = (off.shape[1] == 1) & np.all(np.abs(off[:, 0]) == 0, axis=1) & \
        np.all(np.isclose(inertia, inertia[:, :1], rtol=ISOTROPIC_RTOL), axis=1)
    flag = np.where(spherical, 0, ASPHERICAL).astype(np.int64)
    return _append_bodies(s, x, v, w, quat, mass, inertia, flag, off, rad,
                          np.full(rad.shape, material))


def add_clumps(s, template, d, x, quat=None, material=0, v=None, w=None, seed=0,
               n_points=CLUMP_POINTS) -> np.ndarray:
    """Add rigid clumps of a template, one per grain of diameter ``d`` (m).

    ``d`` is the volume-equivalent diameter d_eq (the grading diameter): each grain is
    the template moved to its union centroid and principal frame, scaled so that its
    union volume is pi d^3/6 (overlaps counted once).  ``quat`` (N, 4) are the grains'
    orientations (body -> global); default: uniformly random from ``seed``.
    """
    from .clumps import ClumpTemplate, scaled_mass_properties

    if not isinstance(template, ClumpTemplate):
        raise ValueError("add_clumps expects a dem.clumps.ClumpTemplate")
    x = np.atleast_2d(np.asarray(x, float))
    n = len(x)
    d = np.broadcast_to(np.asarray(d, float), (n,)).copy()
    if np.any(~np.isfinite(d)) or np.any(d <= 0):
        raise ValueError("clump diameters must be finite and > 0")
    _check_material(s, material)
    unit, mp = _principal(s, template, n_points)
    rho = s.materials[material].density
    if quat is None:
        quat = random_quaternions(n, np.random.default_rng(seed))
    mass, inertia = scaled_mass_properties(mp, 1.0, rho)
    off = unit.centres[None, :, :] * d[:, None, None]
    rad = unit.radii[None, :] * d[:, None]
    return add_bodies(s, x, quat, mass * d ** 3, inertia[None, :] * d[:, None] ** 5, off, rad,
                      material, v, w)


def _principal(s, template, n_points):
    """The template in its principal frame at d_eq = 1 and its mass properties (cached)."""
    from .clumps import principal_template

    key = (template.centres.tobytes(), template.radii.tobytes(), n_points)
    if key not in s._templates:
        s._templates[key] = principal_template(template, 1.0, n_points=n_points)
    return s._templates[key]


def _append_bodies(s, x, v, w, q, m, I, flag, off, rad, mat):
    n = len(x)
    v = np.zeros((n, 3)) if v is None else np.broadcast_to(np.asarray(v, float), (n, 3))
    w = np.zeros((n, 3)) if w is None else np.broadcast_to(np.asarray(w, float), (n, 3))
    if s._ready:
        _pull_state(s)
    first = int(sum(a.shape[0] for a in s._b["x"]))
    for key, val in (("x", x), ("v", v), ("q", q), ("w", w), ("m", m), ("I", I), ("flag", flag),
                     ("nmem", np.full(n, off.shape[1]))):
        s._b[key].append(np.array(val))
    s._mem["pb"].append(off.reshape(-1, 3).copy())
    s._mem["rad"].append(rad.reshape(-1).copy())
    s._mem["mat"].append(np.asarray(mat, np.int64).reshape(-1))
    s._ready = False
    return np.arange(first, first + n)


def add_wall(s, name: str, geometry: Plane | TriangleMesh, material=0, velocity=(0, 0, 0),
             radius_factor=None, origin=None) -> int:
    """Add a plane or triangle-mesh wall (wall frame = its geometry at zero displacement);
    returns its id.  ``velocity`` m/s; ``radius_factor`` f_w (default the contact model's);
    ``origin`` the point torques are taken about (default the plane point / mesh centroid)."""
    _check_material(s, material)
    if not isinstance(geometry, (Plane, TriangleMesh)):
        raise ValueError("wall geometry must be a dem.walls.Plane or dem.walls.TriangleMesh")
    if any(w.name == name for w in s.walls):
        raise ValueError(f"a wall named {name!r} already exists")
    rf = s.contact.wall_radius_factor if radius_factor is None else float(radius_factor)
    if origin is None:
        origin = geometry.point if isinstance(geometry, Plane) else geometry.vertices.mean(0)
    wall = Wall(name, geometry, int(material), np.asarray(velocity, float).reshape(3).copy(),
                rf, np.asarray(origin, float).reshape(3).copy())
    if s._ready:
        _pull_state(s)
    s.walls.append(wall)
    s._ready = False
    return len(s.walls) - 1


def wall_id(s, name: str) -> int:
    """Id of the wall called ``name``."""
    for i, w in enumerate(s.walls):
        if w.name == name:
            return i
    raise ValueError(f"no wall named {name!r} (have {[w.name for w in s.walls]})")


def set_contact(s, **changes) -> None:
    """Change the contact model between runs (fields of :class:`ContactModel`), e.g.
    ``set_contact(s, facet_double_edge=True)`` to shear a stored specimen with YADE's
    facet convention.  Contact histories are kept; the change applies to the next step."""
    unknown = sorted(set(changes) - set(ContactModel.__dataclass_fields__))
    if unknown:
        raise ValueError(f"unknown contact-model field(s) {unknown}; valid: "
                         f"{sorted(ContactModel.__dataclass_fields__)}")
    if "wall_radius_factor" in changes and s.walls:
        raise ValueError("wall_radius_factor is given to each wall as it is added "
                         "(add_wall(radius_factor=...)); it cannot change for existing walls")
    s.contact = replace(s.contact, **changes)
    if s._ready:
        _contact_tables(s)


def set_sphere_orientation(s, on: bool) -> None:
    """Integrate (``True``) or not the orientation quaternion ``B.q`` of spherical bodies
    from the next step on, e.g. to measure the orientation readings of the rotation
    (dem.wall_measures.OMEGA_READINGS) when shearing a stored specimen.  Nothing in the
    contact laws, walls or the other measures reads q, so the motion is unchanged."""
    if not isinstance(on, (bool, np.bool_)):
        raise ValueError(f"sphere_orientation = {on!r} must be True or False")
    s.sphere_orientation = bool(on)
    if s._ready:
        s.S = s.S._replace(sphere_q=bool(on))


def set_material(s, material: int, **changes) -> None:
    """Change material properties between runs (e.g. the reduced friction of specimen
    preparation): ``set_material(g, friction_deg=5.0, rolling=False)``.  Contact
    histories are kept; stiffness changes apply to the next force evaluation."""
    _check_material(s, material)
    s.materials[material] = replace(s.materials[material], **changes)
    if s._ready:
        _contact_tables(s)


def _contact_tables(s):
    """Material-pair tables (s.C); starts tracking pair moments once rolling is switched on."""
    E = np.array([m.E_c for m in s.materials])
    nu = np.array([m.nu_c for m in s.materials])
    phi = np.array([m.friction_deg for m in s.materials])
    tanphi = np.tan(np.radians(np.minimum(phi[:, None], phi[None, :])))
    rolling = np.array([m.rolling for m in s.materials])
    roll_on = rolling[:, None] & rolling[None, :]
    beta = np.array([m.beta for m in s.materials], float)
    eta = np.array([m.eta for m in s.materials], float)
    cm = s.contact
    has_roll = bool(roll_on.any())
    if s._ready and has_roll and s.P.mr.shape[0] != s.P.fs.shape[0]:
        s.P = s.P._replace(mr=np.zeros_like(s.P.fs))  # start tracking moments
    s.C = Contact(E, nu, tanphi, roll_on, beta, eta, 1 if cm.stiffness == "constant" else 0,
                  float(cm.kn), float(cm.ks), bool(cm.reproject),
                  has_roll or (s._ready and s.P.mr.shape[0] == s.P.fs.shape[0]
                               and s.P.mr.shape[0] > 0),
                  bool(cm.facet_double_edge))


# ---------------------------------------------------------------------- changing bodies
def _assign_motion(s, bodies, velocity, angular_velocity) -> np.ndarray:
    """Body velocities [m/s] and angular velocities [rad/s] where given; the body indices."""
    s.finalize()
    idx = np.atleast_1d(np.asarray(bodies, np.int64))
    if velocity is not None:
        s.B.v[idx] = velocity
    if angular_velocity is not None:
        s.B.w[idx] = angular_velocity
    return idx


def set_kinematic(s, bodies, velocity=None, angular_velocity=None) -> None:
    """Make bodies kinematic: they move with the given (or current) velocity and spin
    whatever the forces on them (their loads are still recorded in ``B.F``/``B.T``)."""
    idx = _assign_motion(s, bodies, velocity, angular_velocity)
    s.B.flag[idx] |= KINEMATIC
    _sync_member_velocities(s)


def set_velocities(s, bodies, velocity=None, angular_velocity=None) -> None:
    """Set body velocities (m/s) and angular velocities (rad/s, global axes)."""
    idx = _assign_motion(s, bodies, velocity, angular_velocity)
    if angular_velocity is not None:
        asph = idx[(s.B.flag[idx] & ASPHERICAL) == ASPHERICAL]
        if len(asph):
            s.B.L[asph] = angular_momentum(s.B.q[asph], s.B.w[asph], s.B.I[asph])
    _sync_member_velocities(s)


def _sync_member_velocities(s):
    B, M = s.B, s.M
    if s._spheres_only:
        return
    M.v[:] = B.v[M.body] + np.cross(B.w[M.body], M.lever)
    M.w[:] = B.w[M.body]


def scale_particles(s, factor: float) -> None:
    """Grow or shrink every grain about its centre by ``factor`` (radii, member offsets,
    mass x factor^3, inertia x factor^5); contact histories are kept.  Used for growth
    compaction (YADE's radius expansion)."""
    if not (np.isfinite(factor) and factor > 0):
        raise ValueError(f"scale factor {factor} must be > 0")
    s.finalize()
    B, M = s.B, s.M
    M.rad[:] *= factor
    M.pb[:] *= factor
    M.lever[:] *= factor
    B.m[:] *= factor ** 3
    B.I[:] *= factor ** 5
    B.L[:] *= factor ** 5
    if not s._spheres_only:
        M.x[:] = B.x[M.body] + M.lever
    s._r_max *= factor
    if factor > 1 and s.walls:  # wall grids were built for the old r_max
        s.G = wall_geometry(s.walls, s.period, s._r_max, s.S.skin)
        s.WS = wall_state(s.walls, s.WS)
    rebuild(s)


# ---------------------------------------------------------------------- sizes
def n_bodies(s) -> int:
    """Number of rigid bodies (spheres and clumps)."""
    return int(sum(a.shape[0] for a in s._b["x"])) if not s._ready else s.B.x.shape[0]


def n_members(s) -> int:
    """Number of member spheres (a sphere is one member, a clump has several)."""
    return int(sum(a.shape[0] for a in s._mem["rad"])) if not s._ready else s.M.x.shape[0]


# ---------------------------------------------------------------------- finalize
def _pull_state(s):
    """Copy the runtime arrays back into the build lists (before adding particles)."""
    B, M = s.B, s.M
    s._b = {"x": [B.x.copy()], "v": [B.v.copy()], "q": [B.q.copy()], "w": [B.w.copy()],
            "m": [B.m.copy()], "I": [B.I.copy()], "flag": [B.flag.copy()],
            "nmem": [np.diff(B.first)]}
    s._mem = {"pb": [M.pb.copy()], "rad": [M.rad.copy()], "mat": [M.mat.copy()]}
    s._keep = dict(theta=B.theta.copy(), u=B.u.copy(), L=B.L.copy(), P=s.P, WR=s.WR,
                   WS=s.WS, x0=M.x0.copy())


def finalize(s) -> None:
    """Build the runtime arrays (s.B, M, P, G, WS, WR, WK, C, S, BUF) from the build lists
    and the neighbour lists; does nothing when they are up to date.  Called by every
    method that needs them; call it explicitly before reading e.g. ``s.B`` of a system
    that has not run yet."""
    if s._ready:
        return
    if not s.materials:
        raise ValueError("no materials: call add_material first")
    if not s._b["x"]:
        raise ValueError("no particles: add spheres or clumps before running")
    keep = s._keep
    s._keep = None
    _bodies_and_members(s, keep)
    _contact_tables(s)
    rad = s.M.rad
    nb, nmem = len(s.B.m), len(rad)
    r_min, r_max = float(rad.min()), float(rad.max())
    s.S = _scalars(s, r_min, r_max)
    nch = s.threads
    from .kernels.integrate import BODY_BATCH, BODY_SCRATCH
    from .kernels.pairs import BATCH as PAIR_BATCH, SCRATCH as PAIR_SCRATCH
    # the pair kernel's batch block and slots, reused by the clumps' rotation batches
    nscr, nslot = max(PAIR_SCRATCH, BODY_SCRATCH), max(PAIR_BATCH, BODY_BATCH)
    s.BUF = Buffers(np.zeros((nch, nmem, 3)), np.zeros((nch, nmem, 3)),
                    np.zeros(nb), np.zeros(nb, np.int64),
                    np.zeros((nch, nscr)), np.zeros((nch, 3, nslot), np.int64),
                    np.zeros(nb), np.zeros(nb), np.zeros(nmem, np.int64),
                    np.full(nmem, nch - 1, np.int64))
    s._r_max = r_max
    s.G = wall_geometry(s.walls, s.period, r_max, s.S.skin)
    s.WS = wall_state(s.walls, keep["WS"] if keep is not None else None)
    s.WK = _wall_scratch(nch, len(s.walls))
    s._ready = True
    _init_pairs(s, keep)
    if keep is not None:
        s.M.x0[:len(keep["x0"])] = keep["x0"]
    rebuild(s)


def _bodies_and_members(s, keep):
    """s.B and s.M from the build lists (with the kept rotations, displacements, momenta)."""
    bx = np.ascontiguousarray(np.concatenate(s._b["x"]))
    nb = len(bx)
    nmem = np.concatenate(s._b["nmem"]).astype(np.int64)
    first = np.concatenate([[0], np.cumsum(nmem)]).astype(np.int64)
    body = np.repeat(np.arange(nb), nmem)
    bq = np.ascontiguousarray(np.concatenate(s._b["q"]))
    bI = np.ascontiguousarray(np.concatenate(s._b["I"]))
    bw = np.ascontiguousarray(np.concatenate(s._b["w"]))
    flag = np.concatenate(s._b["flag"]).astype(np.int64)
    pb = np.ascontiguousarray(np.concatenate(s._mem["pb"]))
    rad = np.ascontiguousarray(np.concatenate(s._mem["rad"]))
    mat = np.concatenate(s._mem["mat"]).astype(np.int64)
    lever = rotate(bq[body], pb)
    bL = np.zeros((nb, 3))
    asph = (flag & ASPHERICAL) == ASPHERICAL
    if np.any(asph):
        bL[asph] = angular_momentum(bq[asph], bw[asph], bI[asph])
    theta = np.zeros((nb, 3))
    disp = np.zeros((nb, 3))
    if keep is not None:
        nold = keep["theta"].shape[0]
        theta[:nold] = keep["theta"]
        disp[:nold] = keep["u"]
        bL[:nold] = keep["L"]
    s.B = Bodies(bx, np.ascontiguousarray(np.concatenate(s._b["v"])), bq, bw, bL,
                 np.concatenate(s._b["m"]).astype(float), bI, flag, first, theta, disp,
                 np.zeros((nb, 3)), np.zeros((nb, 3)))
    mx = bx[body] + lever
    x0 = mx.copy()
    mvel = s.B.v[body] + np.cross(bw[body], lever)
    s.M = Members(mx, lever, pb, rad, body.astype(np.int64), mat, x0, np.ascontiguousarray(mvel),
                  np.ascontiguousarray(bw[body]))
    _alias_members(s)


def _scalars(s, r_min: float, r_max: float) -> Scalars:
    """Skin, time step (checked against the P-wave estimate), periodic-length check."""
    skin = s._skin_user if s._skin_user is not None else SKIN_FRACTION * r_min
    dtp = s.critical_time_step()
    dt = s._dt_user if s._dt_user is not None else s.dt_safety * dtp
    if dt > dtp * (1 + DT_TOLERANCE):
        raise ValueError(f"time step dt = {dt:.4g} s exceeds the critical estimate "
                         f"dt_p = {dtp:.4g} s (P-wave, r_min = {r_min:.4g} m); "
                         f"use dt <= {dtp:.4g} s, typically 0.5 dt_p")
    for d in range(3):
        L = s.period[d]
        if L > 0 and L < 2.0 * (2.0 * r_max + skin):
            raise ValueError(f"periodic length {'xyz'[d]} = {L:.4g} m is too short: it must "
                             f"exceed 2 (2 r_max + skin) = {2 * (2 * r_max + skin):.4g} m")
    vmax = runaway_speed(r_min, dt)
    return Scalars(float(skin), float(dt), s.period.copy(), s.gravity.copy(),
                   s.damping, s.mass_scale, float(vmax), bool(s._spheres_only),
                   bool(s.sphere_orientation))


#: unused entries appended to each chunk's row of the wall scratch, 64 bytes (one cache line)
#: or more per array: rows are written by different threads for every wall contact, and two
#: rows in one line would bounce it between the cores (false sharing); the kernels index only
#: the leading MAXC / SLOTS / n_walls entries
ROW_PAD_8B = 8


def _wall_scratch(nch: int, n_walls: int) -> WallScratch:
    from .kernels.walls import MAXC

    nw = max(n_walls, 1) + ROW_PAD_8B
    c = MAXC + ROW_PAD_8B
    # per chunk: candidate keys, (type, id, wall, slot), geometry (normal 3, overlap, point 3,
    # ok), slot status, then the per-wall force/torque/stiffness/count reductions (kernels.walls)
    return WallScratch(np.zeros((nch, c), np.int64), np.zeros((nch, c, 4), np.int64),
                       np.zeros((nch, c, 8)), np.zeros((nch, SLOTS + ROW_PAD_8B), np.int64),
                       np.zeros((nch, nw, 3)), np.zeros((nch, nw, 3)), np.zeros((nch, nw)),
                       np.zeros((nch, nw)), np.zeros(nch, np.int64))


def _alias_members(s):
    """Spheres only: let the member arrays x, v, w be the body arrays (no copies per step)."""
    B, M = s.B, s.M
    s._spheres_only = bool(len(M.rad) == len(B.m) and np.all(B.flag & ASPHERICAL == 0)
                           and np.all(M.lever == 0))
    if s._spheres_only:
        s.M = M._replace(x=B.x, v=B.v, w=B.w)


def _init_pairs(s, keep):
    """Empty pair and wall-row lists, or the kept ones (rows extended for new members)."""
    from .kernels.walls import NSLOT

    nmem = len(s.M.rad)
    if keep is not None:
        s.P = keep["P"]
        old_n = s.P.row_start.shape[0] - 1
        if old_n < nmem:  # extend rows for the new members
            rs = np.concatenate([s.P.row_start, np.full(nmem - old_n, s.P.row_start[-1])])
            mr = s.P.mr if (s.P.mr.shape[0] == s.P.fs.shape[0]) == s.C.has_roll \
                else np.zeros((len(s.P.pj) if s.C.has_roll else 0, 3))
            s.P = Pairs(s.P.chunk_rows, rs, s.P.pj, s.P.state, s.P.fs, s.P.n, mr)
        s.WR = keep["WR"]
    else:
        s.P = Pairs(np.zeros(2, np.int64), np.zeros(nmem + 1, np.int64), np.zeros(0, np.int64),
                    np.zeros(0, np.uint8), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)))
        s.WR = WallRows(np.zeros(2, np.int64), np.zeros(0, np.int64), np.zeros(1, np.int64),
                        np.zeros(0, np.int64), np.zeros((0, SLOTS), np.int64),
                        np.zeros((0, SLOTS, NSLOT)))


# ---------------------------------------------------------------------- restore
def from_state(cls, d: dict, threads=None):
    """A ``cls`` (System) rebuilt from a checkpoint dict (:func:`dem.io.read_state`):
    settings, materials, walls and servos from its config, then every runtime array."""
    cfg = json.loads(str(d["config"]))
    s = cls(period=cfg["period"], gravity=cfg["gravity"], damping=cfg["damping"], dt=cfg["dt"],
            contact=ContactModel(**cfg["contact"]), skin=cfg["skin"],
            mass_scale=cfg["mass_scale"], threads=threads or cfg["threads"],
            sphere_orientation=cfg.get("sphere_orientation", False))
    for m in cfg["materials"]:
        s.add_material(Material(**m))
    for wi, w in enumerate(cfg["walls"]):
        if w["kind"] == "Plane":
            g = Plane(d[f"wall{wi}.point"], d[f"wall{wi}.normal"])
        else:
            g = TriangleMesh(d[f"wall{wi}.vertices"], d[f"wall{wi}.faces"])
        k = s.add_wall(w["name"], g, w["material"], w["velocity"], w["radius_factor"], w["origin"])
        if np.any(np.asarray(w["servo_dir"]) != 0):
            s.set_servo(k, w["servo_dir"], w["servo_target"], w["servo_gain"], w["servo_vmax"])
    B = {n: d[f"B.{n}"] for n in Bodies._fields}
    M = {n: d[f"M.{n}"] for n in Members._fields}
    nmem = np.diff(B["first"])
    s._b = {"x": [B["x"]], "v": [B["v"]], "q": [B["q"]], "w": [B["w"]], "m": [B["m"]],
            "I": [B["I"]], "flag": [B["flag"]], "nmem": [nmem]}
    s._mem = {"pb": [M["pb"]], "rad": [M["rad"]], "mat": [M["mat"]]}
    s.finalize()
    s.B = Bodies(**{n: np.ascontiguousarray(B[n]) for n in Bodies._fields})
    s.M = Members(**{n: np.ascontiguousarray(M[n]) for n in Members._fields})
    _alias_members(s)
    WS = {n: d[f"WS.{n}"] for n in WallState._fields}
    s.WS = WallState(**{n: np.ascontiguousarray(WS[n]) for n in WallState._fields})
    Pd = {n: d[f"P.{n}"] for n in Pairs._fields if n != "chunk_rows"}
    s.P = Pairs(chunks(Pd["row_start"], s.threads), **{n: np.ascontiguousarray(v) for n, v in Pd.items()})
    Wd = {n: d[f"WR.{n}"] for n in WallRows._fields if n != "chunk_r"}
    s.WR = WallRows(chunks(Wd["start"], s.threads), **{n: np.ascontiguousarray(v) for n, v in Wd.items()})
    s.time, s.step = float(d["time"]), int(d["step"])
    return s
