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
