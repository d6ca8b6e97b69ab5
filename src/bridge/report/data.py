"""What the report reads: the DEM run folders, the laws and fit records, the FE layers and
the pipeline settings of one output folder, into a :class:`ReportData` (:func:`collect`).

Replicates (several seeds at one model and R_n, ``--seeds``) are aggregated from the finished
runs' stats.json (:func:`bridge.replicates.aggregate`): the tables and the per-R_n figures
show the mean ± s.e. and n (:meth:`ReportData.stat`); with one run per R_n the mean is that
run's value and s.e. is None, so the report is what it was.

Nothing here writes a file or draws; a missing or unreadable piece becomes a case with a
status and an error, never an exception.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from dembc_common.files import read_json

from ..cases import MODELS, parse_dem_name, parse_fe_name
from ..replicates import Aggregate, Summary, aggregate

__all__ = ["MODELS", "FE_MODES", "FIG_DIR", "REPORT", "DATA", "DemCase", "FeCase", "LawsInfo",
           "MaterialInfo", "ReportData", "MM_PER_M", "PERCENT", "num", "collect"]

#: the FE wall modes, in the report's order (fully rough first)
FE_MODES = ("fixed", "kinematic", "static")
#: the report's own files: OUT/REPORT, with its figures and DATA in OUT/FIG_DIR
FIG_DIR = "report"
REPORT = "report.md"
DATA = "report.json"

#: the run folders are in SI units and eps_v a fraction; the report shows mm and percent
MM_PER_M = 1e3
PERCENT = 100.0

#: sort rank of a model not in MODELS: after all of them
_UNKNOWN_MODEL = len(MODELS)


@dataclass
class DemCase:
    name: str
    folder: Path
    model: str | None
    rn: float | None
    status: str                       #: finished | failed | unfinished
    stats: dict | None = None
    history: dict | None = None
    profiles: dict | None = None
    error: str | None = None
    files: list = field(default_factory=list)   #: files read (for up_to_date)

    def r(self, key):
        """A result of stats.json as a finite float, or None."""
        if self.stats is None:
            return None
        return num(self.stats.get("results", {}).get(key))

    def residual_window(self):
        """The run's residual window (lo, hi) [m] of u_x, from its resolved configuration in
        stats.json; None for an older stats.json without it."""
        try:
            lo, hi = (self.stats or {})["config"]["resolved"]["residual"]
            return float(lo), float(hi)
        except (KeyError, TypeError, ValueError):
            return None


@dataclass
class FeCase:
    name: str
    folder: Path
    model: str
    rn: float
    mode: str
    status: str                       #: converged | not_converged | failed | missing
    result: dict | None = None
    profiles: dict | None = None
    error: str | None = None
    files: list = field(default_factory=list)


@dataclass
class LawsInfo:
    model: str
    laws: object                      #: bridge.laws.Laws
    source: str                       #: fitted | paper
    path: Path | None = None
    error: str | None = None
    files: list = field(default_factory=list)
    excluded: list = field(default_factory=list)   #: "case: why" of runs left out of the fit


@dataclass
class MaterialInfo:
    """The FE material of one model: ``origin`` "calibrated" (the pipeline's calibration:
    OUT/material_<model>.toml and its record OUT/calibrate_<model>.json), "S0" (the generic
    set) or "file"; ``error``: why there is no calibrated material."""

    model: str
    origin: str
    path: str | None = None
    sha256: str | None = None
    record: dict | None = None        #: calibrate_<model>.json
    error: str | None = None
    files: list = field(default_factory=list)


@dataclass
class ReportData:
    out: Path
    dem_root: Path
    dem: list
    fe: list
    laws: dict
    settings: dict | None
    files: list
    agg: Aggregate | None = None      #: the finished runs per (model, R_n) (bridge.replicates)
    materials: dict = field(default_factory=dict)   #: model -> MaterialInfo

    @property
    def replicated(self) -> bool:
        """Some model and R_n has more than one finished run (replicate seeds)."""
        return self.agg is not None and self.agg.has_replicates

    def stat(self, model, rn, key) -> Summary | None:
        """Result ``key`` over the finished runs of ``model`` at ``rn``: mean (the value of a
        single run), sd, s.e. (None for one run), n; None when no run is there."""
        g = None if self.agg is None else self.agg.group(model, rn)
        return None if g is None else g.get(key)

    def rns(self, model) -> list:
        """The R_n of the finished runs of ``model``, smooth to rough, each once."""
        return sorted({c.rn for c in self.finished(model)})

    def finished(self, model=None):
        return [c for c in self.dem if c.status == "finished" and (model is None or c.model == model)]

    def models(self):
        """Models with at least one finished DEM run, in MODELS order."""
        have = {c.model for c in self.finished()}
        return [m for m in MODELS if m in have]

    def case(self, model, rn):
        for c in self.finished(model):
            if c.rn == rn:
                return c
        return None

    def fe_cases(self, model=None, rn=None):
        return [f for f in self.fe if (model is None or f.model == model)
                and (rn is None or f.rn == rn)]


def num(v):
    """``v`` as a finite float, or None (booleans, strings, NaN and infinities too)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def _model_rank(model) -> int:
    return MODELS.index(model) if model in MODELS else _UNKNOWN_MODEL


def _first_error_line(path: Path) -> str:
    try:
        lines = [ln.strip() for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return "error"
    return lines[-1] if lines else "error"


def _read_json_or_none(path: Path, files: list):
    """The JSON file at ``path`` (recorded in ``files``) or None: absent or unreadable."""
    if not path.is_file():
        return None
    files.append(path)
    try:
        return read_json(path)
    except (OSError, ValueError):
        return None


def _read_table(case, path: Path, reader, label: str):
    """``reader(path)`` for a case's CSV file, recorded in ``case.files``; None when the file
    is absent, None with ``case.error`` set when it is unreadable."""
    if not path.is_file():
        return None
    case.files.append(path)
    try:
        return reader(path)
    except (OSError, ValueError) as exc:
        case.error = f"{label} unreadable ({exc})"
        return None


def _without_record(case):
    """``case`` whose record file (stats.json, result.json) is absent: failed with the last
    line of its error.txt if there is one, else left as it is (unfinished, missing)."""
    err = case.folder / "error.txt"
    if err.is_file():
        case.files.append(err)
        case.status, case.error = "failed", _first_error_line(err)
    return case


def _read_record(case, path: Path):
    """``(True, JSON)`` of the case's record file, recorded in ``case.files``;
    ``(False, None)`` with the case failed when it is unreadable."""
    case.files.append(path)
    try:
        return True, read_json(path)
    except (OSError, ValueError) as exc:
        case.status, case.error = "failed", f"{path.name} unreadable ({exc})"
        return False, None


def _dem_root(out: Path) -> Path:
    d = out / "dem"
    if d.is_dir():
        return d
    if out.is_dir() and any((p / "stats.json").is_file() for p in out.iterdir() if p.is_dir()):
        return out          # a sweep folder (dembc sweep -o out/)
    return d


def _read_dem_case(d: Path, parsed) -> DemCase:
    from dem.io import read_history, read_profiles_csv

    model, rn = parsed if parsed else (None, None)
    c = DemCase(d.name, d, model, rn, "unfinished")
    stats_p = d / "stats.json"
    if not stats_p.is_file():
        return _without_record(c)
    ok, c.stats = _read_record(c, stats_p)
    if not ok:
        return c
    try:
        cfg = c.stats["config"]
        c.model, c.rn = cfg["model"], float(cfg["Rn"])
        c.status = "finished"
    except (KeyError, TypeError, ValueError) as exc:
        c.status, c.error = "failed", f"stats.json unreadable ({exc})"
        return c
    files = c.stats.get("files", {})
    c.history = _read_table(c, d / files.get("history", "history.csv"), read_history,
                            "history.csv")
    c.profiles = _read_table(c, d / files.get("profiles", "profiles.csv"), read_profiles_csv,
                             "profiles.csv")
    return c


def _read_dem(root: Path) -> list[DemCase]:
    """Every DEM case folder under ``root`` (named like one, or holding a stats.json), by
    model, then rough to smooth."""
    if not root.is_dir():
        return []
    cases = []
    for d in sorted(root.iterdir()):
        if not d.is_dir():
            continue
        parsed = parse_dem_name(d.name)
        if parsed is None and not (d / "stats.json").is_file():
            continue
        cases.append(_read_dem_case(d, parsed))
    cases.sort(key=lambda c: (_model_rank(c.model), -(c.rn if c.rn is not None else -1), c.name))
    return cases


def _read_laws(out: Path, models) -> dict:
    """Per model: the fitted laws (laws_<model>.json) or the paper's eqs 7-9, with the fit
    record's error and left-out runs (fit_<model>.json, written by the pipeline)."""
    from ..laws import Laws

    info = {}
    for m in models:
        good, files = out / f"laws_{m}.json", []
        rec = _read_json_or_none(out / f"fit_{m}.json", files) or {}
        excluded = [str(e.get("error"))
                    for e in rec.get("excluded", []) if isinstance(e, dict)]
        if good.is_file():
            files.append(good)
            try:
                info[m] = LawsInfo(m, Laws.read(good), "fitted", good, files=files,
                                   excluded=excluded)
            except (OSError, ValueError) as exc:
                info[m] = LawsInfo(m, Laws.paper(), "paper", good,
                                   f"laws_{m}.json unreadable: {str(exc).splitlines()[0]}",
                                   files=files, excluded=excluded)
            continue
        err = rec.get("error") or "not fitted (no laws file)"
        info[m] = LawsInfo(m, Laws.paper(), "paper", None, err, files=files, excluded=excluded)
    return info


def _read_fe_case(d: Path, model: str, rn: float, mode: str) -> FeCase:
    from dem.io import read_profiles_csv

    c = FeCase(d.name, d, model, rn, mode, "missing")
    rp, err = d / "result.json", d / "error.txt"
    if not rp.is_file() or (err.is_file() and err.stat().st_mtime_ns >= rp.stat().st_mtime_ns):
        return _without_record(c)       # an error.txt newer than result.json: the last try failed
    ok, c.result = _read_record(c, rp)
    if ok:
        c.status = c.result.get("status", "converged")
    c.profiles = _read_table(c, d / "profiles.csv", read_profiles_csv, "profiles.csv")
    return c


def _read_fe(root: Path) -> list[FeCase]:
    """Every FE case folder under ``root``, by model, rough to smooth, then wall mode."""
    if not root.is_dir():
        return []
    dirs = [(parse_fe_name(d.name), d) for d in root.iterdir() if d.is_dir()]
    dirs = sorted(((p, d) for p, d in dirs if p), key=lambda t: (
        MODELS.index(t[0][0]), -t[0][1], FE_MODES.index(t[0][2])))
    return [_read_fe_case(d, *parsed) for parsed, d in dirs]


def _material_origin(out: Path, model: str, settings, fe) -> str | None:
    """"calibrated", "S0" or "file" from pipeline.json's fe_material; without it (an older
    folder, a sweep folder) from the FE results' material_source; None when unknown."""
    spec = (settings or {}).get("fe_material")
    if spec in ("calibrated", "S0"):
        return spec
    if spec is not None:
        return "file"
    for f in fe:
        src = (f.result or {}).get("material_source") if f.model == model else None
        if isinstance(src, dict):
            if src.get("name") != "file":
                return str(src.get("name"))
            same = src.get("path") == os.path.abspath(out / f"material_{model}.toml")
            return "calibrated" if same else "file"
    return None


def _read_materials(out: Path, models, settings, fe) -> dict:
    """Per model the FE material (:class:`MaterialInfo`), from pipeline.json, the calibrate
    record and the material file; models whose material is unknown are left out."""
    info = {}
    for m in models:
        origin = _material_origin(out, m, settings, fe)
        if origin is None:
            continue
        files = []
        rec = _read_json_or_none(out / f"calibrate_{m}.json", files)
        mi = MaterialInfo(m, origin, record=rec if origin == "calibrated" else None, files=files)
        if origin == "calibrated":
            mat = out / f"material_{m}.toml"
            mi.path = str(mat)
            if mat.is_file():
                files.append(mat)
            if isinstance(rec, dict) and rec.get("status") == "calibrated" and mat.is_file():
                mi.sha256 = rec.get("material_sha256")
            else:
                mi.error = ((rec or {}).get("error") if isinstance(rec, dict) else None) \
                    or "no calibrate record (the triax and calibrate stages have not run)"
        elif origin == "file":
            spec = (settings or {}).get("fe_material")
            src = next((f.result.get("material_source") for f in fe if f.model == m
                        and isinstance((f.result or {}).get("material_source"), dict)), {})
            mi.path, mi.sha256 = spec or src.get("path"), src.get("sha256")
        info[m] = mi
    return info


def collect(out) -> ReportData:
    """Read everything the report shows (no figure, no file written)."""
    out = Path(out)
    root = _dem_root(out)
    dem = _read_dem(root)
    files = []
    settings = _read_json_or_none(out / "pipeline.json", files)
    models = sorted({c.model for c in dem if c.model} | set((settings or {}).get("models", [])),
                    key=_model_rank)
    models = [m for m in models if m in MODELS]
    laws = _read_laws(out, models)
    fe = _read_fe(out / "fe")
    for c in dem:
        files += c.files
    for li in laws.values():
        files += li.files
    for f in fe:
        files += f.files
    materials = _read_materials(out, models, settings, fe)
    for mi in materials.values():
        files += mi.files
    fin = [c for c in dem if c.status == "finished"]
    agg = aggregate([dict(c.stats, path=c.name) for c in fin], check=False)
    return ReportData(out, root, dem, fe, laws, settings, files, agg, materials)
