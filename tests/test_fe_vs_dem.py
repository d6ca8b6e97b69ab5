"""benchmarks/fe_vs_dem.py and the report's FE-vs-DEM rows (issue 18, item 3): synthetic
pipeline folders with known numbers -> the table's values and the exit status (0 within the
tolerances, 1 outside, 2 bad input).

The DEM run folders come from test_report.write_dem_case with their results set here; the FE
result.json is written with a piecewise-linear phi_w(U), so that the FE's mean over the DEM's
residual window (trapezoids, exact for a linear piece) and its wall slip and rotation at the
DEM's u_x are known in closed form.
"""
from __future__ import annotations

import json

import pytest

from bridge.report import collect, table_fe, write_report
from script_loader import load_script
from test_report import D50, write_dem_case

U_MAX = 7e-3
WINDOW = (6e-3, 7e-3)
#: the FE history: U every 0.5 mm; phi_w 0 -> 38 -> 40 (peak at 1 mm), down to 30 at 6 mm,
#: then linear to 32 at 7 mm, so its mean over the window 6-7 mm is 31 exactly
U = [0.5e-3 * k for k in range(15)]
PHI = [0.0, 38.0, 40.0] + [40.0 - 10.0 * (u - 1e-3) / 5e-3 for u in U[3:13]] + [31.0, 32.0]
B_FE, A_FE = 0.4, 0.1            # u_w = B U, omega_w = A u_w / d50


def _bench():
    return load_script("benchmarks", "fe_vs_dem")


def dem(root, rn, *, phi_peak=38.5, phi_res=32.0, t_s=10.0, **results):
    """A DEM run whose stats.json has these results and the residual window 6-7 mm."""
    folder = write_dem_case(root / "dem", "spheres", rn, u_max=U_MAX, residual=WINDOW)
    p = folder / "stats.json"
    st = json.loads(p.read_text())
    st["config"]["resolved"] = {"residual": list(WINDOW)}
    st["results"].update({"phi_peak_deg": phi_peak, "phi_res_deg": phi_res, "t_s_d50": t_s,
                          "u_x": U_MAX, "slip_u": 2.5e-3, "omega": 0.5, "zone_attached": True,
                          **results})
    p.write_text(json.dumps(st))
    return folder


def fe(root, rn, mode="kinematic", *, t_s=12.0, status="converged", phi_shift=0.0, b=B_FE):
    folder = root / "fe" / f"spheres_rn{rn:g}_{mode}"
    folder.mkdir(parents=True, exist_ok=True)
    phi = [p + phi_shift for p in PHI]
    u_w = [b * u for u in U] if mode != "fixed" else [0.0] * len(U)
    om = [A_FE * w / D50 for w in u_w]
    res = {"schema": "dembc.fe_result", "schema_version": 1, "status": status,
           "wall_mode": mode, "A": A_FE, "B": B_FE, "C": 2.0,
           "parameters": {"U_max": U_MAX, "H": 10e-3, "d50": D50},
           "history": {"U": U, "phi_w_deg": phi, "u_w": u_w, "omega_w": om},
           "phi_w_peak_deg": max(phi), "phi_w_res_deg": phi[-1], "eps_v_res": 0.01,
           "t_s_d50": t_s, "implied": {"u_w": u_w[-1], "omega_w": om[-1]},
           "material_source": {"name": "S0", "path": None, "sha256": None},
           "laws": {"source": "paper eqs 7-9"}}
    (folder / "result.json").write_text(json.dumps(res))
    return folder


def run(capsys, out):
    rc = _bench().main([str(out)])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


@pytest.mark.figures
def test_known_numbers_within_the_tolerances_exit_0(tmp_path, capsys):
    out = tmp_path / "out"
    dem(out, 0.5)
    fe(out, 0.5)
    row, = table_fe(collect(out))
    assert row["phi_peak_deg"] == {"fe": 40.0, "dem": 38.5, "diff": pytest.approx(1.5)}
    # the FE's mean over the DEM's window 6-7 mm: (30 + 31)/2 * 0.5 + (31 + 32)/2 * 0.5 = 31
    assert row["phi_res_deg"]["fe"] == pytest.approx(31.0, abs=1e-12)
    assert row["phi_res_deg"]["fe_from"] == "window" and row["phi_res_deg"]["fe_end"] == 32.0
    assert row["phi_res_deg"]["diff"] == pytest.approx(-1.0, abs=1e-12)
    # slip and rotation at the DEM's u_x = 7 mm: u_w = 0.4 * 7 mm, omega = 0.1 u_w / d50
    assert row["u_w"] == {"fe": pytest.approx(2.8e-3), "dem": 2.5e-3,
                          "diff": pytest.approx(0.3e-3)}
    assert row["omega_w"]["fe"] == pytest.approx(0.1 * 2.8e-3 / D50) and row["omega_w"]["dem"] == 0.5
    ck = row["check"]
    assert ck["ok"] and ck["phi_peak"]["ok"] and ck["phi_res"]["ok"] and ck["t_s"]["ok"]
    assert ck["t_s"]["why"] == "FE/DEM − 1 = +20%"                       # 12 against 10
    rc, printed, err = run(capsys, out)
    assert rc == 0 and not err
    line = next(ln for ln in printed.splitlines() if ln.split()[:3] == ["spheres", "0.5", "kinematic"])
    assert line.split() == ["spheres", "0.5", "kinematic", "40.0", "38.5", "+1.5", "ok", "31.0",
                            "32.0", "-1.0", "ok", "12.0", "10.0", "ok", "2.800", "2.500",
                            "0.56", "0.5", "pass"]
    assert "1 of 1 FE case(s) within the tolerances" in printed
    # the report shows the same row
    write_report(out)
    md = (out / "report.md").read_text()
    assert "| spheres | 0.5 | kinematic | 40.0 | 38.5 | +1.5 | ✓ | 31.0 | 32.0 | -1.0 | ✓ | 12.0 | " \
           "10.0 | ✓ | 2.800 | 2.500 | 0.56 | 0.5 | pass |" in md
    assert (out / "report" / "fig_fe_dem_spheres.png").is_file()


def test_box_mode_dem_friction_is_the_bottom_wall_friction(tmp_path):
    """A box run has atan(T/N_top) inflated by N_bottom/N_top; the FE's wall is the bottom
    wall, so its phi_w is compared with atan(T_bottom/N_bottom) (bridge.wall_friction)."""
    out = tmp_path / "out"
    dem(out, 0.5, phi_peak=48.0, phi_res=40.0, phi_bottom_peak_deg=38.5,
        phi_bottom_res_deg=32.0)
    fe(out, 0.5)
    row, = table_fe(collect(out))
    assert row["phi_peak_deg"]["dem"] == 38.5 and row["phi_res_deg"]["dem"] == 32.0
    assert row["phi_res_deg"]["dem_key"] == "phi_bottom_res_deg"
    assert row["check"]["ok"]


@pytest.mark.parametrize("dem_kw, fe_kw, failed", [
    (dict(phi_peak=36.9), {}, ["phi_peak"]),                  # FE 40 - 36.9 = 3.1 > 3
    (dict(phi_peak=37.1), {}, []),                            # 2.9
    (dict(phi_res=33.1), {}, ["phi_res"]),                    # 31 - 33.1 = -2.1
    (dict(phi_res=32.9), {}, []),                             # -1.9
    ({}, dict(t_s=13.5), ["t_s"]),                            # +35 % at R_n = 0.5
    ({}, dict(t_s=7.5), []),                                  # -25 %: within
    ({}, dict(status="not_converged"), ["FE not_converged"]),
])
def test_each_tolerance_exit_1_outside(tmp_path, capsys, dem_kw, fe_kw, failed):
    out = tmp_path / "out"
    dem(out, 0.5, **dem_kw)
    fe(out, 0.5, **fe_kw)
    row, = table_fe(collect(out))
    assert row["check"]["failed"] == failed
    rc, printed, _ = run(capsys, out)
    assert rc == (1 if failed else 0)
    assert ("FAIL: " + ", ".join(failed)) in printed if failed else " pass" in printed


@pytest.mark.parametrize("rn, mode, dem_kw, fe_t_s, ok, rule", [
    # a thin DEM zone (<= 2 d50, any R_n): the FE's must stay <= 3 d50
    (0.01, "kinematic", dict(t_s=1.5), 2.9, True, "thin DEM zone"),
    (0.01, "kinematic", dict(t_s=1.5), 3.2, False, "thin DEM zone"),
    # below R_n = 0.25 a thick DEM zone is not judged
    (0.1, "kinematic", dict(t_s=5.0), 20.0, None, "not judged"),
    # a detached DEM zone (t_s null): not judged; an older stats.json says zone_attached
    (0.5, "kinematic", dict(t_s=None, zone_attached=False, zone_state="detached"), 3.0, None,
     "not judged"),
    (0.5, "kinematic", dict(t_s=None, zone_attached=False), 3.0, None, "not judged"),
    # the DEM slides on the wall as a block (t_s null, B >= 0.95): the FE zone must be thin
    (0.01, "kinematic", dict(t_s=None, zone_attached=False, zone_state="sliding"), 2.5, True,
     "DEM slides on the wall"),
    (0.01, "kinematic", dict(t_s=None, zone_attached=False, zone_state="sliding"), 4.0, False,
     "DEM slides on the wall"),
    # the zone reaches the top: the DEM's t_s is a lower bound, the FE must reach 70 % of it
    (1.0, "fixed", dict(t_s=None, t_s_min_d50=20.0), 15.0, True, "DEM ≥ 20.0 d50"),
    (1.0, "fixed", dict(t_s=None, t_s_min_d50=20.0), 13.0, False, "DEM ≥ 20.0 d50"),
])
def test_the_t_s_rules(tmp_path, capsys, rn, mode, dem_kw, fe_t_s, ok, rule):
    out = tmp_path / "out"
    dem(out, rn, **dem_kw)
    fe(out, rn, mode, t_s=fe_t_s)
    row, = table_fe(collect(out))
    t = row["check"]["t_s"]
    assert t["ok"] is ok and t["rule"].startswith(rule), t
    rc, printed, _ = run(capsys, out)
    assert rc == (1 if ok is False else 0)
    if dem_kw.get("t_s_min_d50"):
        assert ">=20.0" in printed
    if dem_kw.get("zone_attached") is False:
        assert dem_kw.get("zone_state", "detached") in printed


@pytest.mark.parametrize("dem_kw, fe_b, ok, why", [
    # both slide as a block (B >= 0.95 by the DEM's rule): no zone in either, whatever the
    # decay length of the FE's small wall rotation (its omega-rule value 16.8 d50 here)
    (dict(t_s=None, zone_attached=False, zone_state="sliding"), 0.96, True, "the FE slides"),
    (dict(t_s=None, zone_attached=False, zone_state="sliding"), 0.94, False, "FE 16.80 > 3"),
    # a thin DEM zone and a sliding FE: both thin
    (dict(t_s=1.5), 0.99, True, "the FE slides"),
])
def test_a_sliding_fe_layer_has_no_zone_by_the_dems_rule(tmp_path, capsys, dem_kw, fe_b, ok, why):
    out = tmp_path / "out"
    dem(out, 0.01, **dem_kw)
    fe(out, 0.01, t_s=16.8, b=fe_b)
    row, = table_fe(collect(out))
    ts = row["t_s_d50"]
    # u_w = b U at the DEM's u_x = U_MAX: fe_B = b exactly
    assert ts["fe_B"] == pytest.approx(fe_b, rel=1e-12)
    assert ts["fe_zone"] == ("sliding" if fe_b >= 0.95 else None)
    t = row["check"]["t_s"]
    assert t["ok"] is ok and why in t["why"], t
    rc, printed, _ = run(capsys, out)
    assert rc == (0 if ok else 1)
    line = next(ln for ln in printed.splitlines() if ln.split()[:1] == ["spheres"])
    assert line.split()[11] == ("sliding" if fe_b >= 0.95 else "16.8")   # the FE t_s column


def test_a_sliding_fe_layer_fails_where_the_dem_has_a_zone(tmp_path):
    out = tmp_path / "out"
    dem(out, 0.5, t_s=8.0)
    fe(out, 0.5, t_s=8.0, b=0.97)           # the omega-rule value would pass; the zone is not there
    row, = table_fe(collect(out))
    t = row["check"]["t_s"]
    assert t["ok"] is False and "slides" in t["why"], t


def test_a_dem_rn_without_an_fe_case_fails(tmp_path, capsys):
    out = tmp_path / "out"
    dem(out, 0.5)
    dem(out, 0.25)
    fe(out, 0.5)
    rc, printed, _ = run(capsys, out)
    assert rc == 1 and "0.25  FAIL: a DEM run and no FE case at this R_n" in printed
    assert "1 of 1 FE case(s) within the tolerances; 1 DEM R_n without an FE case" in printed


def _broken(out, kind):
    dem(out, 0.5)
    fe(out, 0.5)
    st = out / "dem" / "spheres_rn0.5" / "stats.json"
    res = out / "fe" / "spheres_rn0.5_kinematic" / "result.json"
    if kind == "no_folder":
        return out / "nope", "no such folder"
    if kind == "no_dem":
        import shutil

        shutil.rmtree(out / "dem")
        return out, "no finished DEM run"
    if kind == "no_fe":
        import shutil

        shutil.rmtree(out / "fe")
        return out, "no FE layer"
    if kind == "stats_json":
        st.write_text("{not json")
        return out, "stats.json"
    if kind == "stats_contract":
        d = json.loads(st.read_text())
        d["results"]["eps_v_res"] = 3.0               # a percentage where a fraction belongs
        st.write_text(json.dumps(d))
        return out, "results.eps_v_res"
    if kind == "result_json":
        res.write_text("[1, 2")
        return out, "result.json"
    if kind == "result_schema":
        d = json.loads(res.read_text())
        d["schema"] = "dembc.interface_stats"
        res.write_text(json.dumps(d))
        return out, "schema 'dembc.interface_stats', expected 'dembc.fe_result'"
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["no_folder", "no_dem", "no_fe", "stats_json",
                                  "stats_contract", "result_json", "result_schema"])
def test_bad_input_exit_2_one_line_nothing_written(tmp_path, capsys, kind):
    out, words = _broken(tmp_path / "out", kind)
    before = sorted(p for p in tmp_path.rglob("*"))
    rc, printed, err = run(capsys, out)
    assert rc == 2 and not printed
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fe_vs_dem: error:") and words in lines[0], lines
    assert sorted(p for p in tmp_path.rglob("*")) == before


def test_usage_exit_2(capsys):
    assert _bench().main([]) == 2 and "usage" in capsys.readouterr().err
