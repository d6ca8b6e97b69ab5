"""DEM cases on dask.distributed (issue 20): a real LocalCluster of 2 workers, tiny preset.

* the cases give the local pool's numbers bit for bit (history.csv, stats.json results,
  the same thread count per case);
* a worker process killed (SIGKILL) in the middle of a case: every case still finishes and
  the killed one resumed from its checkpoint (two attempts in its run.log, the second from
  a step > 0, the same steps and history as the uninterrupted run);
* a rerun after completion submits nothing (it does not even reach the scheduler);
* a case failing twice is reported with its log and the others go on; the local pool says
  "running" only for cases that started; bad options and a missing ``distributed`` give
  one line; the Slurm recipe's job script is generated and is the one docs/cluster.md shows.

The cases checkpoint every 0.2 s (``checkpoint_s``; the tiny preset never does) so that a
checkpoint exists when the worker is killed; the reference pool run uses the same setting.
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from bridge.cases import Case, run_cases
from bridge.cli import main

distributed = pytest.importorskip("distributed")

# the DEM kernels compiled once for the whole run (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("dem_kernels_compiled")

ROOT = Path(__file__).resolve().parents[1]
CASES = ("spheres_rn1", "spheres_rn0.5")
SWEEP = ["sweep", "--rn", "1,0.5", "--preset", "tiny", "--threads-per-case", "1",
         "--set", "checkpoint_s=0.2"]
#: seconds the kill test waits for a checkpoint of a running case (a tiny case is ~10 s)
WAIT_S = 120.0


@pytest.fixture(scope="module")
def cluster(dem_kernels_compiled):
    """A LocalCluster of 2 worker processes (one case at a time, 1 core each), as local:2."""
    from bridge.cluster import start_local_cluster

    c = start_local_cluster(2, 1)
    client = distributed.Client(c)
    yield c, client
    client.close()
    c.close()


@pytest.fixture(scope="module")
def reference(tmp_path_factory, dem_kernels_compiled):
    """The local pool's sweep of the two cases (--jobs 2, one thread per case)."""
    out = tmp_path_factory.mktemp("pool") / "runs"
    assert main([*SWEEP, "-o", str(out), "--jobs", "2"]) == 0
    return out


def same_results(a: Path, b: Path) -> None:
    for name in CASES:
        assert (a / name / "history.csv").read_bytes() == (b / name / "history.csv").read_bytes()
        sa, sb = (json.loads((d / name / "stats.json").read_text()) for d in (a, b))
        assert sa["results"] == sb["results"]
        assert sa["run"]["threads"] == sb["run"]["threads"] == 1
        assert sa["run"]["steps"] == sb["run"]["steps"]


def test_dask_sweep_equals_the_local_pool_and_a_rerun_submits_nothing(cluster, reference,
                                                                      tmp_path, capsys):
    out = tmp_path / "runs"
    capsys.readouterr()
    assert main([*SWEEP, "-o", str(out), "--scheduler", cluster[0].scheduler_address]) == 0
    printed = capsys.readouterr().out
    same_results(reference, out)
    for name in CASES:
        assert re.search(rf"dem  {re.escape(name)}: running on tcp://", printed)
        assert "dask: attempt 1 of task" in (out / name / "run.log").read_text()
    assert "dem  2 done, 0 running, 0 queued, 0 failed (of 2)" in printed
    assert "sweep: 0 skipped, 2 finished, 0 failed" in printed
    # the rerun: both cases finished, so nothing is submitted and no scheduler is contacted
    # (nothing listens on port 9)
    assert main([*SWEEP, "-o", str(out), "--scheduler", "tcp://127.0.0.1:9"]) == 0
    printed = capsys.readouterr().out
    assert "sweep: 2 skipped, 0 finished, 0 failed" in printed and "submitted" not in printed


def test_the_pipeline_sends_its_unfinished_dem_cases_to_the_scheduler(cluster, reference,
                                                                      tmp_path):
    import shutil

    from bridge.pipeline import make_settings, run_dem

    out = tmp_path / "out"
    shutil.copytree(reference / "spheres_rn1", out / "dem" / "spheres_rn1")     # finished
    s = make_settings(out, preset="tiny", rns=(1.0, 0.5), models=("spheres",),
                      overrides={"threads": 1, "checkpoint_s": 0.2},
                      scheduler=cluster[0].scheduler_address)
    log = []
    st = run_dem(s, log=log.append)
    assert st.skipped == ["spheres_rn1"] and st.ran == ["spheres_rn0.5"] and not st.failed
    assert any(ln.startswith("dem  1 case(s) submitted to tcp://") for ln in log)
    same_results(reference, out / "dem")


def test_the_pipeline_sends_its_fe_cases_to_the_scheduler(cluster, tmp_path):
    """The FE stage's cases as dask tasks give the in-process results (result.json equal but
    for the wall time), each written into its own folder."""
    from test_report import write_dem_case

    from bridge.pipeline import fit_model, make_settings, run_fe

    results = {}
    for scheduler in (None, cluster[0].scheduler_address):
        out = tmp_path / ("dask" if scheduler else "local")
        for rn in (1.0, 0.5, 0.25):
            write_dem_case(out / "dem", "spheres", rn, preset_box=(4e-3, 3e-3, 4e-3),
                           u_max=6e-4, residual=(4e-4, 6e-4))
        s = make_settings(out, preset="tiny", rns=(1.0, 0.5, 0.25), models=("spheres",),
                          overrides={"threads": 1}, scheduler=scheduler, fe_material="S0")
        fit_model(s, "spheres", log=lambda *a: None)
        st = run_fe(s, log=lambda *a: None)
        assert len(st.ran) == 3 and not st.failed
        results[bool(scheduler)] = {
            p.parent.name: {k: v for k, v in json.loads(p.read_text()).items()
                            if k not in ("solver", "versions", "laws")}   # wall time, host, paths
            for p in sorted((out / "fe").glob("*/result.json"))}
    assert results[True] == results[False] and len(results[True]) == 3


def _worker_pid_of(folder: Path, pids: set) -> int | None:
    """The pid of the worker running ``folder``'s case once it has a checkpoint."""
    if not (folder / "checkpoint.json").exists():
        return None
    found = re.findall(r"dask: attempt \d+ .* pid (\d+)\)", (folder / "run.log").read_text())
    pid = int(found[-1]) if found else None
    return pid if pid in pids else None


def test_a_killed_worker_resumes_its_case_from_the_checkpoint(cluster, reference, tmp_path,
                                                               capsys):
    c, client = cluster
    pids = set(client.run(os.getpid).values())
    out = tmp_path / "runs"
    rc = {}
    t = threading.Thread(target=lambda: rc.setdefault(
        "rc", main([*SWEEP, "-o", str(out), "--scheduler", c.scheduler_address])))
    t.start()
    killed, deadline = None, time.time() + WAIT_S
    while killed is None and t.is_alive() and time.time() < deadline:
        for name in CASES:
            pid = _worker_pid_of(out / name, pids)
            if pid is not None:
                os.kill(pid, signal.SIGKILL)              # a dask worker of this test only
                killed = name
                break
        time.sleep(0.02)
    t.join(WAIT_S)
    assert killed is not None, "no case reached a checkpoint while its worker ran"
    assert not t.is_alive() and rc["rc"] == 0
    printed = capsys.readouterr().out
    assert f"dem  {killed}: its worker was lost; started again" in printed
    same_results(reference, out)                        # every case, bit for bit
    log = (out / killed / "run.log").read_text()
    attempts = re.findall(r"dask: attempt 1 of task (\S+) on worker .*", log)
    assert len(attempts) == 2 and attempts[0] == attempts[1]       # the task, run twice
    step = int(re.search(r"from the checkpoint at step (\d+)", log).group(1))
    stats = json.loads((out / killed / "stats.json").read_text())
    assert 0 < step < stats["run"]["steps"]
    assert f"(step {step})" in log and "resuming" in log            # run_shear resumed
    assert "preparing the specimen" in log and log.count("preparing the specimen") == 1


def test_a_case_failing_twice_is_reported_with_its_log_and_the_others_go_on(cluster, reference,
                                                                            tmp_path):
    import shutil

    from bridge.cluster import run_on_client

    good = tmp_path / "spheres_rn1"
    shutil.copytree(reference / "spheres_rn1", good)          # finished: returns its stats
    bad = tmp_path / "spheres_rn0.5"
    work = [Case("spheres", 0.5, str(bad), "no-such-preset", {}, 1),
            Case("spheres", 1.0, str(good), "tiny", {"checkpoint_s": 0.2}, 1)]
    results, log = [], []
    run_on_client(cluster[1], work, on_done=results.append, log=log.append)
    by = {Path(r.folder).name: r for r in results}
    assert len(results) == 2 and by["spheres_rn1"].error is None
    assert by["spheres_rn1"].stats["results"] == json.loads(
        (reference / "spheres_rn1" / "stats.json").read_text())["results"]
    err = by["spheres_rn0.5"].error
    assert "unknown preset 'no-such-preset'" in err
    assert f"failed 2 times; log: {bad}/run.log" in err
    assert any("spheres_rn0.5: attempt 1 failed" in ln and "submitted again" in ln for ln in log)
    assert log[-1] == "dem  1 done, 0 running, 0 queued, 1 failed (of 2)"
    assert (bad / "run.log").read_text().count("dask: attempt") == 2


def test_the_local_pool_says_running_only_when_a_case_starts(tmp_path):
    work = [Case("spheres", rn, str(tmp_path / f"spheres_rn{rn:g}"), "no-such-preset", {}, 1)
            for rn in (1.0, 0.5)]
    log, done = [], []
    run_cases(work, 1, on_done=done.append, log=log.append)
    running = [ln for ln in log if ln.endswith(": running")]
    assert sorted(running) == ["dem  spheres_rn0.5: running", "dem  spheres_rn1: running"]
    counts = [tuple(map(int, re.match(r"dem  (\d+) done, (\d+) running, (\d+) queued, "
                                      r"(\d+) failed \(of 2\)$", ln).groups()))
              for ln in log if "queued" in ln]
    assert len(counts) == 2 and all(r <= 1 for _, r, _, _ in counts)     # --jobs 1
    assert counts[-1] == (0, 0, 0, 2)
    assert len(done) == 2 and all("unknown preset" in r.error for r in done)


def test_progress_counts_and_lines():
    from bridge.cases import Progress

    work = [Case("spheres", rn, f"runs/spheres_rn{rn:g}", "tiny", {}, 1, 6e-4)
            for rn in (1.0, 0.5, 0.25)]
    log = []
    p = Progress(work, log.append)
    assert p.summary() == "dem  0 done, 0 running, 3 queued, 0 failed (of 3)"
    p.started("runs/spheres_rn1", " on w1")
    p.started("runs/spheres_rn1", " on w1")                      # said once
    assert log == ["dem  spheres_rn1: running on w1"]
    assert p.running_line() == ("dem  spheres_rn1 u_x = -/0.60 mm; 0 done, 1 running, "
                                "2 queued, 0 failed (of 3)")
    p.queued("runs/spheres_rn1")                                 # resubmitted
    p.started("runs/spheres_rn0.5")
    p.finished("runs/spheres_rn0.5", ok=True)
    assert log[-1] == "dem  1 done, 0 running, 2 queued, 0 failed (of 3)"


def test_threads_per_case_come_from_the_workers_and_never_exceed_them(cluster, tmp_path,
                                                                      capsys):
    from bridge.cluster import _threads_from_workers, parse_scheduler

    spec = parse_scheduler(cluster[0].scheduler_address)
    assert _threads_from_workers(cluster[1], None, spec, lambda *a: None) == 1
    argv = ["sweep", "--rn", "1", "--preset", "tiny", "-o", str(tmp_path / "r")]
    assert main([*argv, "--scheduler", str(spec), "--threads-per-case", "2"]) == 2
    assert "no worker of tcp://" in capsys.readouterr().err
    assert main([*argv, "--scheduler", "local:2", "--threads-per-case", "4"]) == 2
    assert "each local worker has" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("extra, words", [
    (["--scheduler", "local:0"], "local:N needs a number of workers"),
    (["--scheduler", "nowhere"], "expected local:N, tcp://HOST:PORT"),
    (["--scheduler", "local:2", "--jobs", "2"], "--jobs is for the local pool"),
    (["--threads-per-case", "2", "--set", "threads=1"], "conflicts with threads = 1"),
    (["--scheduler", "tcp://127.0.0.1:9"], "cannot connect")])
@pytest.mark.parametrize("command", ["sweep", "pipeline"])
def test_bad_scheduler_options_one_line_exit_2(tmp_path, capsys, command, extra, words,
                                               monkeypatch):
    import bridge.cluster

    monkeypatch.setattr(bridge.cluster, "CONNECT_TIMEOUT_S", 2.0)
    out = tmp_path / "o"
    argv = [command, "--rn", "1", "--preset", "tiny", "-o", str(out), *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    if command == "sweep":
        assert not out.exists()


def test_without_distributed_one_line_and_the_default_path_does_not_import_it(
        tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)       # import distributed fails
    out = tmp_path / "o"
    assert main(["sweep", "--rn", "1", "--preset", "tiny", "-o", str(out),
                 "--scheduler", "local:2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'dembc[cluster]'" in err[0]
    code = ("import sys, bridge, bridge.cluster, bridge.pipeline, bridge.commands.sweep, "
            "bridge.commands.pipeline; assert 'distributed' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=tmp_path)


def _load_example():
    from script_loader import load_script

    return load_script("examples", "cluster_slurm")


def test_the_slurm_recipe_generates_the_job_script_the_docs_show(tmp_path, monkeypatch):
    pytest.importorskip("dask_jobqueue")
    ex = _load_example()
    assert ex.__doc__ and "docs/cluster.md" in ex.__doc__ and callable(ex.main)
    monkeypatch.chdir(tmp_path)
    # the call docs/cluster.md shows
    c = ex.slurm_cluster(queue="normal", account="myproject", log_directory="slurm-logs",
                         prologue=("source /shared/dembc/.venv/bin/activate",),
                         python="python", dashboard=":0")
    try:
        script = c.job_script()
    finally:
        c.close()
    doc = (ROOT / "docs" / "cluster.md").read_text()
    sbatch = [ln for ln in script.splitlines() if ln.startswith("#SBATCH")]
    assert "#SBATCH --cpus-per-task=8" in sbatch and "#SBATCH --mem=8G" in sbatch
    assert all(ln in doc for ln in sbatch), "docs/cluster.md shows another job script"
    worker = next(ln for ln in script.splitlines() if "dask_worker" in ln)
    for opt in ("--nthreads 8", "--resources cores=8", "--nanny"):
        assert opt in worker and opt in doc
    # two cases per job: the job asks for both, each worker declares one case's cores
    c2 = ex.slurm_cluster(cores_per_case=4, memory_per_case="2GB", cases_per_job=2,
                          log_directory=str(tmp_path / "logs"), dashboard=":0")
    try:
        s2 = c2.job_script()
    finally:
        c2.close()
    assert "#SBATCH --cpus-per-task=8" in s2 and "--resources cores=4" in s2
    assert "--nworkers 2" in s2 and "--nthreads 4" in s2
