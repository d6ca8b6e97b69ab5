"""Triaxial compression runs: the run-folder reader and the measures of dem.md §6.2.

**Signs (this module only): compression positive** for ``eps1``, ``sigma1``, ``sigma3``;
``eps_v`` is **dilation positive** (``eps_v > 0``: the specimen has expanded).  SI units
(Pa, strains as fractions, never percent); angles in degrees only in names ending ``_deg``.

A DEM triax run folder holds (schema ``dembc.triax_stats``, version 1)::

    stats.json   {"schema": "dembc.triax_stats", "schema_version": 1,
                  "config":  {"model": "clumps"|"spheres", "sigma_c" [Pa], "e0", "d50" [m], ...},
                  "results": {"E" [Pa], "nu", "phi_max_deg", "eps1_peak", "psi_deg",
                              "phi_res_deg", ...},
                  "files":   {"history": "history.csv"}}
    history.csv  header with at least eps1, eps_v, sigma1, sigma3; one row per output step,
                 eps1 increasing (strictly) from 0

Measures (pure numpy; the DEM triaxial scenario uses the same functions):

* mobilized friction ``sin phi = (sigma1 - sigma3)/(sigma1 + sigma3)``;
* peak ``phi_max`` and ``eps1`` there, optionally on a centred moving average;
* residual ``phi_res`` = mean of phi over the rows with ``eps1 >= res_from`` (default 0.15);
* dilatancy ``sin psi = r/(2 + r)``, ``r = max d eps_v/d eps1`` (the maximum dilation rate,
  ``eps_v`` dilation positive): this is ``eps_v_dot+ / (2 eps1_dot + eps_v_dot+)``;
* elastic constants over ``0 <= eps1 - eps1[0] <= eps_E``:
  ``E = d(sigma1 - sigma3)/d eps1`` and ``nu = (1 + d eps_v/d eps1)/2``, each as the secant
  over the range and as the initial tangent (slope at the first row of a quadratic
  least-squares fit).  By default (``eps_E = None``) the range ends where the deviator first
  reaches half its peak: the geotechnical **E50** and nu50.  A fixed range such as 0.1 %
  is not quasi-static in the DEM: the platen starts at full speed, and a stress wave needs
  ``2 L eps1_dot / c`` of axial strain for one round trip of the specimen (about 0.07 % in the
  5 cm quick cube and 0.14 % in the paper's 10 cm cube at I = 1e-3), so over the first 0.1 %
  the deviator climbs in steps and the 0.1 % secant read E_c/3 as -80 % (quick) and -34 %
  (paper size) where E50 reads -61 % and -58 % (the paper: -60 %).  E50 is reached at
  eps1 = 0.2-1.6 %, 3-23 round trips (measured, both models, 50-500 kPa).

Derivation of nu (small strains): with the lateral strain ``eps3`` (compression positive; the
specimen bulges, ``eps3 < 0``) the volume change is ``dV/V0 = -(eps1 + 2 eps3)``, so
``eps_v = -(eps1 + 2 eps3)`` and ``eps3 = -(eps1 + eps_v)/2``.  Hence
``nu = -d eps3/d eps1 = (1 + d eps_v/d eps1)/2``.  Check: linear elasticity at constant
sigma3 gives ``eps_v = -(1 - 2 nu) eps1`` and the formula returns nu.  (The DEM's
``eps_v = dV/V0`` with ``V = H W D`` differs from the linear form by O(eps1) relative, i.e.
about eps1/2 relative: < 1 % of nu over the E50 range of 0.2-1.6 %.)
"""
from __future__ import annotations

import csv
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

SCHEMA = "dembc.triax_stats"
SCHEMA_VERSION = 1
MODELS = ("clumps", "spheres")
COLUMNS = ("eps1", "eps_v", "sigma1", "sigma3")
#: fewest history rows accepted (peak, residual window and the elastic range need points)
MIN_ROWS = 10

#: default start of the residual window (eps1 >= 15 %) and range of the elastic constants
RES_FROM = 0.15
EPS_ELASTIC = None   #: None: E50 (the secant to half the peak deviator)


class TriaxError(ValueError):
    """A triax run folder that does not satisfy the contract (one line: file, field, why)."""


# ---------------------------------------------------------------------- data
@dataclass(frozen=True)
class TriaxHistory:
    """One triaxial curve (compression positive; ``eps_v`` dilation positive; Pa)."""
    eps1: np.ndarray
    eps_v: np.ndarray
    sigma1: np.ndarray
    sigma3: np.ndarray
    extra: Mapping[str, np.ndarray] = field(default_factory=dict)   #: other CSV columns

    def __len__(self) -> int:
        return len(self.eps1)

    @property
    def phi_deg(self) -> np.ndarray:
        """Mobilized friction angle [deg]."""
        return mobilized_friction_deg(self.sigma1, self.sigma3)


@dataclass(frozen=True)
class TriaxMeasures:
    """The derived triaxial parameters of one curve (dem.md §6.2)."""
    E: float                #: secant Young's modulus over [0, eps_E] (E50 by default) [Pa]
    nu: float               #: secant Poisson's ratio over the same range
    E_tangent: float        #: initial tangent [Pa]
    nu_tangent: float
    phi_max_deg: float      #: peak mobilized friction [deg]
    eps1_peak: float        #: eps1 at the peak
    phi_res_deg: float      #: mean friction over eps1 >= res_from [deg]
    psi_deg: float          #: dilatancy angle at the maximum dilation rate [deg]
    eps1_psi: float         #: eps1 where the dilation rate is largest
    dilation_rate_max: float  #: max d eps_v / d eps1
    res_from: float
    eps_E: float            #: axial strain range of E, nu (for E50: where q = q_peak/2)
    window: int

    def as_dict(self) -> dict:
        return dict(self.__dict__)

    def results(self) -> dict:
        """The ``results`` block of the contract's stats.json (plus the tangent values and the
        eps1 of the maximum dilation rate)."""
        return {"E": self.E, "nu": self.nu, "phi_max_deg": self.phi_max_deg,
                "eps1_peak": self.eps1_peak, "psi_deg": self.psi_deg,
                "phi_res_deg": self.phi_res_deg, "E_tangent": self.E_tangent,
                "nu_tangent": self.nu_tangent, "eps1_psi": self.eps1_psi, "eps_E": self.eps_E}


@dataclass(frozen=True)
class TriaxConfig:
    model: str
    sigma_c: float          #: confining pressure [Pa]
    e0: float
    d50: float              #: [m]
    extra: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class TriaxRun:
    """A DEM triax run folder: configuration, reported results (None where null), history."""
    config: TriaxConfig
    results: Mapping[str, float | None]
    history: TriaxHistory
    path: str
    files: Mapping[str, str] = field(default_factory=dict)

    @property
    def sigma_c(self) -> float:
        return self.config.sigma_c

    @property
    def label(self) -> str:
        return Path(self.path).name or self.path

    def measures(self, **kw) -> TriaxMeasures:
        return measure(self.history, **kw)


# ---------------------------------------------------------------------- measures
def mobilized_friction_deg(sigma1, sigma3) -> np.ndarray:
    """``phi = asin((sigma1 - sigma3)/(sigma1 + sigma3))`` [deg], compression positive."""
    s1, s3 = np.asarray(sigma1, float), np.asarray(sigma3, float)
    return np.degrees(np.arcsin((s1 - s3) / (s1 + s3)))


def moving_average(x, window: int = 1) -> np.ndarray:
    """Centred moving average over ``window`` (odd) points; shorter windows at the ends."""
    x = np.asarray(x, float)
    w = int(window)
    if w < 1 or w % 2 == 0:
        raise ValueError(f"moving-average window must be an odd integer >= 1, got {window}")
    if w == 1 or x.size == 0:
        return x.copy()
    k = w // 2
    c = np.concatenate([[0.0], np.cumsum(x)])
    i = np.arange(x.size)
    lo, hi = np.maximum(i - k, 0), np.minimum(i + k + 1, x.size)
    return (c[hi] - c[lo]) / (hi - lo)


def peak(eps1, phi_deg, window: int = 1) -> tuple[float, float]:
    """``(phi_max_deg, eps1_peak)``: the largest (moving-averaged) friction and its eps1."""
    eps1 = np.asarray(eps1, float)
    ph = moving_average(phi_deg, window)
    i = int(np.argmax(ph))
    return float(ph[i]), float(eps1[i])


def default_res_from(eps1_max: float) -> float:
    """Residual window start for a run that ends at ``eps1_max``: RES_FROM, or 0.8 eps1_max
    for runs stopped before 1.25 RES_FROM (so that the window keeps its last fifth)."""
    return min(RES_FROM, 0.8 * float(eps1_max))


def residual_friction(eps1, phi_deg, res_from: float = RES_FROM) -> float:
    """Mean friction [deg] over the rows with ``eps1 >= res_from`` (at least two rows)."""
    eps1, ph = np.asarray(eps1, float), np.asarray(phi_deg, float)
    sel = eps1 >= res_from
    if np.count_nonzero(sel) < 2:
        raise ValueError(f"the history ends at eps1 = {eps1[-1]:.4g}, before the residual window "
                         f"eps1 >= {res_from:g} has two rows; lower res_from (--res-from)")
    return float(np.mean(ph[sel]))


def dilation_rate(eps1, eps_v, window: int = 1) -> np.ndarray:
    """``d eps_v / d eps1`` (second-order differences, non-uniform rows allowed) of the
    moving-averaged ``eps_v``; dilation positive."""
    return np.gradient(moving_average(eps_v, window), np.asarray(eps1, float))


def sin_psi_from_rate(rate):
    """``sin psi = r/(2 + r)`` for the dilation rate ``r = d eps_v+/d eps1`` (dem.md §6.2)."""
    r = np.asarray(rate, float)
    return r / (2.0 + r)


def dilatancy(eps1, eps_v, window: int = 1) -> tuple[float, float, float]:
    """``(psi_deg, eps1_at, rate_max)`` at the maximum dilation rate.

    ``sin psi = eps_v_dot+/(2 eps1_dot + eps_v_dot+)`` (eps_v dilation positive); a contractant
    curve (all rates < 0) gives a negative psi.
    """
    r = dilation_rate(eps1, eps_v, window)
    i = int(np.argmax(r))
    return float(np.degrees(np.arcsin(sin_psi_from_rate(r[i])))), float(np.asarray(eps1)[i]), float(r[i])


def strain_at_half_peak(eps1, sigma1, sigma3) -> float:
    """Axial strain (from the first row) where ``q - q[0]`` first reaches half its maximum,
    interpolated linearly between rows: the range of E50."""
    x = np.asarray(eps1, float) - float(np.asarray(eps1, float)[0])
    dq = np.asarray(sigma1, float) - np.asarray(sigma3, float)
    dq = dq - dq[0]
    half = 0.5 * float(np.max(dq))
    if not half > 0:
        raise ValueError("the deviator sigma1 - sigma3 never rises above its first value; "
                         "no E50 (is the history compression positive?)")
    i = int(np.argmax(dq >= half))
    return float(np.interp(half, [dq[i - 1], dq[i]], [x[i - 1], x[i]]))


def elastic_constants(eps1, eps_v, sigma1, sigma3, eps_E: float | None = EPS_ELASTIC) -> dict:
    """E [Pa] and nu over the first ``eps_E`` of axial strain (from the first row); ``None``:
    up to half the peak deviator (E50, nu50).

    Returns ``{"E", "nu"}`` (secants: differences between the first row and the value
    interpolated at ``eps1[0] + eps_E``) and ``{"E_tangent", "nu_tangent"}`` (slopes at the first
    row of quadratic least-squares fits over the range; linear with 2 rows).
    ``E = d(sigma1 - sigma3)/d eps1``, ``nu = (1 + d eps_v/d eps1)/2`` (module docstring).
    """
    e1 = np.asarray(eps1, float)
    x = e1 - e1[0]
    q = np.asarray(sigma1, float) - np.asarray(sigma3, float)
    ev = np.asarray(eps_v, float)
    if eps_E is None:
        eps_E = strain_at_half_peak(e1, sigma1, sigma3)
    if not eps_E > 0:
        raise ValueError(f"eps_E = {eps_E} must be > 0")
    if x[-1] < eps_E:
        raise ValueError(f"the history ends at eps1 = {e1[-1]:.4g}, before the elastic range "
                         f"eps1 <= {eps_E:g}")
    sel = x <= eps_E * (1 + 1e-12)
    n = int(np.count_nonzero(sel))
    if n < 2:
        raise ValueError(f"fewer than 2 rows within the elastic range eps1 <= {eps_E:g} "
                         f"(first step {x[1]:.3g}); write the history more often")
    qE = np.interp(eps_E, x, q) - q[0]
    vE = np.interp(eps_E, x, ev) - ev[0]
    deg = 2 if n >= 3 else 1
    # scaled abscissa keeps the normal equations well conditioned
    t = x[sel] / eps_E
    dq = np.polynomial.polynomial.polyfit(t, q[sel] - q[0], deg)[1] / eps_E
    dv = np.polynomial.polynomial.polyfit(t, ev[sel] - ev[0], deg)[1] / eps_E
    return {"E": qE / eps_E, "nu": 0.5 * (1.0 + vE / eps_E),
            "E_tangent": float(dq), "nu_tangent": float(0.5 * (1.0 + dv)), "eps_E": float(eps_E)}


def measure(history: TriaxHistory, *, window: int = 1, res_from: float = RES_FROM,
            eps_E: float | None = EPS_ELASTIC) -> TriaxMeasures:
    """All measures of one curve; ``window`` smooths the peak and the dilation rate."""
    h = history
    ph = mobilized_friction_deg(h.sigma1, h.sigma3)
    el = elastic_constants(h.eps1, h.eps_v, h.sigma1, h.sigma3, eps_E)
    pmax, epk = peak(h.eps1, ph, window)
    psi, e_psi, rmax = dilatancy(h.eps1, h.eps_v, window)
    return TriaxMeasures(E=float(el["E"]), nu=float(el["nu"]), E_tangent=el["E_tangent"],
                         nu_tangent=el["nu_tangent"], phi_max_deg=pmax, eps1_peak=epk,
                         phi_res_deg=residual_friction(h.eps1, ph, res_from), psi_deg=psi,
                         eps1_psi=e_psi, dilation_rate_max=rmax, res_from=float(res_from),
                         eps_E=float(el["eps_E"]), window=int(window))


# ---------------------------------------------------------------------- reading
# (key, lower, upper, lower open, upper open, unit hint)
_CONFIG_NUM = (("sigma_c", 0.0, 1e9, True, False, "Pa, 0 < sigma_c <= 1e9"),
               ("e0", 0.0, 3.0, True, False, "void ratio, 0 < e0 <= 3"),
               ("d50", 0.0, 0.1, True, False, "metres, 0 < d50 <= 0.1"))
_RESULT_NUM = (("E", 0.0, math.inf, True, False, "Pa, > 0"),
               ("nu", -1.0, 0.5, True, True, "-1 < nu < 0.5"),
               ("phi_max_deg", 0.0, 90.0, False, False, "degrees, 0..90"),
               ("eps1_peak", 0.0, 1.0, False, False, "a fraction, not a percentage, 0..1"),
               ("psi_deg", -90.0, 90.0, False, False, "degrees, -90..90"),
               ("phi_res_deg", 0.0, 90.0, False, False, "degrees, 0..90"))


def _fail(source, where, why) -> TriaxError:
    return TriaxError(f"{source}: field '{where}': {why}")


def _num(sec, key, where, source, lo, hi, lo_open, hi_open, hint, nullable=False):
    name = f"{where}.{key}"
    if key not in sec:
        raise _fail(source, name, "missing")
    v = sec[key]
    if v is None and nullable:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _fail(source, name, f"must be a number ({hint}), got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise _fail(source, name, f"must be finite, got {v}")
    if v < lo or v > hi or (lo_open and v == lo) or (hi_open and v == hi):
        raise _fail(source, name, f"{v:g} is out of range ({hint})")
    return v


def parse_stats(data: Any, source: str = "<stats>") -> tuple[TriaxConfig, dict, dict]:
    """Validate a ``dembc.triax_stats`` object -> ``(config, results, files)``."""
    if not isinstance(data, dict):
        raise TriaxError(f"{source}: not a triax stats object (top level is {type(data).__name__})")
    if data.get("schema") != SCHEMA:
        raise _fail(source, "schema", f"must be {SCHEMA!r}, got {data.get('schema')!r}")
    ver = data.get("schema_version")
    if isinstance(ver, bool) or not isinstance(ver, int) or ver < 1:
        raise _fail(source, "schema_version", f"must be an integer >= 1, got {ver!r}")
    if ver > SCHEMA_VERSION:
        raise _fail(source, "schema_version",
                    f"{ver} is newer than this dembc reads ({SCHEMA_VERSION}); upgrade dembc")
    for sec in ("config", "results", "files"):
        if not isinstance(data.get(sec), dict):
            raise _fail(source, sec, "missing" if sec not in data else "must be an object")
    cfg = data["config"]
    if cfg.get("model") not in MODELS:
        raise _fail(source, "config.model", f"must be one of {', '.join(MODELS)}; got "
                    f"{cfg.get('model')!r}")
    nums = {k: _num(cfg, k, "config", source, *rest) for k, *rest in _CONFIG_NUM}
    config = TriaxConfig(model=cfg["model"], **nums,
                         extra={k: v for k, v in cfg.items() if k not in nums and k != "model"})
    res = data["results"]
    results = {k: _num(res, k, "results", source, *rest, nullable=True) for k, *rest in _RESULT_NUM}
    files = data["files"]
    if not isinstance(files.get("history"), str) or not files["history"]:
        raise _fail(source, "files.history", "missing" if "history" not in files
                    else f"must be a file name, got {files['history']!r}")
    return config, results, dict(files)


def _is_float(c: str) -> bool:
    try:
        float(c)
        return True
    except ValueError:
        return False


def read_history(path, *, sigma_c: float | None = None) -> TriaxHistory:
    """Read and validate a ``history.csv`` (columns :data:`COLUMNS`, extra columns kept).

    Checks: every cell of the four columns a finite number (numeric extra columns are kept,
    others skipped), at least :data:`MIN_ROWS` rows, ``eps1`` strictly
    increasing from ``eps1[0]`` in [-1e-6, 1e-3) and below 1 (a fraction), ``sigma1, sigma3 > 0``;
    with ``sigma_c`` the median ``sigma3`` must lie within a factor 2 of it (units).
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such file (the triax history)")
    with open(p, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if not rows:
        raise TriaxError(f"{p}: empty file; expected a header with {', '.join(COLUMNS)}")
    header = [c.strip() for c in rows[0]]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise TriaxError(f"{p}: header lacks column(s) {', '.join(missing)} (has: "
                         f"{', '.join(header)})")
    if len(set(header)) != len(header):
        raise TriaxError(f"{p}: duplicate column names in the header")
    body = rows[1:]
    if len(body) < MIN_ROWS:
        raise TriaxError(f"{p}: {len(body)} data row(s); at least {MIN_ROWS} are needed")
    for i, r in enumerate(body):
        if len(r) != len(header):
            raise TriaxError(f"{p}: row {i + 2} has {len(r)} cells, the header {len(header)}")
    col = {}
    for j, h in enumerate(header):
        cells = [r[j].strip() for r in body]
        try:
            v = np.array([float(c) for c in cells])
        except ValueError:
            if h not in COLUMNS:
                continue                  # a non-numeric extra column is not ours to judge
            k = next(i for i, c in enumerate(cells) if not _is_float(c))
            raise TriaxError(f"{p}: row {k + 2}, column {h}: {cells[k]!r} is not a number") from None
        if h in COLUMNS and not np.all(np.isfinite(v)):
            k = int(np.nonzero(~np.isfinite(v))[0][0])
            raise TriaxError(f"{p}: row {k + 2}, column {h}: {cells[k]} is not finite")
        col[h] = v
    e1, s1, s3 = col["eps1"], col["sigma1"], col["sigma3"]
    if not -1e-6 <= e1[0] < 1e-3:
        raise TriaxError(f"{p}: column eps1 must start at 0 (got {e1[0]:g})")
    d = np.diff(e1)
    if np.any(d <= 0):
        k = int(np.nonzero(d <= 0)[0][0])
        raise TriaxError(f"{p}: column eps1 must increase strictly; row {k + 3} "
                         f"({e1[k + 1]:g}) follows {e1[k]:g}")
    if e1[-1] >= 1:
        raise TriaxError(f"{p}: column eps1 reaches {e1[-1]:g}; strains are fractions, not percent")
    for name, v in (("sigma1", s1), ("sigma3", s3)):
        if np.any(v <= 0):
            k = int(np.nonzero(v <= 0)[0][0])
            raise TriaxError(f"{p}: row {k + 2}, column {name}: {v[k]:g} must be > 0 [Pa, "
                             "compression positive]")
    if sigma_c is not None:
        med = float(np.median(s3))
        if not 0.5 <= med / sigma_c <= 2.0:
            raise TriaxError(f"{p}: column sigma3 (median {med:g} Pa) does not match "
                             f"config.sigma_c = {sigma_c:g} Pa (units?)")
    extra = {h: v for h, v in col.items() if h not in COLUMNS}
    return TriaxHistory(eps1=e1, eps_v=col["eps_v"], sigma1=s1, sigma3=s3, extra=extra)


def read_run(folder) -> TriaxRun:
    """Read a triax run folder (``stats.json`` + its history); errors name file and field."""
    f = Path(folder)
    if not f.exists():
        raise FileNotFoundError(f"{folder}: no such folder (a triax run folder)")
    if f.is_file() and f.name == "stats.json":
        f = f.parent
    if not f.is_dir():
        raise TriaxError(f"{folder}: not a folder; give a triax run folder holding stats.json")
    sp = f / "stats.json"
    if not sp.is_file():
        raise FileNotFoundError(f"{sp}: no such file (a triax run folder holds stats.json)")
    try:
        data = json.loads(sp.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise TriaxError(f"{sp}: not valid JSON ({exc})") from None
    config, results, files = parse_stats(data, str(sp))
    hist = read_history(f / files["history"], sigma_c=config.sigma_c)
    return TriaxRun(config=config, results=results, history=hist, path=os.fspath(f), files=files)


def write_run(folder, history: TriaxHistory, config: Mapping, results: Mapping | None = None) -> Path:
    """Write a run folder in the contract's layout (tests, synthetic data); returns the folder.

    ``config`` needs model, sigma_c, e0, d50; ``results`` defaults to the measures of the
    history.  Atomic per file.
    """
    from bridge.stats import atomic_write_text

    f = Path(folder)
    f.mkdir(parents=True, exist_ok=True)
    if results is None:
        results = measure(history).results()
    cols = {"eps1": history.eps1, "eps_v": history.eps_v, "sigma1": history.sigma1,
            "sigma3": history.sigma3, **dict(history.extra)}
    lines = [",".join(cols)]
    arr = np.column_stack([np.asarray(v, float) for v in cols.values()])
    lines += [",".join(repr(float(x)) for x in row) for row in arr]
    atomic_write_text(f / "history.csv", "\n".join(lines) + "\n")
    stats = {"schema": SCHEMA, "schema_version": SCHEMA_VERSION, "config": dict(config),
             "results": dict(results), "files": {"history": "history.csv"}}
    atomic_write_text(f / "stats.json", json.dumps(stats, indent=2) + "\n")
    return f
