"""Plastic layer: balance identities (note §6e), wall modes (§6g), global tangent, step control."""
import math

import numpy as np
import pytest

from cosserat.api import run_layer
from cosserat.interface import WallLaws, resolve_wall
from cosserat.layer import ConvergenceError, LayerConfig, ShearLayer, TopBC
from cosserat.material import Material
from cosserat.output import binned_profiles, histories, shear_zone_thickness

D50 = 0.5e-3


def _cfg(**kw):
    base = dict(ny=40, U_max=1.5e-3, save_every=0.5e-3, tol=1e-11)
    base.update(kw)
    return LayerConfig(**base)


@pytest.fixture(scope="module")
def runs():
    mat = Material.S0()
    out = {}
    for mode, Rn in (("fixed", 1.0), ("kinematic", 0.5), ("static", 0.5)):
        wc = resolve_wall(mode, Rn, d50=mat.d50)
        kw = dict(gamma0=0.3, gamma0_zone=(0.0, 4 * D50)) if mode == "fixed" else {}
        lay, res = run_layer(mat, wc, _cfg(**kw))
        out[mode] = (wc, lay, res)
    return out


@pytest.mark.parametrize("mode", ["fixed", "kinematic", "static"])
def test_discrete_balance_identities(runs, mode):
    """sum R_x(wall) + sum R_x(top) = 0 and sum R_omega + int (s_xy - s_yx) dA = 0 (<= 1e-10)."""
    wc, lay, res = runs[mode]
    assert lay.U_c == pytest.approx(1.5e-3)
    assert np.count_nonzero(lay.flag == 1) > 0                       # plastic state
    r, W, H = lay.r_c, lay.W, lay.H
    tau = lay.wall_state()["tau"]
    scale = abs(tau) * W * H
    assert abs(r[lay.wall_ux].sum() + r[lay.top_ux].sum()) * H <= 1e-10 * scale
    om = lay.basis.get_dofs(elements=True).all("u^2")
    s, dx = lay.sig_c, lay.B.dx.ravel()
    assert abs(r[om].sum() + np.sum((s[:, 3] - s[:, 4]) * dx)) <= 1e-10 * scale
    # element means: sigma_yy = -sigma_n and sigma_xy = tau in every element (the piecewise-constant
    # part of the test space; point values also carry an unequilibrated quadratic mode)
    ne, nq = lay.B.dx.shape
    dxe = lay.B.dx
    mean = lambda a: (a.reshape(ne, nq) * dxe).sum(1) / dxe.sum(1)  # noqa: E731
    assert np.abs(mean(s[:, 1]) + 100e3).max() <= 1e-9 * 100e3
    assert np.abs(mean(s[:, 3]) - tau).max() <= 1e-9 * 100e3
    # moment balance of the binned profiles: s_xy - s_yx = -d m_y/dy by central differences on the
    # 1 d50 bins, within 5 % of max |s_xy - s_yx|.  Bins within 3 d50 of the wall and the lid are
    # left out: there m_y decays over 1.22 l = 1.22 d50, and a central difference over 2 d50 of a
    # bin-averaged exponential is off by ~15 % even for the exact solution.  The fixed mode is left
    # out for the same reason at the edge of its pre-softened zone (a jump in gamma_p at 4 d50).
    if mode != "fixed":
        p = binned_profiles(lay.qp_fields(), D50, lay.H, 0.55, D50)
        skew = p["sigma_xy"] - p["sigma_yx"]
        dm = np.gradient(p["m_y"], p["h"])
        assert np.abs(skew[3:-3] + dm[3:-3]).max() <= 0.05 * np.abs(skew).max()


def test_wall_modes_hold_their_constraints(runs):
    wc, lay, res = runs["kinematic"]
    A, B = wc.A, wc.B
    assert (A, B) == (0.25, 0.5)
    h = histories(lay)
    U = h["U"]
    assert np.allclose(h["u_w"], B * U, rtol=1e-15, atol=0)           # exact
    assert np.allclose(h["omega_w"], A * B * U / D50, rtol=1e-15, atol=0)
    assert np.allclose(h["A_FE"][1:], A, rtol=1e-12) and np.allclose(h["B_FE"][1:], B, rtol=1e-15)
    assert res["implied"]["A"] == pytest.approx(A, rel=1e-12)

    wc, lay, res = runs["static"]
    h = histories(lay)
    assert np.allclose(h["u_w"], wc.B * h["U"], rtol=1e-15, atol=0)
    t = -h["tau"][1:]
    assert np.abs(h["mu_w"][1:] / t - wc.c_prime).max() <= 1e-10 * abs(wc.c_prime)
    assert np.allclose(h["C_FE"][1:], wc.C, rtol=1e-9)
    assert res["implied"]["C"] == pytest.approx(2.0, rel=1e-9)
    assert np.all(h["omega_w"][1:] > 0)                                # clockwise at the wall

    wc, lay, res = runs["fixed"]
    h = histories(lay)
    assert np.all(h["u_w"] == 0) and np.all(h["omega_w"] == 0)
    assert res["wall_mode"] == "fixed"


def test_resolve_wall_rules():
    w = resolve_wall("kinematic", 0.8)
    assert w.mode == "fixed" and w.notes                              # fully rough
    w = resolve_wall("static", 0.0)                                     # C = inf: couple-free
    assert w.c_prime == 0.0 and w.B == 1.0
    w = resolve_wall("static", 0.005)
    assert w.c_prime == 0.0 and w.notes
    assert resolve_wall("static", 0.25).c_prime == pytest.approx(-D50 / 4)
    assert resolve_wall("static", 0.25, couple_sign=1.0).c_prime == pytest.approx(D50 / 4)
    laws = WallLaws(A=lambda r: 0.3 * r, B=0.9, C=lambda r: 2.0 / r, Rn_crit=0.5)
    w = resolve_wall("kinematic", 0.4, laws=laws)
    assert (w.A, w.B, w.C) == pytest.approx((0.12, 0.9, 5.0)) and w.mode == "kinematic"
    assert resolve_wall("kinematic", 0.5, laws=laws).mode == "fixed"
    with pytest.raises(ValueError, match="R_n"):
        resolve_wall("kinematic", -0.1)
    with pytest.raises(ValueError, match=r"outside \[0, 1\]"):
        resolve_wall("kinematic", 0.3, A=0.1, B=1.2, C=3.0)
    with pytest.raises(ValueError, match="A ="):
        resolve_wall("kinematic", 0.3, A=-0.1, B=0.5, C=3.0)
    with pytest.raises(ValueError, match="C ="):
        resolve_wall("static", 0.3, A=0.1, B=0.5, C=0.0)
    with pytest.raises(ValueError, match="--bc"):
        resolve_wall("sticky", 0.3)


@pytest.mark.parametrize("mode", ["kinematic", "static"])
def test_global_tangent_fd(mode):
    """Q^T K_T P against finite differences of Q^T r inside a plastic increment (column sample)."""
    mat = Material.S0()
    wc = resolve_wall(mode, 0.5, d50=mat.d50)
    lay = ShearLayer(mat, wc.bc(), TopBC(), LayerConfig(ny=40, U_max=0.6e-3, save_every=None))
    lay.run()
    committed = (lay.sig_c.copy(), lay.eps_c.copy(), lay.gam_c.copy())
    lay.step(lay.U_c + 0.01e-3)
    x0 = lay.x_c.copy()
    lay.sig_c, lay.eps_c, lay.gam_c = committed          # evaluate the increment, not its end point
    lay.evaluate(x0)
    assert np.count_nonzero(lay.flag == 1) > 100
    Dt = lay.Dt.copy()
    Kred = lay.reduced_tangent(Dt)[0].toarray()
    # the fast reduction equals Q^T K P (Petrov-Galerkin in the static mode)
    K = lay.B.tangent(Dt)
    assert np.abs((lay.Q.T @ K @ lay.P).toarray() - Kred).max() <= 1e-12 * np.abs(Kred).max()
    isom = np.zeros(lay.nred, bool)                       # rotation columns (rad) vs displacements (m)
    om = lay.basis.get_dofs(elements=True).all("u^2")
    isom[lay.cmap[om][lay.cmap[om] >= 0]] = True
    rng = np.random.default_rng(0)
    for j in rng.choice(lay.nred, 16, replace=False):
        e = np.zeros(lay.nred)
        e[j] = 1e-7 if isom[j] else 1e-11
        h = e[j]
        rp = lay.reduce_vector(lay.evaluate(x0 + lay.prolong(e))[0])
        rm = lay.reduce_vector(lay.evaluate(x0 - lay.prolong(e))[0])
        fd = (rp - rm) / (2 * h)
        assert np.abs(fd - Kred[:, j]).max() <= 1e-6 * np.abs(Kred[:, j]).max()


def test_convergence_error_keeps_last_state(tmp_path):
    mat = Material.S0()
    wc = resolve_wall("kinematic", 0.5)
    cfg = LayerConfig(ny=40, U_max=2e-3, max_iter=1, dU_min=2e-6, save_every=None)
    with pytest.raises(ConvergenceError) as ei:
        run_layer(mat, wc, cfg, outdir=tmp_path)
    lay, res = ei.value.result
    assert 0 < lay.U_c < 2e-3 and lay.stats["cuts"] >= 1
    assert res["status"] == "not_converged" and "no convergence" in res["message"]
    assert res["history"]["U"][-1] == pytest.approx(lay.U_c)
    assert (tmp_path / "result.json").exists() and (tmp_path / "profiles.csv").exists()


def test_shear_zone_rule():
    h = (np.arange(10) + 0.5)
    om = np.array([0.5, 1.0, 0.6, 0.2, 0.06, 0.04, 0.03, 0.01, 0.0, 0.0])
    # 5 % of 1.0 = 0.05 between h = 4.5 (0.06) and 5.5 (0.04): 5.0
    assert shear_zone_thickness(h, om) == pytest.approx(5.0)
    assert math.isnan(shear_zone_thickness(h, 0 * om))
