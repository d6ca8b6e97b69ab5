"""Where the DEM cases run: the local worker pool, or a dask.distributed scheduler.

``--scheduler ADDRESS`` (``dembc sweep``, ``dembc pipeline``) sends one task per DEM case to
a running ``distributed`` scheduler (``tcp://HOST:PORT``, or the scheduler file that
``dask scheduler --scheduler-file`` writes); ``--scheduler local:N`` starts a
``LocalCluster`` of N worker processes on this machine.  Without it the cases run in the
local pool (:func:`bridge.cases.run_cases`).  The recipes (Slurm through dask-jobqueue, an
existing dask cluster) are in docs/cluster.md.

How a case runs on dask:

* one task (:func:`case_task`) per case runs the case's task on a worker (``Case.task``:
  :func:`bridge.cases.run_case` by default; the pipeline's triaxial tests give theirs):
  the case writes its folder on the shared file system (the run folder is the contract,
  as with the pool) and the task returns the case's ``stats.json`` without its resolved
  configuration (about a kB), nothing else;
* threads: a task asks for ``threads`` units of the worker resource ``cores``, which a
  worker declares (``dask worker --resources cores=N``; ``local:N`` does it), so the
  scheduler never gives a worker more case threads than it has cores, and a task refuses
  to run with more threads than its worker's cores or CPUs.  The thread count is the
  case's configuration (``threads``, ``--threads-per-case``): the results depend on it
  only, not on the worker, so a case gives the same numbers in the pool and on dask;
* a worker lost in the middle of a case (killed, its node gone): the scheduler gives the
  task to another worker, which resumes the case from its last checkpoint
  (``run_shear(resume=True)``); ``<case>/run.log`` is locked (``flock``) while a task runs
  the case, so two attempts never write into one folder at once;
* a case that fails (an error, or every worker that ran it was lost) is submitted once
  more; a second failure is reported with the case's log path, and the others go on;
* the client interrupted (Ctrl-C): the running cases checkpoint and stop (the client has
  each worker raise KeyboardInterrupt in their threads, as Ctrl-C does to ``dembc
  shear``; ``local:N`` workers ignore the terminal's SIGINT and wait for that), the queued
  ones are cancelled; rerunning the same command submits only the unfinished cases
  (``stats.json`` marks a finished one), which resume from their checkpoints.  A task the
  client could not stop (it was killed) runs on; the resubmitted case waits for it (the
  lock) and then finds it finished or resumes it;
* progress: "running" when a worker reports that a case started (a worker event, not
  when it is queued), one line per finished case, then done / running / queued / failed.

``distributed`` is imported only when a scheduler is used (the extra ``dembc[cluster]``):
``import bridge`` and the local pool do not need it.
"""
from __future__ import annotations

import os
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, replace

from dembc_common.locks import file_lock

from .cases import (PROGRESS_EVERY, Case, CaseResult, Progress, case_threads,
                    numba_pool_at_least, run_case, run_cases)

__all__ = ["map_on_scheduler", "RESOURCE", "MAX_ATTEMPTS", "ClusterError", "SchedulerSpec", "parse_scheduler",
           "run_work", "open_scheduler", "start_local_cluster", "run_on_client", "case_task",
           "local_cores"]

#: the worker resource a case's threads are counted in (``dask worker --resources cores=N``)
RESOURCE = "cores"
#: attempts of a failing case before it is reported failed (the issue: "fails twice")
MAX_ATTEMPTS = 2
#: seconds the client waits for a finished task before it reads the workers' start events
#: (a finished task is seen at once; this only delays the "running" lines)
POLL_S = 1.0
#: seconds a remote scheduler gets to show a worker when the threads come from the workers
WORKER_WAIT_S = 30.0
#: seconds to reach a remote scheduler before giving up with a one-line error
CONNECT_TIMEOUT_S = 30.0
#: seconds the client waits after Ctrl-C for the running cases to checkpoint and stop (one
#: npz and two small JSON files each; generous for a network file system)
STOP_GRACE_S = 60.0
#: dask settings of a local:N cluster (scheduler, nannies, workers): no statistical profiler
#: (it samples the stacks every 10 ms in the process that runs the case), the event-loop
#: tick every 1 s instead of 20 ms, the system monitor every 5 s instead of 0.5 s.  Measured
#: idle over 10 s with 2 workers: 0.65 s of CPU with dask's defaults, 0.13 s with these
LOCAL_WORKER_CONFIG = {"distributed.worker.profile.enabled": False,
                       "distributed.admin.tick.interval": "1s",
                       "distributed.admin.system-monitor.interval": "5s"}
#: how to get the optional dependencies
EXTRA_HINT = "pip install 'dembc[cluster]'"


class ClusterError(ValueError):
    """A scheduler problem the user can fix (one line, exit status 2 at the command line)."""


@dataclass(frozen=True)
class SchedulerSpec:
    """A parsed ``--scheduler``: ``local`` (``workers`` processes here), ``address`` or
    ``file`` (a scheduler file, ``*.json``)."""

    kind: str
    target: str = ""
    workers: int = 0

    def __str__(self) -> str:
        return f"local:{self.workers}" if self.kind == "local" else self.target


def parse_scheduler(text) -> SchedulerSpec:
    """``local:N``, ``tcp://HOST:PORT`` (or ``HOST:PORT``, another dask protocol) or a
    scheduler file ``*.json``; ClusterError (one line) otherwise.  Imports nothing."""
    t = str(text).strip()
    if t == "local" or t.startswith("local:"):
        n = t.partition(":")[2]
        if not n.isdigit() or int(n) < 1:
            raise ClusterError(f"--scheduler {t!r}: local:N needs a number of workers N >= 1")
        return SchedulerSpec("local", "", int(n))
    if t.endswith(".json"):
        return SchedulerSpec("file", t)
    if ":" in t and not t.endswith(":"):
        return SchedulerSpec("address", t)
    raise ClusterError(f"--scheduler {t!r}: expected local:N, tcp://HOST:PORT or a scheduler "
                       "file (*.json)")


def _distributed():
    try:
        import distributed
    except ImportError as exc:
        raise ClusterError(f"--scheduler needs dask.distributed, which is not installed "
                           f"({exc}): {EXTRA_HINT}") from None
    return distributed


def _cpus() -> int:
    """CPUs this process may run on (a batch job's allocation, not the node's count)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def local_cores(workers: int) -> int:
    """Cores of each worker of ``local:N``: this machine's CPUs shared out (>= 1)."""
    return max(1, _cpus() // workers)


# ------------------------------------------------------------------ the entry point
def run_work(make_work, *, ov: dict, jobs: int = 1, scheduler=None, on_done, log=print,
             runner=None, progress_every: float = PROGRESS_EVERY, stage: str = "dem") -> None:
    """Build the cases with their thread count, ``make_work(threads) -> [Case]``, and run
    them: in the local pool (``jobs`` at a time; threads from ``ov`` or cores/jobs) or, with
    ``scheduler`` (``--scheduler``), on dask.  ``on_done(CaseResult)`` as each finishes.
    Each case runs its ``task`` (default :func:`bridge.cases.run_case`); ``stage`` starts
    the progress lines."""
    if scheduler is None:
        run_cases(make_work(case_threads(ov, jobs)), jobs, on_done=on_done, log=log,
                  runner=runner, progress_every=progress_every, stage=stage)
        return
    with open_scheduler(parse_scheduler(scheduler), ov, log) as (client, threads):
        run_on_client(client, make_work(threads), on_done=on_done, log=log,
                      progress_every=progress_every, stage=stage)


def map_on_scheduler(scheduler, func, items: list, *, log=print) -> list:
    """``[func(item) for item in items]`` as dask tasks of one core each on ``scheduler``
    (``--scheduler``), results in the order of ``items`` (small values: the work writes into
    its own folder).  Used for the pipeline's FE cases, seconds each."""
    if not items:
        return []
    with open_scheduler(parse_scheduler(scheduler), {"threads": 1}, log) as (client, _):
        futs = client.map(func, items, pure=False, resources={RESOURCE: 1})
        return client.gather(futs)


@contextmanager
def open_scheduler(spec: SchedulerSpec, ov: dict, log=print):
    """Connect to the scheduler (or start ``local:N``); yields ``(client, threads)``, the
    thread count per case: ``ov["threads"]`` or, by default, a local worker's cores or the
    fewest cores a connected worker declares.  Closes what it opened."""
    distributed = _distributed()
    want = int(ov.get("threads") or 0) or None
    cluster = None
    if spec.kind == "local":
        cores = local_cores(spec.workers)
        if want is not None and want > cores:
            raise ClusterError(f"--threads-per-case {want} with --scheduler {spec}: each local "
                               f"worker has {cores} core(s) ({_cpus()} CPUs / {spec.workers})")
        cluster = start_local_cluster(spec.workers, cores)
        client = distributed.Client(cluster)
        threads = want or cores
        log(f"dem  scheduler: a local dask cluster of {spec.workers} worker(s), {cores} "
            f"core(s) each ({cluster.scheduler_address})")
    else:
        client = _connect(distributed, spec)
        try:
            threads = _threads_from_workers(client, want, spec, log)
        except BaseException:
            client.close()
            raise
    try:
        yield client, threads
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def start_local_cluster(workers: int, cores: int):
    """A ``LocalCluster`` of ``workers`` processes, one case at a time each, declaring
    ``cores`` cores (the resource :data:`RESOURCE`); no memory limit, as the local pool."""
    import logging

    distributed = _distributed()
    import dask

    with dask.config.set(LOCAL_WORKER_CONFIG):          # the nannies hand it to the workers
        return distributed.LocalCluster(n_workers=workers, threads_per_worker=1,
                                        processes=True, resources={RESOURCE: cores},
                                        memory_limit=0, dashboard_address=None,
                                        silence_logs=logging.ERROR, preload=[__name__])


def dask_setup(worker) -> None:
    """Preload of the ``local:N`` workers: Ctrl-C at the terminal reaches them too, and they
    leave it to the client, which asks them to checkpoint (:func:`_stop_cases`)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _connect(distributed, spec: SchedulerSpec):
    if spec.kind == "file" and not os.path.isfile(spec.target):
        raise ClusterError(f"--scheduler {spec}: no such scheduler file")
    try:
        if spec.kind == "file":
            return distributed.Client(scheduler_file=spec.target, timeout=CONNECT_TIMEOUT_S)
        return distributed.Client(spec.target, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ClusterError(f"--scheduler {spec}: cannot connect ({msg})") from None


def _worker_cores(client) -> dict:
    """Worker address -> its declared cores (None where it declares none)."""
    try:
        workers = client.scheduler_info(n_workers=-1)["workers"]
    except TypeError:                      # distributed before n_workers= (all of them)
        workers = client.scheduler_info()["workers"]
    return {a: (w.get("resources") or {}).get(RESOURCE) for a, w in workers.items()}


def _threads_from_workers(client, want: int | None, spec: SchedulerSpec, log) -> int:
    """The thread count per case on a remote scheduler, checked against its workers."""
    deadline = time.time() + (WORKER_WAIT_S if want is None else 0.0)
    cores = _worker_cores(client)
    while not cores and time.time() < deadline:
        time.sleep(POLL_S)
        cores = _worker_cores(client)
    declared = [int(c) for c in cores.values() if c]
    if cores and not declared:
        raise ClusterError(f"--scheduler {spec}: its workers declare no '{RESOURCE}' "
                           f"resource; start them with --resources {RESOURCE}=N (docs/cluster.md)")
    if want is None:
        if not declared:
            raise ClusterError(f"--scheduler {spec}: no worker after {WORKER_WAIT_S:g} s; "
                               "give --threads-per-case N")
        want = min(declared)
    elif declared and want > max(declared):
        raise ClusterError(f"--threads-per-case {want}: no worker of {spec} has more than "
                           f"{max(declared)} {RESOURCE}")
    log(f"dem  scheduler {spec}: {len(cores)} worker(s) now"
        + (f" ({', '.join(str(c) for c in declared)} core(s))" if declared else
           ", the cases wait for one"))
    return want


# ------------------------------------------------------------------ the client side
def run_on_client(client, work: list[Case], *, on_done, log=print,
                  progress_every: float = PROGRESS_EVERY,
                  max_attempts: int = MAX_ATTEMPTS, stage: str = "dem") -> None:
    """Submit one task per case of ``work`` to ``client``'s scheduler and wait for them,
    calling ``on_done(CaseResult)`` once per case (its last attempt) and logging the
    progress (lines starting with ``stage``); see the module docstring for retries and
    resume.  Ctrl-C cancels the tasks."""
    if not work:
        return
    import uuid

    distributed = _distributed()
    run_id = uuid.uuid4().hex[:8]
    topic = f"dembc-{run_id}"                      # the workers' start events of this run
    progress = Progress(work, log, stage)
    pre = progress.prefix
    attempts = {c.folder: 0 for c in work}
    futs = {}

    def submit(c: Case):
        attempts[c.folder] += 1
        remote = replace(c, folder=os.path.abspath(c.folder))     # workers have another cwd
        f = client.submit(case_task, remote, attempts[c.folder], topic, pure=False,
                          key=f"dembc-{c.name.replace('/', '-')}-{run_id}-{attempts[c.folder]}",
                          resources={RESOURCE: c.threads})
        futs[f] = c

    log(f"{pre}{len(work)} case(s) submitted to {client.scheduler.address} "
        f"({', '.join(f'{c.name}: {c.threads} thread(s)' for c in work)}); "
        "per-case logs in <case>/run.log")
    for c in work:
        submit(c)
    events = _Events(client, topic, progress, log,
                     {os.path.abspath(c.folder): c.folder for c in work})
    last = time.time()
    try:
        while futs:
            try:
                distributed.wait(list(futs), timeout=POLL_S, return_when="FIRST_COMPLETED")
            except TimeoutError:
                pass
            events.read()
            for f in [f for f in futs if f.status != "pending"]:
                c = futs.pop(f)
                res = _result(f, c)
                if res.error and attempts[c.folder] < max_attempts:
                    log(f"{pre}{c.name}: attempt {attempts[c.folder]} failed "
                        f"({res.error.splitlines()[0]}); submitted again")
                    progress.queued(c.folder)
                    submit(c)
                    continue
                if res.error:
                    res = replace(res, error=f"{res.error.splitlines()[0]} (failed "
                                  f"{attempts[c.folder]} times; log: {c.folder}/run.log, "
                                  f"traceback: {c.folder}/error.txt)")
                on_done(res)
                progress.finished(c.folder, res.error is None)
            if futs and time.time() - last >= progress_every:
                last = time.time()
                log(progress.running_line())
    except BaseException:
        _stop(client, distributed, list(futs), topic, log, pre)
        raise


def _stop(client, distributed, futs: list, topic: str, log, pre: str = "dem  ") -> None:
    """Ctrl-C: the running cases of this run checkpoint and stop (KeyboardInterrupt raised in
    their worker threads, as Ctrl-C does to ``dembc shear``), the queued ones are cancelled."""
    try:
        stopping = sum(client.run(_stop_cases, topic).values())
    except Exception:  # noqa: BLE001 - the scheduler may be gone; cancel what can be
        stopping = 0
    if stopping:
        log(f"{pre}interrupted: {stopping} running case(s) checkpoint and stop ...")
        try:
            distributed.wait(futs, timeout=STOP_GRACE_S)
        except TimeoutError:
            pass
    client.cancel(futs, force=True)
    log(f"{pre}interrupted: {len(futs)} case(s) stopped or cancelled; rerun the same command "
        "to run them (finished cases are skipped, unfinished ones resume from their "
        "checkpoint)")


class _Events:
    """The start events the workers log on the run's topic: each marks a case running;
    a second start of one task means its worker was lost and the case resumes."""

    def __init__(self, client, topic: str, progress: Progress, log, folders: dict):
        self.client, self.topic, self.progress, self.log = client, topic, progress, log
        self.folders = folders              #: absolute folder (the task's) -> the case's
        self.seen = float("-inf")
        self.keys: set = set()

    def read(self) -> None:
        for ts, ev in self.client.get_events(self.topic):
            if ts <= self.seen:
                continue
            self.seen = ts
            folder = self.folders.get(ev["folder"], ev["folder"])
            step = f", from the checkpoint at step {ev['from_step']}" if ev["from_step"] else ""
            if ev["key"] in self.keys:
                self.log(f"{self.progress.prefix}{self.progress.name(folder)}: its worker was "
                         f"lost; started again on {ev['worker']}{step}")
            self.keys.add(ev["key"])
            self.progress.started(folder, f" on {ev['worker']} (host {ev['host']}, pid "
                                          f"{ev['pid']}, attempt {ev['attempt']}){step}")


def _result(f, c: Case) -> CaseResult:
    """The CaseResult of a future that is no longer pending (a task error becomes text)."""
    if f.status == "finished":
        d = f.result()
        return CaseResult(c.folder, d["stats"], d["error"], d["elapsed_s"])
    exc = f.exception() if f.status == "error" else None
    text = str(exc).strip().splitlines()[0] if exc is not None and str(exc).strip() else ""
    msg = f"{type(exc).__name__}: {text}" if exc is not None else f"task {f.status}"
    return CaseResult(c.folder, None, msg, 0.0)


# ------------------------------------------------------------------ the worker side
_RUNNING: dict = {}               # on a worker: thread id -> topic of the case it runs
_RUNNING_LOCK = threading.Lock()


def _stop_cases(topic: str) -> int:
    """On a worker (``client.run``): raise KeyboardInterrupt in the threads running a case
    of run ``topic``; ``run_shear`` then checkpoints and stops.  Returns their number."""
    import ctypes

    n = 0
    with _RUNNING_LOCK:
        for tid, t in list(_RUNNING.items()):
            if t == topic:
                del _RUNNING[tid]
                ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(tid),
                                                           ctypes.py_object(KeyboardInterrupt))
                n += 1
    return n


def _run_stoppable(case: Case, topic: str) -> tuple:
    """The case's task (:func:`bridge.cases.run_case` unless ``case.task``), which
    :func:`_stop_cases` may interrupt."""
    tid = threading.get_ident()
    with _RUNNING_LOCK:
        _RUNNING[tid] = topic
    try:
        try:
            return (case.task or run_case)(case.model, case.rn, case.folder, case.preset,
                                           case.overrides, case.threads)
        finally:
            with _RUNNING_LOCK:
                _RUNNING.pop(tid, None)
    except KeyboardInterrupt:
        return case.folder, None, "KeyboardInterrupt: stopped by the client (checkpointed)"


def case_task(case: Case, attempt: int, topic: str) -> dict:
    """On a dask worker: run ``case`` into its folder (resuming it) with ``case.threads``
    numba threads, never more than the worker's cores.  Returns the small summary
    ``{"stats": stats.json less the resolved configuration, "error", "elapsed_s"}``."""
    import socket

    from distributed import get_worker

    w = get_worker()
    t0 = time.time()
    declared = (getattr(w.state, "total_resources", None) or {}).get(RESOURCE)
    have = min(int(declared), _cpus()) if declared else _cpus()
    if case.threads > have:
        return {"stats": None, "elapsed_s": 0.0,
                "error": f"ValueError: the case needs {case.threads} threads, worker "
                         f"{w.address} has {have} core(s)"}
    numba_pool_at_least(have)          # once per worker process: numba fixes it at import
    os.makedirs(case.folder, exist_ok=True)
    # a second attempt at the case waits until the first one's process has stopped
    with file_lock(os.path.join(case.folder, "run.log")) as logf:
        ev = {"folder": case.folder, "key": w.get_current_task(), "worker": w.address,
              "host": socket.gethostname(), "pid": os.getpid(), "attempt": attempt,
              "from_step": _checkpoint_step(case.folder)}
        print(f"dask: attempt {attempt} of task {ev['key']} on worker {w.address} (host "
              f"{ev['host']}, pid {ev['pid']}), {case.threads} thread(s)"
              + (f", from the checkpoint at step {ev['from_step']}" if ev["from_step"] else ""),
              file=logf, flush=True)
        w.log_event(topic, ev)
        _, stats, err = _run_stoppable(case, topic)
    return {"stats": _small(stats), "error": err, "elapsed_s": time.time() - t0}


def _checkpoint_step(folder: str) -> int | None:
    import json

    try:
        with open(os.path.join(folder, "checkpoint.json")) as fh:
            return int(json.load(fh)["step"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _small(stats: dict | None) -> dict | None:
    """stats.json less ``config.resolved`` (the summary that travels back)."""
    if stats is None:
        return None
    return {**stats, "config": {k: v for k, v in stats.get("config", {}).items()
                                if k != "resolved"}}
