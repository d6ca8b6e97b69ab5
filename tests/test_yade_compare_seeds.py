"""benchmarks/yade_shear/compare_seeds.py: dembc against YADE over several specimens, judged
on the mean of the paired differences (YADE itself is not needed)."""
import json
import math

import pytest

from script_loader import load_script


def _cs():
    return load_script("benchmarks/yade_shear", "compare_seeds")


def _res(phi_res, B=0.05, t_s=7.0, zone="attached"):
    return {"phi_peak_deg": 60.0, "phi_res_deg": phi_res, "phi_bottom_res_deg": phi_res - 5.0,
            "B": B, "t_s_d50": t_s, "zone_state": zone}


def _row(rows, key):
    return next(r for r in rows if r["measure"] == key)


def test_the_verdict_is_the_mean_of_the_paired_differences():
    cs = _cs()
    # per specimen YADE - dembc = +4, -1, +0.5 deg: one pair is outside +-2, the mean
    # (+1.1667) is inside; s.e. = sd/sqrt(3) of (4, -1, 0.5)
    pairs = [([_res(40.0)], _res(44.0)), ([_res(42.0)], _res(41.0)), ([_res(39.0)], _res(39.5))]
    lines, status, rows = cs.table(pairs)
    r = _row(rows, "phi_res_deg")
    assert r["diff"] == pytest.approx(3.5 / 3, abs=1e-12)
    sd = math.sqrt(((4 - 3.5 / 3) ** 2 + (-1 - 3.5 / 3) ** 2 + (0.5 - 3.5 / 3) ** 2) / 2)
    assert r["diff_se"] == pytest.approx(sd / math.sqrt(3), rel=1e-12)
    assert r["within"] is True and status == 0
    # a mean difference of +2.5 deg is outside
    pairs[1] = ([_res(42.0)], _res(44.5))
    status = cs.table(pairs)[1]
    assert status == 1


def test_a_specimen_s_dembc_value_is_the_mean_over_its_reruns():
    cs = _cs()
    # reruns 41 and 45 of one specimen: dembc's value 43, YADE 44 -> d = +1
    rows = cs.table([([_res(41.0), _res(45.0)], _res(44.0))])[2]
    r = _row(rows, "phi_res_deg")
    assert r["dembc"] == 43.0 and r["diffs"] == [1.0] and r["diff_se"] is None


def test_sliding_in_both_codes_agrees_and_a_missing_value_gives_3():
    cs = _cs()
    slide = _res(18.0, B=0.99, t_s=None, zone="sliding")
    lines, status, rows = cs.table([([slide], dict(slide)), ([slide], dict(slide))])
    assert status == 0 and _row(rows, "t_s_d50")["sliding"] is True
    # one code slides, the other has a zone: t_s is missing in that pair
    status = cs.table([([slide], _res(18.0, B=0.99, t_s=2.0))])[1]
    assert status == 3


def test_bad_input_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "c.json"
    assert _cs().main([str(tmp_path / "nope"), "--json", str(out)]) == 2
    assert "is missing" in capsys.readouterr().err and not out.exists()


def test_reruns_are_grouped_by_specimen_and_wall_convention():
    """--edges yade judges each specimen by its facet_double_edge reruns only; the default
    never averages them in; a specimen without a run of the convention asked is an error."""
    cs = _cs()
    spec = {"r1": "h1", "r2": "h2", "r1_2t": "h1", "r1_edge": "h1", "r2_edge": "h2", "x": "h9"}
    edge = {"r1": False, "r2": False, "r1_2t": False, "r1_edge": True, "r2_edge": True}
    args = (spec.get, edge.get)
    reruns = ["r1_2t", "r1_edge", "r2_edge"]
    assert cs.group_runs(["r1", "r2"], reruns, False, *args) == [["r1", "r1_2t"], ["r2"]]
    assert cs.group_runs(["r1", "r2"], reruns, True, *args) == [["r1_edge"], ["r2_edge"]]
    with pytest.raises(cs.compare.CompareError, match="no dembc run of r2's specimen"):
        cs.group_runs(["r1", "r2"], ["r1_edge"], True, *args)
    with pytest.raises(cs.compare.CompareError, match="x is not a rerun"):
        cs.group_runs(["r1", "r2"], ["x"], False, *args)
