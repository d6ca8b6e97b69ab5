"""Shared test set-up.

The default run is split over ``-n auto`` pytest-xdist workers, whole files per worker
(``--dist loadfile``, pyproject.toml): a file's module fixtures run once, and a file's tests
run in their order.  :func:`pytest_xdist_auto_num_workers` picks how many, and
:func:`pytest_collection_modifyitems` hands the files out in ``FILE_ORDER``
(``--no-loadscope-reorder``: xdist would otherwise hand them out by their number of tests,
the 213 s file last).

``dem_kernels_compiled`` (used by every file that runs DEM steps, through ``pytestmark``)
compiles the DEM kernels once for the whole run.  On a cold numba cache (a clean checkout, as
CI runs it) each worker, and each case process a test starts, would otherwise compile the
same kernels at the same time: about 5 CPU minutes each on the 2-core machine of 2026-12-24.
The first worker to need them compiles them under a file lock shared by all workers; the
others wait at the lock (while the other files, FE and bridge, go on) and then load them from
the cache in seconds.

Reports are written without their figures, as they are where matplotlib is not installed (a
supported install: matplotlib is the ``plot`` extra), except in tests marked ``figures``
(the report and pipeline tests that check a figure): under cProfile, drawing took
321 of the 505 s of the pipeline and report files (2026-12-24), and the figures are tested
where marked.
"""
from __future__ import annotations

import os

import pytest

#: most workers: each DEM case in a test may use 2 threads, and more processes than cores
#: only make the OpenMP barriers of the multi-threaded kernels wait
MAX_WORKERS = 4


#: files in the order they are handed to the workers: the longest first, so that no long file
#: starts last, and the FE and bridge files (no DEM) early, while the first DEM file compiles
#: the kernels.  Measured on the 2-core machine of 2026-12-24 (seconds per file, warm cache):
#: wall_laws_from_dem 213 (four DEM cases, two processes); report 61, bridge_calibrate 42,
#: fit_quality 38, cosserat_* 45 in all, friction_law 10; pipeline 102, pipeline_triax 93,
#: cluster 52, examples 51, shear_box 38, dem_core 31, replicates 24.  Files not named run after.
FILE_ORDER = (
    "test_wall_laws_from_dem.py",
    "test_report.py", "test_bridge_calibrate.py", "test_fit_quality.py",
    "test_cosserat_friction.py", "test_cosserat_layer_plastic.py", "test_friction_law.py",
    "test_cosserat_cli.py", "test_fe_sand_interface.py", "test_fe_vs_dem.py",
    "test_pipeline.py", "test_pipeline_triax.py", "test_cluster.py", "test_examples.py",
    "test_shear_box.py", "test_dem_core.py", "test_replicates.py", "test_dem_clumps.py",
    "test_triaxial.py", "test_yade_compare.py",
)


def pytest_collection_modifyitems(session, config, items):
    """Files in ``FILE_ORDER`` (a stable sort: each file's tests keep their order)."""
    rank = {name: i for i, name in enumerate(FILE_ORDER)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


def pytest_xdist_auto_num_workers(config):
    """``-n auto``: one worker per core, at most MAX_WORKERS."""
    return max(1, min(os.cpu_count() or 1, MAX_WORKERS))


@pytest.fixture(autouse=True)
def _report_figures_only_where_marked(request, monkeypatch):
    if request.node.get_closest_marker("figures") is None:
        from bridge.report import document

        monkeypatch.setattr(document, "_have_matplotlib", lambda: False)


@pytest.fixture(scope="session")
def dem_kernels_compiled(tmp_path_factory):
    """A very short tiny-preset shear case (preparation and 0.1 mm of shear) run in this
    process, under a lock shared by the xdist workers: it runs the step loop's kernels and the
    list builds, so numba's cache holds them afterwards (kernels are typed by array dtypes
    and layouts only: a later clumps case of the same run compiled nothing more, measured
    with numba's compile events)."""
    from dembc_common.locks import file_lock
    from dem.scenarios.shear_box import make_config, run_shear

    # the parent of this worker's base temp folder is shared by all workers of the run
    shared = tmp_path_factory.getbasetemp().parent
    cfg = make_config("tiny", 1.0, "spheres",
                      {"threads": 1, "u_max": 1e-4, "residual": (5e-5, 1e-4)})
    with file_lock(shared / "dem_kernels.lock"):
        run_shear(cfg, str(tmp_path_factory.mktemp("compile")), progress=False,
                  log=lambda *a: None)

