"""benchmarks/yade_shear/compare.py measures a YADE state as dembc measures its own (issue 17,
item 6): a dembc residual state written in yshear.py's dump format and measured through
``compare.YadeState`` gives dembc's own interface sample, value for value.  YADE itself is
not needed (nor imported)."""
import json

import numpy as np
import pytest

from dem.scenarios import shear_box as sb
from dem.scenarios.shear_remeasure import residual_state_files, run_at_state
from dem.scenarios.shear_run import ShearRun
from script_loader import load_script

# the DEM kernels compiled once for the whole run (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("dem_kernels_compiled")


def _as_yade_dump(run: ShearRun) -> dict:
    """The arrays yshear.py's dump() writes, taken from a dembc state (spheres: member =
    grain)."""
    s = run.sp.system
    cs = s.contacts()
    return {"X": s.B.x.copy(), "u": s.B.u.copy(), "theta": s.B.theta.copy(), "rad": s.M.rad.copy(),
            "p_i": cs.i, "p_j": cs.j, "p_force": cs.force, "p_point": cs.point,
            "p_normal": cs.normal, "p_moment": cs.moment, "p_overlap": cs.overlap,
            "w_member": cs.w_member, "w_wall": cs.w_wall, "w_force": cs.w_force,
            "w_point": cs.w_point, "w_normal": cs.w_normal, "w_moment": cs.w_moment,
            "w_overlap": cs.w_overlap, "u_box": run.u_x(), "x_mid": run.x_mid(),
            "z_top": run.sp.top_height()}


def _same(a, b, key=""):
    if isinstance(a, dict):
        assert set(a) == set(b), key
        for k in a:
            _same(a[k], b[k], f"{key}.{k}")
    elif isinstance(a, (list, tuple, np.ndarray)):
        np.testing.assert_array_equal(np.asarray(a, float), np.asarray(b, float), err_msg=key)
    elif isinstance(a, float) and np.isnan(a):
        assert np.isnan(b), key
    else:
        assert a == b, key


def test_a_dembc_state_in_yade_dump_format_measures_as_dembc_measures_it(tmp_path):
    cfg = sb.make_config("tiny", Rn=1.0, model="spheres", overrides={"mode": "box", "threads": 1})
    sb.run_shear(cfg, tmp_path / "box", progress=False, log=lambda *a: None)
    meta = json.loads((tmp_path / "box" / "specimen.json").read_text())
    walls = {k: int(v) for k, v in meta["walls"].items()}
    run = run_at_state(tmp_path / "box", residual_state_files(tmp_path / "box")[-1], threads=1)
    own = run.interface_sample()

    compare = load_script("benchmarks/yade_shear", "compare")
    st = compare.YadeState(cfg, _as_yade_dump(run), walls, meta["info"]["z_top0"])
    assert st.u_x() == run.u_x() and st.x_mid() == run.x_mid()
    yade = st.interface_sample()
    # the box-mode keys are there (the top plate's load eccentricity needs the top wall id)
    assert np.isfinite(own["top_e_over_L"])
    _same(own, yade)


def test_every_reading_of_C_is_printed_for_both_codes():
    compare = load_script("benchmarks/yade_shear", "compare")
    lines = compare.readings_table({"C_readings": {"sum.total.grain": 3.265, "abs.force.grain": 1.89}},
                                   {"C_readings": {"sum.total.grain": 2.563, "abs.force.grain": 1.88}})
    assert lines[2:] == ["| abs.force.grain | 1.89 | 1.88 |", "| sum.total.grain | 3.265 | 2.563 |"]
    assert compare.readings_table({}, {"C_readings": {"sum.total.grain": 1.0}}) == []


def test_the_long_window_is_the_mean_friction_of_its_rows():
    """phi over rows u_x >= 0.4 u_max: atan of the summed forces (rows of equal steps)."""
    cmp = load_script("benchmarks/yade_shear", "compare")
    u = np.arange(1, 11) * 5e-4                   # rows to u_max = 5 mm; 2 mm is row 4
    T = np.where(u >= 2e-3, 3.0, 100.0)           # the early rows must not count
    N = np.where(u >= 2e-3, np.linspace(3.0, 5.0, 10), 1.0)
    h = {"u_x": u, "T": T, "N": N, "T_bottom": 0.5 * T, "N_bottom": N}
    got = cmp.long_window(h, 5e-3)
    sel = u >= 2e-3 - 1e-12
    assert got["phi_w_long_deg"] == pytest.approx(np.degrees(np.arctan(T[sel].sum() / N[sel].sum())),
                                                  rel=1e-12)
    assert got["phi_bottom_long_deg"] == pytest.approx(
        np.degrees(np.arctan(0.5 * T[sel].sum() / N[sel].sum())), rel=1e-12)
    assert cmp.long_window({k: v[:3] for k, v in h.items()}, 5e-3) == {}


@pytest.fixture(scope="module")
def clumps_box(tmp_path_factory):
    """A tiny box-mode clumps run (4-sphere grains: members differ from grains)."""
    folder = tmp_path_factory.mktemp("clumps") / "box"
    cfg = sb.make_config("tiny", Rn=1.0, model="clumps", overrides={"mode": "box", "threads": 1})
    sb.run_shear(cfg, folder, progress=False, log=lambda *a: None)
    return cfg, folder


def test_a_clumps_state_in_yade_dump_format_measures_as_dembc_measures_it(clumps_box):
    cfg, folder = clumps_box
    meta = json.loads((folder / "specimen.json").read_text())
    walls = {k: int(v) for k, v in meta["walls"].items()}
    run = run_at_state(folder, residual_state_files(folder)[-1], threads=1)
    s = run.sp.system
    assert s.n_members == 4 * s.n_bodies
    own = run.interface_sample()
    dump = {**_as_yade_dump(run), "mx": s.M.x.copy(), "body": s.M.body.copy()}
    compare = load_script("benchmarks/yade_shear", "compare")
    yade = compare.YadeState(cfg, dump, walls, meta["info"]["z_top0"]).interface_sample()
    # a YADE dump holds no orientations, so only the accumulated reading of omega is there
    assert own.pop("omega_interface_readings") and not yade.pop("omega_interface_readings")
    _same(own, yade)


def test_export_of_a_clumps_specimen_rebuilds_each_grain_from_its_members(clumps_box, tmp_path):
    from dem.quat import rotate
    from dembc_common.validate import ConfigError

    cfg, folder = clumps_box
    export = load_script("benchmarks/yade_shear", "export_specimen")
    meta = export.export(str(folder), str(tmp_path / "yade"))
    z = np.load(tmp_path / "yade" / "yade_input.npz")
    assert meta["model"] == "clumps" and meta["n_members"] == 4 * meta["n_grains"]
    assert meta["shear"]["snapshot_du"] == cfg.snapshot_du
    assert len(z["bm"]) == meta["n_grains"] and np.bincount(z["body"]).tolist() == [4] * meta["n_grains"]
    # yshear.py builds each clump from these members: they are the grain's rigid body
    d = z["x"] - z["bx"][z["body"]] - rotate(z["bq"][z["body"]], z["pb"])
    d[:, 1] -= cfg.width * np.round(d[:, 1] / cfg.width)
    assert np.abs(d).max() < 1e-9 * z["rad"].min()
    # a member moved off its grain by 1e-6 of its radius is refused, naming the defect
    s = run_at_state(folder, residual_state_files(folder)[-1], threads=1).sp.system
    M = s.M._replace(x=s.M.x.copy())
    M.x[5, 0] += 1e-6 * M.rad[5]
    with pytest.raises(ConfigError, match="radii off its grain"):
        export._check_members("run", s.B, M, cfg.width)
