"""The readings of the paper's wall measures (dem.wall_measures) on cases with a closed
form, and the re-measurement of a run from its saved residual states."""
import json
import math

import numpy as np
import pytest

from dem import quat
from dem import wall_measures as wm

R, D50 = 2.5e-4, 5e-4
FT, FN = 0.3, 1.0          # wall force on the grain: -FT along x (resisting +x), +FN up


def _one_sphere(moment_y=0.0, offset=0.0):
    """One grain touching the flat bottom (wall 0) through a member at x = offset from the
    grain centre; contact point straight below the member centre."""
    X = np.array([[0.0, 0.0, R]])
    xm = np.array([[offset, 0.0, R]])
    return dict(X=X, xm=xm, body=np.array([0]), w_member=np.array([0]), w_wall=np.array([0]),
                w_force=np.array([[-FT, 0.0, FN]]), w_point=np.array([[offset, 0.0, 0.0]]),
                w_moment=np.array([[0.0, moment_y, 0.0]]), bottom=0, x_mid=0.0, y_mid=0.0,
                D=1e-2, d50=D50, full_width=True)


def test_sphere_on_a_flat_wall_gives_C_equal_d50_over_R_without_rolling_moment():
    r = wm.moment_readings(**_one_sphere())
    # lever (0, 0, -R): m = r_z f_x - r_x f_z = (-R)(-FT) = R FT, t = FT -> C = d50/R = 2
    c = wm.combine_readings([r], D50)
    for name in wm.c_variant_names():
        assert c[name] == pytest.approx(D50 / R, rel=1e-12), name


def test_the_rolling_moment_enters_only_the_total_readings():
    M = -0.4 * R * FT          # resists the rotation the force moment drives
    c = wm.combine_readings([wm.moment_readings(**_one_sphere(moment_y=M))], D50)
    assert c["sum.force.grain"] == pytest.approx(D50 / R, rel=1e-12)
    assert c["sum.total.grain"] == pytest.approx(FT * D50 / (R * FT + M), rel=1e-12)  # = 2/0.6


def test_grain_lever_adds_the_normal_force_moment_of_an_off_centre_member():
    a = 1e-4                    # member centre a ahead of the clump's centre of mass
    c = wm.combine_readings([wm.moment_readings(**_one_sphere(offset=a))], D50)
    assert c["sum.force.member"] == pytest.approx(D50 / R, rel=1e-12)
    # lever (a, 0, -R) from the grain centre: m = R FT - a FN
    assert c["sum.force.grain"] == pytest.approx(FT * D50 / (R * FT - a * FN), rel=1e-12)


def test_sum_abs_and_median_readings_differ_as_defined():
    # two grains: one with the moment of a sphere on a flat wall, one with a reversed moment
    s1, s2 = _one_sphere(), _one_sphere(offset=2e-4)
    X = np.vstack([s1["X"], s2["X"] + [1e-3, 0, 0]])
    xm = np.vstack([s1["xm"], s2["xm"] + [1e-3, 0, 0]])
    pts = np.vstack([s1["w_point"], s2["w_point"] + [1e-3, 0, 0]])
    args = dict(s1, X=X, xm=xm, body=np.array([0, 1]), w_member=np.array([0, 1]),
                w_wall=np.array([0, 0]), w_force=np.vstack([s1["w_force"]] * 2), w_point=pts,
                w_moment=np.zeros((2, 3)), x_mid=5e-4)
    c = wm.combine_readings([wm.moment_readings(**args)], D50)
    m1, m2 = R * FT, R * FT - 2e-4 * FN          # grain-centre moments (m2 < 0)
    assert c["sum.force.grain"] == pytest.approx(2 * FT * D50 / (m1 + m2), rel=1e-12)
    assert c["abs.force.grain"] == pytest.approx(2 * FT * D50 / (abs(m1) + abs(m2)), rel=1e-12)
    assert c["median.force.grain"] == pytest.approx(0.5 * (FT * D50 / m1 + FT * D50 / m2), rel=1e-12)


def test_readings_average_the_samples_before_the_ratio():
    a = wm.moment_readings(**_one_sphere())
    b = json.loads(json.dumps(a))
    for v in b.values():
        v["t"] *= 3.0                              # only t changes in the second sample
    c = wm.combine_readings([a, b], D50)
    assert c["sum.force.grain"] == pytest.approx(2.0 * FT * D50 / (R * FT), rel=1e-12)


def _profile(peak_h_d50, width_d50=3.0, n=20):
    h = (np.arange(n) + 0.5) * D50
    w = np.exp(-0.5 * ((h / D50 - peak_h_d50) / width_d50) ** 2)
    return h, w


def test_an_attached_zone_has_the_paper_thickness():
    from dem.measure import shear_zone_thickness

    h, w = _profile(0.5)
    z = wm.shear_zone(h, w, h_g=0.5 * D50, d50=D50)
    assert z.attached and z.z_lo == h[0]
    assert z.t_s == pytest.approx(shear_zone_thickness(h, w), rel=1e-12)
    # exp(-x^2/18) = 0.05 at x = 3 sqrt(2 ln 20) = 7.34 d50 above the peak (linear interp.
    # between cells 1 d50 apart, whose error is below 0.1 d50 on this curve)
    assert z.t_s / D50 == pytest.approx(0.5 + 3 * math.sqrt(2 * math.log(20)), abs=0.1)


def test_a_zone_at_mid_height_is_detached_and_has_no_thickness():
    h, w = _profile(10.0, width_d50=2.0, n=24)
    z = wm.shear_zone(h, w, h_g=1.0 * D50, d50=D50)
    # the level is 5 % of the sampled maximum (cell at 10.5 d50): exp(-x^2/8) = 0.05 w_max
    # at x = 4.92 d50 either side; linear interpolation between cells 1 d50 apart errs by at
    # most (1/8) |w''|/|w'| = 0.13 d50 there (w = 0.05, w' = x w/4, w'' = (x^2/16 - 1/4) w)
    half = 2.0 * math.sqrt(2 * math.log(1 / (0.05 * math.exp(-0.5 * 0.25 ** 2))))
    assert not z.attached and math.isnan(z.t_s)
    assert z.z_lo / D50 == pytest.approx(10.0 - half, abs=0.14)
    assert z.z_hi / D50 == pytest.approx(10.0 + half, abs=0.14)
    assert z.z_peak / D50 == pytest.approx(9.5)    # cells at 9.5 and 10.5 tie: the first


def test_the_attachment_gap_is_measured_from_the_tooth_tips():
    # peak cell 5.5 d50 (w = 0.88), lower edge where exp(-x^2/2) = 0.05 * 0.88: x = 2.5,
    # at 3.5 d50 (+- 0.15 from the linear interpolation)
    h, w = _profile(6.0, width_d50=1.0, n=24)
    assert not wm.shear_zone(h, w, h_g=1.0 * D50, d50=D50).attached    # 3.5 > 1 + 2
    assert wm.shear_zone(h, w, h_g=2.0 * D50, d50=D50).attached        # 3.5 <= 2 + 2


def test_A_needs_a_resolvable_slip():
    thr = wm.SLIP_RESOLVABLE_D50 * D50
    assert wm.resolvable_A(0.1, 0.99 * thr, D50) is None
    assert wm.resolvable_A(0.1, thr, D50) == pytest.approx(0.1 * D50 / thr)


def test_mechanical_coordination_leaves_rattlers_out_as_yade_does():
    # (sum n_c - N1)/(N - N0 - N1) = (0 + 1 + 3 + 4 + 4 - 1)/(5 - 1 - 1)
    assert wm.mechanical_coordination([0, 1, 3, 4, 4]) == pytest.approx(11 / 3)
    assert math.isnan(wm.mechanical_coordination([0, 1, 1]))


def test_a_sliding_block_has_no_zone_whatever_its_rotation_noise():
    h, w = _profile(6.0, width_d50=1.0, n=24)
    z = wm.shear_zone(h, w, h_g=0.01 * D50, d50=D50)
    assert wm.zone_state(z, B=0.96) == "sliding"
    assert wm.zone_state(z, B=0.5) == "detached"
    assert wm.zone_state(wm.shear_zone(*_profile(0.5), h_g=0.01 * D50, d50=D50), 0.5) == "attached"
    assert wm.zone_state(wm.shear_zone(h, -w, h_g=0.0, d50=D50), 0.5) == "none"


@pytest.mark.parametrize("alpha_deg", [0.0, 14.0, 26.6, 45.0])
def test_on_a_flank_the_normal_force_adds_to_t_but_not_to_m(alpha_deg):
    """A sphere pushed against a flank of inclination alpha (the teeth of R_n: tan alpha =
    R_n for s_g = 2 d50) by F_n with friction F_t: t' = F_n sin a + F_t cos a but
    m' = R F_t (the normal force passes through the centre), so in the force readings
    C = (d50/R)(F_n sin a / F_t + cos a) grows with the roughness from d50/R."""
    a = math.radians(alpha_deg)
    Fn, Ft = 1.0, math.tan(math.radians(18.0))        # sliding at the wall friction
    n = np.array([-math.sin(a), 0.0, math.cos(a)])    # flank normal into the sphere
    f = Fn * n - Ft * np.array([math.cos(a), 0.0, math.sin(a)])
    X = np.array([[0.0, 0.0, R]])
    args = dict(_one_sphere(), w_force=f[None], w_point=X - R * n[None])
    c = wm.combine_readings([wm.moment_readings(**args)], D50)
    expected = D50 / R * (Fn * math.sin(a) / Ft + math.cos(a))
    assert c["sum.force.grain"] == pytest.approx(expected, rel=1e-12)


def _q_axis(axis, angle):
    """Unit quaternion (w, x, y, z) of a rotation by ``angle`` [rad] about unit ``axis``."""
    return np.r_[math.cos(angle / 2), math.sin(angle / 2) * np.asarray(axis, float)][None, :]


def test_omega_readings_of_a_rotation_about_y_alone_agree_below_pi():
    th = np.array([0.3, -1.2, 3.0])
    q0 = np.repeat(_q_axis((1, 0, 0), 0.0), 3, axis=0)
    q = np.concatenate([_q_axis((0, 1, 0), a) for a in th])
    r = wm.omega_readings(th, q0, q)
    assert set(r) == set(wm.OMEGA_READINGS) and wm.OMEGA_DEFAULT in r
    for k in wm.OMEGA_READINGS:
        np.testing.assert_allclose(r[k], th, rtol=1e-12)  # round-off only


def test_orientation_readings_wrap_at_pi_as_yade_state_rot_does():
    """YADE 2023.02a, checked on 2026-12-24 with ``yade -n -x``: State.rot() of a rotation
    by 4.0 rad about y (refOri the identity) reads -2.2832 = 4 - 2 pi; the accumulated
    rotation keeps 4.0."""
    r = wm.omega_readings([4.0], _q_axis((1, 0, 0), 0.0), _q_axis((0, 1, 0), 4.0))
    assert r["accumulated"][0] == 4.0
    assert r["rotvec"][0] == pytest.approx(4.0 - 2 * math.pi, abs=1e-12)
    assert r["yade_rot"][0] == pytest.approx(4.0 - 2 * math.pi, abs=1e-12)


def test_yade_rot_is_expressed_in_the_frame_of_the_reference_orientation():
    """refOri = 1 rad about x, then 0.5 rad about the global y: YADE's State.rot() reads
    (0, 0.27015115293406988, -0.42073549240394825) (yade -n -x on 2026-12-24), i.e.
    0.5 (cos 1, -sin 1) in the reference frame; the global rotation vector's y is 0.5."""
    q0 = _q_axis((1, 0, 0), 1.0)
    q = quat.mul(_q_axis((0, 1, 0), 0.5), q0)
    r = wm.omega_readings([0.5], q0, q)
    assert r["yade_rot"][0] == pytest.approx(0.27015115293406988, abs=1e-12)
    assert r["rotvec"][0] == pytest.approx(0.5, abs=1e-12)
