"""benchmarks/box_acceptance.py: issue 17's acceptance over a box sweep, on synthetic runs
whose values are the paper's (every check holds) and then moved past one tolerance."""
import json
import shutil

import pytest

from bridge import reference as ref
from script_loader import load_script
from test_report import write_dem_case

SEEDS = (1, 2, 3)


def _bench():
    return load_script("benchmarks", "box_acceptance")


def sweep(tmp_path, change=None):
    """Spheres at the 7 R_n of Table 2, 3 seeds, a 16 mm box: bottom-wall friction = Table 2,
    atan(T/N_top) 10 deg above it, B and t_s the paper's (clumps), A = 0.45 R_n, C = 0.6/R_n."""
    out = tmp_path / "sweep"
    for rn in ref.RN:
        for seed in SEEDS:
            f = write_dem_case(tmp_path / f"w{seed}", "spheres", rn, seed=seed,
                               preset_box=(16e-3, 3e-3, 10e-3))
            st = json.loads((f / "stats.json").read_text())
            pk, res = ref.value("phi_peak_deg", rn, "spheres"), ref.value("phi_res_deg", rn, "spheres")
            st["config"]["mode"] = "box"
            st["results"].update({
                "phi_bottom_peak_deg": pk, "phi_bottom_res_deg": res,
                "phi_peak_deg": pk + 10.0, "phi_res_deg": res + 10.0,
                "B": ref.value("B", rn, "clumps"), "t_s_d50": ref.value("t_s_d50", rn, "clumps"),
                "zone_state": "attached", "A": 0.45 * rn, "A_raw": 0.45 * rn, "C": 0.6 / rn})
            if change:
                change(rn, seed, st["results"])
            (f / "stats.json").write_text(json.dumps(st))
            out.mkdir(exist_ok=True)
            shutil.move(str(f), str(out / f"spheres_rn{rn:g}_seed{seed}"))
    return out


def run(capsys, out, *extra):
    rc = _bench().main([str(out), *extra])
    return rc, capsys.readouterr()


def test_the_paper_s_values_pass_and_the_bottom_wall_friction_is_judged(tmp_path, capsys):
    out = sweep(tmp_path)
    rc, cap = run(capsys, out, "--json", str(out / "acc.json"))
    assert rc == 0, cap.out
    assert "bottom-wall friction (box 16 mm < the paper's 100 mm" in cap.out
    data = json.loads((out / "acc.json").read_text())
    assert data["all_pass"] is True
    names = [c["check"] for c in data["checks"]["spheres"]]
    assert "R_n 1: phi_bottom_res_deg within ±3° of Table 2's φ_res" in names
    a = next(c for c in data["checks"]["spheres"] if c["check"].startswith("A = a R_n"))
    assert a["measured"].startswith("a = 0.450")          # A = 0.45 R_n exactly


@pytest.mark.parametrize("change, failed", [
    # 3.5 deg above Table 2 in every seed: outside +-3 deg
    (lambda rn, s, r: r.update(phi_bottom_res_deg=r["phi_bottom_res_deg"] + 3.5) if rn == 0.5
     else None, "R_n 0.5: phi_bottom_res_deg within ±3° of Table 2's φ_res"),
    (lambda rn, s, r: r.update(B=r["B"] + 0.11) if rn == 0.25 else None,
     "R_n 0.25: B within ±0.1 of the paper's (clumps)"),
    (lambda rn, s, r: r.update(t_s_d50=11 * 0.69) if rn == 1.0 else None,   # -31 %
     "R_n 1: t_s within ±30% of 11 d50"),
    (lambda rn, s, r: r.update(zone_state="detached", t_s_d50=None) if rn == 0.75 else None,
     ["R_n 0.75: t_s within ±30% of 10 d50", "R_n 0.75: zone attached to the wall"]),
    (lambda rn, s, r: r.update(A=0.25 * rn, A_raw=0.25 * rn), "A = a R_n: a in [0.3, 0.65]"),
    (lambda rn, s, r: r.update(C=0.19 / rn) if rn <= 0.01 else None,      # 19 < 40/2
     "R_n 0.01: C within ×2 of the paper's 40"),
    (lambda rn, s, r: r.update(C=100.0) if rn == 0.25 else None,
     "C decreasing with R_n below 0.75"),
])
def test_each_tolerance_fails_past_it(tmp_path, capsys, change, failed):
    rc, cap = run(capsys, sweep(tmp_path, change))
    assert rc == 1
    fails = [ln.strip() for ln in cap.out.splitlines() if ln.strip().startswith("FAIL")]
    want = failed if isinstance(failed, list) else [failed]
    assert len(fails) == len(want), cap.out
    assert all(f.startswith(f"FAIL  {w}: ") for f, w in zip(fails, want)), cap.out


def test_too_few_seeds_and_missing_rn_fail(tmp_path, capsys):
    out = sweep(tmp_path)
    shutil.rmtree(out / "spheres_rn0.1_seed3")
    for s in SEEDS:
        shutil.rmtree(out / f"spheres_rn2_seed{s}")
    rc, cap = run(capsys, out)
    assert rc == 1
    assert "FAIL  every R_n of Table 2 run: missing 2" in cap.out
    assert "FAIL  at least 3 seeds per case: R_n 0.1: 2" in cap.out


def test_bad_input_exit_2(tmp_path, capsys):
    rc, cap = run(capsys, tmp_path / "nope")
    assert rc == 2 and "no such folder" in cap.err
    (tmp_path / "empty").mkdir()
    rc, cap = run(capsys, tmp_path / "empty")
    assert rc == 2 and "no finished runs" in cap.err


def test_every_reading_of_C_is_judged_and_the_ones_that_reproduce_the_paper_are_named(
        tmp_path, capsys):
    # sum.total.grain = 0.6/R_n: decreasing, 6 at 0.1 and 60 at 0.01 (paper, spheres: 7
    # and 40; within x2); abs.force.grain flat at 2: not decreasing, and 2 is outside x2
    def readings(rn, s, r):
        r["C_readings"] = {"sum.total.grain": 0.6 / rn, "abs.force.grain": 2.0}
    out = sweep(tmp_path, readings)
    rc, cap = run(capsys, out, "--json", str(out / "acc.json"))
    assert rc == 0, cap.out
    assert "| abs.force.grain |" in cap.out and "not decreasing; 2 at R_n 0.1; 2 at R_n 0.01 |" in cap.out
    c = json.loads((out / "acc.json").read_text())["checks"]["spheres"][-1]
    assert c["check"] == "C: some reading of the paper's m' reproduces its C(R_n)"
    assert c["pass"] is True and c["measured"] == "sum.total.grain"


def test_no_reading_of_C_reproducing_the_paper_fails(tmp_path, capsys):
    # C rising with R_n: not decreasing, and 2.1 / 2.01 are outside x2 of 7 and 40
    out = sweep(tmp_path, lambda rn, s, r: r.update(C_readings={"abs.force.grain": 2.0 + rn}))
    rc, cap = run(capsys, out)
    assert rc == 1
    assert ("FAIL  C: some reading of the paper's m' reproduces its C(R_n): none of 1 "
            "(1 not decreasing below R_n 0.75)") in cap.out


def test_A_judged_in_another_omega_reading(tmp_path, capsys):
    """Runs whose accumulated A is 2 x 0.45 R_n (slope 0.9, outside the band) and whose
    rotvec A is 0.45 R_n: the slope check fails by default and holds with --omega-reading
    rotvec; a sweep without that reading is refused (exit 2)."""
    def readings(rn, seed, r):
        d50 = 0.5e-3
        r.update(A=0.9 * rn, A_raw=0.9 * rn, omega_reading="accumulated")
        om = {k: f * rn * r["slip_u"] / d50 for k, f in
              (("accumulated", 0.9), ("rotvec", 0.45), ("yade_rot", 0.02))}
        r["omega_readings"] = om
        r["A_readings"] = {k: v * d50 / r["slip_u"] if r["slip_u"] else None
                           for k, v in om.items()}

    out = sweep(tmp_path, readings)
    slope = lambda data: next(c for c in data["checks"]["spheres"]
                              if c["check"].startswith("A = a R_n"))
    rc, cap = run(capsys, out, "--json", str(out / "acc.json"))
    got = slope(json.loads((out / "acc.json").read_text()))
    assert rc == 1 and not got["pass"] and got["measured"].startswith("a = 0.900")
    rc, cap = run(capsys, out, "--json", str(out / "rot.json"), "--omega-reading", "rotvec")
    got = slope(json.loads((out / "rot.json").read_text()))
    assert rc == 0, cap.out
    assert got["pass"] and got["measured"].startswith("a = 0.450")
    plain = sweep(tmp_path / "plain")
    rc, cap = run(capsys, plain, "--omega-reading", "rotvec")
    assert rc == 2 and "no 'rotvec' reading of omega" in cap.err
