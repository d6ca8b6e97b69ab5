"""Replicates (issue 17, item 4): ``--seeds``, aggregation per (model, R_n), weighted fits,
error bars in the report.  No DEM runs: synthetic stats.json files (test_bridge_stats,
test_report helpers); the pipeline test runs its real tiny FE layers (about a second each).
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from bridge.cases import (case_folder, case_name, cases, parse_dem_case, parse_dem_name,
                          parse_fe_name, seeded_cases)
from bridge.cli import main
from bridge.laws import Laws, fit_laws
from bridge.replicates import ReplicatesError, aggregate, summarize
from test_bridge_stats import make_dict, make_stats
from test_report import write_dem_case

# the DEM kernels compiled once for the whole run (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("dem_kernels_compiled")

TINY = dict(preset_box=(4e-3, 3e-3, 4e-3), u_max=6e-4, residual=(4e-4, 6e-4))


# ---------------------------------------------------------------------------- statistics
def test_mean_sd_and_standard_error_against_hand_computed_numbers():
    # 30, 32, 34: mean 32, sd = sqrt((4 + 0 + 4) / (3 - 1)) = 2, s.e. = 2/sqrt(3)
    s = summarize([30.0, 32.0, 34.0])
    assert (s.mean, s.sd, s.n, s.missing) == (32.0, 2.0, 3, 0)
    assert s.se == pytest.approx(2 / math.sqrt(3), rel=1e-15)
    # None skipped and counted: 1, 3 -> mean 2, sd = sqrt((1 + 1) / 1) = sqrt 2, s.e. = 1
    s = summarize([1.0, None, 3.0])
    assert (s.mean, s.n, s.missing) == (2.0, 2, 1)
    assert s.sd == pytest.approx(math.sqrt(2), rel=1e-15) and s.se == pytest.approx(1.0)
    # one value: no scatter known, so s.e. is None (not 0); none: no mean
    assert summarize([5.0]).se is None and summarize([5.0]).sd is None
    assert summarize([5.0]).mean == 5.0
    assert summarize([None, float("nan")]) == summarize([]).__class__(None, None, None, 0, 2)
    # equal values: sd = 0 exactly (a replicate s.e. of 0 cannot weight a fit, see below)
    assert summarize([0.25, 0.25]).se == 0.0


def _runs_at(rn, seeds, **per_seed):
    """Stats of one R_n, one per seed; ``per_seed[key]`` lists the results per seed."""
    out = []
    for i, sd in enumerate(seeds):
        vals = {k: v[i] for k, v in per_seed.items()}
        A, B, C = vals.pop("A", 0.2), vals.pop("B", 0.6), vals.pop("C", 2.0)
        out.append(make_stats(rn, A, B, C, seed=sd, model="spheres", **vals))
    return out


def test_aggregate_groups_by_model_and_rn_and_summarizes_every_numeric_result():
    runs = (_runs_at(0.5, (1, 2, 3), A=[0.20, 0.22, 0.27], phi_res_deg=[29.0, 30.0, 34.0],
                     C_static=[1.0, 2.0, 4.0], t_s_attached=[True, False, True])
            + _runs_at(0.1, (1, 2), A=[0.05, 0.07]))
    runs.append(make_stats(1.0, None, 0.0, 0.7, seed=1, model="spheres"))     # fully rough
    agg = aggregate(runs)
    assert [(g.model, g.Rn, g.seeds) for g in agg.groups] == [
        ("spheres", 1.0, (1,)), ("spheres", 0.5, (1, 2, 3)), ("spheres", 0.1, (1, 2))]
    g = agg.group("spheres", 0.5)
    a = g.get("A")                            # 0.20, 0.22, 0.27: mean 0.23
    assert a.mean == pytest.approx(0.23, abs=1e-15) and a.n == 3
    sd = math.sqrt(((-0.03) ** 2 + (-0.01) ** 2 + 0.04 ** 2) / 2)            # 0.036056
    assert a.sd == pytest.approx(sd, rel=1e-12) and a.se == pytest.approx(sd / math.sqrt(3))
    phi = g.get("phi_res_deg")                # 29, 30, 34: mean 31, sd sqrt(14/2) = sqrt 7
    assert phi.mean == 31.0 and phi.sd == pytest.approx(math.sqrt(7.0), rel=1e-15)
    # a key the DEM adds later (here C_static) is aggregated; booleans and <q>_err are not
    assert g.get("C_static").mean == pytest.approx(7 / 3) and "C_static" in agg.names
    assert "t_s_attached" not in agg.names and not any(n.endswith("_err") for n in agg.names)
    # the fully rough run: A null is skipped and counted, a single run has no s.e.
    r = agg.group("spheres", 1.0).get("A")
    assert (r.mean, r.n, r.missing) == (None, 0, 1)
    assert agg.group("spheres", 1.0).get("B").se is None and agg.has_replicates
    assert not aggregate(runs[-1:]).has_replicates


def test_aggregate_refuses_the_same_seed_twice_and_other_settings():
    runs = _runs_at(0.5, (1, 2), A=[0.2, 0.3])
    with pytest.raises(ReplicatesError, match=r"spheres R_n = 0.5: .* both have seed 2"):
        aggregate(runs + [make_stats(0.5, 0.25, 0.6, 2.0, seed=2, model="spheres")])
    other = make_dict(0.5, 0.25, 0.6, 2.0, seed=3, model="spheres")
    other["config"]["sigma_n"] = 2e5
    with pytest.raises(ReplicatesError, match=r"differ in sigma_n; replicates may differ in "
                                              r"the seed only"):
        aggregate(runs + [other])
    aggregate(runs + [other], check=False)             # the report: never fails


def test_aggregate_json_and_csv_are_written_atomically_and_only_when_changed(tmp_path):
    agg = aggregate(_runs_at(0.5, (1, 2), A=[0.2, 0.3]) + _runs_at(0.25, (1,), A=[0.1]))
    pj, pc = agg.write(tmp_path)
    blob = json.loads(pj.read_text())
    assert blob["schema"] == "dembc.aggregate" and blob["schema_version"] == 1
    g = blob["groups"][0]
    assert (g["Rn"], g["seeds"], g["n_runs"]) == (0.5, [1, 2], 2)
    assert g["results"]["A"]["mean"] == pytest.approx(0.25)
    assert g["results"]["A"]["se"] == pytest.approx(0.05)     # sd = 0.0707, / sqrt 2
    assert blob["groups"][1]["results"]["A"] == {"mean": 0.1, "sd": None, "se": None, "n": 1,
                                                 "missing": 0}
    rows = pc.read_text().splitlines()
    assert rows[0] == "model,Rn,quantity,mean,sd,se,n,missing,seeds"
    a25 = next(r for r in rows if r.startswith("spheres,0.25,A,"))
    assert a25 == "spheres,0.25,A,0.1,,,1,0,1"                 # no s.e. from one seed
    t = (pj.stat().st_mtime_ns, pc.stat().st_mtime_ns)
    os.utime(pj, ns=(1, 1))
    os.utime(pc, ns=(1, 1))
    agg.write(tmp_path)                                        # same content: not rewritten
    assert (pj.stat().st_mtime_ns, pc.stat().st_mtime_ns) == (1, 1) != t
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


# ---------------------------------------------------------------------------- weighted fits
RN3 = (0.1, 0.3, 0.5)


def _replicate_set(means_A, k_A, means_B=None, k_B=None, seeds=(1, 2, 3)):
    """Three seeds per R_n of RN3 with values mean + k (-1, 0, +1): the sample sd is k
    exactly and s.e. = k/sqrt 3.  C = 0.6/R_n (1 + 0.05 (-1, 0, 1)), phi_res scattered."""
    runs = []
    off = np.array([-1.0, 0.0, 1.0])
    for j, rn in enumerate(RN3):
        mB = 1 - 1.1 * rn if means_B is None else means_B[j]
        kB = 0.01 if k_B is None else k_B[j]
        for i, sd in enumerate(seeds):
            runs.append(make_stats(rn, float(means_A[j] + k_A[j] * off[i]),
                                   float(mB + kB * off[i]), float(0.6 / rn * (1 + 0.05 * off[i])),
                                   seed=sd, model="spheres",
                                   phi_res_deg=30.0 + 2 * rn + 0.5 * off[i],
                                   phi_peak_deg=38.0 + 4 * rn + 0.7 * off[i]))
    return runs


def test_weighted_fit_recovers_a_known_line_exactly():
    """Means on A = 0.4 R_n and B = 1 - 1.2 R_n, scatter different at each R_n: whatever the
    weights, the weighted least squares line through the means is the line itself."""
    x = np.array(RN3)
    laws = fit_laws(_replicate_set(0.4 * x, [0.002, 0.01, 0.03], 1 - 1.2 * x, [0.01, 0.02, 0.005]))
    assert laws.A.params["a"] == pytest.approx(0.4, rel=1e-10)
    assert laws.B.params["b"] == pytest.approx(1.2, rel=1e-10)
    assert laws.A.n_points == 3 and laws.A.sigma.startswith("replicate standard errors")
    assert "n = 3 seeds" in laws.A.sigma
    # absolute weights: se(a) = 1/sqrt(sum w x^2), w = 1/s.e.^2, s.e. = k/sqrt 3
    w = 1 / (np.array([0.002, 0.01, 0.03]) / math.sqrt(3)) ** 2
    assert laws.A.stderr["a"] == pytest.approx(1 / math.sqrt(np.sum(w * x * x)), rel=1e-6)
    assert laws.provenance["replicates"]["groups"] == [
        {"Rn": rn, "n": 3, "seeds": [1, 2, 3]} for rn in (0.5, 0.3, 0.1)]
    assert laws.provenance["replicates"]["weights"]["A"] == laws.A.sigma


def test_weights_change_the_result_to_the_closed_form_weighted_least_squares():
    """A = a R_n through the means y_i with s.e. s_i: a_w = sum(w x y)/sum(w x^2), w = 1/s²,
    against the unweighted sum(x y)/sum(x^2).  The precise point at R_n = 0.1 pulls a_w to
    0.5 while the noisy R_n = 0.5 point (y/x = 0.44) dominates the unweighted fit."""
    x = np.array(RN3)
    y = np.array([0.05, 0.15, 0.22])                 # y/x = 0.5, 0.5, 0.44
    k = np.array([0.001, 0.01, 0.05])                # s.e. = k/sqrt 3
    laws = fit_laws(_replicate_set(y, k))
    w = 1 / (k / math.sqrt(3)) ** 2
    a_w = np.sum(w * x * y) / np.sum(w * x * x)      # 0.49985
    a_u = np.sum(x * y) / np.sum(x * x)              # 0.45714
    assert laws.A.params["a"] == pytest.approx(a_w, rel=1e-9)
    assert abs(a_w - a_u) > 0.04                     # the weights matter here
    # one R_n with a single seed: no s.e. there, so the fit falls back to unweighted means
    runs = [r for r in _replicate_set(y, k) if not (r.Rn == 0.3 and r.config.seed != 2)]
    laws_u = fit_laws(runs)
    assert laws_u.A.params["a"] == pytest.approx(a_u, rel=1e-9)
    assert laws_u.A.sigma.startswith("unweighted: no replicate s.e. > 0 at R_n = 0.3 ")
    assert laws_u.C.sigma.endswith("relative (sigma ~ C), scaled by the residual scatter")


def test_fallback_is_recorded_in_laws_json(tmp_path):
    x = np.array(RN3)
    runs = [r for r in _replicate_set(0.4 * x, [0.01] * 3) if not (r.Rn == 0.1 and
                                                                  r.config.seed == 3)]
    laws = fit_laws(runs)
    laws.write(tmp_path / "laws.json")
    back = Laws.read(tmp_path / "laws.json")
    assert back.A.sigma.startswith("replicate standard errors")          # 2-3 seeds each
    assert "n = 2-3 seeds" in back.A.sigma
    raw = json.loads((tmp_path / "laws.json").read_text())
    assert raw["provenance"]["replicates"]["weights"]["B"] == back.B.sigma
    # replicates with equal values (s.e. 0) cannot be weighted: unweighted, named
    same = _replicate_set(0.4 * x, [0.0, 0.01, 0.01])
    assert fit_laws(same).A.sigma.startswith("unweighted: no replicate s.e. > 0 at R_n = 0.1 ")


def test_without_replicates_the_fit_is_unchanged():
    """One run per R_n: no aggregation, no 'replicates' in the provenance, the old weights."""
    runs = [make_stats(rn, 0.45 * rn, 1 - 1.1 * rn, 0.6 / rn, seed=i, model="spheres")
            for i, rn in enumerate((0.05, 0.2, 0.4, 0.6))]
    laws = fit_laws(runs)
    assert "replicates" not in laws.provenance and laws.A.n_points == 4
    assert laws.A.sigma == "uniform, scaled by the residual scatter"


# ---------------------------------------------------------------------------- folder names
def test_seed_folder_names_round_trip_and_old_names_still_parse(tmp_path):
    for model, rn, seed in (("spheres", 0.5, 1), ("clumps", 0.01, 12), ("spheres", 2.0, None),
                            ("clumps", 1e-5, 3)):
        name = case_name(model, rn, seed)
        assert parse_dem_case(name) == (model, rn, seed)
        assert parse_dem_name(name) == (model, rn)
    assert case_name("spheres", 0.5, 3) == "spheres_rn0.5_seed3"
    assert case_name("spheres", 0.5) == "spheres_rn0.5"                    # as before
    assert parse_dem_case("spheres_rn0.5_kinematic") is None
    assert parse_fe_name("spheres_rn0.5_seed3") is None
    assert parse_dem_case("spheres_rn0.5_seed") is None and parse_dem_case("x_rn1") is None
    assert case_folder(tmp_path, "clumps", 0.25, 2) == str(tmp_path / "clumps_rn0.25_seed2")
    # without seeds the case list is that of old; with seeds models, then seeds, then R_n
    assert seeded_cases((1.0, 0.5), ("spheres",), tmp_path) == [
        (m, rn, None, f) for m, rn, f in cases((1.0, 0.5), ("spheres",), tmp_path)]
    got = [(m, rn, sd, f.name) for m, rn, sd, f in
           seeded_cases((1.0, 0.5), ("clumps", "spheres"), tmp_path, (1, 2))]
    assert got[:4] == [("clumps", 1.0, 1, "clumps_rn1_seed1"),
                       ("clumps", 0.5, 1, "clumps_rn0.5_seed1"),
                       ("clumps", 1.0, 2, "clumps_rn1_seed2"),
                       ("clumps", 0.5, 2, "clumps_rn0.5_seed2")]
    assert len(got) == 8


# ---------------------------------------------------------------------------- the CLI
BAD_SEEDS = [("a", "'a' is not an integer"), ("0", "0 is not a positive integer"),
             ("-1", "-1 is not a positive integer"), ("1,1", "seed 1 is given twice"),
             ("", "no seeds given"), ("1,,2", "an empty item"), ("1.5", "'1.5' is not an integer")]


def _one_line(capsys, argv):
    rc = main(argv)
    return rc, capsys.readouterr().err.strip().splitlines()


@pytest.mark.parametrize("command", ["sweep", "pipeline"])
@pytest.mark.parametrize("text, words", BAD_SEEDS)
def test_bad_seeds_one_line_exit_2_nothing_written(tmp_path, capsys, command, text, words):
    out = tmp_path / "out"
    rc, err = _one_line(capsys, [command, "--preset", "tiny", "--rn", "1", "--seeds", text,
                                 "-o", str(out)])
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith(f"dembc {command}: error: --seeds") and words in err[0], err
    assert "positive integers" in err[0] and not out.exists()


@pytest.mark.parametrize("command", ["sweep", "pipeline"])
def test_seeds_with_a_seed_in_set_or_config_is_a_conflict(tmp_path, capsys, command):
    out = tmp_path / "out"
    rc, err = _one_line(capsys, [command, "--preset", "tiny", "--rn", "1", "--seeds", "1,2",
                                 "--set", "seed=3", "-o", str(out)])
    assert rc == 2 and len(err) == 1 and "--set seed=3 conflicts with --seeds" in err[0], err
    cfg = tmp_path / "c.toml"
    cfg.write_text("seed = 4\n")
    rc, err = _one_line(capsys, [command, "--preset", "tiny", "--rn", "1", "--seeds", "1",
                                 "--config", str(cfg), "-o", str(out)])
    assert rc == 2 and len(err) == 1 and "seed = 4 in" in err[0] and "--seeds" in err[0], err
    assert not out.exists()
    # --set seed=N alone stays what it was: the one case's seed
    from bridge.pipeline import make_settings

    assert make_settings(out, preset="tiny", overrides={"seed": 3}).seeds is None
    with pytest.raises(ValueError, match="conflicts with --seeds"):
        make_settings(out, preset="tiny", overrides={"seed": 3}, seeds=(1, 2))
    assert not out.exists()


def write_seed_case(root: Path, model, rn, seed, **results) -> Path:
    """A finished synthetic replicate folder <model>_rn<R_n>_seed<seed> (test_report's
    write_dem_case, its seed and some results changed)."""
    folder = write_dem_case(root, model, rn, seed=seed, **TINY)
    target = Path(case_folder(root, model, rn, seed))
    folder.rename(target)
    p = target / "stats.json"
    d = json.loads(p.read_text())
    d["results"].update(results)
    p.write_text(json.dumps(d))
    return target


#: per seed 1, 2, 3: offsets -1, 0, +1 times k (sd = k, s.e. = k/sqrt 3)
OFF = {1: -1.0, 2: 0.0, 3: 1.0}


def _write_replicates(root, rns=(1.0, 0.5, 0.25), k_A=0.01):
    """Spheres (test_report TRUE: A = 0.9 R_n, B = 1 - 1.3 R_n, C = 0.8/R_n) at ``rns``, three
    seeds each, A and phi_res scattered around the synthetic value: the means stay on it."""
    from test_report import synthetic_values

    for rn in rns:
        A, B, C = synthetic_values("spheres", rn)
        for sd in (1, 2, 3):
            write_seed_case(root, "spheres", rn, sd, A=A + k_A * OFF[sd],
                            B=B + 0.005 * OFF[sd], C=C * (1 + 0.02 * OFF[sd]),
                            phi_res_deg=20.0 + 8 * min(rn, 1.0) + 0.4 * OFF[sd])


def test_sweep_with_seeds_aggregates_its_finished_cases(tmp_path, capsys):
    root = tmp_path / "sweep"
    _write_replicates(root, rns=(0.5, 0.25))
    rc = main(["sweep", "--preset", "tiny", "--rn", "0.5,0.25", "--seeds", "1,2,3",
               "--set", "threads=1", "-o", str(root)])
    out = capsys.readouterr().out
    assert rc == 0 and "sweep: 6 skipped, 0 finished, 0 failed" in out
    assert "aggregate: 2 (model, R_n) group(s) of 3 run(s)" in out
    blob = json.loads((root / "aggregate.json").read_text())
    g = {x["Rn"]: x for x in blob["groups"]}
    assert g[0.5]["seeds"] == [1, 2, 3] and g[0.5]["results"]["A"]["mean"] == pytest.approx(0.45)
    assert g[0.5]["results"]["A"]["se"] == pytest.approx(0.01 / math.sqrt(3), rel=1e-9)
    assert (root / "aggregate.csv").is_file()
    # a later sweep into the same folder aggregates every finished case there (the
    # report and the pipeline's fit read them all), not only its own
    write_seed_case(root, "spheres", 0.1, 4)
    rc = main(["sweep", "--preset", "tiny", "--rn", "0.1", "--seeds", "4", "--set",
               "threads=1", "-o", str(root)])
    assert rc == 0 and "1 skipped" in capsys.readouterr().out
    blob = json.loads((root / "aggregate.json").read_text())
    assert [(x["Rn"], x["seeds"]) for x in blob["groups"]] == [(0.5, [1, 2, 3]),
                                                               (0.25, [1, 2, 3]), (0.1, [4])]
    assert blob["groups"][2]["results"]["A"]["se"] is None            # one seed: no s.e.


@pytest.mark.figures
def test_pipeline_with_seeds_fits_the_weighted_means_and_reports_error_bars(tmp_path,
                                                                            monkeypatch):
    import matplotlib.axes

    from bridge.pipeline import make_settings, run_pipeline

    out = tmp_path / "out"
    _write_replicates(out / "dem")
    s = make_settings(out, preset="tiny", rns=(1.0, 0.5, 0.25), models=("spheres",),
                      overrides={"threads": 1}, seeds=(1, 2, 3), fe_material="S0")
    bars = []
    real = matplotlib.axes.Axes.errorbar

    def errorbar(self, x, y, *a, **kw):
        bars.append((kw.get("label"), list(x), list(kw["yerr"])))
        return real(self, x, y, *a, **kw)

    monkeypatch.setattr(matplotlib.axes.Axes, "errorbar", errorbar)
    log = []
    summ = run_pipeline(s, log=log.append,
                        dem_runner=lambda *a: pytest.fail(f"DEM ran {a[:2]}"))
    assert summ.failed == 0 and summ.stages[0].skipped == [
        f"spheres_rn{rn:g}_seed{sd}" for sd in (1, 2, 3) for rn in (1.0, 0.5, 0.25)]
    # the laws: means on A = 0.9 R_n, B = 1 - 1.3 R_n, weighted by the replicate s.e.
    laws = Laws.read(out / "laws_spheres.json")
    assert laws.A.params["a"] == pytest.approx(0.9, rel=1e-9)
    assert laws.B.params["b"] == pytest.approx(1.3, rel=1e-9)
    x = np.array([0.5, 0.25])                  # interface R_n; s.e.(A) = 0.01/sqrt 3 each
    assert laws.A.stderr["a"] == pytest.approx(0.01 / math.sqrt(3) / math.sqrt(x @ x), rel=1e-6)
    assert laws.A.sigma.startswith("replicate standard errors")
    assert any("replicates: means over 3 seed(s) at 3 R_n; weights: A 1/s.e.²" in ln for ln in log)
    k = json.loads((out / "fe" / "spheres_rn0.5_kinematic" / "result.json").read_text())
    assert k["A"] == pytest.approx(0.45, rel=1e-9)       # one FE case per R_n, no seed suffix
    assert json.loads((out / "pipeline.json").read_text())["seeds"] == [1, 2, 3]
    agg = json.loads((out / "aggregate.json").read_text())
    assert [g["n_runs"] for g in agg["groups"]] == [3, 3, 3]
    # the report: mean ± s.e. and n in the tables, ± s.e. error bars in the R_n figures
    md = (out / "report.md").read_text()
    assert "| model | R_n | n | A ours | paper | Δ |" in md
    se = 0.01 / math.sqrt(3)
    assert f"| spheres | 0.5 | 3 | 0.45 ± {se:.3g} |" in md
    assert "**Replicates**" in md and "spheres: 9 finished DEM run(s) at R_n = 1 (n = 3)" in md
    labels = [b[0] for b in bars]
    assert labels.count("spheres (ours, mean ± s.e.)") == 2            # phi_peak, phi_res
    assert labels.count("spheres (DEM, mean ± s.e.)") == 4             # t_s, B, A, C
    # the A panel: the means at R_n = 0.25, 0.5, 1 with s.e.(A) = 0.01/sqrt 3 at each
    assert any(b[1] == [0.25, 0.5, 1.0] and b[2] == pytest.approx([se] * 3) for b in bars
               if b[0] == "spheres (DEM, mean ± s.e.)")
    t2 = json.loads((out / "report" / "report.json").read_text())["tables"]["table2"]
    row = next(r for r in t2 if r["Rn"] == 0.5)
    assert row["n_runs"] == 3 and row["phi_res_deg"]["n"] == 3
    assert row["phi_res_deg"]["se"] == pytest.approx(0.4 / math.sqrt(3), rel=1e-9)
    # a rerun redoes nothing and rewrites nothing (aggregate.json included)
    before = {str(p): p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    run_pipeline(s, log=lambda *a: None, dem_runner=lambda *a: pytest.fail("DEM ran"))
    assert {str(p): p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()} == before


@pytest.mark.figures
def test_report_without_replicates_draws_no_error_bars(tmp_path, monkeypatch):
    import matplotlib.axes

    from bridge.report import write_report

    out = tmp_path / "out"
    for rn in (1.0, 0.5):
        write_dem_case(out / "dem", "spheres", rn)
    calls = []
    monkeypatch.setattr(matplotlib.axes.Axes, "errorbar",
                        lambda self, *a, **k: calls.append(k.get("label")))
    write_report(out)
    md = (out / "report.md").read_text()
    assert calls == [] and "**Replicates**" not in md and "| model | R_n | A ours |" in md


def _die_or_wait(model, rn, folder, preset, ov, threads):
    """A pool task: the case at R_n 1 kills its own worker; the other waits for it."""
    import os
    import signal
    import time

    if rn == 1.0:
        time.sleep(0.5)
        os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(5.0)
    return folder, {"ok": True}, None


def test_a_killed_worker_fails_its_cases_with_one_line_instead_of_a_traceback(tmp_path):
    """The local pool stops every case when one worker dies (BrokenProcessPool): the sweep
    reports them as failed, resumable, and returns (the cases keep their checkpoints)."""
    from bridge.cases import WORKER_DIED, Case, run_cases

    work = [Case("spheres", rn, str(tmp_path / f"c{rn:g}"), "tiny", {}, 1, task=_die_or_wait)
            for rn in (1.0, 0.5)]
    done, lines = [], []
    run_cases(work, 2, on_done=done.append, log=lines.append)
    assert sorted(r.folder for r in done) == sorted(c.folder for c in work)   # each once
    by = {r.folder: r for r in done}
    assert by[work[0].folder].error == WORKER_DIED and by[work[0].folder].stats is None
    # the other case either finished before the pool broke or was stopped with it
    assert by[work[1].folder].error in (None, WORKER_DIED)
