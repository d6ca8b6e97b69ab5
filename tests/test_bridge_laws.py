"""Wall laws A, B, C: eqs 7-9, fitting the paper's values, synthetic recovery, laws.json.

Tolerances on the paper's own values (derived in docs/bridge.md):
* the paper's coefficients are one-significant-figure values whose resolution is the
  factor 2 that separates clumps (A ~= 0.5 R_n) from spheres (A ~= R_n), so "~=" is
  asserted as "within a factor sqrt(2)" (closer to 0.5 than to 0.25 or 1);
* eq 9 misses the paper's own C points by up to a factor 2.5 (100 vs 40 at R_n = 0.01),
  so C = c/R_n is asserted only to that factor;
* the statistical statement (how many standard errors) is asserted as well, honestly.
"""
from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

from bridge import reference
from bridge.laws import (Law, Laws, LawsError, Points, dumps_evaluation, fit_law, fit_laws,
                         fit_paper, paper_points)
from test_bridge_stats import make_stats

SQRT2 = math.sqrt(2.0)


# ---- eqs 7-9 as functions ------------------------------------------------------------
@pytest.mark.parametrize("Rn,A,B,C", [(0.3, 0.15, 0.7, 1 / 0.3), (0.5, 0.25, 0.5, 2.0),
                                      (0.1, 0.05, 0.9, 10.0), (0.01, 0.005, 0.99, 100.0)])
def test_paper_laws_exact_values(Rn, A, B, C):
    ev = Laws.paper().evaluate(Rn)
    assert ev == {"Rn": Rn, "A": pytest.approx(A, rel=1e-15), "B": pytest.approx(B, rel=1e-15),
                  "C": pytest.approx(C, rel=1e-15), "regime": "interface",
                  "phi_w_deg": None}           # the paper proposes no friction law


def test_regime_switch_at_075():
    p = Laws.paper()
    below, at, above = p.evaluate(0.75 - 1e-12), p.evaluate(0.75), p.evaluate(2.0)
    assert below["regime"] == "interface"
    assert below["A"] == pytest.approx(0.375) and below["B"] == pytest.approx(0.25)
    # fully rough: omega = u = v = 0, so A = B = 0; C is the law value (information only)
    assert at == {"Rn": 0.75, "A": 0.0, "B": 0.0, "C": pytest.approx(4 / 3), "regime": "fully_rough",
                  "phi_w_deg": None}
    assert above == {"Rn": 2.0, "A": 0.0, "B": 0.0, "C": 0.5, "regime": "fully_rough",
                     "phi_w_deg": None}
    assert p.regime(0.7499) == "interface" and p.regime(0.75) == "fully_rough"


def test_C_singularity_at_zero_is_a_documented_infinity():
    p = Laws.paper()
    with warnings.catch_warnings():
        warnings.simplefilter("error")          # no ZeroDivision, no RuntimeWarning
        ev = p.evaluate(0.0)
        assert p.C.raw(np.array([0.0, 0.5])).tolist() == [math.inf, 2.0]
    assert ev == {"Rn": 0.0, "A": 0.0, "B": 1.0, "C": math.inf, "regime": "interface",
                  "phi_w_deg": None}
    text = dumps_evaluation(ev)                 # strict JSON: inf is the string "inf"
    def no_constants(name):
        raise AssertionError(f"non-JSON constant {name}")
    back = json.loads(text, parse_constant=no_constants)
    assert back["C"] == "inf" and float(back["C"]) == math.inf and back["B"] == 1.0


def test_negative_or_nan_Rn_is_refused():
    p = Laws.paper()
    for bad in (-0.01, -1.0, math.nan):
        with pytest.raises(ValueError, match="R_n must be"):
            p.evaluate(bad)


def test_clamping_B_to_unit_interval_and_A_nonnegative():
    rng = (0.0, 0.75)
    laws = Laws(A=Law("A", "linear", {"a": -0.2}, {"a": None}, rng),
                B=Law("B", "linear", {"b": 2.0}, {"b": None}, rng),
                C=Law("C", "inverse", {"c": 1.0}, {"c": None}, rng))
    ev = laws.evaluate(0.7)
    assert laws.B.raw(0.7) == pytest.approx(-0.4) and ev["B"] == 0.0
    assert laws.A.raw(0.7) == pytest.approx(-0.14) and ev["A"] == 0.0
    assert laws.evaluate(0.2)["B"] == pytest.approx(0.6)


# ---- the paper's own values -------------------------------------------------------------
def _through_origin(x, y):
    """Closed-form least squares y = s*x: slope and its residual-scaled standard error."""
    s = float(x @ y / (x @ x))
    r = y - s * x
    return s, math.sqrt(float(r @ r) / (len(x) - 1) / float(x @ x))


def _paper(q, model="clumps", hi=0.75, inclusive=False):
    pts = [(rn, v) for rn, v in reference.points(q, model) if (rn <= hi if inclusive else rn < hi)]
    return np.array([p[0] for p in pts]), np.array([p[1] for p in pts])


@pytest.fixture(scope="module")
def paper_fit():
    return fit_paper()


def test_A_slope_from_table3(paper_fit):
    """Eq 7: least-squares slope through the origin of Table 3, 0 <= R_n < 0.75."""
    x, y = _paper("A")
    a, se = _through_origin(x, y)
    assert a == pytest.approx(1271 / 3226, rel=1e-12)            # 0.39399, not 0.5
    assert paper_fit.A.params["a"] == pytest.approx(a, rel=1e-9)
    assert paper_fit.A.stderr["a"] == pytest.approx(se, rel=1e-6)
    assert (round(a, 4), round(se, 4)) == (0.3940, 0.0209)
    # "~= 0.5" holds at the paper's resolution: within a factor sqrt(2) of 0.5 ...
    assert 0.5 / SQRT2 <= a <= 0.5 * SQRT2
    # ... but not statistically: 0.5 is 5.1 standard errors above the strict-range slope.
    assert (0.5 - a) / se == pytest.approx(5.06, abs=0.01)


def test_A_slope_including_075_and_the_spheres():
    """The paper's 0.5 (and the spheres' ~= R_n) are the slopes over 0 <= R_n <= 0.75."""
    x, y = _paper("A", inclusive=True)
    a, se = _through_origin(x, y)
    law = fit_law(Points("A", x, y), "linear", Rn_crit=0.76)
    assert law.params["a"] == pytest.approx(4271 / 8851, rel=1e-9)     # 0.4825
    assert law.stderr["a"] == pytest.approx(se, rel=1e-6) and round(se, 4) == 0.0353
    assert abs(0.5 - a) < se                                             # within 1 s.e.
    xs, ys = _paper("A", "spheres", inclusive=True)
    sph = fit_law(Points("A", xs, ys), "linear", Rn_crit=0.76)
    assert sph.params["a"] == pytest.approx(_through_origin(xs, ys)[0], rel=1e-9)
    assert round(sph.params["a"], 3) == 0.885 and abs(1 - sph.params["a"]) < sph.stderr["a"]
    assert sph.params["a"] / law.params["a"] == pytest.approx(1.834, abs=1e-3)  # "twice"


def test_B_slope_from_slip_percentages(paper_fit):
    """Eq 8: B = 1 - b R_n fitted to the slip fractions of section 4.2.2 (R_n < 0.75)."""
    x, y = _paper("B")
    b, se = _through_origin(x, 1.0 - y)
    assert b == pytest.approx(4051 / 3226, rel=1e-12)            # 1.2557
    assert paper_fit.B.params["b"] == pytest.approx(b, rel=1e-9)
    assert paper_fit.B.stderr["b"] == pytest.approx(se, rel=1e-6) and round(se, 4) == 0.0813
    assert 1 / SQRT2 <= b <= SQRT2                                 # b = 1 at the paper's resolution
    assert (b - 1.0) / se == pytest.approx(3.14, abs=0.01)         # statistically 3.1 s.e. off
    # eq 8 over-predicts the slip at R_n = 0.5 (0.5 against 0.35); the fit gives 0.372
    assert paper_fit.evaluate(0.5)["B"] == pytest.approx(1 - 0.5 * b, rel=1e-9)


def test_C_coefficient_from_fig24(paper_fit):
    """Eq 9: C = c/R_n from C = 8 (R_n = 0.1) and 40 (0.01), relative weights."""
    x, y = _paper("C")
    z = 1.0 / (x * y)                      # C_i/C_model = 1/(c z_i): minimise sum (1 - c z)^2
    c = float(z.sum() / (z @ z))
    se = math.sqrt(float(((1 - c * z) ** 2).sum()) / (len(z) - 1) / float(z @ z))
    assert (c, se) == (pytest.approx(0.48, rel=1e-12), pytest.approx(0.16, rel=1e-12))
    assert paper_fit.C.params["c"] == pytest.approx(c, rel=1e-9)
    assert paper_fit.C.stderr["c"] == pytest.approx(se, rel=1e-6)
    # eq 9 misses the paper's own points by factors 10/8 = 1.25 and 100/40 = 2.5 ...
    worst = max(1.0 / (rn * v) for rn, v in zip(x, y))
    assert worst == pytest.approx(2.5)
    # ... so "C = 1/R_n" holds only to that factor: c lies in [1/2.5, 1], 3.25 s.e. below 1
    assert 1 / worst <= paper_fit.C.params["c"] <= 1.0
    assert (1.0 - c) / se == pytest.approx(3.25, rel=1e-9)


def test_C_power_law_over_whole_range_beats_eq9(paper_fit):
    """Over 0.01 <= R_n <= 2 the paper's C points follow C ~ R_n^-0.7, not 1/R_n."""
    alts = {(a.form, a.domain): a for a in paper_fit.C.alternatives}
    pw, inv = alts[("power", "all")], alts[("inverse", "all")]
    assert pw.params["p"] == pytest.approx(0.696, abs=3 * pw.stderr["p"])
    for rn, v in reference.points("C"):
        assert pw.raw(rn) == pytest.approx(v, rel=0.01)
    assert inv.aic - pw.aic == pytest.approx(28.8, abs=0.1)
    skipped = {(s["form"], s["domain"]) for s in paper_fit.C.skipped}
    assert skipped == {("power", "interface")}        # 2 points cannot fix 2 parameters


def test_B_hill_is_the_best_form_and_a_least_squares_optimum(paper_fit):
    """B 'hyperbolic in 0 <= R_n <= 2': B = 1/(1 + (R_n/r)^n) fits all seven points."""
    alts = {(a.form, a.domain): a for a in paper_fit.B.alternatives}
    hill = alts[("hill", "all")]
    x, y = np.array(reference.RN), np.array(reference.B["clumps"])
    resid = y - hill.raw(x)
    assert np.max(np.abs(resid)) < 0.05 and hill.r2 > 0.998 and hill.n_points == 7
    ssr = lambda r, n: float(np.sum((y - 1 / (1 + (x / r) ** n)) ** 2))
    r0, n0 = hill.params["r"], hill.params["n"]
    for dr, dn in ((1e-4, 0), (-1e-4, 0), (0, 1e-3), (0, -1e-3)):
        assert ssr(r0 + dr, n0 + dn) > ssr(r0, n0)         # a local minimum of the SSR
    # on the interface points, AIC ranks hill < power < linear (eq 8)
    ia = {f: alts.get((f, "interface"), paper_fit.B).aic for f in ("linear", "power", "hill")}
    assert ia["hill"] < ia["power"] < ia["linear"]
    assert ia["linear"] - ia["hill"] == pytest.approx(13.4, abs=0.1)


# ---- synthetic statistics from known laws --------------------------------------------------
TRUE = {"a": 0.45, "b": 1.1, "c": 0.6}
SIG_A, SIG_B, REL_C = 0.01, 0.02, 0.05


def synthetic_runs(n, seed, with_errors=True, Rn=None):
    rng = np.random.default_rng(seed)
    Rn = np.linspace(0.02, 0.7, n) if Rn is None else np.asarray(Rn)
    runs = []
    for i, rn in enumerate(Rn):
        A = TRUE["a"] * rn + SIG_A * rng.standard_normal()
        B = 1 - TRUE["b"] * rn + SIG_B * rng.standard_normal()
        C0 = TRUE["c"] / rn
        C = C0 * (1 + REL_C * rng.standard_normal())
        err = {"A": SIG_A, "B": SIG_B, "C": REL_C * C0} if with_errors else None
        runs.append(make_stats(float(rn), float(A), float(B), float(C), seed=i, errors=err))
    return runs


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_synthetic_recovery_within_3_standard_errors(seed):
    laws = fit_laws(synthetic_runs(10, seed))
    for q, p in (("A", "a"), ("B", "b"), ("C", "c")):
        law = laws.law(q)
        assert "absolute_sigma" in law.sigma
        assert abs(law.params[p] - TRUE[p]) < 3 * law.stderr[p], (q, law.params, law.stderr)
    # the alternatives nest the truth: power exponents are 1 within 3 s.e.
    for q in ("A", "B", "C"):
        pw = {a.form: a for a in laws.law(q).alternatives if a.domain == "interface"}["power"]
        assert abs(pw.params["p"] - 1.0) < 3 * pw.stderr["p"]


def test_standard_errors_shrink_with_more_runs():
    """Known errors: se(a) = sigma/sqrt(sum Rn^2) exactly; it shrinks with the runs."""
    se = {}
    for n in (4, 16):
        laws = fit_laws(synthetic_runs(n, seed=7))
        Rn = np.linspace(0.02, 0.7, n)
        assert laws.A.stderr["a"] == pytest.approx(SIG_A / math.sqrt(Rn @ Rn), rel=1e-6)
        se[n] = laws.A.stderr["a"]
    assert se[16] / se[4] == pytest.approx(math.sqrt(np.sum(np.linspace(0.02, 0.7, 4) ** 2)
                                                     / np.sum(np.linspace(0.02, 0.7, 16) ** 2)))
    assert se[16] < 0.55 * se[4]                              # about 1/sqrt(4)
    # without errors (residual-scaled): 8 -> 64 runs shrinks se by about sqrt(8) = 2.8
    s8 = fit_laws(synthetic_runs(8, 11, with_errors=False)).law("B").stderr["b"]
    s64 = fit_laws(synthetic_runs(64, 11, with_errors=False)).law("B").stderr["b"]
    assert s64 < s8 / 2.0


def test_standard_errors_are_calibrated():
    """Over 300 noisy data sets the pulls (a_fit - a)/se have mean 0 and spread 1."""
    rng = np.random.default_rng(2024)
    Rn = np.linspace(0.05, 0.7, 6)
    pulls = []
    for _ in range(300):
        y = TRUE["a"] * Rn + SIG_A * rng.standard_normal(Rn.size)
        law = fit_law(Points("A", Rn, y, np.full(Rn.size, SIG_A)), "linear")
        pulls.append((law.params["a"] - TRUE["a"]) / law.stderr["a"])
    pulls = np.array(pulls)
    assert abs(pulls.mean()) < 3 / math.sqrt(300)          # 0.17
    assert 0.85 < pulls.std() < 1.15                         # 3 sigma of the sample spread


def test_aic_prefers_the_true_power_law():
    rng = np.random.default_rng(5)
    Rn = np.linspace(0.05, 0.7, 12)
    y = 1 - 1.5 * Rn ** 1.5 + 0.01 * rng.standard_normal(Rn.size)
    pts = Points("B", Rn, y, np.full(Rn.size, 0.01))
    lin, pw = fit_law(pts, "linear"), fit_law(pts, "power")
    assert abs(pw.params["p"] - 1.5) < 3 * pw.stderr["p"]
    assert abs(pw.params["b"] - 1.5) < 3 * pw.stderr["b"]
    assert lin.aic - pw.aic > 10                             # decisive
    assert pw.chi2_dof == pytest.approx(1.0, abs=0.7)        # chi^2/dof ~ 1 for true errors


# ---- bad inputs to the fit --------------------------------------------------------------
def test_fit_input_errors():
    ok = synthetic_runs(4, 1)
    with pytest.raises(LawsError, match="no runs given"):
        fit_laws([])
    with pytest.raises(LawsError, match=r"need at least 2 runs with 0 <= R_n < 0.75 .* got 1"):
        fit_laws(ok[:1])
    with pytest.raises(LawsError, match=r"need at least 2 runs .* got 1 of 2"):
        fit_laws([ok[0], make_stats(1.0, None, 0.0, 1.0)])
    dup = make_stats(ok[1].Rn, 0.3, 0.5, 2.0, seed=ok[1].config.seed,
                     errors={"A": SIG_A, "B": SIG_B, "C": 0.1})
    with pytest.raises(LawsError, match=r"duplicate run at R_n = .* conflicting values \(A: "):
        fit_laws(ok + [dup])
    with pytest.raises(LawsError, match=r"slip u = 0 at R_n = 0.3 < 0.75, so A = omega\*d50/u "
                                        r"is undefined"):
        fit_laws(synthetic_runs(3, 1, with_errors=False) + [make_stats(0.3, None, 0.0, 2.0,
                                                                       seed=99)])
    with pytest.raises(LawsError, match="mix particle models"):
        fit_laws(ok + [make_stats(0.4, 0.2, 0.5, 2.0, model="spheres",
                                  errors={"A": SIG_A, "B": SIG_B, "C": 0.1})])
    with pytest.raises(LawsError, match=r"A_err is given in 4 of 5 runs that have A"):
        fit_laws(ok + [make_stats(0.4, 0.2, 0.5, 2.0, seed=50)])


def test_replicates_at_the_same_Rn_are_aggregated():
    """Different seeds at one R_n are replicates, not duplicates: the fit takes their mean
    (issue 17, bridge.replicates).  Only R_n = 0.3 has two seeds here, so 0.1 and 0.5 have no
    s.e. and the fit falls back to unweighted means, saying so (tests/test_replicates.py
    covers the weighted case)."""
    runs = synthetic_runs(3, 4, Rn=[0.1, 0.3, 0.3]) + synthetic_runs(1, 5, Rn=[0.5])
    runs[-1] = make_stats(0.5, runs[-1].results.A, runs[-1].results.B, runs[-1].results.C,
                          seed=77, errors={"A": SIG_A, "B": SIG_B, "C": REL_C * 0.6 / 0.5})
    laws = fit_laws(runs)
    assert laws.A.n_points == 3 and laws.A.Rn_range == (0.1, 0.5)
    assert laws.A.sigma.startswith("unweighted: no replicate s.e. > 0 at R_n = 0.1, 0.5 ")
    x = np.array([0.1, 0.3, 0.5])
    y = np.array([runs[0].results.A, (runs[1].results.A + runs[2].results.A) / 2,
                  runs[3].results.A])
    assert laws.A.params["a"] == pytest.approx(x @ y / (x @ x), rel=1e-9)   # LS through 0
    assert laws.provenance["replicates"]["groups"] == [
        {"Rn": 0.5, "n": 1, "seeds": [77]}, {"Rn": 0.3, "n": 2, "seeds": [1, 2]},
        {"Rn": 0.1, "n": 1, "seeds": [0]}]


def test_fully_rough_runs_are_outside_the_interface_fit():
    """A fully rough run (slip u = 0, A null, no A_err) joins only the 'all'-domain fits."""
    runs = synthetic_runs(5, 3) + [make_stats(1.0, None, 0.0, 0.6, seed=90,
                                              errors={"B": None, "C": 0.05})]
    with pytest.raises(LawsError, match="B_err is given in 5 of 6 runs that have B"):
        fit_laws(runs)
    runs[-1] = make_stats(1.0, None, 0.0, 0.6, seed=90, errors={"B": SIG_B, "C": 0.05})
    laws = fit_laws(runs)
    assert laws.A.n_points == 5 and laws.A.Rn_range[1] < 0.75
    hill = {(a.form, a.domain): a for a in laws.B.alternatives}[("hill", "all")]
    assert hill.n_points == 6 and hill.Rn_range[1] == 1.0


# ---- laws.json --------------------------------------------------------------------------
def test_laws_json_round_trip(tmp_path, paper_fit):
    p = tmp_path / "laws.json"
    paper_fit.write(p)
    data = json.loads(p.read_text())
    assert data["schema"] == "dembc.laws" and data["schema_version"] == 2
    assert set(data) >= {"A", "B", "C", "Rn_crit", "fully_rough", "provenance", "paper"}
    assert data["fully_rough"] == {"u": 0.0, "v": 0.0, "omega": 0.0}
    assert data["paper"]["A"]["params"] == {"a": 0.5} and data["paper"]["C"]["form"] == "inverse"
    for q in "ABC":
        assert set(data[q]) >= {"form", "expression", "params", "stderr", "Rn_range", "r2",
                                "aic", "n_points", "Rn_crit", "alternatives", "usable",
                                "problems"}
        assert data[q]["usable"] is True and data[q]["problems"] == []      # the verdict
    back = Laws.read(p)
    assert back.to_dict() == data
    for rn in (0.0, 0.01, 0.2, 0.5, 0.74, 0.75, 1.5):
        assert back.evaluate(rn) == paper_fit.evaluate(rn)
    assert list(tmp_path.iterdir()) == [p]


def _laws_dict():
    return Laws.paper().to_dict()


@pytest.mark.parametrize("edit,words", [
    (lambda d: d.update(schema_version=3), "'schema_version': 3 is newer"),
    (lambda d: d["C"].update(usable="no"), "'C.usable': must be true, false or null"),
    (lambda d: d["C"].update(usable=False), "'C.problems': a law that is not usable must name"),
    (lambda d: d["B"].update(problems=["R² = -1 < 0"]), "'B.problems': must be empty unless"),
    (lambda d: d["A"].update(usable=False, problems="bad"), "'A.problems': must be a list"),
    (lambda d: d.pop("B"), "'B': missing"),
    (lambda d: d["A"].update(form="cubic"), "'A.form': must be one of linear, power"),
    (lambda d: d["C"]["params"].update(p=1.0), "'C.params': must hold exactly c"),
    (lambda d: d["B"]["params"].update(b="1"), "'B.params.b': must be a number"),
    (lambda d: d["A"].update(Rn_crit=0.5), "'A.Rn_crit': 0.5 differs from the top-level"),
    (lambda d: d["A"].update(Rn_range=[0.5, 0.1]), "'A.Rn_range'"),
    (lambda d: d.update(Rn_crit=-1), "'Rn_crit': must be a number > 0"),
    (lambda d: d.update(fully_rough={"u": 0}), "'fully_rough'"),
])
def test_laws_json_validation(tmp_path, edit, words):
    d = _laws_dict()
    edit(d)
    p = tmp_path / "laws.json"
    p.write_text(json.dumps(d))
    with pytest.raises(LawsError) as exc:
        Laws.read(p)
    assert str(exc.value).startswith(f"{p}: field ") and words in str(exc.value)


def test_write_with_nan_writes_nothing(tmp_path):
    bad = Laws(A=Law("A", "linear", {"a": math.nan}, {"a": None}, (0.0, 0.75)),
               B=Laws.paper().B, C=Laws.paper().C)
    with pytest.raises(ValueError):
        bad.write(tmp_path / "laws.json")
    assert list(tmp_path.iterdir()) == []


def test_paper_points_and_reference_tables():
    pts = paper_points()
    assert pts["A"].Rn.tolist() == list(reference.RN) and pts["C"].Rn.tolist() == [2.0, 0.1, 0.01]
    assert reference.value("t_s_d50", 0.5) == 8.0 and reference.value("B", 0.75) == 0.14
    assert reference.value("eps_v_res", 1.0, "spheres") == 0.039
    with pytest.raises(LawsError, match="no B values for spheres"):
        paper_points("spheres")


def test_smooth_wall_run_at_Rn_zero():
    """R_n = 0: A = 0 joins the A fit; C (null, m' = 0, i.e. infinite) is left out of C."""
    runs = synthetic_runs(4, 8) + [make_stats(0.0, 0.0, 1.0, None, seed=60,
                                              errors={"A": SIG_A, "B": SIG_B})]
    laws = fit_laws(runs)
    assert laws.A.n_points == 5 and laws.A.Rn_range[0] == 0.0
    assert laws.C.n_points == 4 and laws.C.Rn_range[0] > 0
    ev = laws.evaluate(0.0)
    assert (ev["A"], ev["B"], ev["C"]) == (0.0, 1.0, math.inf)
