"""Fits that refuse to mislead (#17, item 3): the fit verdict, `dembc fit --strict`, the FE's
refusal of a law that is not usable, and the pipeline's failed cases.

Thresholds are the verdict's own (bridge.laws.verdict, docs/bridge.md "Fit verdict"):
R² < 0 (R2_MIN: worse than the mean of the points) and an AICc more than 2 above the best
alternative on the same points (DELTA_AIC_MAX, Burnham & Anderson 2002, section 2.6).
The data here are synthetic; the FE layers are small (elastic, 0.2 mm of shear, as in
tests/test_cosserat_cli.py; the pipeline's are the tiny preset's).
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from bridge.cli import main
from bridge.fe import LayerCase, UnusableLawError, laws_values, run_layer_case
from bridge.laws import (DELTA_AIC_MAX, R2_MIN, Law, Laws, Points, fit_laws, fit_paper,
                         fit_quantity, judge)
from bridge.laws.fit import _candidates
from test_bridge_cli import ERR, SWEEP, sweep
from test_bridge_stats import make_stats, write_stats

#: a C that does not follow c/R_n at all: flat, about 1, over two decades of R_n
FLAT_C = {0.5: 1.0, 0.25: 0.9, 0.1: 1.1, 0.05: 1.0}
#: the small FE layer of tests/test_cosserat_cli.py (elastic, 0.2 mm of shear)
SMALL = ["--material", "elastic", "--u-max", "2e-4", "--save-every", "1e-4", "--quiet"]


def test_thresholds_are_the_documented_ones():
    assert R2_MIN == 0.0 and DELTA_AIC_MAX == 2.0


# ---- the verdict ------------------------------------------------------------------------
def test_good_linear_A_is_usable():
    rng = np.random.default_rng(3)
    Rn = np.linspace(0.05, 0.7, 8)
    y = 0.5 * Rn + 0.005 * rng.standard_normal(Rn.size)
    law = fit_quantity(Points("A", Rn, y), _candidates("A", None))
    assert law.r2 > 0.99 and law.usable is True and law.problems == ()
    assert law.verdict == "usable"


def test_C_with_negative_R2_is_not_usable_and_says_R2():
    Rn = np.array(list(FLAT_C))
    law = fit_quantity(Points("C", Rn, np.array(list(FLAT_C.values()))), _candidates("C", None))
    assert law.r2 < R2_MIN
    assert law.usable is False and law.verdict == "not usable"
    assert law.problems[0] == (f"R² = {law.r2:.3g} < 0: explains less than the mean of its "
                               f"4 points")


def test_form_beaten_by_more_than_2_AICc_is_marked_with_the_alternative_named():
    """B follows 1 - 1.5 R_n^1.5 (known errors): eq 8's linear form stays the law, marked."""
    rng = np.random.default_rng(5)
    Rn = np.linspace(0.05, 0.7, 12)
    y = 1 - 1.5 * Rn ** 1.5 + 0.01 * rng.standard_normal(Rn.size)
    law = fit_quantity(Points("B", Rn, y, np.full(Rn.size, 0.01)), _candidates("B", None))
    assert law.form == "linear"                              # the paper's form is kept
    same = [a for a in law.alternatives if a.domain == "interface" and a.n_points == 12]
    best = min(same, key=lambda a: a.aicc)
    assert law.aicc - best.aicc > DELTA_AIC_MAX and law.r2 > 0    # R² alone would pass it
    assert law.usable is False and len(law.problems) == 1
    p = law.problems[0]
    assert p.startswith("form linear rejected by AICc: ") and f"{best.form} [interface]" in p
    assert best.expression in p and f"{law.aicc - best.aicc:.1f} lower" in p


def test_AICc_not_AIC_decides_at_small_n():
    """The paper's B (4 points): plain AIC puts hill 13.4 below eq 8, but with n = 4 the hill
    fit's AICc is undefined (n <= K + 1): no support to reject eq 8 with."""
    paper = fit_paper()
    hill = {(a.form, a.domain): a for a in paper.B.alternatives}[("hill", "interface")]
    assert paper.B.aic - hill.aic == pytest.approx(13.4, abs=0.1) and hill.aicc is None
    assert [paper.law(q).usable for q in "ABC"] == [True, True, True]


def test_exact_fit_is_not_rejected_by_rounding_noise():
    Rn = np.linspace(0.05, 0.7, 9)
    law = fit_quantity(Points("A", Rn, 0.45 * Rn), _candidates("A", None))
    assert 1 - law.r2 < 1e-20 and law.usable is True


def test_C_points_with_negative_values_are_flagged():
    Rn = np.array([0.5, 0.25, 0.1, 0.05, 0.02])
    C = 0.6 / Rn
    C[0] = -0.4                          # the mean wall moment changed sign at R_n = 0.5
    law = fit_quantity(Points("C", Rn, C), _candidates("C", None))
    assert law.r2 > 0.99 and law.usable is False
    assert law.problems == ("1 point(s) with C <= 0 left out (R_n = 0.5): the mean wall "
                            "moment m' is near zero and changes sign there",)


def test_C_coefficient_must_be_positive_and_points_must_exceed_parameters():
    rng = (0.1, 0.5)
    zero_c = Law("C", "inverse", {"c": 0.0}, {"c": None}, rng, r2=0.5, n_points=3)
    assert judge(zero_c) == (False, ("c = 0 <= 0: C = t' d50/m' must be > 0",))
    few = Law("A", "power", {"a": 0.5, "p": 1.0}, {"a": None, "p": None}, rng, r2=0.9,
              n_points=2)
    assert judge(few) == (False, ("2 point(s) for 2 parameter(s): needs at least 3",))


def test_paper_laws_are_usable():
    p = Laws.paper()
    assert [p.law(q).usable for q in "ABC"] == [True, True, True] and p.unusable() == []


def test_verdict_round_trips_and_version_1_reads_as_unchecked(tmp_path):
    laws = _bad_C_laws()
    path = tmp_path / "laws.json"
    laws.write(path)
    back = Laws.read(path)
    assert back.C.usable is False and back.C.problems == laws.C.problems
    assert back.A.usable is True and [l.quantity for l in back.unusable()] == ["C"]
    v1 = _version_1(Laws.paper().to_dict())
    old = Laws.from_dict(v1)
    assert [old.law(q).verdict for q in "ABC"] == ["unchecked"] * 3
    assert [old.law(q).usable for q in "ABC"] == [None] * 3 and old.unusable() == []
    # an unchecked law is applied (with a note), not refused
    notes = []
    p1 = tmp_path / "v1.json"
    p1.write_text(json.dumps(v1))
    ev, *_ = laws_values(str(p1), 0.3, "static", note=notes.append)
    assert ev["C"] == pytest.approx(1 / 0.3) and "no fit verdict" in notes[0]


# ---- dembc fit --------------------------------------------------------------------------
def _bad_C_runs(tmp_path):
    """Good A = 0.45 R_n, B = 1 - 1.1 R_n; C flat (R² < 0 for c/R_n); one fully rough run."""
    rows = [(rn, 0.45 * rn, 1 - 1.1 * rn, c) for rn, c in FLAT_C.items()] + [(1.0, None, 0.0, 0.8)]
    return [str(write_stats(tmp_path / "runs" / f"rn{rn:g}", rn, A, B, C, seed=i))
            for i, (rn, A, B, C) in enumerate(rows)]


def _bad_C_laws():
    return fit_laws([make_stats(rn, 0.45 * rn, 1 - 1.1 * rn, c, seed=i)
                     for i, (rn, c) in enumerate(FLAT_C.items())])


def _version_1(d):
    d = json.loads(json.dumps(d))
    d["schema_version"] = 1
    for q in "ABC":
        d[q].pop("usable", None)
        d[q].pop("problems", None)
    return d


def test_fit_prints_the_verdict_writes_marked_and_exits_0(tmp_path, capsys):
    out = tmp_path / "laws.json"
    assert main(["fit", *_bad_C_runs(tmp_path), "-o", str(out)]) == 0
    cap = capsys.readouterr()
    law = Laws.read(out).C
    assert law.usable is False and law.r2 < 0
    assert "  A: usable" in cap.out and "  B: usable" in cap.out
    assert f"  C: NOT USABLE: R² = {law.r2:.3g} < 0: explains less than the mean" in cap.out
    assert cap.err.strip() == ("dembc fit: note: law C not usable (verdict above): dembc "
                               "layer refuses it unless --allow-unusable-laws")


def test_fit_strict_exit_codes(tmp_path, capsys):
    out = tmp_path / "laws.json"
    assert main(["fit", *_bad_C_runs(tmp_path), "-o", str(out), "--strict"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"dembc fit: error: law C not usable (verdict above); {out} written, "
                   "marked (--strict)"]
    assert Laws.read(out).C.usable is False                    # written, for the record
    good = tmp_path / "good.json"
    assert main(["fit", *sweep(tmp_path / "g", SWEEP, ERR), "-o", str(good), "--strict"]) == 0
    assert main(["fit", "--paper", "-o", str(good), "--strict"]) == 0
    assert capsys.readouterr().err == ""
    # invalid input is still exit 2 with nothing written
    assert main(["fit", "-o", str(tmp_path / "none.json"), "--strict"]) == 2
    assert not (tmp_path / "none.json").exists()


# ---- dembc layer --------------------------------------------------------------------------
@pytest.fixture
def bad_laws(tmp_path):
    p = tmp_path / "laws.json"
    _bad_C_laws().write(p)
    return p


def test_layer_refuses_an_unusable_C_in_static_mode(tmp_path, bad_laws, capsys):
    out = tmp_path / "fe"
    rc = main(["layer", "--laws", str(bad_laws), "--rn", "0.3", "--bc", "static", *SMALL,
               "-o", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    C = Laws.read(bad_laws).C
    assert rc == 2 and err == [f"dembc layer: error: {bad_laws}: law C is not usable "
                               f"({C.problems[0]}); refit, or pass --allow-unusable-laws to "
                               "apply it anyway"]
    assert f"(R² = {C.r2:.3g} < 0" in err[0]
    assert not out.exists()                                        # nothing written


def test_layer_kinematic_mode_does_not_use_C(tmp_path, bad_laws, capsys):
    out = tmp_path / "fe"
    assert main(["layer", "--laws", str(bad_laws), "--rn", "0.3", "--bc", "kinematic", *SMALL,
                 "-o", str(out)]) == 0
    d = json.loads((out / "result.json").read_text())
    assert d["wall_mode"] == "kinematic" and d["A"] == pytest.approx(0.45 * 0.3, rel=1e-9)
    assert "not usable" not in capsys.readouterr().err
    # R_n >= R_crit: the fixed mode applies no law, so static is not refused there either
    assert main(["layer", "--laws", str(bad_laws), "--rn", "1.0", "--bc", "static", *SMALL,
                 "-o", str(tmp_path / "fixed")]) == 0


def test_allow_unusable_laws_applies_it_with_a_note(tmp_path, bad_laws, capsys):
    out = tmp_path / "fe"
    assert main(["layer", "--laws", str(bad_laws), "--rn", "0.3", "--bc", "static", *SMALL,
                 "--allow-unusable-laws", "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "law C is not usable (R² = " in err and "applied anyway (--allow-unusable-laws)" in err
    d = json.loads((out / "result.json").read_text())
    assert d["wall_mode"] == "static" and d["laws"]["allow_unusable"] is True
    assert d["C"] == pytest.approx(Laws.read(bad_laws).C(0.3), rel=1e-12)


def test_library_refusal_names_the_laws_each_mode_applies(tmp_path, bad_laws):
    with pytest.raises(UnusableLawError) as exc:
        run_layer_case(LayerCase(rn=0.3, bc="static", laws=str(bad_laws), material="elastic"),
                       tmp_path / "fe")
    assert exc.value.problems.keys() == {"C"} and not (tmp_path / "fe").exists()
    # B and C both unusable: one line names both
    d = json.loads(bad_laws.read_text())
    d["B"].update(usable=False, problems=["R² = -0.5 < 0: explains less than the mean"])
    both = tmp_path / "both.json"
    both.write_text(json.dumps(d))
    with pytest.raises(UnusableLawError, match=r"laws B and C are not usable \(B: R² = -0.5"):
        laws_values(str(both), 0.3, "static")
    with pytest.raises(UnusableLawError, match=r"law B is not usable"):
        laws_values(str(both), 0.3, "kinematic")
    assert laws_values(str(both), 0.3)[0]["B"] > 0                # no mode: no check
    assert math.isfinite(laws_values(str(both), 0.3, "fixed")[0]["C"])


# ---- the pipeline -------------------------------------------------------------------------
def _flat_C_pipeline(tmp_path, fe_bc="both"):
    """Synthetic spheres runs (tiny preset) whose C is flat: A, B usable, C not."""
    from bridge.pipeline import make_settings
    from test_pipeline import synthetic

    rns = (1.0, 0.5, 0.25, 0.1)
    out, _ = synthetic(tmp_path, rns=rns)
    for rn, c in zip(rns[1:], (1.0, 0.9, 1.1)):
        p = out / "dem" / f"spheres_rn{rn:g}" / "stats.json"
        d = json.loads(p.read_text())
        r = d["results"]
        r["C"], r["m_prime"] = c, r["t_prime"] * d["config"]["d50"] / c
        p.write_text(json.dumps(d))
    return out, make_settings(out, preset="tiny", rns=rns, models=("spheres",),
                              overrides={"threads": 1}, fe_bc=fe_bc, fe_material="S0")


def test_pipeline_fails_the_cases_that_need_an_unusable_law_and_goes_on(tmp_path):
    from bridge.pipeline import run_pipeline
    from test_pipeline import never

    out, s = _flat_C_pipeline(tmp_path)
    log = []
    summ = run_pipeline(s, log=log.append, dem_runner=never)
    laws = Laws.read(out / "laws_spheres.json")
    assert laws.A.usable and laws.B.usable and laws.C.usable is False
    assert f"fit  spheres: C: NOT USABLE: {laws.C.problems[0]}" in log
    assert "fit  spheres: A: usable" in log
    rec = json.loads((out / "fit_spheres.json").read_text())
    assert rec["verdict"]["C"] == {"usable": False, "problems": list(laws.C.problems)}
    fe = summ.stages[1]
    failed = dict(fe.failed)
    assert sorted(failed) == [f"spheres_rn{rn:g}_static" for rn in (0.1, 0.25, 0.5)]
    line = (f"{out / 'laws_spheres.json'}: law C is not usable ({laws.C.problems[0]}); not "
            "applied (refit from more runs, or run dembc layer --allow-unusable-laws)")
    assert all(err == line for err in failed.values())
    # the kinematic cases (A, B) and the fully rough one ran with the fitted laws: no fallback
    assert sorted(fe.ran) == ["spheres_rn0.1_kinematic", "spheres_rn0.25_kinematic",
                              "spheres_rn0.5_kinematic", "spheres_rn1_fixed"]
    k = json.loads((out / "fe" / "spheres_rn0.5_kinematic" / "result.json").read_text())
    assert k["A"] == pytest.approx(0.45, rel=1e-9)                  # fitted A = 0.9 R_n
    assert not (out / "fe" / "spheres_rn0.5_static" / "result.json").exists()
    assert summ.failed == 3 and summ.report == "ran"
    md = (out / "report.md").read_text()
    assert f"spheres_rn0.5_static failed** ({line})" in md
    assert (out / "fe" / "spheres_rn0.5_static" / "error.txt").read_text() == line + "\n"
    # a rerun skips the fit, logs the verdict again and retries only the failed cases
    log2 = []
    summ2 = run_pipeline(s, log=log2.append, dem_runner=never)
    assert summ2.fit["spheres"] == ("skipped", None)
    assert f"fit  spheres: C: NOT USABLE: {laws.C.problems[0]}" in log2
    assert len(summ2.stages[1].failed) == 3 and len(summ2.stages[1].skipped) == 4


def test_pipeline_refits_a_version_1_laws_file_to_give_it_a_verdict(tmp_path):
    from bridge.pipeline import run_pipeline
    from test_pipeline import never

    out, s = _flat_C_pipeline(tmp_path, fe_bc="kinematic")
    run_pipeline(s, log=lambda *a: None, dem_runner=never)
    lp = out / "laws_spheres.json"
    lp.write_text(json.dumps(_version_1(json.loads(lp.read_text()))))
    assert Laws.read(lp).C.verdict == "unchecked"
    summ = run_pipeline(s, log=lambda *a: None, dem_runner=never)
    assert summ.fit["spheres"] == ("ran", None) and summ.failed == 0
    assert json.loads(lp.read_text())["schema_version"] == 2
    assert Laws.read(lp).C.usable is False                          # kinematic: not needed
