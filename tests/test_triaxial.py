"""The DEM triaxial test (issue 7): lateral servo, measures, bad input."""
import numpy as np
import pytest

from dem.scenarios import triaxial as tx


@pytest.fixture(scope="module")
def tiny_triax(tmp_path_factory):
    folder = tmp_path_factory.mktemp("triax") / "sc200k"
    cfg = tx.make_config("tiny", "spheres", 2e5, {"inertial_number": 1e-3, "eps1_max": 0.01,
                                                  "threads": 1})
    tx.run_triaxial(cfg, folder, log=lambda *a: None, progress=False)
    return cfg, folder


def test_lateral_servo_holds_sigma3_within_two_percent(tiny_triax):
    from dem.io import read_history

    cfg, folder = tiny_triax
    h = read_history(folder / "history.csv")
    late = h["eps1"] > 0.002  # after the first rows of loading
    for col in ("sigma_x", "sigma_y"):
        err = np.abs(h[col][late] / cfg.sigma_c - 1)
        assert err.mean() < 0.02, col
    assert np.all(np.diff(h["eps1"]) > 0)  # strain-controlled loading
    assert h["sigma1"][late].mean() > 1.2 * cfg.sigma_c  # deviatoric load builds up


def test_stats_record_the_core_void_ratio_looser_wall_layer_left_out(tiny_triax):
    import json

    cfg, folder = tiny_triax
    c = json.loads((folder / "stats.json.partial").read_text())["config"]   # run_triaxial's
    # next to a flat wall the packing is looser, so the core (1 d50 off every wall) is denser
    assert 0.3 < c["e0_core"] < c["e0"]


def test_triax_command_measures_and_skip(tiny_triax, capsys):
    import json
    import os
    import shutil

    from bridge.cli import main

    cfg, folder = tiny_triax
    root = folder.parent / "cli"
    shutil.copytree(folder, root / "sc200k")
    assert main(["triax", "--model", "spheres", "--sigma-c", "2e5", "--preset", "tiny", "-o", str(root),
                 "--quiet"]) == 0
    st = json.loads((root / "sc200k" / "stats.json").read_text())
    r = st["results"]
    from bridge import triax

    h = triax.read_history(root / "sc200k" / "history.csv")
    phi = np.degrees(np.arcsin((h.sigma1 - h.sigma3) / (h.sigma1 + h.sigma3)))
    assert r["phi_max_deg"] == pytest.approx(phi.max(), abs=1e-9)  # sin phi = (s1 - s3)/(s1 + s3)
    assert r["E"] > 0 and 0 < r["nu"] < 0.5
    assert "skipped" not in capsys.readouterr().out
    assert main(["triax", "--model", "spheres", "--sigma-c", "2e5", "--preset", "tiny", "-o", str(root)]) == 0
    assert "finished, skipped" in capsys.readouterr().out


@pytest.mark.parametrize("args,match", [
    (["--sigma-c=-5e4"], "must be > 0"),
    (["--sigma-c", "2e5", "--set", "e0=0.2"], "below what the grading"),
    (["--sigma-c", "2e5", "--preset", "huge"], "unknown preset"),
    (["--sigma-c", "2e5", "--set", "model=\"ellipsoids\""], "model"),
    (["--sigma-c", "2e5", "--set", "e0_measure=\"middle\""], "must be 'box'"),
])
def test_triax_bad_input_exits_2_writes_nothing(tmp_path, capsys, args, match):
    from bridge.cli import main

    out = tmp_path / "t"
    assert main(["triax", *args, "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0]
    assert not out.exists()


def test_unknown_model_flag_is_rejected(capsys):
    from bridge.cli import main

    with pytest.raises(SystemExit) as e:
        main(["triax", "--model", "discs", "-o", "x"])
    assert e.value.code == 2


def test_finished_run_with_old_measures_is_remeasured_from_its_history(tmp_path):
    """A stats.json of the 0.1 %-secant era (no measures_version) is rewritten with E50
    on the next `dembc triax` pass; the old block is kept as previous_results."""
    import json

    from bridge import triax as T
    from bridge.commands.triax import MEASURES_VERSION, remeasure

    e = np.linspace(0, 0.2, 401)
    E, qu = 80e6, 9e5
    q = E * e / (1 + E * e / qu)
    h = T.TriaxHistory(eps1=e, eps_v=-0.4 * e, sigma1=2e5 + q, sigma3=np.full(e.size, 2e5))
    old = {**T.measure(h, eps_E=1e-3).results(), "E": 1.0}
    f = T.write_run(tmp_path / "sc200k", h, {"model": "clumps", "sigma_c": 2e5, "e0": 0.53,
                                             "d50": 5e-3}, old)
    st = remeasure(str(f), log=lambda *a: None)
    e50 = 0.2 / (2 + E * 0.2 / qu)
    assert st["results"]["E"] == pytest.approx(0.5 * q[-1] / e50, rel=1e-3)
    assert st["results"]["measures_version"] == MEASURES_VERSION
    assert st["previous_results"]["E"] == 1.0
    disk = json.loads((f / "stats.json").read_text())
    assert disk["results"] == st["results"]
    T.read_run(f)  # still satisfies the contract
    mtime = (f / "stats.json").stat().st_mtime_ns
    remeasure(str(f), log=lambda *a: None)  # current measures: left alone
    assert (f / "stats.json").stat().st_mtime_ns == mtime


def test_prep_E_c_gives_the_same_specimen_with_the_test_stiffness():
    """prep_E_c: the consolidation of the E_c = 300 MPa material, then E_c/3 for the test.
    The friction ladder is bit-identical to the base specimen's; only the final
    re-equilibration at sigma_c (3x softer contacts: more overlap) lowers e0."""
    base = dict(eps1_max=0.002, threads=1, prep_max_blocks=4)
    a = tx.Triaxial(tx.make_config("tiny", "spheres", 2e5, base))
    a.consolidate(log=lambda *x: None)
    b = tx.Triaxial(tx.make_config("tiny", "spheres", 2e5, {**base, "E_c": 1e8, "prep_E_c": 3e8}))
    b.consolidate(log=lambda *x: None)
    assert [t["e"] for t in a.trace] == [t["e"] for t in b.trace]
    assert b.s.materials[b.grain].E_c == 1e8 and a.s.materials[a.grain].E_c == 3e8
    assert b.e0 < a.e0
    with pytest.raises(ValueError, match="prep_E_c"):
        tx.make_config("tiny", "spheres", 2e5, {"prep_E_c": -1.0})


def test_e0_measure_core_stops_the_friction_ladder_on_the_core_void_ratio():
    # tiny spheres cube: the whole-cube e stays near 0.8 (loose wall layer), the core reaches
    # 0.65 at friction 3 deg; a target of 0.66 +- 0.02 stops there only when measured on the core
    def prepared(measure):
        cfg = tx.make_config("tiny", "spheres", 2e5, {"threads": 1, "e0_measure": measure,
                                                      "e0": 0.66, "e0_tol": 0.02,
                                                      "prep_friction_deg": (3.0, 0.0)})
        t = tx.Triaxial(cfg)
        t.consolidate(log=lambda *a: None)
        return t

    core, box = prepared("core"), prepared("box")
    assert [s["friction_deg"] for s in core.trace] == [3.0]
    assert core.trace[0]["e"] <= 0.68 < box.trace[0]["e"]
    assert [s["friction_deg"] for s in box.trace] == [3.0, 0.0]      # stalled above the band
    assert box.e0 > 0.68 and core.e0_core < core.e0
