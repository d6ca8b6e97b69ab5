"""The shear test's specimen: building it, compacting it to e0 and saving it.

:func:`build_specimen` places the grains at reduced size at random in a box higher than the
specimen and adds the walls (bottom saw-tooth of R_n = h_g/d50 with its valleys at z = 0;
periodic mode: a flipped saw-tooth top plate; box mode: a smooth top plane, lateral walls
ending a gap above the tips and two gap closers).  :func:`prepare` grows the grains under
the top servo with the friction lowered stepwise until e <= e0 + e0_tol, restores the test
friction and re-equilibrates (paper section 4.1; docs/shear_box.md, Preparation).
:func:`save_specimen` / :func:`load_specimen` let several shears start from one specimen.
SI units; x shear, y width (periodic), z up.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

import numpy as np

from dembc_common.files import atomic_write_json, read_json

from .. import measure
from ..io import host_cpu
from ..materials import ContactModel, Material
from ..packing import random_spheres
from ..system import System, random_quaternions
from ..walls import Plane, rectangle, saw_tooth
from .grains import CLOUD_SOLID_FRACTION, cloud_grains, e0_band_note
from .shear_config import ShearBoxConfig

__all__ = ["Specimen", "build_specimen", "prepare", "save_specimen", "load_specimen",
           "specimen_meta", "servo_top", "equilibrate", "e0_band_note"]

#: gravity [m/s^2] along -z
GRAVITY = (0, 0, -9.81)
#: the cloud starts this far above the tooth tips [d50] (no grain starts inside a tooth)
CLOUD_CLEARANCE_D50 = 0.05
#: the cloud reaches at least this multiple of the specimen height
CLOUD_HEIGHT_MIN = 1.1
#: box mode: the bottom wall extends this far [m] beyond the box before and after the travel
BOX_WALL_OVERHANG = 5e-3
#: box mode: the lateral walls end this many d_max above the initial top plane
LATERAL_WALL_TOP_DMAX = 5
#: triangle rows across the width of the lateral wall meshes
LATERAL_WALL_ROWS = 3
#: box mode: the gap closers are moved this far down [m] before shearing (out of any reach)
GAP_CLOSER_DROP = 1.0
#: top servo speed limit while compacting: this many shear velocities, at least
#: PREP_VELOCITY_MIN [m/s] (the growth stage needs the plate to follow faster than shearing)
PREP_VELOCITY_FACTOR = 20
PREP_VELOCITY_MIN = 0.2
#: equilibrium: unbalanced force ratio and sigma_n error (fraction) below these
UNBALANCED_TOL = 0.05
#: the core cell of ``e0_core``: this far [d50] off the tooth tips, the top and the lateral
#: walls (periodic: off the tips and the top only), where the walls' looser layers are not
CORE_MARGIN_D50 = 2.0
SIGMA_N_TOL = 0.02
#: a compaction level has stalled when e dropped less than STALL_DE over the last
#: STALL_BLOCKS - 1 blocks (and sigma_n is held)
STALL_DE = 1e-3
STALL_BLOCKS = 4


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
        """Height [m] of the effective top surface above the groove valleys (z)."""
        s = self.system
        return float(self.info["z_top_ref"] + s.WS.disp[self.top, 2])

    def box_volume(self) -> float:
        """Sand-filled volume [m^3]: area x (top height - h_g/2) (whole grooves)."""
        cfg = self.cfg
        return cfg.area * (self.top_height() - 0.5 * cfg.h_g)

    def void_ratio(self) -> float:
        return measure.void_ratio_box(self.box_volume(), [self.grain_volume])


# ============================================================================ building
def _add_materials(s: System, cfg: ShearBoxConfig) -> dict:
    """Grain, bottom wall, top and lateral materials (test friction, no contact moments yet)."""
    def mat(name, friction):
        return s.add_material(Material(name, cfg.E_c, cfg.nu_c, friction, cfg.density,
                                       rolling=False, beta=cfg.beta, eta=cfg.eta))

    return {"grain": mat("grain", cfg.grain_friction), "wall": mat("wall", cfg.wall_friction_deg),
            "top": mat("top", cfg.top_friction), "lateral": mat("lateral", cfg.lateral_friction)}


def _add_grains(s: System, cfg: ShearBoxConfig, rng, material: int) -> dict:
    """Grains at reduced size in a loose cloud; their number is from the target void ratio
    in the final box.  Returns n, the union grain volume [m^3], the scale f0 and the cloud top."""
    periodic = cfg.mode == "periodic"
    g = cloud_grains(cfg, cfg.area * (cfg.height - 0.5 * cfg.h_g), rng)
    n, d, f0 = g.n, g.d, g.f0
    # loose cloud of circumscribing spheres at scale f0, random sequential addition
    x_lo = 0.0 if periodic else 0.5 * cfg.d_max      # box: half a grain off the lateral walls
    x_hi = cfg.length if periodic else cfg.length - 0.5 * cfg.d_max
    z_lo = cfg.h_g + CLOUD_CLEARANCE_D50 * cfg.d50
    z_hi = max(z_lo + g.cloud_volume / (CLOUD_SOLID_FRACTION * (x_hi - x_lo) * cfg.width),
               CLOUD_HEIGHT_MIN * cfg.height)
    x = random_spheres(0.5 * f0 * g.d_circ, (x_lo, 0.0, z_lo), (x_hi, cfg.width, z_hi),
                       period=(cfg.length if periodic else 0.0, cfg.width, 0.0), seed=cfg.seed)
    if cfg.model == "spheres":
        s.add_spheres(x, 0.5 * f0 * d, material)
    else:
        s.add_clumps(g.template, f0 * d, x, quat=random_quaternions(n, rng), material=material)
    return {"n": n, "grain_volume": g.grain_volume, "f0": f0, "z_hi": z_hi}


def _add_walls(s: System, cfg: ShearBoxConfig, z_hi: float, mats: dict) -> tuple[dict, float]:
    """Walls in their frames (geometry at zero displacement); returns (wall ids by name,
    z_top_ref: the effective top surface [m] at zero top displacement)."""
    sg = cfg.s_g_d50 * cfg.d50
    walls = {}
    z_top = z_hi + 0.5 * cfg.d_max
    if cfg.mode == "periodic":
        walls["bottom"] = s.add_wall("bottom", saw_tooth(cfg.Rn, cfg.d50, 0.0, cfg.length,
                                                         cfg.width, s_g=sg), mats["wall"])
        top_mesh = saw_tooth(cfg.top_Rn, cfg.d50, 0.0, cfg.length, cfg.width,
                             s_g=sg, z0=z_top + cfg.top_Rn * cfg.d50, flip=True)
        walls["top"] = s.add_wall("top", top_mesh, mats["top"])
        return walls, z_top + 0.5 * cfg.top_Rn * cfg.d50  # teeth fill half of the plate's groove layer
    u_far = cfg.u_max + BOX_WALL_OVERHANG
    walls["bottom"] = s.add_wall("bottom", saw_tooth(cfg.Rn, cfg.d50, -BOX_WALL_OVERHANG,
                                                     cfg.length + u_far, cfg.width, s_g=sg),
                                 mats["wall"])
    walls["top"] = s.add_wall("top", Plane((0, 0, z_top), (0, 0, -1)), mats["wall"])
    z_gap = cfg.h_g + cfg.gap_d_max * cfg.d_max
    z_high = z_top + LATERAL_WALL_TOP_DMAX * cfg.d_max
    ny, lat = LATERAL_WALL_ROWS, mats["lateral"]
    for name, x0 in (("left", 0), ("right", cfg.length)):
        walls[name] = s.add_wall(name, rectangle((x0, 0, z_gap), (0, cfg.width, 0),
                                                 (0, 0, z_high - z_gap), ny, 1), lat)
    # gap closers during preparation (moved away before shearing)
    for name, x0 in (("left_gap", 0), ("right_gap", cfg.length)):
        walls[name] = s.add_wall(name, rectangle((x0, 0, -cfg.d50), (0, cfg.width, 0),
                                                 (0, 0, z_gap + cfg.d50), ny, 1), lat)
    return walls, z_top


def build_specimen(cfg: ShearBoxConfig) -> Specimen:
    """Grains at reduced size placed at random in the box, walls, materials (no motion yet)."""
    rng = np.random.default_rng(cfg.seed)
    period = (cfg.length if cfg.mode == "periodic" else 0.0, cfg.width, 0.0)
    s = System(period=period, gravity=GRAVITY, damping=cfg.prep_damping,
               dt_safety=cfg.dt_safety, mass_scale=cfg.density_scaling,
               threads=cfg.threads or None,
               contact=ContactModel(facet_double_edge=cfg.facet_double_edge),
               sphere_orientation=cfg.sphere_orientation)
    mats = _add_materials(s, cfg)
    g = _add_grains(s, cfg, rng, mats["grain"])
    walls, z_top_ref = _add_walls(s, cfg, g["z_hi"], mats)
    return Specimen(s, cfg, walls, g["grain_volume"],
                    {"n_grains": g["n"], "z_top_ref": z_top_ref, "f0": g["f0"], "materials": mats})


# ============================================================================ preparation
def servo_top(sp: Specimen, vmax: float):
    """Top wall on the servo holding sigma_n (speed limit ``vmax`` [m/s])."""
    cfg = sp.cfg
    sp.system.set_servo(sp.top, (0, 0, 1), cfg.sigma_n * cfg.area, gain=cfg.servo_gain, vmax=vmax)


def equilibrate(sp: Specimen, max_blocks: int, tol_ub: float = UNBALANCED_TOL,
                 tol_sigma: float = SIGMA_N_TOL, e_stop: float | None = None,
                 de_stall: float = STALL_DE):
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
            if len(es) >= STALL_BLOCKS and es[-STALL_BLOCKS] - e < de_stall and err < tol_sigma:
                return k + 1, "stalled"
        elif err < tol_sigma and s.unbalanced_force() < tol_ub:
            return k + 1, "equilibrium"
    return max_blocks, "max_blocks"


def _compact(sp: Specimen, log) -> list:
    """Growth in ``prep_growth`` steps at the first friction level, then the levels in turn
    until e <= e0 + e0_tol; returns the trace (friction, e, blocks, stop reason per level)."""
    cfg, s, mats = sp.cfg, sp.system, sp.info["materials"]
    levels = cfg.prep_friction_levels
    for m in (mats["grain"], mats["wall"], mats["top"], mats["lateral"]):
        s.set_material(m, friction_deg=levels[0], rolling=False)
    f = (1.0 / sp.info["f0"]) ** (1.0 / cfg.prep_growth)
    for _ in range(cfg.prep_growth):
        s.scale_particles(f)
        s.run(cfg.prep_steps)
    trace = []
    for mu in levels:
        for m in (mats["grain"], mats["wall"], mats["top"], mats["lateral"]):
            s.set_material(m, friction_deg=mu)
        blocks, why = equilibrate(sp, cfg.prep_max_blocks, e_stop=cfg.e0 + cfg.e0_tol)
        e = sp.void_ratio()
        trace.append({"friction_deg": mu, "e": e, "blocks": blocks, "stop": why})
        log(f"  compaction at friction {mu:4.1f} deg: e = {e:.4f} ({blocks} blocks, {why})")
        if e <= cfg.e0 + cfg.e0_tol:
            break
    return trace


def _restore_test_materials(sp: Specimen):
    """The test friction and (spheres) contact moments; box mode: open the gap."""
    cfg, s, mats = sp.cfg, sp.system, sp.info["materials"]
    roll = cfg.model == "spheres"
    s.set_material(mats["grain"], friction_deg=cfg.grain_friction, rolling=roll)
    s.set_material(mats["wall"], friction_deg=cfg.wall_friction_deg, rolling=roll and cfg.rolling_at_walls)
    s.set_material(mats["top"], friction_deg=cfg.top_friction, rolling=roll and cfg.rolling_at_walls)
    s.set_material(mats["lateral"], friction_deg=cfg.lateral_friction,
                   rolling=roll and cfg.rolling_at_walls)
    if cfg.mode == "box":
        for name in ("left_gap", "right_gap"):
            s.move_wall(sp.walls[name], (0, 0, -GAP_CLOSER_DROP))


def prepare(cfg: ShearBoxConfig, log=print, fail_path=None) -> Specimen:
    """Growth compaction under sigma_n with reduced friction, then the test friction.

    The friction of grain-grain and grain-wall contacts steps down through
    ``cfg.prep_friction_levels`` until e <= e0 + e0_tol; the achieved e0 is reported.
    ``fail_path``: where a runaway saves the last good state (default: ``System``'s,
    failed_state.npz in the working directory).
    """
    t0 = time.time()
    sp = build_specimen(cfg)
    s = sp.system
    if fail_path is not None:
        s.fail_path = os.fspath(fail_path)
    s.finalize()
    servo_top(sp, max(PREP_VELOCITY_FACTOR * cfg.shear_velocity, PREP_VELOCITY_MIN))
    trace = _compact(sp, log)
    _restore_test_materials(sp)
    s.set_damping(cfg.damping)
    blocks, why = equilibrate(sp, cfg.prep_max_blocks)
    sp.info.update({"e0": sp.void_ratio(), "e0_core": core_void_ratio(sp),
                    "prep_trace": trace, "prep_equilibrium": why,
                    "prep_wall_s": time.time() - t0, "prep_steps": s.step,
                    "prep_cpu": host_cpu(),
                    "z_top0": sp.top_height()})
    e0 = sp.info["e0"]
    log(f"  specimen: {sp.info['n_grains']} grains, e0 = {e0:.4f} "
        f"(core {CORE_MARGIN_D50:g} d50 off the walls: {sp.info['e0_core']:.4f}) "
        f"(target {cfg.e0}), height {sp.top_height() * 1e3:.3f} mm, {time.time() - t0:.0f} s"
        + e0_band_note(e0, cfg.e0, cfg.e0_tol))
    return sp


def core_void_ratio(sp: Specimen) -> float:
    """The void ratio of the specimen's core, ``CORE_MARGIN_D50`` off the tooth tips, the
    top and the lateral walls, over the whole periodic width (and length, periodic mode)
    (:func:`dem.measure.core_void_ratio`, 2^18 Sobol points).  The box's e0
    (:meth:`Specimen.void_ratio`) also counts the grooves and the looser grain layers at the
    walls, a few per cent of the reduced box's volume (docs/shear_box.md, Preparation)."""
    cfg, s = sp.cfg, sp.system
    m = CORE_MARGIN_D50 * cfg.d50
    periodic = cfg.mode == "periodic"
    lo = (0.0, 0.0, cfg.h_g)
    hi = (cfg.length, cfg.width, sp.top_height())
    return measure.core_void_ratio(lo, hi, s.M.x, s.M.rad, (0.0 if periodic else m, 0.0, m),
                                   n_points=2 ** 18,
                                   period=(cfg.length if periodic else 0.0, cfg.width, 0.0))


# ============================================================================ files
def save_specimen(sp: Specimen, folder):
    """specimen.npz (engine state) + specimen.json (bookkeeping); atomic."""
    os.makedirs(folder, exist_ok=True)
    sp.system.save(os.path.join(folder, "specimen.npz"))
    atomic_write_json(os.path.join(folder, "specimen.json"), specimen_meta(sp))


def specimen_meta(sp: Specimen) -> dict:
    """The JSON bookkeeping of a specimen (config, wall ids, grain volume, info)."""
    return {"config": sp.cfg.to_dict(), "walls": sp.walls, "grain_volume": sp.grain_volume,
            "info": sp.info}


def load_specimen(folder, cfg: ShearBoxConfig | None = None, name="specimen", meta=None) -> Specimen:
    """``{name}.npz`` + ``{name}.json`` of ``folder`` (``meta``: the JSON, already read).
    ``cfg`` replaces the stored configuration (and sets the threads)."""
    meta = meta or read_json(os.path.join(folder, f"{name}.json"))
    cfg0 = ShearBoxConfig.from_dict(meta["config"])
    s = System.load(os.path.join(folder, f"{name}.npz"),
                    threads=(cfg.threads if cfg and cfg.threads else None))
    if cfg is not None and cfg.facet_double_edge != s.contact.facet_double_edge:
        s.set_contact(facet_double_edge=cfg.facet_double_edge)  # one specimen, both conventions
    if cfg is not None and cfg.sphere_orientation != s.sphere_orientation:
        s.set_sphere_orientation(cfg.sphere_orientation)  # the motion is the same
    return Specimen(s, cfg or cfg0, {k: int(v) for k, v in meta["walls"].items()},
                    float(meta["grain_volume"]), meta["info"])
