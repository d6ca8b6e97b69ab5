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

import numpy as np

from . import builder, engine, servo
from . import io as dio
from .engine import SimulationError
from .materials import ContactModel, Material
from .quat import random_quaternions
from .walls import Wall

__all__ = ["System", "SimulationError", "random_quaternions"]

#: default of ``System.fail_path``: the last good state of a failed run, in the working directory
DEFAULT_FAIL_PATH = "failed_state.npz"


class System:
    """Spheres, clumps and walls integrated together (a sphere is a one-member body).

    Parameters
    ----------
    period : (Lx, Ly, Lz) periodic lengths in m (0 = not periodic).
    gravity : m/s^2.
    damping : Cundall local damping alpha_d (eq 5), 0 <= alpha_d < 1.
    dt : time step in s (default ``dt_safety`` x P-wave estimate at the first run).
    contact : :class:`ContactModel` (stiffness law, wall convention).
    skin : Verlet skin in m (default ``builder.SKIN_FRACTION`` r_min = 0.5 r_min, YADE's verletDist).
    mass_scale : density-scaling factor s (inertia x s, weight unchanged).
    threads : numba threads (default: all); also the number of force-buffer chunks,
              so a run is reproducible for a fixed thread count.
    domain : optional ((xlo, ylo, zlo), (xhi, yhi, zhi)) box particles must start in
             (non-periodic axes only).
    sphere_orientation : integrate the orientation quaternion ``B.q`` of spherical bodies
             (YADE does; LAMMPS' ``nve/sphere`` does not).  Off by default: nothing reads it
             (contacts, rolling resistance, walls and the measurements use the spin ``B.w``
             and the accumulated rotation ``B.theta``), and it is 40 % of a sphere's
             integration (docs/engine.md).  Clump orientations are always integrated.

    After :meth:`finalize` (called by :meth:`run` and every method that needs it) the
    runtime arrays of :mod:`dem.state` are attributes: ``B`` bodies, ``M`` members, ``P``
    pairs, ``G`` wall geometry, ``WS`` wall state, ``WR`` wall rows, ``WK``/``BUF`` scratch,
    ``C`` contact tables, ``S`` scalars.  The methods are the functions of
    :mod:`dem.builder` (particles, walls, finalize), :mod:`dem.engine` (running, time step,
    diagnostics), :mod:`dem.servo` (wall control and loads) and :mod:`dem.io` (checkpoints).
    """

    def __init__(self, period=(0.0, 0.0, 0.0), gravity=(0.0, 0.0, -9.81), damping=0.08,
                 dt=None, dt_safety=0.5, contact: ContactModel | None = None, skin=None,
                 mass_scale=1.0, threads=None, domain=None, sphere_orientation=False):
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
        #: where a failed run saves its last good state (relative to the working directory)
        self.fail_path = DEFAULT_FAIL_PATH
        # build-phase arrays (bodies and members), grown by add_*; see dem.builder
        self._b, self._mem = builder.empty_lists()
        self._keep = None  # runtime state kept while particles are added to a finalized system
        self._templates = {}  # clump templates in their principal frame, by shape
        self._ready = False  # runtime arrays up to date (builder.finalize)
        builder.set_sphere_orientation(self, sphere_orientation)

    n_bodies = property(builder.n_bodies)
    n_members = property(builder.n_members)
    dt = property(engine.time_step)
    load_extra = staticmethod(dio.load_extra)

    @classmethod
    def load(cls, path, threads=None) -> "System":
        """Load a state written by :meth:`save`; continuing it reproduces the original run."""
        return builder.from_state(cls, dio.read_state(path), threads)


#: The methods of :class:`System`, by the module that implements them (method name, or
#: (method name, function name) where they differ); each function's docstring is the
#: method's documentation (``help(System.add_spheres)``).
METHODS = {
    builder: ("add_material", "add_spheres", "add_bodies", "add_clumps", "add_wall", "wall_id",
              "set_material", "set_contact", "set_sphere_orientation", "set_kinematic", "set_velocities", "scale_particles", "finalize"),
    engine: ("run", "set_time_step", "critical_time_step", "set_damping", "kinetic_energy",
             "elastic_energy", "contacts", "unbalanced_force"),
    servo: ("set_wall_velocity", "set_servo", "move_wall", "wall_displacement", "wall_force",
            "mean_wall_forces", "wall_torque", "wall_stiffness"),
    dio: ("state_dict", ("config", "system_config"), ("save", "save_system")),
}
for _module, _names in METHODS.items():
    for _entry in _names:
        _method, _func = (_entry, _entry) if isinstance(_entry, str) else _entry
        setattr(System, _method, getattr(_module, _func))
del _module, _names, _entry, _method, _func
