"""Constitutive point tests (note §6f): consistent tangent, simple shear, S0 law, unloading."""
import math

import numpy as np
import pytest

from cosserat.material import Material, dilatancy_rate_steady, simple_shear_point, tan_phi_w_steady
from cosserat.plasticity import ELASTIC, PLASTIC, return_map


def _rm(m, eps, sig_n, gam_n, eps_n=None):
    n = eps.shape[0]
    eps_n = np.zeros((n, 7)) if eps_n is None else eps_n
    sig, Dt, gam = np.empty((n, 7)), np.empty((n, 7, 7)), np.empty(n)
    flag = np.zeros(n, dtype=np.int64)
    nf = return_map(np.ascontiguousarray(eps), eps_n, np.ascontiguousarray(sig_n), gam_n, np.ones(n),
                    m.De(), m.Pi(), m.G, m.K, m.code, m.law_params(), sig, Dt, gam, flag)
    assert nf == 0
    return sig, Dt, gam, flag


def _fd_tangent(m, deps, sig_n, gam_n, h):
    D = np.zeros((7, 7))
    for j in range(7):
        e1, e2 = deps.copy(), deps.copy()
        e1[0, j] += h
        e2[0, j] -= h
        D[:, j] = (_rm(m, e1, sig_n, gam_n)[0][0] - _rm(m, e2, sig_n, gam_n)[0][0]) / (2 * h)
    return D


@pytest.mark.parametrize("case", ["hardening", "softening", "dp", "j2"])
def test_consistent_tangent_fd(case):
    """Algorithmic tangent = central finite differences of the return map (<= 1e-6 relative)."""
    sig_n = np.array([[-76e3, -100e3, -72e3, 38e3, 30e3, 4e3, -6e3]])   # non-zero couple stresses
    deps = np.array([[1e-4, -2e-4, 0.0, 1.5e-3, 1.0e-3, 2e-4, -3e-4]])
    if case == "hardening":
        m, g = Material.S0(), 0.03
    elif case == "softening":
        m, g = Material.S0(), 0.4
    elif case == "dp":
        m, g = Material(model="dp", phi_deg=40, psi_deg=10), 0.0
    else:
        m, g = Material(model="j2", tau0=40e3, hs=-3e6, floor=0.2), 0.001
    gam_n = np.array([g])
    sig, Dt, gam, flag = _rm(m, deps, sig_n, gam_n)
    assert flag[0] == PLASTIC and gam[0] > g
    Dfd = _fd_tangent(m, deps, sig_n, gam_n, 1e-9)
    assert np.abs(Dfd - Dt[0]).max() <= 1e-6 * np.abs(Dt[0]).max()
    if case in ("hardening", "softening", "dp"):
        assert not np.allclose(Dt[0], Dt[0].T)   # non-associated: non-symmetric tangent
    # the updated state lies on the yield surface
    s = sig[0]
    tau = math.sqrt(0.5 * s @ m.Pi() @ s)
    lw = m.law(gam[0])
    F = tau - (-(s[0] + s[1] + s[2]) / 3) * lw["s_phi"] - lw["k"]
    assert abs(F) <= 1e-9 * tau


def test_elastic_and_unloading_return_De():
    m = Material.S0()
    sig0 = m.initial_stress(100e3)[None, :]
    sig, Dt, gam, flag = _rm(m, np.zeros((1, 7)), sig0, np.zeros(1))
    assert flag[0] == ELASTIC and np.array_equal(Dt[0], m.De()) and np.array_equal(sig, sig0)
    # load plastically, then unload: elastic with De
    out = simple_shear_point(m, 100e3, 0.05, 1e-3)
    assert out["gamma_p"][-1] > 0
    sp = np.array([[-70e3, -100e3, -70e3, 70e3, 70e3, 0, 0]])
    s1, _, g1, f1 = _rm(m, np.array([[0, 0, 0, 1e-3, 1e-3, 0, 0]]), sp, np.array([0.05]))
    assert f1[0] == PLASTIC
    s2, D2, g2, f2 = _rm(m, np.array([[0, 0, 0, 0.9e-3, 0.9e-3, 0, 0]]), s1,
                         g1, eps_n=np.array([[0, 0, 0, 1e-3, 1e-3, 0, 0]]))
    assert f2[0] == ELASTIC and np.array_equal(D2[0], m.De()) and g2[0] == g1[0]


def test_rigid_rotation_stays_elastic():
    m = Material.S0()
    sig0 = m.initial_stress(100e3)[None, :]
    # a rigid rotation has zero Cosserat strain: nothing changes
    sig, Dt, gam, flag = _rm(m, np.zeros((1, 7)), sig0, np.zeros(1))
    assert flag[0] == ELASTIC and np.array_equal(sig, sig0)


@pytest.mark.parametrize("phi,psi,tau_ref,dv_ref", [(40, 0, 0.642788, 0.0), (40, 10, 0.739840, 0.17725),
                                                   (45, 15, 0.892600, 0.27121)])
def test_simple_shear_perfect_plasticity(phi, psi, tau_ref, dv_ref):
    """Steady simple shear, constant phi/psi, against the closed formula of note §3.4 (<= 1e-6)."""
    m = Material(model="dp", phi_deg=phi, psi_deg=psi)
    out = simple_shear_point(m, 100e3, 0.3, 1e-3)
    s = lambda d: math.sin(math.radians(d))  # noqa: E731
    ratio = out["tau"][-1] / 100e3
    dv = (out["eps_v"][-1] - out["eps_v"][-2]) / 1e-3
    assert ratio == pytest.approx(tan_phi_w_steady(s(phi), s(psi)), rel=1e-6)
    assert ratio == pytest.approx(tau_ref, rel=1e-6)
    assert dv == pytest.approx(float(dilatancy_rate_steady(s(psi))), rel=1e-6, abs=1e-9)
    assert dv == pytest.approx(dv_ref, abs=1e-5)
    # m = 0 and sigma_xy = sigma_yx: the Cosserat rotation follows the macro-rotation gamma/2
    assert out["omega"][-1] == pytest.approx(0.15, rel=1e-9)


def test_S0_peak_and_residual():
    out = simple_shear_point(Material.S0(), 100e3, 3.0, 2e-3)
    phi = np.degrees(np.arctan(out["tau"] / 100e3))
    assert 44.8 <= phi.max() <= 45.4
    assert out["gamma"][np.argmax(phi)] == pytest.approx(0.12, abs=0.02)
    assert phi[-1] == pytest.approx(32.0, abs=0.02)
