"""`dembc pipeline`'s triax and calibrate stages (issue 18, item 2): the chain calibrates its own
FE material, uses it by default and records which material each FE case used; S0 only with
``--fe-material S0``; resumable and skipped when done; bad ``--fe-material`` values.

The DEM shear runs are synthetic (test_report.write_dem_case, the tiny preset's box).  One
test runs the real tiny triaxial tests (three pressures, about 2 s each, then a ~15 s
calibration); the others write triax run folders of a known material's own plane-strain
element test (bridge.triax.write_run), which the calibration must give back.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from bridge.cli import main
from bridge.pipeline import make_settings, run_pipeline
from bridge.pipeline_material import TRIAX_SIGMA_C
from dembc_common.files import sha256
from test_pipeline import TINY, mtimes, never
from test_report import write_dem_case

# the DEM kernels compiled once for the whole run (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("dem_kernels_compiled")

RNS = (1.0, 0.5, 0.25)


def dem_folders(out):
    for rn in RNS:
        write_dem_case(out / "dem", "spheres", rn, **TINY)


def settings(out, **kw):
    return make_settings(out, preset="tiny", rns=RNS, models=("spheres",),
                         overrides={"threads": 1}, **kw)


def true_material():
    from cosserat.material import Material

    return Material(G=30e6, nu=0.25, phi0_deg=28.0, phip_deg=42.0, phir_deg=34.0,
                    gamma_p=0.05, gamma_r=0.1, e0=0.6)


def element_runner(fail_at=None, calls=None):
    """A triax runner that writes the plane-strain element test of :func:`true_material` at
    the case's sigma_c as the run folder (``fail_at``: that sigma_c fails)."""
    from bridge import triax as T
    from bridge.calibrate import element_test

    def run(model, sigma_c, folder, preset, ov, threads):
        if calls is not None:
            calls.append(sigma_c)
        if sigma_c == fail_at:
            return folder, None, "SimulationError: a grain left the cube"
        h = element_test(true_material(), sigma_c, 0.2, mode="plane_strain")
        T.write_run(folder, h, {"model": model, "sigma_c": sigma_c, "e0": 0.6, "d50": 5e-3})
        return folder, json.loads((Path(folder) / "stats.json").read_text()), None

    return run


def test_real_tiny_triax_calibrates_the_fe_material_a_rerun_touches_nothing_and_S0(tmp_path,
                                                                                  capsys):
    """The default (calibrated) against --fe-material S0 on the same DEM folders: S0 runs no
    triax and records S0; the calibrated folder switched to S0 reruns only its FE."""
    from cosserat.material import Material

    out = tmp_path / "out"
    dem_folders(out)
    s = settings(out)
    assert s.fe_material == "calibrated" and s.triax_preset == "tiny"      # the default
    log = []
    summ = run_pipeline(s, log=log.append, dem_runner=never)
    assert summ.failed == 0, log
    assert summ.triax.ran == [f"spheres/sc{sc / 1e3:g}k" for sc in TRIAX_SIGMA_C]
    assert summ.calibrate == {"spheres": ("ran", None)}
    for sc in TRIAX_SIGMA_C:                          # dembc triax's run folders
        st = json.loads((out / "triax" / "spheres" / f"sc{sc / 1e3:g}k" / "stats.json").read_text())
        assert st["config"]["sigma_c"] == sc and st["config"]["resolved"]["threads"] == 1
        assert st["config"]["resolved"]["eps1_max"] == 0.02                # the tiny triax
    rec = json.loads((out / "calibrate_spheres.json").read_text())
    mat_p = out / "material_spheres.toml"
    assert rec["status"] == "calibrated" and rec["material_sha256"] == sha256(mat_p)
    assert rec["options"]["sigma_ref"] == 1e5 and rec["options"]["mode"] == "plane_strain"
    assert [i["run"] for i in rec["inputs"]] == ["sc50k", "sc200k", "sc500k"]
    # calibrate's acceptance: the element test of every run used within 1 deg of its DEM
    for f in rec["fits"]:
        if f["used"]:
            for k in ("phi_max_deg", "phi_res_deg"):
                assert abs(f[k]["fe"] - f[k]["dem"]) <= rec["options"]["tol_deg"]
    mat = Material.from_toml(mat_p)
    assert mat_p.read_text().startswith("# calibrated by dembc calibrate")
    # every FE case used that material, and says so (path and hash)
    for name in ("spheres_rn1_fixed", "spheres_rn0.5_kinematic", "spheres_rn0.25_kinematic"):
        res = json.loads((out / "fe" / name / "result.json").read_text())
        assert res["material_source"] == {"name": "file", "path": os.path.abspath(mat_p),
                                          "sha256": sha256(mat_p)}
        assert res["material"]["phip_deg"] == mat.phip_deg and res["material"]["G"] == mat.G
    settings_rec = json.loads((out / "pipeline.json").read_text())
    assert settings_rec["fe_material"] == "calibrated"
    assert settings_rec["triax"] == {"preset": "tiny", "sigma_c": list(TRIAX_SIGMA_C),
                                     "overrides": {}}
    md = (out / "report.md").read_text()
    assert "FE material spheres: calibrated from the pipeline's triaxial tests" in md
    assert "| spheres | calibrated: `material_spheres.toml`" in md
    # a rerun runs nothing and rewrites nothing
    before = mtimes(out)
    log2 = []
    summ2 = run_pipeline(s, log=log2.append, dem_runner=never,
                         triax_runner=lambda *a: pytest.fail("triax ran"))
    assert mtimes(out) == before
    assert len(summ2.triax.skipped) == 3 and not summ2.triax.ran
    assert summ2.calibrate == {"spheres": ("skipped", None)} and summ2.report == "skipped"
    assert "calibrate spheres: material_spheres.toml up to date (3 runs), skipped" in log2
    # --fe-material S0 on the same DEM runs in another folder: no triax, S0 recorded
    b = tmp_path / "b"
    dem_folders(b)
    argv = ["pipeline", "--preset", "tiny", "--rn", "1,0.5,0.25", "--set", "threads=1"]
    assert main([*argv, "--fe-material", "S0", "-o", str(b)]) == 0
    printed = capsys.readouterr().out
    assert "FE material S0" in printed and "triax " not in printed and "calibrate " not in printed
    assert not (b / "triax").exists() and not (b / "material_spheres.toml").exists()
    assert not (b / "calibrate_spheres.json").exists()
    rb = json.loads((b / "fe" / "spheres_rn0.5_kinematic" / "result.json").read_text())
    ra = json.loads((out / "fe" / "spheres_rn0.5_kinematic" / "result.json").read_text())
    assert rb["material_source"] == {"name": "S0", "path": None, "sha256": None}
    assert rb["material"] == Material.S0().to_dict() != ra["material"]
    assert json.loads((b / "pipeline.json").read_text())["fe_material"] == "S0"
    assert "FE material spheres: the generic sand set S0" in (b / "report.md").read_text()
    # the calibrated folder switched to S0: the triax folders stay as they are, the FE reruns
    triax_before = mtimes(out / "triax")
    summ3 = run_pipeline(settings(out, fe_material="S0"), log=lambda *x: None, dem_runner=never)
    assert summ3.triax is None and summ3.calibrate == {} and len(summ3.stages[1].ran) == 3
    assert mtimes(out / "triax") == triax_before
    ra2 = json.loads((out / "fe" / "spheres_rn0.5_kinematic" / "result.json").read_text())
    assert ra2["material_source"]["name"] == "S0" and ra2["material"] == rb["material"]


def test_calibration_gives_back_a_known_material_resumes_and_never_falls_back_to_S0(tmp_path):
    out = tmp_path / "out"
    dem_folders(out)
    s = settings(out)
    # sc200k fails: no calibration, so no material, and the FE cases fail (no S0 instead)
    calls = []
    summ = run_pipeline(s, log=lambda *a: None, dem_runner=never,
                        triax_runner=element_runner(fail_at=200e3, calls=calls))
    assert calls == list(TRIAX_SIGMA_C)
    assert summ.triax.failed == [("spheres/sc200k", "SimulationError: a grain left the cube")]
    assert summ.calibrate["spheres"] == ("failed", "triax run(s) sc200k not finished")
    assert len(summ.stages[1].failed) == 3 and not summ.stages[1].ran
    assert summ.failed == 1 + 1 + 3 and not (out / "material_spheres.toml").exists()
    err = (out / "fe" / "spheres_rn0.5_kinematic" / "error.txt").read_text()
    assert err.startswith("no calibrated material for spheres (calibration failed: triax run(s) "
                          "sc200k not finished); not replaced by the generic set")
    assert not (out / "fe" / "spheres_rn0.5_kinematic" / "result.json").exists()
    md = (out / "report.md").read_text()
    assert "FE material spheres: **no calibrated material** (triax run(s) sc200k not finished)" in md
    # the rerun runs only the failed pressure, calibrates, then the FE
    calls.clear()
    summ = run_pipeline(s, log=lambda *a: None, dem_runner=never,
                        triax_runner=element_runner(calls=calls))
    assert calls == [200e3] and summ.failed == 0
    assert summ.calibrate["spheres"] == ("ran", None) and len(summ.stages[1].ran) == 3
    from cosserat.material import Material

    mat_p = out / "material_spheres.toml"
    mat = Material.from_toml(mat_p)
    # the "DEM" curves are the plane-strain element test of one material at every pressure,
    # so the interpolated material has its residual angle: the residual prior gives back
    # phi_r within the 15-20 % window's unfinished softening (measured 0.005 deg)
    assert mat.phir_deg == pytest.approx(true_material().phir_deg, abs=0.05)
    rec = json.loads((out / "calibrate_spheres.json").read_text())
    assert all(abs(f["phi_max_deg"]["fe"] - f["phi_max_deg"]["dem"]) < 0.1 for f in rec["fits"])
    res = json.loads((out / "fe" / "spheres_rn0.5_kinematic" / "result.json").read_text())
    assert res["material_source"]["sha256"] == sha256(mat_p)
    assert not (out / "fe" / "spheres_rn0.5_kinematic" / "error.txt").exists()


@pytest.mark.parametrize("value, words", [
    ("bogus", "--fe-material 'bogus': not a word the pipeline knows and no such file; valid: "
              "calibrated (the default: calibrated from the pipeline's triaxial tests), S0 "
              "(the generic sand set) or a material TOML file"),
    ("s0", "--fe-material 's0': not a word the pipeline knows"),
    ("DIR", "not a word the pipeline knows and no such file"),
    ("notoml", "not a material file (material file"),
    ("badkey", "not a material file (material file"),
])
def test_bad_fe_material_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, value,
                                                                  words):
    files = {"notoml": "G = = 3\n", "badkey": "G = 30e6\nno_such_parameter = 1\n"}
    if value in files:
        path = tmp_path / f"{value}.toml"
        path.write_text(files[value])
        value = str(path)
    elif value == "DIR":
        value = str(tmp_path)
    out = tmp_path / "out"
    assert main(["pipeline", "--preset", "tiny", "--fe-material", value, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dembc pipeline: error: --fe-material") \
        and words in err[0], err
    assert not out.exists()


def test_triax_folder_with_other_settings_is_refused_before_anything_is_written(tmp_path):
    from dem.scenarios.triaxial import make_config

    out = tmp_path / "out"
    dem_folders(out)
    cfg = out / "triax" / "spheres" / "sc50k" / "config.json"
    cfg.parent.mkdir(parents=True)
    old = make_config("tiny", "spheres", 50e3, {"eps1_max": 0.03, "threads": 2}).to_dict()
    cfg.write_text(json.dumps({"config": old}))
    before = mtimes(out)
    with pytest.raises(ValueError, match=r"sc50k was run with other settings \(changed: "
                                         r"eps1_max\)"):              # threads do not count
        run_pipeline(settings(out), log=lambda *a: None, dem_runner=never)
    assert mtimes(out) == before and not (out / "pipeline.json").exists()


def test_triax_preset_follows_the_dem_preset_and_the_sand_keys_go_along():
    from bridge.pipeline import triax_work

    assert make_settings("unused", preset="tiny").triax_preset == "tiny"
    assert make_settings("unused", preset="paper").triax_preset == "paper"
    assert make_settings("unused", preset="quick").triax_preset == "quick"
    from dem.scenarios.shear_box import PRESETS

    for other in set(PRESETS) - {"paper", "quick", "tiny"}:     # e.g. quick_periodic, ci
        assert make_settings("unused", preset=other).triax_preset == "quick"
    s = make_settings("unused", preset="tiny", overrides={"E_c": 1e8, "u_max": 5e-4,
                                                        "residual": [3e-4, 5e-4], "threads": 1})
    work = triax_work(s)
    assert [c.sigma_c for c in work] == list(TRIAX_SIGMA_C)
    assert all(c.overrides == {"E_c": 1e8} and c.threads == 1 for c in work)
    assert make_settings("unused", preset="tiny", fe_material="S0").calibrates is False
    assert triax_work(make_settings("unused", preset="tiny", fe_material="S0")) == []
