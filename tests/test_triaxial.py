"""The DEM triaxial test (issue 7): lateral servo, measures, bad input."""
import numpy as np
import pytest

from dem.scenarios import triaxial as tx

# the DEM kernels compiled once for the whole run (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("dem_kernels_compiled")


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
    c = json.loads((folder / "stats.json").read_text())["config"]   # run_triaxial's
    # next to a flat wall the packing is looser, so the core (1 d50 off every wall) is denser
    assert 0.3 < c["e0_core"] < c["e0"]


def _snapshot(folder):
    """{name: (sha256, mtime_ns)} of every file in a run folder."""
    from dembc_common.files import sha256

    return {p.name: (sha256(p), p.stat().st_mtime_ns) for p in sorted(folder.iterdir())}


def test_scenario_writes_the_complete_stats_and_the_command_only_reads(tiny_triax, capsys):
    """run_triaxial's stats.json holds the measures of its own history (the bridge's reader
    accepts it), and `dembc triax` over the finished folder leaves every file as it was."""
    import json
    import shutil

    from bridge import triax as T
    from bridge.cli import main
    from dem.triax_measures import MEASURES_VERSION

    cfg, folder = tiny_triax
    assert sorted(p.name for p in folder.iterdir()) == ["config.json", "history.csv", "stats.json"]
    st = json.loads((folder / "stats.json").read_text())
    h = T.read_history(folder / "history.csv", sigma_c=cfg.sigma_c)
    m = T.measure(h, res_from=T.default_res_from(h.eps1[-1]))
    assert st["results"] == {**m.results(), "eps_v_max": float(max(h.eps_v)),
                             "measures_version": MEASURES_VERSION}
    phi = np.degrees(np.arcsin((h.sigma1 - h.sigma3) / (h.sigma1 + h.sigma3)))
    assert st["results"]["phi_max_deg"] == pytest.approx(phi.max(), abs=1e-9)
    assert st["results"]["E"] > 0 and 0 < st["results"]["nu"] < 0.5
    run = T.read_run(folder)
    assert run.results["E"] == st["results"]["E"] and run.config.extra["e0_core"] == st["config"]["e0_core"]

    root = folder.parent / "cli"
    shutil.copytree(folder, root / "sc200k")
    before = _snapshot(root / "sc200k")
    args = ["triax", "--model", "spheres", "--sigma-c", "2e5", "--preset", "tiny", "-o", str(root)]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "finished, skipped" in out and f"{st['results']['phi_max_deg']:.1f}" in out
    assert _snapshot(root / "sc200k") == before


def test_folder_from_before_is_measured_in_memory_then_by_the_scenario(tiny_triax, capsys):
    """A folder of the old layout (stats.json.partial, no stats.json): `dembc triax` and
    read_run measure it in memory without writing; run_triaxial completes it from its history
    (no simulation) with the same numbers."""
    import json
    import shutil

    from bridge import triax as T
    from bridge.cli import main

    cfg, folder = tiny_triax
    root = folder.parent / "old"
    old = root / "sc200k"
    shutil.copytree(folder, old)
    st = json.loads((old / "stats.json").read_text())
    (old / "stats.json").unlink()
    (old / "stats.json.partial").write_text(json.dumps({**st, "results": {}}))
    before = _snapshot(old)
    assert main(["triax", "--sigma-c", "2e5", "--preset", "tiny", "-o", str(root)]) == 0
    out = capsys.readouterr().out
    assert "measured in memory" in out and "finished, skipped" in out
    assert T.read_run(old).results == T.read_run(folder).results
    assert _snapshot(old) == before
    done = tx.run_triaxial(cfg, old, log=lambda *a: None, progress=False)
    assert done == st and json.loads((old / "stats.json").read_text()) == st
    assert not (old / "stats.json.partial").exists()


@pytest.mark.parametrize("args,match", [
    (["--sigma-c=-5e4"], "must be > 0"),
    (["--sigma-c", "2e5", "--set", "e0=0.2"], "below what the grading"),
    (["--sigma-c", "2e5", "--preset", "huge"], "unknown preset"),
    (["--sigma-c", "2e5", "--set", "model=\"ellipsoids\""], "model"),
    (["--sigma-c", "2e5", "--set", "e0_measure=\"middle\""], "'middle' is not one of box, core"),
    (["--sigma-c", "2e5", "--set", "sigma_c=1e5"], "sigma_c given twice"),
    (["--sigma-c", "2e5", "--set", "eps1_max=15"], "eps1_max: 15 is out of range"),
])
def test_triax_bad_input_exits_2_writes_nothing(tmp_path, capsys, args, match):
    from bridge.cli import main

    out = tmp_path / "t"
    assert main(["triax", *args, "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0]
    assert not out.exists()


def test_unknown_model_flag_is_rejected(tmp_path, capsys):
    from bridge.cli import main

    assert main(["triax", "--model", "discs", "-o", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--model" in err[0] and not (tmp_path / "x").exists()


def test_finished_run_with_old_measures_is_remeasured_in_memory(tmp_path):
    """A stats.json of the 0.1 %-secant era (no measures_version) is read with E50 results
    measured from its history (the old block as previous_results); the file is not touched."""
    from bridge import triax as T
    from dem.triax_measures import MEASURES_VERSION

    e = np.linspace(0, 0.2, 401)
    E, qu = 80e6, 9e5
    q = E * e / (1 + E * e / qu)
    h = T.TriaxHistory(eps1=e, eps_v=-0.4 * e, sigma1=2e5 + q, sigma3=np.full(e.size, 2e5))
    old = {**T.measure(h, eps_E=1e-3).results(), "E": 1.0}
    f = T.write_run(tmp_path / "sc200k", h, {"model": "clumps", "sigma_c": 2e5, "e0": 0.53,
                                             "d50": 5e-3}, old)
    before = _snapshot(f)
    lines = []
    st = T.read_stats(f, log=lines.append)
    e50 = 0.2 / (2 + E * 0.2 / qu)
    assert st["results"]["E"] == pytest.approx(0.5 * q[-1] / e50, rel=1e-3)
    assert st["results"]["measures_version"] == MEASURES_VERSION
    assert st["previous_results"]["E"] == 1.0
    assert len(lines) == 1 and "measured in memory" in lines[0]
    assert T.read_run(f).results["E"] == st["results"]["E"]    # still satisfies the contract
    assert _snapshot(f) == before


def test_config_inherits_the_grain_fields_with_the_triaxial_defaults():
    """TriaxialConfig is a GrainConfig; config.json's values are those of before the
    refactoring (the triaxial defaults: 10x grains, e0 0.53, 10 growth steps, dt 0.6)."""
    from dem.scenarios.grains import GrainConfig

    cfg = tx.make_config("quick", "clumps", 2e5)
    assert isinstance(cfg, GrainConfig)
    assert cfg.to_dict() == {
        "model": "clumps", "sigma_c": 2e5, "d50": 5e-3, "d_min": 2.5e-3, "d_max": 7.5e-3,
        "size": 0.05, "e0": 0.53, "e0_tol": 0.01, "e0_measure": "box", "eps1_max": 0.2,
        "inertial_number": 1e-3, "damping": 0.08, "prep_damping": 0.3, "grain_friction_deg": -1.0,
        "E_c": 300e6, "prep_E_c": 0.0, "nu_c": 0.3, "density": 2600.0, "beta": 0.7, "eta": 0.4,
        "prep_friction_deg": [], "prep_growth": 10, "prep_steps": 1000, "prep_max_blocks": 60,
        "servo_gain": 0.2, "dt_safety": 0.6, "history_deps": 1e-3, "template": "paper", "seed": 1,
        "threads": 0}
    assert cfg.grain_friction == 26.0
    assert tx.make_config("tiny", "spheres", 2e5, {"model": "spheres", "sigma_c": 2e5}).sigma_c == 2e5
    with pytest.raises(ValueError, match=r"model given twice: 'spheres' \(the model argument"):
        tx.make_config("tiny", "spheres", None, {"model": "clumps"})
    with pytest.raises(ValueError, match="cube side"):
        tx.make_config("tiny", "spheres", 2e5, {"size": 0.02})
    with pytest.raises(ValueError, match="unknown triaxial parameter"):
        tx.make_config("tiny", "spheres", 2e5, {"sigma": 1.0})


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


def test_runaway_in_the_consolidation_saves_the_state_in_the_run_folder(tmp_path, monkeypatch):
    from dem.system import SimulationError

    def exploding_consolidate(self, log=print):
        s = self.s
        s.finalize()
        s.B.v[0] = 1e3 * s.S.vmax
        s.run(5)

    monkeypatch.setattr(tx.Triaxial, "consolidate", exploding_consolidate)
    monkeypatch.chdir(tmp_path)
    cfg = tx.make_config("tiny", "spheres", 2e5, {"threads": 1})
    with pytest.raises(SimulationError, match="failed_state.npz"):
        tx.run_triaxial(cfg, tmp_path / "t", log=lambda *a: None, progress=False)
    assert (tmp_path / "t" / "failed_state.npz").exists()
    assert not (tmp_path / "failed_state.npz").exists()
