"""Triaxial compression of a cubic specimen between six rigid smooth walls (paper section 3).

Stages: growth compaction under an isotropic stress sigma_c with reduced friction (the
friction stepped down until e <= e0), the test friction restored, then axial compression:
the top wall moves down at a constant velocity (engineering strain rate from the inertial
number I = eps_rate d50 sqrt(rho/sigma_c)) while the right and back walls hold sigma_c
by servo; the bottom, left and front walls are fixed.  Compression positive for stresses
and axial strain; eps_v positive for dilation (the specimen grew).

Writes config.json, history.csv (eps1, eps_v, sigma1, sigma3, e, ...) and, once the curve
is measured (dem.triax_measures: E50, nu50, phi_max, eps1 at the peak, psi, phi_res), the
complete stats.json (schema ``dembc.triax_stats``, read by bridge.triax).
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from dembc_common.files import atomic_write_json, read_json
from dembc_common.validate import ConfigError, param

from .. import measure
from ..materials import Material
from ..packing import random_spheres
from ..system import System, random_quaternions
from ..triax_measures import (HISTORY_FILE, STATS_FILE, TriaxHistory, stats_record, stats_results,
                              write_stats)
from ..walls import Plane
from .grains import CLOUD_SOLID_FRACTION, GrainConfig, cloud_grains, e0_band_note

HISTORY_COLUMNS = ["step", "time", "eps1", "eps_v", "sigma1", "sigma3", "sigma_x", "sigma_y", "e",
                   "coordination", "kinetic_energy"]
#: the record of a simulated run whose curve is not measured yet (a measurement that failed,
#: or a folder from before the scenario measured its own runs)
PARTIAL_FILE = STATS_FILE + ".partial"
E0_MEASURES = ("box", "core")   #: the whole cube, or its core 1 d50 off every wall
#: smallest cube side in d_max (the tiny preset's 30 mm cube): below it the loose layer next
#: to the walls is most of the specimen
MIN_SIZE_D_MAX = 4.0
WALL_FRICTION_DEG = 0.0          #: smooth rigid walls (paper section 3)

# preparation: the shear box's recipe (docs/shear_box.md "Preparation"); the loose cloud's
# grains and constants come from grains.cloud_grains
#: servo speed limit while compacting: PREP_VMAX_SIDE of the cube side per PREP_VMAX_STEPS
#: steps, and at least PREP_VMAX_MIN [m/s]
PREP_VMAX_SIDE, PREP_VMAX_STEPS, PREP_VMAX_MIN = 0.05, 2e4, 0.05
#: a compaction level also ends when the stresses are within PREP_STRESS_TOL of sigma_c and
#: e fell by less than STALL_DE over the last STALL_BLOCKS blocks (as the shear box)
PREP_STRESS_TOL, STALL_BLOCKS, STALL_DE = 0.02, 4, 1e-3
#: final equilibrium at the test friction: stresses within 1 % of sigma_c and the unbalanced
#: force ratio below 0.05 (docs/shear_box.md)
EQ_STRESS_TOL, EQ_UNBALANCED = 0.01, 0.05

# compression
#: lateral servo speed limit in top-wall speeds: dilation may move them out faster than the
#: top comes down; LATERAL_VMAX_MIN [m/s] keeps a limit at a vanishing strain rate
LATERAL_VMAX_FACTOR, LATERAL_VMAX_MIN = 3.0, 1e-6
#: lowest lateral servo gain while compressing: a proportional servo lags a moving wall by
#: dF/F* = v K_w dt/(g F*), so the lateral walls need a higher gain than the compaction's
LATERAL_GAIN_MIN = 0.6
#: history rows every FINE_DEPS of eps1 up to FINE_UNTIL: the start of the curve (the stress
#: wave's round trips, ~0.07 % in the quick cube) needs rows for the elastic range
FINE_DEPS, FINE_UNTIL = 1e-4, 2e-3
EPS1_END_TOL = 1e-12             #: rounding of eps1 at the row that reaches eps1_max
STRESS_FLOOR = 1e-30             #: [Pa] keeps the progress bar's phi finite at zero stress


@dataclass(frozen=True)
class TriaxialConfig(GrainConfig):
    """One triaxial test (SI; the paper's grains are 10x the sand: d50 = 5 mm).

    The grain, contact and preparation fields are :class:`GrainConfig`'s; those whose
    triaxial default differs are redeclared here, then the fields of the test itself.
    """

    WHAT: ClassVar[str] = "triaxial parameter"

    d50: float = param(5e-3, gt=0, le=0.1, unit="m")  #: 10x the sand's, as in the paper
    d_min: float = param(2.5e-3, gt=0, le=0.1, unit="m")
    d_max: float = param(7.5e-3, gt=0, le=0.1, unit="m")
    e0: float = param(0.53, gt=0, le=3.0, unit="void ratio")
    prep_growth: int = param(10, ge=1)
    dt_safety: float = param(0.6, gt=0, le=1.0)
    sigma_c: float = param(2e5, gt=0, unit="Pa")  #: confining pressure
    size: float = param(0.05, gt=0, unit="m")  #: cube side
    #: which e the preparation targets: "box" (whole cube) or "core" (1 d50 off the walls)
    e0_measure: str = param("box", choices=E0_MEASURES)
    eps1_max: float = param(0.15, gt=0, lt=0.5, unit="a fraction, not percent")
    #: E_c during consolidation (0: E_c); paired sensitivity specimens
    prep_E_c: float = param(0.0, ge=0, unit="Pa, 0: the test E_c")
    history_deps: float = param(1e-3, gt=0, unit="axial strain")  #: eps1 between history rows

    def __post_init__(self):
        super().__post_init__()
        if self.size < MIN_SIZE_D_MAX * self.d_max:
            raise ConfigError(f"cube side {self.size} m is smaller than {MIN_SIZE_D_MAX:g} d_max = "
                              f"{MIN_SIZE_D_MAX * self.d_max} m")

    @property
    def strain_rate(self) -> float:
        """Engineering axial strain rate [1/s] of the inertial number I."""
        return self.inertial_number * math.sqrt(self.sigma_c / self.density) / self.d50


PRESETS = {
    "paper": dict(size=0.1, eps1_max=0.2, inertial_number=1e-4),
    "quick": dict(size=0.05, eps1_max=0.2),
    "tiny": dict(size=0.03, eps1_max=0.02, inertial_number=1e-2, prep_growth=5, prep_steps=300,
                 prep_max_blocks=10, prep_friction_deg=(0.0,), e0=0.65, e0_tol=0.15, history_deps=2e-3),
}


def make_config(preset="quick", model=None, sigma_c=None, overrides=None) -> TriaxialConfig:
    """The preset, then the overrides (TOML file, --set), then the explicit ``model`` and
    ``sigma_c``; an explicit value that contradicts the overrides is refused (ConfigError)."""
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r} (valid: {', '.join(PRESETS)})")
    ov = dict(overrides or {})
    d = {**PRESETS[preset], **ov}
    for key, value in (("model", model), ("sigma_c", sigma_c)):
        if value is None:
            continue
        if key in ov and ov[key] != value:
            raise ConfigError(f"{key} given twice: {value!r} (the {key} argument, --"
                              f"{key.replace('_', '-')}) and {ov[key]!r} (the overrides, --config "
                              "or --set); give it once")
        d[key] = value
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
        self.wall_mat = s.add_material(Material("wall", E_prep, cfg.nu_c, WALL_FRICTION_DEG, cfg.density))
        L = cfg.size
        V = L ** 3
        g = cloud_grains(cfg, V, rng)
        n, d, f0 = g.n, g.d, g.f0
        self.grain_volume, self.template, self.f0 = g.grain_volume, g.template, f0
        # a loose cloud in an enlarged cube; the walls start at its faces
        Lc = max(L, (g.cloud_volume / CLOUD_SOLID_FRACTION) ** (1 / 3))
        x = random_spheres(0.5 * f0 * g.d_circ, (0, 0, 0), (Lc, Lc, Lc), seed=cfg.seed)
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
        s.finalize()
        servos = ("top", "right", "back")
        vprep = max(PREP_VMAX_SIDE * cfg.size / (s.dt * PREP_VMAX_STEPS), PREP_VMAX_MIN)
        self.servo(servos, cfg.sigma_c, vprep)
        levels = cfg.prep_friction_levels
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
                ok = np.all(np.abs(sig / cfg.sigma_c - 1) < PREP_STRESS_TOL)
                # stop at the first block inside the band: waiting for the stresses as well
                # let the E_c/3 specimen compact on to 0.519 (target 0.53 +- 0.01)
                stalled = (ok and len(es) >= STALL_BLOCKS
                           and es[-STALL_BLOCKS] - e < STALL_DE)
                if e <= cfg.e0 + cfg.e0_tol or stalled:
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
            if (np.all(np.abs(sig / cfg.sigma_c - 1) < EQ_STRESS_TOL)
                    and s.unbalanced_force() < EQ_UNBALANCED):
                break
        self.e0 = self.void_ratio()
        self.e0_core = self.core_void_ratio()
        self.trace = trace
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
        self.servo(("right", "back"), cfg.sigma_c, vmax=max(LATERAL_VMAX_FACTOR * v, LATERAL_VMAX_MIN),
                   gain=max(cfg.servo_gain, LATERAL_GAIN_MIN))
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
            if eps1 >= cfg.eps1_max - EPS1_END_TOL:
                break
            deps = FINE_DEPS if eps1 < FINE_UNTIL else cfg.history_deps
            steps = max(1, int(round(deps * H0 / (v * s.dt))))
            n = min(steps, max(1, int(math.ceil((cfg.eps1_max - eps1) * H0 / (v * s.dt)))))
            s.run(n)
            self.update_servo_targets(("right", "back"), cfg.sigma_c)


def _progress_bar(cfg: TriaxialConfig, enabled: bool):
    """``(progress(eps1, row), close())`` of a tqdm bar in per cent of eps1 (no-ops if disabled)."""
    if not enabled:
        return None, lambda: None
    from tqdm import tqdm

    def pct(eps1):
        return round(eps1 * 1e4) / 100       # per cent, two decimals

    bar = tqdm(total=pct(cfg.eps1_max), unit="%", desc="eps1")

    def prog(eps1, row):
        bar.n = pct(eps1)
        phi = _row_friction_deg(row["sigma1"], row["sigma3"])
        bar.set_postfix_str(f"phi {phi:.1f} deg eps_v {row['eps_v'] * 100:.2f} %", refresh=True)

    return prog, bar.close


def _row_friction_deg(sigma1: float, sigma3: float) -> float:
    """asin((sigma1 - sigma3)/(sigma1 + sigma3)) [deg] of one row, clipped (for the log)."""
    s = (sigma1 - sigma3) / max(sigma1 + sigma3, STRESS_FLOOR)
    return math.degrees(math.asin(max(-1.0, min(1.0, s))))


def run_triaxial(cfg: TriaxialConfig, folder, log=print, progress=True) -> dict:
    """Consolidate and compress one specimen, measure the curve; returns the stats.

    Writes config.json, history.csv and stats.json (complete: config, results, run, files).
    A folder with stats.json is skipped (returns its stats); one holding the partial record
    of a simulated run (stats.json.partial) is measured, not simulated again.
    """
    from ..io import History, resolved_config

    folder = os.fspath(folder)
    stats_path = os.path.join(folder, STATS_FILE)
    if os.path.exists(stats_path):
        return read_json(stats_path)
    partial = os.path.join(folder, PARTIAL_FILE)
    if os.path.exists(partial):
        return _measure_and_write(folder, read_json(partial))
    os.makedirs(folder, exist_ok=True)
    atomic_write_json(os.path.join(folder, "config.json"), resolved_config(cfg, config=cfg.to_dict()))
    t0 = time.time()
    tx = Triaxial(cfg)
    tx.s.fail_path = os.path.join(folder, "failed_state.npz")  # a runaway's last good state
    tx.consolidate(log)
    prog, close = _progress_bar(cfg, progress)
    with History(os.path.join(folder, HISTORY_FILE), HISTORY_COLUMNS) as h:
        tx.compress(h, log, prog)
    close()
    config = {"model": cfg.model, "sigma_c": cfg.sigma_c, "e0": tx.e0, "e0_core": tx.e0_core,
              "d50": cfg.d50, "size": cfg.size, "strain_rate": cfg.strain_rate,
              "inertial_number": cfg.inertial_number, "resolved": cfg.to_dict()}
    run = {"wall_clock_s": time.time() - t0, "steps": tx.s.step, "grains": tx.n,
           "spheres": tx.s.n_members, "prep_trace": tx.trace}
    return _measure_and_write(folder, stats_record(config, {}, run))


def _measure_and_write(folder: str, record: dict) -> dict:
    """``record`` with the results of its history.csv (dem.triax_measures.stats_results),
    written as stats.json.  If the measures fail the record is kept as stats.json.partial
    (a rerun measures again without simulating) and the error is raised."""
    from ..io import read_history

    cols = read_history(os.path.join(folder, record["files"]["history"]))
    history = TriaxHistory(eps1=cols["eps1"], eps_v=cols["eps_v"], sigma1=cols["sigma1"],
                           sigma3=cols["sigma3"])
    partial = os.path.join(folder, PARTIAL_FILE)
    try:
        results = stats_results(history)
    except ValueError:
        atomic_write_json(partial, record)
        raise
    stats = {**record, "results": results}
    write_stats(folder, stats)
    if os.path.exists(partial):
        os.remove(partial)
    return stats
