"""The whole chain in one resumable call: triax -> calibrate -> DEM sweep -> fit -> FE
layers -> report.

``run_pipeline(settings)`` (``dembc pipeline``) drives six stages over one output folder::

    OUT/pipeline.json            the settings (preset, DEM overrides, R_n, models, FE modes,
                                 FE material; the triax preset, pressures and overrides)
    OUT/triax/<model>/sc<kPa>k/  one DEM triaxial test per model at 50, 200, 500 kPa (the
                                 triax preset of the DEM preset), and
    OUT/material_<model>.toml    the FE material calibrated from them, with
                                 calibrate_<model>.txt/.json (:mod:`bridge.pipeline_material`);
                                 only with ``--fe-material calibrated`` (the default)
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
                                 static, ``fe_bc``), with the calibrated material (or S0, or
                                 a file: ``fe_material``); result.json's material_source says
                                 which (path and SHA-256, or S0)
    OUT/report.md, OUT/report/   the report (``bridge.report``)

Every stage is skipped when its output is up to date, so a rerun after an interruption
redoes nothing that finished:

* triax: ``stats.json`` present (written last); an unfinished test starts again.
* calibrate: ``calibrate_<model>.json`` lists the same runs (SHA-256 of their stats.json)
  and options, and the material file has the recorded SHA-256.
* DEM: ``stats.json`` present (it is written last); an unfinished case resumes from its
  checkpoint (``run_shear(resume=True)``).
* fit: the record ``fit_<model>.json`` is newer than every ``stats.json`` of the model and
  was made from exactly those runs.
* FE: ``result.json`` present and ``pipeline_stamp.json`` records the same inputs (the
  ``dembc layer`` arguments, the SHA-256 of the laws and material files).
* report: ``report.md`` newer than every file it reads (``bridge.report.up_to_date``).

The triax and the DEM cases run in spawned worker processes (``--jobs`` at a time,
cores/jobs numba threads each, through :func:`bridge.cases.run_cases`, the pool ``dembc
sweep`` uses too), or as tasks of a dask.distributed scheduler with ``--scheduler``
(:mod:`bridge.cluster`; the triax tasks one core each); a worker ends itself when the
pipeline process disappears, so a killed pipeline leaves no orphan writing into a case
folder.  The FE cases run in this process through
:func:`bridge.fe.run_layer_case` (the code path of ``dembc layer``), with the layer height,
final displacement and normal stress of the DEM preset.  Every case's configuration is
validated before any folder is created.  A lock on ``OUT/.pipeline.lock`` keeps two
pipelines off one folder.

This module holds the settings and the driver; the stages are their own modules, whose
public names are importable from here too: :mod:`bridge.pipeline_material` (triax,
calibrate, the FE material), :mod:`bridge.pipeline_dem` (DEM, aggregate),
:mod:`bridge.pipeline_fit` (fit), :mod:`bridge.pipeline_fe` (FE) and
:mod:`bridge.pipeline_stage` (:class:`StageLog`).

This module imports only the standard library at import time.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from dembc_common.files import atomic_write_json, read_json
from dembc_common.locks import LockHeld, file_lock

from . import pipeline_material as PM
from .cases import case_name, check_case_config, parse_dem_name, parse_fe_name
from .pipeline_dem import (aggregate_path, dem_cases, dem_configs, finished_stats, run_dem,
                           write_aggregate)
from .pipeline_fe import (FECase, fe_cases, fe_material, fe_stamp, run_fe, run_fe_case,
                          timed_fe_case)
from .pipeline_fit import fit_model, fit_record_path, laws_path
from .pipeline_material import run_calibrate, run_triax, triax_work
from .pipeline_stage import StageLog, no_threads

__all__ = ["Settings", "make_settings", "run_pipeline", "Summary", "StageLog", "DEFAULTS",
           "PAPER_RN", "MODELS", "FE_BC", "check_and_record_settings", "run_dem", "fit_model",
           "fe_cases", "run_fe", "FECase", "case_name", "parse_dem_name", "parse_fe_name",
           "run_triax", "run_calibrate", "triax_work", "dem_cases", "dem_configs",
           "aggregate_path", "write_aggregate", "finished_stats", "laws_path",
           "fit_record_path", "fe_material", "fe_stamp", "run_fe_case", "timed_fe_case",
           "link_dem"]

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
    #: the FE material: "calibrated" (from the pipeline's triax runs), "S0" or a TOML file
    fe_material: str = "calibrated"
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

    @property
    def calibrates(self) -> bool:
        """The pipeline runs the triax and calibrate stages (``fe_material`` "calibrated")."""
        return self.fe_material == "calibrated"

    @property
    def triax_preset(self) -> str:
        """The triax preset of the DEM preset (:func:`bridge.pipeline_material.triax_preset_for`)."""
        return PM.triax_preset_for(self.preset)

    @property
    def triax_overrides(self) -> dict:
        """The DEM overrides the triaxial tests share (the sand's parameters, threads)."""
        return PM.triax_overrides(self.overrides)


def make_settings(out, preset="quick", rns=None, models=None, jobs=1, overrides=None,
                  fe_bc="kinematic", fe_material="calibrated", rn_crit=0.75, dem=None,
                  scheduler=None, seeds=None) -> Settings:
    """Validate the options (ValueError with one line) and fill the preset's defaults.
    ``scheduler``: the DEM cases go to dask.distributed (``bridge.cluster``; ``--jobs``
    is then the workers' business and must stay 1).  ``seeds``: positive integers, each
    once; every (model, R_n) case runs once per seed (a seed in ``overrides`` conflicts).
    ``fe_material``: "calibrated" (the triax and calibrate stages make it), "S0" (the
    generic sand set, only when asked for) or a material TOML file."""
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
    fe_material = PM.check_fe_material(fe_material)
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
                 overrides=dict(overrides or {}), fe_bc=fe_bc, fe_material=fe_material,
                 rn_crit=float(rn_crit), dem=dem, scheduler=scheduler, seeds=seeds)
    dem_configs(s)                      # every case's parameters, checked by type and range
    for case in triax_work(s):          # and the triaxial tests'
        PM.triax_config(case)
    return s


# ---------------------------------------------------------------------------- the dem link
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
           "dem_overrides": json.loads(json.dumps(no_threads(s.overrides))),
           "rn": list(s.rns), "models": list(s.models), "fe_bc": s.fe_bc,
           "fe_material": s.fe_material, "rn_crit": s.rn_crit}
    if s.calibrates:
        new["triax"] = {"preset": s.triax_preset, "sigma_c": list(PM.TRIAX_SIGMA_C),
                        "overrides": json.loads(json.dumps(no_threads(s.triax_overrides)))}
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
    atomic_write_json(path, new)


@contextlib.contextmanager
def _pipeline_lock(root: Path):
    """An exclusive lock on OUT/.pipeline.lock for the whole run: a second pipeline on the
    same folder stops at once with one line (released when the process ends)."""
    with contextlib.ExitStack() as stack:
        try:
            stack.enter_context(file_lock(root / ".pipeline.lock", blocking=False))
        except LockHeld:
            raise ValueError(f"another dembc pipeline is running on {root}; "
                             "wait for it or use another -o folder") from None
        yield


# ---------------------------------------------------------------------------- driver
@dataclass
class Summary:
    stages: list                    #: [DEM, FE] StageLogs
    report: str                     #: "ran" | "skipped"
    fit: dict                       #: model -> (status, error)
    wall_s: float
    triax: StageLog | None = None   #: the triax stage (None: no calibration, --fe-material)
    calibrate: dict = field(default_factory=dict)   #: model -> (status, error)

    @property
    def failed(self) -> int:
        """Failed triax, DEM and FE cases plus models whose calibration or fit failed."""
        return (sum(len(st.failed) for st in self.stages)
                + (len(self.triax.failed) if self.triax is not None else 0)
                + sum(1 for st, err in self.calibrate.values() if err is not None)
                + sum(1 for st, err in self.fit.values() if err is not None and st != "none"))


def run_pipeline(s: Settings, log=print, dem_runner=None, triax_runner=None) -> Summary:
    """Run (or skip) every stage; see the module docstring.  Every case's configuration and
    every existing case folder are checked before anything is created or recorded.
    ``dem_runner`` and ``triax_runner`` run the DEM and triax cases in this process instead
    (tests; see :func:`run_dem` and :func:`run_triax`)."""
    from . import report

    t0 = time.time()
    root = Path(s.dem) if s.dem is not None else s.dem_root     # where the case folders are
    for (*_, folder), cfg in zip(dem_cases(s, root), dem_configs(s)):
        check_case_config(folder, cfg)
    for case in triax_work(s):
        PM.check_triax_folder(case)
    s.root.mkdir(parents=True, exist_ok=True)
    with _pipeline_lock(s.root):
        link_dem(s)
        check_and_record_settings(s)
        triax = run_triax(s, log, triax_runner) if s.calibrates else None
        cal = run_calibrate(s, log)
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
    summ = Summary([dem, fe], rep, fit, time.time() - t0, triax, cal)
    log("pipeline: " + "; ".join(
        ([triax.line(), _counts("calibrate", cal)] if triax is not None else [])
        + [dem.line(), _counts("fit", fit), fe.line(), f"report {rep} ({summ.wall_s:.1f} s)"]))
    return summ


def _counts(name: str, per_model: dict) -> str:
    """"name: k skipped, k ran, k failed" of a per-model stage (model -> (status, error))."""
    n = {k: sum(1 for st, _ in per_model.values() if st == k) for k in ("skipped", "ran", "failed")}
    return f"{name}: {n['skipped']} skipped, {n['ran']} ran, {n['failed']} failed"
