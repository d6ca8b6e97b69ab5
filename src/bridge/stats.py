"""``InterfaceStats``: the statistics of one DEM interface-shear run (``stats.json``).

The DEM writes one ``stats.json`` per run folder; the bridge reads, validates and fits
them.  Layout (schema ``dembc.interface_stats``, version 1)::

    {"schema": "dembc.interface_stats", "schema_version": 1,
     "config":  {"Rn", "d50" [m], "model", "sigma_n" [Pa], "e0", "box" [m, m, m], "mode",
                 "velocity" [m/s], "density_scaling", "seed", ...extra keys},
     "results": {"phi_peak_deg", "u_peak" [m], "phi_res_deg", "eps_v_res",
                 "coordination_max", "coordination_res", "u_x" [m], "slip_u" [m], "B",
                 "omega" [rad], "A" (or null), "n_prime" [N], "t_prime" [N],
                 "m_prime" [N m], "C" (or null), "t_s_d50" (or null), "inertial_number_max",
                 optional "<name>_err" standard errors, ...extra keys},
     "run": {"wall_clock_s", "steps", "spheres", "grains"},
     "files": {"history": "history.csv", "profiles": "profiles.csv"}}

Signs: x is the shear direction; omega is clockwise positive (front view); eps_v is
dilation positive; t' is positive when it resists the shear; m' is signed, clockwise
positive.  A = omega*d50/slip_u (undefined, null, when slip_u = 0), B = slip_u/u_x,
C = t'*d50/m' (null when m' = 0).

Loading validates every field; any problem raises :class:`StatsError` (a ValueError)
with one line naming the file and the field.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

from dembc_common.files import atomic_write_text, read_json
from dembc_common.validate import Range, check_field, check_schema

SCHEMA = "dembc.interface_stats"
SCHEMA_VERSION = 1

MODELS = ("clumps", "spheres")
#: the reading of omega of runs written before stats.json named it (``omega_reading``,
#: 2026-12-24): the accumulated rotation, dem.wall_measures.OMEGA_DEFAULT
LEGACY_OMEGA_READING = "accumulated"
MODES = ("box", "periodic")


class StatsError(ValueError):
    """A ``stats.json`` that does not satisfy the contract (one line: file, field, why)."""


@dataclass(frozen=True)
class StatsConfig:
    """The resolved run configuration (SI units); ``extra`` keeps all other keys."""
    Rn: float                 #: normalized wall roughness R_n >= 0
    d50: float                #: mean grain diameter [m]
    model: str                #: "clumps" | "spheres"
    sigma_n: float            #: normal stress [Pa]
    e0: float                 #: void ratio achieved before shearing
    box: tuple                #: (Lx, Ly, Lz) [m]
    mode: str                 #: "box" | "periodic"
    velocity: float           #: box velocity [m/s]
    density_scaling: float    #: mass-scaling factor (1 = none)
    seed: int                 #: random seed of the packing
    extra: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class StatsResults:
    """Measured interface statistics at the peak and residual state (SI units)."""
    phi_peak_deg: float         #: peak wall friction angle [deg]
    u_peak: float               #: box displacement at the peak [m]
    phi_res_deg: float          #: residual wall friction angle [deg]
    eps_v_res: float            #: residual volumetric strain, dilation positive
    coordination_max: float
    coordination_res: float
    u_x: float                  #: box displacement at the residual state [m]
    slip_u: float               #: mean x-displacement of the wall grains [m]
    B: float                    #: slip ratio u/u_x
    omega: float                #: mean rotation of the wall grains [rad], clockwise +
    A: float | None             #: omega*d50/u; None when slip_u == 0
    n_prime: float              #: vertical wall force on the wall grains [N]
    t_prime: float              #: horizontal wall force, positive resisting shear [N]
    m_prime: float              #: wall moment about the grain centres [N m], clockwise +
    C: float | None             #: t'*d50/m'; None when m' == 0
    t_s_d50: float | None       #: shear-zone thickness / d50; None when undefined
    inertial_number_max: float
    errors: Mapping[str, float | None] = field(default_factory=dict)  #: name -> std. error
    extra: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class RunInfo:
    """Cost of the run: wall-clock seconds, integration steps, member spheres and grains
    (rigid bodies); ``extra`` keeps the other keys of the ``run`` section."""
    wall_clock_s: float
    steps: int
    spheres: int
    grains: int
    extra: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class InterfaceStats:
    """One DEM run: configuration, results, cost and the paths of its tables."""
    config: StatsConfig
    results: StatsResults
    run: RunInfo
    files: Mapping[str, str]
    schema_version: int = SCHEMA_VERSION
    path: str | None = field(default=None, compare=False)   #: where it was read from

    @property
    def Rn(self) -> float:
        return self.config.Rn

    @property
    def model(self) -> str:
        return self.config.model

    def value(self, name: str) -> float | None:
        """A result by name: a field ("A", "B", "C", ...) or a key kept in ``extra``
        (e.g. ``phi_bottom_res_deg``); None where the run does not have it."""
        if name in _RESULT_FIELDS:
            return getattr(self.results, name)
        v = self.results.extra.get(name)
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None

    @property
    def omega_reading(self) -> str:
        """The reading of omega behind ``omega`` and ``A`` (docs/measurements.md, "omega:
        three readings")."""
        return self.results.extra.get("omega_reading", LEGACY_OMEGA_READING)

    def with_omega_reading(self, name: str) -> "InterfaceStats":
        """This run with the wall grains' omega and A = omega d50/u in the reading ``name``
        (one of its ``omega_readings``); B, C, the profiles and t_s are unchanged, and so is
        the resolvability rule (A null where the slip is below ``A_slip_min_d50``).  The
        standard errors of A and omega, which belong to the run's own reading, are dropped.
        :class:`StatsError` naming the run when it has no such reading."""
        if name == self.omega_reading:
            return self
        ex = self.results.extra
        om = ex.get("omega_readings") or {}
        if name not in om:
            have = ", ".join(sorted(om)) if om else f"only {self.omega_reading!r}"
            raise StatsError(
                f"{self.label}: no {name!r} reading of omega (the run has {have}); a spheres "
                "run records every reading only with --set sphere_orientation=true, and runs "
                "written before 2026-12-24 only the accumulated one")
        slip = self.results.slip_u
        A = (ex.get("A_readings") or {}).get(name)
        extra = {**ex, "omega_reading": name,
                 "A_raw": om[name] * self.config.d50 / slip if slip else None}
        errors = {k: v for k, v in self.results.errors.items() if k not in ("A", "omega")}
        return replace(self, results=replace(self.results, omega=float(om[name]), A=A,
                                             errors=errors, extra=extra))

    def err(self, name: str) -> float | None:
        """The standard error of a result (from ``<name>_err``), or None if not given."""
        return self.results.errors.get(name)

    @property
    def label(self) -> str:
        return self.path or f"Rn={self.Rn:g} seed={self.config.seed}"

    # ---- JSON -------------------------------------------------------------------
    def to_dict(self) -> dict:
        c, r, u = self.config, self.results, self.run
        config = {"Rn": c.Rn, "d50": c.d50, "model": c.model, "sigma_n": c.sigma_n,
                  "e0": c.e0, "box": list(c.box), "mode": c.mode, "velocity": c.velocity,
                  "density_scaling": c.density_scaling, "seed": c.seed, **dict(c.extra)}
        results = {name: getattr(r, name) for name in _RESULT_FIELDS}
        results.update({f"{k}_err": v for k, v in r.errors.items()})
        results.update(dict(r.extra))
        run = {"wall_clock_s": u.wall_clock_s, "steps": u.steps, "spheres": u.spheres,
               "grains": u.grains, **dict(u.extra)}
        return {"schema": SCHEMA, "schema_version": self.schema_version, "config": config,
                "results": results, "run": run, "files": dict(self.files)}

    @classmethod
    def from_dict(cls, data: Any, source: str = "<stats>") -> "InterfaceStats":
        """Validate and build; raises :class:`StatsError` naming ``source`` and the field."""
        return _parse(data, source)

    @classmethod
    def read(cls, path: str | os.PathLike) -> "InterfaceStats":
        """Read ``stats.json`` (or a run folder holding one)."""
        p = Path(path)
        if p.is_dir():
            p = p / "stats.json"
        return _parse(read_json(p, StatsError), str(p), path=str(p))   # FileNotFoundError: the user's

    def write(self, path: str | os.PathLike) -> None:
        """Write atomically (temp file in the same folder, then os.replace)."""
        _parse(self.to_dict(), str(path))          # never write what we could not read
        atomic_write_text(path, json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n")


def read_stats(path: str | os.PathLike) -> InterfaceStats:
    """Shorthand for :meth:`InterfaceStats.read`."""
    return InterfaceStats.read(path)


# ---- validation -------------------------------------------------------------------
# The bounds catch unit slips (mm for m, percent for fractions) as well as unphysical values.
_INF = math.inf
_CONFIG_NUM = {
    "Rn": Range(0.0, _INF, unit="normalized roughness"),
    "d50": Range(0.0, 0.1, lo_open=True, unit="metres"),
    "sigma_n": Range(0.0, 1e9, lo_open=True, unit="Pa"),
    "e0": Range(0.0, 3.0, lo_open=True, unit="void ratio"),
    "velocity": Range(0.0, 100.0, lo_open=True, unit="m/s"),
    "density_scaling": Range(0.0, _INF, lo_open=True, unit="factor"),
}
_RESULT_NUM = {
    "phi_peak_deg": Range(0.0, 90.0, unit="degrees"),
    "u_peak": Range(0.0, 1.0, unit="metres"),
    "phi_res_deg": Range(0.0, 90.0, unit="degrees"),
    "eps_v_res": Range(-1.0, 1.0, lo_open=True, hi_open=True, unit="a fraction, not a percentage"),
    "coordination_max": Range(0.0, 30.0, unit="contacts per grain"),
    "coordination_res": Range(0.0, 30.0, unit="contacts per grain"),
    "u_x": Range(0.0, 1.0, lo_open=True, unit="metres"),
    "slip_u": Range(-1.0, 1.0, unit="metres"),
    "B": Range(-0.25, 1.25, unit="the fraction u/u_x, about 0..1, not a percentage"),
    "omega": Range(unit="rad"),
    "A": Range(unit="dimensionless, or null when slip_u = 0"),
    "n_prime": Range(unit="N"),
    "t_prime": Range(unit="N"),
    "m_prime": Range(unit="N m"),
    "C": Range(unit="dimensionless, or null when m_prime = 0"),
    "t_s_d50": Range(0.0, _INF, unit="multiples of d50, or null when undefined"),
    "inertial_number_max": Range(0.0, 1.0, unit="dimensionless"),
}
_RESULT_FIELDS = tuple(_RESULT_NUM)
_STDERR = Range(0.0, _INF, unit="standard error, or null")
_SECONDS = Range(0.0, _INF, unit="seconds")
_NULLABLE = {"A", "C", "t_s_d50"}   # t_s: null when omega never falls to 5 % of its maximum


def _fail(source: str, where: str, why: str) -> StatsError:
    return StatsError(f"{source}: field '{where}': {why}")


def _section(data: Mapping, key: str, source: str) -> Mapping:
    if key not in data:
        raise _fail(source, key, "missing")
    if not isinstance(data[key], dict):
        raise _fail(source, key, f"must be an object, got {type(data[key]).__name__}")
    return data[key]


def _number(sec: Mapping, key: str, where: str, source: str, rng: Range,
            nullable: bool = False) -> float | None:
    return check_field(sec, key, where, rng, nullable=nullable,
                       fail=lambda n, why: _fail(source, n, why))


def _integer(sec: Mapping, key: str, where: str, source: str, lo=None) -> int:
    return check_field(sec, key, where, Range(-_INF if lo is None else lo), integer=True,
                       fail=lambda n, why: _fail(source, n, why))


def _choice(sec: Mapping, key: str, where: str, source: str, choices) -> str:
    name = f"{where}.{key}"
    if key not in sec:
        raise _fail(source, name, "missing")
    if sec[key] not in choices:
        raise _fail(source, name, f"must be one of {', '.join(choices)}; got {sec[key]!r}")
    return sec[key]


def _parse(data: Any, source: str, path: str | None = None) -> InterfaceStats:
    if not isinstance(data, dict):
        raise StatsError(f"{source}: not a stats object (top level is {type(data).__name__})")
    ver = check_schema(data, SCHEMA, SCHEMA_VERSION, fail=lambda n, why: _fail(source, n, why))

    cfg = _section(data, "config", source)
    nums = {k: _number(cfg, k, "config", source, rng) for k, rng in _CONFIG_NUM.items()}
    box = cfg.get("box")
    if "box" not in cfg:
        raise _fail(source, "config.box", "missing")
    if (not isinstance(box, list) or len(box) != 3
            or any(isinstance(b, bool) or not isinstance(b, (int, float)) for b in box)
            or not all(math.isfinite(b) and 0 < b <= 10 for b in box)):
        raise _fail(source, "config.box", f"must be [Lx, Ly, Lz] in metres, each in (0, 10]; "
                    f"got {box!r}")
    config = StatsConfig(
        model=_choice(cfg, "model", "config", source, MODELS),
        mode=_choice(cfg, "mode", "config", source, MODES),
        seed=_integer(cfg, "seed", "config", source),
        box=tuple(float(b) for b in box), **nums,
        extra={k: v for k, v in cfg.items() if k not in nums and k not in
               ("model", "mode", "seed", "box")})

    res = _section(data, "results", source)
    vals = {k: _number(res, k, "results", source, rng, nullable=k in _NULLABLE)
            for k, rng in _RESULT_NUM.items()}
    errors = {}
    for k, v in res.items():
        if k.endswith("_err"):
            errors[k[:-4]] = _number(res, k, "results", source, _STDERR, nullable=True)
    if vals["slip_u"] == 0.0 and vals["A"] is not None:
        raise _fail(source, "results.A", "slip_u = 0, so A = omega*d50/u is undefined "
                    "(fully rough wall): write null")
    if vals["m_prime"] == 0.0 and vals["C"] is not None:
        raise _fail(source, "results.C", "m_prime = 0, so C = t'*d50/m' is undefined: "
                    "write null")
    extra = {k: v for k, v in res.items() if k not in vals and not k.endswith("_err")}
    results = StatsResults(errors=errors, extra=extra, **vals)

    run_sec = _section(data, "run", source)
    run = RunInfo(
        wall_clock_s=_number(run_sec, "wall_clock_s", "run", source, _SECONDS),
        steps=_integer(run_sec, "steps", "run", source, lo=0),
        spheres=_integer(run_sec, "spheres", "run", source, lo=0),
        grains=_integer(run_sec, "grains", "run", source, lo=0),
        extra={k: v for k, v in run_sec.items()
               if k not in ("wall_clock_s", "steps", "spheres", "grains")})

    files = _section(data, "files", source)
    for k in ("history", "profiles"):
        if not isinstance(files.get(k), str):
            raise _fail(source, f"files.{k}", "missing" if k not in files
                        else f"must be a file name, got {files[k]!r}")
    return InterfaceStats(config=config, results=results, run=run, files=dict(files),
                          schema_version=ver, path=path)
