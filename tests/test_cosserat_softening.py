"""Slow physics runs: the strain-softening Cosserat layer (note §6c) and regression values (§6h)."""
import numpy as np
import pytest

from cosserat.api import run_layer
from cosserat.interface import resolve_wall
from cosserat.layer import LayerConfig, ShearLayer, TopBC, WallBC
from cosserat.material import Material
from cosserat.output import band_measure, row_profile

TAU0 = 0.01


def _softening(l, ny):
    """De Borst-type layer: J2 linear softening, imperfection 0.95 tau0 at |y - H/2| < 1, m = 0 at
    both ends, wall u = 0, top u_x = U, u_y = 0; to U = 1.2 (= 2 H tau0 / G)."""
    mat = Material(G=1.0, nu=0.25, Gc=0.5, l=l, d50=1.0, model="j2", tau0=TAU0, hs=-0.02, floor=0.2)
    cfg = LayerConfig(H=60.0, ny=ny, sigma_n=0.0, U_max=1.2, dU_max=0.01, save_every=None,
                      kfac=0.95, kfac_zone=(29.0, 31.0), h_max_over_l=None)
    lay = ShearLayer(mat, WallBC(0.0, "free"), TopBC(1.0, "free", 0.0, "fixed"), cfg).run()
    tau = np.array(lay.history.tau) / TAU0
    _, g, dy = row_profile(lay, lay.gam_c)
    return {"peak": tau.max(), "end": tau[-1], "band": band_measure(dy, g), "h": 60.0 / ny}


@pytest.mark.slow
def test_softening_band_converges_with_mesh():
    r = {ny: _softening(1.0, ny) for ny in (30, 60, 120)}
    # tau_end converged within 1 % of tau0 for h <= l (h = 1 and 0.5)
    assert abs(r[60]["end"] - r[120]["end"]) < 0.01
    assert r[120]["end"] < 0.95                                   # it did soften
    # band widths of the two finest meshes within 5 %, and >= 5 element heights
    assert abs(r[60]["band"] - r[120]["band"]) <= 0.05 * r[120]["band"]
    assert r[60]["band"] >= 5 * r[60]["h"] and r[120]["band"] >= 5 * r[120]["h"]
    # peak load within 0.5 % across the meshes with h <= l (h = 2 l samples the imperfection
    # with one Gauss row on each side: 0.6 % higher, see docs/cosserat.md)
    assert abs(r[60]["peak"] - r[120]["peak"]) <= 0.005 * r[120]["peak"]
    assert abs(r[30]["peak"] - r[120]["peak"]) <= 0.01 * r[120]["peak"]


@pytest.mark.slow
def test_softening_control_collapses_to_mesh():
    """l -> 0 (l = 0.02): the band collapses to the mesh/imperfection and tau_end depends on h."""
    c = {ny: _softening(0.02, ny) for ny in (30, 60)}
    assert (c[30]["end"] - c[60]["end"]) >= 0.30 * c[30]["end"]
    for ny in (30, 60):
        assert c[ny]["band"] <= max(2 * c[ny]["h"], 2.0) * (1 + 1e-9)


# note §6h regression values at n_y = 40 (h = d50): +-1 deg on angles, +-1 d50 on t_s
REG = {
    "fixed": dict(Rn=1.0, imp=0.0, peak=45.21, end=34.51, ts=None),
    "fixed+imp": dict(Rn=1.0, imp=4.0, peak=44.77, end=35.19, ts=10.0),
    "static": dict(Rn=0.5, imp=0.0, peak=43.03, end=32.53, ts=4.0),
    "kinematic": dict(Rn=0.5, imp=0.0, peak=39.74, end=36.10, ts=4.0),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(REG))
def test_regression_6h(case):
    ref = REG[case]
    mat = Material.S0()
    wc = resolve_wall(case.split("+")[0], ref["Rn"], d50=mat.d50)
    imp = ref["imp"]
    cfg = LayerConfig(ny=40, U_max=7e-3, save_every=None,
                      gamma0=0.3 if imp else 0.0, gamma0_zone=(0.0, imp * mat.d50))
    lay, res = run_layer(mat, wc, cfg)
    assert res["phi_w_peak_deg"] == pytest.approx(ref["peak"], abs=1.0)
    assert res["phi_w_res_deg"] == pytest.approx(ref["end"], abs=1.0)
    if ref["ts"] is not None:
        assert res["t_s_d50"] == pytest.approx(ref["ts"], abs=1.0)
    if case == "fixed":
        assert res["h_omega_max_d50"] == pytest.approx(20.0, abs=1.5)      # band at mid-height
    if case in ("static", "kinematic"):
        assert res["h_omega_max_d50"] == 0.5                              # band at the wall
