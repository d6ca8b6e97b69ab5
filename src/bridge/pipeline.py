"""The whole chain in one resumable call: DEM sweep -> fit -> FE layers -> report.

``run_pipeline(settings)`` (``dembc pipeline``) drives four stages over one output folder::

    OUT/pipeline.json            the settings (preset, DEM overrides, R_n, models, FE modes)
    OUT/dem/<model>_rn<R_n>/     one DEM shear test per case (``dembc shear`` run folder);
                                 with ``seeds`` (``--seeds``) one per seed,
                                 OUT/dem/<model>_rn<R_n>_seed<seed>/
    OUT/aggregate.json, .csv     with ``seeds``: the finished runs aggregated per model and
                                 R_n (mean, sd, s.e., n; :mod:`bridge.replicates`)
    OUT/laws_<model>.json        the laws A, B, C fitted from that model's finished runs
                                 (replicates: their means, weighted by 1/s.e.²)
    OUT/fit_<model>.txt          the fit table (``dembc fit``'s text)
    OUT/fit_<model>.json         the fit record: runs used, runs left out (stats.json
                                 contract), outcome, the verdict of each law; when the fit
                                 fails there is no laws file, the FE uses the paper's eqs 7-9
                                 and the report says so; a law that is fitted but not usable
                                 is not replaced: the FE cases whose mode applies it fail
    OUT/fe/<model>_rn<R_n>_<mode>/  the Cosserat layer (``dembc layer``'s folder) per R_n and
                                 wall mode: fixed for R_n >= R_crit, else kinematic (and/or
                                 static, ``fe_bc``)
    OUT/report.md, OUT/report/   the report (``bridge.report``)

Every stage is skipped when its output is up to date, so a rerun after an interruption
redoes nothing that finished:

* DEM: ``stats.json`` present (it is written last); an unfinished case resumes from its
  checkpoint (``run_shear(resume=True)``).
* fit: the record ``fit_<model>.json`` is newer than every ``stats.json`` of the model and
  was made from exactly those runs.
* FE: ``result.json`` present and ``pipeline_stamp.json`` records the same inputs (the
  ``dembc layer`` arguments, the SHA-256 of the laws and material files).
* report: ``report.md`` newer than every file it reads (``bridge.report.up_to_date``).

The DEM cases run in spawned worker processes (``--jobs`` at a time, cores/jobs numba
threads each, through :func:`bridge.cases.run_cases`, the pool ``dembc sweep`` uses too), or
as tasks of a dask.distributed scheduler with ``--scheduler`` (:mod:`bridge.cluster`); a
worker ends itself when the pipeline process disappears, so a killed pipeline leaves no
orphan writing into a case folder.  The FE cases run in this process through
:func:`bridge.fe.run_layer_case` (the code path of ``dembc layer``), with the layer height,
final displacement and normal stress of the DEM preset.  Every case's configuration is
validated before any folder is created.  A lock on ``OUT/.pipeline.lock`` keeps two
pipelines off one folder.

This module imports only the standard library at import time.
"""
from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from dembc_common.files import atomic_write_json, read_json, sha256

from .cases import (Case, case_name, check_case_config, parse_dem_name, parse_fe_name,
                    recorded_threads, seeded_cases, with_seed)
from .cluster import run_work
from .fe import LayerCase, UnusableLawError, run_layer_case

__all__ = ["Settings", "make_settings", "run_pipeline", "Summary", "StageLog", "DEFAULTS",
           "PAPER_RN", "MODELS", "FE_BC", "check_and_record_settings", "run_dem", "fit_model",
           "fe_cases", "run_fe", "FECase", "case_name", "parse_dem_name", "parse_fe_name"]

SCHEMA = "dembc.pipeline"
SCHEMA_VERSION = 1
MODELS = ("clumps", "spheres")
FE_BC = ("kinematic", "static", "both")

#: The issue's R_n sweep (the paper's seven runs, section 4.2 / Table 2).
PAPER_RN = (2.0, 1.0, 0.75, 0.5, 0.25, 0.1, 0.01)

#: Defaults per DEM preset.  The quick preset's full 7 x 2 sweep takes hours on a 2-core
#: machine (about 5-7 min per spheres case, about 20 min per clumps case), so its default is
#: the spheres at four R_n (one fully rough, three in the interface range: enough to fit
#: A, B, C), about 25 min; ``--model clumps,spheres --rn 2,1,0.75,0.5,0.25,0.1,0.01``
#: runs the full set.
DEFAULTS = {
    "paper": {"rn": PAPER_RN, "models": ("clumps", "spheres")},
    "quick": {"rn": (1.0, 0.5, 0.25, 0.01), "models": ("spheres",)},
    "tiny": {"rn": (1.0, 0.5, 0.01), "models": ("spheres",)},
}

@dataclass(frozen=True)
class Settings:
    """What one pipeline call does (validated by :func:`make_settings`)."""

    out: str
    preset: str = "quick"
    rns: tuple = DEFAULTS["quick"]["rn"]
    models: tuple = DEFAULTS["quick"]["models"]
    jobs: int = 1
    overrides: dict = field(default_factory=dict)   #: DEM parameters (--set / --config)
    fe_bc: str = "kinematic"
    material: str = "auto"                          #: auto | plastic | elastic | FILE
    rn_crit: float = 0.75
    dem: str | None = None                          #: an existing sweep folder for OUT/dem
    scheduler: str | None = None                    #: --scheduler (bridge.cluster); None: pool
    seeds: tuple | None = None                      #: --seeds: replicates; None: the config's

    @property
    def root(self) -> Path:
        return Path(self.out)

    @property
    def dem_root(self) -> Path:
        return self.root / "dem"

    @property
    def fe_root(self) -> Path:
        return self.root / "fe"


def make_settings(out, preset="quick", rns=None, models=None, jobs=1, overrides=None,
                  fe_bc="kinematic", material="auto", rn_crit=0.75, dem=None,
                  scheduler=None, seeds=None) -> Settings:
    """Validate the options (ValueError with one line) and fill the preset's defaults.
    ``scheduler``: the DEM cases go to dask.distributed (``bridge.cluster``; ``--jobs``
    is then the workers' business and must stay 1).  ``seeds``: positive integers, each
    once; every (model, R_n) case runs once per seed (a seed in ``overrides`` conflicts)."""
    from dem.scenarios.shear_box import PRESETS

    from .cluster import parse_scheduler

    if preset not in PRESETS:
        raise ValueError(f"--preset {preset!r} is unknown; valid: {', '.join(PRESETS)}")
    d = DEFAULTS.get(preset, DEFAULTS["quick"])
    rns = tuple(d["rn"] if rns is None else rns)
    models = tuple(d["models"] if models is None else models)
    if not rns:
        raise ValueError("--rn: no R_n values given")
    for rn in rns:
        if not (isinstance(rn, (int, float)) and math.isfinite(rn) and rn >= 0):
            raise ValueError(f"--rn {rn!r}: R_n must be a finite number >= 0")
    rns = tuple(dict.fromkeys(float(r) for r in rns))            # unique, in order
    if not models:
        raise ValueError("--model: no particle model given (clumps, spheres)")
    for m in models:
        if m not in MODELS:
            raise ValueError(f"--model {m!r}: must be clumps or spheres")
    models = tuple(dict.fromkeys(models))
    if not (isinstance(jobs, int) and jobs >= 1):
        raise ValueError(f"--jobs {jobs}: must be an integer >= 1")
    if scheduler is not None:
        scheduler = str(parse_scheduler(scheduler))
        if jobs != 1:
            raise ValueError("--jobs is for the local pool; with --scheduler the workers run "
                             "the cases (local:N runs N at a time)")
    if seeds is not None:
        seeds = tuple(seeds)
        if not seeds:
            raise ValueError("--seeds: no seeds given; expected positive integers, e.g. 1,2,3")
        for sd in seeds:
            if isinstance(sd, bool) or not isinstance(sd, int) or sd < 1:
                raise ValueError(f"--seeds {sd!r}: each seed must be an integer >= 1")
        if len(set(seeds)) != len(seeds):
            raise ValueError(f"--seeds {','.join(map(str, seeds))}: a seed is given twice "
                             "(each replicate needs its own seed)")
        if "seed" in (overrides or {}):
            raise ValueError(f"seed = {overrides['seed']!r} (--set or --config) conflicts with "
                             "--seeds: give the seed once, with --seeds")
    if fe_bc not in FE_BC:
        raise ValueError(f"--fe-bc {fe_bc!r}: valid: {', '.join(FE_BC)}")
    if not (math.isfinite(rn_crit) and rn_crit > 0):
        raise ValueError(f"--rn-crit {rn_crit:g}: must be > 0")
    if material not in ("auto", "plastic", "elastic") and not os.path.isfile(material):
        raise FileNotFoundError(f"--material {material!r}: not auto, plastic or elastic and "
                                "no such file")
    if os.path.exists(out) and not os.path.isdir(out):
        raise NotADirectoryError(f"-o {out}: exists and is not a folder")
    if dem is not None:
        if not os.path.isdir(dem):
            raise FileNotFoundError(f"--dem {dem}: no such folder (give a dembc sweep -o folder)")
        if os.path.realpath(dem) == os.path.realpath(out):
            raise ValueError(f"--dem {dem}: is the output folder itself; give the sweep folder "
                             "and another -o")
        dem = os.fspath(dem)
    s = Settings(out=os.fspath(out), preset=preset, rns=rns, models=models, jobs=jobs,
                 overrides=dict(overrides or {}), fe_bc=fe_bc, material=material,
                 rn_crit=float(rn_crit), dem=dem, scheduler=scheduler, seeds=seeds)
    dem_configs(s)                      # every case's parameters, checked by type and range
    return s


# ---------------------------------------------------------------------------- helpers
def _write_json(path, obj) -> None:
    atomic_write_json(path, obj)


def _mtime(path) -> float:
    return os.stat(path).st_mtime_ns / 1e9


def _no_threads(ov: dict) -> dict:
    return {k: v for k, v in ov.items() if k != "threads"}


def link_dem(s: Settings) -> None:
    """With ``--dem DIR``: OUT/dem becomes a (relative) symbolic link to DIR, so that every
    stage and the report read that sweep's case folders (new cases are written there too).
    An OUT/dem that is something else is refused."""
    if s.dem is None:
        return
    link = s.root / "dem"
    if os.path.lexists(link):
        if os.path.realpath(link) == os.path.realpath(s.dem):
            return
        raise ValueError(f"{link} already exists and is not {s.dem}; use another -o folder "
                         "or remove it")
    os.symlink(os.path.relpath(os.path.realpath(s.dem), os.path.realpath(s.root)), link,
               target_is_directory=True)


# ---------------------------------------------------------------------------- settings file
def check_and_record_settings(s: Settings) -> None:
    """``OUT/pipeline.json``: refuse a different preset or DEM overrides in an existing
    folder (the case folders would mix settings); rewrite only when something changed."""
    path = s.root / "pipeline.json"
    new = {"schema": SCHEMA, "schema_version": SCHEMA_VERSION, "preset": s.preset,
           "dem_overrides": json.loads(json.dumps(_no_threads(s.overrides))),
           "rn": list(s.rns), "models": list(s.models), "fe_bc": s.fe_bc,
           "material": s.material, "rn_crit": s.rn_crit}
    if s.seeds is not None:                                 # absent: one run per case
        new["seeds"] = list(s.seeds)
    link = s.root / "dem"
    if link.is_symlink():                                   # --dem: the sweep folder used
        new["dem"] = os.path.realpath(link)
    if path.exists():
        try:
            old = read_json(path)
        except (OSError, json.JSONDecodeError):
            old = {}
        if old.get("preset", s.preset) != s.preset or \
                old.get("dem_overrides", new["dem_overrides"]) != new["dem_overrides"]:
            raise ValueError(f"{s.out} holds a pipeline with preset {old.get('preset')!r} and "
                             f"DEM overrides {old.get('dem_overrides')}; this call asks for preset "
                             f"{s.preset!r} and {new['dem_overrides']}: use another -o folder")
        if old == new:
            return
    s.root.mkdir(parents=True, exist_ok=True)
    _write_json(path, new)


class _Lock:
    """An exclusive ``flock`` on OUT/.pipeline.lock (released when the process ends)."""

    def __init__(self, root: Path):
        self.path = root / ".pipeline.lock"
        self.fh = None

    def __enter__(self):
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return self
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fh = open(self.path, "a")
        try:
            fcntl.flock(self.fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.fh.close()
            self.fh = None
            raise ValueError(f"another dembc pipeline is running on {self.path.parent}; "
                             "wait for it or use another -o folder") from None
        return self

    def __exit__(self, *exc):
        if self.fh is not None:
            self.fh.close()
        return False


# ---------------------------------------------------------------------------- stage 1: DEM
@dataclass
class StageLog:
    """Counts and per-case lines of one stage."""

    name: str
    ran: list = field(default_factory=list)
    skipped: list = field(default_factory=list)
    failed: list = field(default_factory=list)     #: (case, one-line error)

    def line(self) -> str:
        return (f"{self.name}: {len(self.skipped)} skipped, {len(self.ran)} ran, "
                f"{len(self.failed)} failed")


def dem_cases(s: Settings, root: Path | None = None) -> list[tuple[str, float, int | None, Path]]:
    """(model, R_n, seed, folder) of every DEM case of the pipeline (seed None: the config's
    own, one case per model and R_n), under ``root`` (default OUT/dem)."""
    return seeded_cases(s.rns, s.models, s.dem_root if root is None else root, s.seeds)


def dem_configs(s: Settings) -> list:
    """Every case's ShearBoxConfig, validated (ConfigError, one line, on any bad value)."""
    from dem.scenarios.shear_box import make_config

    return [make_config(s.preset, rn, m, with_seed(dict(s.overrides), seed))
            for m, rn, seed, _ in dem_cases(s)]


def run_dem(s: Settings, log=print, runner=None) -> StageLog:
    """Run the unfinished DEM cases: in the worker pool, or on ``s.scheduler`` (one dask
    task per case, :mod:`bridge.cluster`).  ``runner(model, rn, folder, preset, ov,
    threads)`` (same signature and result as :func:`bridge.cases.run_case`) runs them in
    this process, one after the other, instead of the spawned worker pool (tests)."""
    st = StageLog("dem")
    ov = dict(s.overrides)
    todo = []
    for (m, rn, seed, folder), cfg in zip(dem_cases(s), dem_configs(s)):
        if (folder / "stats.json").exists():
            st.skipped.append(folder.name)
            log(f"dem  {folder.name}: finished, skipped")
        else:
            todo.append((m, rn, folder, cfg, with_seed(ov, seed)))
    if not todo:
        return st

    def make_work(threads):
        # a resumed case keeps its recorded thread count (bit-identical continuation) unless
        # that would oversubscribe the cores: two 2-thread cases on 2 cores run ~3.5x slower
        return [Case(m, rn, str(folder), s.preset, case_ov,
                     min(recorded_threads(folder) or threads, threads), cfg.u_max)
                for m, rn, folder, cfg, case_ov in todo]

    def done(res):
        name = Path(res.folder).name
        if res.error:
            st.failed.append((name, res.error.splitlines()[0]))
            log(f"dem  {name}: FAILED: {res.error.splitlines()[0]} (see {res.folder}/error.txt)")
        else:
            st.ran.append(name)
            r = res.stats["results"]
            log(f"dem  {name}: done in {res.elapsed_s:.0f} s: "
                f"phi_peak = {_f(r.get('phi_peak_deg'), '.1f')} deg, phi_res = "
                f"{_f(r.get('phi_res_deg'), '.1f')} deg, B = {_f(r.get('B'), '.2f')}, "
                f"A = {_f(r.get('A'), '.3f')}")

    run_work(make_work, ov=ov, jobs=s.jobs, scheduler=s.scheduler, on_done=done, log=log,
             runner=runner)
    return st


def _f(v, fmt):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def aggregate_path(s: Settings) -> Path:
    return s.root / "aggregate.json"


def write_aggregate(s: Settings, log=print) -> str | None:
    """OUT/aggregate.json and .csv (:mod:`bridge.replicates`) of every finished run of the
    pipeline's models (what the fits read); rewritten only when the content changed.
    Returns the one-line error when the runs cannot be aggregated (nothing written; the fit
    of the model then says why too), else None."""
    from .replicates import ReplicatesError, aggregate, read_runs

    runs, bad = read_runs(p for m in s.models for p in finished_stats(s, m))
    if not runs:
        return None
    try:
        agg = aggregate(runs)
    except ReplicatesError as exc:
        log(f"dem  aggregate: not written: {exc}")
        return str(exc)
    agg.write(s.root)
    ns = sorted({g.n_runs for g in agg.groups})
    log(f"dem  aggregate: {len(agg.groups)} (model, R_n) group(s) of {'/'.join(map(str, ns))} "
        f"run(s) -> {aggregate_path(s).name}" + (f" ({len(bad)} left out)" if bad else ""))
    return None


# ---------------------------------------------------------------------------- stage 2: fit
def finished_stats(s: Settings, model: str) -> list[Path]:
    """The ``stats.json`` of every finished case of ``model`` under OUT/dem (any R_n)."""
    out = []
    if not s.dem_root.is_dir():
        return out
    for d in sorted(s.dem_root.iterdir()):
        p = d / "stats.json"
        if not p.is_file():
            continue
        try:
            m = read_json(p).get("config", {}).get("model")
        except (OSError, json.JSONDecodeError, AttributeError):
            m = None
        if m is None:
            parsed = parse_dem_name(d.name)
            m = parsed[0] if parsed else None
        if m == model:
            out.append(p)
    return out


def laws_path(s: Settings, model: str) -> Path:
    return s.root / f"laws_{model}.json"


def fit_record_path(s: Settings, model: str) -> Path:
    return s.root / f"fit_{model}.json"


def _fit_up_to_date(s: Settings, model: str, stats: list[Path]) -> dict | None:
    """The fit record if it was made from exactly ``stats`` after their last change."""
    rec_p = fit_record_path(s, model)
    if not rec_p.exists() or not stats:
        return None
    try:
        rec = read_json(rec_p)
        if set(rec["stats"]) != {os.path.realpath(p) for p in stats}:
            return None
    except (OSError, KeyError, TypeError, json.JSONDecodeError):
        return None
    if rec.get("status") == "fitted" and not _laws_current(laws_path(s, model)):
        return None
    if _mtime(rec_p) < max(_mtime(p) for p in stats):
        return None
    return rec


def _laws_current(path: Path) -> bool:
    """The laws file exists in the current schema version (an older one has no fit verdict,
    so the fit is redone to give it one)."""
    from .laws.model import SCHEMA_VERSION

    try:
        return read_json(path).get("schema_version") == SCHEMA_VERSION
    except (OSError, ValueError, AttributeError):
        return False


def fit_model(s: Settings, model: str, log=print) -> tuple[str, str | None]:
    """Fit ``laws_<model>.json`` from the model's finished runs; returns (status, error).

    Runs whose stats.json breaks the contract are left out (named in the record).  The
    record ``fit_<model>.json`` lists the runs, the left-out ones and the outcome; the fit
    table goes to ``fit_<model>.txt``.  status: "skipped" (up to date), "ran", "failed"
    (no laws file: the paper's eqs 7-9 are used downstream) or "none" (no finished runs).
    The verdict of each law (usable, or the problems) is logged and recorded; a law that is
    not usable is written marked, and the FE cases whose mode applies it fail (no fallback).
    """
    from dembc_common.files import atomic_write_text

    stats = finished_stats(s, model)
    good, rec_p = laws_path(s, model), fit_record_path(s, model)
    if not stats:
        for p in (good, rec_p):
            if p.exists():
                p.unlink()
        log(f"fit  {model}: no finished DEM runs; the FE uses the paper's eqs 7-9")
        return "none", "no finished DEM runs"
    rec = _fit_up_to_date(s, model, stats)
    if rec is not None:
        if rec.get("status") == "fitted":
            log(f"fit  {model}: laws_{model}.json up to date ({len(rec.get('used', []))} runs), "
                "skipped")
            from .laws import Laws, verdict_lines

            for line in verdict_lines(Laws.read(good)):
                log(f"fit  {model}: {line}")
            return "skipped", None
        log(f"fit  {model}: failed before on the same runs ({rec.get('error')}); the paper's "
            "eqs 7-9 are used, skipped")
        return "skipped", rec.get("error")
    from . import laws as L
    from .stats import InterfaceStats

    runs, excluded = [], []
    for p in stats:
        try:
            runs.append(InterfaceStats.read(p))
        except ValueError as exc:                      # StatsError: one line
            excluded.append({"path": str(p), "error": str(exc).strip().splitlines()[0]})
    for e in excluded:
        log(f"fit  {model}: left out: {e['error']}")
    record = {"schema": "dembc.pipeline_fit", "schema_version": 1, "model": model,
              "stats": sorted(os.path.realpath(p) for p in stats),
              "used": [r.path for r in runs], "excluded": excluded}
    try:
        if not runs:
            raise ValueError("no run satisfies the stats.json contract")
        laws = L.fit_laws(runs, s.rn_crit)
        points = L.points_from_stats(runs, s.rn_crit)
        text = L.fit_table(laws, points, f"{len(runs)} run(s), model {model}",
                        [Path(r.path).parent.name for r in runs])
    except ValueError as exc:                          # LawsError
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        if good.exists():
            good.unlink()
        _write_json(rec_p, {**record, "status": "failed", "error": msg, "laws": None,
                            "fallback": "paper eqs 7-9 (A = 0.5 Rn, B = 1 - Rn, C = 1/Rn)"})
        log(f"fit  {model}: FAILED: {msg}; the FE uses the paper's eqs 7-9")
        return "failed", msg
    if excluded:
        text += "\n\nleft out (stats.json contract):\n" + "\n".join(
            f"  {e['path']}: {e['error']}" for e in excluded)
    atomic_write_text(s.root / f"fit_{model}.txt", text + "\n")
    laws.write(good)
    verdict = {q: {"usable": laws.law(q).usable, "problems": list(laws.law(q).problems)}
               for q in L.QUANTITIES}
    _write_json(rec_p, {**record, "status": "fitted", "error": None, "laws": good.name,
                        "verdict": verdict})
    log(f"fit  {model}: {len(runs)} runs -> laws_{model}.json ({laws.A.expression}, "
        f"{laws.B.expression}, {laws.C.expression})")
    rep = laws.provenance.get("replicates")
    if rep:
        ns = sorted({g["n"] for g in rep["groups"]})
        w = ", ".join(f"{q} {'1/s.e.²' if how.startswith('replicate') else 'unweighted'}"
                      for q, how in rep["weights"].items())
        log(f"fit  {model}: replicates: means over {'/'.join(map(str, ns))} seed(s) at "
            f"{len(rep['groups'])} R_n; weights: {w}")
    for line in L.verdict_lines(laws):
        log(f"fit  {model}: {line}")
    return "ran", None


# ---------------------------------------------------------------------------- stage 3: FE
@dataclass(frozen=True)
class FECase:
    """One FE case of the pipeline: the layer (``bridge.fe.LayerCase``) and its folder."""

    model: str
    rn: float
    mode: str            #: fixed | kinematic | static (the mode applied)
    folder: Path
    laws: Path | None    #: None: the paper's eqs 7-9
    material: str
    layer: LayerCase


def fe_material(s: Settings, model: str) -> str:
    """``auto``: OUT/material_<model>.toml, else OUT/material.toml (a ``dembc calibrate``
    result from triaxial runs), else the default sand set S0 ("plastic")."""
    if s.material != "auto":
        return s.material
    for p in (s.root / f"material_{model}.toml", s.root / "material.toml"):
        if p.is_file():
            return str(p)
    return "plastic"


def fe_cases(s: Settings) -> list[FECase]:
    """The FE cases of every model and R_n with the laws that are there now: the layer
    height, final displacement and normal stress of the DEM preset."""
    from dem.scenarios.shear_box import make_config

    from .laws import Laws

    out = []
    for model in s.models:
        lp = laws_path(s, model)
        laws = Laws.read(lp) if lp.exists() else Laws.paper()
        mat = fe_material(s, model)
        for rn in s.rns:
            cfg = make_config(s.preset, rn, model, s.overrides)
            if laws.evaluate(rn)["regime"] == "fully_rough":
                modes = ["fixed"]
            else:
                modes = ["kinematic", "static"] if s.fe_bc == "both" else [s.fe_bc]
            for mode in modes:
                layer = LayerCase(rn=float(rn), bc=mode, laws=str(lp) if lp.exists() else None,
                                  material=mat, height=float(cfg.height),
                                  u_max=float(cfg.profile_u), sigma_n=float(cfg.sigma_n))
                out.append(FECase(model, float(rn), mode, s.fe_root / f"{case_name(model, rn)}_{mode}",
                                  lp if lp.exists() else None, mat, layer))
    return out


def fe_stamp(case: FECase) -> dict:
    """What an FE result was made from: the layer case and the hashes of its input files."""
    mat = case.material
    return {"layer": case.layer.to_dict(),
            "laws_sha256": sha256(case.laws) if case.laws is not None else "paper eqs 7-9",
            "material_sha256": sha256(mat) if os.path.isfile(mat) else mat}


def _fe_up_to_date(case: FECase) -> bool:
    try:
        return ((case.folder / "result.json").is_file() and
                read_json(case.folder / "pipeline_stamp.json") == fe_stamp(case))
    except (OSError, json.JSONDecodeError):
        return False


def run_fe_case(case: FECase) -> tuple[str, str | None]:
    """The layer in this process (``bridge.fe.run_layer_case``, as ``dembc layer``), its
    notes in <folder>/layer.log.  Returns (status, error): status "converged",
    "not_converged" or "failed"."""
    import traceback

    case.folder.mkdir(parents=True, exist_ok=True)
    err_file = case.folder / "error.txt"
    stamp = case.folder / "pipeline_stamp.json"
    if stamp.exists():
        stamp.unlink()
    with open(case.folder / "layer.log", "w") as logf:
        try:
            status, _, _ = run_layer_case(
                case.layer, str(case.folder),
                note=lambda text: print(f"dembc layer: note: {text}", file=logf, flush=True))
        except Exception as exc:  # noqa: BLE001 - reported per case, the pipeline goes on
            msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            if isinstance(exc, UnusableLawError):         # refused, not replaced by eqs 7-9
                msg = (f"{exc.summary}; not applied (refit from more runs, or run dembc layer "
                       "--allow-unusable-laws)")
            elif not isinstance(exc, (ValueError, OSError)):
                msg = f"{type(exc).__name__}: {msg}"
            # a refused law is a verdict, not a crash: its one line is the whole error.txt
            err_file.write_text(f"{msg}\n" if isinstance(exc, UnusableLawError)
                                else traceback.format_exc())
            return "failed", msg
    if err_file.exists():
        err_file.unlink()
    _write_json(stamp, fe_stamp(case))
    return status, None


def timed_fe_case(case: FECase) -> tuple[str, str | None, float]:
    """:func:`run_fe_case` and its wall time [s] (a dask task with ``--scheduler``)."""
    t0 = time.time()
    status, err = run_fe_case(case)
    return status, err, time.time() - t0


def run_fe(s: Settings, log=print) -> StageLog:
    """The FE cases that are not up to date: in this process, or with ``s.scheduler`` as dask
    tasks (one core each; each writes only its own folder)."""
    st = StageLog("fe")
    todo = []
    for case in fe_cases(s):
        if _fe_up_to_date(case):
            st.skipped.append(case.folder.name)
            log(f"fe   {case.folder.name}: result.json up to date, skipped")
        else:
            todo.append(case)
    if s.scheduler is None:
        results = [timed_fe_case(c) for c in todo]
    else:
        from .cluster import map_on_scheduler

        results = map_on_scheduler(s.scheduler, timed_fe_case, todo, log=log)
    for case, (status, err, elapsed) in zip(todo, results):
        name = case.folder.name
        if status == "failed":
            st.failed.append((name, err))
            log(f"fe   {name}: FAILED: {err} (see {case.folder}/error.txt)")
            continue
        st.ran.append(name)
        res = read_json(case.folder / "result.json")
        src = "fitted laws" if case.laws is not None else "paper eqs 7-9"
        log(f"fe   {name}: {status} in {elapsed:.1f} s ({src}): phi_w peak "
            f"{_f(res.get('phi_w_peak_deg'), '.1f')} deg, end {_f(res.get('phi_w_res_deg'), '.1f')}"
            f" deg, t_s = {_f(res.get('t_s_d50'), '.1f')} d50")
    return st


# ---------------------------------------------------------------------------- driver
@dataclass
class Summary:
    stages: list
    report: str                     #: "ran" | "skipped"
    fit: dict                       #: model -> (status, error)
    wall_s: float

    @property
    def failed(self) -> int:
        """Failed DEM and FE cases plus models whose fit failed (paper's laws used)."""
        return sum(len(st.failed) for st in self.stages) + \
            sum(1 for st, err in self.fit.values() if err is not None and st != "none")


def run_pipeline(s: Settings, log=print, dem_runner=None) -> Summary:
    """Run (or skip) every stage; see the module docstring.  Every case's configuration and
    every existing case folder are checked before anything is created or recorded."""
    from . import report

    t0 = time.time()
    root = Path(s.dem) if s.dem is not None else s.dem_root     # where the case folders are
    for (*_, folder), cfg in zip(dem_cases(s, root), dem_configs(s)):
        check_case_config(folder, cfg)
    s.root.mkdir(parents=True, exist_ok=True)
    with _Lock(s.root):
        link_dem(s)
        check_and_record_settings(s)
        dem = run_dem(s, log, dem_runner)
        if s.seeds is not None:
            write_aggregate(s, log)
        fit = {m: fit_model(s, m, log) for m in s.models}
        fe = run_fe(s, log)
        if report.up_to_date(s.root):
            log(f"report {s.root / 'report.md'}: up to date, skipped")
            rep = "skipped"
        else:
            path = report.write_report(s.root)
            log(f"report {path}: written")
            rep = "ran"
    summ = Summary([dem, fe], rep, fit, time.time() - t0)
    nfit = {k: sum(1 for st, _ in fit.values() if st == k) for k in ("skipped", "ran", "failed")}
    log(f"pipeline: {dem.line()}; fit: {nfit['skipped']} skipped, {nfit['ran']} ran, "
        f"{nfit['failed']} failed; {fe.line()}; report {rep} ({summ.wall_s:.1f} s)")
    return summ

