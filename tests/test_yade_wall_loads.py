"""benchmarks/yade_shear/wall_loads.py: the walls' loads of a state, and the bottom wall's
ridge pairs (two contacts of one grain at one point, YADE's convex-ridge double contacts)."""
import numpy as np

from script_loader import load_script


def test_ridge_pairs_are_two_contacts_of_one_grain_at_one_point():
    wl = load_script("benchmarks/yade_shear", "wall_loads")
    member = [7, 3, 7, 3, 5]
    point = [[1e-3, 0, 0], [2e-3, 0, 0], [1e-3, 0, 0], [2.5e-3, 0, 0], [1e-3, 0, 0]]
    # grain 7 twice at one point: a pair; grain 3 at two points, grain 5 alone: none
    assert wl.ridge_pairs(member, point).tolist() == [True, False, True, False, False]


def test_state_loads_sum_each_wall_and_its_lower_edge():
    wl = load_script("benchmarks/yade_shear", "wall_loads")
    ids = {"bottom": 0, "top": 1, "left": 2, "right": 3}
    ww = [0, 0, 0, 2, 2, 1]
    wm = [4, 4, 9, 1, 2, 3]
    wp = [[1e-3, 0, 0], [1e-3, 0, 0], [3e-3, 0, 0], [0, 0, 1.02e-3], [0, 0, 4e-3], [0, 0, 9e-3]]
    wf = [[-1.0, 0, 2.0], [-0.5, 0, 1.0], [-0.5, 0, 3.0], [2.0, 0, -0.25], [1.0, 0, -0.5],
          [0, 0, -5.0]]
    L = wl.state_loads(ww, wm, wp, wf, ids, {"left": 1e-3, "right": 1e-3}, d50=5e-4)
    assert L["bottom"]["n"] == 3 and np.allclose(L["bottom"]["f"], [-2.0, 0, 6.0])
    assert L["bottom"]["n_pair"] == 2 and np.allclose(L["bottom"]["f_pair"], [-1.5, 0, 3.0])
    # the left wall's contact at z = 1.02 mm lies within 0.1 d50 = 0.05 mm of z_lo = 1 mm
    assert L["left"]["n"] == 2 and L["left"]["n_edge"] == 1
    assert np.allclose(L["left"]["f_edge"], [2.0, 0, -0.25])
    assert L["right"]["n"] == 0 and np.allclose(L["top"]["f"], [0, 0, -5.0])
