"""The interface shear scenario (issue 4): geometry, servo, resume, bad input."""
import dataclasses
import json
import math
import shutil

import numpy as np
import pytest

from dem.materials import Material
from dem import wall_measures
from dem.scenarios import shear_box as sb
from dem.system import System
from dem.walls import Plane, saw_tooth

# the DEM kernels compiled once for the whole run (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("dem_kernels_compiled")


@pytest.mark.parametrize("Rn", [1.0, 0.5, 0.01])
def test_saw_tooth_geometry_tips_valleys_and_flank_angle(Rn):
    d50 = 5e-4
    m = saw_tooth(Rn, d50, 0.0, 4e-3, 2e-3, ny=2)
    v = m.vertices
    sg = 2 * d50
    tips = v[np.isclose(v[:, 2], Rn * d50)]
    valleys = v[np.isclose(v[:, 2], 0.0)]
    assert np.allclose(np.mod(tips[:, 0] / sg, 1.0), 0.5)  # tips at (k + 1/2) s_g
    assert np.allclose(np.mod(valleys[:, 0] / sg + 1e-12, 1.0), 0.0, atol=1e-9)  # valleys at k s_g
    a, b, c = (v[m.faces[:, k]] for k in range(3))
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    incl = np.degrees(np.arccos(np.abs(n[:, 2])))
    assert np.allclose(incl, math.degrees(math.atan(Rn)), atol=1e-9)  # flank = atan(2 h_g / s_g)
    if Rn == 1.0:
        assert np.allclose(incl, 45.0)  # the paper's statement


def test_servo_holds_sigma_n_on_elastic_packing():
    """Frictionless FCC packing between a fixed bottom and a servo-controlled top plane."""
    r = 5e-4
    a = 2 * math.sqrt(2) * r * 0.995
    base = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    nc, nz = 3, 4
    cells = np.array([(i, j, k) for i in range(nc) for j in range(nc) for k in range(nz)])
    x = ((cells[:, None, :] + base[None]) * a).reshape(-1, 3) + [0.25 * a, 0.25 * a, r]
    L = nc * a
    x[:, :2] = np.mod(x[:, :2], L)
    s = System(period=(L, L, 0), gravity=(0, 0, 0), damping=0.2, threads=1)
    g = s.add_material(Material(friction_deg=0.0))
    s.add_spheres(x, r, g)
    s.add_wall("bottom", Plane((0, 0, 0), (0, 0, 1)), g)
    ztop = x[:, 2].max() + r
    top = s.add_wall("top", Plane((0, 0, ztop), (0, 0, -1)), g)
    sigma = 2e5
    target = sigma * L * L
    s.set_servo(top, (0, 0, 1), target, gain=0.3, vmax=0.05)
    s.run(20000)
    Ns = []
    for _ in range(50):
        s.run(40)
        Ns.append(s.wall_force(top)[2])
    assert abs(np.mean(Ns) / target - 1) < 0.02
    assert np.max(np.abs(np.array(Ns) / target - 1)) < 0.05
    # the top plate carries what the bottom carries (static equilibrium)
    assert -s.wall_force(0)[2] == pytest.approx(s.wall_force(top)[2], rel=0.02)


class _FakeCompaction:
    """A packing whose void ratio drops by 0.01 per block while the top force stays 10 % off."""

    def __init__(self, e_start, cfg):
        self.cfg, self.top, self.e = cfg, 0, e_start
        target = cfg.sigma_n * cfg.area
        force = np.zeros((1, 3))
        force[0, 2] = 1.1 * target
        self.system = self

        class WS:
            pass

        self.WS = WS()
        self.WS.force = force

    def run(self, n):
        self.e -= 0.01

    def void_ratio(self):
        return self.e

    def unbalanced_force(self):
        return 1.0


def test_compaction_stops_at_the_first_block_inside_the_band_without_waiting_for_sigma_n():
    cfg = sb.make_config("quick", Rn=1.0, model="clumps")
    fake = _FakeCompaction(0.605, cfg)
    blocks, why = sb.equilibrate(fake, 60, e_stop=cfg.e0 + cfg.e0_tol)
    # 0.595, 0.585, 0.575, 0.565, 0.555: the fifth block is the first with e <= 0.56
    assert (blocks, why) == (5, "target")
    assert abs(fake.e - 0.555) < 1e-12
    # without the band the same packing runs to the block limit (sigma_n never settles)
    fake = _FakeCompaction(0.605, cfg)
    assert sb.equilibrate(fake, 7) == (7, "max_blocks")


def test_config_validation_messages():
    with pytest.raises(ValueError, match=r"Rn: -0.1 is out of range \(h_g/d50, >= 0\)"):
        sb.make_config("quick", Rn=-0.1)
    with pytest.raises(ValueError, match="unknown preset"):
        sb.make_config("huge", Rn=0.5)
    with pytest.raises(ValueError, match="smaller than 4 d_max"):
        sb.make_config("quick", Rn=0.5, overrides={"width": 2e-3})
    with pytest.raises(ValueError, match="below what the grading can reach"):
        sb.make_config("quick", Rn=0.5, overrides={"e0": 0.2})
    with pytest.raises(ValueError, match="unknown shear-test parameter"):
        sb.make_config("quick", Rn=0.5, overrides={"heigth": 0.01})
    with pytest.raises(ValueError, match="servo_vmax_factor: 0 is out of range"):
        sb.make_config("quick", overrides={"servo_vmax_factor": 0.0})
    cfg = sb.make_config("quick", Rn=0.5, model="clumps")
    assert cfg.grain_friction == 26.0 and cfg.mode == "box" and cfg.lateral_walls == "held"
    assert sb.make_config("quick_periodic", Rn=0.5).mode == "periodic"
    assert sb.make_config("quick", Rn=0.5).grain_friction == 18.0
    # I = v d50 sqrt(rho/sigma_n) / h_ref
    I = cfg.shear_velocity / (cfg.h_ref_d50 * cfg.d50) * cfg.d50 * math.sqrt(cfg.density / cfg.sigma_n)
    assert I == pytest.approx(cfg.inertial_number, rel=1e-12) and cfg.inertial_number <= 1e-3


@pytest.mark.parametrize("args,match", [
    (["--rn", "-1"], "Rn: -1 is out of range"),
    (["--rn", "0.5", "--preset", "nope"], "unknown preset"),
    (["--rn", "0.5", "--set", "length=1e-3"], "smaller than 4 d_max"),
    (["--rn", "0.5", "--set", "e0=0.1"], "below what the grading"),
])
def test_shear_cli_bad_input_exits_2_writes_nothing(tmp_path, capsys, args, match):
    from bridge.cli import main

    out = tmp_path / "run"
    code = main(["shear", *args, "-o", str(out), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and match in err[0] and err[0].startswith("dembc shear: error:")
    assert not out.exists()


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("tiny")
    # sphere_orientation: every reading of omega is measured (the motion is the same)
    cfg = sb.make_config("tiny", Rn=1.0, model="spheres",
                         overrides={"threads": 1, "sphere_orientation": True})
    stats = sb.run_shear(cfg, root / "a", progress=False, log=lambda *a: None)
    return cfg, root, stats


def test_tiny_run_folder_and_stats_contract(tiny_run):
    from bridge.stats import InterfaceStats

    cfg, root, stats = tiny_run
    folder = root / "a"
    for f in ("config.json", "specimen.npz", "history.csv", "profiles.csv", "particles.pvd", "stats.json"):
        assert (folder / f).exists(), f
    assert not (folder / "checkpoint.npz").exists()
    st = InterfaceStats.read(folder / "stats.json")  # the bridge reads what the DEM writes
    assert st.config.Rn == 1.0 and st.config.model == "spheres"
    r = stats["results"]
    assert 20.0 < r["phi_peak_deg"] < 70.0  # a dense granular layer on a rough wall
    # the residual samples are evenly spaced over the window: their mean u_x is its middle
    # (each sample is taken at the first history row past its point, <= 1 row = 2e-5 m late)
    assert r["u_x"] == pytest.approx(0.5 * sum(cfg.residual), abs=cfg.history_du)
    # tiny shears fast (I = 1e-2): the servo lags the dilation (0.31 measured after the seam fix)
    assert abs(r["sigma_n_err_res"]) < 0.4
    # every reading of omega is written; the default one is omega and A themselves
    assert r["omega_reading"] == "accumulated" and set(r["A_readings"]) == set(wall_measures.OMEGA_READINGS)
    assert r["omega_readings"]["accumulated"] == pytest.approx(r["omega"], rel=1e-12)
    assert r["A_readings"]["accumulated"] == r["A"]  # None where the slip is unresolvable


def test_sigma_n_err_max_is_the_largest_shearing_row(tiny_run):
    from dem.io import read_history

    # the row at u_x = 0 (before the box moves) does not count; signs do not matter
    assert sb.max_sigma_n_error([0.0, 1e-4, 2e-4, 3e-4], [0.9, -0.05, 0.2, -0.3]) == 0.3
    assert np.isnan(sb.max_sigma_n_error([0.0], [0.5]))
    cfg, root, stats = tiny_run
    h = read_history(root / "a" / "history.csv")
    u, e = np.asarray(h["u_x"], float), np.asarray(h["sigma_n_err"], float)
    assert stats["results"]["sigma_n_err_max"] == pytest.approx(np.max(np.abs(e[u > 0])))
    assert stats["results"]["sigma_n_err_max"] >= abs(stats["results"]["sigma_n_err_res"])


def test_history_rows_end_without_a_sliver_and_I_max_skips_old_slivers(tiny_run):
    """The last row used to span the few dozen steps left over (62 of 4889 steps in the
    spheres quick runs), where rattling read I 1.7x too high; now every row spans at
    least half a nominal interval and at most 1.5 of them."""
    from dem.io import read_history

    cfg, root, _ = tiny_run
    h = read_history(root / "a" / "history.csv")
    ds = np.diff(np.asarray(h["step"], float))
    nominal = np.median(ds)
    assert ds.min() >= 0.5 * nominal and ds.max() <= 1.5 * nominal + 1
    assert sb.chunk_steps(10_000, 4889) == 4889
    assert sb.chunk_steps(4889 + 62, 4889) == 4951  # the sliver joins the last row
    assert sb.chunk_steps(3, 4889) == 3
    steps = [0, 100, 200, 300, 400, 402]
    assert sb.max_zone_inertial_number(steps, [np.nan, 7e-4, 8e-4, 7.5e-4, 8e-4, 1.4e-3]) == 8e-4
    assert sb.max_zone_inertial_number(steps[:5], [np.nan, 7e-4, 9e-4, 7.5e-4, 8e-4]) == 9e-4


def test_resume_after_interruption_matches_uninterrupted_run(tiny_run):
    cfg, root, stats = tiny_run
    b = root / "b"
    b.mkdir()
    for f in ("specimen.npz", "specimen.json"):  # same specimen, shearing only
        shutil.copy(root / "a" / f, b / f)
    a_hist = (root / "a" / "history.csv").read_text().splitlines()

    class Stop(Exception):
        pass

    calls = {"n": 0}
    orig = sb.ProgressBar.update

    def interrupt(self, u, row, sps):
        calls["n"] += 1
        if calls["n"] == 12:
            raise KeyboardInterrupt

    sb.ProgressBar.update = interrupt
    try:
        with pytest.raises(KeyboardInterrupt):
            sb.run_shear(cfg, b, resume=True, progress=True, log=lambda *a: None)
    finally:
        sb.ProgressBar.update = orig
    assert (b / "checkpoint.npz").exists() and not (b / "stats.json").exists()
    # the per-grain bookkeeping sits in the npz beside the engine state, not in the JSON
    ck = json.loads((b / "checkpoint.json").read_text())
    assert "X0" not in ck and "u_prev" not in ck["state"]
    extra = System.load_extra(b / "checkpoint.npz")
    n = System.load(b / "checkpoint.npz", threads=1).n_bodies
    assert extra["X0"].shape == (n, 3) and extra["u_prev"].shape == (n,)
    assert extra["q0"].shape == (n, 4)  # the orientations at the start: omega_readings
    stats_b = sb.run_shear(cfg, b, resume=True, progress=False, log=lambda *a: None)
    assert stats_b["results"] == stats["results"]
    assert (b / "history.csv").read_text().splitlines() == a_hist
    assert sb.run_shear(cfg, b, resume=True, progress=False, log=lambda *a: None)["results"] == stats["results"]


def test_checkpoints_of_before_the_npz_bookkeeping_still_resume():
    """checkpoint.json files written before 2026-12-17 held X0 and u_prev as lists."""
    run = sb.ShearRun.__new__(sb.ShearRun)
    X0 = np.arange(6.0).reshape(2, 3)
    run.restore({"u_done": 1e-4, "u_prev": [0.25, [1e-6, 2e-6]]}, {},
                legacy={"X0": X0.tolist(), "state": {}})
    assert np.array_equal(run.X0, X0) and run.u_prev[0] == 0.25
    assert np.array_equal(run.u_prev[1], [1e-6, 2e-6]) and "u_prev" not in run.state
    new = sb.ShearRun.__new__(sb.ShearRun)
    new.restore(run.state, run.checkpoint_arrays())
    assert np.array_equal(new.X0, X0) and new.u_prev[0] == 0.25
    assert np.array_equal(new.u_prev[1], run.u_prev[1]) and new.state == {"u_done": 1e-4}


def test_sweep_threads_follow_set_threads_else_cores_over_jobs(monkeypatch):
    import os

    from bridge.cases import case_threads

    monkeypatch.setattr(os, "cpu_count", lambda: 8)
    assert case_threads({}, 1) == 8
    assert case_threads({}, 3) == 2
    assert case_threads({}, 16) == 1
    assert case_threads({"threads": 1}, 1) == 1   # --set threads=1 is honoured


def test_sweep_worker_exits_when_the_sweep_is_killed(tmp_path):
    """A killed `dembc sweep` must not leave workers writing into the case folders."""
    import os
    import signal
    import subprocess
    import sys
    import time

    pidfile = tmp_path / "child.pid"
    script = tmp_path / "fake_sweep.py"
    script.write_text(f"""
import multiprocessing as mp, os, time
def child(ppid, path):
    from bridge.cases import watch_parent
    watch_parent(ppid)
    open(path, "w").write(str(os.getpid()))
    time.sleep(60)
if __name__ == "__main__":
    p = mp.get_context("spawn").Process(target=child, args=(os.getpid(), {str(pidfile)!r}))
    p.start(); time.sleep(60)
""")
    parent = subprocess.Popen([sys.executable, str(script)])
    t0 = time.time()
    while not pidfile.exists() or not pidfile.read_text():
        assert time.time() - t0 < 60, "worker did not start"
        time.sleep(0.1)
    child = int(pidfile.read_text())
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    t0 = time.time()
    while time.time() - t0 < 10:
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            break
        time.sleep(0.2)
        try:  # reap if it became our zombie (it is reparented to init, normally)
            os.waitpid(child, os.WNOHANG)
        except ChildProcessError:
            pass
    else:
        os.kill(child, signal.SIGKILL)
        raise AssertionError("worker still alive 10 s after its sweep was killed")
    assert time.time() - t0 < 5.0


def _exploding_run(real_run, times):
    """ShearRun.run that checkpoints, then sends a body far beyond 0.1 r_min/dt ``times``
    times, and afterwards shears normally."""
    calls = {"n": 0}

    def run(self, history, checkpoint_cb=None, **kw):
        calls["n"] += 1
        if calls["n"] > times:
            return real_run(self, history, checkpoint_cb=checkpoint_cb, **kw)
        s = self.sp.system
        s.run(20)
        checkpoint_cb()                      # a good checkpoint at this step
        s.B.v[0] = 1e3 * s.S.vmax
        s.run(50)
    return run


def test_runaway_restarts_from_the_checkpoint_with_a_smaller_time_step(tiny_run, tmp_path,
                                                                       monkeypatch):
    cfg, root, stats0 = tiny_run
    monkeypatch.setattr(sb.ShearRun, "run", _exploding_run(sb.ShearRun.run, 1))
    lines = []
    stats = sb.run_shear(cfg, tmp_path / "r", progress=False, log=lines.append,
                         specimen_folder=root / "a")
    assert any("continuing with dt" in ln for ln in lines)
    assert stats["run"]["dt"] == pytest.approx(sb.DT_RETRY_FACTOR * stats0["run"]["dt"], rel=1e-12)
    assert (tmp_path / "r" / "failed_state.npz").exists()
    from dem.io import read_history

    assert read_history(tmp_path / "r" / "history.csv")["u_x"][-1] >= cfg.u_max - 1e-9


def test_runaway_keeps_the_last_good_checkpoint_and_saves_the_state_in_the_folder(
        tiny_run, tmp_path, monkeypatch):
    """A runaway body must not overwrite the good checkpoint with the bad state."""
    from dem.system import SimulationError

    cfg, root, _ = tiny_run
    monkeypatch.setattr(sb.ShearRun, "run", _exploding_run(sb.ShearRun.run, 99))
    folder = tmp_path / "boom"
    with pytest.raises(SimulationError, match="is kept") as err:
        sb.run_shear(cfg, folder, progress=False, log=lambda *a: None, specimen_folder=root / "a")
    assert f"after {sb.MAX_DT_RETRIES} restart(s)" in str(err.value)
    ck = json.loads((folder / "checkpoint.json").read_text())
    assert (folder / "failed_state.npz").exists()
    good = System.load(folder / "checkpoint.npz", threads=1)
    assert good.step == ck["step"]
    assert np.max(np.linalg.norm(good.B.v, axis=1)) < good.S.vmax   # not the runaway state


def _bench(name):
    from script_loader import load_script

    return load_script("benchmarks", name)


def test_shear_acceptance_checks_on_synthetic_sweeps(tmp_path, capsys):
    acc = _bench("shear_acceptance")
    # (phi_peak, phi_res, eps_v, B, t_s, I_max) per R_n: passing values, then one failure each
    good = {0.01: (18.5, 18.1, 2e-4, 0.997, 1.3, 6e-5), 0.1: (23.7, 21.3, 5e-3, 0.97, 2.3, 7e-5),
            0.25: (33.0, 27.6, 0.03, 0.68, 5.3, 5e-4), 0.5: (44.8, 32.2, 0.07, 0.012, 20.6, 8e-4),
            1.0: (46.7, 32.0, 0.074, 0.0014, 21.2, 9e-4)}

    def write(root, vals):
        for rn, (pk, rs, ev, B, ts, I) in vals.items():
            d = root / f"spheres_rn{rn:g}"
            d.mkdir(parents=True)
            (d / "stats.json").write_text(json.dumps({
                "config": {"model": "spheres", "Rn": rn, "e0": 0.55},
                "results": {"phi_peak_deg": pk, "phi_res_deg": rs, "eps_v_res": ev, "B": B,
                            "A": 0.1, "t_s_d50": ts, "inertial_number_max": I},
                "run": {"grains": 1850, "wall_clock_s": 400.0}}))

    write(tmp_path / "ok", good)
    # sigma_n error column: from stats.json, else from history.csv (runs before the field)
    st = tmp_path / "ok" / "spheres_rn1" / "stats.json"
    st.write_text(st.read_text().replace('"A": 0.1,', '"A": 0.1, "sigma_n_err_max": 0.034,'))
    (tmp_path / "ok" / "spheres_rn0.5" / "history.csv").write_text(
        "u_x,sigma_n_err\n0.0,0.9\n0.001,-0.125\n0.002,0.02\n")
    assert acc.main([str(tmp_path / "ok"), "--json", str(tmp_path / "ok.json")]) == 0
    out = capsys.readouterr().out
    assert "| 0.0009 | 3.4 |" in out and "| 0.0008 | 12.5 |" in out
    assert "| 0.5 | 44.8 / 44 | 32.2 / 32 |" in out and "FAIL" not in out
    assert json.loads((tmp_path / "ok.json").read_text())["all_pass"] is True
    bad = dict(good)
    bad[0.5] = (47.0, 32.2, 0.07, 0.012, 20.6, 1.06e-3)   # peak above R_n = 1, I too high
    write(tmp_path / "bad", bad)
    assert acc.main([str(tmp_path / "bad")]) == 1
    out = capsys.readouterr().out
    assert "FAIL  phi_peak non-decreasing" in out and "FAIL  I <= 1e-3" in out
    assert "PASS  B non-increasing" in out and "PASS  R_n 1: B <= 0.2" in out
    assert acc.main([str(tmp_path / "none")]) == 2
    # R_n = 1 with the rotation above 5 % up to the top cell: t_s null, its lower bound counts
    top = dict(good)
    top[1.0] = (46.7, 32.0, 0.074, 0.0014, None, 9e-4)
    write(tmp_path / "top", top)
    st = tmp_path / "top" / "spheres_rn1" / "stats.json"
    st.write_text(st.read_text().replace('"t_s_d50": null', '"t_s_d50": null, "t_s_min_d50": 20.5'))
    assert acc.main([str(tmp_path / "top")]) == 0
    out = capsys.readouterr().out
    assert "| ≥ 20.5 / – |" in out and "PASS  R_n 1: t_s >= 6 d50: >= 20.5" in out
    write(tmp_path / "top_nobound", top)                 # no bound recorded: fails
    assert acc.main([str(tmp_path / "top_nobound")]) == 1
    assert "FAIL  R_n 1: t_s >= 6 d50: nan" in capsys.readouterr().out


def test_resume_compares_configs_with_new_fields_at_their_legacy_values():
    cfg = sb.make_config("quick", Rn=0.5)
    stored = json.loads(json.dumps(cfg.to_dict()))
    assert sb.config_changes(stored, cfg) == []
    # a folder written before the field existed ran with the servo limited to 1 v
    del stored["servo_vmax_factor"]
    assert cfg.servo_vmax_factor == 5.0
    assert sb.config_changes(stored, cfg) == ["servo_vmax_factor"]
    assert sb.config_changes(stored, sb.make_config("quick", Rn=0.5, overrides={
        "servo_vmax_factor": 1.0})) == []
    assert sb.config_changes(stored, sb.make_config("quick", Rn=1.0)) == ["Rn", "servo_vmax_factor"]


def test_sweep_refuses_a_finished_case_run_with_other_settings(tmp_path, capsys):
    """A finished case of other settings would be skipped silently and mixed into the sweep."""
    from bridge.cli import main

    case = tmp_path / "spheres_rn0.5"
    case.mkdir()
    old = sb.make_config("tiny", 0.5, "spheres").to_dict()
    del old["servo_vmax_factor"]                      # written before the field: factor 1
    (case / "config.json").write_text(json.dumps({"config": old}))
    (case / "stats.json").write_text("{}")
    assert main(["sweep", "--rn", "0.5", "--model", "spheres", "--preset", "tiny",
                 "-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "changed: servo_vmax_factor" in err[0]


def test_remeasure_from_the_residual_states_reproduces_the_run(tiny_run, tmp_path):
    """dembc remeasure measures the saved residual states again: with unchanged measures
    it writes the run's own stats.json results and profiles.csv, bit for bit."""
    import shutil

    from dem.scenarios.shear_remeasure import remeasure, residual_state_files

    cfg, root, stats = tiny_run
    copy = tmp_path / "copy"
    shutil.copytree(root / "a", copy)
    assert len(residual_state_files(copy)) == cfg.residual_snapshots
    new = remeasure(copy, log=lambda *a: None)
    assert json.dumps(new["results"]) == json.dumps(stats["results"])
    assert (copy / "profiles.csv").read_bytes() == (root / "a" / "profiles.csv").read_bytes()
    assert new["remeasured"]["states"] == cfg.residual_snapshots


@pytest.mark.parametrize("motion", ["held", "follow"])
def test_box_lateral_walls_held_or_following_the_top(tmp_path, motion):
    """Box mode: held lateral walls keep their height; following walls trail the top plate
    by at most one history interval of its motion.  N_bottom / N_top is reported."""
    cfg = sb.make_config("tiny", Rn=0.5, model="spheres",
                         overrides={"mode": "box", "lateral_walls": motion, "threads": 1})
    stats = sb.run_shear(cfg, tmp_path / motion, progress=False, log=lambda *a: None)
    from dem.io import read_history
    from dem.system import System

    h = read_history(tmp_path / motion / "history.csv")
    s = System.load(tmp_path / motion / "residual_04.npz")
    meta = json.loads((tmp_path / motion / "specimen.json").read_text())
    w = meta["walls"]
    spec = System.load(tmp_path / motion / "specimen.npz")
    dz_top = s.WS.disp[w["top"], 2] - spec.WS.disp[w["top"], 2]
    dz_left = s.WS.disp[w["left"], 2] - spec.WS.disp[w["left"], 2]
    if motion == "held":
        assert dz_left == 0.0
    else:
        step_dz = np.max(np.abs(np.diff(h["z_top"])))      # the top's largest move per row
        assert dz_top != 0.0 and abs(dz_left - dz_top) <= step_dz
    r = stats["results"]
    from dem.measure import residual_mean

    Nb, Nt = (residual_mean(h["u_x"], h[c], *cfg.residual)[0] for c in ("N_bottom", "N"))
    assert r["N_bottom_over_N_top_res"] == pytest.approx(Nb / Nt, rel=1e-12)
    # where the top plate's load sits: the residual states' mean e/L, recomputed here
    from dem import measure
    from dem.scenarios.shear_remeasure import residual_state_files

    ecc = []
    for path in residual_state_files(tmp_path / motion):
        st = System.load(path)
        cs = st.contacts()
        x_mid = 0.5 * cfg.length + st.WS.disp[w["left"], 0]
        ecc.append(measure.plate_load_eccentricity(cs.w_wall, cs.w_point, cs.w_force,
                                                   w["top"], x_mid, cfg.length))
    assert r["top_load_eccentricity"] == pytest.approx(np.mean(ecc), rel=1e-12)
    assert abs(r["top_load_eccentricity"]) < 0.5          # the resultant lies on the plate
    assert r["sigma_zz_mid_over_sigma_n"] > 0             # compression at mid-length
    # the core's void ratio (2 d50 off every wall): recomputed from the saved specimen, and
    # below the box's e0, which also counts the grooves and the walls' looser grain layers
    # (the quick box: 0.53 against 0.57, docs/shear_box.md "Void ratio")
    from dem.scenarios.shear_prep import core_void_ratio, load_specimen

    e_core = core_void_ratio(load_specimen(tmp_path / motion))
    assert r["e0_core"] == pytest.approx(e_core, rel=1e-12)
    assert r["e0_core"] < stats["config"]["e0"]
    # spheres without sphere_orientation: only the accumulated omega is known
    assert r["omega_readings"] is None and r["A_readings"] is None


def test_runaway_in_the_preparation_saves_the_state_in_the_run_folder(tmp_path, monkeypatch):
    """Not in the working directory (where it would be overwritten by the next case)."""
    from dem.scenarios import shear_prep
    from dem.system import SimulationError

    def exploding_compact(sp, log):
        s = sp.system
        s.B.v[0] = 1e3 * s.S.vmax
        s.run(5)

    monkeypatch.setattr(shear_prep, "_compact", exploding_compact)
    monkeypatch.chdir(tmp_path)
    cfg = sb.make_config("tiny", Rn=1.0, model="spheres", overrides={"threads": 1})
    with pytest.raises(SimulationError, match="failed_state.npz"):
        sb.run_shear(cfg, tmp_path / "r", progress=False, log=lambda *a: None)
    assert (tmp_path / "r" / "failed_state.npz").exists()
    assert not (tmp_path / "failed_state.npz").exists()


def test_box_load_columns_integrate_to_the_servo_load(tmp_path):
    """benchmarks/box_load_x.py: the top plate's column pressures of a box run, times the
    column areas, add up to the plate's contact load averaged over the residual states: no
    contact falls outside the columns.  (The load itself is the servo's; the tiny preset's
    fast loading swings it by up to 36 % between history rows, so it is not checked here.)"""
    from dem.scenarios.shear_remeasure import residual_state_files
    from dem.system import System
    from script_loader import load_script

    cfg = sb.make_config("tiny", Rn=1.0, model="spheres", overrides={"mode": "box", "threads": 1})
    sb.run_shear(cfg, tmp_path / "box", progress=False, log=lambda *a: None)
    c = load_script("benchmarks", "box_load_x").load_columns(str(tmp_path / "box"), columns=4)
    N = float(np.sum(c["p_top"]) * cfg.length * cfg.width / 4)
    top = json.loads((tmp_path / "box" / "specimen.json").read_text())["walls"]["top"]
    contact_N = []
    for path in residual_state_files(tmp_path / "box"):
        cs = System.load(path).contacts()
        contact_N.append(float(np.abs(cs.w_force[cs.w_wall == top, 2]).sum()))
    assert N == pytest.approx(np.mean(contact_N), rel=1e-12)
    assert c["states"] == cfg.residual_snapshots and len(c["x"]) == 4


def test_box_load_columns_refuse_a_periodic_run(tiny_run):
    from script_loader import load_script

    _, root, _ = tiny_run
    with pytest.raises(ValueError, match="box-mode"):
        load_script("benchmarks", "box_load_x").load_columns(str(root / "a"))


def test_specimen_from_reshears_the_same_specimen_and_refuses_other_settings(tiny_run, tmp_path, capsys):
    """dembc shear --specimen-from RUN: on RUN's thread count the rerun is RUN to the bit
    (history.csv byte for byte: nothing but the specimen is taken over); on two threads its
    first history row agrees to round-off; other settings are refused (exit 2, nothing
    written); the new folder holds the specimen it sheared."""
    from bridge.cli import main

    cfg, root, _ = tiny_run
    src = root / "a"
    base = ["shear", "--rn", "1", "--model", "spheres", "--preset", "tiny", "--quiet",
            "--specimen-from", str(src)]
    bad = tmp_path / "bad"
    assert main([*base, "--threads", "1", "--set", "u_max=8e-4", "-o", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "u_max differ" in err[0] and not bad.exists()
    assert main([*base[:-2], "--threads", "1", "--specimen-from", str(tmp_path / "none"),
                 "-o", str(bad)]) == 2
    assert "no specimen.npz" in capsys.readouterr().err and not bad.exists()

    same = tmp_path / "same"
    assert main([*base, "--threads", "1", "-o", str(same)]) == 0
    assert (same / "history.csv").read_bytes() == (src / "history.csv").read_bytes()
    assert (same / "specimen.npz").read_bytes() == (src / "specimen.npz").read_bytes()
    two = tmp_path / "two"
    assert main([*base, "--threads", "2", "-o", str(two)]) == 0
    from dem.io import read_history

    h1, h2 = read_history(src / "history.csv"), read_history(two / "history.csv")
    # one history row of a stiff tiny box: round-off grows from 1e-16 by a few orders
    assert h2["phi_w_deg"][0] == pytest.approx(h1["phi_w_deg"][0], rel=1e-6)


def test_reshear_with_yade_ridge_contacts(tiny_run, tmp_path):
    """--set facet_double_edge=true --specimen-from RUN: the same specimen under YADE's facet
    convention.  Grains resting on the R_n = 1 ridges get a second contact (YADE's tiny box:
    22 bottom contacts where dembc has 16, benchmarks/yade_shear/README.md); the flag is
    recorded in config.json and the specimen is taken over unchanged."""
    from bridge.cli import main
    from dem.scenarios.shear_prep import load_specimen

    cfg, root, _ = tiny_run
    src = root / "a"
    n_bottom = []
    for double in (False, True):
        sp = load_specimen(src, dataclasses.replace(cfg, facet_double_edge=double))
        s = sp.system
        s.run(1)
        n_bottom.append(int(s.WS.ncontact[sp.walls["bottom"]]))
    assert n_bottom[1] > n_bottom[0] > 0
    out = tmp_path / "yade_edges"
    assert main(["shear", "--rn", "1", "--model", "spheres", "--preset", "tiny", "--quiet",
                 "--threads", "1", "--set", "facet_double_edge=true", "--specimen-from", str(src),
                 "-o", str(out)]) == 0
    assert json.loads((out / "config.json").read_text())["config"]["facet_double_edge"] is True
    assert (out / "specimen.npz").read_bytes() == (src / "specimen.npz").read_bytes()
    # the saved states keep the convention (a resumed or remeasured run goes on with it)
    from dem.scenarios.shear_remeasure import residual_state_files

    state = System.load(residual_state_files(out)[0])
    assert state.contact.facet_double_edge is True
