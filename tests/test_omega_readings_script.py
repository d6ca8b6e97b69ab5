"""benchmarks/omega_readings.py on a synthetic run: grains turned about y alone by less than
pi read the same in every reading; one grain turned by 4 rad wraps in the orientation readings
(4 - 2 pi), as YADE's State.rot() does (tests/test_wall_measures.py)."""
import json
import math

import numpy as np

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
