"""The DEM cases of a study on a Slurm cluster: dask-jobqueue starts the workers as batch jobs.

The paper's full study is 2 particle models x 7 R_n at 80 000 grains per case: days on a
workstation, hours on a cluster, because the cases are independent.  dembc does not
schedule anything itself: ``--scheduler`` hands one task per DEM case to a dask.distributed
scheduler, and dask-jobqueue's ``SLURMCluster`` is such a scheduler whose workers are Slurm
jobs.  This example is the recipe of docs/cluster.md in code (the tests import it and
generate its job script):

* each worker is one process of ``cores_per_case`` cores and ``memory_per_case`` memory,
  and declares those cores as the dask resource ``cores`` (``--resources cores=N``), so
  that it runs one case at a time with that many numba threads; ``cases_per_job`` workers
  share one Slurm job;
* the run folder (``out``) is on a file system that the login node and every compute node
  see at the same path: each task writes only its case folder there, and the pipeline's
  fit, FE and report stages read it afterwards on the login node;
* a job that ends (walltime, pre-emption, a node lost) takes its worker with it: the
  scheduler gives the case to another worker, which resumes it from its last checkpoint;
  rerunning the same command after the client stopped runs only the unfinished cases.

Run it on the login node (in the project's virtual environment, installed with
``pip install -e '.[cluster]'`` on the shared file system)::

    python examples/cluster_slurm.py --out /shared/$USER/paper --jobs 7 --queue normal

``--small`` runs the tiny preset on a LocalCluster of two workers instead (no Slurm; a
smoke test of the same code path in about a minute).
"""
from __future__ import annotations

import argparse
import os
import sys

#: numba threads (and cores) of one paper-size case: a starting value, not a measurement --
#: scaling past 2 threads was not measured (the development machine has 2 cores; 2 threads
#: gave 1.96x one thread at 100 000 spheres, benchmarks/RESULTS.md); time a case on your nodes
CORES_PER_CASE = 8
#: memory of one worker (one case): a generous starting value, not measured at 80 000
#: grains; check a finished case's peak (``sacct -o MaxRSS``) and lower it.  The nanny
#: restarts a worker past 95 % of it, and the case then resumes from its checkpoint
MEMORY_PER_CASE = "8GB"
#: Slurm walltime of a worker job; a case still running then resumes on another worker
WALLTIME = "24:00:00"


def slurm_cluster(cores_per_case: int = CORES_PER_CASE, memory_per_case: str = MEMORY_PER_CASE,
                  cases_per_job: int = 1, queue: str | None = None,
                  account: str | None = None, walltime: str = WALLTIME,
                  log_directory: str | None = None, interface: str | None = None,
                  prologue: tuple = (), python: str = sys.executable,
                  dashboard: str = ":8787"):
    """A dask-jobqueue ``SLURMCluster`` whose workers each run one case at a time.

    A job has ``cases_per_job`` worker processes of ``cores_per_case`` cores each
    (``--cpus-per-task`` is their sum) and ``memory_per_case`` each; every worker declares
    its cores as the resource ``cores`` (bridge.cluster.RESOURCE).  ``interface``: the
    network interface the workers reach the scheduler on (e.g. ``ib0``); ``prologue``: shell
    lines run before the worker starts (``source .../activate``, ``module load ...``);
    ``dashboard``: the scheduler's dashboard address (with bokeh installed).  No job is
    submitted until ``scale``/``adapt`` is called."""
    from dask_jobqueue import SLURMCluster
    from dask.utils import format_bytes, parse_bytes

    from bridge.cluster import RESOURCE

    per_case = parse_bytes(memory_per_case)
    return SLURMCluster(
        cores=cores_per_case * cases_per_job, processes=cases_per_job,
        memory=format_bytes(per_case * cases_per_job), walltime=walltime, queue=queue,
        account=account, job_name="dembc", interface=interface, python=python,
        worker_extra_args=["--resources", f"{RESOURCE}={cores_per_case}"],
        job_script_prologue=list(prologue), log_directory=log_directory,
        scheduler_options={"dashboard_address": dashboard})


def main(out: str = "paper", jobs: int = 7, preset: str = "paper", queue: str | None = None,
         account: str | None = None, cores_per_case: int = CORES_PER_CASE,
         small: bool = False) -> dict:
    """Run the pipeline of ``preset`` into ``out`` with its DEM cases on Slurm workers
    (``jobs`` batch jobs; ``small``: the tiny preset on a LocalCluster of 2 workers, here).
    Returns the pipeline's counts and where the report is."""
    from bridge import make_settings, run_pipeline
    from bridge.cluster import local_cores, start_local_cluster

    if small:
        preset, cores_per_case = "tiny", local_cores(2)
        cluster = start_local_cluster(2, cores_per_case)
    else:
        cluster = slurm_cluster(cores_per_case, queue=queue, account=account,
                                log_directory=os.path.join(out, "slurm-logs"))
        # keep `jobs` jobs: one that ends (walltime, pre-emption) is replaced
        cluster.adapt(minimum_jobs=jobs, maximum_jobs=jobs)
    try:
        s = make_settings(out, preset=preset, overrides={"threads": cores_per_case},
                          scheduler=cluster.scheduler_address)
        summary = run_pipeline(s, log=lambda *a: print(*a, flush=True))
    finally:
        cluster.close()
    return {"failed": summary.failed, "dem": summary.stages[0].line(),
            "report": os.path.join(out, "report.md")}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="paper", help="the run folder (on a shared file system)")
    ap.add_argument("--jobs", type=int, default=7, help="Slurm jobs (workers) to start")
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--queue", default=None)
    ap.add_argument("--account", default=None)
    ap.add_argument("--cores-per-case", type=int, default=CORES_PER_CASE)
    ap.add_argument("--small", action="store_true", help="tiny preset on a local cluster")
    a = ap.parse_args()
    r = main(a.out, a.jobs, a.preset, a.queue, a.account, a.cores_per_case, a.small)
    print(r)
    sys.exit(1 if r["failed"] else 0)
