"""The DEM system: particles, materials and walls; stepping; wall loads; save/load.

Typical use::

    from dem.system import System
    from dem.materials import Material
    s = System(period=(0, 5e-3, 0), gravity=(0, 0, -9.81), damping=0.08)
    g = s.add_material(Material())
    s.add_spheres(x, r, material=g)
    bottom = s.add_wall("bottom", saw_tooth(1.0, 5e-4, 0, 0.1, 5e-3), material=g)
    s.run(10_000, callback=print_state, every=1000)
    s.wall_force(bottom)

Units SI.  Axes: x shear direction, y width, z up.  ``period`` gives the periodic
length along each axis (0 = not periodic).  Time stepping is YADE's leapfrog with
Cundall damping; the step defaults to ``dt_safety`` x the P-wave estimate
dt_p = min r sqrt(rho/E_c) (see :meth:`System.critical_time_step`).
"""
from __future__ import annotations

import json
import math
import time as _time
from dataclasses import asdict

import numpy as np

from .materials import ContactModel, Material
from .walls import Plane, TriangleMesh, Wall, mesh_topology, tile_mesh, triangle_grid

SLOTS = 8  # wall-contact history slots per member
STATE_SCHEMA = 1


class SimulationError(RuntimeError):
    """The run stopped (non-finite or runaway motion, contact overflow); see ``.path``."""

    def __init__(self, msg, step=None, path=None):
        super().__init__(msg)
        self.step = step
        self.path = path


class System:
    """Spheres, clumps and walls integrated together (a sphere is a one-member body).

    Parameters
    ----------
    period : (Lx, Ly, Lz) periodic lengths in m (0 = not periodic).
    gravity : m/s^2.
    damping : Cundall local damping alpha_d (eq 5), 0 <= alpha_d < 1.
    dt : time step in s (default ``dt_safety`` x P-wave estimate at the first run).
    contact : :class:`ContactModel` (stiffness law, wall convention).
    skin : Verlet skin in m (default 0.5 r_min, YADE's verletDist).
    mass_scale : density-scaling factor s (inertia x s, weight unchanged).
    threads : numba threads (default: all); also the number of force-buffer chunks,
              so a run is reproducible for a fixed thread count.
    domain : optional ((xlo, ylo, zlo), (xhi, yhi, zhi)) box particles must start in
             (non-periodic axes only).
    """

    def __init__(self, period=(0.0, 0.0, 0.0), gravity=(0.0, 0.0, -9.81), damping=0.08,
                 dt=None, dt_safety=0.5, contact: ContactModel | None = None, skin=None,
                 mass_scale=1.0, threads=None, domain=None):
        self.period = np.asarray(period, float).reshape(3)
        if np.any(self.period < 0) or not np.all(np.isfinite(self.period)):
            raise ValueError(f"period {self.period.tolist()} must be >= 0 (0 = not periodic)")
        self.gravity = np.asarray(gravity, float).reshape(3)
        if not 0.0 <= damping < 1.0:
            raise ValueError(f"damping alpha_d = {damping} must be in [0, 1)")
        self.damping = float(damping)
        if dt is not None and not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"time step dt = {dt} s must be > 0")
        self._dt_user = dt
        if not 0 < dt_safety <= 1:
            raise ValueError(f"dt_safety = {dt_safety} must be in (0, 1]")
        self.dt_safety = float(dt_safety)
        self.contact = contact or ContactModel()
        if skin is not None and not (np.isfinite(skin) and skin > 0):
            raise ValueError(f"skin = {skin} m must be > 0")
        self._skin_user = skin
        if not (np.isfinite(mass_scale) and mass_scale > 0):
            raise ValueError(f"mass_scale = {mass_scale} must be > 0")
        self.mass_scale = float(mass_scale)
        import numba

        self.threads = int(threads) if threads else numba.config.NUMBA_NUM_THREADS
        if not 1 <= self.threads <= numba.config.NUMBA_NUM_THREADS:
            raise ValueError(f"threads = {threads} must be in 1..{numba.config.NUMBA_NUM_THREADS}")
        self.domain = None if domain is None else np.asarray(domain, float).reshape(2, 3)
        self.materials: list[Material] = []
        self.walls: list[Wall] = []
        self.time = 0.0
        self.step = 0
        self.n_rebuilds = 0
        # build-phase arrays (bodies and members), grown by add_*
        self._b = {k: [] for k in ("x", "v", "q", "w", "m", "I", "flag", "nmem")}
        self._mem = {k: [] for k in ("pb", "rad", "mat")}
        self._ready = False
        self._geom_ready = False

    # ------------------------------------------------------------------ building
    def add_material(self, material: Material) -> int:
        """Register a material; returns its id."""
        if not isinstance(material, Material):
            raise ValueError("add_material expects a dem.materials.Material")
        self.materials.append(material)
        self._ready = False
        return len(self.materials) - 1

    def _check_material(self, mid):
        if not 0 <= int(mid) < len(self.materials):
            raise ValueError(f"material id {mid} is not registered (have {len(self.materials)})")

    def _check_positions(self, x, what):
        if not np.all(np.isfinite(x)):
            raise ValueError(f"{what}: positions contain NaN or inf")
        for d in range(3):
            L = self.period[d]
            if L > 0 and (np.any(x[:, d] < 0) or np.any(x[:, d] >= L)):
                k = int(np.flatnonzero((x[:, d] < 0) | (x[:, d] >= L))[0])
                raise ValueError(f"{what}: particle {k} at {'xyz'[d]} = {x[k, d]:.6g} m is outside "
                                 f"the periodic cell [0, {L:.6g}) m")
            if self.domain is not None and L == 0:
                lo, hi = self.domain[0, d], self.domain[1, d]
                bad = (x[:, d] < lo) | (x[:, d] > hi)
                if np.any(bad):
                    k = int(np.flatnonzero(bad)[0])
                    raise ValueError(f"{what}: particle {k} at {'xyz'[d]} = {x[k, d]:.6g} m is "
                                     f"outside the domain [{lo:.6g}, {hi:.6g}] m")

    def add_spheres(self, x, r, material=0, v=None, w=None) -> np.ndarray:
        """Add spheres at x (N,3) m with radii r (N,) m; returns their body ids."""
        x = np.atleast_2d(np.asarray(x, float))
        r = np.broadcast_to(np.asarray(r, float), (len(x),)).copy()
        self._check_material(material)
        if np.any(~np.isfinite(r)) or np.any(r <= 0):
            raise ValueError("sphere radii must be finite and > 0")
        self._check_positions(x, "add_spheres")
        rho = self.materials[material].density
        m = rho * 4.0 / 3.0 * np.pi * r ** 3
        I = 0.4 * m * r ** 2
        n = len(x)
        q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        return self._append_bodies(x, v, w, q, m, np.repeat(I[:, None], 3, 1),
                                   np.zeros(n, np.int64), np.zeros((n, 1, 3)),
                                   r[:, None], np.full((n, 1), material))

    def add_bodies(self, x, quat, mass, inertia, member_offsets, member_radii, material=0,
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
        self._check_material(material)
        self._check_positions(x, "add_bodies")
        if np.any(mass <= 0) or np.any(inertia <= 0) or np.any(rad <= 0):
            raise ValueError("body masses, principal moments and member radii must be > 0")
        spherical = (off.shape[1] == 1) & np.all(np.abs(off[:, 0]) == 0, axis=1) & \
            np.all(np.isclose(inertia, inertia[:, :1], rtol=1e-12), axis=1)
        flag = np.where(spherical, 0, 1).astype(np.int64)
        return self._append_bodies(x, v, w, quat, mass, inertia, flag, off, rad,
                                   np.full(rad.shape, material))

    def add_clumps(self, template, d, x, quat=None, material=0, v=None, w=None, seed=0,
                   n_points=2**20) -> np.ndarray:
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
        self._check_material(material)
        unit, mp = self._principal(template, n_points)
        rho = self.materials[material].density
        if quat is None:
            quat = random_quaternions(n, np.random.default_rng(seed))
        mass, inertia = scaled_mass_properties(mp, 1.0, rho)
        off = unit.centres[None, :, :] * d[:, None, None]
        rad = unit.radii[None, :] * d[:, None]
        return self.add_bodies(x, quat, mass * d ** 3, inertia[None, :] * d[:, None] ** 5, off, rad,
                               material, v, w)

    def _principal(self, template, n_points):
        from .clumps import principal_template

        cache = self.__dict__.setdefault("_templates", {})
        key = (template.centres.tobytes(), template.radii.tobytes(), n_points)
        if key not in cache:
            cache[key] = principal_template(template, 1.0, n_points=n_points)
        return cache[key]

    def set_kinematic(self, bodies, velocity=None, angular_velocity=None):
        """Make bodies kinematic: they move with the given (or current) velocity and spin
        whatever the forces on them (their loads are still recorded in ``B.F``/``B.T``)."""
        self._ensure_ready()
        idx = np.atleast_1d(np.asarray(bodies, np.int64))
        if velocity is not None:
            self.B.v[idx] = velocity
        if angular_velocity is not None:
            self.B.w[idx] = angular_velocity
        self.B.flag[idx] |= 2
        self._sync_member_velocities()

    def set_velocities(self, bodies, velocity=None, angular_velocity=None):
        """Set body velocities (m/s) and angular velocities (rad/s, global axes)."""
        self._ensure_ready()
        idx = np.atleast_1d(np.asarray(bodies, np.int64))
        if velocity is not None:
            self.B.v[idx] = velocity
        if angular_velocity is not None:
            self.B.w[idx] = angular_velocity
            asph = idx[(self.B.flag[idx] & 1) == 1]
            if len(asph):
                Rm = _rotmat(self.B.q[asph])
                wb = np.einsum("nji,nj->ni", Rm, self.B.w[asph]) * self.B.I[asph]
                self.B.L[asph] = np.einsum("nij,nj->ni", Rm, wb)
        self._sync_member_velocities()

    def _sync_member_velocities(self):
        B, M = self.B, self.M
        if self._spheres_only:
            return
        M.v[:] = B.v[M.body] + np.cross(B.w[M.body], M.lever)
        M.w[:] = B.w[M.body]

    def scale_particles(self, factor: float):
        """Grow or shrink every grain about its centre by ``factor`` (radii, member offsets,
        mass x factor^3, inertia x factor^5); contact histories are kept.  Used for growth
        compaction (YADE's radius expansion)."""
        if not (np.isfinite(factor) and factor > 0):
            raise ValueError(f"scale factor {factor} must be > 0")
        self._ensure_ready()
        B, M = self.B, self.M
        M.rad[:] *= factor
        M.pb[:] *= factor
        M.lever[:] *= factor
        B.m[:] *= factor ** 3
        B.I[:] *= factor ** 5
        B.L[:] *= factor ** 5
        if not self._spheres_only:
            M.x[:] = B.x[M.body] + M.lever
        self._r_max *= factor
        if factor > 1 and self.walls:
            self._build_geometry({"WS": self.WS})  # wall grids were built for the old r_max
        self._rebuild()

    def _append_bodies(self, x, v, w, q, m, I, flag, off, rad, mat):
        n = len(x)
        v = np.zeros((n, 3)) if v is None else np.broadcast_to(np.asarray(v, float), (n, 3))
        w = np.zeros((n, 3)) if w is None else np.broadcast_to(np.asarray(w, float), (n, 3))
        if self._ready:
            self._pull_state()
        first = sum(len(a) for a in self._b["x"]) if self._b["x"] else 0
        first = int(sum(a.shape[0] for a in self._b["x"]))
        for key, val in (("x", x), ("v", v), ("q", q), ("w", w), ("m", m), ("I", I), ("flag", flag),
                         ("nmem", np.full(n, off.shape[1]))):
            self._b[key].append(np.array(val))
        self._mem["pb"].append(off.reshape(-1, 3).copy())
        self._mem["rad"].append(rad.reshape(-1).copy())
        self._mem["mat"].append(np.asarray(mat, np.int64).reshape(-1))
        self._ready = False
        return np.arange(first, first + n)

    def add_wall(self, name: str, geometry: Plane | TriangleMesh, material=0, velocity=(0, 0, 0),
                 radius_factor=None, origin=None) -> int:
        """Add a plane or triangle-mesh wall (wall frame = its geometry at zero displacement)."""
        self._check_material(material)
        if not isinstance(geometry, (Plane, TriangleMesh)):
            raise ValueError("wall geometry must be a dem.walls.Plane or dem.walls.TriangleMesh")
        if any(w.name == name for w in self.walls):
            raise ValueError(f"a wall named {name!r} already exists")
        rf = self.contact.wall_radius_factor if radius_factor is None else float(radius_factor)
        if origin is None:
            origin = geometry.point if isinstance(geometry, Plane) else geometry.vertices.mean(0)
        wall = Wall(name, geometry, int(material), np.asarray(velocity, float).reshape(3).copy(),
                    rf, np.asarray(origin, float).reshape(3).copy())
        if self._ready:
            self._pull_state()
        self.walls.append(wall)
        self._ready = False
        self._geom_ready = False
        return len(self.walls) - 1

    def wall_id(self, name: str) -> int:
        for i, w in enumerate(self.walls):
            if w.name == name:
                return i
        raise ValueError(f"no wall named {name!r} (have {[w.name for w in self.walls]})")

    def set_material(self, material: int, **changes):
        """Change material properties between runs (e.g. the reduced friction of specimen
        preparation): ``set_material(g, friction_deg=5.0, rolling=False)``.  Contact
        histories are kept; stiffness changes apply to the next force evaluation."""
        from dataclasses import replace

        self._check_material(material)
        self.materials[material] = replace(self.materials[material], **changes)
        if self._ready:
            self._build_contact_tables()

    def _build_contact_tables(self):
        from .state import Contact

        E = np.array([m.E_c for m in self.materials])
        nu = np.array([m.nu_c for m in self.materials])
        phi = np.array([m.friction_deg for m in self.materials])
        tanphi = np.tan(np.radians(np.minimum(phi[:, None], phi[None, :])))
        rolling = np.array([m.rolling for m in self.materials])
        roll_on = rolling[:, None] & rolling[None, :]
        beta = np.array([m.beta for m in self.materials], float)
        eta = np.array([m.eta for m in self.materials], float)
        cm = self.contact
        has_roll = bool(roll_on.any())
        if self._ready and has_roll and self.P.mr.shape[0] != self.P.fs.shape[0]:
            self.P = self.P._replace(mr=np.zeros_like(self.P.fs))  # start tracking moments
        self.C = Contact(E, nu, tanphi, roll_on, beta, eta, 1 if cm.stiffness == "constant" else 0,
                         float(cm.kn), float(cm.ks), bool(cm.reproject),
                         has_roll or (self._ready and self.P.mr.shape[0] == self.P.fs.shape[0]
                                      and self.P.mr.shape[0] > 0))

    def set_damping(self, damping: float):
        """Cundall damping alpha_d for the following steps."""
        if not 0.0 <= damping < 1.0:
            raise ValueError(f"damping alpha_d = {damping} must be in [0, 1)")
        self.damping = float(damping)
        if self._ready:
            self.S = self.S._replace(damping=self.damping)

    def unbalanced_force(self) -> float:
        """YADE's unbalanced-force ratio: mean |F + m g| over free bodies / mean |contact force|."""
        self._ensure_ready()
        B = self.B
        free = (B.flag & 2) == 0
        res = np.linalg.norm(B.F[free] + B.m[free, None] * self.gravity, axis=1).mean() if free.any() else 0.0
        cs = self.contacts()
        mags = np.concatenate([np.linalg.norm(cs.force, axis=1), np.linalg.norm(cs.w_force, axis=1)])
        return float(res / mags.mean()) if len(mags) and mags.mean() > 0 else float("inf")

    # ------------------------------------------------------------------ wall control
    def set_wall_velocity(self, wall: int, velocity):
        """Prescribed wall velocity (m/s); a servo still overrides its own direction."""
        self.walls[wall].velocity = np.asarray(velocity, float).reshape(3).copy()
        if self._ready:
            self.WS.vel_presc[wall] = self.walls[wall].velocity
            self.WS.vel[wall] = self.walls[wall].velocity

    def set_servo(self, wall: int, direction, target_force: float, gain: float = 0.3,
                  vmax: float = 0.1):
        """Hold the grains' force on ``wall`` along ``direction`` at ``target_force`` N.

        v = clip(gain (F - F*) / (K_w dt), +-vmax) along ``direction`` (the direction
        in which the grains push the wall; v > 0 moves it away when overloaded).
        ``direction = (0, 0, 0)`` switches the servo off.
        """
        d = np.asarray(direction, float).reshape(3)
        nd = np.linalg.norm(d)
        if nd > 0:
            d = d / nd
        if not (np.isfinite(gain) and 0 < gain <= 1):
            raise ValueError(f"servo gain {gain} must be in (0, 1]")
        if not (np.isfinite(vmax) and vmax > 0):
            raise ValueError(f"servo vmax {vmax} m/s must be > 0")
        w = self.walls[wall]
        w.servo_dir, w.servo_target, w.servo_gain, w.servo_vmax = d, float(target_force), float(gain), float(vmax)
        if self._ready:
            self.WS.servo_dir[wall] = d
            self.WS.servo_target[wall] = w.servo_target
            self.WS.servo_gain[wall] = w.servo_gain
            self.WS.servo_vmax[wall] = w.servo_vmax

    def move_wall(self, wall: int, displacement):
        """Displace a wall (m), e.g. to place it before a stage; its history is kept."""
        self._ensure_ready()
        self.WS.disp[wall] += np.asarray(displacement, float).reshape(3)
        self._rebuild()

    def wall_displacement(self, wall: int) -> np.ndarray:
        self._ensure_ready()
        return self.WS.disp[wall].copy()

    def wall_force(self, wall: int) -> np.ndarray:
        """Force (N) exerted by the grains on the wall during the last step."""
        self._ensure_ready()
        return self.WS.force[wall].copy()

    def mean_wall_forces(self, reset: bool = True) -> np.ndarray:
        """Forces (Nw, 3) of the grains on the walls averaged over the steps since the last
        reset (the instantaneous force if no step was run)."""
        self._ensure_ready()
        WS = self.WS
        n = WS.n_sum[0]
        out = WS.force_sum / n if n > 0 else WS.force.copy()
        if reset:
            WS.force_sum[:] = 0.0
            WS.n_sum[0] = 0.0
        return out[:len(self.walls)].copy()

    def wall_torque(self, wall: int) -> np.ndarray:
        """Torque (N m) of the grains' forces about the wall's origin (+ displacement)."""
        self._ensure_ready()
        return self.WS.torque[wall].copy()

    def wall_stiffness(self, wall: int) -> float:
        """Sum of the normal stiffnesses of the wall's contacts (N/m) in the last step."""
        self._ensure_ready()
        return float(self.WS.kn_sum[wall])

    # ------------------------------------------------------------------ properties
    @property
    def n_bodies(self) -> int:
        return int(sum(a.shape[0] for a in self._b["x"])) if not self._ready else self.B.x.shape[0]

    @property
    def n_members(self) -> int:
        return int(sum(a.shape[0] for a in self._mem["rad"])) if not self._ready else self.M.x.shape[0]

    @property
    def dt(self) -> float:
        self._ensure_ready()
        return self.S.dt

    def set_time_step(self, dt: float) -> None:
        """Change the time step (s) of a running system; 0 < dt <= the critical estimate."""
        self._ensure_ready()
        dtp = self.critical_time_step()
        if not (math.isfinite(dt) and 0 < dt <= dtp * (1 + 1e-12)):
            raise ValueError(f"time step dt = {dt:.4g} s must be in (0, {dtp:.4g}] s (P-wave estimate)")
        self._dt_user = float(dt)
        self.S = self.S._replace(dt=float(dt), vmax=_runaway_speed(float(self.M.rad.min()), dt))

    def critical_time_step(self) -> float:
        """P-wave time-step estimate dt_p (s), YADE's PWaveTimeStep.

        Radius law: dt_p = min over member spheres r sqrt(rho/E_c).  Constant stiffness:
        the same expression with E_c replaced by k_n/r, i.e. sqrt(3 m/(4 pi k_n)).
        """
        rad = np.concatenate(self._mem["rad"]) if not self._ready else self.M.rad
        mat = np.concatenate(self._mem["mat"]) if not self._ready else self.M.mat
        if len(rad) == 0:
            raise ValueError("no particles: add spheres or clumps before running")
        rho = np.array([m.density for m in self.materials])[mat]
        if self.contact.stiffness == "constant":
            return float(np.min(np.sqrt(rho * rad ** 3 / self.contact.kn)))
        E = np.array([m.E_c for m in self.materials])[mat]
        return float(np.min(rad * np.sqrt(rho / E)))

    # ------------------------------------------------------------------ finalize
    _RUNTIME = ("B", "M", "P", "G", "WS", "WR", "WK", "C", "S", "BUF")

    def __getattr__(self, name):
        # runtime arrays exist after finalization; build them on first access
        if name in System._RUNTIME and not self.__dict__.get("_ready", True):
            self._finalize()
            return self.__dict__[name]
        raise AttributeError(name)

    def _ensure_ready(self):
        if not self._ready:
            self._finalize()

    def _pull_state(self):
        """Copy the runtime arrays back into the build lists (before adding particles)."""
        B, M = self.B, self.M
        self._b = {"x": [B.x.copy()], "v": [B.v.copy()], "q": [B.q.copy()], "w": [B.w.copy()],
                   "m": [B.m.copy()], "I": [B.I.copy()], "flag": [B.flag.copy()],
                   "nmem": [np.diff(B.first)]}
        self._mem = {"pb": [M.pb.copy()], "rad": [M.rad.copy()], "mat": [M.mat.copy()]}
        self._keep = dict(theta=B.theta.copy(), u=B.u.copy(), L=B.L.copy(), P=self.P, WR=self.WR,
                          WS=self.WS, x0=M.x0.copy())

    def _finalize(self):
        from .state import Bodies, Buffers, Contact, Members, Scalars, WallScratch

        if not self.materials:
            raise ValueError("no materials: call add_material first")
        if not self._b["x"]:
            raise ValueError("no particles: add spheres or clumps before running")
        keep = getattr(self, "_keep", None)
        self._keep = None
        bx = np.ascontiguousarray(np.concatenate(self._b["x"]))
        nb = len(bx)
        nmem = np.concatenate(self._b["nmem"]).astype(np.int64)
        first = np.concatenate([[0], np.cumsum(nmem)]).astype(np.int64)
        body = np.repeat(np.arange(nb), nmem)
        bq = np.ascontiguousarray(np.concatenate(self._b["q"]))
        bI = np.ascontiguousarray(np.concatenate(self._b["I"]))
        bw = np.ascontiguousarray(np.concatenate(self._b["w"]))
        flag = np.concatenate(self._b["flag"]).astype(np.int64)
        pb = np.ascontiguousarray(np.concatenate(self._mem["pb"]))
        rad = np.ascontiguousarray(np.concatenate(self._mem["rad"]))
        mat = np.concatenate(self._mem["mat"]).astype(np.int64)
        lever = _rotate(bq[body], pb)
        bL = np.zeros((nb, 3))
        asph = (flag & 1) == 1
        if np.any(asph):
            Rm = _rotmat(bq[asph])
            wb = np.einsum("nji,nj->ni", Rm, bw[asph]) * bI[asph]
            bL[asph] = np.einsum("nij,nj->ni", Rm, wb)
        theta = np.zeros((nb, 3))
        disp = np.zeros((nb, 3))
        if keep is not None:
            nold = keep["theta"].shape[0]
            theta[:nold] = keep["theta"]
            disp[:nold] = keep["u"]
            bL[:nold] = keep["L"]
        self.B = Bodies(bx, np.ascontiguousarray(np.concatenate(self._b["v"])), bq, bw, bL,
                        np.concatenate(self._b["m"]).astype(float), bI, flag, first, theta, disp,
                        np.zeros((nb, 3)), np.zeros((nb, 3)))
        mx = bx[body] + lever
        x0 = mx.copy()
        mvel = self.B.v[body] + np.cross(bw[body], lever)
        self.M = Members(mx, lever, pb, rad, body.astype(np.int64), mat, x0, np.ascontiguousarray(mvel),
                         np.ascontiguousarray(bw[body]))
        self._alias_members()
        # materials
        self._ready = False
        self._build_contact_tables()
        # scalars
        r_min, r_max = float(rad.min()), float(rad.max())
        skin = self._skin_user if self._skin_user is not None else 0.5 * r_min
        dtp = self.critical_time_step()
        dt = self._dt_user if self._dt_user is not None else self.dt_safety * dtp
        if dt > dtp * (1 + 1e-12):
            raise ValueError(f"time step dt = {dt:.4g} s exceeds the critical estimate "
                             f"dt_p = {dtp:.4g} s (P-wave, r_min = {r_min:.4g} m); "
                             f"use dt <= {dtp:.4g} s, typically 0.5 dt_p")
        for d in range(3):
            L = self.period[d]
            if L > 0 and L < 2.0 * (2.0 * r_max + skin):
                raise ValueError(f"periodic length {'xyz'[d]} = {L:.4g} m is too short: it must "
                                 f"exceed 2 (2 r_max + skin) = {2 * (2 * r_max + skin):.4g} m")
        vmax = _runaway_speed(r_min, dt)
        self.S = Scalars(float(skin), float(dt), self.period.copy(), self.gravity.copy(),
                         self.damping, self.mass_scale, float(vmax), bool(self._spheres_only))
        nch = self.threads
        self.BUF = Buffers(np.zeros((nch, len(rad), 3)), np.zeros((nch, len(rad), 3)),
                           np.zeros(nb), np.zeros(nb, np.int64))
        self._r_max = r_max
        self._build_geometry(keep)
        from .kernels.walls import MAXC

        nw = max(len(self.walls), 1)
        self.WK = WallScratch(np.zeros((nch, MAXC), np.int64), np.zeros((nch, MAXC, 4), np.int64),
                              np.zeros((nch, MAXC, 8)), np.zeros((nch, SLOTS), np.int64),
                              np.zeros((nch, nw, 3)), np.zeros((nch, nw, 3)), np.zeros((nch, nw)),
                              np.zeros((nch, nw)), np.zeros(nch, np.int64))
        self._ready = True
        self._init_pairs(keep)
        if keep is not None:
            self.M.x0[:len(keep["x0"])] = keep["x0"]
        self._rebuild()

    def _alias_members(self):
        """Spheres only: let the member arrays x, v, w be the body arrays (no copies per step)."""
        B, M = self.B, self.M
        self._spheres_only = bool(len(M.rad) == len(B.m) and np.all(B.flag & 1 == 0)
                                  and np.all(M.lever == 0))
        if self._spheres_only:
            self.M = M._replace(x=B.x, v=B.v, w=B.w)

    def _build_geometry(self, keep):
        from .state import Geometry, WallState

        nw = len(self.walls)
        pl_p0, pl_n, pl_wall = [], [], []
        tr_v, tr_wall, tr_base = [], [], []
        tb_e, tb_v, e_t, vd_s, vd_d, feat_wall_f, feat_wall_e, feat_wall_v = ([] for _ in range(8))
        grids = []
        nb_off = ne_off = nv_off = 0
        reach = self._r_max + self.S.skin
        margin = reach
        h = max(2.0 * self._r_max + (self.S.skin), 1e-300)
        for wi, w in enumerate(self.walls):
            g = w.geometry
            if isinstance(g, Plane):
                pl_p0.append(g.point)
                pl_n.append(g.normal)
                pl_wall.append(wi)
                grids.append(None)
                continue
            top = mesh_topology(g, self.period)
            tri, base = tile_mesh(g, self.period, reach)
            tr_v.append(tri)
            tr_wall.append(np.full(len(tri), wi))
            tr_base.append(base + nb_off)
            tb_e.append(top.tri_edges + ne_off)
            tb_v.append(top.tri_verts + nv_off)
            e_t.append(top.edge_t)
            vd_s.append(top.vd_start[:-1] + sum(len(a) for a in vd_d))
            vd_d.append(top.vd_dir)
            feat_wall_f.append(np.full(len(g.faces), wi))
            feat_wall_e.append(np.full(len(top.edge_tris), wi))
            feat_wall_v.append(np.full(top.n_verts, wi))
            grids.append(triangle_grid(tri, self.period, margin, h))
            nb_off += len(g.faces)
            ne_off += len(top.edge_tris)
            nv_off += top.n_verts

        def cat(lst, shape, dtype=float):
            if not lst:
                return np.zeros(shape, dtype)
            return np.ascontiguousarray(np.concatenate([np.reshape(a, (-1,) + shape[1:]) for a in lst])
                                        .astype(dtype))

        tri_all = cat(tr_v, (0, 9))
        if len(tri_all):
            a, b, c = tri_all[:, 0:3], tri_all[:, 3:6], tri_all[:, 6:9]
            nrm = np.cross(b - a, c - a)
            nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        else:
            nrm = np.zeros((0, 3))
        n_vd = sum(len(a) for a in vd_d)
        vd_start = np.concatenate(vd_s + [[n_vd]]).astype(np.int64) if vd_d else np.zeros(1, np.int64)
        feat_wall = np.concatenate([np.asarray(pl_wall, np.int64)]
                                   + [np.concatenate(x) if x else np.zeros(0, np.int64)
                                      for x in (feat_wall_f, feat_wall_e, feat_wall_v)]).astype(np.int64)
        tg_origin = np.zeros((nw, 3))
        tg_size = np.ones((nw, 3))
        tg_n = np.zeros((nw, 3), np.int64)
        tg_off = np.zeros(nw, np.int64)
        cstart, ctri = [np.zeros(1, np.int64)], []
        tri_offset = 0  # index of the wall's first tiled triangle in tri_all
        cell_total = 0
        entries = 0
        k = 0
        for wi, gr in enumerate(grids):
            if gr is None:
                continue
            lo, size, n, start, tris = gr
            tg_origin[wi], tg_size[wi], tg_n[wi] = lo, size, n
            tg_off[wi] = cell_total
            cstart.append(start[1:] + entries)
            ctri.append(tris + tri_offset)
            entries += len(tris)
            cell_total += int(np.prod(n))
            tri_offset += len(tr_v[k])
            k += 1
        ctri_fixed = ctri
        self.G = Geometry(cat(pl_p0, (0, 3)), cat(pl_n, (0, 3)), cat(pl_wall, (0,), np.int64),
                          tri_all, np.ascontiguousarray(nrm), cat(tr_wall, (0,), np.int64),
                          cat(tr_base, (0,), np.int64), cat(tb_e, (0, 3), np.int64),
                          cat(tb_v, (0, 3), np.int64), cat(e_t, (0, 6)),
                          vd_start, cat(vd_d, (0, 3)),
                          np.ascontiguousarray(feat_wall if len(feat_wall) else np.zeros(1, np.int64)),
                          tg_origin, tg_size, tg_n, tg_off,
                          np.ascontiguousarray(np.concatenate(cstart)).astype(np.int64),
                          cat(ctri_fixed, (0,), np.int64))
        nw1 = max(nw, 1)
        z3 = lambda: np.zeros((nw1, 3))  # noqa: E731
        WS = WallState(z3(), z3(), z3(), z3(), np.zeros(nw1, np.int64), np.ones(nw1), z3(), z3(), z3(),
                       np.zeros(nw1), np.zeros(nw1), z3(), np.zeros(nw1), np.zeros(nw1), np.zeros(nw1),
                       z3(), np.zeros(1))
        for wi, w in enumerate(self.walls):
            WS.vel[wi] = w.velocity
            WS.vel_presc[wi] = w.velocity
            WS.mat[wi] = w.material
            WS.radf[wi] = w.radius_factor
            WS.origin[wi] = w.origin
            WS.servo_dir[wi] = w.servo_dir
            WS.servo_target[wi] = w.servo_target
            WS.servo_gain[wi] = w.servo_gain
            WS.servo_vmax[wi] = w.servo_vmax
        if keep is not None and keep["WS"] is not None:
            old = keep["WS"]
            n_old = min(len(old.disp), nw)
            for name in ("disp", "disp0", "vel", "force", "torque", "kn_sum", "ncontact", "force_sum",
                         "n_sum"):
                getattr(WS, name)[:n_old] = getattr(old, name)[:n_old]
        self.WS = WS
        self._geom_ready = True

    def _init_pairs(self, keep):
        from .state import Pairs, WallRows

        nmem = len(self.M.rad)
        nroll = 0 if not self.C.has_roll else 0
        if keep is not None:
            self.P = keep["P"]
            old_n = self.P.row_start.shape[0] - 1
            if old_n < nmem:  # extend rows for the new members
                rs = np.concatenate([self.P.row_start, np.full(nmem - old_n, self.P.row_start[-1])])
                mr = self.P.mr if (self.P.mr.shape[0] == self.P.fs.shape[0]) == self.C.has_roll \
                    else np.zeros((len(self.P.pj) if self.C.has_roll else 0, 3))
                self.P = Pairs(self.P.chunk_rows, rs, self.P.pj, self.P.state, self.P.fs, self.P.n, mr)
            self.WR = keep["WR"]
        else:
            self.P = Pairs(np.zeros(2, np.int64), np.zeros(nmem + 1, np.int64), np.zeros(0, np.int64),
                           np.zeros(0, np.uint8), np.zeros((0, 3)), np.zeros((0, 3)),
                           np.zeros((nroll, 3)))
            self.WR = WallRows(np.zeros(2, np.int64), np.zeros(0, np.int64), np.zeros(1, np.int64),
                               np.zeros(0, np.int64), np.zeros((0, SLOTS), np.int64),
                               np.zeros((0, SLOTS, 16)))

    # ------------------------------------------------------------------ neighbours
    def _chunks(self, start):
        """Split CSR rows into self.threads contiguous chunks of about equal entries."""
        total = start[-1]
        targets = total * np.arange(self.threads + 1) / self.threads
        cuts = np.searchsorted(start, targets, side="left")
        cuts[0], cuts[-1] = 0, len(start) - 1
        return np.ascontiguousarray(np.maximum.accumulate(cuts).astype(np.int64))

    def _rebuild(self):
        from .kernels.neighbours import build_pairs, merge_history
        from .kernels.walls import remap_slots, wall_candidates
        from .state import Pairs, WallRows

        M, S = self.M, self.S
        h = 2.0 * self._r_max + S.skin
        row_start, pj = build_pairs(M.x, M.rad, M.body, S.period, S.skin, h)
        P = len(pj)
        state = np.zeros(P, np.uint8)
        fs = np.zeros((P, 3))
        n = np.zeros((P, 3))
        mr = np.zeros((P if self.C.has_roll else 0, 3))
        old = self.P
        if len(old.pj):
            omr = old.mr if old.mr.shape[0] == old.fs.shape[0] else np.zeros((0, 3))
            lost = merge_history(old.row_start, old.pj, old.state, old.fs, old.n, omr,
                                 row_start, pj, state, fs, n, mr)
            if lost:
                import warnings

                warnings.warn(f"step {self.step}: {lost} active contacts missing from the rebuilt "
                              "neighbour list (skin too small for the motion)")
        self.P = Pairs(self._chunks(row_start), row_start, pj, state, fs, n, mr)
        G = self.G
        rows, start, feat = wall_candidates(M.x, M.rad, S.period, S.skin, G.pl_p0, G.pl_n, G.pl_wall,
                                            G.tr_v, G.tr_wall, G.tg_origin, G.tg_size, G.tg_n,
                                            G.tg_off, G.tg_cstart, G.tg_tri, self.WS.disp)
        key = np.full((len(rows), SLOTS), -1, np.int64)
        rec = np.zeros((len(rows), SLOTS, 16))
        if len(self.WR.rows):
            remap_slots(self.WR.rows, self.WR.key, self.WR.rec, rows, key, rec)
        self.WR = WallRows(self._chunks(start), rows, start, feat, key, rec)
        M.x0[:] = M.x
        self.WS.disp0[:] = self.WS.disp
        self.n_rebuilds += 1

    # ------------------------------------------------------------------ running
    def run(self, nsteps: int, callback=None, every: int = 0, progress=None):
        """Advance ``nsteps`` steps; ``callback(system)`` every ``every`` steps.

        A callback may return True to stop early.  On non-finite or runaway motion
        (a body faster than 0.1 r_min/dt) the state at the last chunk boundary is
        saved to ``failed_state.npz`` in the current directory (or ``self.fail_path``)
        and :class:`SimulationError` is raised with the step number.
        """
        import numba

        from .kernels.step import BAD, OVERFLOW, REBUILD, run_steps

        nsteps = int(nsteps)
        if nsteps < 0:
            raise ValueError(f"nsteps = {nsteps} must be >= 0")
        self._ensure_ready()
        numba.set_num_threads(self.threads)
        clock = np.array([self.time, float(self.step)])
        remaining = nsteps
        chunk = 2000
        while remaining > 0:
            n = min(remaining, chunk)
            if every:
                n = min(n, every - self.step % every)
            snap = self.state_dict(light=True)
            status, done = run_steps(n, self.B, self.M, self.P, self.G, self.WS, self.WR, self.WK,
                                     self.C, self.S, self.BUF, clock)
            self.time, self.step = float(clock[0]), int(round(clock[1]))
            remaining -= done
            if progress is not None:
                progress(done)
            if status == REBUILD:
                self._rebuild()
            elif status in (BAD, OVERFLOW):
                path = getattr(self, "fail_path", "failed_state.npz")
                self._save_dict(snap, path)
                what = ("a body's velocity became non-finite or exceeded 0.1 r_min/dt "
                        f"({self.S.vmax:.3g} m/s)" if status == BAD else
                        "too many simultaneous wall contacts for one sphere (slot overflow)")
                raise SimulationError(f"step {self.step}: {what}; last good state (step "
                                      f"{snap['step']}) saved to {path}", self.step, path)
            if every and callback is not None and self.step % every == 0:
                if callback(self):
                    break

    # ------------------------------------------------------------------ diagnostics
    def kinetic_energy(self) -> float:
        """Translational + rotational kinetic energy (J) with the true masses (half-step velocities)."""
        self._ensure_ready()
        B = self.B
        ke = 0.5 * np.sum(B.m * np.sum(B.v ** 2, axis=1))
        sph = (B.flag & 1) == 0
        ke += 0.5 * np.sum(B.I[sph, 0] * np.sum(B.w[sph] ** 2, axis=1))
        if np.any(~sph):
            wb = _rotate(_conj(B.q[~sph]), B.w[~sph])
            ke += 0.5 * np.sum(B.I[~sph] * wb ** 2)
        return float(ke)

    def elastic_energy(self) -> float:
        """Elastic energy (J) stored in contacts: F_n^2/2K_n + |F_s|^2/2K_s (+ |M|^2/2K_r)."""
        from .kernels.diagnostics import elastic_energy

        self._ensure_ready()
        return float(elastic_energy(self.P.row_start, self.P.pj, self.P.state, self.P.fs, self.P.mr,
                                    self.M.x, self.M.rad, self.M.mat, self.C.E, self.C.nu,
                                    self.C.roll_on, self.C.roll_beta, self.S.period,
                                    self.C.stiff_mode, self.C.kn, self.C.ks,
                                    self.WR.rows, self.WR.key, self.WR.rec, self.G.feat_wall,
                                    self.WS.mat, self.WS.radf))

    def contacts(self):
        """Active contacts as a :class:`dem.contacts.ContactSet` (forces on the second body)."""
        from .contacts import collect

        self._ensure_ready()
        return collect(self)

    # ------------------------------------------------------------------ save / load
    def state_dict(self, light=False) -> dict:
        """All arrays and settings needed to continue the run exactly (numpy only)."""
        self._ensure_ready()
        d = {"schema": STATE_SCHEMA, "time": self.time, "step": self.step}
        for group in ("B", "M", "P", "WS", "WR"):
            nt = getattr(self, group)
            for name in nt._fields:
                if name in ("chunk_rows", "chunk_r"):
                    continue
                d[f"{group}.{name}"] = getattr(nt, name).copy()
        if not light:
            d["config"] = json.dumps(self.config())
            for wi, w in enumerate(self.walls):
                g = w.geometry
                if isinstance(g, Plane):
                    d[f"wall{wi}.point"], d[f"wall{wi}.normal"] = g.point, g.normal
                else:
                    d[f"wall{wi}.vertices"], d[f"wall{wi}.faces"] = g.vertices, g.faces
        return d

    def config(self) -> dict:
        """Resolved configuration (JSON-able)."""
        self._ensure_ready()
        return {"period": self.period.tolist(), "gravity": self.gravity.tolist(),
                "damping": self.damping, "dt": self.S.dt, "dt_critical": self.critical_time_step(),
                "skin": self.S.skin, "mass_scale": self.mass_scale, "threads": self.threads,
                "contact": asdict(self.contact),
                "materials": [m.to_dict() for m in self.materials],
                "walls": [{"name": w.name, "kind": type(w.geometry).__name__, "material": w.material,
                           "velocity": w.velocity.tolist(), "radius_factor": w.radius_factor,
                           "origin": w.origin.tolist(), "servo_dir": np.asarray(w.servo_dir).tolist(),
                           "servo_target": w.servo_target, "servo_gain": w.servo_gain,
                           "servo_vmax": w.servo_vmax} for w in self.walls],
                "n_bodies": self.n_bodies, "n_members": self.n_members}

    def _save_dict(self, d, path):
        import os
        import tempfile

        if "config" not in d:
            full = self.state_dict()
            full.update({k: v for k, v in d.items()})
            d = full
        folder = os.path.dirname(os.path.abspath(path))
        os.makedirs(folder, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, suffix=".npz.tmp")
        os.close(fd)
        try:
            with open(tmp, "wb") as f:
                np.savez(f, **{k: np.asarray(v) for k, v in d.items()})
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.remove(tmp)

    def save(self, path, extra: dict | None = None):
        """Save the complete state (atomic write, numpy .npz, no pickle).

        ``extra``: arrays of the caller (e.g. a scenario's per-grain bookkeeping) stored in
        the same file, so that they are never out of step with the engine state; read them
        back with :meth:`load_extra`."""
        d = self.state_dict()
        d.update({f"extra.{k}": np.asarray(v) for k, v in (extra or {}).items()})
        self._save_dict(d, path)

    @staticmethod
    def load_extra(path) -> dict:
        """The ``extra`` arrays saved with :meth:`save` (empty for files without any)."""
        with np.load(path, allow_pickle=False) as z:
            return {k[6:]: z[k] for k in z.files if k.startswith("extra.")}

    @classmethod
    def load(cls, path, threads=None) -> "System":
        """Load a state written by :meth:`save`; continuing it reproduces the original run."""
        from .state import Bodies, Members, Pairs, WallRows, WallState

        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
        if int(d["schema"]) > STATE_SCHEMA:
            raise ValueError(f"{path}: state schema {int(d['schema'])} is newer than this "
                             f"version supports ({STATE_SCHEMA})")
        cfg = json.loads(str(d["config"]))
        s = cls(period=cfg["period"], gravity=cfg["gravity"], damping=cfg["damping"], dt=cfg["dt"],
                contact=ContactModel(**cfg["contact"]), skin=cfg["skin"],
                mass_scale=cfg["mass_scale"], threads=threads or cfg["threads"])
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
        s._finalize()
        s.B = Bodies(**{n: np.ascontiguousarray(B[n]) for n in Bodies._fields})
        s.M = Members(**{n: np.ascontiguousarray(M[n]) for n in Members._fields})
        s._alias_members()
        WS = {n: d[f"WS.{n}"] for n in WallState._fields}
        s.WS = WallState(**{n: np.ascontiguousarray(WS[n]) for n in WallState._fields})
        Pd = {n: d[f"P.{n}"] for n in Pairs._fields if n != "chunk_rows"}
        s.P = Pairs(s._chunks(Pd["row_start"]), **{n: np.ascontiguousarray(v) for n, v in Pd.items()})
        Wd = {n: d[f"WR.{n}"] for n in WallRows._fields if n != "chunk_r"}
        s.WR = WallRows(s._chunks(Wd["start"]), **{n: np.ascontiguousarray(v) for n, v in Wd.items()})
        s.time, s.step = float(d["time"]), int(d["step"])
        return s


# ---------------------------------------------------------------------- helpers
def _runaway_speed(r_min: float, dt: float) -> float:
    """A body faster than this (0.1 r_min per step) stops the run as a runaway."""
    return 0.1 * r_min / float(dt)


def random_quaternions(n, rng) -> np.ndarray:
    """n uniformly distributed unit quaternions (Shoemake 1992)."""
    u1, u2, u3 = rng.random((3, n))
    a, b = np.sqrt(1 - u1), np.sqrt(u1)
    return np.stack([a * np.sin(2 * np.pi * u2), a * np.cos(2 * np.pi * u2),
                     b * np.sin(2 * np.pi * u3), b * np.cos(2 * np.pi * u3)], axis=1)


def _conj(q):
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def _rotmat(q):
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def _rotate(q, v):
    """R(q) v for arrays q (N,4), v (N,3)."""
    return np.einsum("nij,nj->ni", _rotmat(q), v)


def timestamp() -> str:
    return _time.strftime("%Y-%m-%dT%H:%M:%S")
