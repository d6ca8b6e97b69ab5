"""Shear tests over R_n and particle models, one folder per case.

    dembc sweep --rn 2,1,0.75,0.5,0.25,0.1,0.01 --model clumps,spheres --preset quick -o runs/ --jobs 2

Case folders are ``<out>/<model>_rn<R_n>``; finished cases (stats.json present) are
skipped, interrupted ones resumed; one failing case does not stop the others (its error
is in ``<case>/error.txt``).  Each job gets cores/jobs numba threads.
"""
from __future__ import annotations

import os

HELP = "run shear tests for several R_n and models (resumable, parallel jobs)"


def add_arguments(p):
    p.add_argument("--rn", required=True, help="comma-separated R_n values")
    p.add_argument("--model", default="spheres", help="comma-separated: clumps,spheres")
    p.add_argument("--preset", default="quick")
    p.add_argument("--config", help="TOML file of shear-test parameters")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("-o", "--output", required=True, help="root folder of the case folders")
    p.add_argument("--jobs", type=int, default=1, help="cases run at the same time")
    p.add_argument("--quiet", action="store_true")


def case_folder(root, model: str, rn: float) -> str:
    return os.path.join(root, f"{model}_rn{rn:g}")


def cases(rns, models, root):
    return [(m, rn, case_folder(root, m, rn)) for m in models for rn in rns]


def case_threads(ov: dict, jobs: int) -> int:
    """Numba threads per case: ``--set threads=N`` if given, else cores // jobs (>= 1).
    More threads than cores in total is costly: an oversubscribed 2-thread case was
    measured 3.5-10x slower on 2 cores."""
    return int(ov.get("threads") or 0) or max(1, (os.cpu_count() or 1) // jobs)


def watch_parent(parent_pid: int) -> None:
    """In a worker: exit within a second once the process that spawned it is gone, so a
    killed sweep or pipeline leaves nothing writing into a case folder."""
    import threading
    import time

    def watch():
        while True:
            time.sleep(1.0)
            if os.getppid() != parent_pid:
                os._exit(3)

    threading.Thread(target=watch, daemon=True).start()


def _sweep_worker(parent_pid, model, rn, folder, preset, ov, threads):
    watch_parent(parent_pid)
    return run_case(model, rn, folder, preset, ov, threads)


def run_case(model, rn, folder, preset, ov, threads):
    """Worker (a separate process): one shear test, errors returned as text."""
    os.environ["NUMBA_NUM_THREADS"] = str(threads)
    import traceback

    from dem.scenarios.shear_box import make_config, run_shear

    try:
        cfg = make_config(preset, rn, model, dict(ov, threads=threads))
        os.makedirs(folder, exist_ok=True)
        with open(os.path.join(folder, "run.log"), "a") as logf:
            def log(*a):
                print(*a, file=logf, flush=True)

            stats = run_shear(cfg, folder, resume=True, progress=False, log=log)
        err = os.path.join(folder, "error.txt")
        if os.path.exists(err):
            os.remove(err)
        return folder, stats, None
    except Exception as exc:  # noqa: BLE001 - reported per case, the sweep goes on
        with open(os.path.join(folder, "error.txt"), "w") as f:
            f.write(traceback.format_exc())
        return folder, None, f"{type(exc).__name__}: {exc}"


def run(args) -> int:
    import concurrent.futures as cf
    import multiprocessing as mp

    from ._options import float_list, overrides
    from .shear import summary_line

    rns = float_list(args.rn, "--rn")
    models = [m.strip() for m in args.model.split(",") if m.strip()]
    for m in models:
        if m not in ("clumps", "spheres"):
            raise ValueError(f"--model {m!r}: must be clumps or spheres")
    if any(r < 0 for r in rns):
        raise ValueError(f"--rn {args.rn}: R_n must be >= 0")
    if args.jobs < 1:
        raise ValueError(f"--jobs {args.jobs} must be >= 1")
    ov = overrides(args.config, args.set)
    from dem.scenarios.shear_box import make_config

    for m in models:  # validate every case before starting any
        for rn in rns:
            make_config(args.preset, rn, m, ov)
    from pathlib import Path

    from bridge.pipeline import check_case_config

    todo, done = [], []
    for m, rn, folder in cases(rns, models, args.output):   # no mixed settings in one sweep
        check_case_config(Path(folder), make_config(args.preset, rn, m, ov))
    for m, rn, folder in cases(rns, models, args.output):
        (done if os.path.exists(os.path.join(folder, "stats.json")) else todo).append((m, rn, folder))
    for _, _, folder in done:
        print(f"{folder}: finished, skipped")
    threads = case_threads(ov, args.jobs)
    failed = 0
    ctx = mp.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=args.jobs, mp_context=ctx) as pool:
        futs = [pool.submit(_sweep_worker, os.getpid(), m, rn, folder, args.preset, ov, threads)
                for m, rn, folder in todo]
        for fut in cf.as_completed(futs):
            folder, stats, err = fut.result()
            if err:
                failed += 1
                print(f"{folder}: FAILED: {err.splitlines()[0]}")
            else:
                print(summary_line(stats, folder))
    print(f"sweep: {len(done)} skipped, {len(todo) - failed} finished, {failed} failed")
    return 1 if failed else 0
