"""Shear tests over R_n and particle models, one folder per case.

    dembc sweep --rn 2,1,0.75,0.5,0.25,0.1,0.01 --model clumps,spheres --preset quick -o runs/ --jobs 2

    dembc sweep --rn 1,0.5,0.25 --preset quick -o /shared/runs --scheduler tcp://head:8786 \
                --threads-per-case 8                     # one dask task per case
    dembc sweep --rn 1,0.5 --preset tiny -o runs/ --scheduler local:2   # a local dask cluster
    dembc sweep --rn 1,0.5,0.25,0.01 --seeds 1,2,3 --preset quick -o runs/ --jobs 2
                                                         # 3 replicates per R_n

Case folders are ``<out>/<model>_rn<R_n>`` (with --seeds ``<out>/<model>_rn<R_n>_seed<seed>``,
one per seed; the seed is the shear test's ``seed`` parameter, so --set seed=N with --seeds
is refused).  With --seeds the finished cases are aggregated per model and R_n (mean,
sample sd, s.e. = sd/sqrt(n), n) into ``<out>/aggregate.json`` and ``<out>/aggregate.csv``
(docs/bridge.md, "Replicates"): every finished case folder there, earlier sweeps' too.
Finished cases (stats.json present) are
skipped, interrupted ones resumed; one failing case does not stop the others (its error
is in ``<case>/error.txt``).  Each job gets cores/jobs numba threads (--threads-per-case
sets them).  With --scheduler the cases run on dask.distributed (pip install
'dembc[cluster]'; docs/cluster.md): a case whose worker is lost resumes from its
checkpoint elsewhere, a case failing twice is reported with its log.  Every case's
configuration is checked before any folder is created.
"""
from __future__ import annotations

import os

HELP = "run shear tests for several R_n and models (resumable, parallel jobs)"


def add_arguments(p):
    from ._options import add_distribution_options, add_seeds_option

    p.add_argument("--rn", required=True, help="comma-separated R_n values")
    p.add_argument("--model", default="spheres", help="comma-separated: clumps,spheres")
    p.add_argument("--preset", default="quick")
    p.add_argument("--config", help="TOML file of shear-test parameters")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("-o", "--output", required=True, help="root folder of the case folders")
    add_seeds_option(p)
    add_distribution_options(p, "cases")
    p.add_argument("--quiet", action="store_true")


def run(args) -> int:
    from dem.scenarios.shear_box import make_config

    from bridge.cases import Case, check_case_config, seeded_cases, with_seed, with_threads
    from bridge.cluster import parse_scheduler, run_work

    from ._options import explicit_options, float_list, model_list, overrides, seed_list
    from .shear import summary_line

    rns = float_list(args.rn, "--rn")
    models = model_list(args.model)
    seeds = seed_list(args.seeds)
    if args.jobs < 1:
        raise ValueError(f"--jobs {args.jobs} must be >= 1")
    if args.scheduler is not None:
        parse_scheduler(args.scheduler)                 # its syntax, before any work
        if args.jobs != 1:
            raise ValueError("--jobs is for the local pool; with --scheduler the workers run "
                             "the cases (local:N runs N at a time)")
    ov = overrides(args.config, args.set, explicit=explicit_options(seeds))
    ov = with_threads(ov, args.threads_per_case)
    todo, done = [], []
    for m, rn, seed, folder in seeded_cases(rns, models, args.output, seeds):
        case_ov = with_seed(ov, seed)                   # validate all, no mixed settings
        cfg = make_config(args.preset, rn, m, case_ov)
        check_case_config(folder, cfg)
        (done if (folder / "stats.json").exists() else todo).append((m, rn, folder, cfg,
                                                                     case_ov))
    for _, _, folder, _, _ in done:
        print(f"{folder}: finished, skipped")
    failed = []

    def on_done(res):
        if res.error:
            failed.append(res.folder)
            print(f"{res.folder}: FAILED: {res.error.splitlines()[0]}", flush=True)
        else:
            print(summary_line(res.stats, res.folder), flush=True)

    def make_work(threads):
        return [Case(m, rn, os.fspath(folder), args.preset, case_ov, threads, cfg.u_max)
                for m, rn, folder, cfg, case_ov in todo]

    if todo:                        # nothing to do: no pool, no scheduler contacted
        run_work(make_work, ov=ov, jobs=args.jobs, scheduler=args.scheduler, on_done=on_done,
                 log=(lambda *a: None) if args.quiet else (lambda *a: print(*a, flush=True)))
    print(f"sweep: {len(done)} skipped, {len(todo) - len(failed)} finished, {len(failed)} failed")
    if seeds is not None:
        _write_aggregate(args.output)
    return 1 if failed else 0


def _write_aggregate(root) -> None:
    """aggregate.json / aggregate.csv of every finished case folder under ``root`` (this
    sweep's and earlier ones', as the report and the pipeline's fit read them;
    bridge.replicates); a run breaking the stats.json contract is left out (named);
    replicates that cannot be aggregated (the same seed twice, other settings) are reported
    and nothing is written."""
    from pathlib import Path

    from bridge.cases import parse_dem_case
    from bridge.replicates import ReplicatesError, aggregate, read_runs

    if not Path(root).is_dir():
        return
    folders = sorted(d for d in Path(root).iterdir() if d.is_dir() and parse_dem_case(d.name))
    runs, bad = read_runs(folders)
    for b in bad:
        print(f"aggregate: left out: {b['error']}")
    if not runs:
        return
    try:
        agg = aggregate(runs)
    except ReplicatesError as exc:
        print(f"aggregate: not written: {exc}")
        return
    pj, _ = agg.write(root)
    ns = sorted({g.n_runs for g in agg.groups})
    print(f"aggregate: {len(agg.groups)} (model, R_n) group(s) of {'/'.join(map(str, ns))} "
          f"run(s) -> {pj} (and .csv)")
