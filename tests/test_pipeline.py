"""`dembc pipeline`: stages, skipping, resuming, the laws handed to the FE, bad input.

Most tests write synthetic DEM run folders (test_report.write_dem_case) so that the DEM
stage is skipped; the FE layers are real (the tiny preset's 4 mm layer sheared 0.6 mm:
about a second each).  One test runs two real tiny DEM cases in the worker pool, kills the
pipeline in the middle and reruns it.  These tests are about the DEM, fit and FE stages and
use the generic FE material (``fe_material="S0"``: no triax, no calibration); the triax and
calibrate stages and the default calibrated material are tests/test_pipeline_triax.py's.
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bridge.cli import main
from bridge.laws import Laws
from bridge.pipeline import (DEFAULTS, PAPER_RN, check_and_record_settings, make_settings,
                             run_pipeline)
from test_report import write_dem_case

# the DEM kernels compiled once for the whole run (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("dem_kernels_compiled")

#: synthetic cases shaped like the tiny preset (box, displacement, residual window)
TINY = dict(preset_box=(4e-3, 3e-3, 4e-3), u_max=6e-4, residual=(4e-4, 6e-4))


def never(*a):
    raise AssertionError(f"the DEM stage should have been skipped, it ran {a[:2]}")


def synthetic(tmp_path, rns=(1.0, 0.5, 0.25), model="spheres", fe_material="S0"):
    """Synthetic tiny DEM folders of ``model`` at ``rns`` under tmp_path/out/dem and the
    settings of a pipeline over them (the generic FE material S0 unless told)."""
    out = tmp_path / "out"
    for rn in rns:
        write_dem_case(out / "dem", model, rn, **TINY)
    s = make_settings(out, preset="tiny", rns=rns, models=(model,), overrides={"threads": 1},
                      fe_material=fe_material)
    return out, s


def mtimes(root: Path) -> dict:
    return {str(p): p.stat().st_mtime_ns for p in root.rglob("*") if p.is_file()}


def test_defaults_per_preset_and_the_paper_sweep():
    assert PAPER_RN == (2.0, 1.0, 0.75, 0.5, 0.25, 0.1, 0.01)
    from bridge import reference

    assert PAPER_RN == reference.RN
    assert DEFAULTS["paper"] == {"rn": PAPER_RN, "models": ("clumps", "spheres")}
    q = make_settings("unused", preset="quick")
    assert q.models == ("spheres",) and q.rns == (1.0, 0.5, 0.25, 0.01)
    assert sum(r < 0.75 for r in q.rns) >= 3          # enough interface runs to fit A, B, C
    p = make_settings("unused", preset="paper")
    assert p.models == ("clumps", "spheres") and p.rns == PAPER_RN


@pytest.mark.figures
def test_fit_fe_report_from_run_folders_then_a_rerun_touches_nothing(tmp_path):
    out, s = synthetic(tmp_path)
    log = []
    summ = run_pipeline(s, log=log.append, dem_runner=never)
    assert summ.failed == 0 and summ.report == "ran"
    # the laws: synthetic A = 0.9 Rn, B = 1 - 1.3 Rn at R_n = 0.5, 0.25 (interface runs)
    laws = Laws.read(out / "laws_spheres.json")
    assert laws.A.params["a"] == pytest.approx(0.9, rel=1e-9)
    assert laws.B.params["b"] == pytest.approx(1.3, rel=1e-9)
    assert laws.C.params["c"] == pytest.approx(0.8, rel=1e-9)
    assert json.loads((out / "fit_spheres.json").read_text())["status"] == "fitted"
    # the FE got those laws (kinematic below R_crit, fixed above) and the tiny preset's layer
    k = json.loads((out / "fe" / "spheres_rn0.5_kinematic" / "result.json").read_text())
    assert k["wall_mode"] == "kinematic" and k["status"] == "converged"
    assert k["A"] == pytest.approx(0.45, rel=1e-9) and k["B"] == pytest.approx(0.35, rel=1e-9)
    # the fitted wall friction caps the wall stress: the wall follows u_w = B U until it slips
    # at the cap, then runs ahead of B U; the cap weakens from sigma_n tan(phi_w,peak) to
    # sigma_n tan(phi_w) with the accumulated slip (docs/cosserat.md 5.1)
    fr, wf = k["laws"]["friction"], k["wall_friction"]
    assert fr["from"] == "law" and wf["tan_phi_w"] == pytest.approx(
        math.tan(math.radians(fr["phi_w_deg"])), rel=1e-12)
    assert wf["tan_phi_w_peak"] == pytest.approx(math.tan(math.radians(fr["phi_w_peak_deg"])),
                                                 rel=1e-12)
    assert wf["first_slip_U"] > 0 and k["implied"]["B"] > 0.35        # slipped ahead of B U
    for st in wf["saved"]:
        if st["state"] == "slip":                                      # at the cap: 1e-6
            assert (wf["tan_phi_w"] * (1 - 1e-6) <= st["tau_over_sigma_n"]
                    <= wf["tan_phi_w_peak"] * (1 + 1e-6))
    t_r, t_p, sn = wf["tan_phi_w"], wf["tan_phi_w_peak"], wf["tau_res"] / wf["tan_phi_w"]
    assert wf["cap_end"] == pytest.approx(
        sn * (t_r + (t_p - t_r) * math.exp(-wf["accumulated_slip"] / wf["slip_soft"])), rel=1e-12)
    assert k["implied"]["A"] == pytest.approx(0.45, rel=1e-9)          # omega_w = A u_w/d50
    assert k["parameters"]["H"] == 4e-3 and k["parameters"]["U_max"] == 6e-4
    assert k["laws"]["source"] == os.path.abspath(out / "laws_spheres.json")
    f = json.loads((out / "fe" / "spheres_rn1_fixed" / "result.json").read_text())
    assert f["wall_mode"] == "fixed" and f["implied"]["u_w"] == 0.0
    assert not (out / "fe" / "spheres_rn1_kinematic").exists()
    md = (out / "report.md").read_text()
    assert "Laws spheres: fitted from 3 run(s)" in md and "fig14_profiles.png" in md
    # the laws table shows each law's fit verdict and the fitted wall friction law
    assert "| ours/paper | verdict | source |" in md
    assert "| spheres | C | `C = 0.8/Rn` |" in md and "| usable | fitted |" in md
    assert "| spheres | phi_w | `tan(phi_w) = " in md and "Table 2 (values, no equation)" in md
    # a rerun skips everything and changes no file
    before = mtimes(out)
    log2 = []
    summ2 = run_pipeline(s, log=log2.append, dem_runner=never)
    assert mtimes(out) == before
    assert summ2.report == "skipped" and summ2.fit == {"spheres": ("skipped", None)}
    assert [len(st.skipped) for st in summ2.stages] == [3, 3]
    assert [len(st.ran) for st in summ2.stages] == [0, 0]


def test_interrupted_dem_stage_resumes_without_redoing_finished_cases(tmp_path):
    out = tmp_path / "out"
    s = make_settings(out, preset="tiny", rns=(1.0, 0.5, 0.25), models=("spheres",),
                      fe_material="S0")
    calls = []

    def runner(model, rn, folder, preset, ov, threads, interrupt_at=2):
        calls.append(rn)
        if len(calls) == interrupt_at:
            raise KeyboardInterrupt
        write_dem_case(Path(folder).parent, model, rn, **TINY)
        return folder, json.loads((Path(folder) / "stats.json").read_text()), None

    with pytest.raises(KeyboardInterrupt):
        run_pipeline(s, log=lambda *a: None, dem_runner=runner)
    first = out / "dem" / "spheres_rn1" / "stats.json"
    t_first = first.stat().st_mtime_ns
    assert calls == [1.0, 0.5] and not (out / "laws_spheres.json").exists()
    calls.clear()
    summ = run_pipeline(s, log=lambda *a: None,
                        dem_runner=lambda *a: runner(*a, interrupt_at=-1))
    assert calls == [0.5, 0.25]                       # the finished case was not redone
    assert first.stat().st_mtime_ns == t_first
    assert summ.stages[0].skipped == ["spheres_rn1"] and summ.failed == 0
    assert (out / "report.md").exists()


def test_failed_fit_falls_back_to_the_paper_laws_and_says_so(tmp_path):
    out, s = synthetic(tmp_path, rns=(1.0, 0.5))      # one run below R_crit: cannot fit
    summ = run_pipeline(s, log=lambda *a: None, dem_runner=never)
    assert summ.failed == 1 and summ.fit["spheres"][0] == "failed"
    rec = json.loads((out / "fit_spheres.json").read_text())
    assert rec["status"] == "failed" and "need at least 2 runs" in rec["error"]
    assert not (out / "laws_spheres.json").exists()
    k = json.loads((out / "fe" / "spheres_rn0.5_kinematic" / "result.json").read_text())
    assert k["laws"]["source"].startswith("paper eqs 7-9")
    assert k["A"] == pytest.approx(0.25) and k["B"] == pytest.approx(0.5)   # eqs 7, 8
    md = (out / "report.md").read_text()
    assert "Laws spheres: **the paper's eqs 7–9 are used** (need at least 2 runs" in md
    # the same failure is not retried on a rerun
    before = mtimes(out)
    summ2 = run_pipeline(s, log=lambda *a: None, dem_runner=never)
    assert mtimes(out) == before and summ2.fit["spheres"][0] == "skipped"


def test_run_breaking_the_stats_contract_is_left_out_of_the_fit(tmp_path):
    out, s = synthetic(tmp_path, rns=(1.0, 0.5, 0.25, 0.1))
    p = out / "dem" / "spheres_rn0.25" / "stats.json"
    d = json.loads(p.read_text())
    d["results"]["eps_v_res"] = 3.0                   # a percentage where a fraction belongs
    p.write_text(json.dumps(d))
    q = out / "dem" / "spheres_rn0.1" / "stats.json"
    d = json.loads(q.read_text())
    d["results"]["t_s_d50"] = None                    # undefined t_s (the DEM writes null): kept
    q.write_text(json.dumps(d))
    run_pipeline(s, log=lambda *a: None, dem_runner=never)
    rec = json.loads((out / "fit_spheres.json").read_text())
    assert rec["status"] == "fitted" and len(rec["used"]) == 3 and str(q) in rec["used"]
    assert [e["path"] for e in rec["excluded"]] == [str(p)]
    assert "results.eps_v_res" in rec["excluded"][0]["error"]
    assert Laws.read(out / "laws_spheres.json").A.params["a"] == pytest.approx(0.9, rel=1e-9)
    md = (out / "report.md").read_text()
    assert "Left out of the spheres fit" in md and "results.eps_v_res" in md


def test_changed_run_refits_and_reruns_the_fe(tmp_path):
    out, s = synthetic(tmp_path)
    run_pipeline(s, log=lambda *a: None, dem_runner=never)
    fe = out / "fe" / "spheres_rn0.5_kinematic" / "result.json"
    t_fe, t_md = fe.stat().st_mtime_ns, (out / "report.md").stat().st_mtime_ns
    p = out / "dem" / "spheres_rn0.5" / "stats.json"
    d = json.loads(p.read_text())
    d["results"]["A"] = 0.9                          # A = 1.8 Rn at R_n = 0.5 now
    d["results"]["omega"] = 0.9 * d["results"]["slip_u"] / d["config"]["d50"]
    time.sleep(0.01)
    p.write_text(json.dumps(d))
    summ = run_pipeline(s, log=lambda *a: None, dem_runner=never)
    assert summ.fit["spheres"][0] == "ran"
    a = (0.5 * 0.9 + 0.25 * 0.225) / (0.5 ** 2 + 0.25 ** 2)           # sum Rn A / sum Rn^2
    assert Laws.read(out / "laws_spheres.json").A.params["a"] == pytest.approx(a, rel=1e-9)
    k = json.loads(fe.read_text())
    assert fe.stat().st_mtime_ns > t_fe and k["A"] == pytest.approx(a * 0.5, rel=1e-9)
    assert (out / "report.md").stat().st_mtime_ns > t_md


def test_other_preset_or_dem_settings_in_the_same_folder_are_refused(tmp_path, capsys):
    out, s = synthetic(tmp_path)
    check_and_record_settings(s)
    with pytest.raises(ValueError, match="holds a pipeline with preset 'tiny'"):
        check_and_record_settings(make_settings(out, preset="quick"))
    with pytest.raises(ValueError, match="use another -o folder"):
        check_and_record_settings(make_settings(out, preset="tiny", overrides={"u_max": 1e-3}))
    # the thread count, R_n list, models and FE modes may change
    check_and_record_settings(make_settings(out, preset="tiny", rns=(0.5,), fe_bc="both"))
    assert main(["pipeline", "--preset", "quick", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dembc pipeline: error:") and "preset 'tiny'" in err[0]


def test_case_folder_with_other_settings_is_refused(tmp_path):
    from dem.scenarios.shear_box import make_config

    out = tmp_path / "out"
    s = make_settings(out, preset="tiny", rns=(1.0,), models=("spheres",))
    cfg = make_config("tiny", 1.0, "spheres", {"u_max": 5e-4, "residual": [3e-4, 5e-4]}).to_dict()
    case = out / "dem" / "spheres_rn1"
    case.mkdir(parents=True)
    (case / "config.json").write_text(json.dumps({"config": cfg}))
    with pytest.raises(ValueError, match=r"spheres_rn1 was run with other settings \(changed: "
                                         r"residual, u_max\)"):
        run_pipeline(s, log=lambda *a: None, dem_runner=never)
    assert not (out / "pipeline.json").exists()   # refused before anything was recorded
    # a folder written before servo_vmax_factor existed ran with the factor 1
    old = make_config("tiny", 1.0, "spheres").to_dict()
    del old["servo_vmax_factor"]
    (case / "config.json").write_text(json.dumps({"config": old}))
    with pytest.raises(ValueError, match=r"\(changed: servo_vmax_factor\)"):
        run_pipeline(s, log=lambda *a: None, dem_runner=never)


@pytest.mark.parametrize("args, words", [
    (["--preset", "nope"], "--preset 'nope' is unknown"),
    (["--rn", "-1"], "R_n must be a finite number >= 0"),
    (["--rn", "a,b"], "expected comma-separated numbers"),
    (["--model", "grains"], "--model 'grains': must be clumps or spheres"),
    (["--jobs", "0"], "--jobs 0: must be an integer >= 1"),
    (["--fe-material", "no_such.toml"], "--fe-material 'no_such.toml': not a word the "
                                         "pipeline knows and no such file; valid: calibrated"),
    (["--set", "u_max"], "expected KEY=VALUE"),
])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, args, words):
    out = tmp_path / "out"
    assert main(["pipeline", *args, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    assert not out.exists()


def test_output_that_is_a_file_is_refused(tmp_path, capsys):
    f = tmp_path / "out"
    f.write_text("x")
    assert main(["pipeline", "--preset", "tiny", "-o", str(f)]) == 2
    assert "exists and is not a folder" in capsys.readouterr().err


def test_real_tiny_pipeline_killed_midway_and_rerun(tmp_path):
    """Two real tiny DEM cases in the worker pool; SIGKILL after the first finished; the rerun
    skips it (its stats.json untouched) and completes the rest."""
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "bridge.cli", "pipeline", "--preset", "tiny", "--rn", "0.01,1",
           "--set", "threads=1", "--fe-material", "S0", "-o", str(out)]
    first = out / "dem" / "spheres_rn0.01" / "stats.json"
    second = out / "dem" / "spheres_rn1"
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        t0 = time.time()
        while not first.exists() and time.time() - t0 < 300 and p.poll() is None:
            time.sleep(0.05)
        assert first.exists(), "the first tiny case did not finish"
        killed = p.poll() is None
        p.send_signal(signal.SIGKILL)
    finally:
        p.wait(timeout=30)
    t_first = first.stat().st_mtime_ns
    if killed:
        time.sleep(2.5)                                       # the orphan worker ends itself
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode in (0, 1), r.stdout + r.stderr        # 1: the 2-run fit cannot fit
    assert "dem  spheres_rn0.01: finished, skipped" in r.stdout
    assert first.stat().st_mtime_ns == t_first
    assert (second / "stats.json").exists() and (out / "report.md").exists()
    assert (out / "fe" / "spheres_rn1_fixed" / "result.json").exists()
    # and the third call does nothing
    before = mtimes(out)
    r3 = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r3.returncode == r.returncode and mtimes(out) == before
    assert "report" in r3.stdout and "up to date, skipped" in r3.stdout


def test_failing_fe_case_is_reported_and_the_rest_goes_on(tmp_path, monkeypatch):
    import bridge.pipeline_fe as P                  # the FE stage's module calls run_layer_case

    out, _ = synthetic(tmp_path, rns=(1.0, 0.5, 0.25))
    good = tmp_path / "good.toml"
    good.write_text("G = 30e6\n")
    s = make_settings(out, preset="tiny", rns=(1.0, 0.5, 0.25), models=("spheres",),
                      fe_material=str(good))
    real = P.run_layer_case

    def fails_at_half(case, folder, **kw):
        if case.rn == 0.5:
            raise ValueError("the layer broke at R_n = 0.5")
        return real(case, folder, **kw)

    monkeypatch.setattr(P, "run_layer_case", fails_at_half)
    summ = run_pipeline(s, log=lambda *a: None, dem_runner=never)
    fe = summ.stages[1]
    assert fe.failed == [("spheres_rn0.5_kinematic", "the layer broke at R_n = 0.5")]
    assert sorted(fe.ran) == ["spheres_rn0.25_kinematic", "spheres_rn1_fixed"]
    assert summ.failed == 1 and summ.report == "ran"
    assert (out / "fe" / "spheres_rn0.5_kinematic" / "error.txt").is_file()
    assert (out / "laws_spheres.json").is_file()                     # the fit went on
    md = (out / "report.md").read_text()
    assert "spheres_rn0.5_kinematic failed** (" in md and "the layer broke" in md
    # the next call reruns only the failed case; its stamp and result.json record the material
    monkeypatch.setattr(P, "run_layer_case", real)
    summ2 = run_pipeline(s, log=lambda *a: None, dem_runner=never)
    assert summ2.failed == 0 and summ2.stages[1].ran == ["spheres_rn0.5_kinematic"]
    folder = out / "fe" / "spheres_rn0.5_kinematic"
    stamp = json.loads((folder / "pipeline_stamp.json").read_text())
    assert stamp["layer"]["material"] == str(good)
    from dembc_common.files import sha256

    res = json.loads((folder / "result.json").read_text())
    assert res["material_source"] == {"name": "file", "path": str(good), "sha256": sha256(good)}
    assert res["material"]["G"] == 30e6
    assert not (folder / "error.txt").exists()


def test_a_material_file_that_is_not_one_is_refused_before_anything_is_written(tmp_path,
                                                                               capsys):
    out = tmp_path / "out"
    bad = tmp_path / "bad.toml"
    bad.write_text("G = 30e6\nbogus_key = 1\n")
    with pytest.raises(ValueError, match="--fe-material .*bad.toml.*: not a material file "
                                         r"\(.*bogus_key"):
        make_settings(out, preset="tiny", fe_material=str(bad))
    assert main(["pipeline", "--preset", "tiny", "--fe-material", str(bad), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bogus_key" in err[0] and "valid: calibrated" in err[0]
    assert not out.exists()


def test_pipeline_and_report_modules_import_light():
    """`dembc --help` stays fast: the stage modules load no numpy/numba/matplotlib/dem/FE."""
    code = ("import sys, bridge.pipeline, bridge.report, bridge.commands.pipeline, "
            "bridge.commands.report\n"
            "print(sorted({m.split('.')[0] for m in sys.modules if m.split('.')[0] in "
            "('numpy', 'numba', 'matplotlib', 'dem', 'cosserat', 'scipy')}))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "[]", r.stdout + r.stderr


def test_dem_option_reuses_a_sweep_folder_through_a_link(tmp_path, capsys):
    sweep = tmp_path / "sweep"
    for rn in (1.0, 0.5, 0.25):
        write_dem_case(sweep, "spheres", rn, **TINY)
    out = tmp_path / "out"
    s = make_settings(out, preset="tiny", rns=(1.0, 0.5, 0.25), models=("spheres",),
                      overrides={"threads": 1}, dem=sweep, fe_material="S0")
    summ = run_pipeline(s, log=lambda *a: None, dem_runner=never)
    assert summ.failed == 0 and [len(st.skipped) for st in summ.stages][0] == 3
    assert (out / "dem").is_symlink() and os.path.realpath(out / "dem") == os.path.realpath(sweep)
    assert not os.path.isabs(os.readlink(out / "dem"))         # the pair can be moved together
    laws = Laws.read(out / "laws_spheres.json")
    assert laws.B.params["b"] == pytest.approx(1.3, rel=1e-9)  # the sweep's synthetic B
    assert json.loads((out / "pipeline.json").read_text())["dem"] == os.path.realpath(sweep)
    # a second call with the same --dem is a no-op; another folder behind OUT/dem is refused
    assert run_pipeline(s, log=lambda *a: None, dem_runner=never).report == "skipped"
    other = tmp_path / "other"
    other.mkdir()
    with pytest.raises(ValueError, match="already exists and is not"):
        run_pipeline(make_settings(out, preset="tiny", rns=(1.0,), models=("spheres",),
                                   dem=other, fe_material="S0"), log=lambda *a: None,
                     dem_runner=never)
    assert main(["pipeline", "--preset", "tiny", "--dem", str(tmp_path / "nope"),
                 "-o", str(tmp_path / "o2")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no such folder" in err[0] and not (tmp_path / "o2").exists()
