"""benchmarks/omega_readings.py on a synthetic run: grains turned about y alone by less than
pi read the same in every reading; one grain turned by 4 rad wraps in the orientation readings
(4 - 2 pi), as YADE's State.rot() does (tests/test_wall_measures.py)."""
import json
import math

import numpy as np
import pytest

from script_loader import load_script


def _run(tmp_path, theta):
    d50, rn, L = 0.5e-3, 0.5, 16e-3
    n = len(theta)
    X = np.zeros((n, 3))
    X[:, 0] = 0.5 * L
    X[:, 2] = rn * d50 + 0.5 * d50          # the lowest layer
    q = np.stack([np.cos(theta / 2), 0 * theta, np.sin(theta / 2), 0 * theta], axis=1)
    q0 = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    u = np.full((n, 3), 2e-3)
    th = np.zeros((n, 3))
    th[:, 1] = theta
    run = tmp_path / "clumps_rn0.5_seed1"
    run.mkdir()
    np.savez(run / "residual_00.npz", **{"B.x": X, "B.q": q, "B.theta": th, "B.u": u,
                                         "extra.q0": q0})
    st = {"config": {"resolved": {"model": "clumps", "Rn": rn, "d50": d50, "length": L}},
          "results": {"interface_grains": n, "A_readings": {"accumulated": 0.1, "rotvec": 0.05,
                                                             "yade_rot": 0.05}}}
    (run / "stats.json").write_text(json.dumps(st))
    return run


def test_layer_readings_agree_below_pi_and_wrap_beyond(tmp_path):
    bench = load_script("benchmarks", "omega_readings")
    theta = np.array([0.5, 1.0, 4.0])
    run = _run(tmp_path, theta)
    cfg = json.loads((run / "stats.json").read_text())["config"]["resolved"]
    lay = bench.layer_readings(str(run), cfg)
    d50_over_u = 0.5e-3 / 2e-3
    assert lay["grains"] == 3
    assert math.isclose(lay["A"]["accumulated"], theta.mean() * d50_over_u, rel_tol=1e-12)
    wrapped = np.array([0.5, 1.0, 4.0 - 2 * math.pi]).mean() * d50_over_u
    assert math.isclose(lay["A"]["rotvec"], wrapped, rel_tol=1e-12)
    assert math.isclose(lay["A"]["yade_rot"], wrapped, rel_tol=1e-12)  # q0 the identity
    assert math.isclose(lay["past_pi"], 1 / 3, rel_tol=1e-12)
    assert np.allclose(lay["below_pi"], (0.75, 0.75), rtol=1e-12, atol=0)


def test_a_folder_without_stats_is_refused_with_nothing_printed(tmp_path, capsys):
    bench = load_script("benchmarks", "omega_readings")
    run = _run(tmp_path, np.array([0.5]))
    assert bench.main([str(run), str(tmp_path / "missing")]) == 2
    out = capsys.readouterr()
    assert out.out == "" and "missing" in out.err
    assert bench.main([str(run)]) == 0
    assert "| 0.200 |" in capsys.readouterr().out  # Table 3, clumps at R_n 0.5


#: the four clumps' rotations about y [rad] and x-displacements [m] at the two snapshots of
#: :func:`_clumps_history_run` (u_x = 1 and 2 mm); one grain turns past pi
THETAS = np.array([[0.2, 0.4, 0.1, 0.3], [1.0, 2.0, 0.5, 4.0]])
U = np.array([[1e-3, 1e-3, 2e-3, 2e-3], [2e-3, 2e-3, 3e-3, 3e-3]])


def _finish(run, cfg):
    """The stats.json that marks a run finished (its resolved configuration)."""
    (run / "stats.json").write_text(json.dumps({"config": {"resolved": cfg}, "results": {}}))


def _clumps_history_run(tmp_path, thetas, u):
    """Four 4-member clumps of random shape and random orientation q0 at the start of
    shearing, turned about the global y by theta[k][g] at snapshot k (u_x = k mm); one
    clump straddles the periodic y face.  Written as dembc writes a run: particles.pvd and
    particles_*.vtu, residual_00.npz (levers, q0) and a last residual state."""
    from dem import quat
    from dem.io import write_particles_vtu, write_pvd

    d50, rn, L, D = 0.5e-3, 0.5, 16e-3, 3e-3
    rng = np.random.default_rng(3)
    n, k = thetas.shape[1], 4
    pb = rng.normal(0.0, 0.2 * d50, (n, k, 3))
    pb -= pb.mean(axis=1, keepdims=True) + rng.normal(0.0, 0.05 * d50, (n, 1, 3))
    q0 = quat.random_quaternions(n, rng)
    X = np.column_stack([0.5 * L + np.arange(n) * d50, np.full(n, 0.5 * D),
                         np.full(n, rn * d50 + 0.5 * d50)])
    X[0, 1] = 0.02 * d50                           # its members cross y = 0
    run = tmp_path / "clumps_rn0.5_seed1"
    run.mkdir()
    pvd = []
    for s, th in enumerate(thetas):
        qy = np.stack([np.cos(th / 2), 0 * th, np.sin(th / 2), 0 * th], axis=1)
        q = quat.mul(qy, q0)                       # the net rotation about y, then q0
        x = X[:, None, :] + np.einsum("nij,nkj->nki", quat.rotmat(q), pb)
        x[:, :, 1] %= D                            # members wrapped into the periodic box
        name = f"particles_{s:04d}.vtu"
        write_particles_vtu(run / name, x.reshape(-1, 3), np.full(n * k, 0.1 * d50),
                            {"grain_id": np.repeat(np.arange(n), k),
                             "rotation_y": np.repeat(th, k),
                             "displacement": np.repeat(np.column_stack(
                                 [u[s], 0 * th, 0 * th]), k, axis=0)})
        pvd.append((1e-3 * (s + 1), name))
    write_pvd(run / "particles.pvd", pvd)
    np.savez(run / "residual_00.npz", **{"M.pb": pb.reshape(-1, 3), "extra.q0": q0,
                                         "M.body": np.repeat(np.arange(n), k)})
    np.savez(run / "residual_01.npz", **{"B.q": q})
    cfg = {"model": "clumps", "Rn": rn, "d50": d50, "length": L, "width": D, "mode": "box"}
    return run, cfg


def test_history_recovers_the_rotations_and_reads_both_readings(tmp_path):
    """A(u_x) of the recovered rotations: accumulated = mean theta d50/u; rotvec wraps the
    4 rad grain to 4 - 2 pi; the recovered rotations equal the stored last q to round-off."""
    bench = load_script("benchmarks", "omega_readings")
    thetas, u = THETAS, U
    run, cfg = _clumps_history_run(tmp_path, thetas, u)
    _finish(run, cfg)
    h = bench.history(str(run), cfg)
    assert h["check"] < 1e-12                      # rotations from the member centres
    d50 = cfg["d50"]
    for row, th, uu, ux in zip(h["rows"], thetas, u, (1e-3, 2e-3)):
        assert row["grains"] == 4 and row["u_x"] == ux
        assert math.isclose(row["B"], uu.mean() / ux, rel_tol=1e-12)
        assert math.isclose(row["A"]["accumulated"], th.mean() * d50 / uu.mean(), rel_tol=1e-12)
        wrapped = np.where(th > math.pi, th - 2 * math.pi, th)
        assert math.isclose(row["A"]["rotvec"], wrapped.mean() * d50 / uu.mean(), rel_tol=1e-9)
    # spheres have no rotation history in their snapshots
    assert bench.history(str(run), {**cfg, "model": "spheres"}) is None


def test_yade_history_reads_the_layer_and_matches_the_grains_one_by_one(tmp_path, capsys):
    """YADE snapshots (yshear.py's yade_snap_*.npz) read with the same lowest layer; where
    YADE's grains turned 1.5x dembc's, the grain-by-grain slope reads 1.5 with r = 1."""
    bench = load_script("benchmarks", "omega_readings")
    thetas, u = THETAS, U
    run, cfg = _clumps_history_run(tmp_path, thetas, u)
    h = bench.history(str(run), cfg)
    yade = tmp_path / "yade"
    yade.mkdir()
    for s, row in enumerate(h["rows"]):
        X = np.column_stack([0.5 * cfg["length"] + np.arange(4) * cfg["d50"], np.zeros(4),
                             np.full(4, 0.75 * cfg["d50"])])
        X[3, 2] = 5 * cfg["d50"]                   # above the layer: not counted
        th = np.zeros((4, 3))
        th[:, 1] = 1.5 * thetas[s]
        uu = np.zeros((4, 3))
        uu[:, 0] = u[s]
        np.savez(yade / f"yade_snap_{s:03d}.npz", X=X, u=uu, theta=th, u_box=row["u_x"],
                 x_mid=0.5 * cfg["length"], step=s)
    y = bench.yade_history(str(yade), cfg)
    assert [r["grains"] for r in y] == [3, 3]
    for r, th, uu in zip(y, thetas, u):
        assert math.isclose(r["A"], 1.5 * th[:3].mean() * cfg["d50"] / uu[:3].mean(), rel_tol=1e-12)
    for r, d in zip(y, h["rows"]):
        slope, corr = bench.grain_match(d["theta"], r["theta"], d["layer"])
        assert math.isclose(slope, 1.5, rel_tol=1e-12) and math.isclose(corr, 1.0, rel_tol=1e-12)
    # the script needs a stats.json for the run's configuration
    _finish(run, cfg)
    assert bench.main(["--history", "--yade", str(yade), str(run)]) == 0
    assert "1.500, 1.000" in capsys.readouterr().out
    assert bench.main(["--yade", str(yade), str(run)]) == 2      # --yade needs --history
    assert bench.main(["--history", "--yade", str(yade), str(run), str(run)]) == 2


def test_history_of_a_run_in_progress_takes_the_start_frames_from_the_specimen(tmp_path, capsys):
    """A running clumps run has config.json and specimen.npz (levers, q0) but no residual
    state nor stats.json yet: the same A(u_x), no check, and the script prints it."""
    bench = load_script("benchmarks", "omega_readings")
    thetas, u = THETAS, U
    run, cfg = _clumps_history_run(tmp_path, thetas, u)
    _finish(run, cfg)
    done = bench.history(str(run), cfg)
    r0 = np.load(run / "residual_00.npz")
    np.savez(run / "specimen.npz", **{"M.pb": r0["M.pb"], "M.body": r0["M.body"],
                                      "B.q": r0["extra.q0"]})
    for f in ("residual_00.npz", "residual_01.npz", "stats.json"):
        (run / f).unlink()
    (run / "config.json").write_text(json.dumps({"config": cfg}))
    h = bench.history(str(run), cfg)
    assert h["check"] is None
    for a, b in zip(h["rows"], done["rows"]):
        assert a["A"] == pytest.approx(b["A"], rel=1e-12) and a["B"] == b["B"]
    assert bench.main(["--history", str(run)]) == 0
    assert "run in progress, not checked" in capsys.readouterr().out
    assert bench.main([str(run)]) == 2            # the cell readings need a finished run
