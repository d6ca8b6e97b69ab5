"""The DEM cases of a sweep or a pipeline: names, folders, their recorded settings.

A case is one shear test of one particle model at one R_n, in the folder
``<root>/<model>_rn<R_n>`` (R_n with ``%g``); with replicate seeds (``--seeds``) one folder
per seed, ``<root>/<model>_rn<R_n>_seed<seed>``.  FE cases add the wall mode,
``<model>_rn<R_n>_<mode>`` (one per R_n: the FE applies the laws fitted from all seeds).
The folder is the contract between the stages: ``stats.json`` is written last, so its
presence means finished.
"""
from __future__ import annotations

import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from dembc_common.files import read_json

__all__ = ["MODELS", "case_name", "case_folder", "cases", "seeded_cases", "parse_dem_name",
           "parse_dem_case", "parse_fe_name", "check_case_config", "recorded_threads",
           "case_threads", "with_threads", "with_seed", "last_u_x", "Case", "CaseResult",
           "numba_pool_at_least", "run_case", "Progress", "watch_parent", "run_cases",
           "PROGRESS_EVERY", "stage_prefix"]

MODELS = ("clumps", "spheres")

_FE_NAME = re.compile(r"^(clumps|spheres)_rn([0-9.eE+-]+)_(fixed|kinematic|static)$")
_DEM_NAME = re.compile(r"^(clumps|spheres)_rn([0-9.eE+-]+)(?:_seed([0-9]+))?$")


def case_name(model: str, rn: float, seed: int | None = None) -> str:
    """``<model>_rn<R_n>``, R_n formatted with ``%g``; ``_seed<seed>`` appended for a
    replicate (``--seeds``); ``seed`` None: the name of a run with the config's own seed."""
    return f"{model}_rn{rn:g}" + ("" if seed is None else f"_seed{int(seed)}")


def case_folder(root, model: str, rn: float, seed: int | None = None) -> str:
    """The case folder under ``root``."""
    return os.path.join(root, case_name(model, rn, seed))


def cases(rns, models, root) -> list[tuple[str, float, Path]]:
    """``(model, R_n, folder)`` of every model and R_n, models outermost."""
    return [(m, rn, Path(case_folder(root, m, rn))) for m in models for rn in rns]


def seeded_cases(rns, models, root, seeds=None) -> list[tuple[str, float, int | None, Path]]:
    """``(model, R_n, seed, folder)`` of every model, seed and R_n: models outermost, then the
    seeds, so that an interrupted sweep has the whole R_n range of its first seeds.
    ``seeds`` None: one case per (model, R_n) with the config's own seed (seed None, the
    folders of :func:`cases`)."""
    if seeds is None:
        return [(m, rn, None, f) for m, rn, f in cases(rns, models, root)]
    return [(m, rn, int(sd), Path(case_folder(root, m, rn, sd)))
            for m in models for sd in seeds for rn in rns]


def parse_dem_case(name: str):
    """(model, R_n, seed) from a DEM case folder name (seed None without a ``_seed`` suffix),
    or None."""
    m = _DEM_NAME.match(name)
    if m is None:
        return None
    try:
        rn = float(m.group(2))
    except ValueError:
        return None
    return m.group(1), rn, None if m.group(3) is None else int(m.group(3))


def parse_dem_name(name: str):
    """(model, R_n) from a DEM case folder name (with or without a seed suffix), or None."""
    p = parse_dem_case(name)
    return None if p is None else p[:2]


def parse_fe_name(name: str):
    """(model, R_n, mode) from an FE case folder name, or None."""
    m = _FE_NAME.match(name)
    return None if m is None else (m.group(1), float(m.group(2)), m.group(3))


def with_seed(ov: dict, seed: int | None) -> dict:
    """The overrides of one replicate: ``ov`` with ``seed`` set (``ov`` itself for None)."""
    return ov if seed is None else dict(ov, seed=int(seed))


# ------------------------------------------------------------------ recorded settings
def check_case_config(folder: Path, cfg, changes=None) -> None:
    """An existing case folder must hold the same configuration (the thread count aside);
    ValueError (one line) naming the changed parameters otherwise.  ``changes(old, cfg)``
    lists the changed fields (default: the shear test's ``config_changes``)."""
    p = Path(folder) / "config.json"
    if not p.exists():
        return
    try:
        old = read_json(p)["config"]
    except (OSError, KeyError, TypeError, ValueError):
        return
    if changes is None:
        from dem.scenarios.shear_box import config_changes as changes

    diff = [k for k in changes(old, cfg) if k != "threads"]
    if diff:
        raise ValueError(f"{folder} was run with other settings (changed: {', '.join(diff)}); "
                         "use another -o folder or remove that case folder")


def recorded_threads(folder: Path) -> int | None:
    """The thread count an unfinished case was started with (config.json), or None."""
    try:
        return int(read_json(Path(folder) / "config.json")["config"]["threads"]) or None
    except (OSError, KeyError, TypeError, ValueError):
        return None


def case_threads(ov: dict, jobs: int) -> int:
    """Numba threads per case: ``--set threads=N`` if given, else cores // jobs (>= 1).
    More threads than cores in total is costly: an oversubscribed 2-thread case was
    measured 3.5-10x slower on 2 cores."""
    return int(ov.get("threads") or 0) or max(1, (os.cpu_count() or 1) // jobs)


def with_threads(ov: dict, threads_per_case: int | None) -> dict:
    """``ov`` with ``threads`` set from ``--threads-per-case`` (the same parameter as
    ``--set threads=N``: giving both with different values is refused, one line)."""
    if threads_per_case is None:
        return ov
    if not (isinstance(threads_per_case, int) and threads_per_case >= 1):
        raise ValueError(f"--threads-per-case {threads_per_case}: must be an integer >= 1")
    if ov.get("threads") not in (None, threads_per_case):
        raise ValueError(f"--threads-per-case {threads_per_case} conflicts with threads = "
                         f"{ov['threads']} (--set or --config): give it once")
    return dict(ov, threads=threads_per_case)


def last_u_x(folder: Path) -> float | None:
    """u_x [m] of the last complete row of a case's history.csv, or None (progress lines)."""
    p = Path(folder) / "history.csv"
    try:
        with open(p, "rb") as fh:
            head = fh.readline().decode().strip().split(",")
            fh.seek(0, 2)
            fh.seek(max(0, fh.tell() - _TAIL_BYTES))
            lines = fh.read().decode(errors="replace").splitlines()
        i = head.index("u_x")
        for ln in reversed(lines[:-1] if len(lines) > 1 else lines):
            parts = ln.split(",")
            if len(parts) == len(head):
                return float(parts[i])
    except (OSError, ValueError, IndexError):
        return None
    return None


#: bytes read from the end of history.csv to find its last complete row (rows are ~200 B)
_TAIL_BYTES = 4096


# ------------------------------------------------------------------ one case
@dataclass(frozen=True)
class Case:
    """One case to run: model, R_n, folder, preset, parameter overrides, threads.

    ``task``: the module-level function that runs it, called as ``task(model, rn, folder,
    preset, overrides, threads) -> (folder, stats, error)`` in a worker (it travels by
    name: a spawned process or a dask worker imports its module); None is
    :func:`run_case`, a DEM shear test.  The pipeline's triaxial tests give
    :func:`bridge.pipeline_material.run_triax_case` (``rn`` is then sigma_c [Pa])."""

    model: str
    rn: float
    folder: str
    preset: str
    overrides: dict
    threads: int
    u_max: float = 0.0      #: the case's final u_x [m], for progress lines (0: not shown)
    task: Callable | None = None        #: what runs the case (None: :func:`run_case`)
    label: str = ""         #: its name in the progress lines (default: the folder's name)

    @property
    def name(self) -> str:
        return self.label or os.path.basename(self.folder)


@dataclass(frozen=True)
class CaseResult:
    """What a worker sends back: the case's stats.json content, or a one-line error."""

    folder: str
    stats: dict | None
    error: str | None
    elapsed_s: float


def numba_pool_at_least(threads: int) -> None:
    """Before numba's first import in this process: its thread pool gets at least
    ``threads`` threads (``NUMBA_NUM_THREADS``).  Numba fixes the pool size then and fails
    on the next compilation if the variable changes later, so it is never touched once
    numba is loaded; the engine sets the threads of each run (``numba.set_num_threads``)."""
    if "numba" in sys.modules:
        return
    try:
        now = int(os.environ.get("NUMBA_NUM_THREADS") or 0)
    except ValueError:
        now = 0
    if now < threads:
        os.environ["NUMBA_NUM_THREADS"] = str(threads)


def run_case(model, rn, folder, preset, ov, threads) -> tuple:
    """One shear test in this process (resuming an unfinished folder), its log in
    ``<folder>/run.log``; errors are returned as text (traceback in ``<folder>/error.txt``)
    so that one failing case does not stop the others.  Returns (folder, stats, error)."""
    numba_pool_at_least(threads)
    import traceback

    from dem.scenarios.shear_box import make_config, run_shear

    os.makedirs(folder, exist_ok=True)          # error.txt goes there, whatever fails
    try:
        cfg = make_config(preset, rn, model, dict(ov, threads=threads))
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


# ------------------------------------------------------------------ the worker pool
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


def stage_prefix(stage: str) -> str:
    """The start of a stage's log lines: "dem  ", "triax " (the stage name, then a space,
    at least 5 characters)."""
    return f"{stage:<4} "


class Progress:
    """What each case of a run is doing (queued, running, done, failed) and the lines that
    say so: "running" only when a worker reports that the case really started, and after
    every finished case the summary ``done / running / queued / failed``.  Shared by the
    local pool and the dask scheduler (:mod:`bridge.cluster`); ``stage`` starts every line
    (``dem``; the pipeline's triaxial tests: ``triax``)."""

    def __init__(self, work: list[Case], log, stage: str = "dem"):
        self.cases = {c.folder: c for c in work}
        self.state = {c.folder: "queued" for c in work}
        self.log = log
        self.prefix = stage_prefix(stage)

    def name(self, folder: str) -> str:
        """The progress name of ``folder``'s case (its folder's name if it is not one)."""
        c = self.cases.get(folder)
        return c.name if c is not None else os.path.basename(folder)

    def count(self, state: str) -> int:
        return sum(1 for v in self.state.values() if v == state)

    def started(self, folder: str, where: str = "") -> None:
        """A worker started ``folder``'s case; "running" is logged the first time."""
        if self.state.get(folder) == "queued":
            self.state[folder] = "running"
            self.log(f"{self.prefix}{self.name(folder)}: running{where}")

    def queued(self, folder: str) -> None:
        """The case waits for a worker again (resubmitted after a failed attempt)."""
        self.state[folder] = "queued"

    def finished(self, folder: str, ok: bool) -> None:
        self.state[folder] = "done" if ok else "failed"
        self.log(self.summary())

    def summary(self) -> str:
        return (f"{self.prefix}{self.count('done')} done, {self.count('running')} running, "
                f"{self.count('queued')} queued, {self.count('failed')} failed "
                f"(of {len(self.state)})")

    def running_line(self) -> str:
        """u_x reached by each running case, then the summary (the periodic progress line);
        a case without u_x (no final u_x given, none in its history.csv) is only named."""
        parts = []
        for folder, c in self.cases.items():
            if self.state[folder] == "running":
                u = last_u_x(Path(folder))
                if u is None and not c.u_max:
                    parts.append(c.name)
                    continue
                total = f"/{c.u_max * 1e3:.2f}" if c.u_max else ""
                parts.append(f"{c.name} u_x = {'-' if u is None else f'{u * 1e3:.2f}'}{total} mm")
        return (self.prefix + "".join(p + "; " for p in parts)
                + self.summary()[len(self.prefix):])


_EVENTS = None   # in a worker: the queue of (kind, value) events read by the pool


def _init_worker(parent_pid: int, events, numba_threads: int) -> None:
    global _EVENTS
    _EVENTS = events
    numba_pool_at_least(numba_threads)      # the largest thread count of the cases
    watch_parent(parent_pid)
    events.put(("pid", os.getpid()))


def _pool_task(case: Case) -> CaseResult:
    import time

    _EVENTS.put(("start", case.folder))
    t0 = time.time()
    folder, stats, err = (case.task or run_case)(case.model, case.rn, case.folder, case.preset,
                                                 case.overrides, case.threads)
    return CaseResult(folder, stats, err, time.time() - t0)


#: the error of the cases a killed worker process took down with the pool
WORKER_DIED = ("a worker process died (killed, or out of memory) and the pool stopped its "
               "cases; each keeps its last checkpoint: run the same command again to resume")
#: seconds between the pool's progress lines of running cases
PROGRESS_EVERY = 60.0
#: seconds a worker gets to checkpoint after Ctrl-C before it is sent SIGINT itself
INTERRUPT_GRACE_S = 3.0


def run_cases(work: list[Case], jobs: int, *, on_done, log=print, runner=None,
              progress_every: float = PROGRESS_EVERY, stage: str = "dem") -> None:
    """Run ``work`` in ``jobs`` spawned worker processes (each case with its own numba thread
    count), calling ``on_done(CaseResult)`` as each finishes, then logging the summary
    (done / running / queued / failed); "running" is logged when a case really starts (a
    worker says so; a case waiting for a worker is queued) and, every ``progress_every`` s,
    the u_x reached by each running case.

    Each case runs its ``task`` (:class:`Case`; default :func:`run_case`).  ``runner(model,
    rn, folder, preset, ov, threads) -> (folder, stats, error)`` runs the cases in this
    process one after the other instead of their task (tests).  On an exception (Ctrl-C)
    queued cases are dropped and the workers get :data:`INTERRUPT_GRACE_S` to checkpoint.
    ``stage`` starts the log lines (:class:`Progress`)."""
    import time

    progress = Progress(work, log, stage)
    if runner is not None:
        for c in work:
            progress.started(c.folder, f" ({c.preset} preset, {c.threads} thread(s))")
            t0 = time.time()
            res = CaseResult(*runner(c.model, c.rn, c.folder, c.preset, c.overrides, c.threads),
                             time.time() - t0)
            on_done(res)
            progress.finished(c.folder, res.error is None)
        return
    if not work:
        return
    import concurrent.futures as cf
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    events = ctx.SimpleQueue()
    jobs = min(jobs, len(work))
    log(f"{progress.prefix}{len(work)} case(s) to run, {jobs} at a time "
        f"({', '.join(c.name for c in work)}); per-case logs in <case>/run.log")
    pool = cf.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_init_worker,
                                  initargs=(os.getpid(), events, max(c.threads for c in work)))
    pids = set()
    try:
        futs = {pool.submit(_pool_task, c): c for c in work}
        pending, last = set(futs), time.time()
        while pending:
            finished, pending = cf.wait(pending, timeout=1.0, return_when=cf.FIRST_COMPLETED)
            _drain(events, pids, progress)
            broken = False
            for f in finished:
                try:
                    res = f.result()
                except cf.process.BrokenProcessPool:
                    broken = True
                    continue
                on_done(res)
                progress.finished(res.folder, res.error is None)
            if broken:     # a worker was killed: the pool stops every case it held
                for f in [f for f in futs if f in pending or not f.done() or f.exception()]:
                    c = futs[f]
                    on_done(CaseResult(c.folder, None, WORKER_DIED, 0.0))
                    progress.finished(c.folder, False)
                break
            if time.time() - last >= progress_every and pending:
                last = time.time()
                log(progress.running_line())
    except BaseException:
        _interrupt(pool, events, pids)
        raise
    pool.shutdown(wait=True)


def _drain(events, pids: set, progress: Progress | None) -> None:
    while not events.empty():
        kind, value = events.get()
        if kind == "pid":
            pids.add(value)
        elif kind == "start" and progress is not None:
            progress.started(value)


def _interrupt(pool, events, pids: set) -> None:
    """Ctrl-C reaches the workers too (they checkpoint and stop); a signal sent to this
    process alone is passed on after a grace period, and queued cases are dropped."""
    import signal
    import time

    pool.shutdown(wait=False, cancel_futures=True)
    deadline = time.time() + INTERRUPT_GRACE_S
    _drain(events, pids, None)
    while time.time() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.1)
    for p in pids:
        if _alive(p):
            try:
                os.kill(p, signal.SIGINT)
            except OSError:
                pass
    pool.shutdown(wait=True, cancel_futures=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except OSError:
        return False
    return True
