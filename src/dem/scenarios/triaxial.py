"""Triaxial compression of a cubic specimen between six rigid smooth walls (paper section 3).

Stages: growth compaction under an isotropic stress sigma_c with reduced friction (the
friction stepped down until e <= e0), the test friction restored, then axial compression:
the top wall moves down at a constant velocity (engineering strain rate from the inertial
number I = eps_rate d50 sqrt(rho/sigma_c)) while the right and back walls hold sigma_c
by servo; the bottom, left and front walls are fixed.  Compression positive for stresses
and axial strain; eps_v positive for dilation (the specimen grew).

Writes history.csv (eps1, eps_v, sigma1, sigma3, e, ...) and a basic stats.json; the
derived E, nu, phi_max, psi and phi_res are added by ``dembc triax`` (bridge.triax).
"""
from __future__ import annotations

import dataclasses
import math
import os
import time
from dataclasses import dataclass

import numpy as np

from .. import measure
from ..materials import Material
from ..packing import mean_grain_volume, random_spheres, sample_diameters
from ..system import System, random_quaternions
from ..walls import Plane

HISTORY_COLUMNS = ["step", "time", "eps1", "eps_v", "sigma1", "sigma3", "sigma_x", "sigma_y", "e",
                   "coordination", "kinetic_energy"]


@dataclass(frozen=True)
class TriaxialConfig:
    """One triaxial test (SI; the paper's grains are 10x the sand: d50 = 5 mm)."""

    model: str = "spheres"
    sigma_c: float = 2e5
    d50: float = 5e-3
    d_min: float = 2.5e-3
    d_max: float = 7.5e-3
    size: float = 0.05  #: cube side
    e0: float = 0.53
    e0_tol: float = 0.01
    e0_measure: str = "box"  #: which e the preparation targets: "box" (whole cube) or "core" (1 d50 off the walls)
    eps1_max: float = 0.15
    inertial_number: float = 1e-3
    damping: float = 0.08
    prep_damping: float = 0.3
    grain_friction_deg: float = -1.0  #: -1: 26 (clumps) / 18 (spheres)
    E_c: float = 300e6
    prep_E_c: float = 0.0  #: E_c during consolidation (0: E_c); paired sensitivity specimens
    nu_c: float = 0.3
    density: float = 2600.0
    beta: float = 0.7
    eta: float = 0.4
    prep_friction_deg: tuple = ()
    prep_growth: int = 10
    prep_steps: int = 1000
    prep_max_blocks: int = 60
    servo_gain: float = 0.2
    dt_safety: float = 0.6
    history_deps: float = 1e-3
    template: str = "paper"
    seed: int = 1
    threads: int = 0

    def __post_init__(self):
        if self.model not in ("clumps", "spheres"):
            raise ValueError(f"model {self.model!r} must be 'clumps' or 'spheres'")
        for name in ("sigma_c", "d50", "d_min", "d_max", "size", "eps1_max", "inertial_number", "E_c",
                     "density"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} = {v} must be > 0")
        if not (math.isfinite(self.prep_E_c) and self.prep_E_c >= 0):
            raise ValueError(f"prep_E_c = {self.prep_E_c} must be >= 0 Pa (0: the test E_c)")
        if self.e0_measure not in ("box", "core"):
            raise ValueError(f"e0_measure = {self.e0_measure!r} must be 'box' (the whole cube) or "
                             "'core' (the cube 1 d50 off its walls)")
        if self.d_min > self.d_max:
            raise ValueError(f"d_min = {self.d_min} m must not exceed d_max = {self.d_max} m")
        if self.size < 4 * self.d_max:
            raise ValueError(f"cube side {self.size} m is smaller than 4 d_max = {4 * self.d_max} m")
        from .shear_box import E_MIN

        if not (math.isfinite(self.e0) and self.e0 >= E_MIN[self.model]):
            raise ValueError(f"e0 = {self.e0} is below what the grading can reach for {self.model} "
                             f"(densest random packing e ~ {E_MIN[self.model]}); use e0 >= {E_MIN[self.model]}")
        if not self.eps1_max < 0.5:
            raise ValueError(f"eps1_max = {self.eps1_max} must be < 0.5 (a fraction, not percent)")

    @property
    def grain_friction(self) -> float:
        if self.grain_friction_deg >= 0:
            return self.grain_friction_deg
        return 26.0 if self.model == "clumps" else 18.0

    @property
    def strain_rate(self) -> float:
        return self.inertial_number * math.sqrt(self.sigma_c / self.density) / self.d50

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["prep_friction_deg"] = list(self.prep_friction_deg)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "TriaxialConfig":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"unknown triaxial parameter(s): {', '.join(unknown)} "
                             f"(valid: {', '.join(sorted(names))})")
        kw = dict(d)
        if "prep_friction_deg" in kw:
            kw["prep_friction_deg"] = tuple(float(a) for a in kw["prep_friction_deg"])
        return cls(**kw)


PRESETS = {
    "paper": dict(size=0.1, eps1_max=0.2, inertial_number=1e-4),
    "quick": dict(size=0.05, eps1_max=0.2),
    "tiny": dict(size=0.03, eps1_max=0.02, inertial_number=1e-2, prep_growth=5, prep_steps=300,
                 prep_max_blocks=10, prep_friction_deg=(0.0,), e0=0.65, e0_tol=0.15, history_deps=2e-3),
}


def make_config(preset="quick", model=None, sigma_c=None, overrides=None) -> TriaxialConfig:
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r} (valid: {', '.join(PRESETS)})")
    d = dict(PRESETS[preset])
    d.update(overrides or {})
    if model is not None:
        d["model"] = model
    if sigma_c is not None:
        d["sigma_c"] = sigma_c
    return TriaxialConfig.from_dict(d)


WALLS = ("bottom", "top", "left", "right", "front", "back")


class Triaxial:
    """The specimen and its six walls; wall w's inner face is at its reference + displacement."""

    def __init__(self, cfg: TriaxialConfig):
        self.cfg = cfg
        rng = np.random.default_rng(cfg.seed)
        s = System(gravity=(0, 0, 0), damping=cfg.prep_damping, dt_safety=cfg.dt_safety,
                   threads=cfg.threads or None)
        E_prep = cfg.prep_E_c or cfg.E_c
        self.grain = s.add_material(Material("grain", E_prep, cfg.nu_c, cfg.grain_friction, cfg.density,
                                             beta=cfg.beta, eta=cfg.eta))
        self.wall_mat = s.add_material(Material("wall", E_prep, cfg.nu_c, 0.0, cfg.density))
        L = cfg.size
        V = L ** 3
        n = int(round(V / ((1 + cfg.e0) * mean_grain_volume(cfg.d_min, cfg.d_max))))
        d = sample_diameters(n, cfg.d_min, cfg.d_max, rng)
        self.grain_volume = float(np.sum(np.pi / 6 * d ** 3))
        if cfg.model == "spheres":
            dc, f0 = d, 0.8
        else:
            from ..clumps import principal_template, shape_metrics
            from .shear_box import _template

            self.template = _template(cfg)
            unit, _ = principal_template(self.template, 1.0)
            dc, f0 = d * shape_metrics(unit, n_points=2**16).d_circ, 0.62
        self.f0 = f0
        # a loose cloud in an enlarged cube; the walls start at its faces
        circ = float(np.sum(np.pi / 6 * (f0 * dc) ** 3))
        Lc = max(L, (circ / 0.28) ** (1 / 3))
        x = random_spheres(0.5 * f0 * dc, (0, 0, 0), (Lc, Lc, Lc), seed=cfg.seed)
        if cfg.model == "spheres":
            s.add_spheres(x, 0.5 * f0 * d, self.grain)
        else:
            s.add_clumps(self.template, f0 * d, x, quat=random_quaternions(n, rng), material=self.grain)
        self.ref = {"bottom": 0.0, "top": Lc, "left": 0.0, "right": Lc, "front": 0.0, "back": Lc}
        normals = {"bottom": (0, 0, 1), "top": (0, 0, -1), "left": (1, 0, 0), "right": (-1, 0, 0),
                   "front": (0, 1, 0), "back": (0, -1, 0)}
        self.axis = {"bottom": 2, "top": 2, "left": 0, "right": 0, "front": 1, "back": 1}
        self.w = {}
        for name in WALLS:
            p = np.zeros(3)
            p[self.axis[name]] = self.ref[name]
            self.w[name] = s.add_wall(name, Plane(p, normals[name]), self.wall_mat)
        self.s = s
        self.n = n

    # ------------------------------------------------------------------ geometry and stress
    def pos(self, name) -> float:
        return self.ref[name] + float(self.s.WS.disp[self.w[name], self.axis[name]])

    def dims(self):
        return (self.pos("right") - self.pos("left"), self.pos("back") - self.pos("front"),
                self.pos("top") - self.pos("bottom"))

    def stresses(self, F=None):
        """(sigma_x, sigma_y, sigma_z) on the right, back and top walls, compression positive
        (wall forces F (Nw, 3): default the last step's)."""
        W, D, H = self.dims()
        F = self.s.WS.force if F is None else F
        return (F[self.w["right"], 0] / (D * H), F[self.w["back"], 1] / (W * H),
                F[self.w["top"], 2] / (W * D))

    def void_ratio(self) -> float:
        W, D, H = self.dims()
        return measure.void_ratio_box(W * D * H, [self.grain_volume])

    def core_void_ratio(self, margin: float | None = None) -> float:
        """Void ratio of the specimen's core, ``margin`` (default d50) off every wall
        (measure.core_void_ratio): the looser wall layer left out."""
        lo = (self.pos("left"), self.pos("front"), self.pos("bottom"))
        hi = (self.pos("right"), self.pos("back"), self.pos("top"))
        return measure.core_void_ratio(lo, hi, self.s.M.x, self.s.M.rad,
                                       self.cfg.d50 if margin is None else margin)

    def servo(self, names, sigma, vmax, gain=None):
        W, D, H = self.dims()
        area = {"top": W * D, "right": D * H, "back": W * H}
        push = {"top": (0, 0, 1), "right": (1, 0, 0), "back": (0, 1, 0)}
        for nm in names:
            self.s.set_servo(self.w[nm], push[nm], sigma * area[nm], gain=gain or self.cfg.servo_gain,
                             vmax=vmax)

    def update_servo_targets(self, names, sigma):
        """Keep the servo force targets equal to sigma times the current wall areas."""
        W, D, H = self.dims()
        area = {"top": W * D, "right": D * H, "back": W * H}
        for nm in names:
            self.s.WS.servo_target[self.w[nm]] = sigma * area[nm]
            self.s.walls[self.w[nm]].servo_target = sigma * area[nm]

    # ------------------------------------------------------------------ stages
    def consolidate(self, log=print):
        """Isotropic growth compaction to sigma_c, friction lowered until e <= e0 + tol."""
        cfg, s = self.cfg, self.s
        s._ensure_ready()
        servos = ("top", "right", "back")
        vprep = max(0.05 * cfg.size / (s.dt * 2e4), 0.05)
        self.servo(servos, cfg.sigma_c, vprep)
        levels = list(cfg.prep_friction_deg) or ([3.0, 0.0] if cfg.model == "spheres" else [10.0, 5.0, 2.0, 0.0])
        s.set_material(self.grain, friction_deg=levels[0], rolling=False)
        f = (1.0 / self.f0) ** (1.0 / cfg.prep_growth)
        for _ in range(cfg.prep_growth):
            s.scale_particles(f)
            s.run(cfg.prep_steps)
            self.update_servo_targets(servos, cfg.sigma_c)
        trace = []
        for mu in levels:
            s.set_material(self.grain, friction_deg=mu)
            es = []
            for k in range(cfg.prep_max_blocks):
                s.run(cfg.prep_steps)
                self.update_servo_targets(servos, cfg.sigma_c)
                e = self.void_ratio() if cfg.e0_measure == "box" else self.core_void_ratio()
                es.append(e)
                sig = np.array(self.stresses())
                ok = np.all(np.abs(sig / cfg.sigma_c - 1) < 0.02)
                # stop at the first block inside the band: waiting for the stresses as well
                # let the E_c/3 specimen compact on to 0.519 (target 0.53 +- 0.01)
                if e <= cfg.e0 + cfg.e0_tol or (ok and len(es) >= 4 and es[-4] - e < 1e-3):
                    break
            trace.append({"friction_deg": mu, "e": e, "blocks": k + 1})
            log(f"  consolidation at friction {mu:4.1f} deg: e = {e:.4f}"
                + (" (core)" if cfg.e0_measure == "core" else ""))
            if e <= cfg.e0 + cfg.e0_tol:
                break
        s.set_material(self.grain, friction_deg=cfg.grain_friction, rolling=cfg.model == "spheres")
        if cfg.prep_E_c and cfg.prep_E_c != cfg.E_c:
            # the specimen of the prep_E_c material, re-equilibrated with the test E_c below
            # (the time step stays that of the stiffer of the two)
            s.set_material(self.grain, E_c=cfg.E_c)
            s.set_material(self.wall_mat, E_c=cfg.E_c)
            if cfg.E_c > cfg.prep_E_c:
                s.set_time_step(min(s.dt, s.critical_time_step() * cfg.dt_safety))
        s.set_damping(cfg.damping)
        for _ in range(cfg.prep_max_blocks):
            s.run(cfg.prep_steps)
            self.update_servo_targets(servos, cfg.sigma_c)
            sig = np.array(self.stresses())
            if np.all(np.abs(sig / cfg.sigma_c - 1) < 0.01) and s.unbalanced_force() < 0.05:
                break
        self.e0 = self.void_ratio()
        self.e0_core = self.core_void_ratio()
        self.trace = trace
        from .shear_box import e0_band_note

        e_t = self.e0 if cfg.e0_measure == "box" else self.e0_core
        log(f"  specimen: {self.n} grains, e0 = {self.e0:.4f}, core (1 d50 off the walls) "
            f"{self.e0_core:.4f}; target {cfg.e0} ({cfg.e0_measure})"
            + e0_band_note(e_t, cfg.e0, cfg.e0_tol))

    def compress(self, history, log=print, progress=None):
        """Axial compression at constant velocity to eps1_max; lateral servos at sigma_c."""
        cfg, s = self.cfg, self.s
        W0, D0, H0 = self.dims()
        V0 = W0 * D0 * H0
        v = cfg.strain_rate * H0
        s.set_servo(self.w["top"], (0, 0, 0), 0.0)
        s.set_wall_velocity(self.w["top"], (0, 0, -v))
        # lateral walls may have to move out faster than the top comes down (dilation)
        # (a proportional servo lags a moving wall by dF/F* = v K_w dt/(g F*): a higher gain)
        self.servo(("right", "back"), cfg.sigma_c, vmax=max(3.0 * v, 1e-6),
                   gain=max(cfg.servo_gain, 0.6))
        step0, t0 = s.step, s.time
        s.mean_wall_forces(reset=True)
        while True:
            W, D, H = self.dims()
            eps1 = (H0 - H) / H0
            sx, sy, sz = self.stresses(s.mean_wall_forces())  # averaged since the last row
            row = {"step": s.step - step0, "time": s.time - t0, "eps1": eps1,
                   "eps_v": (W * D * H - V0) / V0, "sigma1": sz, "sigma3": 0.5 * (sx + sy),
                   "sigma_x": sx, "sigma_y": sy, "e": self.void_ratio(),
                   "coordination": measure.coordination_cs(s.contacts(), s.n_bodies, s.M.body).Z,
                   "kinetic_energy": s.kinetic_energy()}
            history.append(row)
            if progress:
                progress(eps1, row)
            if eps1 >= cfg.eps1_max - 1e-12:
                break
            deps = 1e-4 if eps1 < 2e-3 else cfg.history_deps  # fine rows at the start of the curve
            steps = max(1, int(round(deps * H0 / (v * s.dt))))
            n = min(steps, max(1, int(math.ceil((cfg.eps1_max - eps1) * H0 / (v * s.dt)))))
            s.run(n)
            self.update_servo_targets(("right", "back"), cfg.sigma_c)


def run_triaxial(cfg: TriaxialConfig, folder, log=print, progress=True) -> dict:
    """Consolidate and compress one specimen; writes history.csv and a basic stats.json.
    A folder with stats.json is skipped (returns its stats)."""
    from ..io import History, atomic_write_json, read_json, resolved_config

    folder = os.fspath(folder)
    stats_path = os.path.join(folder, "stats.json")
    if os.path.exists(stats_path):
        return read_json(stats_path)
    os.makedirs(folder, exist_ok=True)
    atomic_write_json(os.path.join(folder, "config.json"), resolved_config(cfg, config=cfg.to_dict()))
    t0 = time.time()
    tx = Triaxial(cfg)
    tx.consolidate(log)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=round(cfg.eps1_max * 1e4) / 100, unit="%", desc="eps1")

    def prog(eps1, row):
        if bar is not None:
            bar.n = round(eps1 * 1e4) / 100
            phi = math.degrees(math.asin(max(-1.0, min(1.0, (row["sigma1"] - row["sigma3"])
                                                   / max(row["sigma1"] + row["sigma3"], 1e-30)))))
            bar.set_postfix_str(f"phi {phi:.1f} deg eps_v {row['eps_v'] * 100:.2f} %", refresh=True)

    with History(os.path.join(folder, "history.csv"), HISTORY_COLUMNS) as h:
        tx.compress(h, log, prog)
    if bar is not None:
        bar.close()
    stats = {"schema": "dembc.triax_stats", "schema_version": 1,
             "config": {"model": cfg.model, "sigma_c": cfg.sigma_c, "e0": tx.e0,
                        "e0_core": tx.e0_core, "d50": cfg.d50,
                        "size": cfg.size, "strain_rate": cfg.strain_rate,
                        "inertial_number": cfg.inertial_number, "resolved": cfg.to_dict()},
             "results": {},
             "run": {"wall_clock_s": time.time() - t0, "steps": tx.s.step, "grains": tx.n,
                     "spheres": tx.s.n_members, "prep_trace": tx.trace},
             "files": {"history": "history.csv"}}
    atomic_write_json(stats_path + ".partial", stats)
    return stats
