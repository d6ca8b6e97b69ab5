"""Clump templates: union mass properties, principal frame, scaling, shape metrics (dem.md §3.2, §3.6)."""

import math

import numpy as np
import pytest

from dem import clumps as C

PI6 = math.pi / 6.0
N_MC = 2**18  # quasi-MC points for the small cases (16 scrambles of 2^14)


# ----------------------------------------------------------------------------- independent references
def axisymmetric_exact(z, r):
    """Exact union volume, centroid z and inertia (axial, transverse about the centroid) of
    spheres centred on the z axis: the section at height z is the disc of radius^2
    max_k(r_k^2 - (z - z_k)^2), a piecewise quadratic, integrated piecewise by Gauss-Legendre
    (exact for the degree-<=6 integrands)."""
    z = np.asarray(z, float)
    r = np.asarray(r, float)
    bps = list(z - r) + list(z + r)
    for i in range(len(z)):
        for j in range(i + 1, len(z)):
            if z[i] != z[j]:
                bps.append((r[i] ** 2 - r[j] ** 2 + z[j] ** 2 - z[i] ** 2) / (2 * (z[j] - z[i])))
    bps = np.unique(bps)
    gx, gw = np.polynomial.legendre.leggauss(6)
    mom = np.zeros(4)  # int A, int z A, int z^2 A, int rho^4
    for a, b in zip(bps[:-1], bps[1:]):
        rho2 = r**2 - (0.5 * (a + b) - z) ** 2
        k = int(np.argmax(rho2))
        if rho2[k] <= 0:
            continue
        t = 0.5 * (b - a) * gx + 0.5 * (a + b)
        w = 0.5 * (b - a) * gw
        s2 = r[k] ** 2 - (t - z[k]) ** 2
        A = math.pi * s2
        mom += [w @ A, w @ (t * A), w @ (t * t * A), w @ (s2 * s2)]
    V = mom[0]
    zc = mom[1] / V
    i_ax = math.pi / 2 * mom[3]
    i_tr = math.pi / 4 * mom[3] + (mom[2] - V * zc**2)
    return V, zc, i_ax, i_tr


def lens_volume(r1, r2, s):
    """Volume of the intersection of two spheres with centre distance s (|r1 - r2| < s < r1 + r2)."""
    return math.pi * (r1 + r2 - s) ** 2 * (s * s + 2 * s * r2 - 3 * r2 * r2 + 2 * s * r1 + 6 * r1 * r2 - 3 * r1 * r1) / (12 * s)


def random_rotation(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def on_axis(z, r, axis, origin):
    """Template with spheres at origin + z_k * axis."""
    return C.ClumpTemplate(origin + np.outer(z, axis), r, "axisymmetric")


# ----------------------------------------------------------------------------- exact cases
def test_single_sphere_exact():
    d = 1.7
    mp = C.mass_properties(C.ClumpTemplate.sphere(d / 2))
    V = math.pi * d**3 / 6
    assert mp.method == "exact" and mp.volume_err == 0.0
    assert mp.volume == pytest.approx(V, rel=1e-14)
    np.testing.assert_allclose(mp.principal_moments, 0.4 * V * (d / 2) ** 2, rtol=1e-14)
    np.testing.assert_allclose(mp.inertia, 0.4 * V * (d / 2) ** 2 * np.eye(3), rtol=1e-14, atol=0)
    assert mp.d_eq == pytest.approx(d, rel=1e-14)
    assert C.ClumpTemplate.sphere().radii[0] == 0.5 and C.mass_properties(C.ClumpTemplate.sphere()).d_eq == pytest.approx(1.0)


def test_disjoint_pair_is_parallel_axis_sum_and_matches_sobol():
    r1, r2, s = 0.3, 0.5, 1.0  # gap 0.2
    rng = np.random.default_rng(1)
    axis = random_rotation(rng)[:, 0]
    origin = np.array([0.3, -0.2, 0.1])
    t = on_axis([0.0, s], [r1, r2], axis, origin)
    mp = C.mass_properties(t)
    m1, m2 = 4 / 3 * math.pi * r1**3, 4 / 3 * math.pi * r2**3
    mu = m1 * m2 / (m1 + m2)
    i_ax = 0.4 * (m1 * r1**2 + m2 * r2**2)
    i_tr = i_ax + mu * s * s  # reduced-mass form of the parallel-axis sum
    expect = i_tr * np.eye(3) + (i_ax - i_tr) * np.outer(axis, axis)
    assert mp.method == "exact" and mp.volume == pytest.approx(m1 + m2, rel=1e-14)
    np.testing.assert_allclose(mp.centroid, origin + axis * s * m2 / (m1 + m2), rtol=0, atol=1e-14)
    np.testing.assert_allclose(mp.inertia, expect, rtol=0, atol=1e-14)
    np.testing.assert_allclose(mp.principal_moments, sorted([i_ax, i_tr, i_tr]), rtol=1e-13)
    # the quasi-MC path agrees within its own 3-sigma bound
    mc = C.mass_properties(t, n_points=N_MC, exact_if_disjoint=False)
    assert mc.method == "sobol"
    assert abs(mc.volume - mp.volume) <= 3 * mc.volume_err
    assert np.all(np.abs(mc.principal_moments - mp.principal_moments) <= 3 * mc.principal_moments_err + 1e-12)


def test_overlap_detection():
    assert not C.members_overlap(on_axis([0, 1.0], [0.5, 0.5], np.array([1.0, 0, 0]), np.zeros(3)))  # touching
    assert C.members_overlap(on_axis([0, 0.99], [0.5, 0.5], np.array([1.0, 0, 0]), np.zeros(3)))
    assert C.members_overlap(on_axis([0, 0.1], [0.5, 0.2], np.array([1.0, 0, 0]), np.zeros(3)))  # contained


# ----------------------------------------------------------------------------- overlapping members
def test_overlapping_pair_lens_volume_and_exact_inertia():
    r1, r2, s = 0.5, 0.4, 0.6
    rng = np.random.default_rng(2)
    axis = random_rotation(rng)[:, 0]
    origin = np.array([-0.1, 0.25, 0.4])
    t = on_axis([0.0, s], [r1, r2], axis, origin)
    mp = C.mass_properties(t, n_points=N_MC, seed=3)
    V = 4 / 3 * math.pi * (r1**3 + r2**3) - lens_volume(r1, r2, s)
    V_ax, zc, i_ax, i_tr = axisymmetric_exact([0.0, s], [r1, r2])
    assert V_ax == pytest.approx(V, rel=1e-13)  # the two references agree
    # the error bar is small, and the estimate lies within it
    assert mp.volume_err / V < 1e-3
    assert abs(mp.volume - V) <= 3 * mp.volume_err
    assert np.all(np.abs(mp.centroid - (origin + zc * axis)) <= 3 * mp.centroid_err + 1e-12)
    expect = i_tr * np.eye(3) + (i_ax - i_tr) * np.outer(axis, axis)
    assert np.all(mp.inertia_err / i_tr < 1e-3)
    assert np.all(np.abs(mp.inertia - expect) <= 3.5 * mp.inertia_err)
    assert np.all(np.abs(mp.principal_moments - np.sort([i_tr, i_tr, i_ax])) <= 3.5 * mp.principal_moments_err)
    # the principal axis of the distinct (axial) moment is the line of centres
    k = int(np.argmin(np.abs(mp.principal_moments - i_ax)))
    assert abs(mp.rotation[:, k] @ axis) == pytest.approx(1.0, abs=1e-4)


def test_error_bar_is_calibrated():
    """Across independent seeds the normalised errors z = (estimate - exact)/sigma have RMS ~ 1.

    sigma comes from 16 scrambles, so z is ~ Student-t with 15 dof: E z^2 = 15/13, and the
    mean of 32 values of z^2 has sd 0.33, giving RMS in [0.55, 1.5] at ~99 %.  A sigma off by
    a factor 2 either way fails."""
    z, r = [0.0, 0.45, 0.8], [0.35, 0.3, 0.4]  # three collinear overlapping spheres
    V, zc, i_ax, i_tr = axisymmetric_exact(z, r)
    assert i_ax < i_tr  # elongated: the axial moment is the smallest
    t = on_axis(z, r, np.array([0.0, 0.0, 1.0]), np.zeros(3))
    zv, zi = [], []
    for seed in range(32):
        mp = C.mass_properties(t, n_points=2**14, seed=100 + seed)
        zv.append((mp.volume - V) / mp.volume_err)
        zi.append((mp.principal_moments[0] - i_ax) / mp.principal_moments_err[0])
    for zs in (zv, zi):
        rms = math.sqrt(np.mean(np.square(zs)))
        assert 0.55 <= rms <= 1.5, zs


def test_more_points_shrink_error():
    t = on_axis([0.0, 0.6], [0.5, 0.4], np.array([0.0, 1.0, 0.0]), np.zeros(3))
    e_lo = C.mass_properties(t, n_points=2**14).volume_err
    e_hi = C.mass_properties(t, n_points=2**20).volume_err
    assert e_hi < e_lo / 8  # 64x points: at least the MC rate 1/sqrt(N)


# ----------------------------------------------------------------------------- principal frame, scaling
@pytest.fixture(scope="module")
def rotated_paper():
    rng = np.random.default_rng(7)
    q = random_rotation(rng)
    t = C.paper_template()
    return t, t.transformed(scale=0.37, rotation=q.T, origin=[-1.0, 2.0, 0.5])


def test_principal_frame(rotated_paper):
    t0, t = rotated_paper
    mp = C.mass_properties(t, n_points=2**19)
    Q = mp.rotation
    np.testing.assert_allclose(Q.T @ Q, np.eye(3), atol=1e-12)
    assert np.linalg.det(Q) == pytest.approx(1.0, abs=1e-12)
    D = Q.T @ mp.inertia @ Q
    np.testing.assert_allclose(D, np.diag(mp.principal_moments), atol=1e-12 * np.trace(mp.inertia))
    assert np.all(np.diff(mp.principal_moments) > 0)
    pt, pmp = C.principal_template(t, n_points=2**19)
    # rigid motion + uniform scale: pairwise distances scale by one factor
    d0 = np.linalg.norm(t0.centres[:, None] - t0.centres[None], axis=-1)
    d1 = np.linalg.norm(pt.centres[:, None] - pt.centres[None], axis=-1)
    s = pt.radii[0] / t0.radii[0]
    np.testing.assert_allclose(d1, s * d0, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(pt.radii, s * t0.radii, rtol=1e-12)
    # re-measured in its own frame: centroid at 0, inertia diagonal, same principal moments
    check = C.mass_properties(pt, n_points=2**19, seed=5)
    tol = 3 * np.hypot(check.centroid_err, pmp.centroid_err) + 1e-12
    assert np.all(np.abs(check.centroid) <= tol)
    off = check.inertia - np.diag(np.diag(check.inertia))
    assert np.all(np.abs(off) <= 3.5 * check.inertia_err + 1e-12)
    sig = np.hypot(check.principal_moments_err, pmp.principal_moments_err)
    assert np.all(np.abs(check.principal_moments - pmp.principal_moments) <= 3 * sig)
    assert abs(check.volume - PI6) <= 3 * math.hypot(check.volume_err, pmp.volume_err)


def test_scaling_volume_d3_inertia_d5():
    t = C.paper_template()
    d = 4.0e-4  # m
    mp1 = C.mass_properties(t, n_points=2**16)
    mpd = C.mass_properties(t.transformed(scale=d), n_points=2**16)  # same scrambles, scaled box
    assert mpd.volume == pytest.approx(mp1.volume * d**3, rel=1e-12)
    np.testing.assert_allclose(mpd.principal_moments, mp1.principal_moments * d**5, rtol=1e-10)
    np.testing.assert_allclose(mpd.volume_err, mp1.volume_err * d**3, rtol=1e-9)
    sc = mp1.scaled(d)
    assert sc.volume == pytest.approx(mpd.volume, rel=1e-12)
    np.testing.assert_allclose(sc.inertia, mpd.inertia, rtol=1e-8, atol=1e-10 * np.abs(mpd.inertia).max())
    a, amp = C.principal_template(t, d_eq=1.0, n_points=2**16)
    b, bmp = C.principal_template(t, d_eq=2.0, n_points=2**16)
    np.testing.assert_allclose(b.centres, 2 * a.centres, rtol=1e-12, atol=1e-15)
    assert bmp.volume == pytest.approx(8 * PI6, rel=1e-14) and amp.volume == pytest.approx(PI6, rel=1e-14)
    np.testing.assert_allclose(bmp.principal_moments, 32 * amp.principal_moments, rtol=1e-12)
    rho = 2600.0
    mass, mom = C.scaled_mass_properties(amp, d, rho)
    assert mass == pytest.approx(rho * math.pi * d**3 / 6, rel=1e-14)
    np.testing.assert_allclose(mom, rho * amp.principal_moments * d**5, rtol=1e-14)
    # sphere check of the d^5 law: I = (2/5) m (d/2)^2 = rho pi d^5 / 60
    _, smp = C.principal_template(C.ClumpTemplate.sphere())
    mass, mom = C.scaled_mass_properties(smp, d, rho)
    np.testing.assert_allclose(mom, 0.1 * mass * d**2, rtol=1e-13)


# ----------------------------------------------------------------------------- geometry helpers
def test_enclosing_sphere_analytic():
    two = on_axis([0.0, 0.9], [0.3, 0.5], np.array([0.6, 0.8, 0.0]), np.array([1.0, 1.0, 1.0]))
    _, d = C.enclosing_sphere(two)
    assert d == pytest.approx(0.9 + 0.3 + 0.5, rel=1e-9)
    inner = on_axis([0.0, 0.1], [0.5, 0.2], np.array([0.0, 0.0, 1.0]), np.zeros(3))
    assert C.enclosing_sphere(inner)[1] == pytest.approx(1.0, rel=1e-9)
    v = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float) * 0.2  # tetrahedron
    tet = C.ClumpTemplate(v + 0.3, np.full(4, 0.25))
    xc, d = C.enclosing_sphere(tet)
    assert d == pytest.approx(2 * (0.2 * math.sqrt(3) + 0.25), rel=1e-9)
    np.testing.assert_allclose(xc, 0.3, atol=1e-7)


def test_hull_feret_aspect_of_capsule():
    """Two equal spheres: hull = capsule pi r^2 s + 4/3 pi r^3; widths s + 2r and 2r."""
    r, s = 0.3, 0.4
    a = np.array([0.0, 0.6, 0.8])
    t = on_axis([0.0, s], [r, r], a, np.zeros(3))
    m = C.shape_metrics(t, n_points=N_MC, hull_points=2000, n_directions=10_000)
    vh = math.pi * r * r * s + 4 / 3 * math.pi * r**3
    assert 0 < m.hull_rel_bound < 0.01
    assert vh / (1 + m.hull_rel_bound) <= m.hull_volume <= vh  # inscribed polytope, bounded deficit
    # width along any unit u is s |a.u| + 2r; the extents use the estimated principal axes,
    # which for the degenerate transverse pair are any two axes orthogonal to the estimated
    # axial one (tilted from a by the quasi-MC error, ~0.1 deg)
    np.testing.assert_allclose(m.extents, s * np.abs(m.mass.rotation.T @ a) + 2 * r, rtol=1e-12)
    assert m.aspect_ratio == pytest.approx((s + 2 * r) / (2 * r), rel=2e-3)
    assert m.feret_max == pytest.approx(s + 2 * r, rel=1e-9)
    assert m.feret_min == pytest.approx(2 * r, rel=1e-9)
    assert m.d_circ == pytest.approx(s + 2 * r, rel=1e-9)
    V = 8 / 3 * math.pi * r**3 - lens_volume(r, r, s)
    assert abs(m.ci1 - math.pi * (s + 2 * r) ** 3 / 6 / V) <= 3 * m.ci1_err
    assert m.overcount == pytest.approx(8 / 3 * math.pi * r**3 / V, rel=5 * m.mass.volume_err / V)


# ----------------------------------------------------------------------------- the paper's grain
PAPER = {"ci1": 2.07, "ci2": 1.16, "aspect_ratio": 1.50}
NOTE = {  # dem.md §3.6, "Computed properties"
    "ci1": 2.097, "ci2": 1.154, "aspect_ratio": 1.493, "deq_over_dcirc": 0.7812, "overcount": 1.152,
    "inertia": (0.0632, 0.0642, 0.0875), "extents": (0.981, 0.978, 0.657), "feret_ratio": 1.495,
}


@pytest.fixture(scope="module")
def paper_metrics():
    return C.shape_metrics(C.paper_template(), n_points=2**20)


def test_paper_template_matches_paper_targets(paper_metrics):
    m = paper_metrics
    for k, target in PAPER.items():
        assert getattr(m, k) == pytest.approx(target, rel=0.05), k
    # the hull polytope's underestimate does not change the verdict
    assert m.hull_rel_bound < 0.002
    assert m.ci2 * (1 + m.hull_rel_bound) == pytest.approx(PAPER["ci2"], rel=0.05)
    dd = m.member_d_over_dcirc
    assert dd.shape == (4,) and np.all((dd >= 0.50) & (dd <= 0.60)), dd


def test_paper_template_matches_note_table(paper_metrics):
    m = paper_metrics
    assert m.ci1 == pytest.approx(NOTE["ci1"], rel=0.02)
    assert m.ci2 == pytest.approx(NOTE["ci2"], rel=0.02)
    assert m.aspect_ratio == pytest.approx(NOTE["aspect_ratio"], rel=0.02)
    assert m.feret_ratio == pytest.approx(NOTE["feret_ratio"], rel=0.02)
    assert m.d_eq / m.d_circ == pytest.approx(NOTE["deq_over_dcirc"], rel=0.02)
    assert m.overcount == pytest.approx(NOTE["overcount"], rel=0.02)
    np.testing.assert_allclose(m.inertia_over_m_dcirc2, NOTE["inertia"], rtol=0.02)
    np.testing.assert_allclose(m.extents / m.d_circ, NOTE["extents"], rtol=0.02)
    # the file is in units of d_eq and already in its principal frame
    assert m.d_eq == pytest.approx(1.0, abs=3 * m.mass.volume_err / (3 * PI6) + 2e-4)
    assert m.enclosing_centre_offset / m.d_circ < 0.01
    assert np.all(np.abs(m.mass.centroid) < 1e-3)
    assert np.abs(np.diag(m.mass.rotation)).min() > 0.999


def test_paper_principal_template_volume():
    t, mp = C.principal_template(C.paper_template(), d_eq=1.0, n_points=2**19, seed=11)
    assert mp.volume == pytest.approx(PI6, rel=1e-14)
    check = C.mass_properties(t, n_points=2**19, seed=12)  # independent scrambles
    assert abs(check.volume - PI6) <= 3 * math.hypot(check.volume_err, mp.volume_err)
    assert check.volume_err / PI6 < 5e-4
    np.testing.assert_allclose(check.rotation, np.eye(3), atol=1e-2)


def test_prolate_alternative_matches_note():
    m = C.shape_metrics(C.paper_prolate_template(), n_points=2**18, hull_points=2000)
    assert m.ci1 == pytest.approx(2.17, rel=0.02)
    assert m.ci2 == pytest.approx(1.136, rel=0.02)
    assert m.aspect_ratio == pytest.approx(1.46, rel=0.02)
    assert m.feret_ratio == pytest.approx(1.52, rel=0.02)
    assert m.d_eq / m.d_circ == pytest.approx(0.7724, rel=0.02)
    np.testing.assert_allclose(m.extents / m.d_circ, (0.984, 0.773, 0.672), rtol=0.02)
    assert np.all((m.member_d_over_dcirc >= 0.50) & (m.member_d_over_dcirc <= 0.60))


# ----------------------------------------------------------------------------- I/O and validation
def test_toml_and_csv_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    t = C.ClumpTemplate(rng.normal(size=(5, 3)), rng.uniform(0.1, 0.4, 5), 'odd "name"')
    t.to_toml(tmp_path / "a.toml", units="d_eq", comment="test\nfile")
    u = C.ClumpTemplate.from_toml(tmp_path / "a.toml")
    assert u.name == t.name
    np.testing.assert_array_equal(u.centres, t.centres)
    np.testing.assert_array_equal(u.radii, t.radii)
    t.to_csv(tmp_path / "b.csv")
    v = C.ClumpTemplate.from_csv(tmp_path / "b.csv")
    assert v.name == "b"
    np.testing.assert_array_equal(v.centres, t.centres)
    np.testing.assert_array_equal(v.radii, t.radii)
    (tmp_path / "c.csv").write_text("# comment\nr, z, y, x\n0.5, 3, 2, 1\n")
    w = C.ClumpTemplate.from_csv(tmp_path / "c.csv")
    np.testing.assert_array_equal(w.centres, [[1.0, 2.0, 3.0]])
    assert w.radii[0] == 0.5
    (tmp_path / "d.toml").write_text('length = 2.0\n[[sphere]]\nx = 1\ny = 0\nz = 0\nr = 0.25\n')
    s = C.ClumpTemplate.from_toml(tmp_path / "d.toml")
    assert s.name == "d" and s.radii[0] == 0.5 and s.centres[0, 0] == 2.0
    with pytest.raises(ValueError):
        t.centres[0, 0] = 1.0  # read-only


@pytest.mark.parametrize(
    "centres, radii, match",
    [
        ([[0, 0, 0], [1, 0, 0]], [0.5, -0.1], r"radius\[1\] = -0.1 must be > 0"),
        ([[0, 0, 0]], [0.0], r"radius\[0\] = 0.0 must be > 0"),
        ([[0, 0, 0]], [float("nan")], r"radius\[0\] = nan is not finite"),
        ([[0, float("nan"), 0]], [0.5], r"centre\[0\] = \[0.0, nan, 0.0\] is not finite"),
        (np.zeros((0, 3)), np.zeros(0), "at least one member"),
        ([], [], "at least one member"),
        ([[0, 0]], [0.5], r"shape \(n, 3\)"),
        ([[0, 0, 0]], [0.5, 0.5], "radii must have shape"),
    ],
)
def test_bad_input(centres, radii, match):
    with pytest.raises(ValueError, match=match):
        C.ClumpTemplate(centres, radii, "bad")


def test_bad_files(tmp_path):
    (tmp_path / "empty.toml").write_text('name = "nothing"\n')
    with pytest.raises(ValueError, match="at least one member"):
        C.ClumpTemplate.from_toml(tmp_path / "empty.toml")
    (tmp_path / "neg.toml").write_text("[[sphere]]\nx = 0\ny = 0\nz = 0\nr = -1\n")
    with pytest.raises(ValueError, match=r"radius\[0\] = -1.0 must be > 0"):
        C.ClumpTemplate.from_toml(tmp_path / "neg.toml")
    (tmp_path / "miss.toml").write_text("[[sphere]]\nx = 0\ny = 0\nr = 1\n")
    with pytest.raises(ValueError, match="needs keys x, y, z, r"):
        C.ClumpTemplate.from_toml(tmp_path / "miss.toml")
    (tmp_path / "bad.csv").write_text("x,y,r\n0,0,1\n")
    with pytest.raises(ValueError, match="x, y, z, r"):
        C.ClumpTemplate.from_csv(tmp_path / "bad.csv")
    (tmp_path / "nan.csv").write_text("x,y,z,r\n0,0,0,nan\n")
    with pytest.raises(ValueError, match="is not finite"):
        C.ClumpTemplate.from_csv(tmp_path / "nan.csv")
