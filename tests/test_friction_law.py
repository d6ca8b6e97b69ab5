"""The wall friction law phi_w(R_n) (issue 18 item 1, bridge side): forms, AICc choice, the
paper's Table 2, laws.json without it, and the FE applying it as its wall limit
(docs/bridge.md, "The wall friction laws"; docs/cosserat.md §5.1).  Synthetic points only."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from bridge import reference
from bridge.fe import LayerCase, UnusableLawError, laws_values, run_layer_case
from bridge.laws import Law, Laws, LawsError, Points, fit_paper, fit_points
from bridge.laws.fit import fit_friction, friction_points
from bridge.laws.forms import DEFAULT_CANDIDATES, FORMS

CANDS = DEFAULT_CANDIDATES["phi_w"]
RN = np.array([0.01, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.75, 1.0, 1.5, 2.0])
SIGMA = 0.003                       #: noise of tan phi (0.17 deg at 18 deg)
TRUTH = {"ramp": (0.32, 0.62), "tanh": (0.32, 0.64, 0.4), "ramp_r": (0.32, 0.62, 0.45),
         "hill": (0.32, 0.64, 0.3, 3.0)}
TAN18 = math.tan(math.radians(18.0))


def _synthetic(form, seed):
    y = FORMS["phi_w"][form].curve(0.75)(RN, *TRUTH[form])
    y = y + np.random.default_rng(seed).normal(0.0, SIGMA, len(RN))
    return Points("phi_w", RN, y, np.full(len(RN), SIGMA))


# ---- fitting -------------------------------------------------------------------------
@pytest.mark.parametrize("form", ["tanh", "ramp"])
def test_fit_recovers_a_known_saturating_law(form):
    law = fit_friction(_synthetic(form, 0), CANDS)
    assert law.form == form and law.usable and law.sigma.startswith("per-run standard errors")
    for p, v in zip(FORMS["phi_w"][form].params, TRUTH[form]):
        assert abs(law.params[p] - v) <= 3 * law.stderr[p], (p, law.params[p], v)
    assert law.n_points == len(RN) and law.domain == "all" and law.Rn_range == (0.01, 2.0)


@pytest.mark.parametrize("form", list(TRUTH))
def test_aicc_picks_the_form_the_data_came_from(form):
    for seed in range(3):
        law = fit_friction(_synthetic(form, seed), CANDS)
        assert law.form == form, (seed, law.form)
        assert {a.form for a in law.alternatives} == set(TRUTH) - {form}
        assert all(a.aicc > law.aicc for a in law.alternatives)
        assert law.usable and law.problems == ()


def test_a_forced_form_is_judged_by_the_same_verdict():
    pts = _synthetic("tanh", 0)
    law = fit_friction(pts, (("ramp", "all"), *(c for c in CANDS if c[0] != "ramp")), forced=True)
    assert law.form == "ramp" and law.usable is False
    assert "rejected by AICc: tanh" in law.problems[0]


def test_too_few_points_leave_the_friction_law_out_with_the_reason():
    pts = {q: Points(q, np.array([0.1, 0.5]), np.array([v, 0.5 * v])) for q, v in
           (("A", 0.05), ("B", 0.9), ("C", 10.0))}
    pts["phi_w"] = Points("phi_w", np.array([0.1, 0.5]), np.array([0.35, 0.5]))
    laws = fit_points(pts)
    assert laws.phi_w is None and "ramp" in laws.provenance["not_fitted"]["phi_w"]
    assert laws.evaluate(0.3)["phi_w_deg"] is None
    with pytest.raises(LawsError, match="needs at least 3 points"):
        fit_points(pts, forms={"phi_w": "ramp:all"})          # asked for by name: an error


def test_paper_table_2_points_fit_with_r2_above_0_9():
    """Table 2 (clumps): phi_w,res 18 -> 32 deg, phi_w,max 18 -> 49 deg.  Measured R²: residual
    ramp 0.990 (AICc picks it; ramp_r 0.998 is 1.8 higher in AICc), peak tanh 0.998; spheres
    residual (35 deg plateau) and peak > 0.9 too (see the assertion values)."""
    laws = fit_paper()
    res, pk = laws.phi_w, laws.phi_w_peak
    assert res.form == "ramp" and res.r2 == pytest.approx(0.9898, abs=1e-4) and res.usable
    assert pk.form == "tanh" and pk.r2 == pytest.approx(0.9984, abs=1e-4) and pk.usable
    # the fitted law against Table 2 at each R_n: within 1 deg (residual), 1 deg (peak)
    for rn, deg in reference.points("phi_res_deg"):
        assert math.degrees(math.atan(res(rn))) == pytest.approx(deg, abs=1.0)
    for rn, deg in reference.points("phi_peak_deg"):
        assert math.degrees(math.atan(pk(rn))) == pytest.approx(deg, abs=1.0)
    for key in ("phi_res_deg", "phi_peak_deg"):
        p = reference.points(key, "spheres")
        t = np.tan(np.radians([v for _, v in p]))
        law = fit_friction(Points("phi_w", np.array([r for r, _ in p]), t), CANDS)
        assert law.r2 > 0.9, (key, law.form, law.r2)


def test_points_from_stats_results_in_tan_and_errors_propagated():
    class S:                                        # the two InterfaceStats fields it reads
        def __init__(self, rn, res, pk, err):
            self.Rn, self._v, self._e = rn, {"phi_res_deg": res, "phi_peak_deg": pk}, err

        def value(self, k):
            return self._v.get(k)

        def err(self, k):
            return self._e

    pts = friction_points([S(0.1, 20.0, 25.0, 0.5), S(0.5, 30.0, 40.0, 0.5)])
    assert pts["phi_w"].value.tolist() == pytest.approx([math.tan(math.radians(20)),
                                                         math.tan(math.radians(30))])
    assert pts["phi_w_peak"].value[1] == pytest.approx(math.tan(math.radians(40)))
    assert pts["phi_w"].err[0] == pytest.approx(math.radians(0.5) / math.cos(math.radians(20)) ** 2)
    with pytest.raises(LawsError, match="phi_res_deg_err"):
        friction_points([S(0.1, 20.0, 25.0, 0.5), S(0.5, 30.0, 40.0, None)])


def test_friction_points_take_the_bottom_wall_friction_where_every_run_has_it():
    """Box mode: the FE's wall is the bottom wall, so tan phi_w is fitted to
    atan(T_bottom/N_bottom), not to atan(T/N_top) (inflated by N_bottom/N_top in a short box);
    one run without it (a stats.json of before the bottom-wall figures): phi_w for all."""
    class S:
        def __init__(self, rn, v):
            self.Rn, self._v = rn, v

        def value(self, k):
            return self._v.get(k)

        def err(self, k):
            return None

    box = {"phi_res_deg": 42.0, "phi_peak_deg": 63.0,
           "phi_bottom_res_deg": 36.0, "phi_bottom_peak_deg": 49.0}
    pts = friction_points([S(1.0, box), S(0.5, dict(box, phi_bottom_res_deg=35.0))])
    assert pts["phi_w"].source == "phi_bottom_res_deg"
    assert pts["phi_w_peak"].source == "phi_bottom_peak_deg"
    assert pts["phi_w"].value.tolist() == pytest.approx([math.tan(math.radians(36)),
                                                         math.tan(math.radians(35))])
    assert pts["phi_w_peak"].value[0] == pytest.approx(math.tan(math.radians(49)))
    old = {"phi_res_deg": 30.0, "phi_peak_deg": 40.0}
    pts = friction_points([S(1.0, box), S(0.5, old)])
    assert pts["phi_w"].source == "phi_res_deg"
    assert pts["phi_w"].value.tolist() == pytest.approx([math.tan(math.radians(42)),
                                                         math.tan(math.radians(30))])
    laws = fit_points({**{q: Points(q, np.array([0.01, 0.1, 0.5]), np.array(v))
                          for q, v in (("A", [0.005, 0.05, 0.25]), ("B", [0.99, 0.9, 0.5]),
                                       ("C", [100.0, 10.0, 2.0]))},
                       **friction_points([S(1.0, box), S(0.5, box), S(0.1, box)])})
    assert laws.provenance["friction_source"] == {"phi_w": "phi_bottom_res_deg",
                                                  "phi_w_peak": "phi_bottom_peak_deg"}


# ---- laws.json -----------------------------------------------------------------------
def test_laws_json_with_and_without_the_friction_law(tmp_path):
    laws = fit_paper()
    p = tmp_path / "laws.json"
    laws.write(p)
    data = json.loads(p.read_text())
    assert data["schema_version"] == 2 and data["phi_w"]["form"] == "ramp"
    back = Laws.read(p)
    assert back.to_dict() == data and back.phi_w.usable is True
    assert back.evaluate(0.01)["phi_w_deg"] == pytest.approx(laws.phi_w_deg(0.01), rel=1e-15)
    for q in ("phi_w", "phi_w_peak"):               # a version-2 file without the optional keys
        del data[q]
    (tmp_path / "old.json").write_text(json.dumps(data))
    old = Laws.read(tmp_path / "old.json")
    assert old.phi_w is None and old.phi_w_peak is None and old.unusable(("A", "phi_w")) == []
    assert old.evaluate(0.3)["phi_w_deg"] is None and old.A == back.A
    assert "phi_w" not in old.to_dict()
    assert Laws.paper().phi_w is None                # the paper proposes no friction law
    data["phi_w"] = {"form": "cosine", "params": {}, "Rn_range": [0, 1]}
    (tmp_path / "bad.json").write_text(json.dumps(data))
    with pytest.raises(LawsError, match="field 'phi_w.form'"):
        Laws.read(tmp_path / "bad.json")


# ---- the FE applies it ---------------------------------------------------------------
def _law(q, form, params, usable=True, problems=()):
    return Law(q, form, params, {k: None for k in params}, (0.0, 2.0), "all" if
               q.startswith("phi") else "interface", 0.75, n_points=7, r2=0.99,
               usable=usable, problems=tuple(problems))


def _laws_file(tmp_path, name="laws.json", **friction):
    """A = 0, B = 1 - 100 R_n (B = 0 at R_n = 0.01: a rigid anchor, so the wall reaches its
    limit at once, docs/cosserat.md §5.1), C = 1/R_n, tan phi_w = tan 18 deg."""
    laws = Laws(A=_law("A", "linear", {"a": 0.0}), B=_law("B", "linear", {"b": 100.0}),
                C=_law("C", "inverse", {"c": 1.0}),
                phi_w=friction.get("phi_w", _law("phi_w", "ramp", {"t0": TAN18, "t1": TAN18})))
    laws.write(tmp_path / name)
    return str(tmp_path / name)


FE = dict(rn=0.01, material="plastic", height=4e-3, u_max=3e-4, save_every=1e-4)


def test_fe_wall_limit_from_the_law_reaches_tau_sigma_n_tan_18(tmp_path):
    laws = _laws_file(tmp_path)
    assert Laws.read(laws).evaluate(0.01)["phi_w_deg"] == pytest.approx(18.0, rel=1e-14)
    status, res, mode = run_layer_case(LayerCase(bc="kinematic", laws=laws, **FE), tmp_path / "k")
    assert status == "converged" and mode == "kinematic" and res["B"] == 0.0
    r = json.loads((tmp_path / "k" / "result.json").read_text())
    assert r["laws"]["friction"] == {"phi_w_deg": pytest.approx(18.0, rel=1e-14), "from": "law",
                                     "phi_w_peak_deg": None, "slip_soft": None}
    assert r["wall_friction"]["tan_phi_w"] == pytest.approx(TAN18, rel=1e-14)
    h = r["history"]
    slip = [i for i, s in enumerate(h["wall_state"]) if s == "slip"]
    assert slip and slip[-1] == len(h["U"]) - 1                 # reaches the limit and stays
    for i in slip:
        assert h["tau"][i] == pytest.approx(FE.get("sigma_n", 100e3) * TAN18, rel=1e-2)
        assert h["u_w"][i] > 0.0                                  # slips although B = 0
    # an explicit --phi-w wins over the law
    run_layer_case(LayerCase(bc="kinematic", laws=laws, phi_w_deg=25.0, **FE), tmp_path / "e")
    e = json.loads((tmp_path / "e" / "result.json").read_text())
    assert e["laws"]["friction"] == {"phi_w_deg": 25.0, "from": "--phi-w",
                                     "phi_w_peak_deg": None, "slip_soft": None}
    assert e["wall_friction"]["tan_phi_w"] == pytest.approx(math.tan(math.radians(25.0)))


def test_unusable_friction_law_is_refused_only_where_it_is_applied(tmp_path):
    bad = _law("phi_w", "ramp", {"t0": 0.3, "t1": 0.6}, usable=False,
               problems=["R² = -0.5 < 0: explains less than the mean of its 7 points"])
    laws = _laws_file(tmp_path, phi_w=bad)
    for bc in ("kinematic", "static"):
        with pytest.raises(UnusableLawError, match="law phi_w is not usable") as exc:
            run_layer_case(LayerCase(bc=bc, laws=laws, **FE), tmp_path / bc)
        assert exc.value.problems == {"phi_w": bad.problems}
        assert not (tmp_path / bc).exists()                      # refused before writing
    laws_values(laws, 0.01, "fixed")                              # fixed: no limit applied
    laws_values(laws, 1.0, "kinematic")                           # fully rough: fixed
    laws_values(laws, 0.01, "kinematic", friction=False)          # an explicit --phi-w
    notes = []
    laws_values(laws, 0.01, "kinematic", allow_unusable=True, note=notes.append)
    assert "applied anyway" in notes[0]


def test_layer_case_stamp_unchanged_without_an_explicit_phi_w():
    assert "phi_w_deg" not in LayerCase(rn=0.5).to_dict()
    assert LayerCase(rn=0.5, phi_w_deg=20.0).to_dict()["phi_w_deg"] == 20.0


def test_pipeline_fe_stage_applies_the_fitted_friction_law(tmp_path):
    """The pipeline's FE stage goes through run_layer_case: a fitted phi_w is its wall limit."""
    from bridge.pipeline import run_pipeline
    from test_pipeline import never, synthetic

    out, s = synthetic(tmp_path)                     # spheres, R_n = 1, 0.5, 0.25
    summ = run_pipeline(s, log=lambda *a: None, dem_runner=never)
    assert summ.failed == 0
    laws = Laws.read(out / "laws_spheres.json")
    assert laws.phi_w is not None and laws.phi_w.form == "ramp" and laws.phi_w.usable
    for rn in (0.5, 0.25):
        r = json.loads((out / "fe" / f"spheres_rn{rn:g}_kinematic" / "result.json").read_text())
        phi = laws.phi_w_deg(rn)
        # and the peak law's value weakening to it over the default 0.15 d50 of wall slip
        peak = math.degrees(math.atan(laws.law("phi_w_peak")(rn)))
        assert r["laws"]["friction"] == {"phi_w_deg": pytest.approx(phi, rel=1e-14),
                                         "from": "law", "phi_w_peak_deg": pytest.approx(peak),
                                         "slip_soft": pytest.approx(0.15 * 0.5e-3)}
        assert r["wall_friction"]["tan_phi_w"] == pytest.approx(math.tan(math.radians(phi)))
        assert r["wall_friction"]["phi_w_peak_deg"] == pytest.approx(peak)
    f = json.loads((out / "fe" / "spheres_rn1_fixed" / "result.json").read_text())
    assert f["laws"]["friction"] == {"phi_w_deg": None, "from": "fixed wall",
                                     "phi_w_peak_deg": None, "slip_soft": None}
    assert "wall_friction" not in f
