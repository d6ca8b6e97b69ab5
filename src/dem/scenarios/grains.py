"""The grain and preparation parameters shared by the shear test and the triaxial test.

Both scenarios build the same sand (paper section 2: d50, a uniform grading by number in
[d_min, d_max], clumps of 4 spheres or spheres with contact moments, eqs 1-5) and compact it
the same way (growth under servo-controlled walls with the friction lowered stepwise).  Each
scenario's configuration inherits :class:`GrainConfig`; fields are declared with
:func:`dembc_common.validate.param`, so type and range are checked (with one-line messages)
before a scenario creates any folder.  SI units; angles in degrees where named ``*_deg``.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import ClassVar, Mapping  # noqa: F401 - ClassVar: dataclasses reads the annotation

from dembc_common.validate import ConfigError, param, validate_fields, validate_instance

__all__ = ["GrainConfig", "E_MIN", "MODELS", "GRAIN_FRICTION_DEG", "PREP_FRICTION_DEG",
           "CLOUD_SCALE", "CLOUD_SOLID_FRACTION", "SHAPE_POINTS", "CloudGrains", "cloud_grains",
           "clump_template", "e0_band_note"]

MODELS = ("clumps", "spheres")
#: densest random packings of the grading (e0 below these is rejected as unreachable)
E_MIN = {"spheres": 0.45, "clumps": 0.35}
#: inter-particle friction of the paper's calibration (section 3): clumps 26 deg, spheres 18 deg
GRAIN_FRICTION_DEG = {"clumps": 26.0, "spheres": 18.0}
#: friction levels [deg] of the compaction when ``prep_friction_deg`` is empty: spheres reach
#: their densest at 0 deg after one step, clumps interlock and reach e0 = 0.55 near 5 deg
#: (docs/shear_box.md, Preparation)
PREP_FRICTION_DEG = {"spheres": (3.0, 0.0), "clumps": (10.0, 5.0, 2.0, 0.0)}
#: size of the grains in the loose cloud as a fraction of their final size (spheres: of d,
#: clumps: of the circumscribing sphere), small enough for random sequential addition
CLOUD_SCALE = {"spheres": 0.8, "clumps": 0.62}
#: solid fraction of the loose cloud, which sets its size (random sequential addition
#: slows down sharply above about 0.3)
CLOUD_SOLID_FRACTION = 0.28
#: Monte Carlo points of the clump shape metrics (d_circ to 1e-3)
SHAPE_POINTS = 2**16


@dataclass(frozen=True)
class GrainConfig:
    """

    #: what a field is called in messages ("unknown <WHAT>(s): ...")
    WHAT: ClassVar[str] = "parameter"Sand, contact law and preparation (the shear test's defaults; the triaxial test
    overrides the grain size, its grains being 10x the sand's as in the paper)."""

    model: str = param("spheres", choices=MODELS)  #: "clumps" (4-sphere grains) or "spheres" (with contact moments)
    d50: float = param(5e-4, gt=0, le=0.1, unit="m")
    d_min: float = param(2.5e-4, gt=0, le=0.1, unit="m")  #: grading: d_eq uniform by number in [d_min, d_max]
    d_max: float = param(7.5e-4, gt=0, le=0.1, unit="m")
    e0: float = param(0.55, gt=0, le=3.0, unit="void ratio")  #: target initial void ratio (union grain volumes)
    e0_tol: float = param(0.01, gt=0, le=1.0, unit="void ratio")
    inertial_number: float = param(1e-3, gt=0, le=1.0)  #: I <= 1e-3 is quasi-static (paper section 4.1)
    damping: float = param(0.08, ge=0, lt=1.0)  #: Cundall damping while testing (eq 5)
    prep_damping: float = param(0.3, ge=0, lt=1.0)  #: Cundall damping while compacting
    grain_friction_deg: float = param(-1.0, ge=-1.0, lt=90.0, unit="deg")  #: -1: 26 (clumps) / 18 (spheres)
    E_c: float = param(300e6, gt=0, unit="Pa")  #: contact modulus (eq 2)
    nu_c: float = param(0.3, ge=0, le=1.0)  #: K_s/K_n (eq 3)
    density: float = param(2600.0, gt=0, unit="kg/m^3")
    beta: float = param(0.7, ge=0)  #: rolling stiffness factor (eq 4)
    eta: float = param(0.4, ge=0)  #: rolling strength factor (eq 4)
    prep_friction_deg: tuple = param((), ge=0, lt=90.0, unit="deg")  #: friction levels of compaction; (): (3, 0) spheres, (10, 5, 2, 0) clumps
    prep_growth: int = param(12, ge=1)  #: growth increments of the compaction
    prep_steps: int = param(1000, ge=1)  #: damped steps per growth increment / equilibration block
    prep_max_blocks: int = param(60, ge=1)
    servo_gain: float = param(0.2, gt=0, le=1.0)  #: g_s of the wall servos (docs/engine.md; > 1 overshoots)
    dt_safety: float = param(0.5, gt=0, le=1.0)  #: time step as a fraction of the critical one
    template: str = param("paper")  #: clump template: "paper", "prolate" or a TOML/CSV path
    seed: int = param(1, ge=0)  #: fixes the packing (numpy SeedSequence: >= 0)
    threads: int = param(0, ge=0)  #: numba threads; 0: all cores

    def __post_init__(self):
        validate_instance(self)
        if self.grain_friction_deg < 0 and self.grain_friction_deg != -1.0:
            raise ConfigError(f"grain_friction_deg: {self.grain_friction_deg:g} must be -1 (the "
                              "model's default) or an angle in [0, 90) deg")
        if self.d_min > self.d_max:
            raise ConfigError(f"d_min = {self.d_min} m must not exceed d_max = {self.d_max} m")
        if not (self.d_min <= self.d50 <= self.d_max):
            raise ConfigError(f"d50 = {self.d50} m must lie in the grading [d_min, d_max] = "
                              f"[{self.d_min}, {self.d_max}] m")
        if not (math.isfinite(self.e0) and self.e0 >= E_MIN[self.model]):
            raise ConfigError(f"e0 = {self.e0} is below what the grading can reach for "
                              f"{self.model} (densest random packing e ~ {E_MIN[self.model]}); "
                              f"use e0 >= {E_MIN[self.model]}")

    def to_dict(self) -> dict:
        """Plain values (tuples as lists), the keys of config.json."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: Mapping):
        """Built from user values, each checked against its field's schema first (unknown
        keys, types, ranges, tuple lengths: one-line :class:`ConfigError`)."""
        return cls(**validate_fields(cls, d, what=cls.WHAT))

    @property
    def grain_friction(self) -> float:
        """Inter-particle friction angle [deg] of the test."""
        if self.grain_friction_deg >= 0:
            return self.grain_friction_deg
        return GRAIN_FRICTION_DEG[self.model]

    @property
    def prep_friction_levels(self) -> list:
        """Friction angles [deg] the compaction steps down through (first: the growth stage)."""
        return list(self.prep_friction_deg) or list(PREP_FRICTION_DEG[self.model])


def clump_template(template: str):
    """The clump template named by a config's ``template``: "paper", "prolate", a CSV or a
    TOML file (:class:`dem.clumps.ClumpTemplate`)."""
    from ..clumps import ClumpTemplate, paper_prolate_template, paper_template

    if template == "paper":
        return paper_template()
    if template == "prolate":
        return paper_prolate_template()
    if template.endswith(".csv"):
        return ClumpTemplate.from_csv(template)
    return ClumpTemplate.from_toml(template)


def e0_band_note(e0: float, target: float, tol: float) -> str:
    """Empty inside target +- tol, else why the preparation ended outside (for the log)."""
    if abs(e0 - target) <= tol:
        return ""
    return (f"; outside e0 +- e0_tol = {target} +- {tol}"
            + (": the packing stalled above it" if e0 > target else
               ": it compacted past the band within one block (lower prep_steps)"))


@dataclass(frozen=True)
class CloudGrains:
    """The grains of a specimen before growth: equivalent diameters ``d`` [m] (uniform by
    number in [d_min, d_max]), circumscribing diameters ``d_circ`` [m] at full size (= d for
    spheres), the cloud scale ``f0``, the union grain volume [m^3] at full size and the clump
    template (None for spheres)."""

    d: object
    d_circ: object
    f0: float
    grain_volume: float
    template: object = None

    @property
    def n(self) -> int:
        return len(self.d)

    @property
    def cloud_volume(self) -> float:
        """Volume of the circumscribing spheres at the cloud scale [m^3]."""
        import numpy as np

        return float(np.sum(np.pi / 6 * (self.f0 * self.d_circ) ** 3))


def cloud_grains(cfg: GrainConfig, volume: float, rng) -> CloudGrains:
    """The grains that fill ``volume`` [m^3] at the target void ratio e0 (their number from
    the mean grain volume of the grading), sampled with ``rng``."""
    import numpy as np

    from ..packing import mean_grain_volume, sample_diameters

    n = int(round(volume / ((1 + cfg.e0) * mean_grain_volume(cfg.d_min, cfg.d_max))))
    d = sample_diameters(n, cfg.d_min, cfg.d_max, rng)
    grain_volume = float(np.sum(np.pi / 6 * d ** 3))
    if cfg.model == "spheres":
        return CloudGrains(d, d, CLOUD_SCALE[cfg.model], grain_volume)
    from ..clumps import principal_template, shape_metrics

    template = clump_template(cfg.template)
    unit, _ = principal_template(template, 1.0)
    d_circ = d * shape_metrics(unit, n_points=SHAPE_POINTS).d_circ
    return CloudGrains(d, d_circ, CLOUD_SCALE[cfg.model], grain_volume, template)
