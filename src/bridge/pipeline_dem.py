"""The pipeline's DEM stage: one shear test per model, R_n (and seed) into ``OUT/dem``, the
replicates' aggregate, and the finished runs the fit reads.

::

    OUT/dem/<model>_rn<R_n>/     one DEM shear test per case (``dembc shear`` run folder);
                                 with ``seeds`` one per seed, <model>_rn<R_n>_seed<seed>/
    OUT/aggregate.json, .csv     with ``seeds``: the finished runs aggregated per model and
                                 R_n (mean, sd, s.e., n; :mod:`bridge.replicates`)

A case with ``stats.json`` (written last) is finished and skipped; an unfinished one resumes
from its checkpoint (``run_shear(resume=True)``).  The cases run in spawned worker processes
(``--jobs`` at a time, :func:`bridge.cases.run_cases`, the pool ``dembc sweep`` uses too) or
as dask tasks with ``--scheduler`` (:func:`bridge.cluster.run_work`).

This module imports only the standard library at import time.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

from dembc_common.files import read_json

from .cases import Case, parse_dem_name, recorded_threads, seeded_cases, with_seed
from .cluster import run_work
from .pipeline_stage import StageLog, fmt

if TYPE_CHECKING:
    from .pipeline import Settings

__all__ = ["dem_cases", "dem_configs", "run_dem", "aggregate_path", "write_aggregate",
           "finished_stats"]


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
                f"phi_peak = {fmt(r.get('phi_peak_deg'), '.1f')} deg, phi_res = "
                f"{fmt(r.get('phi_res_deg'), '.1f')} deg, B = {fmt(r.get('B'), '.2f')}, "
                f"A = {fmt(r.get('A'), '.3f')}")

    run_work(make_work, ov=ov, jobs=s.jobs, scheduler=s.scheduler, on_done=done, log=log,
             runner=runner)
    return st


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
