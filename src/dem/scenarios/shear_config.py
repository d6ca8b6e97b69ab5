"""Configuration of the direct interface shear test: :class:`ShearBoxConfig`, the presets and
how a run folder's stored configuration is compared with a new one.

The grain, contact and preparation fields come from :class:`~dem.scenarios.grains.GrainConfig`;
the fields below are the test's own (geometry, loading, output).  Every field is declared with
:func:`dembc_common.validate.param` (type from the annotation, range and unit in its metadata),
so ``--set height=abc``, ``seed=1.5``, ``residual=[1]``, NaN, inf or a negative length are
refused in one line naming the field before any folder is created.  SI units; angles in
degrees where named ``*_deg``; x is the shear direction, y the (periodic) width, z up from
the groove valleys.
"""
from __future__ import annotations

from typing import ClassVar

import json
import math
from dataclasses import dataclass

from dembc_common.validate import ConfigError, param

from .grains import GrainConfig

__all__ = ["ShearBoxConfig", "PRESETS", "MODES", "LATERAL_WALL_MOTIONS", "make_config", "config_changes", "LEGACY_VALUES"]

MODES = ("box", "periodic")
#: box mode: how the lateral walls move vertically while shearing (docs/shear_box.md, Walls)
LATERAL_WALL_MOTIONS = ("held", "follow")
#: relative round-off allowed in length / s_g before a periodic length is not a whole number
#: of grooves (lengths typed in mm give ratios like 15.999999999999998)
GROOVE_COUNT_TOL = 1e-6
#: round-off [m] allowed when the residual window ends at u_max
U_TOL = 1e-12


@dataclass(frozen=True)
class ShearBoxConfig(GrainConfig):
    """Configuration of one shear test: the grains of :class:`GrainConfig` plus geometry,
    loading and output (SI units; angles in degrees where named ``*_deg``)."""

    WHAT: ClassVar[str] = "shear-test parameter"

    Rn: float = param(1.0, ge=0, unit="h_g/d50")  #: normalized roughness of the bottom wall
    mode: str = param("periodic", choices=MODES)  #: "box" (the paper's) or "periodic" (infinite interface)
    s_g_d50: float = param(2.0, gt=0, unit="d50")  #: groove spacing
    length: float = param(8e-3, gt=0, unit="m")  #: x: box length l, or the periodic length
    width: float = param(3e-3, gt=0, unit="m")  #: y: periodic width D
    height: float = param(10e-3, gt=0, unit="m")  #: z: specimen height above the groove valleys at the start of shearing
    sigma_n: float = param(1e5, gt=0, unit="Pa")  #: normal stress held by the top servo
    u_max: float = param(7e-3, gt=0, unit="m")  #: total shear displacement
    residual: tuple = param((6e-3, 7e-3), ge=0, unit="m", length=2)  #: u_x window (lo, hi) of the residual state
    u_profile: float = param(0.0, ge=0, unit="m")  #: u_x of the residual snapshot (profiles, A, B); 0: end of the window
    h_ref_d50: float = param(10.0, gt=0, unit="d50")  #: shear-zone thickness assumed to turn I into a velocity
    velocity: float = param(0.0, ge=0, unit="m/s")  #: shear velocity override; 0: from the inertial number
    density_scaling: float = param(1.0, gt=0)  #: factor on the grain masses (mass scaling)
    wall_friction_deg: float = param(18.0, ge=0, lt=90.0, unit="deg")  #: bottom wall (paper section 4.1)
    top_friction_deg: float = param(-1.0, ge=-1.0, lt=90.0, unit="deg")  #: periodic top plate; -1: grain friction
    lateral_friction_deg: float = param(-1.0, ge=-1.0, lt=90.0, unit="deg")  #: box lateral walls; -1: wall friction
    rolling_at_walls: bool = param(True)  #: spheres: contact moments at wall contacts too
    facet_double_edge: bool = param(False)  #: YADE's facet convention (one contact per flank: doubled at ridges); for comparison with YADE only
    sphere_orientation: bool = param(False)  #: spheres: integrate their orientation too, so that every reading of omega (A_readings) is measured; clumps always
    top_Rn: float = param(1.0, ge=0, unit="h_g/d50")  #: roughness of the periodic top plate
    gap_d_max: float = param(1.0, ge=0, unit="d_max")  #: box mode: gap below the lateral walls above the tips
    lateral_walls: str = param("held", choices=LATERAL_WALL_MOTIONS)  #: box mode: lateral walls held at their height, or following the top plate vertically
    servo_vmax_factor: float = param(5.0, gt=0, unit="shear velocities")  #: top servo speed limit while shearing
    history_du: float = param(5e-5, gt=0, unit="m")  #: u_x between history rows
    snapshot_du: float = param(1e-3, gt=0, unit="m")  #: u_x between VTU snapshots
    residual_snapshots: int = param(5, ge=1)  #: interface samples over the residual window
    checkpoint_s: float = param(120.0, gt=0, unit="s")  #: wall-clock time between checkpoints
    save_residual_states: bool = param(True)  #: keep the engine state of every residual sample (residual_KK.npz) for re-measuring

    def __post_init__(self):
        super().__post_init__()        # field types and ranges, grading, e0
        for name in ("top_friction_deg", "lateral_friction_deg"):
            v = getattr(self, name)
            if v < 0 and v != -1.0:
                raise ConfigError(f"{name}: {v:g} must be -1 (the default friction) or an "
                                  "angle in [0, 90) deg")
        small = 4 * self.d_max
        for name in ("length", "width", "height"):
            if getattr(self, name) < small:
                raise ConfigError(f"box {name} = {getattr(self, name):.4g} m is smaller than "
                                  f"4 d_max = {small:.4g} m")
        for name, rn in (("Rn", self.Rn), ("top_Rn", self.top_Rn)):
            if rn * self.d50 >= self.height:
                raise ConfigError(f"{name} = {rn:g}: the tooth height {name} d50 = "
                                  f"{rn * self.d50:.4g} m must be below the specimen height "
                                  f"{self.height:.4g} m (valid: 0 <= {name} < "
                                  f"{self.height / self.d50:g} with d50 = {self.d50:g} m)")
        if self.mode == "periodic":
            sg = self.s_g_d50 * self.d50
            if abs(self.length / sg - round(self.length / sg)) > GROOVE_COUNT_TOL:
                raise ConfigError(f"periodic length {self.length} m must be a whole number of "
                                  f"grooves (s_g = {sg} m)")
        lo, hi = self.residual
        if not (0 <= lo < hi <= self.u_max + U_TOL):
            raise ConfigError(f"residual window {self.residual} must satisfy 0 <= lo < hi <= "
                              f"u_max = {self.u_max}")
        if self.u_profile and not (0 < self.u_profile <= self.u_max):
            raise ConfigError(f"u_profile = {self.u_profile} must be in (0, u_max = {self.u_max}] "
                              "(0: the end of the residual window)")

    # -------------------------------------------------------------- derived values
    @property
    def h_g(self) -> float:
        """Tooth height of the bottom wall [m]."""
        return self.Rn * self.d50

    @property
    def top_friction(self) -> float:
        """Friction angle [deg] of the periodic top plate."""
        return self.top_friction_deg if self.top_friction_deg >= 0 else self.grain_friction

    @property
    def lateral_friction(self) -> float:
        """Friction angle [deg] of the box's lateral walls."""
        return self.lateral_friction_deg if self.lateral_friction_deg >= 0 else self.wall_friction_deg

    @property
    def area(self) -> float:
        """Sheared area length x width [m^2]."""
        return self.length * self.width

    @property
    def shear_velocity(self) -> float:
        """v = I h_ref sqrt(sigma_n / (s rho)) / d50 [m/s] (s = density scaling)."""
        if self.velocity > 0:
            return self.velocity
        h_ref = self.h_ref_d50 * self.d50
        return self.inertial_number * h_ref * math.sqrt(
            self.sigma_n / (self.density_scaling * self.density)) / self.d50

    @property
    def profile_u(self) -> float:
        """u_x [m] of the profile snapshot."""
        return self.u_profile or self.residual[1]


PRESETS = {
    # the paper: 100 x 5 x 20 mm box, u_x to 8 mm, residual state at 7 mm (hours)
    "paper": dict(mode="box", length=0.1, width=5e-3, height=0.02, u_max=8e-3,
                  residual=(6.5e-3, 7.5e-3), u_profile=7e-3),
    # the paper's test at reduced size (docs/shear_box.md, the box-size study): box mode,
    # 32 x 6 x 20 d50, lateral walls held at their height, sheared to 10 d50 with the
    # residual window 8-10 d50 (minutes)
    # (designed for I = 6.5e-4: the measured zone I of single history rows fluctuates up to
    # 1.4x the design value, and must stay below 1e-3)
    "quick": dict(mode="box", length=16e-3, width=3e-3, height=10e-3, u_max=5e-3,
                  residual=(4e-3, 5e-3), dt_safety=0.7,
                  inertial_number=6.5e-4),
    # the quick box at the paper's length (docs/shear_box.md, "What the quick box does not
    # reproduce"): the zone's thickness needs it (spheres at R_n = 1: t_s 11.0 d50 against
    # 6.2 at 16 mm); about 6x the quick box's cost
    "long": dict(mode="box", length=0.1, width=3e-3, height=10e-3, u_max=5e-3,
                 residual=(4e-3, 5e-3), dt_safety=0.7, inertial_number=6.5e-4),
    # the reduced test before 2026-12-18: periodic in x with a rough top plate (an infinite
    # interface between two rough walls: the zone may leave the bottom wall on rough walls)
    "quick_periodic": dict(mode="periodic", length=8e-3, width=3e-3, height=10e-3, u_max=7e-3,
                           residual=(6e-3, 7e-3), dt_safety=0.7, inertial_number=6.5e-4),
    # the default-run test of eqs 7-9 (tests/test_wall_laws_from_dem.py): a box of
    # 16 x 6 x 10 d50 sheared 4 d50 at I = 1e-3 (about a minute per case; at 12 d50 long
    # the slip at R_n = 1 read B = 0.21-0.24 against 0.05 at 16 d50 and in quick)
    "ci": dict(mode="box", length=8e-3, width=3e-3, height=5e-3, u_max=2e-3,
               residual=(1.5e-3, 2e-3), inertial_number=1e-3,
               snapshot_du=1e-3),
    # tests only: a few hundred grains, fast loading (not quasi-static)
    "tiny": dict(mode="periodic", length=4e-3, width=3e-3, height=4e-3, u_max=6e-4,
                 residual=(4e-4, 6e-4), inertial_number=1e-2, prep_growth=6, prep_steps=500,
                 prep_max_blocks=12, prep_friction_deg=(0.0,), e0=0.65, e0_tol=0.1,
                 history_du=2e-5, snapshot_du=3e-4, checkpoint_s=1e9),
}


def make_config(preset: str = "quick", Rn: float | None = None, model: str | None = None,
                overrides: dict | None = None) -> ShearBoxConfig:
    """Preset, then TOML/--set ``overrides``, then the explicit R_n and model.  R_n or the
    model given both in ``overrides`` and explicitly must agree (give each once)."""
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r} (valid: {', '.join(PRESETS)})")
    d = dict(PRESETS[preset])
    d.update(overrides or {})
    for key, value, option in (("Rn", Rn, "--rn"), ("model", model, "--model")):
        if value is None:
            continue
        if key in (overrides or {}) and overrides[key] != value:
            raise ConfigError(f"--set {key}={_text(overrides[key])} (or {key} in --config) "
                              f"conflicts with {option} {_text(value)}: give {key} once")
        d[key] = value
    return ShearBoxConfig.from_dict(d)


def _text(v) -> str:
    return format(v, "g") if isinstance(v, float) else str(v)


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
