"""Triaxial measures (dem.md §6.2), the Cosserat element test, the calibration fit and
`dembc calibrate`: exact synthetic histories, known-parameter recovery, a curve of another
functional form (paper Fig. 5-like), CLI round trip and bad input -> exit 2, nothing written."""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from scipy.special import erf

from bridge import triax as T
from bridge.calibrate import (PHI_TX_MAX_DEG, calibrate_runs, element_test, fit_curve,
                              sin_dp_from_triaxial, sin_triaxial, steady_angles)
from bridge.cli import main
from cosserat.material import Material

S = lambda d: math.sin(math.radians(d))  # noqa: E731
ASIN = lambda x: math.degrees(math.asin(x))  # noqa: E731
CONFIG = {"model": "spheres", "e0": 0.53, "d50": 5e-3}


# ---------------------------------------------------------------------- synthetic histories
def linear_elastic(E=80e6, nu=0.25, s3=2e5, eps=None):
    """Exact linear elasticity at constant sigma3: q = E eps1, eps_v = -(1 - 2 nu) eps1."""
    e = np.geomspace(1e-6, 3e-3, 40) if eps is None else eps
    e = np.concatenate([[0.0], e])
    return T.TriaxHistory(eps1=e, eps_v=-(1 - 2 * nu) * e, sigma1=s3 + E * e,
                          sigma3=np.full(e.size, s3))


def sigma1_of(phi_deg, s3):
    s = np.sin(np.radians(phi_deg))
    return s3 * (1 + s) / (1 - s)


def known_curve(n=401, emax=0.2, phi_max=42.0, eps_p=0.05, phi_res=33.0, eps_r=0.12,
                c=2000.0, r_max=2.0, comp=0.5, eps_m=0.05, w=0.02, s3=2e5):
    """A curve with known measures.  phi: parabolic cap phi_max - c (eps - eps_p)^2 within
    |eps - eps_p| <= 0.01 (blended below and above), a cosine taper to phi_res reached at
    eps_r, constant after.  Dilation rate: -comp + (r_max + comp) exp(-((eps - eps_m)/w)^2)
    (analytic eps_v), maximum r_max at eps_m."""
    e = np.linspace(0.0, emax, n)
    d = 0.01
    top = phi_max - c * d * d                       # value at eps_p +- d
    phi = np.full_like(e, np.nan)
    # a partition of the rows (|e - eps_p| <= d left the row at eps_p - d = 0.04 out by
    # rounding, and np.empty_like gave it whatever the memory held: a flaky E50)
    lo, hi, tail = e < eps_p - d, (e > eps_p + d) & (e < eps_r), e >= eps_r
    mid = ~lo & (e <= eps_p + d)
    # below the cap: a ramp from 20 deg to the cap value (slope-matched is not needed)
    phi[lo] = 20.0 + (top - 20.0) * (e[lo] / (eps_p - d))
    phi[mid] = phi_max - c * (e[mid] - eps_p) ** 2
    t = (e[hi] - (eps_p + d)) / (eps_r - (eps_p + d))
    phi[hi] = phi_res + (top - phi_res) * 0.5 * (1 + np.cos(np.pi * t))
    phi[tail] = phi_res
    assert np.all(np.isfinite(phi))
    ev = -comp * e + (r_max + comp) * w * math.sqrt(math.pi) / 2 * (erf((e - eps_m) / w) + erf(eps_m / w))
    return T.TriaxHistory(eps1=e, eps_v=ev, sigma1=sigma1_of(phi, s3), sigma3=np.full(n, s3))


def hyperbolic(E=80e6, nu=0.25, s3=2e5, phi_max=41.5, eps_p=0.05, phi_inf=25.0, psi=30.0,
               n=401, emax=0.2, w=0.02):
    """Paper Fig. 5-like curve of a different functional form: hyperbolic softening
    q = E e (1 + a e)/(1 + b e + c e^2) (initial tangent E, peak at eps_p, q -> E a/c), and a
    Gaussian dilation-rate bump of height 2 sin psi/(1 - sin psi) at eps_p."""
    from scipy.optimize import fsolve

    Kp = lambda p: (1 + S(p)) / (1 - S(p))  # noqa: E731
    qp, qi = s3 * (Kp(phi_max) - 1), s3 * (Kp(phi_inf) - 1)

    def q(e, b, cc):
        return E * e * (1 + cc * qi / E * e) / (1 + b * e + cc * e * e)

    def eqs(v):
        h = 1e-6
        return [q(eps_p, *v) / qp - 1, (q(eps_p + h, *v) - q(eps_p - h, *v)) / (2 * h) / E]

    v = fsolve(eqs, [(E * eps_p / qp - 2) / eps_p, 1 / eps_p ** 2], xtol=1e-12)
    assert max(abs(r) for r in eqs(v)) < 1e-10
    e = np.linspace(0, emax, n)
    rmax = 2 * S(psi) / (1 - S(psi))
    ev = (-(1 - 2 * nu) * 0.01 * (1 - np.exp(-e / 0.01))
          + rmax * w * math.sqrt(math.pi) / 2 * (erf((e - eps_p) / w) + erf(eps_p / w)))
    return T.TriaxHistory(eps1=e, eps_v=ev, sigma1=s3 + q(e, *v), sigma3=np.full(n, s3))


TRUE = Material(G=30e6, nu=0.25, phi0_deg=30.0, phip_deg=60.0, phir_deg=45.0, gamma_p=0.05,
                gamma_r=0.1, e0=0.53)


# ---------------------------------------------------------------------- measures
def test_linear_elastic_E_nu_exact_on_uneven_rows():
    h = linear_elastic(E=80e6, nu=0.25)
    for eps_E in (1e-3, None):  # fixed 0.1 % and E50
        el = T.elastic_constants(h.eps1, h.eps_v, h.sigma1, h.sigma3, eps_E)
        for k, ref in (("E", 80e6), ("E_tangent", 80e6), ("nu", 0.25), ("nu_tangent", 0.25)):
            assert el[k] == pytest.approx(ref, rel=1e-9), k
    # a curved elastic branch q = E e + k e^2: the quadratic fit gives the tangent exactly,
    # the 0.1 % secant is E + k eps_E
    e = np.linspace(0, 2e-3, 41)
    k = -1e10
    el = T.elastic_constants(e, -0.5 * e, 1e5 + 80e6 * e + k * e * e, np.full(e.size, 1e5), 1e-3)
    assert el["E_tangent"] == pytest.approx(80e6, rel=1e-9)
    assert el["E"] == pytest.approx(80e6 + k * 1e-3, rel=1e-9)
    assert el["nu"] == pytest.approx(0.25, rel=1e-9)


def test_E50_is_the_secant_to_half_the_peak_and_ignores_start_up_steps():
    """Hyperbola q = E e/(1 + E e/q_u) to e_max: q_max = q(e_max), and q = q_max/2 at
    e50 = e_max/(2 + E e_max/q_u), so E50 = q_max/(2 e50).  A DEM-like start (the platen's
    stress wave: q holds at 0.3 E e_w from e_w = 0.02 % to 0.12 %, then catches up) spoils
    the 0.1 % secant (-94 %) and leaves E50 unchanged."""
    E, qu, emax = 80e6, 1.2e6, 0.03
    e = np.linspace(0, emax, 3001)
    q = E * e / (1 + E * e / qu)
    e50 = emax / (2 + E * emax / qu)
    assert T.strain_at_half_peak(e, 1e5 + q, np.full(e.size, 1e5)) == pytest.approx(e50, rel=1e-6)
    el = T.elastic_constants(e, -0.4 * e, 1e5 + q, np.full(e.size, 1e5))
    q50 = E * emax / (1 + E * emax / qu) / 2
    assert el["E"] == pytest.approx(q50 / e50, rel=1e-6) and el["eps_E"] == pytest.approx(e50, rel=1e-6)
    assert el["nu"] == pytest.approx(0.3, rel=1e-9)
    qw = q.copy()
    step = (e > 2e-4) & (e < 1.2e-3)
    qw[step] = 0.3 * E * 2e-4
    ref = T.elastic_constants(e, -0.4 * e, 1e5 + q, np.full(e.size, 1e5), 1e-3)["E"]
    bad = T.elastic_constants(e, -0.4 * e, 1e5 + qw, np.full(e.size, 1e5), 1e-3)["E"]
    assert bad / ref - 1 < -0.9
    assert T.elastic_constants(e, -0.4 * e, 1e5 + qw, np.full(e.size, 1e5))["E"] == \
        pytest.approx(el["E"], rel=1e-9)
    with pytest.raises(ValueError, match="never rises"):
        T.strain_at_half_peak(e, np.full(e.size, 1e5), np.full(e.size, 1e5))


def test_nu_sign_convention_with_finite_volume():
    """eps_v = dV/V0 with V = H W D (the DEM's definition): the small-strain formula is off by
    -(2 nu - nu^2) eps_E/2 + O(eps_E^2), i.e. -2.19e-4 for nu = 0.25 at 0.1 % (docstring)."""
    nu, E = 0.25, 80e6
    e = np.linspace(0, 1e-3, 21)
    ev = (1 - e) * (1 + nu * e) ** 2 - 1
    el = T.elastic_constants(e, ev, 1e5 + E * e, np.full(e.size, 1e5), 1e-3)
    assert el["nu"] == pytest.approx(nu - (2 * nu - nu * nu) * 1e-3 / 2, abs=2e-6)
    assert el["nu_tangent"] == pytest.approx(nu, abs=1e-6)
    # lateral bulging is a positive nu; a contracting specimen (eps_v < 0) has nu < 1/2
    assert 0 < el["nu"] < 0.5 and ev[-1] < 0


def test_known_peak_residual_dilatancy():
    h = known_curve()
    m = T.measure(h)
    assert m.phi_max_deg == pytest.approx(42.0, abs=1e-10)
    assert m.eps1_peak == pytest.approx(0.05, abs=1e-12)
    assert m.phi_res_deg == pytest.approx(33.0, abs=1e-10)
    # dilatancy: sin psi = r/(2 + r) with r = 2 -> psi = 30 deg exactly in the continuum; the
    # central difference of the analytic eps_v at eps_m differs by h^2/6 eps_v''' =
    # -h^2 (r_max + comp)/(3 w^2) (-5.2e-4 for h = 5e-4), i.e. d psi = -0.0043 deg
    hstep = 5e-4
    dr = -hstep ** 2 * 2.5 / (3 * 0.02 ** 2)
    assert m.eps1_psi == pytest.approx(0.05, abs=1e-12)
    assert m.dilation_rate_max == pytest.approx(2.0 + dr, abs=2e-6)
    assert m.psi_deg == pytest.approx(ASIN((2 + dr) / (4 + dr)), abs=1e-4)
    assert -0.005 < m.psi_deg - 30.0 < -0.004
    # moving average (window 2k+1 = 5) of the parabolic cap: peak lowered by c h^2 k(k+1)/3
    m5 = T.measure(h, window=5)
    assert m5.phi_max_deg == pytest.approx(42.0 - 2000.0 * hstep ** 2 * 2, abs=1e-10)
    assert m5.eps1_peak == pytest.approx(0.05, abs=1e-12)
    # the residual window is configurable; a window past the end is an error
    assert T.residual_friction(h.eps1, h.phi_deg, 0.12) == pytest.approx(33.0, abs=1e-10)
    with pytest.raises(ValueError, match="residual window"):
        T.residual_friction(h.eps1, h.phi_deg, 0.25)
    with pytest.raises(ValueError, match="odd"):
        T.moving_average(h.eps1, 4)


def test_runs_ending_before_the_residual_window_use_their_last_fifth():
    """A run stopped at eps1 = 0.15 has one row at eps1 >= 0.15: the default window starts
    at 0.8 * 0.15 = 0.12, where the known curve has reached phi_res = 33 deg."""
    assert T.default_res_from(0.3) == T.RES_FROM == 0.15
    assert T.default_res_from(0.15) == pytest.approx(0.12, abs=1e-15)
    h = known_curve(n=301, emax=0.15)
    with pytest.raises(ValueError, match="residual window"):
        T.measure(h, res_from=0.15)
    f = fit_curve(h, 2e5)
    assert f.dem.res_from == pytest.approx(0.12, abs=1e-15)
    assert f.dem.phi_res_deg == pytest.approx(33.0, abs=1e-10)


# ---------------------------------------------------------------------- element test
def test_element_test_elastic_and_held_lateral_stress():
    m = Material.elastic(G=30e6, nu=0.25)
    h = element_test(m, 1e5, 2e-3, max_step=1e-4)
    el = T.elastic_constants(h.eps1, h.eps_v, h.sigma1, h.sigma3)
    assert el["E"] == pytest.approx(75e6, rel=1e-9) and el["nu"] == pytest.approx(0.25, rel=1e-9)
    assert np.max(np.abs(h.sigma3 / 1e5 - 1)) < 1e-9
    assert np.max(np.abs(h.extra["sigma2"] / 1e5 - 1)) < 1e-9
    # plane strain: e_zz = 0 stiffens the axial response to E/(1 - nu^2)
    hp = element_test(m, 1e5, 2e-3, max_step=1e-4, mode="plane_strain")
    elp = T.elastic_constants(hp.eps1, hp.eps_v, hp.sigma1, hp.sigma3)
    assert elp["E"] == pytest.approx(75e6 / (1 - 0.25 ** 2), rel=1e-9)
    assert np.max(np.abs(hp.sigma3 / 1e5 - 1)) < 1e-9


def test_element_test_that_cannot_follow_the_path_raises_naming_the_strain():
    """Peak 80 deg at gamma_p = 1e-4, softening to 10 deg within gamma_r = 1e-3 (a snap-back:
    no increment of e_yy holds the lateral stress): ElementTestError naming the eps1 reached,
    not in the elastic range before yield at phi0 = 79 deg (not a NaN history).  The eps1 values are those of the Python loop
    the compiled one replaced (checked equal, 2026-12-25)."""
    from bridge.calibrate import ElementTestError

    m = dataclasses.replace(Material.S0(), phi0_deg=79.0, phip_deg=80.0, phir_deg=10.0,
                            phicv_deg=10.0, gamma_p=1e-4, gamma_r=1e-3)
    hard = dataclasses.replace(m, phir_deg=80.0, phicv_deg=80.0)       # no softening
    for mode, at in (("triaxial", "0.005297"), ("plane_strain", "0.01141")):
        with pytest.raises(ElementTestError, match=rf"failed at eps1 = {at} \(64 sub-steps\)"):
            element_test(m, 1e5, 0.2, mode=mode)
        h = element_test(hard, 1e5, 0.02, mode=mode)
        k = int(np.argmax(h.extra["gamma_p"] > 0))      # the step in which yield begins
        assert h.eps1[k - 1] < float(at)                # the failure is not in the elastic range


@pytest.mark.parametrize("phi, psi", [(30.0, 0.0), (50.0, 10.0), (70.0, 40.0)])
def test_dp_cone_in_triaxial_compression(phi, psi):
    """Perfect DP in the element test: sin phi_tx = 3 s/(2 sqrt 3 + s), same map for psi."""
    ft, pt = steady_angles(phi, psi)
    assert ft == pytest.approx(ASIN(float(sin_triaxial(S(phi)))), abs=1e-9)
    assert pt == pytest.approx(ASIN(float(sin_triaxial(S(psi)))), abs=1e-7)
    assert float(sin_dp_from_triaxial(sin_triaxial(S(phi)))) == pytest.approx(S(phi), rel=1e-14)
    if psi == 0.0:      # plane strain, psi = 0: the cone is Mohr-Coulomb with phi (s_zz -> 0 is
        # approached exponentially under plastic flow: 2e-8 deg left at eps1 = 5 %)
        assert steady_angles(phi, 0.0, mode="plane_strain")[0] == pytest.approx(phi, abs=1e-6)
    assert PHI_TX_MAX_DEG == pytest.approx(42.2238, abs=1e-4)
    assert steady_angles(89.9)[0] < PHI_TX_MAX_DEG


# ---------------------------------------------------------------------- calibration
def _params(m):
    return np.array([m.phi0_deg, m.phip_deg, m.phir_deg, m.gamma_p, m.gamma_r])


def test_fit_recovers_known_material():
    """A curve of the element test itself (triaxial, 200 kPa) is fitted back.  The only
    inconsistency is the residual prior: the law's residual T(s_r) = 30.568 deg vs the
    window mean 30.579 deg (softening not quite over at 15 %), 0.011 deg, which biases the
    angles by < 0.01 deg and the strains by < 0.2 % (measured 0.005 deg, 0.08 %)."""
    h = element_test(TRUE, 2e5, 0.2)
    f = fit_curve(h, 2e5, eps_E=1e-3)  # the element is elastic over 0.1 %: E, nu exact
    m = f.material
    assert m.G == pytest.approx(TRUE.G, rel=1e-9) and m.nu == pytest.approx(TRUE.nu, rel=1e-9)
    got, ref = _params(m), _params(TRUE)
    assert np.all(np.abs(got[:3] - ref[:3]) < 0.02), got
    assert np.all(np.abs(got[3:] / ref[3:] - 1) < 0.005), got
    assert m.phicv_deg == m.phir_deg and m.psi_max_deg is None and not f.psi_cap_active
    assert abs(f.d_phi_max) < 0.1 and abs(f.d_phi_res) < 0.1
    assert f.fe.eps1_peak == pytest.approx(f.dem.eps1_peak, abs=5e-4)
    assert abs(f.fe.psi_deg - f.dem.psi_deg) < 0.05 and f.rms_deg < 0.01


def test_fit_recovers_dilatancy_cap():
    """A material with psi_max = 20 deg: the cap is found from the DEM psi (brentq) and the
    friction refitted."""
    true = dataclasses.replace(TRUE, psi_max_deg=20.0)
    f = fit_curve(element_test(true, 2e5, 0.2), 2e5, dilatancy="cap", eps_E=1e-3)
    assert f.psi_cap_active and f.material.psi_max_deg == pytest.approx(20.0, abs=0.05)
    assert abs(f.fe.psi_deg - f.dem.psi_deg) < 0.02
    assert np.all(np.abs(_params(f.material)[:3] - _params(true)[:3]) < 0.02)
    assert abs(f.d_phi_max) < 0.1 and abs(f.d_phi_res) < 0.1


def test_fit_hyperbolic_fig5_like_curve():
    """Another functional form (phi_max = 41.5 deg at 5 %, psi = 30 deg): the triaxial fit meets
    phi_max and phi_res within 1 deg (measured 0.03, 0.09), the capped Rowe dilatancy the DEM psi,
    but needs DP angles near 80 deg, which in simple shear give phi_w ~ 72 deg; the plane-strain
    fit keeps the DP angles at the DEM's (41 deg) but Rowe then gives psi ~ 4 deg only."""
    h = hyperbolic()
    tri = fit_curve(h, 2e5)
    assert tri.dem.phi_max_deg == pytest.approx(41.5, abs=1e-9)
    assert abs(tri.d_phi_max) < 1.0 and abs(tri.d_phi_res) < 1.0
    assert abs(tri.fe.eps1_peak - tri.dem.eps1_peak) < 0.01
    assert tri.psi_cap_active and abs(tri.fe.psi_deg - tri.dem.psi_deg) < 0.1
    # the cap in DP terms is about T^-1(sin 30 deg) = 43.9 deg (elastic unloading after the
    # peak adds dilation, so slightly less)
    assert 42.0 < tri.material.psi_max_deg < ASIN(float(sin_dp_from_triaxial(0.5)))
    assert tri.material.phip_deg > 75.0
    from bridge.calibrate import simple_shear_check
    assert simple_shear_check(tri.material, 1e5)["phi_w_peak_deg"] > 60.0
    ps = fit_curve(h, 2e5, mode="plane_strain")
    assert abs(ps.d_phi_max) < 1.0 and abs(ps.d_phi_res) < 1.0
    assert ps.material.phip_deg == pytest.approx(41.0, abs=1.0)
    assert ps.fe.psi_deg < 10.0 and not ps.psi_cap_active


def test_unreachable_triaxial_peak_is_reported(tmp_path):
    """phi_max = 44 deg > 42.22 deg cannot be met in triaxial compression: check() names it."""
    folder = T.write_run(tmp_path / "sc50k", hyperbolic(s3=5e4, phi_max=44.0, E=40e6),
                         {**CONFIG, "sigma_c": 5e4})
    cal = calibrate_runs([T.read_run(folder)], 1e5, eps_E=1e-3)
    f = cal.fits[0]
    assert f.fe.phi_max_deg == pytest.approx(PHI_TX_MAX_DEG, abs=0.05)
    with pytest.raises(ValueError, match="cannot exceed 42.22 deg"):
        cal.check()


# ---------------------------------------------------------------------- run folders, CLI
def _runs(tmp_path, pressures=((1e5, 42.0), (4e5, 39.0))):
    out = []
    for sc, phim in pressures:
        h = hyperbolic(s3=sc, phi_max=phim, E=80e6 * math.sqrt(sc / 2e5))
        out.append(str(T.write_run(tmp_path / "runs" / f"sc{sc / 1e3:g}k", h,
                                   {**CONFIG, "sigma_c": sc, "seed": 1})))
    return out


def test_read_run_round_trip(tmp_path):
    h = known_curve()
    h = dataclasses.replace(h, extra={"time": np.arange(len(h)) * 0.1})
    f = T.write_run(tmp_path / "r", h, {**CONFIG, "sigma_c": 2e5, "seed": 3})
    # a non-numeric extra column is skipped, not an error
    text = (f / "history.csv").read_text().splitlines()
    (f / "history.csv").write_text("\n".join([text[0] + ",phase"] + [t + ",shear" for t in text[1:]]) + "\n")
    run = T.read_run(f)
    assert run.sigma_c == 2e5 and run.config.model == "spheres" and run.config.extra["seed"] == 3
    assert np.array_equal(run.history.eps1, h.eps1) and np.array_equal(run.history.sigma1, h.sigma1)
    assert np.array_equal(run.history.extra["time"], h.extra["time"]) and "phase" not in run.history.extra
    assert run.results["phi_max_deg"] == pytest.approx(42.0, abs=1e-10)
    assert T.read_run(f / "stats.json").path == run.path


def test_cli_round_trip_toml_element_test_and_layer(tmp_path, capsys):
    runs = _runs(tmp_path)
    out = tmp_path / "sand.toml"
    assert main(["calibrate", *runs, "-o", str(out), "--sigma-ref", "1e5"]) == 0
    printed = capsys.readouterr().out
    assert "run sc100k" in printed and "run sc400k" in printed and f"wrote {out}" in printed
    assert "the nearest to sigma_ref = 100 kPa" in printed and "in simple shear at 100 kPa" in printed
    mat = Material.from_toml(out)
    assert out.read_text().startswith("# calibrated by dembc calibrate")
    run = T.read_run(runs[0])                  # sigma_c = sigma_ref: this run's fit is written
    dem = run.measures()
    fe = T.measure(__import__("bridge.calibrate", fromlist=["resample"]).resample(
        element_test(mat, run.sigma_c, 0.2, mode="plane_strain"), run.history.eps1))  # the default
    assert abs(fe.phi_max_deg - dem.phi_max_deg) < 1.0 and abs(fe.phi_res_deg - dem.phi_res_deg) < 1.0
    assert mat.G == pytest.approx(dem.E / (2 * (1 + dem.nu)), rel=1e-12) and mat.e0 == 0.53
    # the file runs in the FE layer
    fe_dir = tmp_path / "fe"
    assert main(["layer", "--rn", "0.5", "--material", str(out), "--u-max", "2e-4", "--quiet",
                 "-o", str(fe_dir)]) == 0
    res = json.loads((fe_dir / "result.json").read_text())
    assert res["status"] == "converged" and res["material"]["phip_deg"] == mat.phip_deg
    # interpolation: sigma_ref = 200 kPa between the runs, weight ln 2/ln 4 = 1/2 on the upper
    cal = calibrate_runs([T.read_run(r) for r in runs], 2e5)
    a, b = (f.material for f in cal.fits)
    assert cal.weight == pytest.approx(0.5, abs=1e-12) and cal.used == ("sc100k", "sc400k")
    assert cal.material.phip_deg == pytest.approx((a.phip_deg + b.phip_deg) / 2, rel=1e-12)
    assert cal.material.G == pytest.approx(math.sqrt(a.G * b.G), rel=1e-12)


def _write_bad(tmp_path, kind):
    """One broken run folder of each kind; returns (path, expected message fragment)."""
    f = T.write_run(tmp_path / "bad", known_curve(), {**CONFIG, "sigma_c": 2e5})
    st = json.loads((f / "stats.json").read_text())
    hist = (f / "history.csv").read_text().splitlines()
    if kind == "missing_folder":
        return str(tmp_path / "nope"), "no such folder"
    if kind == "missing_stats":
        (f / "stats.json").unlink()
        return str(f), "stats.json: no such file"
    if kind == "missing_history":
        (f / "history.csv").unlink()
        return str(f), "history.csv: no such file"
    if kind == "sigma_c_zero":
        st["config"]["sigma_c"] = 0
    elif kind == "schema":
        st["schema"] = "dembc.interface_stats"
    elif kind == "nan_result":
        (f / "stats.json").write_text(json.dumps(st).replace('"nu": 0.', '"nu": NaN, "x": 0.'))
        return str(f), "results.nu': must be finite"
    elif kind == "few_rows":
        (f / "history.csv").write_text("\n".join(hist[:6]) + "\n")
        return str(f), "5 data row(s); at least 10"
    elif kind == "malformed":
        hist[5] = hist[5].replace(",", ",abc,", 1).rsplit(",", 1)[0]
        (f / "history.csv").write_text("\n".join(hist) + "\n")
        return str(f), "row 6, column eps_v: 'abc' is not a number"
    elif kind == "ragged":
        hist[7] = hist[7] + ",1.0"
        (f / "history.csv").write_text("\n".join(hist) + "\n")
        return str(f), "row 8 has 5 cells"
    elif kind == "nan_cell":
        cells = hist[9].split(",")
        cells[2] = "nan"
        hist[9] = ",".join(cells)
        (f / "history.csv").write_text("\n".join(hist) + "\n")
        return str(f), "row 10, column sigma1: nan is not finite"
    elif kind == "percent":
        head, *rows = hist
        rows = [",".join([repr(float(r.split(",")[0]) * 100)] + r.split(",")[1:]) for r in rows]
        (f / "history.csv").write_text("\n".join([head, *rows]) + "\n")
        return str(f), "not percent"
    elif kind == "kPa":
        head, *rows = hist
        rows = [",".join(r.split(",")[:2] + [repr(float(x) / 1e3) for x in r.split(",")[2:]])
                for r in rows]
        (f / "history.csv").write_text("\n".join([head, *rows]) + "\n")
        return str(f), "does not match config.sigma_c"
    elif kind == "no_column":
        (f / "history.csv").write_text("\n".join([hist[0].replace("eps_v", "ev")] + hist[1:]) + "\n")
        return str(f), "lacks column(s) eps_v"
    (f / "stats.json").write_text(json.dumps(st))
    return str(f), {"sigma_c_zero": "config.sigma_c': 0 is out of range",
                    "schema": "field 'schema'"}[kind]


@pytest.mark.parametrize("kind", ["missing_folder", "missing_stats", "missing_history",
                                  "sigma_c_zero", "schema", "nan_result", "few_rows", "malformed",
                                  "ragged", "nan_cell", "percent", "kPa", "no_column"])
def test_bad_input_exit_2_one_line_nothing_written(tmp_path, capsys, kind):
    good = _runs(tmp_path, ((1e5, 42.0),))[0]
    path, fragment = _write_bad(tmp_path, kind)
    out = tmp_path / "m.toml"
    assert main(["calibrate", good, path, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dembc calibrate: error: "), err
    assert fragment in err[0], err[0]
    assert not out.exists() and not list(tmp_path.glob("*.tmp")) and not list(tmp_path.glob(".m.toml*"))


@pytest.mark.parametrize("argv, fragment", [
    (["--sigma-ref", "-1"], "--sigma-ref"), (["--res-from", "15"], "--res-from"),
    (["--smooth", "4"], "--smooth"), (["--eps-elastic", "0"], "--eps-elastic"),
    (["--tol", "0"], "--tol"), (["--base", "nope.toml"], "--base"),
    (["-o", "m.json"], "must end in .toml"),
])
def test_bad_options_exit_2(tmp_path, capsys, argv, fragment):
    good = _runs(tmp_path, ((1e5, 42.0),))[0]
    out = tmp_path / "m.toml"
    assert main(["calibrate", good, "-o", str(out), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0] and not out.exists()
    assert main(["calibrate", good, "-o", str(tmp_path)]) == 2          # a folder
    assert "is a folder" in capsys.readouterr().err


def test_runs_mixing_models_or_pressures_exit_2(tmp_path, capsys):
    a = _runs(tmp_path, ((1e5, 42.0),))[0]
    b = T.write_run(tmp_path / "clumps", known_curve(s3=1e5), {**CONFIG, "model": "clumps", "sigma_c": 1e5})
    out = tmp_path / "m.toml"
    assert main(["calibrate", a, str(b), "-o", str(out)]) == 2
    assert "mix particle models" in capsys.readouterr().err
    c = T.write_run(tmp_path / "again", known_curve(s3=1e5), {**CONFIG, "sigma_c": 1e5})
    assert main(["calibrate", a, str(c), "-o", str(out)]) == 2
    assert "same sigma_c" in capsys.readouterr().err and not out.exists()


def test_misfit_beyond_tol_exit_2_nothing_written(tmp_path, capsys):
    folder = T.write_run(tmp_path / "sc50k", hyperbolic(s3=5e4, phi_max=44.0, E=40e6),
                         {**CONFIG, "sigma_c": 5e4})
    out = tmp_path / "m.toml"
    assert main(["calibrate", str(folder), "-o", str(out), "--element", "triaxial"]) == 2
    cap = capsys.readouterr()
    assert "phi_max [deg]" in cap.out and "cannot exceed 42.22 deg" in cap.err
    assert not out.exists()


def test_default_options_are_dembc_calibrates_own_defaults():
    """The pipeline calibrates with bridge.calibrate.DEFAULT_OPTIONS: the same choices as
    `dembc calibrate` without options."""
    import argparse

    from bridge.calibrate import DEFAULT_OPTIONS
    from bridge.commands import calibrate as cmd

    p = argparse.ArgumentParser()
    cmd.add_arguments(p)
    a = p.parse_args(["run"])
    assert DEFAULT_OPTIONS == {"mode": a.element.replace("-", "_"), "dilatancy": a.dilatancy,
                               "elastic": a.elastic, "pick": a.pick, "tol_deg": a.tol}


def test_calibration_summary_is_the_calibrations_numbers(tmp_path):
    from bridge.calibrate import calibration_summary

    cal = calibrate_runs([T.read_run(r) for r in _runs(tmp_path)], 1e5, mode="plane_strain")
    d = calibration_summary(cal)
    json.dumps(d)                                   # plain numbers (the pipeline's record)
    assert d["choice"] == cal.choice and d["used"] == list(cal.used) == ["sc100k"]
    assert [f["run"] for f in d["fits"]] == ["sc100k", "sc400k"]
    for f, fit in zip(d["fits"], cal.fits):
        assert f["phi_max_deg"] == {"dem": fit.dem.phi_max_deg, "fe": fit.fe.phi_max_deg}
        assert f["phi_res_deg"] == {"dem": fit.dem.phi_res_deg, "fe": fit.fe.phi_res_deg}
        assert f["used"] == (fit.label in cal.used) and f["E"] == fit.dem.E
    assert d["params"]["phip_deg"] == cal.material.phip_deg and d["element"] == "plane_strain"
