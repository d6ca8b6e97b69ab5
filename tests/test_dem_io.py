"""Run-folder I/O (dem.io): atomic writes, resumable history, VTU/PVD, profiles, config."""
import dataclasses
import json
import math
import os
import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest

from dem import io as dio
from dembc_common.files import atomic_output


def _no_temp(folder):
    return [p.name for p in folder.iterdir() if p.name.startswith(".")] == []


def test_atomic_json_failure_keeps_old_file_and_leaves_no_temp(tmp_path):
    p = tmp_path / "stats.json"
    dio.atomic_write_json(p, {"a": 1})
    with pytest.raises(TypeError, match="cannot write object"):
        dio.atomic_write_json(p, {"a": 2, "bad": object()})
    assert dio.read_json(p) == {"a": 1}
    assert _no_temp(tmp_path)
    # a failure while writing (not serializing) also cleans up

    with pytest.raises(RuntimeError):
        with atomic_output(p) as tmp:
            with open(tmp, "w") as fh:
                fh.write("partial")
            raise RuntimeError("disk full")
    assert dio.read_json(p) == {"a": 1} and _no_temp(tmp_path)
    dio.atomic_write_text(tmp_path / "sub" / "x.txt", "hi")       # creates the folder
    assert (tmp_path / "sub" / "x.txt").read_text() == "hi"


def test_json_nan_inf_numpy_and_dataclasses(tmp_path):
    @dataclasses.dataclass(frozen=True)
    class Cfg:
        Rn: float
        box: tuple
        n: np.int64

    obj = {"cfg": Cfg(0.5, (0.1, 5e-3, 0.02), np.int64(7)), "A": float("nan"),
           "big": np.float64(np.inf), "arr": np.array([1.0, np.nan, -np.inf]), 3: True,
           "path": tmp_path / "a"}
    p = tmp_path / "s.json"
    dio.atomic_write_json(p, obj)
    text = p.read_text()
    assert "NaN" not in text and "Infinity" not in text         # strict JSON
    d = json.loads(text)
    assert d["cfg"] == {"Rn": 0.5, "box": [0.1, 0.005, 0.02], "n": 7}
    assert d["A"] is None and d["big"] is None and d["arr"] == [1.0, None, None]
    assert d["3"] is True and d["path"] == str(tmp_path / "a")
    dio.atomic_write_json(p, obj, nonfinite="string")
    d = dio.read_json(p)
    assert (d["A"], d["big"], d["arr"]) == ("NaN", "Infinity", [1.0, "NaN", "-Infinity"])


def test_history_resume_truncates_rows_beyond_the_step(tmp_path):
    p = tmp_path / "history.csv"
    cols = ["step", "u_x", "phi_w_deg", "eps_v"]
    with dio.History(p, cols) as h:
        for k in range(1, 6):
            h.append({"step": 100 * k, "u_x": 1e-5 * k, "phi_w_deg": 30.0 + k,
                      "eps_v": math.nan if k == 2 else 1e-4 * k})
    # simulate a crash in the middle of a row
    with open(p, "a") as fh:
        fh.write("600,6e-05,3")
    r = dio.read_history(p)
    np.testing.assert_array_equal(r["step"], [100, 200, 300, 400, 500])
    assert r["step"].dtype == np.int64
    assert math.isnan(r["eps_v"][1]) and r["eps_v"][2] == 1e-4 * 3    # repr: exact
    assert r["u_x"][2] == 1e-5 * 3
    # resume from the checkpoint at step 300: rows 400, 500 and the partial line go
    h = dio.History.resume(p, 300, columns=cols)
    h.append([400, 4.5e-5, 40.0, 1e-3])
    h.close()
    r = dio.read_history(p)
    np.testing.assert_array_equal(r["step"], [100, 200, 300, 400])
    assert r["u_x"][-1] == 4.5e-5 and r["phi_w_deg"][-1] == 40.0
    assert _no_temp(tmp_path)
    with pytest.raises(ValueError, match="differs"):
        dio.History.resume(p, 300, columns=["step", "x"])
    with pytest.raises(KeyError, match="unknown"):
        dio.History(tmp_path / "h2.csv", ["step"]).append({"stp": 1})
    # resume of an absent file starts a fresh one
    h3 = dio.History.resume(tmp_path / "h3.csv", 0, columns=["step", "a"])
    h3.append({"step": 1})
    h3.close()
    assert math.isnan(dio.read_history(tmp_path / "h3.csv")["a"][0])


def test_profiles_csv_round_trip(tmp_path):
    p = tmp_path / "profiles.csv"
    h = (np.arange(4) + 0.5) * 0.5e-3
    cols = {"h": h, "h_d50": h / 0.5e-3, "omega": [0.1, np.nan, 0.3, 0.4],
            "count": np.array([3, 0, 2, 1])}
    dio.write_profiles_csv(p, cols)
    r = dio.read_profiles_csv(p)
    assert list(r) == ["h", "h_d50", "omega", "count"]
    np.testing.assert_array_equal(r["h"], h)
    np.testing.assert_array_equal(r["count"], [3, 0, 2, 1])
    assert math.isnan(r["omega"][1]) and r["omega"][3] == 0.4
    with pytest.raises(ValueError, match="different lengths"):
        dio.write_profiles_csv(p, {"a": [1, 2], "b": [1]})


def test_particles_vtu_round_trip_with_meshio(tmp_path):
    rng = np.random.default_rng(1)
    X = rng.random((5, 3)) * 1e-3
    r = np.array([0.1, 0.2, 0.3, 0.25, 0.15]) * 1e-3
    v = rng.random((5, 3))
    p = tmp_path / "particles_000001.vtu"
    dio.write_particles_vtu(p, X, r, {"grain_id": np.array([0, 0, 1, 2, 2]), "velocity": v,
                                      "rotation_y": np.linspace(0, 1, 5)})
    m = meshio.read(p)
    np.testing.assert_array_equal(m.points, X)
    np.testing.assert_array_equal(m.point_data["radius"], r)
    np.testing.assert_array_equal(m.point_data["velocity"], v)
    np.testing.assert_array_equal(m.point_data["grain_id"], [0, 0, 1, 2, 2])
    assert m.cells[0].type == "vertex" and len(m.cells[0].data) == 5
    assert _no_temp(tmp_path)
    with pytest.raises(ValueError, match="rows"):
        dio.write_particles_vtu(p, X, r, {"bad": np.zeros(4)})


def test_mesh_vtu_round_trip(tmp_path):
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]])
    F = np.array([[0, 1, 2], [0, 2, 3]])
    p = tmp_path / "walls.vtu"
    dio.write_mesh_vtu(p, V, F, {"wall_id": np.array([0, 1])})
    m = meshio.read(p)
    np.testing.assert_array_equal(m.points, V)
    np.testing.assert_array_equal(m.cells[0].data, F)
    np.testing.assert_array_equal(m.cell_data["wall_id"][0], [0, 1])


def test_pvd_is_xml_with_the_entries(tmp_path):
    p = tmp_path / "particles.pvd"
    entries = [(0.0, "particles_000000.vtu"), (0.05, "particles_000001.vtu"),
               (0.1, "walls_000002.vtu", 1)]
    dio.write_pvd(p, entries)
    root = ET.parse(p).getroot()
    assert root.tag == "VTKFile" and root.get("type") == "Collection"
    ds = root.findall("./Collection/DataSet")
    assert [(float(d.get("timestep")), d.get("file"), d.get("part")) for d in ds] == [
        (0.0, "particles_000000.vtu", "0"), (0.05, "particles_000001.vtu", "0"),
        (0.1, "walls_000002.vtu", "1")]
    assert dio.read_pvd(p)[1] == (0.05, "particles_000001.vtu", 0)
    assert _no_temp(tmp_path)


def test_resolved_config_has_versions_and_date():
    @dataclasses.dataclass(frozen=True)
    class C:
        d50: float = 0.5e-3
        seed: int = 3
        tol: float = float("nan")

    rec = dio.resolved_config(C(), preset="quick")
    assert rec["config"] == {"d50": 0.5e-3, "seed": 3, "tol": None}
    assert rec["preset"] == "quick"
    assert rec["versions"]["numpy"] == np.__version__
    assert set(rec["versions"]) >= {"dembc", "numpy", "numba", "scipy", "python"}
    assert rec["date"][:2] == "20" and rec["date"].endswith("+00:00")
    json.dumps(rec, allow_nan=False)


def test_host_cpu_reads_model_and_code_flags(tmp_path):
    # two processors listed: the first model name and flags line count; only the flags that
    # change numba's generated code are kept, in _CPU_FLAGS order
    p = tmp_path / "cpuinfo"
    p.write_text("processor\t: 0\nmodel name\t: AMD EPYC 9B45\n"
                 "flags\t\t: fpu sse4_2 avx2 fma avx512f avx512vl bmi2\n\n"
                 "processor\t: 1\nmodel name\t: other\nflags\t\t: fpu\n")
    cpu = dio.host_cpu(str(p))
    assert cpu["model"] == "AMD EPYC 9B45"
    assert cpu["flags"] == ["sse4_2", "avx2", "fma", "avx512f", "avx512vl"]
    assert cpu["logical_cores"] == os.cpu_count()
    absent = dio.host_cpu(str(tmp_path / "none"))
    assert absent["flags"] is None
    assert "cpu" in dio.resolved_config(None)
