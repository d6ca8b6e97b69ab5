"""Measurement functions (dem.measure) against hand-computed answers (dem.md §5.5, §5.7, §7)."""
import math

import numpy as np
import pytest

from dem import measure as ms

D50 = 0.5e-3
D = 5e-3


# ------------------------------------------------------------------ global measures (§5.5)
def test_phi_w_from_hand_built_wall_forces():
    # walls: 0 bottom, 1 left, 2 right, 3 top; w_force = force of the wall on the sphere
    w_wall = np.array([1, 2, 3, 3, 0])
    w_force = np.array([[3.0, 0, 0.5],     # left wall pushes a grain to +x
                        [-1.0, 0, 0],      # right wall holds a grain back
                        [0.5, 0, -4.0],    # top wall: friction +x, presses down
                        [0.5, 0, -6.0],
                        [-3.0, 0, 10.0]])  # bottom wall: not part of T or N
    T, N = ms.box_forces(w_wall, w_force, top=3, lateral=[1, 2])
    assert T == pytest.approx(3.0, abs=1e-12)           # 3 - 1 + 0.5 + 0.5
    assert N == pytest.approx(10.0, abs=1e-12)          # 4 + 6
    assert ms.phi_w_deg(T, N) == pytest.approx(math.degrees(math.atan(0.3)), abs=1e-12)
    assert ms.phi_w_deg(T, N) == pytest.approx(16.69924423, abs=1e-7)
    # the same from the resultant force of the grains on each wall (= -sum w_force per wall)
    loads = np.zeros((4, 3))
    np.add.at(loads, w_wall, -w_force)
    assert ms.box_forces_from_wall_loads(loads, 3, [1, 2]) == pytest.approx((3.0, 10.0))
    # servo error against 100 kPa on 0.1 m x 5 mm = 50 N
    assert ms.normal_stress_error(51.0, 1e5, 0.1 * 5e-3) == pytest.approx(0.02)


def test_top_plate_load_eccentricity_of_a_linear_pressure_is_the_kern_formula():
    """A rigid plate of length L loaded by a linear pressure p(x) = p0 (1 + k (x - c)/(L/2)),
    sampled by many equal-spaced contacts: its resultant sits at e = k L/6 from the centre
    (the trapezoid's centroid), so the middle-third limit |e| = L/6 is reached exactly when
    the pressure falls to zero at one end (k = +-1).  Other walls' contacts are ignored and
    the sign of f_z (force on the grain: down) does not matter."""
    L, c, n = 16e-3, 13e-3, 4000
    x = c - L / 2 + (np.arange(n) + 0.5) * L / n          # cell midpoints
    for k in (0.0, 0.4, -1.0, 1.0):
        fz = -(1.0 + k * (x - c) / (L / 2))
        w_wall = np.r_[np.full(n, 1), [0, 2]]
        w_point = np.zeros((n + 2, 3))
        w_point[:n, 0] = x
        w_point[n:, 0] = (c - L, c + L)                    # bottom and lateral contacts
        w_force = np.zeros((n + 2, 3))
        w_force[:n, 2] = fz
        w_force[n:, 2] = (50.0, 50.0)
        e = ms.plate_load_eccentricity(w_wall, w_point, w_force, 1, c, L)
        # the midpoint sum of u^2 over [-1, 1] in n cells is 2/3 - h^2/6 (h = 2/n), so the
        # sampled resultant sits at k/6 - k h^2/24 (4e-9 below k/6 here)
        h = 2.0 / n
        assert e == pytest.approx(k / 6 - k * h * h / 24, rel=1e-9, abs=1e-15)
    assert ms.MIDDLE_THIRD == pytest.approx(1 / 6)
    assert math.isnan(ms.plate_load_eccentricity([0], [[0, 0, 0]], [[0, 0, 1.0]], 1, c, L))


def test_volumetric_strain_dilation_positive():
    # z_top0 = 20 mm above the valleys, h_g = 0.5 mm: reference height 19.75 mm
    assert ms.volumetric_strain(20.39e-3, 20e-3, 0.5e-3) == pytest.approx(0.39 / 19.75)
    assert ms.volumetric_strain(19.9e-3, 20e-3, 0.0) == pytest.approx(-0.005)


def test_inertial_number_hand_value():
    # v = 62 mm/s over h_ref = 10 d50 = 5 mm: gamma_dot = 12.4 /s; rho 2600, p = 100 kPa
    I = ms.inertial_number(0.062 / 5e-3, D50, 2600.0, 1e5)
    assert I == pytest.approx(12.4 * 0.5e-3 * math.sqrt(0.026), rel=1e-12)
    assert I == pytest.approx(9.9975e-4, rel=1e-4)


def test_peak_is_taken_from_the_moving_average_and_residual_is_the_mean():
    du = 1e-5
    u = np.arange(801) * du                      # 0 .. 8 mm
    u0, c = 2e-3, 1e6                            # parabola peak 40 deg at 2 mm
    phi = np.maximum(40.0 - c * (u - u0) ** 2, 30.0 + 0.2 * np.sin(2 * np.pi * u / 1e-3))
    k0 = 200
    phi[k0] += 5.5                               # one-sample spike: raw max 45.5
    # window 0.11 mm = samples k0-5 .. k0+5 (11): the mean of the parabola over them is
    # 40 - c * mean(delta^2) = 40 - 1e6 * 1e-9, and the spike adds 5.5/11 = 0.5
    r = ms.peak_and_residual(u, phi, window=1.1e-4, residual=(6.495e-3, 7.505e-3))
    assert r.peak == pytest.approx(40.0 - 1e-3 + 0.5, abs=1e-9)
    assert r.u_peak == pytest.approx(u0, abs=1e-15)
    # residual: mean of 30 + 0.2 sin over one full period sampled at both ends -> 30
    assert r.residual == pytest.approx(30.0, abs=1e-12)
    assert r.n_residual == 101
    assert r.residual_std == pytest.approx(0.2 / math.sqrt(2) * math.sqrt(100 / 101), rel=1e-9)
    # without smoothing the spike would win
    assert np.max(phi) == pytest.approx(45.5)
    m, _, n = ms.residual_mean(u, phi, 9e-3, 10e-3)
    assert math.isnan(m) and n == 0


def test_moving_average_nonuniform_sampling():
    u = np.array([0.0, 1.0, 1.5, 2.0, 4.0])
    y = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    # window 2: |u_j - u_k| <= 1
    np.testing.assert_allclose(ms.moving_average(u, y, 2.0),
                               [1.5, 2.5, 3.0, 3.0, 5.0])


# ------------------------------------------------------------------ void ratio (§5.7)
def test_void_ratio_box_and_box_volume():
    assert ms.void_ratio_box(1.55, [0.5, 0.25, 0.25]) == pytest.approx(0.55)
    h_g, s_g = 0.5e-3, 1e-3

    def z_wall(x):  # valleys at 0, s_g, 2 s_g...; tips h_g at s_g/2 + k s_g
        t = np.mod(x, s_g) / s_g
        return h_g * (1.0 - np.abs(2.0 * t - 1.0))
    V = ms.box_volume(0.0, 10e-3, D, 20e-3, z_wall=z_wall)
    assert V == pytest.approx(ms.box_volume(0.0, 10e-3, D, 20e-3, h_g=h_g), rel=1e-9)
    assert V == pytest.approx(D * 10e-3 * (20e-3 - 0.25e-3), rel=1e-9)


# ------------------------------------------------------------------ averaging cells (§7.1)
def test_height_profile_binning_exact_means():
    d, x_mid = 2.0 ** -11, 2.0 ** -5            # d50 ~ 0.49 mm; binary-exact cell edges
    Dw = 10 * d
    # (x, y, z) in d50 about (x_mid, *, 0); values
    g = [((0.0, 1.0, 0.25), 1.0),    # cell 0
         ((2.25, 9.5, 0.875), 2.0),  # cell 0 (inside 2.5 d50 in x; y anywhere)
         ((-2.5, 4.0, 0.75), 3.0),   # cell 0 (lower x edge is inside: half-open)
         ((2.5, 4.0, 0.5), 100.0),   # outside: upper x edge excluded
         ((-2.75, 4.0, 0.5), 100.0),  # outside in x
         ((1.0, 4.0, 2.0), 10.0),    # z = 2 d50 exactly: cell 2 (half-open), not cell 1
         ((1.0, 7.0, 2.75), 20.0),   # cell 2
         ((0.0, 5.0, 4.25), 7.0)]    # cell 4
    X = np.array([[x_mid + p[0] * d, p[1] * d, p[2] * d] for p, _ in g])
    v = np.array([val for _, val in g])
    p = ms.height_profile(X, v, x_mid, Dw / 2, Dw, d, z_max=5 * d)
    np.testing.assert_allclose(p.z, (np.arange(5) + 0.5) * d)
    np.testing.assert_array_equal(p.count, [3, 0, 2, 0, 1])
    np.testing.assert_array_equal(p.mean[[0, 2, 4]], [2.0, 15.0, 7.0])
    assert np.isnan(p.mean[1]) and np.isnan(p.mean[3])
    # vector values: the mean of each column
    p2 = ms.height_profile(X, np.column_stack([v, 2 * v]), x_mid, Dw / 2, Dw, d, 5 * d)
    np.testing.assert_array_equal(p2.mean[0], [2.0, 4.0])
    # 5 d50 wide in y centred at D/2 = 5 d50: y in [2.5, 7.5) d50 only
    p5 = ms.height_profile(X, v, x_mid, Dw / 2, Dw, d, 5 * d, cell=(5, 5, 1))
    np.testing.assert_array_equal(p5.count, [1, 0, 2, 0, 1])
    assert p5.mean[0] == 3.0
    # periodic wrap in y: centred at y = 0.5 d50, the grain at y = 9.5 d50 is 1 d50 away
    pw = ms.height_profile(X, v, x_mid, 0.5 * d, Dw, d, 1 * d, cell=(5, 5, 1))
    assert pw.count[0] == 2 and pw.mean[0] == 1.5


def test_height_profile_periodic_x_minimum_image():
    Lx = 0.1
    X = np.array([[0.0002, 1e-3, 0.1e-3],      # 1.2 mm = 2.4 d50 from x_mid across x = Lx
                  [0.001, 1e-3, 0.2e-3],       # 2.0 mm = 4 d50: outside
                  [0.0985, 1e-3, 0.3e-3]])     # 0.5 mm: inside
    p = ms.height_profile(X, [1.0, 5.0, 3.0], 0.0995, D / 2, D, D50, D50, Lx=Lx)
    assert p.count[0] == 2 and p.mean[0] == 2.0
    p0 = ms.height_profile(X, [1.0, 5.0, 3.0], 0.0995, D / 2, D, D50, D50)   # not periodic
    assert p0.count[0] == 1 and p0.mean[0] == 3.0


# ------------------------------------------------------------------ t_s (§7.3)
def test_shear_zone_thickness_linear_decay_is_exact():
    h = (np.arange(30) + 0.5) * D50
    H = 10 * D50
    w = 1.0 * (1.0 - h / H)                       # max at the first cell, h0 = d50/2
    # omega = 0.05 omega(h0): 1 - h/H = 0.05 (1 - h0/H)  ->  h = 0.95 H + 0.05 h0
    assert ms.shear_zone_thickness(h, w) == pytest.approx(0.95 * H + 0.05 * 0.5 * D50, rel=1e-12)


def test_shear_zone_thickness_exponential_decay_within_interpolation_bound():
    lam = 3 * D50
    h = (np.arange(40) + 0.5) * D50
    ts = ms.shear_zone_thickness(h, 0.9 * np.exp(-h / lam))
    exact = h[0] + lam * math.log(20.0)
    # linear interpolation of a convex curve crosses late, by at most
    # dh^2 / (8 lam) * exp(dh / lam) (second-derivative bound over one cell)
    bound = D50 ** 2 / (8 * lam) * math.exp(D50 / lam)
    assert exact <= ts <= exact + bound
    assert ts / D50 == pytest.approx(0.5 + 3 * math.log(20.0), abs=0.06)


def test_shear_zone_thickness_peak_above_wall_and_nan_cells():
    h = (np.arange(9) + 0.5) * D50
    w = np.array([0.0, 0.02, 0.5, 1.0, 0.6, 0.3, 0.1, 0.04, 0.0])  # trapped grains at the wall
    # cells below the peak (0 <= 5 %) are ignored; crossing between cells 6 and 7
    assert ms.shear_zone_thickness(h, w) == pytest.approx((6.5 + 0.05 / 0.06) * D50, rel=1e-12)
    w2 = w.copy()
    w2[6] = np.nan                                  # empty cell: interpolate 5 -> 7
    assert ms.shear_zone_thickness(h, w2) == pytest.approx((5.5 + 2 * 0.25 / 0.26) * D50,
                                                           rel=1e-12)
    assert math.isnan(ms.shear_zone_thickness(h, np.linspace(1.0, 0.5, 9)))   # never reached
    assert math.isnan(ms.shear_zone_thickness(h, np.full(9, np.nan)))
    assert math.isnan(ms.shear_zone_thickness(h, -w))                         # no positive max


# ------------------------------------------------------------------ slip, B, A (§7.4)
def _interface_grains():
    x_mid = 50e-3
    # grains 0..4; members: g0 -> 0, 1; g1 -> 2; g2 -> 3, 4; g3 -> 5; g4 -> 6
    body = np.array([0, 0, 1, 2, 2, 3, 4])
    X = np.array([[x_mid, 1e-3, 0.3e-3], [x_mid + 1e-3, 2e-3, 0.3e-3],
                  [x_mid - 1.2e-3, 3e-3, 0.3e-3], [x_mid + 1.3e-3, 4e-3, 0.3e-3],
                  [x_mid + 0.5e-3, 4.9e-3, 0.3e-3]])
    w_member = np.array([1, 2, 3, 4, 5, 6])
    w_wall = np.array([0, 1, 0, 0, 0, 0])      # member 2 touches the left wall only
    return x_mid, body, X, w_member, w_wall


def test_interface_set_B_and_A():
    x_mid, body, X, w_member, w_wall = _interface_grains()
    # g0, g2 (two contacts, once), g4 touch the bottom within x_mid +- 1.25 mm; g3 at +1.3 mm
    s = ms.interface_set(X, body, w_member, w_wall, 0, x_mid, D50)
    np.testing.assert_array_equal(s, [0, 2, 4])
    ux = np.array([1e-3, 9.0, 2e-3, 9.0, 3e-3])
    om = np.array([0.1, 9.0, 0.2, 9.0, 0.6])
    u, B = ms.slip_and_B(ux[s], 7e-3)
    assert u == pytest.approx(2e-3) and B == pytest.approx(2.0 / 7.0)
    w, A = ms.rotation_and_A(om[s], u, D50)
    assert w == pytest.approx(0.3) and A == pytest.approx(0.3 * 0.5e-3 / 2e-3)   # 0.075
    assert ms.rotation_and_A([0.1], 0.0, D50)[1] is None                        # u = 0
    np.testing.assert_allclose(ms.rotation_slip_ratio([0.2, 0.1, 0.3], [1e-3, 0.0, np.nan], D50),
                               [0.1, np.nan, np.nan])
    # periodic x: window around x_mid = Lx - 0.2 mm reaches grains just after x = 0
    Xp = X.copy()
    Xp[:, 0] -= x_mid - 0.5e-3            # g0 at x = 0.5 mm, g4 at 1.0 mm, g2 at -0.7 mm
    Xp[2, 0] += 0.1                       # g2 wrapped to Lx - 0.7 mm
    sp = ms.interface_set(Xp, body, w_member, w_wall, 0, 0.1 - 0.2e-3, D50, Lx=0.1)
    np.testing.assert_array_equal(sp, [0, 2, 4])   # dx = +0.7, -0.5, +1.2 mm
    s0 = ms.interface_set(Xp, body, w_member, w_wall, 0, 0.1 - 0.2e-3, D50)   # no wrap
    np.testing.assert_array_equal(s0, [2])


# ------------------------------------------------------------------ n', t', m', C (§7.5)
def test_interface_forces_hand_computed_moments_and_signs():
    d50, x0, y0 = D50, 50e-3, 4.5e-3     # window: x0 +- 1.25 mm, y in [3.25, 5.75) mm (wraps)
    # grain centres (grain 1 is a two-member clump: members 1, 2)
    X = np.array([[x0, y0, 0.3e-3],                    # g0 sphere in a valley
                  [x0 + 0.5e-3, y0, 0.5e-3],           # g1 clump on a flank
                  [x0 - 0.5e-3, 0.05e-3, 0.25e-3],     # g2 wrapped near y = 0
                  [x0 + 1.5e-3, y0, 0.3e-3],           # g3 outside in x
                  [x0 + 0.2e-3, 3.2e-3, 0.3e-3],       # g4: contact y outside the window
                  [x0, y0, 1.0e-3]])                   # g5 touches the left wall
    body = np.array([0, 1, 1, 2, 3, 4, 5])
    w_member = np.array([0, 2, 3, 4, 5, 6])
    w_wall = np.array([0, 0, 0, 0, 0, 1])
    w_point = np.array([[x0, y0, 0.0],
                        [x0 + 0.3e-3, y0 + 0.1e-3, 0.2e-3],
                        [x0 - 0.6e-3, 5.1e-3, 0.05e-3],     # unwrapped: y = 0.1 mm
                        [x0 + 1.5e-3, y0, 0.0],
                        [x0 + 0.2e-3, 3.2e-3, 0.0],         # dy = -1.3 mm from y0
                        [x0 - 0.3e-3, y0, 1.0e-3]])
    w_force = np.array([[-2.0, 0, 10.0],      # friction resisting +x
                        [1.0, 0.5, 4.0],
                        [-1.0, 0, 5.0],
                        [-50.0, 0, 50.0],
                        [-4.0, 0, 6.0],
                        [7.0, 0, 0.0]])
    w_moment = np.zeros((6, 3))
    w_moment[0, 1] = 0.2e-3                   # rolling moment on g0, clockwise
    # (c - X) x f, y component = r_z f_x - r_x f_z:
    #   g0: r = (0, 0, -0.3 mm):              (-0.3e-3)(-2)           = +0.6e-3
    #   g1: r = (-0.2, 0.1, -0.3) mm:         (-0.3e-3)(1) + 0.2e-3*4 = +0.5e-3
    #   g2: r = (-0.1, 0.05, -0.2) mm (min image in y): (-0.2e-3)(-1) + 0.1e-3*5 = +0.7e-3
    #   g4: r = (0, 0, -0.3) mm:              (-0.3e-3)(-4)           = +1.2e-3
    r = ms.interface_forces(X, body, w_member, w_wall, w_force, w_point, 0, x0, y0, D, d50,
                            w_moment=w_moment)
    assert r.count == 3
    assert r.n == pytest.approx(19.0)                     # 10 + 4 + 5
    assert r.t == pytest.approx(2.0)                      # -(-2 + 1 - 1)
    assert r.m == pytest.approx(2.0e-3, rel=1e-12)        # 0.6 + 0.2 + 0.5 + 0.7 (e-3)
    assert r.C == pytest.approx(0.5, rel=1e-12)           # 2 * 0.5e-3 / 2e-3
    f = ms.interface_forces(X, body, w_member, w_wall, w_force, w_point, 0, x0, y0, D, d50,
                            w_moment=w_moment, full_width=True)
    assert f.count == 4
    assert (f.n, f.t) == pytest.approx((25.0, 6.0))
    assert f.m == pytest.approx(3.2e-3, rel=1e-12)
    assert f.C == pytest.approx(6.0 * 0.5e-3 / 3.2e-3, rel=1e-12)
    # without the rolling moment; an empty window gives C None
    assert ms.interface_forces(X, body, w_member, w_wall, w_force, w_point, 0, x0, y0, D,
                               d50).m == pytest.approx(1.8e-3, rel=1e-12)
    e = ms.interface_forces(X, body, w_member, w_wall, w_force, w_point, 0, 0.0, y0, D, d50)
    assert e.count == 0 and e.C is None


def test_interface_forces_periodic_x_lever_uses_minimum_image():
    Lx, d50 = 0.1, 1e-3
    X = np.array([[0.0004, 2.5e-3, 0.3e-3]])           # wrapped centre
    pt = np.array([[0.1003, 2.5e-3, 0.0]])             # unwrapped contact point, 0.7 mm behind?
    # c - X = 0.0999 -> minimum image -0.1 mm; (r x f)_y = -r_x f_z = 0.1e-3 * 5
    r = ms.interface_forces(X, [0], [0], [0], [[0.0, 0, 5.0]], pt, 0, 0.0995, 2.5e-3, D, d50,
                            Lx=Lx)
    assert r.count == 1 and r.m == pytest.approx(5e-4, rel=1e-9) and r.t == 0.0


# ------------------------------------------------------------------ eq 6 stress (§7.6)
def test_eq6_sphere_squeezed_between_two_forces():
    R, F, V = 0.25e-3, 3.0, 2e-9
    X = np.zeros((1, 3))
    # two wall contacts: top pushes down, bottom pushes up
    S = ms.grain_stress_sums(1, X, [0], [], [], np.zeros((0, 3)), np.zeros((0, 3)),
                             w_member=[0, 0], w_force=[[0, 0, -F], [0, 0, F]],
                             w_point=[[0, 0, R], [0, 0, -R]])
    sig = ms.eq6_stress(S, V)
    expect = np.zeros((3, 3))
    expect[2, 2] = 2 * R * F / V                   # compression positive
    np.testing.assert_allclose(sig, expect, atol=1e-9)
    # the same load through a sphere pair: force on j (upper sphere) is +F e_z
    X2 = np.array([[0, 0, 0], [0, 0, 2 * R]])
    S2 = ms.grain_stress_sums(2, X2, [0, 1], [0], [1], [[0, 0, F]], [[0, 0, R]])
    np.testing.assert_allclose(ms.eq6_stress(S2, V), expect, atol=1e-9)
    np.testing.assert_allclose(S2[0, 2, 2], -R * F)   # each grain: branch R, force -F


def test_eq6_periodic_branch_uses_minimum_image():
    # two spheres (radius a) on a ring of period D = 4a in y: centres y = a, 3a; they touch
    # at y = 2a and, across the boundary, at y = 0 = 4a (point reported unwrapped at 4a)
    a, F = 0.25e-3, 2.0
    X = np.array([[0, a, 0], [0, 3 * a, 0]])
    i, j = [0, 1], [1, 0]
    force = [[0, F, 0], [0, F, 0]]                 # repulsive, force on j
    point = [[0, 2 * a, 0], [0, 4 * a, 0]]
    S = ms.grain_stress_sums(2, X, [0, 1], i, j, force, point, period=(0, 4 * a, 0))
    V = 4 * a * 1e-3 * 1e-3
    sig = ms.eq6_stress(S, V)
    assert sig[1, 1] == pytest.approx(4 * a * F / V, rel=1e-12)   # each contact: 2 a F
    assert np.count_nonzero(np.abs(sig) > 1e-9) == 1


def test_eq6_nonsymmetric_with_contact_moments_spheres():
    # sphere with top/bottom contacts carrying opposite tangential forces; the contact moments
    # (sum M_y = 2 R Ft) keep it in rotational equilibrium, eq 6 itself has no moment term
    R, Fn, Ft, V = 0.25e-3, 4.0, 1.0, 1e-9
    S = ms.grain_stress_sums(1, np.zeros((1, 3)), [0], [], [], np.zeros((0, 3)),
                             np.zeros((0, 3)), w_member=[0, 0],
                             w_force=[[Ft, 0, Fn], [-Ft, 0, -Fn]],
                             w_point=[[0, 0, -R], [0, 0, R]])
    p = ms.paper_stress_components(ms.eq6_stress(S, V))
    assert p["sigma22"] == pytest.approx(2 * R * Fn / V)
    assert p["sigma21"] == pytest.approx(2 * R * Ft / V)        # zx: branch z, force x
    assert p["sigma12"] == pytest.approx(0.0, abs=1e-9)         # xz
    assert p["sigma11"] == pytest.approx(0.0, abs=1e-9)
    # raw (tension-positive) S_xz - S_zx = -sum (x x f)_y = sum M_y
    assert S[0, 0, 2] - S[0, 2, 0] == pytest.approx(2 * R * Ft)


def test_eq6_clump_symmetric_from_grain_centre_not_from_member_centres():
    # clump: members at (-a, 0, 0) and (a, 0, 0), radius r, centre at 0, in equilibrium:
    # vertical couple -2aF balanced by the horizontal couple 2 r P with P = a F / r
    a, r, F, V = 0.2e-3, 0.15e-3, 3.0, 1e-9
    P = a * F / r
    X = np.zeros((1, 3))
    xm = np.array([[-a, 0, 0], [a, 0, 0]])
    wm = [0, 1, 0, 1]
    wp = [[-a, 0, r], [a, 0, -r], [-a, 0, -r], [a, 0, r]]
    wf = [[0, 0, -F], [0, 0, F], [-P, 0, 0], [P, 0, 0]]
    args = (1, X, [0, 0], [], [], np.zeros((0, 3)), np.zeros((0, 3)))
    Sg = ms.grain_stress_sums(*args, w_member=wm, w_force=wf, w_point=wp)
    Sm = ms.grain_stress_sums(*args, w_member=wm, w_force=wf, w_point=wp, xm=xm,
                              branch_origin="member_centre")
    sg = ms.paper_stress_components(ms.eq6_stress(Sg, V))
    sm = ms.paper_stress_components(ms.eq6_stress(Sm, V))
    # grain centre: xx = -2aP/V, zz = 2rF/V, xz = zx = -2aF/V (symmetric)
    assert sg["sigma11"] == pytest.approx(-2 * a * P / V)
    assert sg["sigma22"] == pytest.approx(2 * r * F / V)
    assert sg["sigma12"] == pytest.approx(-2 * a * F / V)
    assert sg["sigma21"] == pytest.approx(-2 * a * F / V)
    # member centres: branches (0, 0, +-r) only: xx = xz = 0, zx = -2 r P/V = -2aF/V
    assert sm["sigma11"] == pytest.approx(0.0, abs=1e-6)
    assert sm["sigma12"] == pytest.approx(0.0, abs=1e-6)
    assert sm["sigma21"] == pytest.approx(-2 * a * F / V)
    assert sm["sigma22"] == pytest.approx(2 * r * F / V)
    with pytest.raises(ValueError, match="member positions"):
        ms.grain_stress_sums(*args, w_member=wm, w_force=wf, w_point=wp,
                             branch_origin="member_centre")


def test_eq6_profile_over_cells():
    R, F = 0.1e-3, 1.0
    X = np.array([[0.0, 1e-3, 0.2e-3], [0.0, 4e-3, 0.3e-3], [0.0, 2e-3, 1.2e-3]])
    body = [0, 1, 2]
    # each grain squeezed vertically by 2 wall-type contacts with force F (g2 by 2F)
    wm = [0, 0, 1, 1, 2, 2]
    wp, wf = [], []
    for g, f in ((0, F), (1, F), (2, 2 * F)):
        wp += [X[g] + [0, 0, R], X[g] - [0, 0, R]]
        wf += [[0, 0, -f], [0, 0, f]]
    S = ms.grain_stress_sums(3, X, body, [], [], np.zeros((0, 3)), np.zeros((0, 3)),
                             w_member=wm, w_force=wf, w_point=wp, period=(0, D, 0))
    cells = ms.profile_cells(0.0, D / 2, D, D50, 3 * D50)
    sig, cnt = ms.eq6_stress_profile(cells, X, S)
    V = 5 * D50 * D * D50
    assert cells.volume == pytest.approx(V)
    np.testing.assert_array_equal(cnt, [2, 0, 1])
    np.testing.assert_allclose(sig[:, 2, 2], [2 * 2 * R * F / V, 0.0, 2 * R * 2 * F / V])


# ------------------------------------------------------------------ void ratio per cell (§7.2)
def _cubic_lattice(a, x_range, z_range, y_shift=0.0):
    s = 2 * a
    xs = np.arange(x_range[0] + a, x_range[1], s)
    ys = np.arange(a, D, s) + y_shift            # may straddle y = D (not wrapped)
    zs = np.arange(z_range[0] + a, z_range[1], s)
    P = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), -1).reshape(-1, 3)
    return P, np.full(len(P), a)


E_SC = 6.0 / math.pi - 1.0        # simple cubic: solid fraction pi/6


def test_void_ratio_simple_cubic_lattice():
    a = 0.25e-3                                   # spacing 0.5 mm: cell = 10 x 10 x 2 periods
    xm, rm = _cubic_lattice(a, (0.0, 10e-3), (0.0, 3e-3), y_shift=0.1e-3)
    cells = ms.profile_cells(5e-3, D / 2, D, 1e-3, 1e-3)          # d50 = 1 mm here
    assert len(cells) == 1 and np.allclose(cells.size, [5e-3, D, 1e-3])
    c = ms.void_ratio_cells(cells, xm, rm)[0]
    assert c.V_cell == pytest.approx(5e-3 * D * 1e-3)
    assert c.V_out == 0.0
    # 2^16 Sobol points: the binomial standard error bounds the quasi-random error
    assert 0.005 < c.e_err < 0.008
    assert c.e == pytest.approx(E_SC, abs=2 * c.e_err)
    assert c.V_solid / c.V_cell == pytest.approx(math.pi / 6, abs=2 * c.e_err * (math.pi / 6) ** 2)
    # regular grid (midpoint rule), lattice not aligned with it, spacing r/8
    xs = xm + [0.037e-3, 0.0, 0.011e-3]
    g = ms.void_ratio_cells(cells, xs, rm, method="grid", spacing=a / 8)[0]
    assert g.e == pytest.approx(E_SC, abs=0.01)


def test_void_ratio_with_wall_below_and_teeth_volume():
    a = 0.125e-3
    cells = ms.profile_cells(5e-3, D / 2, D, D50, D50)             # z in [0, 0.5 mm)
    # flat wall at z = 0.25 mm, lattice above it: the upper half of the cell is one period
    xm, rm = _cubic_lattice(a, (0.0, 10e-3), (0.25e-3, 2e-3))
    c = ms.void_ratio_cells(cells, xm, rm, z_wall=lambda x: np.full_like(x, 0.25e-3))[0]
    assert c.V_out == pytest.approx(0.5 * c.V_cell, rel=1e-12)      # Sobol net: exact halves
    assert c.e == pytest.approx(E_SC, abs=2 * c.e_err)
    # saw-tooth teeth, no grains: s_g = 2 d50 = 1 mm, h_g = 0.25 mm (R_n = 0.5), valleys at
    # x = 0, 1, 2 ... mm, tips at 0.5, 1.5 ... mm; the cell spans x = 3.75 .. 6.25 mm
    h_g, s_g = 0.25e-3, 1e-3

    def z_wall(x):
        t = np.mod(x, s_g) / s_g
        return h_g * (1.0 - np.abs(2.0 * t - 1.0))
    t = ms.void_ratio_cells(cells, np.zeros((0, 3)), np.zeros(0), z_wall=z_wall)[0]
    # [3.75, 5.75] mm: two periods, mean height h_g/2; [5.75, 6.25] mm: symmetric about the
    # valley at 6 mm, from h_g/2 to 0, mean h_g/4.  Mean over 2.5 mm: (2 h_g/2 + 0.5 h_g/4)/2.5
    # = 0.45 h_g; as a fraction of the 0.5 mm cell height: 0.225
    assert t.V_out / t.V_cell == pytest.approx(0.45 * h_g / D50, abs=2e-3)
    assert math.isnan(t.e)


# ------------------------------------------------------------------ coordination (§7.7)
def test_coordination_member_level_with_walls_and_distinct_neighbours():
    # grains: g0 = members 0, 1; g1 = members 2, 3; g2 = member 4; g3 = member 5
    body = np.array([0, 0, 1, 1, 2, 3])
    i = np.array([0, 1, 1, 3, 0, 5])
    j = np.array([2, 3, 4, 4, 1, 4])     # (0, 1) is inside g0: ignored
    w_member = np.array([0, 5, 5])       # g0 on one wall, g3 on two walls
    c = ms.coordination(4, body, i, j, w_member)
    # g0: 0-2, 1-3, 1-4, wall = 4; g1: 0-2, 1-3, 3-4 = 3; g2: 1-4, 3-4, 5-4 = 3; g3: 5-4 + 2 = 3
    np.testing.assert_array_equal(c.contacts, [4, 3, 3, 3])
    assert c.Z == pytest.approx(13 / 4)
    # distinct grains: g0 {1, 2}, g1 {0, 2}, g2 {0, 1, 3}, g3 {2}
    np.testing.assert_array_equal(c.neighbours, [2, 2, 3, 1])
    assert c.Z_nb == pytest.approx(8 / 4)
    # exclude grains within 2 d50 of the lateral walls (g3 at x = 0.5 mm from the left wall)
    X = np.array([[10e-3, 0, 0], [20e-3, 0, 0], [30e-3, 0, 0], [0.5e-3, 0, 0]])
    e = ms.coordination(4, body, i, j, w_member, X=X, x_bounds=(0.0, 100e-3), margin=2 * D50)
    assert e.n_grains == 3
    assert e.Z == pytest.approx(10 / 3) and e.Z_nb == pytest.approx(7 / 3)
    assert ms.coordination(4, body, i, j).Z == pytest.approx(10 / 4)   # without walls


# ------------------------------------------------------------------ polar distribution (§7.8)
def test_polar_force_distribution_known_normals():
    def n(deg):
        t = math.radians(deg)
        return [math.cos(t), 0.0, math.sin(t)]
    normals = np.array([n(135), n(-45), n(45), n(90), n(180)])   # -45 is 135 folded
    fn = np.array([2.0, 2.0, 1.0, 0.5, 1.0])
    p = ms.polar_force_distribution(normals, fn)
    assert len(p.mean_fn) == 18 and p.centres_deg[13] == 135.0
    np.testing.assert_array_equal(p.count[[0, 4, 9, 13]], [1, 1, 1, 2])   # 90 -> [90, 100)
    np.testing.assert_allclose(p.mean_fn[[0, 4, 9, 13]], [1.0, 1.0, 0.5, 2.0])
    assert np.isnan(p.mean_fn[[1, 2, 3, 5, 10, 17]]).all()
    # chi (x-z) = [[3.5, -1.5], [-1.5, 3.0]] / 6.5: major axis at 1/2 atan2(2 chi_xz, xx - zz)
    np.testing.assert_allclose(p.chi, np.array([[3.5, -1.5], [-1.5, 3.0]]) / 6.5, atol=1e-15)
    assert p.major_deg == pytest.approx(180.0 + 0.5 * math.degrees(math.atan2(-3.0, 0.5)))
    assert p.major_deg == pytest.approx(139.73, abs=0.01)
    # pure vertical load: 90 deg
    assert ms.polar_force_distribution([n(90), n(-90)], [1.0, 3.0]).major_deg == pytest.approx(90)


def test_contact_set_wrappers_use_the_documented_fields():
    from dem.contacts import ContactSet
    R, F = 0.25e-3, 3.0
    # two spheres stacked in z, the lower on the bottom wall (0), the upper under the top (3)
    X = np.array([[0, 1e-3, R], [0, 1e-3, 3 * R]])
    cs = ContactSet(i=np.array([0]), j=np.array([1]), normal=np.array([[0, 0, 1.0]]),
                    overlap=np.array([1e-6]), fn=np.array([F]), force=np.array([[0, 0, F]]),
                    point=np.array([[0, 1e-3, 2 * R]]), moment=np.zeros((1, 3)),
                    w_member=np.array([0, 1]), w_wall=np.array([0, 3]),
                    w_normal=np.array([[0, 0, 1.0], [0, 0, -1.0]]), w_overlap=np.zeros(2),
                    w_force=np.array([[-0.5, 0, F], [0.5, 0, -F]]),
                    w_point=np.array([[0, 1e-3, 0], [0, 1e-3, 4 * R]]), w_moment=np.zeros((2, 3)))
    assert ms.box_forces_cs(cs, 3, [1, 2]) == pytest.approx((0.5, F))
    assert ms.coordination_cs(cs, 2, [0, 1]).Z == pytest.approx(2.0)
    assert ms.polar_force_distribution_cs(cs).major_deg == pytest.approx(90.0)
    S = ms.grain_stress_sums_cs(cs, 2, X, [0, 1], period=(0, D, 0))
    # each sphere: two vertical contacts, branch R, compressive F: S_zz = -2 R F; friction
    # -0.5 at the bottom, +0.5 at the top: S_zx = (-R)(-0.5) + R (0.5) for the pair of walls
    np.testing.assert_allclose(S[:, 2, 2], [-2 * R * F, -2 * R * F])
    np.testing.assert_allclose(S[:, 2, 0], [0.5 * R, 0.5 * R])
    r = ms.interface_forces_cs(cs, X, [0, 1], 0, 0.0, 1e-3, D, D50)
    assert (r.n, r.t, r.m) == pytest.approx((F, 0.5, 0.5 * R))


def test_core_void_ratio_leaves_out_the_wall_layer():
    # walled box [0, L]^3 with a simple cubic lattice in its core only: centres from 3a to
    # L - 3a, so a layer 2a thick along every wall holds no grain.  The core at margin 2a is
    # the lattice (cell faces at 2a, 4a, ...): e = 6/pi - 1; the whole box is far looser.
    a, n = 0.25e-3, 8
    L = 2 * a * (n + 2)
    c = 3 * a + 2 * a * np.arange(n)
    xm = np.stack(np.meshgrid(c, c, c, indexing="ij"), -1).reshape(-1, 3)
    rm = np.full(len(xm), a)
    e = ms.core_void_ratio((0, 0, 0), (L, L, L), xm, rm, margin=2 * a)
    assert e == pytest.approx(E_SC, abs=0.015)          # 2 sd of the 2^16-point estimate
    e_box = ms.void_ratio_box(L ** 3, [len(xm) * 4 / 3 * math.pi * a ** 3])
    # the box holds (10/8)^3 lattice cells per grain: e = (10/8)^3 (1 + e_SC) - 1 = 2.73
    assert e_box == pytest.approx((10 / 8) ** 3 * (1 + E_SC) - 1, rel=1e-12)
    assert e_box > 2 * E_SC
    with pytest.raises(ValueError, match="leaves no core"):
        ms.core_void_ratio((0, 0, 0), (L, L, L), xm, rm, margin=L / 2)


# ---- the core void ratio with a periodic axis ----------------------------------------
def test_core_void_ratio_of_a_simple_cubic_lattice_periodic_in_y():
    """Spheres of radius a/2 on a simple cubic lattice of spacing a, periodic in y over 4a:
    solid fraction pi/6, e = 6/pi - 1, with the core cut through sphere centres in x and z
    (margin 1.5a there, none along the periodic y).  Tolerance 0.007: the sampling error
    void_ratio_cells states for 2^16 Sobol points at e ~ 0.9 (2^18 are used here)."""
    a = 1.0
    g = np.arange(0, 11) * a
    X, Y, Z = np.meshgrid(g, np.arange(4) * a, g, indexing="ij")
    x = np.c_[X.ravel(), Y.ravel(), Z.ravel()]
    r = np.full(len(x), 0.5 * a)
    e = ms.core_void_ratio((1.0, 0.0, 1.0), (9.0, 4.0, 9.0), x, r, (1.5 * a, 0.0, 1.5 * a),
                           n_points=2 ** 18, period=(0.0, 4.0 * a, 0.0))
    assert e == pytest.approx(6 / math.pi - 1, abs=0.007)
    # without the periodic images the spheres at y = 0 lose their halves below it: looser
    e_np = ms.core_void_ratio((1.0, 0.0, 1.0), (9.0, 4.0, 9.0), x, r, (1.5 * a, 0.0, 1.5 * a),
                              n_points=2 ** 18)
    assert e_np > e + 0.05
