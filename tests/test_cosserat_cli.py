"""dembc layer: each wall mode from the paper's laws and from a laws.json; outputs; bad input."""
import csv
import json

import meshio
import numpy as np
import pytest

from bridge.cli import main
from cosserat.output import PROFILE_COLUMNS


def _run(tmp_path, *args, name="fe"):
    out = tmp_path / name
    rc = main(["layer", *args, "--quiet", "-o", str(out)])
    return rc, out


@pytest.mark.parametrize("bc,rn", [("kinematic", 0.3), ("static", 0.3), ("fixed", 0.3), ("static", 1.0)])
def test_layer_modes_paper_laws(tmp_path, bc, rn):
    rc, out = _run(tmp_path, "--rn", str(rn), "--bc", bc, "--material", "elastic", "--u-max", "2e-4",
                   "--save-every", "1e-4")
    assert rc == 0
    d = json.loads((out / "result.json").read_text())
    assert d["schema"] == "dembc.fe_result" and d["schema_version"] == 1 and d["status"] == "converged"
    mode = "fixed" if rn >= 0.75 else bc
    assert d["wall_mode"] == mode
    # bridge.laws gives A = B = 0 in the fully rough regime (omega = u = v = 0)
    assert (d["A"], d["B"]) == pytest.approx((0.5 * rn, 1 - rn) if rn < 0.75 else (0.0, 0.0))
    p = d["parameters"]
    for k in ("G", "nu", "Gc", "Mc", "l", "H", "sigma_n"):
        assert p[k] is not None
    assert p["H"] == 0.02 and p["sigma_n"] == 1e5 and p["l"] == 0.5e-3 and p["Mc"] == pytest.approx(2 * 30e6 * 0.25e-6)
    h = d["history"]
    assert len(h["U"]) == len(h["tau"]) == len(h["phi_w_deg"]) == len(h["eps_v"])
    assert h["U"][-1] == pytest.approx(2e-4)
    assert np.allclose(np.degrees(np.arctan(np.array(h["tau"]) / 1e5)), h["phi_w_deg"])
    imp = d["implied"]
    if mode == "kinematic":
        assert imp["A"] == pytest.approx(0.15, rel=1e-9) and imp["B"] == pytest.approx(0.7, rel=1e-12)
    elif mode == "static":
        assert imp["B"] == pytest.approx(0.7, rel=1e-12) and imp["C"] == pytest.approx(1 / 0.3, rel=1e-8)
    else:
        assert h["u_w"][-1] == 0 and h["omega_w"][-1] == 0
    # profiles.csv: DEM-compatible columns, one block per saved U, 40 bins of 1 d50
    rows = list(csv.DictReader((out / "profiles.csv").open()))
    assert tuple(rows[0].keys()) == PROFILE_COLUMNS
    Us = sorted({float(r["U"]) for r in rows})
    assert Us == pytest.approx([1e-4, 2e-4])
    assert len(rows) == 2 * 40
    assert float(rows[0]["h_d50"]) == 0.5 and float(rows[39]["h_d50"]) == 39.5
    # XDMF time series readable by meshio (ParaView reads the same file)
    with meshio.xdmf.TimeSeriesReader(str(out / "fields.xdmf")) as r:
        pts, cells = r.read_points_cells()
        assert r.num_steps == 2
        t, pd, cd = r.read_data(1)
    assert t == pytest.approx(2e-4) and {"u", "omega"} <= set(pd) and "gamma_p" in cd
    assert not list(out.glob("*.h5")) and (out / "fields_final.vtu").exists()
    assert (out / "material.toml").exists()


def test_layer_plastic_from_laws_json(tmp_path):
    from bridge.laws import Laws

    laws = tmp_path / "laws.json"
    Laws.paper().write(laws)
    args = ["--rn", "0.5", "--bc", "static", "--u-max", "1e-3", "--save-every", "5e-4"]
    rc1, out1 = _run(tmp_path, "--laws", str(laws), *args, name="a")
    rc2, out2 = _run(tmp_path, *args, name="b")
    assert rc1 == rc2 == 0
    d1 = json.loads((out1 / "result.json").read_text())
    d2 = json.loads((out2 / "result.json").read_text())
    assert d1["history"]["tau"] == d2["history"]["tau"]
    assert d1["laws"]["source"].endswith("laws.json") and d1["C"] == 2.0
    assert d1["material"]["model"] == "sand" and d1["phi_w_peak_deg"] > 20
    assert d1["implied"]["C"] == pytest.approx(2.0, rel=1e-8)


def test_layer_material_file(tmp_path):
    f = tmp_path / "m.toml"
    f.write_text('model = "elastic"\nG = 2e7\nnu = 0.3\nl_d50 = 1.0\n')
    rc, out = _run(tmp_path, "--rn", "0.2", "--material", str(f), "--u-max", "1e-4")
    assert rc == 0
    d = json.loads((out / "result.json").read_text())
    assert d["parameters"]["G"] == 2e7 and d["parameters"]["nu"] == 0.3 and d["parameters"]["Gc"] == 1e7


@pytest.mark.parametrize("args,msg", [
    (["--rn", "-0.1"], "R_n"),
    (["--rn", "0.3", "--laws", "missing_laws.json"], "no such file"),
    (["--rn", "0.3", "--h", "1e-3"], "mesh too coarse"),
    (["--rn", "0.3", "--material", "nope.toml"], "no such file"),
    (["--rn", "0.3", "--height", "-1"], "--height"),
    (["--rn", "0.3", "--material", "BADTOML"], "unknown material key"),
])
def test_layer_bad_input(tmp_path, capsys, args, msg):
    bad = tmp_path / "bad.toml"
    bad.write_text("G = 3e7\nfriction = 30\n")
    args = [str(bad) if a == "BADTOML" else a for a in args]
    rc = main(["layer", *args, "--quiet", "-o", str(tmp_path / "o")])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dembc layer: error:") and msg in err[0]


def test_layer_law_B_outside_range(tmp_path, capsys, monkeypatch):
    """A law value B outside [0, 1] (e.g. from a laws.json without clamping) is bad input: exit 2."""
    import bridge.laws

    monkeypatch.setattr(bridge.laws.Laws, "evaluate",
                        lambda self, Rn: {"Rn": Rn, "A": 0.1, "B": 1.3, "C": 3.0, "regime": "interface"})
    rc = main(["layer", "--rn", "0.3", "--quiet", "-o", str(tmp_path / "o")])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "outside [0, 1]" in err[0]
