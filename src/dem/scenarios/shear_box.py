"""The direct interface shear test of the paper (section 4.1, Fig. 6).

Dense sand (clumps or spheres with contact moments) under constant normal stress
sigma_n is sheared along a fixed saw-tooth wall of normalized roughness
R_n = h_g/d50 (groove spacing s_g = 2 d50, valleys at z = 0).  Two lateral modes:

* ``box`` (the paper's): left/right walls and the top wall move together at the shear
  velocity; the lateral walls end a gap d_max above the groove tips; grains leaking out
  are counted; phi_w = atan(T/N) with T the horizontal force on the top and lateral walls
  and N the vertical force on the top.
* ``periodic`` (the default of reduced presets): periodic also along x, the top plate is
  a rough flipped saw-tooth dragging the sand; phi_w = atan(tau/sigma_n) with tau the
  shear force on the top plate per area.

Stages: ``prepare`` (growth compaction under the top servo with reduced friction, the
friction lowered stepwise until e <= e0; then the test friction restored and the specimen
re-equilibrated; saved so several shears can start from it) and ``shear`` (constant
velocity from the inertial number I = v/h_ref d50 sqrt(rho/sigma_n), top servo on
sigma_n, measurements of ``dem.measure``).  Axes: x shear, y width (periodic), z up.

Steps and I: N_steps = (u_max/h_ref) (d50/(f r_min)) sqrt(E_c/sigma_n) / I, with
f = dt/dt_p; halving I doubles the steps (density scaling does not change N_steps
at a given I).
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

from .. import measure
from ..materials import Material
from ..packing import mean_grain_volume, random_spheres, sample_diameters
from ..system import SimulationError, System, random_quaternions
from ..walls import Plane, rectangle, saw_tooth

STATS_SCHEMA = 1
#: densest random packings of the grading (e0 below these is rejected as unreachable)
E_MIN = {"spheres": 0.45, "clumps": 0.35}


@dataclass(frozen=True)
class ShearBoxConfig:
    """Configuration of one shear test (SI units; angles in degrees where named *_deg)."""

    Rn: float = 1.0  #: normalized roughness h_g/d50 (>= 0)
    model: str = "spheres"  #: "clumps" (4-sphere grains) or "spheres" (with contact moments)
    mode: str = "periodic"  #: "box" (the paper's) or "periodic" (infinite interface)
    d50: float = 5e-4
    d_min: float = 2.5e-4  #: grading: d_eq uniform by number in [d_min, d_max]
    d_max: float = 7.5e-4
    s_g_d50: float = 2.0  #: groove spacing in d50
    length: float = 8e-3  #: x: box length l, or the periodic length
    width: float = 3e-3  #: y: periodic width D
    height: float = 10e-3  #: z: specimen height from the groove valleys at the start of shearing
    sigma_n: float = 1e5
    e0: float = 0.55  #: target initial void ratio (union grain volumes)
    e0_tol: float = 0.01
    u_max: float = 7e-3  #: total shear displacement
    residual: tuple = (6e-3, 7e-3)  #: u_x window of the residual state
    u_profile: float = 0.0  #: u_x of the residual snapshot (profiles, A, B); 0: end of the window
    inertial_number: float = 1e-3
    h_ref_d50: float = 10.0  #: shear-zone thickness assumed to turn I into a velocity
    velocity: float = 0.0  #: shear velocity override (m/s); 0: from the inertial number
    density_scaling: float = 1.0
    damping: float = 0.08
    prep_damping: float = 0.3
    grain_friction_deg: float = -1.0  #: -1: 26 (clumps) / 18 (spheres)
    wall_friction_deg: float = 18.0
    top_friction_deg: float = -1.0  #: periodic top plate; -1: grain friction
    lateral_friction_deg: float = -1.0  #: box lateral walls; -1: wall friction
    E_c: float = 300e6
    nu_c: float = 0.3
    density: float = 2600.0
    beta: float = 0.7
    eta: float = 0.4
    rolling_at_walls: bool = True
    top_Rn: float = 1.0  #: roughness of the periodic top plate
    gap_d_max: float = 1.0  #: box mode: gap below the lateral walls in d_max above the tips
    prep_friction_deg: tuple = ()  #: friction levels of compaction; (): (3, 0) spheres, (10, 5, 2, 0) clumps
    prep_growth: int = 12
    prep_steps: int = 1000  #: damped steps per growth increment / equilibration block
    prep_max_blocks: int = 60
    servo_gain: float = 0.2
    servo_vmax_factor: float = 5.0  #: top servo speed limit while shearing, in shear velocities
    dt_safety: float = 0.5
    history_du: float = 5e-5
    snapshot_du: float = 1e-3
    residual_snapshots: int = 5
    checkpoint_s: float = 120.0
    template: str = "paper"  #: clump template: "paper", "prolate" or a TOML/CSV path
    seed: int = 1
    threads: int = 0

    def __post_init__(self):
        def bad(msg):
            raise ValueError(msg)

        if not (math.isfinite(self.Rn) and self.Rn >= 0):
            bad(f"R_n = {self.Rn} must be a number >= 0 (h_g = R_n d50)")
        if self.model not in ("clumps", "spheres"):
            bad(f"model {self.model!r} must be 'clumps' or 'spheres'")
        if self.mode not in ("box", "periodic"):
            bad(f"mode {self.mode!r} must be 'box' or 'periodic'")
        for name in ("d50", "d_min", "d_max", "length", "width", "height", "sigma_n", "u_max",
                     "inertial_number", "E_c", "density", "history_du", "snapshot_du"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                bad(f"{name} = {v} must be > 0")
        if self.d_min > self.d_max:
            bad(f"d_min = {self.d_min} m must not exceed d_max = {self.d_max} m")
        small = 4 * self.d_max
        for name in ("length", "width", "height"):
            if getattr(self, name) < small:
                bad(f"box {name} = {getattr(self, name):.4g} m is smaller than 4 d_max = {small:.4g} m")
        if self.mode == "periodic":
            sg = self.s_g_d50 * self.d50
            if abs(self.length / sg - round(self.length / sg)) > 1e-6:
                bad(f"periodic length {self.length} m must be a whole number of grooves "
                    f"(s_g = {sg} m)")
        if not (math.isfinite(self.e0) and self.e0 >= E_MIN[self.model]):
            bad(f"e0 = {self.e0} is below what the grading can reach for {self.model} "
                f"(densest random packing e ~ {E_MIN[self.model]}); use e0 >= {E_MIN[self.model]}")
        lo, hi = self.residual
        if not (0 <= lo < hi <= self.u_max + 1e-12):
            bad(f"residual window {self.residual} must satisfy 0 <= lo < hi <= u_max = {self.u_max}")
        if self.u_profile and not (0 < self.u_profile <= self.u_max):
            bad(f"u_profile = {self.u_profile} must be in (0, u_max]")
        if not (math.isfinite(self.servo_vmax_factor) and self.servo_vmax_factor > 0):
            bad(f"servo_vmax_factor = {self.servo_vmax_factor} must be > 0 (the top servo's "
                "speed limit in shear velocities)")
        if not (0 <= self.damping < 1 and 0 <= self.prep_damping < 1):
            bad("damping values must be in [0, 1)")

    # -------------------------------------------------------------- derived values
    @property
    def grain_friction(self) -> float:
        if self.grain_friction_deg >= 0:
            return self.grain_friction_deg
        return 26.0 if self.model == "clumps" else 18.0

    @property
    def h_g(self) -> float:
        return self.Rn * self.d50

    @property
    def area(self) -> float:
        return self.length * self.width

    @property
    def shear_velocity(self) -> float:
        """v = I h_ref sqrt(sigma_n / (s rho)) / d50 (s = density scaling)."""
        if self.velocity > 0:
            return self.velocity
        h_ref = self.h_ref_d50 * self.d50
        return self.inertial_number * h_ref * math.sqrt(
            self.sigma_n / (self.density_scaling * self.density)) / self.d50

    @property
    def profile_u(self) -> float:
        return self.u_profile or self.residual[1]

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["residual"] = list(self.residual)
        d["prep_friction_deg"] = list(self.prep_friction_deg)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "ShearBoxConfig":
        names = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - set(names))
        if unknown:
            raise ValueError(f"unknown shear-test parameter(s): {', '.join(unknown)} "
                             f"(valid: {', '.join(sorted(names))})")
        kw = {}
        for k, v in d.items():
            if k in ("residual", "prep_friction_deg"):
                v = tuple(float(a) for a in v)
            kw[k] = v
        return cls(**kw)


PRESETS = {
    # the paper: 100 x 5 x 20 mm box, u_x to 8 mm, residual state at 7 mm (hours)
    "paper": dict(mode="box", length=0.1, width=5e-3, height=0.02, u_max=8e-3,
                  residual=(6.5e-3, 7.5e-3), u_profile=7e-3),
    # reduced: periodic 16 x 6 x 20 d50, sheared to 14 d50 (minutes)
    # (designed for I = 6.5e-4: the measured zone I of single history rows fluctuates up to
    # 1.4x the design value, and must stay below 1e-3)
    "quick": dict(mode="periodic", length=8e-3, width=3e-3, height=10e-3, u_max=7e-3,
                  residual=(6e-3, 7e-3), dt_safety=0.7, inertial_number=6.5e-4),
    # tests only: a few hundred grains, fast loading (not quasi-static)
    "tiny": dict(mode="periodic", length=4e-3, width=3e-3, height=4e-3, u_max=6e-4,
                 residual=(4e-4, 6e-4), inertial_number=1e-2, prep_growth=6, prep_steps=500,
                 prep_max_blocks=12, prep_friction_deg=(0.0,), e0=0.65, e0_tol=0.1,
                 history_du=2e-5, snapshot_du=3e-4, checkpoint_s=1e9),
}


def make_config(preset: str = "quick", Rn: float | None = None, model: str | None = None,
                overrides: dict | None = None) -> ShearBoxConfig:
    """Preset, then TOML/--set overrides, then the explicit R_n and model."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r} (valid: {', '.join(PRESETS)})")
    d = dict(PRESETS[preset])
    d.update(overrides or {})
    if Rn is not None:
        d["Rn"] = Rn
    if model is not None:
        d["model"] = model
    return ShearBoxConfig.from_dict(d)


def _template(cfg: ShearBoxConfig):
    from ..clumps import ClumpTemplate, paper_prolate_template, paper_template

    if cfg.template == "paper":
        return paper_template()
    if cfg.template == "prolate":
        return paper_prolate_template()
    if cfg.template.endswith(".csv"):
        return ClumpTemplate.from_csv(cfg.template)
    return ClumpTemplate.from_toml(cfg.template)


# ============================================================================ geometry
@dataclass
class Specimen:
    """A built system plus the bookkeeping of the test (wall ids, reference heights)."""

    system: System
    cfg: ShearBoxConfig
    walls: dict = field(default_factory=dict)
    grain_volume: float = 0.0  #: sum of union grain volumes, m^3
    info: dict = field(default_factory=dict)

    @property
    def top(self) -> int:
        return self.walls["top"]

    def top_height(self) -> float:
        """Height of the effective top surface above the groove valleys (z)."""
        s = self.system
        return float(self.info["z_top_ref"] + s.WS.disp[self.top, 2])

    def box_volume(self) -> float:
        cfg = self.cfg
        return cfg.area * (self.top_height() - 0.5 * cfg.h_g)

    def void_ratio(self) -> float:
        return measure.void_ratio_box(self.box_volume(), [self.grain_volume])


def build_specimen(cfg: ShearBoxConfig, progress=None) -> Specimen:
    """Grains at reduced size placed at random in the box, walls, materials (no motion yet)."""
    rng = np.random.default_rng(cfg.seed)
    periodic = cfg.mode == "periodic"
    period = (cfg.length if periodic else 0.0, cfg.width, 0.0)
    s = System(period=period, gravity=(0, 0, -9.81), damping=cfg.prep_damping,
               dt_safety=cfg.dt_safety, mass_scale=cfg.density_scaling,
               threads=cfg.threads or None)
    spheres = cfg.model == "spheres"
    grain = s.add_material(Material("grain", cfg.E_c, cfg.nu_c, cfg.grain_friction, cfg.density,
                                    rolling=False, beta=cfg.beta, eta=cfg.eta))
    wall_mat = s.add_material(Material("wall", cfg.E_c, cfg.nu_c, cfg.wall_friction_deg, cfg.density,
                                       rolling=False, beta=cfg.beta, eta=cfg.eta))
    top_fric = cfg.top_friction_deg if cfg.top_friction_deg >= 0 else cfg.grain_friction
    lat_fric = cfg.lateral_friction_deg if cfg.lateral_friction_deg >= 0 else cfg.wall_friction_deg
    top_mat = s.add_material(Material("top", cfg.E_c, cfg.nu_c, top_fric, cfg.density,
                                      rolling=False, beta=cfg.beta, eta=cfg.eta))
    lat_mat = s.add_material(Material("lateral", cfg.E_c, cfg.nu_c, lat_fric, cfg.density,
                                      rolling=False, beta=cfg.beta, eta=cfg.eta))
    # grains: number from the target void ratio in the final box
    V_box = cfg.area * (cfg.height - 0.5 * cfg.h_g)
    n = int(round(V_box / ((1 + cfg.e0) * mean_grain_volume(cfg.d_min, cfg.d_max))))
    d = sample_diameters(n, cfg.d_min, cfg.d_max, rng)
    grain_volume = float(np.sum(np.pi / 6 * d ** 3))
    if spheres:
        dc, f0 = d, 0.8
    else:
        from ..clumps import principal_template, shape_metrics

        unit, _ = principal_template(_template(cfg), 1.0)
        dc, f0 = d * shape_metrics(unit, n_points=2**16).d_circ, 0.62
    # loose cloud of circumscribing spheres at scale f0, random sequential addition
    x_lo = 0.0 if periodic else 0.5 * cfg.d_max
    x_hi = cfg.length if periodic else cfg.length - 0.5 * cfg.d_max
    z_lo = cfg.h_g + 0.05 * cfg.d50
    circ = float(np.sum(np.pi / 6 * (f0 * dc) ** 3))
    z_hi = max(z_lo + circ / (0.28 * (x_hi - x_lo) * cfg.width), 1.1 * cfg.height)
    x = random_spheres(0.5 * f0 * dc, (x_lo, 0.0, z_lo), (x_hi, cfg.width, z_hi),
                       period=(cfg.length if periodic else 0.0, cfg.width, 0.0), seed=cfg.seed)
    if spheres:
        s.add_spheres(x, 0.5 * f0 * d, grain)
    else:
        s.add_clumps(_template(cfg), f0 * d, x, quat=random_quaternions(n, rng), material=grain)
    # walls (wall frames: geometry at zero displacement)
    walls = {}
    if periodic:
        walls["bottom"] = s.add_wall("bottom", saw_tooth(cfg.Rn, cfg.d50, 0.0, cfg.length, cfg.width,
                                                         s_g=cfg.s_g_d50 * cfg.d50), wall_mat)
        z_top = z_hi + 0.5 * cfg.d_max
        top_mesh = saw_tooth(cfg.top_Rn, cfg.d50, 0.0, cfg.length, cfg.width,
                             s_g=cfg.s_g_d50 * cfg.d50, z0=z_top + cfg.top_Rn * cfg.d50, flip=True)
        walls["top"] = s.add_wall("top", top_mesh, top_mat)
        z_top_ref = z_top + 0.5 * cfg.top_Rn * cfg.d50  # teeth fill half of the plate's groove layer
    else:
        u_far = cfg.u_max + 5e-3
        walls["bottom"] = s.add_wall("bottom", saw_tooth(cfg.Rn, cfg.d50, -5e-3, cfg.length + u_far,
                                                         cfg.width, s_g=cfg.s_g_d50 * cfg.d50), wall_mat)
        z_top = z_hi + 0.5 * cfg.d_max
        walls["top"] = s.add_wall("top", Plane((0, 0, z_top), (0, 0, -1)), wall_mat)
        z_top_ref = z_top
        z_gap = cfg.h_g + cfg.gap_d_max * cfg.d_max
        z_high = z_top + 5 * cfg.d_max
        ny = 3
        walls["left"] = s.add_wall("left", rectangle((0, 0, z_gap), (0, cfg.width, 0),
                                                     (0, 0, z_high - z_gap), ny, 1), lat_mat)
        walls["right"] = s.add_wall("right", rectangle((cfg.length, 0, z_gap), (0, cfg.width, 0),
                                                       (0, 0, z_high - z_gap), ny, 1), lat_mat)
        # gap closers during preparation (moved away before shearing)
        walls["left_gap"] = s.add_wall("left_gap", rectangle((0, 0, -cfg.d50), (0, cfg.width, 0),
                                                             (0, 0, z_gap + cfg.d50), ny, 1), lat_mat)
        walls["right_gap"] = s.add_wall("right_gap", rectangle((cfg.length, 0, -cfg.d50),
                                                               (0, cfg.width, 0),
                                                               (0, 0, z_gap + cfg.d50), ny, 1), lat_mat)
    sp = Specimen(s, cfg, walls, grain_volume,
                  {"n_grains": n, "z_top_ref": z_top_ref, "f0": f0, "materials":
                   {"grain": grain, "wall": wall_mat, "top": top_mat, "lateral": lat_mat}})
    return sp


def e0_band_note(e0: float, target: float, tol: float) -> str:
    """Empty inside target +- tol, else why the preparation ended outside (for the log)."""
    if abs(e0 - target) <= tol:
        return ""
    return (f"; outside e0 +- e0_tol = {target} +- {tol}"
            + (": the packing stalled above it" if e0 > target else
               ": it compacted past the band within one block (lower prep_steps)"))


def _servo_top(sp: Specimen, vmax: float):
    cfg = sp.cfg
    sp.system.set_servo(sp.top, (0, 0, 1), cfg.sigma_n * cfg.area, gain=cfg.servo_gain, vmax=vmax)


def _equilibrate(sp: Specimen, max_blocks: int, tol_ub: float = 0.05, tol_sigma: float = 0.02,
                 e_stop: float | None = None, de_stall: float = 1e-3):
    """Run damped blocks of ``prep_steps`` until the unbalanced force ratio and the sigma_n
    error are small; during compaction (``e_stop`` given) until the first block that ends
    with e <= e_stop, or until e stalls under the held sigma_n.

    The target stop does not wait for the sigma_n error: the servo is still pushing while
    the packing compacts, and waiting let a clumps specimen go on from the band to
    e0 = 0.524 (target 0.55 +- 0.01).  The stress is settled at the test friction after.

    Returns (blocks, reason) with reason "equilibrium", "target", "stalled" or "max_blocks".
    """
    s, cfg = sp.system, sp.cfg
    target = cfg.sigma_n * cfg.area
    es = []
    for k in range(max_blocks):
        s.run(cfg.prep_steps)
        e = sp.void_ratio()
        es.append(e)
        err = abs(s.WS.force[sp.top, 2] - target) / target
        if e_stop is not None:
            if e <= e_stop:
                return k + 1, "target"
            if len(es) >= 4 and es[-4] - e < de_stall and err < tol_sigma:
                return k + 1, "stalled"
        elif err < tol_sigma and s.unbalanced_force() < tol_ub:
            return k + 1, "equilibrium"
    return max_blocks, "max_blocks"


def prepare(cfg: ShearBoxConfig, log=print) -> Specimen:
    """Growth compaction under sigma_n with reduced friction, then the test friction.

    The friction of grain-grain and grain-wall contacts steps down through
    ``cfg.prep_friction_deg`` until e <= e0 + e0_tol; the achieved e0 is reported.
    """
    t0 = time.time()
    sp = build_specimen(cfg)
    s = sp.system
    mats = sp.info["materials"]
    s._ensure_ready()
    vprep = max(20 * cfg.shear_velocity, 0.2)
    _servo_top(sp, vprep)
    levels = list(cfg.prep_friction_deg) or ([3.0, 0.0] if cfg.model == "spheres"
                                             else [10.0, 5.0, 2.0, 0.0])
    for m in (mats["grain"], mats["wall"], mats["top"], mats["lateral"]):
        s.set_material(m, friction_deg=levels[0], rolling=False)
    f = (1.0 / sp.info["f0"]) ** (1.0 / cfg.prep_growth)
    for _ in range(cfg.prep_growth):
        s.scale_particles(f)
        s.run(cfg.prep_steps)
    trace = []
    for k, mu in enumerate(levels):
        for m in (mats["grain"], mats["wall"], mats["top"], mats["lateral"]):
            s.set_material(m, friction_deg=mu)
        blocks, why = _equilibrate(sp, cfg.prep_max_blocks, e_stop=cfg.e0 + cfg.e0_tol)
        e = sp.void_ratio()
        trace.append({"friction_deg": mu, "e": e, "blocks": blocks, "stop": why})
        log(f"  compaction at friction {mu:4.1f} deg: e = {e:.4f} ({blocks} blocks, {why})")
        if e <= cfg.e0 + cfg.e0_tol:
            break
    # restore the test properties and re-equilibrate (box: open the gap)
    roll = cfg.model == "spheres"
    s.set_material(mats["grain"], friction_deg=cfg.grain_friction, rolling=roll)
    s.set_material(mats["wall"], friction_deg=cfg.wall_friction_deg, rolling=roll and cfg.rolling_at_walls)
    top_fric = cfg.top_friction_deg if cfg.top_friction_deg >= 0 else cfg.grain_friction
    lat_fric = cfg.lateral_friction_deg if cfg.lateral_friction_deg >= 0 else cfg.wall_friction_deg
    s.set_material(mats["top"], friction_deg=top_fric, rolling=roll and cfg.rolling_at_walls)
    s.set_material(mats["lateral"], friction_deg=lat_fric, rolling=roll and cfg.rolling_at_walls)
    if cfg.mode == "box":
        for name in ("left_gap", "right_gap"):
            s.move_wall(sp.walls[name], (0, 0, -1.0))
    s.set_damping(cfg.damping)
    blocks, why = _equilibrate(sp, cfg.prep_max_blocks)
    sp.info.update({"e0": sp.void_ratio(), "prep_trace": trace, "prep_equilibrium": why,
                    "prep_wall_s": time.time() - t0, "prep_steps": s.step,
                    "z_top0": sp.top_height()})
    e0 = sp.info["e0"]
    log(f"  specimen: {sp.info['n_grains']} grains, e0 = {e0:.4f} "
        f"(target {cfg.e0}), height {sp.top_height() * 1e3:.3f} mm, {time.time() - t0:.0f} s"
        + e0_band_note(e0, cfg.e0, cfg.e0_tol))
    return sp


def save_specimen(sp: Specimen, folder):
    """specimen.npz (engine state) + specimen.json (bookkeeping); atomic."""
    from ..io import atomic_write_json

    os.makedirs(folder, exist_ok=True)
    sp.system.save(os.path.join(folder, "specimen.npz"))
    atomic_write_json(os.path.join(folder, "specimen.json"), _specimen_meta(sp))


def _specimen_meta(sp: Specimen) -> dict:
    return {"config": sp.cfg.to_dict(), "walls": sp.walls, "grain_volume": sp.grain_volume,
            "info": sp.info}


def load_specimen(folder, cfg: ShearBoxConfig | None = None, name="specimen", meta=None) -> Specimen:
    from ..io import read_json

    meta = meta or read_json(os.path.join(folder, f"{name}.json"))
    cfg0 = ShearBoxConfig.from_dict(meta["config"])
    s = System.load(os.path.join(folder, f"{name}.npz"),
                    threads=(cfg.threads if cfg and cfg.threads else None))
    return Specimen(s, cfg or cfg0, {k: int(v) for k, v in meta["walls"].items()},
                    float(meta["grain_volume"]), meta["info"])


# ============================================================================ shearing
HISTORY_COLUMNS = ["step", "time", "u_x", "phi_w_deg", "phi_bottom_deg", "T", "N", "eps_v",
                   "sigma_n_err", "coordination", "inertial_number", "kinetic_energy", "z_top",
                   "leaked"]


class ShearRun:
    """Shears a specimen and writes the run folder; resumable from ``checkpoint.npz``."""

    def __init__(self, sp: Specimen, folder, log=print, progress: bool = True):
        self.sp = sp
        self.cfg = sp.cfg
        self.folder = folder
        self.log = log
        self.progress = progress
        self.state = {"u_done": 0.0, "next_hist": 0.0, "next_snap": 0.0, "snap_index": 0,
                      "residual_samples": [], "t_shear_s": 0.0}
        #: per-grain bookkeeping, checkpointed as arrays beside the engine state
        self.X0 = None          #: grain positions at the start of shearing [m]
        self.u_prev = None      #: (time [s], x-displacements [m]) at the previous history row

    def checkpoint_arrays(self) -> dict:
        d = {"X0": self.X0}
        if self.u_prev is not None:
            d["u_prev_time"] = np.float64(self.u_prev[0])
            d["u_prev"] = self.u_prev[1]
        return d

    def restore(self, state: dict, arrays: dict, legacy: dict | None = None):
        """Bookkeeping from a checkpoint: ``state`` (JSON), ``arrays`` (System.load_extra);
        ``legacy``: a checkpoint.json of before 2026-12-17 that held X0 and u_prev itself."""
        self.state = dict(state)
        self.u_prev = None
        legacy = legacy or {}
        if "X0" in arrays:
            self.X0 = np.array(arrays["X0"])
            if "u_prev" in arrays:
                self.u_prev = (float(arrays["u_prev_time"]), np.array(arrays["u_prev"]))
        else:
            self.X0 = np.asarray(legacy["X0"], float)
            up = self.state.pop("u_prev", None)
            if up is not None:
                self.u_prev = (float(up[0]), np.asarray(up[1], float))

    # ---------------------------------------------------------------- set-up
    def start(self):
        """Zero the accumulators and set the box in motion (start of shearing, t0)."""
        sp, s, cfg = self.sp, self.sp.system, self.cfg
        s.B.theta[:] = 0.0
        s.B.u[:] = 0.0
        v = cfg.shear_velocity
        moving = [sp.top] if cfg.mode == "periodic" else [sp.top, sp.walls["left"], sp.walls["right"]]
        for w in moving:
            s.set_wall_velocity(w, (v, 0.0, 0.0))
        _servo_top(sp, vmax=cfg.servo_vmax_factor * v)
        sp.info["z_top0"] = sp.top_height()
        sp.info["x_wall0"] = {k: float(s.WS.disp[w, 0]) for k, w in sp.walls.items()}
        sp.info["step0"] = s.step
        sp.info["time0"] = s.time
        s.mean_wall_forces(reset=True)
        self.X0 = s.B.x.copy()

    def u_x(self) -> float:
        s = self.sp.system
        return float(s.WS.disp[self.sp.top, 0] - self.sp.info["x_wall0"]["top"])

    # ---------------------------------------------------------------- measures
    def global_row(self) -> dict:
        """One history row; forces are averaged over the steps since the previous row.

        box: T = -sum F_x of the grains on the top and lateral walls, N = F_z on the top
        (the paper's phi_w = atan(T/N)); periodic: phi_w = atan(tau_wall/sigma_n) with
        tau_wall = F_x of the grains on the bottom wall per area.
        """
        sp, s, cfg = self.sp, self.sp.system, self.cfg
        top = sp.top
        F = s.mean_wall_forces()
        if cfg.mode == "periodic":
            N = cfg.sigma_n * cfg.area
            T = float(F[sp.walls["bottom"], 0])
        else:
            N = float(F[top, 2])
            T = float(-(F[top, 0] + F[sp.walls["left"], 0] + F[sp.walls["right"], 0]))
        N_top = float(F[top, 2])
        Fb = F[sp.walls["bottom"]]
        phi_b = math.degrees(math.atan2(Fb[0], -Fb[2])) if Fb[2] < 0 else float("nan")
        eps_v = measure.volumetric_strain(sp.top_height(), sp.info["z_top0"], cfg.h_g)
        cs = s.contacts()
        coord = measure.coordination_cs(cs, s.n_bodies, s.M.body).Z
        leaked = 0
        if cfg.mode == "box":
            xl = s.WS.disp[sp.walls["left"], 0]
            xr = cfg.length + s.WS.disp[sp.walls["right"], 0]
            leaked = int(np.sum((s.B.x[:, 0] < xl) | (s.B.x[:, 0] > xr)))
        return {"step": s.step, "time": s.time - sp.info["time0"], "u_x": self.u_x(),
                "phi_w_deg": measure.phi_w_deg(T, N) if N > 0 else float("nan"),
                "phi_bottom_deg": phi_b, "T": T, "N": N, "eps_v": eps_v,
                "sigma_n_err": float(measure.normal_stress_error(N_top, cfg.sigma_n, cfg.area)),
                "coordination": coord, "inertial_number": self.measured_inertial_number(),
                "kinetic_energy": s.kinetic_energy(), "z_top": sp.top_height(), "leaked": leaked}

    def measured_inertial_number(self) -> float:
        """I = gamma_dot d50 sqrt(rho/sigma_n) in the shear zone: gamma_dot is the largest mean
        shear rate across any band of thickness h_ref (the zone thickness the velocity was
        designed for, 10 d50 by default) of the x-velocity profile, from the grains'
        displacement since the previous history row (1 d50 bins; time-averaged, so contact
        rattling does not count).  A 5 d50 window reads up to about 2x more in thin zones."""
        s, cfg = self.sp.system, self.cfg
        prev = self.u_prev  # (time, x-displacements) at the previous row
        now = (s.time, s.B.u[:, 0].copy())
        self.u_prev = now
        if prev is None or now[0] <= prev[0]:
            return float("nan")
        vel = (now[1] - prev[1]) / (now[0] - prev[0])
        z = s.B.x[:, 2]
        edges = np.arange(0.0, self.sp.top_height() + cfg.d50, cfg.d50)
        idx = np.digitize(z, edges) - 1
        ok = (idx >= 0) & (idx < len(edges) - 1)
        cnt = np.bincount(idx[ok], minlength=len(edges) - 1)
        vx = np.bincount(idx[ok], vel[ok], minlength=len(edges) - 1)
        good = cnt >= 3
        if good.sum() < 6:
            return float("nan")
        zc = (edges[:-1] + 0.5 * cfg.d50)[good]
        v = vx[good] / cnt[good]
        w = min(cfg.h_ref_d50 * cfg.d50, 0.5 * (zc[-1] - zc[0]))  # thin specimens: half the height
        zs = zc[zc + w <= zc[-1]]
        if len(zs) == 0:
            return float("nan")
        rate = np.max(np.abs(np.interp(zs + w, zc, v) - np.interp(zs, zc, v))) / w
        return float(measure.inertial_number(rate, cfg.d50, cfg.density * cfg.density_scaling,
                                             cfg.sigma_n))

    def interface_sample(self) -> dict:
        """Wall forces n', t', m' and the eq-6 stress profile of the current state."""
        sp, s, cfg = self.sp, self.sp.system, self.cfg
        cs = s.contacts()
        periodic = cfg.mode == "periodic"
        x_mid = self.x_mid()
        Lx = cfg.length if periodic else None
        f = measure.interface_forces_cs(cs, s.B.x, s.M.body, sp.walls["bottom"], x_mid,
                                        0.5 * cfg.width, cfg.width, cfg.d50,
                                        full_width=periodic, Lx=Lx,
                                        half_width=(0.5 * cfg.length / cfg.d50 if periodic else 2.5))
        cells = self.cells()
        S = measure.grain_stress_sums_cs(cs, s.n_bodies, s.B.x, s.M.body,
                                         period=(cfg.length if periodic else 0.0, cfg.width, 0.0))
        sig, _ = measure.eq6_stress_profile(cells, s.B.x, S)
        return {"n": f.n, "t": f.t, "m": f.m, "sigma": sig}

    def x_mid(self) -> float:
        cfg, s = self.cfg, self.sp.system
        if cfg.mode == "periodic":
            return 0.5 * cfg.length
        return 0.5 * cfg.length + float(s.WS.disp[self.sp.walls["left"], 0])

    def cells(self):
        cfg = self.cfg
        periodic = cfg.mode == "periodic"
        return measure.profile_cells(self.x_mid(), 0.5 * cfg.width, cfg.width, cfg.d50,
                                     self.sp.top_height(),
                                     cell=((cfg.length / cfg.d50) if periodic else 5, None, 1),
                                     Lx=cfg.length if periodic else None)

    # ---------------------------------------------------------------- main loop
    def run(self, history, checkpoint_cb=None, snapshot_cb=None, progress_bar=None):
        """Shear to u_max; ``history.append(row)`` every history_du."""
        cfg, s = self.cfg, self.sp.system
        v = cfg.shear_velocity
        steps_per_du = cfg.history_du / (v * s.dt)
        hist_steps = max(1, int(round(steps_per_du)))
        res_lo, res_hi = cfg.residual
        res_every = (res_hi - res_lo) / max(cfg.residual_snapshots - 1, 1)
        st = self.state
        last_ckpt = time.time()
        t_run = time.time()
        while True:
            u = self.u_x()
            if u >= cfg.u_max - 1e-12:
                break
            n = chunk_steps(int(math.ceil((cfg.u_max - u) / (v * s.dt))), hist_steps)
            t_chunk = time.time()
            s.run(max(n, 1))
            u = self.u_x()
            row = self.global_row()
            history.append(row)
            if u >= st["next_snap"] - 1e-12 and snapshot_cb is not None:
                snapshot_cb(st["snap_index"])
                st["snap_index"] += 1
                st["next_snap"] += cfg.snapshot_du
            nxt = res_lo + len(st["residual_samples"]) * res_every
            if res_lo - 1e-12 <= u and u >= nxt - 1e-12 and len(st["residual_samples"]) < cfg.residual_snapshots:
                smp = self.interface_sample()
                st["residual_samples"].append({"u_x": u, "n": smp["n"], "t": smp["t"], "m": smp["m"],
                                               "sigma": smp["sigma"].tolist()})
            if abs(u - cfg.profile_u) < 0.5 * v * s.dt * hist_steps + 1e-12 or \
                    (u >= cfg.profile_u and "profile" not in st):
                if "profile" not in st:
                    st["profile"] = self.profile_snapshot()
            if checkpoint_cb is not None and time.time() - last_ckpt > cfg.checkpoint_s:
                st["t_shear_s"] += time.time() - t_run
                t_run = time.time()
                checkpoint_cb()
                last_ckpt = time.time()
            if progress_bar is not None:  # last: an interrupt here loses nothing
                progress_bar(u, row, max(n, 1) / max(time.time() - t_chunk, 1e-9))
        st["t_shear_s"] += time.time() - t_run
        if "profile" not in st:
            st["profile"] = self.profile_snapshot()

    def profile_snapshot(self) -> dict:
        """Profiles across the height and the interface kinematics (A, B) at this state."""
        sp, s, cfg = self.sp, self.sp.system, self.cfg
        periodic = cfg.mode == "periodic"
        cells = self.cells()
        X = s.B.x
        om = s.B.theta[:, 1]
        ux = s.B.u[:, 0]
        p_om = measure.cell_mean(cells, X, om)
        p_ux = measure.cell_mean(cells, X, ux)
        ratio = np.where(np.abs(p_ux.mean) > 0, p_om.mean * cfg.d50 / np.where(p_ux.mean == 0, 1, p_ux.mean),
                         np.nan)
        cs = s.contacts()
        gset = measure.interface_set(X, s.M.body, cs.w_member, cs.w_wall, sp.walls["bottom"],
                                     self.x_mid(), cfg.d50,
                                     half_width=(0.5 * cfg.length / cfg.d50 if periodic else 2.5),
                                     Lx=cfg.length if periodic else None)
        u_box = self.u_x()
        slip, B = measure.slip_and_B(ux[gset], u_box)
        omega, A = measure.rotation_and_A(om[gset], slip, cfg.d50)
        # void ratio per cell (union of member spheres, wall volume removed)
        zb = _saw_profile(cfg)
        e_vals = [c.e for c in measure.void_ratio_cells(cells, s.M.x, s.M.rad, z_wall=zb,
                                                        z_ceiling=sp.top_height(), n_points=2**13)]
        t_s = measure.shear_zone_thickness(cells.z, p_om.mean)
        finite = np.isfinite(p_om.mean)
        # the 5 % level not reached below the top: the zone spans the specimen (lower bound)
        t_s_min = float(cells.z[finite][-1]) if (t_s != t_s and finite.any()) else t_s
        return {"u_x": u_box, "z": cells.z.tolist(), "omega": p_om.mean.tolist(),
                "u": p_ux.mean.tolist(), "count": p_om.count.tolist(),
                "omega_d50_over_u": np.asarray(ratio).tolist(),
                "void_ratio": np.asarray(e_vals, float).tolist(),
                "t_s": t_s, "t_s_min": t_s_min, "slip_u": slip, "B": B,
                "omega_interface": omega, "A": A,
                "n_interface": int(len(gset))}


def chunk_steps(remaining: int, hist_steps: int) -> int:
    """Steps until the next history row: ``hist_steps``, or all that remain when they are
    fewer than 1.5 ``hist_steps`` (no sliver row at the end: over a few dozen steps grain
    rattling, not the shear rate, sets the velocities, and I read up to 1.7x too high)."""
    if remaining < 1.5 * hist_steps:
        return max(int(remaining), 1)
    return int(hist_steps)


def max_zone_inertial_number(step, inertial_number) -> float:
    """Largest measured I over the history rows that span at least half the median row
    interval (rows of earlier versions that ended on a sliver of steps are left out)."""
    I = np.asarray(inertial_number, float)
    if I.size == 0 or not np.isfinite(I).any():
        return float("nan")
    ds = np.diff(np.asarray(step, float), prepend=np.nan)
    ok = np.isfinite(I)
    if np.isfinite(ds).sum() >= 3:
        ok &= ~(ds < 0.5 * np.nanmedian(ds))
    return float(np.nanmax(I[ok])) if ok.any() else float("nan")


def max_sigma_n_error(u_x, sigma_n_err) -> float:
    """Largest |sigma_n error| (a fraction of sigma_n) over the history rows taken while
    shearing (u_x > 0); nan without such rows."""
    u, e = np.asarray(u_x, float), np.abs(np.asarray(sigma_n_err, float))
    sel = (u > 0) & np.isfinite(e)
    return float(np.max(e[sel])) if sel.any() else float("nan")


def _saw_profile(cfg: ShearBoxConfig):
    """z_b(x) of the bottom saw-tooth (valleys at x = k s_g)."""
    sg = cfg.s_g_d50 * cfg.d50
    hg = cfg.h_g

    def z(x):
        t = np.mod(np.asarray(x, float), sg) / sg
        return hg * (1.0 - np.abs(1.0 - 2.0 * t))

    return z


# ============================================================================ run folder
#: a runaway body sends the run back to its last checkpoint with dt times this factor
DT_RETRY_FACTOR = 0.7
MAX_DT_RETRIES = 2


#: values that reproduce run folders written before a field existed (else: the default)
LEGACY_VALUES = {"servo_vmax_factor": 1.0}   # before 2026-12-17 the limit was the shear velocity


def config_changes(old: dict, cfg: ShearBoxConfig) -> list[str]:
    """Fields in which ``cfg`` differs from a run folder's stored configuration ``old``;
    fields added to ShearBoxConfig since the folder was written count as the value that
    reproduces it (:data:`LEGACY_VALUES`, else the default)."""
    new = json.loads(json.dumps(cfg.to_dict()))
    defaults = json.loads(json.dumps(ShearBoxConfig().to_dict()))
    defaults.update(LEGACY_VALUES)
    old = {**{k: v for k, v in defaults.items() if k not in old}, **old}
    return sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))


def run_shear(cfg: ShearBoxConfig, folder, resume: bool = False, log=print, progress: bool = True,
              specimen_folder=None) -> dict:
    """Prepare (or load) the specimen, shear it and write the run folder; returns stats.

    Files: config.json (resolved), specimen.npz/.json, checkpoint.npz + progress.json while
    running, history.csv, particles_*.vtu + walls_*.vtu + particles.pvd, profiles.csv,
    stats.json (written last: its presence marks a finished run).  ``resume`` continues
    from the checkpoint (or the specimen) of an interrupted run.
    """
    from ..io import History, atomic_write_json, read_json, resolved_config

    folder = os.fspath(folder)
    stats_path = os.path.join(folder, "stats.json")
    if os.path.exists(stats_path):
        if resume:
            log(f"{folder}: finished already (stats.json present)")
            return read_json(stats_path)
        raise ValueError(f"{folder} holds a finished run (stats.json); choose another folder")
    if os.path.isdir(folder) and os.listdir(folder) and not resume:
        raise ValueError(f"output folder {folder} is not empty; use --resume to continue it "
                         "or choose another folder")
    os.makedirs(folder, exist_ok=True)
    cfg_path = os.path.join(folder, "config.json")
    if resume and os.path.exists(cfg_path):
        diff = config_changes(read_json(cfg_path)["config"], cfg)
        if diff:
            hint = "".join(f" --set {k}={LEGACY_VALUES[k]:g}" for k in diff if k in LEGACY_VALUES)
            raise ValueError(f"{folder}: --resume with a different configuration "
                             f"(changed: {', '.join(diff)})"
                             + (f"; this folder predates the field: resume with{hint}" if hint else ""))
    atomic_write_json(cfg_path, resolved_config(cfg, config=cfg.to_dict()))
    ckpt = os.path.join(folder, "checkpoint.npz")
    t_start = time.time()
    def from_checkpoint():
        meta = read_json(os.path.join(folder, "checkpoint.json"))
        sp = load_specimen(folder, cfg, name="checkpoint", meta=meta["specimen"])
        run = ShearRun(sp, folder, log, progress)
        run.restore(meta["state"], System.load_extra(ckpt), legacy=meta)
        history = History.resume(os.path.join(folder, "history.csv"), sp.system.step,
                                 columns=HISTORY_COLUMNS)
        return sp, run, history

    if resume and os.path.exists(ckpt):
        sp, run, history = from_checkpoint()
        log(f"resuming {folder} at u_x = {run.u_x() * 1e3:.3f} mm (step {sp.system.step})")
    else:
        src = specimen_folder or folder
        if os.path.exists(os.path.join(src, "specimen.npz")):
            sp = load_specimen(src, cfg)
            log(f"specimen from {src}: e0 = {sp.info['e0']:.4f}")
        else:
            log(f"preparing the specimen ({cfg.model}, R_n = {cfg.Rn}, {cfg.mode})")
            sp = prepare(cfg, log)
            save_specimen(sp, folder)
        run = ShearRun(sp, folder, log, progress)
        run.start()
        history = History(os.path.join(folder, "history.csv"), HISTORY_COLUMNS)
    s = sp.system
    fail_path = os.path.join(folder, "failed_state.npz")
    s.fail_path = fail_path
    pvd_entries = list(run.state.get("pvd", []))

    def snapshot(k):
        _write_vtu(sp, folder, k, run)
        pvd_entries.append((run.u_x(), f"particles_{k:04d}.vtu"))
        run.state["pvd"] = pvd_entries
        from ..io import write_pvd

        write_pvd(os.path.join(folder, "particles.pvd"), pvd_entries)

    def checkpoint():
        # the engine state first, then the bookkeeping that refers to it (both atomic)
        s.save(os.path.join(folder, "checkpoint.npz"), extra=run.checkpoint_arrays())
        atomic_write_json(os.path.join(folder, "checkpoint.json"),
                          {"specimen": _specimen_meta(sp), "state": run.state, "step": s.step})
        atomic_write_json(os.path.join(folder, "progress.json"),
                          {"u_x": run.u_x(), "step": s.step, "stage": "shear"})

    bar = _ProgressBar(cfg, enabled=progress)
    retries = 0
    while True:
        try:
            run.run(history, checkpoint_cb=checkpoint, snapshot_cb=snapshot, progress_bar=bar.update)
            break
        except KeyboardInterrupt:
            checkpoint()
            bar.close()
            history.close()
            raise
        except SimulationError as exc:
            # the state now is the runaway one: never checkpoint it.  The engine wrote its
            # last good chunk to failed_state.npz; go back to the last good checkpoint and
            # continue with a smaller time step (recorded in the run state), twice at most.
            history.close()
            have_ckpt = os.path.exists(os.path.join(folder, "checkpoint.json"))
            if have_ckpt and retries < MAX_DT_RETRIES:
                retries += 1
                reason = str(exc).split(";")[0]
                sp, run, history = from_checkpoint()
                s = sp.system
                s.fail_path = fail_path
                pvd_entries[:] = list(run.state.get("pvd", []))
                dt_new = DT_RETRY_FACTOR * s.dt
                s.set_time_step(dt_new)
                run.state.setdefault("dt_changes", []).append(
                    {"step": int(s.step), "dt": dt_new, "reason": reason})
                log(f"  {reason}; back to the checkpoint at step {s.step} "
                    f"(u_x = {run.u_x() * 1e3:.3f} mm), continuing with dt = {dt_new:.4g} s")
                continue
            bar.close()
            ck = read_json(os.path.join(folder, "checkpoint.json")) if have_ckpt else None
            where = (f"the checkpoint at step {ck['step']} is kept" if ck
                     else "no checkpoint was written yet")
            raise SimulationError(f"{exc}; {where} (after {retries} restart(s) with a smaller "
                                  f"time step). Rerun in a new folder with a smaller "
                                  f"--set dt_safety (now {cfg.dt_safety:g})", exc.step, exc.path) from exc
    bar.close()
    history.close()
    snapshot(run.state["snap_index"])
    stats = _finish(run, folder, time.time() - t_start)
    for f in ("checkpoint.npz", "checkpoint.json", "progress.json"):
        p = os.path.join(folder, f)
        if os.path.exists(p):
            os.remove(p)
    return stats


def _write_vtu(sp: Specimen, folder, k, run):
    from ..io import write_mesh_vtu, write_particles_vtu

    s = sp.system
    write_particles_vtu(os.path.join(folder, f"particles_{k:04d}.vtu"), s.M.x, s.M.rad, {
        "grain_id": s.M.body.astype(float),
        "velocity": s.M.v, "omega": s.M.w,
        "rotation_y": s.B.theta[s.M.body, 1],
        "displacement": s.B.u[s.M.body],
    })
    for name, w in sp.walls.items():
        g = s.walls[w].geometry
        if hasattr(g, "faces"):
            write_mesh_vtu(os.path.join(folder, f"wall_{name}_{k:04d}.vtu"),
                           g.vertices + s.WS.disp[w], g.faces)


class _ProgressBar:
    """tqdm bar over the shear displacement: u_x, phi_w, steps/s, ETA."""

    def __init__(self, cfg, enabled=True):
        self.cfg = cfg
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=round(cfg.u_max * 1e6), unit="um", desc="u_x", leave=True,
                            bar_format="{desc} {n_fmt}/{total_fmt} um |{bar}| {elapsed}<{remaining} {postfix}")

    def update(self, u, row, steps_per_s):
        if self.bar is None:
            return
        self.bar.n = min(round(u * 1e6), self.bar.total)
        self.bar.set_postfix_str(f"phi_w {row['phi_w_deg']:.1f} deg, eps_v {row['eps_v'] * 100:.2f} %, "
                                 f"{steps_per_s:.0f} steps/s", refresh=True)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _finish(run: ShearRun, folder, wall_s: float) -> dict:
    """Peak/residual, profiles, A, B, C, t_s -> profiles.csv and stats.json (the bridge's
    InterfaceStats contract)."""
    from ..io import atomic_write_json, read_history, write_profiles_csv

    sp, cfg, s = run.sp, run.cfg, run.sp.system
    h = read_history(os.path.join(folder, "history.csv"))
    u, phi = np.asarray(h["u_x"]), np.asarray(h["phi_w_deg"])
    pr = measure.peak_and_residual(u, phi, window=min(1e-4, 0.2 * cfg.u_max), residual=cfg.residual)
    eps_res = measure.residual_mean(u, np.asarray(h["eps_v"]), *cfg.residual)[0]
    coord = np.asarray(h["coordination"])
    p = run.state["profile"]
    samples = run.state["residual_samples"]
    n_ = float(np.mean([x["n"] for x in samples])) if samples else float("nan")
    t_ = float(np.mean([x["t"] for x in samples])) if samples else float("nan")
    m_ = float(np.mean([x["m"] for x in samples])) if samples else float("nan")
    C = (t_ * cfg.d50 / m_) if samples and m_ != 0 else None
    # the top moves, so samples may have different numbers of (fixed-height) cells: keep
    # the cells common to all of them
    n_cells = min((len(x["sigma"]) for x in samples), default=0)
    sig = (np.mean([np.asarray(x["sigma"])[:n_cells] for x in samples], axis=0)
           if samples else None)
    z = np.asarray(p["z"])
    cols = {"h": z, "h_d50": z / cfg.d50, "u_x": p["u"], "omega": p["omega"],
            "omega_d50_over_u": p["omega_d50_over_u"], "void_ratio": p["void_ratio"],
            "count": p["count"]}
    if sig is not None and len(sig) != len(z):      # cells above the common ones: nan
        sig = (sig[:len(z)] if len(sig) > len(z) else
               np.concatenate([sig, np.full((len(z) - len(sig),) + sig.shape[1:], np.nan)]))
    if sig is not None and len(sig) == len(z):
        comp = measure.paper_stress_components(sig)
        cols.update({k: comp[k] for k in ("sigma11", "sigma22", "sigma12", "sigma21")})
    write_profiles_csv(os.path.join(folder, "profiles.csv"), cols)
    I_max = max_zone_inertial_number(h["step"], h["inertial_number"])
    peak = getattr(pr, "peak", None)
    stats = {
        "schema": "dembc.interface_stats", "schema_version": STATS_SCHEMA,
        "config": {"Rn": cfg.Rn, "d50": cfg.d50, "model": cfg.model, "sigma_n": cfg.sigma_n,
                   "e0": sp.info["e0"], "box": [cfg.length, cfg.width, cfg.height], "mode": cfg.mode,
                   "velocity": cfg.shear_velocity, "density_scaling": cfg.density_scaling,
                   "seed": cfg.seed, "resolved": cfg.to_dict()},
        "results": {
            "phi_peak_deg": _pr(pr, "peak"), "u_peak": _pr(pr, "u_peak"),
            "phi_res_deg": _pr(pr, "residual"), "eps_v_res": float(eps_res),
            "coordination_max": float(np.nanmax(coord)), "coordination_res":
                float(measure.residual_mean(u, coord, *cfg.residual)[0]),
            "u_x": float(p["u_x"]), "slip_u": float(p["slip_u"]), "B": float(p["B"]),
            "omega": float(p["omega_interface"]), "A": p["A"],
            "n_prime": n_, "t_prime": t_, "m_prime": m_, "C": C,
            "t_s_d50": float(p["t_s"] / cfg.d50) if p["t_s"] == p["t_s"] else None,
            "t_s_min_d50": (float(p["t_s_min"] / cfg.d50) if p.get("t_s_min") == p.get("t_s_min")
                            and p.get("t_s_min") is not None else None),
            "inertial_number_max": I_max,
            "inertial_number_res": float(measure.residual_mean(u, np.asarray(h["inertial_number"]),
                                                               *cfg.residual)[0]),
            "phi_bottom_res_deg": float(measure.residual_mean(u, np.asarray(h["phi_bottom_deg"]),
                                                              *cfg.residual)[0]),
            "sigma_n_err_res": float(measure.residual_mean(u, np.asarray(h["sigma_n_err"]),
                                                           *cfg.residual)[0]),
            "sigma_n_err_max": max_sigma_n_error(u, h["sigma_n_err"]),
            "leaked_grains": int(np.max(h["leaked"])) if len(h["leaked"]) else 0,
            "interface_grains": p["n_interface"],
        },
        # preparation + shear summed over every session of a resumed run
        "run": {"wall_clock_s": float(sp.info.get("prep_wall_s", 0.0)) + run.state["t_shear_s"],
                "shear_wall_clock_s": run.state["t_shear_s"], "session_wall_clock_s": wall_s,
                "steps": int(s.step),
                "prep_steps": int(sp.info.get("prep_steps", 0)), "spheres": int(s.n_members),
                "grains": int(s.n_bodies), "dt": s.dt, "threads": s.threads},
        "files": {"history": "history.csv", "profiles": "profiles.csv", "vtk": "particles.pvd"},
    }
    atomic_write_json(os.path.join(folder, "stats.json"), stats)
    return stats


def _pr(pr, name):
    v = getattr(pr, name, None)
    if v is None and isinstance(pr, (tuple, list)):
        v = {"peak": pr[0], "u_peak": pr[1], "residual": pr[2]}.get(name)
    return None if v is None or not math.isfinite(v) else float(v)
