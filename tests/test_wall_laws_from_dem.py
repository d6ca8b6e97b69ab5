"""Eqs 7-9 from DEM runs in the default test run (issue 17, item 5): a small reduced sweep
(the ``ci`` preset: the paper's box at 16 x 6 x 10 d50, spheres with contact moments,
sheared 4 d50 at I = 1e-3) at R_n = 0.01, 0.25, 0.5 and 1, fitted by ``bridge.laws`` as
``dembc fit`` does, against the paper's laws:

* B = 1 - b R_n (eq 8) with b between the paper's two readings of its own data: eq 8's
  b = 1 and 1.26, the least-squares slope through (R_n, 1 - B) of Fig. 15 (B = 0.99, 0.95,
  0.70, 0.35 at R_n = 0.01, 0.1, 0.25, 0.5), widened by the seed-to-seed spread measured
  on this preset (below);
* A = a R_n (eq 7) increasing, with a in the issue's band for spheres [0.3, 0.65]
  (least squares on Table 3's spheres: 0.45), widened likewise;
* C decreasing with R_n below 0.75 (eq 9, C = 1/R_n);
* the fully rough regime at R_n = 1: B < 0.15 (Fig. 15: 0.07).

Seed-to-seed spread (``ci`` preset, spheres, seeds 1-3, one thread, measured 2026-12-18 with
``dembc shear --preset ci --rn R --set seed=S``; benchmarks/RESULTS.md): b = 1.078, 0.843,
0.993 (sd 0.119); a = 0.327, 0.216, 0.337 (sd 0.067); B(R_n = 1) = 0.046, 0.115, 0.077
(sd 0.035).  SPREAD is 2 sd; the test runs seed 1.  Run time: four cases of one to three
minutes each on one thread, two at a time.
"""
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

# the DEM kernels compiled once for the whole run (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("dem_kernels_compiled")

RNS = (0.01, 0.25, 0.5, 1.0)
SEED = 1
#: b of eq 8: [1, 1.26] from the paper (module docstring)
B_SLOPE_PAPER = (1.0, 1.26)
#: a of eq 7 for spheres: the issue's band around Table 3's least squares 0.45
A_SLOPE_BAND = (0.3, 0.65)
#: 2 sd over seeds 1-3 of b and a on the ci preset (module docstring)
SPREAD = {"b": 0.24, "a": 0.13}


def _run(args):
    rn, folder = args
    from dem.scenarios.shear_box import make_config, run_shear

    cfg = make_config("ci", rn, "spheres", {"threads": 1, "seed": SEED})
    return run_shear(cfg, folder, progress=False, log=lambda *a: None)


def laws_of(folders):
    """(b, a, B at R_n = 1, C by R_n) from finished run folders, fitted as ``dembc fit`` does."""
    from bridge.laws.fit import fit_law, points_from_stats
    from bridge.stats import InterfaceStats

    runs = [InterfaceStats.read(os.path.join(f, "stats.json")) for f in folders]
    pts = points_from_stats(runs)
    b = fit_law(pts["B"], "linear").params["b"]
    a = fit_law(pts["A"], "linear").params["a"]
    by = {s.Rn: s for s in runs}
    return b, a, by[1.0].results.B, {rn: by[rn].results.C for rn in sorted(by)}


@pytest.fixture(scope="module")
def ci_sweep(tmp_path_factory, dem_kernels_compiled):
    root = tmp_path_factory.mktemp("ci_sweep")
    folders = [str(root / f"spheres_rn{rn:g}") for rn in RNS]
    # spawn: the test process has GNU OpenMP loaded (numba), which forked workers cannot use
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as ex:
        list(ex.map(_run, zip(RNS, folders)))
    return laws_of(folders)


def test_eq8_slip_law_B_is_one_minus_b_Rn(ci_sweep):
    b, _, _, _ = ci_sweep
    lo, hi = B_SLOPE_PAPER
    assert lo - SPREAD["b"] <= b <= hi + SPREAD["b"], b


def test_eq7_rotation_law_A_increases_with_slope_near_one_half(ci_sweep):
    _, a, _, _ = ci_sweep
    lo, hi = A_SLOPE_BAND
    assert lo - SPREAD["a"] <= a <= hi + SPREAD["a"], a


def test_fully_rough_regime_at_Rn_1(ci_sweep):
    _, _, B1, _ = ci_sweep
    assert B1 < 0.15, B1


@pytest.mark.xfail(strict=True, reason="finding of 2026-12-18 (docs/measurements.md, 'Which "
                   "reading of C?'): no reading of the paper's m' gives C decreasing with R_n; "
                   "the force readings grow with the flank angle as the closed form says")
def test_eq9_moment_law_C_decreases_with_Rn(ci_sweep):
    _, _, _, C = ci_sweep
    below = [C[rn] for rn in sorted(C) if rn < 0.75]
    assert all(c is not None for c in below) and all(np.diff(below) < 0), C
