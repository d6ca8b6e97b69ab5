"""Material: elastic matrix identities (note §2, §3.1), friction law (§3.4), TOML, calibration."""
import math

import numpy as np
import pytest

from cosserat.material import (Material, calibrate, dilatancy_rate_steady, rowe_sin_psi,
                               tan_phi_w_steady)


def test_elastic_identities():
    m = Material(G=30e6, nu=0.25, Gc=15e6, l=0.5e-3)
    De, Pi = m.De(), m.Pi()
    G, K = m.G, m.K
    delta = np.r_[1.0, 1, 1, 0, 0, 0, 0]
    sk = np.zeros(7)
    sk[3], sk[4] = 1 / math.sqrt(2), -1 / math.sqrt(2)
    Qsk = np.outer(sk, sk)
    assert np.allclose(De, 2 * G * Pi + K * np.outer(delta, delta) + 2 * m.Gc * Qsk, rtol=0, atol=1e-9 * G)
    assert np.allclose(Pi @ Pi, Pi, atol=1e-15)
    assert np.allclose(De @ Pi, 2 * G * Pi, atol=1e-9 * G)
    # couple block = Mc / l^2 = 2 G with Mc = 2 G l^2
    assert m.Mc == pytest.approx(2 * G * m.l ** 2)
    assert De[6, 6] == pytest.approx(2 * G)
    # invariant: tau^2 = 1/2 sig.Pi.sig equals the component formula of note §3.1
    rng = np.random.default_rng(3)
    s = rng.normal(size=7)
    sm = s[:3].mean()
    tau2 = 0.5 * np.sum((s[:3] - sm) ** 2) + ((s[3] + s[4]) / 2) ** 2 + 0.5 * (s[5] ** 2 + s[6] ** 2)
    assert 0.5 * s @ Pi @ s == pytest.approx(tau2, rel=1e-14)
    assert m.l_boundary_layer == pytest.approx(m.l * math.sqrt(1.5))


def test_defaults_and_validation():
    m = Material()
    assert m.Gc == m.G / 2 and m.l == m.d50 == 0.5e-3
    assert math.sin(math.radians(m.phir_deg)) == pytest.approx(math.tan(math.radians(32)))
    assert m.phir_deg == pytest.approx(38.68, abs=0.01) and m.phicv_deg == m.phir_deg
    assert m.E == pytest.approx(75e6)
    for bad in ({"G": -1.0}, {"nu": 0.5}, {"Gc": -1.0}, {"l": 0.0}, {"model": "cam"},
                {"phip_deg": 20.0}, {"model": "j2"}):
        with pytest.raises(ValueError):
            Material(**bad)


def test_friction_law_S0():
    m = Material.S0()
    gp = m.gamma_p
    law = m.law(np.array([0.0, gp - 1e-9, gp, gp + 1e-9, 3.0, 50.0]))
    s = lambda d: math.sin(math.radians(d))  # noqa: E731
    assert law["s_phi"][0] == pytest.approx(s(25))
    assert law["s_phi"][2] == pytest.approx(s(50), rel=1e-14)
    assert law["ds_phi"][2] == 0.0
    # C^1 at the peak
    assert abs(law["s_phi"][1] - law["s_phi"][3]) < 1e-12
    assert abs(law["ds_phi"][1] - law["ds_phi"][3]) < 1e-6
    # residual and isochoric flow at residual (phi_cv = phi_r)
    assert law["s_phi"][-1] == pytest.approx(s(m.phir_deg), abs=1e-12)
    assert abs(law["s_psi"][-1]) < 1e-12
    # derivatives against finite differences on both branches
    g = np.array([0.03, 0.07, 0.2, 0.5])
    h = 1e-7
    lp, lm, l0 = m.law(g + h), m.law(g - h), m.law(g)
    for key in ("s_phi", "s_psi"):
        fd = (lp[key] - lm[key]) / (2 * h)
        assert np.allclose(l0["d" + key], fd, rtol=1e-6, atol=1e-8)
    # Rowe: contractant below phi_cv, dilatant above
    assert law["s_psi"][0] < 0 < law["s_psi"][2]
    assert law["s_psi"][2] == pytest.approx(rowe_sin_psi(s(50), s(m.phir_deg)))
    # Rowe psi at phi_p = 50 deg from the table of note §3.4 (15.7 deg)
    assert math.degrees(math.asin(law["s_psi"][2])) == pytest.approx(15.7, abs=0.05)


def test_psi_cap_and_j2_law():
    m = Material(psi_max_deg=10.0)
    assert m.law(m.gamma_p)["s_psi"] == pytest.approx(math.sin(math.radians(10)))
    j = Material(model="j2", tau0=10.0, hs=-20.0, floor=0.2)
    lw = j.law(np.array([0.0, 0.1, 1.0]))
    assert np.allclose(lw["k"], [10.0, 8.0, 2.0]) and np.allclose(lw["dk"], [-20, -20, 0])


def test_toml_roundtrip(tmp_path):
    m = Material(G=20e6, nu=0.3, l=1e-3, phip_deg=52.0, gamma_p=0.12, K0=0.5)
    p = tmp_path / "mat.toml"
    m.to_toml(p)
    assert Material.from_toml(p) == m
    q = tmp_path / "alias.toml"
    q.write_text("[material]\nG = 3e7\nl_d50 = 2.0\nd50 = 0.4e-3\nsin_phir = 0.6\n")
    mq = Material.from_toml(q)
    assert mq.l == pytest.approx(0.8e-3) and math.sin(math.radians(mq.phir_deg)) == pytest.approx(0.6)
    bad = tmp_path / "bad.toml"
    bad.write_text("G = 3e7\nfoo = 1\n")
    with pytest.raises(ValueError, match="unknown material key"):
        Material.from_toml(bad)
    with pytest.raises(FileNotFoundError):
        Material.from_toml(tmp_path / "missing.toml")


def test_steady_formula_and_calibration():
    # note §6f table: tau/sigma_n and d eps_v/d gamma from the steady formula
    s = lambda d: math.sin(math.radians(d))  # noqa: E731
    for (phi, psi), (t, dv) in {(40, 0): (0.642788, 0.0), (40, 10): (0.739840, 0.17725),
                                (45, 15): (0.892600, 0.27121)}.items():
        assert tan_phi_w_steady(s(phi), s(psi)) == pytest.approx(t, rel=1e-6)
        assert dilatancy_rate_steady(s(psi)) == pytest.approx(dv, abs=1e-5)
    # residual: sin phi_r = tan phi_w,res; peak within 0.3 deg of the table's phi_p = 50 deg
    m = calibrate(45.1, 32.0)
    assert m.phir_deg == pytest.approx(38.68, abs=0.01)
    assert m.phip_deg == pytest.approx(50.0, abs=0.3)
    with pytest.raises(ValueError):
        calibrate(30.0, 32.0)
