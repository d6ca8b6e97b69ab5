"""Triaxial compression runs: the run-folder reader (contract ``dembc.triax_stats``).

**Signs: compression positive** for ``eps1``, ``sigma1``, ``sigma3``; ``eps_v`` is
**dilation positive** (``eps_v > 0``: the specimen has expanded).  SI units (Pa, strains as
fractions, never percent); angles in degrees only in names ending ``_deg``.

A DEM triax run folder (written by ``dem.scenarios.triaxial.run_triaxial``; the layout and
the measures are those of :mod:`dem.triax_measures`, re-exported here) holds::

    stats.json   {"schema": "dembc.triax_stats", "schema_version": 1,
                  "config":  {"model": "clumps"|"spheres", "sigma_c" [Pa], "e0", "d50" [m], ...},
                  "results": {"E" [Pa], "nu", "phi_max_deg", "eps1_peak", "psi_deg",
                              "phi_res_deg", ..., "measures_version"},
                  "files":   {"history": "history.csv"}}
    history.csv  header with at least eps1, eps_v, sigma1, sigma3; one row per output step,
                 eps1 increasing (strictly) from 0

This module only reads run folders (:func:`read_stats`, :func:`read_run`); folders from
before the scenario wrote its own results (``stats.json.partial`` and no stats.json) or with
results of older measures are measured in memory, never rewritten.  :func:`write_run` makes
a folder from a history computed elsewhere (synthetic curves, other codes), through the
scenario's own stats writer.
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

from dem.scenarios.grains import MODELS
from dem.triax_measures import (EPS_ELASTIC, HISTORY_FILE, MEASURES_VERSION, RES_FROM, SCHEMA,
                                SCHEMA_VERSION, STATS_FILE, TriaxHistory, TriaxMeasures,
                                default_res_from, dilatancy, dilation_rate, elastic_constants,
                                measure, mobilized_friction_deg, moving_average, peak,
                                residual_friction, sin_psi_from_rate, stats_record, stats_results,
                                strain_at_half_peak, write_stats)
from dembc_common.validate import Range, check_field, check_schema

__all__ = ["TriaxError", "TriaxConfig", "TriaxRun", "parse_stats", "read_history", "read_stats",
           "read_run", "write_run", "is_finished", "TriaxHistory", "TriaxMeasures", "measure",
           "mobilized_friction_deg", "moving_average", "peak", "default_res_from",
           "residual_friction", "dilation_rate", "sin_psi_from_rate", "dilatancy",
           "strain_at_half_peak", "elastic_constants", "stats_results", "SCHEMA",
           "SCHEMA_VERSION", "MEASURES_VERSION", "RES_FROM", "EPS_ELASTIC", "MODELS", "COLUMNS",
           "MIN_ROWS", "run_folder_name"]

COLUMNS = ("eps1", "eps_v", "sigma1", "sigma3")
#: fewest history rows accepted (peak, residual window and the elastic range need points)
MIN_ROWS = 10
#: the first eps1 of a history: 0 up to rounding below, and before the first fine row
#: (1e-4 apart in the DEM) above
EPS1_START = (-1e-6, 1e-3)
#: accepted median sigma3 / config.sigma_c: the servo holds sigma3 within a few per cent, a
#: factor 2 off is a unit slip (kPa for Pa)
SIGMA3_MATCH = (0.5, 2.0)
#: the scenario's record of a simulation whose results are not measured yet (written by
#: dembc before the scenario measured its own runs, or when measuring failed)
PARTIAL_FILE = STATS_FILE + ".partial"


def run_folder_name(sigma_c: float) -> str:
    """The run folder of one confining pressure ``sigma_c`` [Pa]: ``sc<sigma_c in kPa>k``
    (``dembc triax`` and the pipeline's triax stage)."""
    return f"sc{sigma_c / 1e3:g}k"


class TriaxError(ValueError):
    """A triax run folder that does not satisfy the contract (one line: file, field, why)."""


# ---------------------------------------------------------------------- data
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


# ---------------------------------------------------------------------- reading
#: the numbers of the contract: (key, range); a sigma_c above 1 GPa is a unit slip
_CONFIG_NUM = (("sigma_c", Range(0.0, 1e9, lo_open=True, unit="Pa")),
               ("e0", Range(0.0, 3.0, lo_open=True, unit="void ratio")),
               ("d50", Range(0.0, 0.1, lo_open=True, unit="metres")))
_RESULT_NUM = (("E", Range(0.0, math.inf, lo_open=True, unit="Pa")),
               ("nu", Range(-1.0, 0.5, lo_open=True, hi_open=True)),
               ("phi_max_deg", Range(0.0, 90.0, unit="degrees")),
               ("eps1_peak", Range(0.0, 1.0, unit="a fraction, not a percentage")),
               ("psi_deg", Range(-90.0, 90.0, unit="degrees")),
               ("phi_res_deg", Range(0.0, 90.0, unit="degrees")))


def _failure(source: str):
    """The ``fail`` of :func:`check_number`: "{source}: field '{where}': {why}"."""
    return lambda where, why: TriaxError(f"{source}: field '{where}': {why}")


def _num(sec, key, where, source, rng: Range, nullable=False):
    return check_field(sec, key, where, rng, nullable=nullable, fail=_failure(source))


def parse_stats(data: Any, source: str = "<stats>") -> tuple[TriaxConfig, dict, dict]:
    """Validate a ``dembc.triax_stats`` object -> ``(config, results, files)``."""
    fail = _failure(source)
    if not isinstance(data, dict):
        raise TriaxError(f"{source}: not a triax stats object (top level is {type(data).__name__})")
    check_schema(data, SCHEMA, SCHEMA_VERSION, fail)
    for sec in ("config", "results", "files"):
        if not isinstance(data.get(sec), dict):
            raise fail(sec, "missing" if sec not in data else "must be an object")
    cfg = data["config"]
    if cfg.get("model") not in MODELS:
        raise fail("config.model", f"must be one of {', '.join(MODELS)}; got {cfg.get('model')!r}")
    nums = {k: _num(cfg, k, "config", source, rng) for k, rng in _CONFIG_NUM}
    config = TriaxConfig(model=cfg["model"], **nums,
                         extra={k: v for k, v in cfg.items() if k not in nums and k != "model"})
    res = data["results"]
    results = {k: _num(res, k, "results", source, rng, nullable=True) for k, rng in _RESULT_NUM}
    files = data["files"]
    if not isinstance(files.get("history"), str) or not files["history"]:
        raise fail("files.history", "missing" if "history" not in files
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
    if not EPS1_START[0] <= e1[0] < EPS1_START[1]:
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
        if not SIGMA3_MATCH[0] <= med / sigma_c <= SIGMA3_MATCH[1]:
            raise TriaxError(f"{p}: column sigma3 (median {med:g} Pa) does not match "
                             f"config.sigma_c = {sigma_c:g} Pa (units?)")
    extra = {h: v for h, v in col.items() if h not in COLUMNS}
    return TriaxHistory(eps1=e1, eps_v=col["eps_v"], sigma1=s1, sigma3=s3, extra=extra)


def _run_folder(folder) -> Path:
    f = Path(folder)
    if not f.exists():
        raise FileNotFoundError(f"{folder}: no such folder (a triax run folder)")
    if f.is_file() and f.name in (STATS_FILE, PARTIAL_FILE):
        f = f.parent
    if not f.is_dir():
        raise TriaxError(f"{folder}: not a folder; give a triax run folder holding stats.json")
    return f


def _load_json(path: Path):
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise TriaxError(f"{path}: not valid JSON ({exc})") from None


def is_finished(folder) -> bool:
    """True when the folder holds a finished simulation (stats.json, or the partial record
    of one from before the scenario measured its own runs)."""
    f = Path(folder)
    return (f / STATS_FILE).is_file() or (f / PARTIAL_FILE).is_file()


def read_stats(folder, log=None) -> dict:
    """The stats document of a run folder, validated.

    As the scenario wrote it when its results are of the current measures
    (``measures_version``); otherwise, in memory only (nothing is written), with ``results``
    measured from history.csv (:func:`dem.triax_measures.stats_results`): a folder from before
    the scenario measured its own runs (``stats.json.partial``, no stats.json) or a stats.json
    of older measures (its block kept as ``previous_results``).  ``log`` gets one line then.
    """
    f = _run_folder(folder)
    sp, pp = f / STATS_FILE, f / PARTIAL_FILE
    if sp.is_file():
        data = _load_json(sp)
        parse_stats(data, str(sp))
        if data["results"].get("measures_version") == MEASURES_VERSION:
            return data
        source, why = sp, f"results of older measures (not version {MEASURES_VERSION}, E50)"
    elif pp.is_file():
        data = _load_json(pp)
        source, why = pp, "results of a run from before the scenario measured itself"
    else:
        raise FileNotFoundError(f"{sp}: no such file (a triax run folder holds stats.json)")
    if not isinstance(data, dict) or not isinstance(data.get("config"), dict) \
            or not isinstance(data.get("files"), dict):
        raise TriaxError(f"{source}: not a triax stats object")
    hist = read_history(f / data["files"].get("history", HISTORY_FILE),
                        sigma_c=_num(data["config"], "sigma_c", "config", str(source),
                                     _CONFIG_NUM[0][1]))
    out = dict(data)
    if data.get("results"):
        out.setdefault("previous_results", data["results"])
    out["results"] = stats_results(hist)
    parse_stats(out, str(source))
    if log is not None:
        log(f"{f}: {why}, measured in memory from {data['files'].get('history', HISTORY_FILE)} "
            "(the folder is left as it is; rerun to record them)")
    return out


def read_run(folder) -> TriaxRun:
    """Read a triax run folder (:func:`read_stats` + its history); errors name file and field."""
    f = _run_folder(folder)
    data = read_stats(f)
    config, results, files = parse_stats(data, str(f / STATS_FILE))
    hist = read_history(f / files["history"], sigma_c=config.sigma_c)
    return TriaxRun(config=config, results=results, history=hist, path=os.fspath(f), files=files)


def write_run(folder, history: TriaxHistory, config: Mapping, results: Mapping | None = None) -> Path:
    """Write a run folder in the contract's layout from a curve computed elsewhere (tests,
    synthetic curves, another code's history); returns the folder.

    ``config`` needs model, sigma_c, e0, d50; ``results`` defaults to the scenario's results
    block of the history (:func:`dem.triax_measures.stats_results`).  stats.json goes through
    the scenario's writer (:func:`dem.triax_measures.write_stats`).  Atomic per file.
    """
    from dembc_common.files import atomic_write_text

    f = Path(folder)
    f.mkdir(parents=True, exist_ok=True)
    if results is None:
        results = stats_results(history)
    cols = {"eps1": history.eps1, "eps_v": history.eps_v, "sigma1": history.sigma1,
            "sigma3": history.sigma3, **dict(history.extra)}
    lines = [",".join(cols)]
    arr = np.column_stack([np.asarray(v, float) for v in cols.values()])
    lines += [",".join(repr(float(x)) for x in row) for row in arr]
    atomic_write_text(f / HISTORY_FILE, "\n".join(lines) + "\n")
    write_stats(f, stats_record(config, results))
    return f
