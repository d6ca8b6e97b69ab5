"""DEM core: contact law, integration, neighbours, walls (issue 2).  Damping off unless stated."""
import math

import numpy as np
import pytest

from dem.engine import rebuild
from dem.materials import ContactModel, Material
from dem.packing import random_spheres
from dem.system import SimulationError, System
from dem.walls import Plane, rectangle, saw_tooth

# the DEM kernels compiled once for the whole run (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("dem_kernels_compiled")

G = 9.81
E_C = 300e6
RHO = 2600.0


def sphere_mass(r, rho=RHO):
    return rho * 4.0 / 3.0 * math.pi * r ** 3


def _active(s):
    return int(np.count_nonzero(s.P.state))


# --------------------------------------------------------------------------- contact law
def test_head_on_collision_duration_and_restitution():
    r, v0 = 1e-3, 0.05
    s = System(gravity=(0, 0, 0), damping=0.0, threads=1)
    g = s.add_material(Material(friction_deg=26.0))
    s.add_spheres([[0, 0, 0], [2 * r + 1e-6, 0, 0]], r, g, v=[[v0, 0, 0], [-v0, 0, 0]])
    s.finalize()
    kn = E_C * r  # E_c 2 r r / (2 r)
    T = math.pi * math.sqrt(0.5 * sphere_mass(r) / kn)
    s.S = s.S._replace(dt=T / 400)
    steps_in_contact = 0
    for _ in range(5000):
        s.run(1)
        if _active(s):
            steps_in_contact += 1
        elif steps_in_contact:
            break
    duration = steps_in_contact * s.dt
    assert duration == pytest.approx(T, rel=0.01)
    e = (s.B.v[1, 0] - s.B.v[0, 0]) / (2 * v0)
    assert e == pytest.approx(1.0, abs=1e-3)


def _fcc_packing(ncell, r, overlap, seed):
    a = 2 * math.sqrt(2) * r * (1 - overlap)  # nearest neighbours at a/sqrt(2) = 2 r (1 - overlap)
    base = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    cells = np.array([(i, j, k) for i in range(ncell) for j in range(ncell) for k in range(ncell)])
    x = ((cells[:, None, :] + base[None]) * a).reshape(-1, 3) + 0.25 * a
    rng = np.random.default_rng(seed)
    L = ncell * a
    return np.mod(x, L), L, rng


def test_frictionless_packing_conserves_energy():
    r = 5e-4
    x, L, rng = _fcc_packing(4, r, 0.01, seed=3)
    s = System(period=(L, L, L), gravity=(0, 0, 0), damping=0.0, dt_safety=0.1, threads=1)
    g = s.add_material(Material(friction_deg=0.0))
    radii = r * (1 + 0.02 * rng.uniform(-1, 1, len(x)))
    s.add_spheres(x, radii, g, v=rng.normal(0, 0.02, (len(x), 3)))
    s.run(50)
    e0 = s.kinetic_energy() + s.elastic_energy()
    es = []
    for _ in range(20):
        s.run(500)
        es.append(s.kinetic_energy() + s.elastic_energy())
    assert s.step == 10050
    assert _active(s) > 2 * len(x)  # dense: many contacts throughout
    assert np.max(np.abs(np.array(es) / e0 - 1)) < 5e-3


def test_linear_momentum_conserved_to_round_off():
    r = 5e-4
    x, L, rng = _fcc_packing(3, r, 0.01, seed=4)
    s = System(period=(L, L, L), gravity=(0, 0, 0), damping=0.0, threads=2)
    g = s.add_material(Material(friction_deg=26.0))
    radii = r * (1 + 0.02 * rng.uniform(-1, 1, len(x)))
    s.add_spheres(x, radii, g, v=rng.normal(0, 0.05, (len(x), 3)), w=rng.normal(0, 50, (len(x), 3)))
    s.finalize()
    p0 = (s.B.m[:, None] * s.B.v).sum(0)
    s.run(3000)
    p1 = (s.B.m[:, None] * s.B.v).sum(0)
    pscale = np.sum(s.B.m * np.linalg.norm(s.B.v, axis=1))
    assert _active(s) > 3 * len(x)
    assert np.abs(s.P.fs).max() > 0  # friction active
    assert np.all(np.abs(p1 - p0) < 1e-12 * pscale)


def _sphere_on_plane(mu, v0, r=1e-3, damping=0.0):
    s = System(gravity=(0, 0, -G), damping=damping, dt_safety=0.2, threads=1)
    g = s.add_material(Material(friction_deg=math.degrees(math.atan(mu))))
    kn = 4.0 / 3.0 * E_C * r  # facet convention, R_w = 2 r
    z = r - sphere_mass(r) * G / kn  # static equilibrium overlap
    s.add_spheres([[0, 0, z]], r, g, v=[[v0, 0, 0]])
    s.add_wall("ground", Plane((0, 0, 0), (0, 0, 1)), g)
    return s


def test_sliding_sphere_ends_rolling_at_five_sevenths():
    v0, mu, r = 0.2, 0.3, 1e-3
    s = _sphere_on_plane(mu, v0, r)
    t_slip = 2 * v0 / (7 * mu * G)  # sliding phase duration
    s.run(int(1.5 * t_slip / s.dt))
    vs, ws = [], []
    for _ in range(400):
        s.run(5)
        vs.append(s.B.v[0, 0])
        ws.append(s.B.w[0, 1])
    v = np.mean(vs)
    assert v == pytest.approx(5 / 7 * v0, rel=0.01)
    assert np.mean(ws) * r == pytest.approx(v, rel=0.01)  # rolling without slip, w_y r = v


def _incline(theta_deg, mu, r=1e-3):
    th = math.radians(theta_deg)
    down = np.array([math.cos(th), 0, -math.sin(th)])  # down-slope unit vector
    nrm = np.array([math.sin(th), 0, math.cos(th)])
    mesh = rectangle(-0.05 * down - 0.01 * np.array([0, 1, 0]), 0.2 * down, (0, 0.02, 0), 4, 2)
    s = System(gravity=(0, 0, -G), damping=0.0, dt_safety=0.2, threads=1)
    g = s.add_material(Material(friction_deg=math.degrees(math.atan(mu))))
    kn = 4.0 / 3.0 * E_C * r
    h = r - sphere_mass(r) * G * math.cos(th) / kn
    s.add_spheres([h * nrm + 0.0003 * down], r, g)
    s.add_wall("slope", mesh, g)
    return s, down


@pytest.mark.parametrize("theta,mu,mode", [(20.0, 0.3, "roll"), (30.0, 0.1, "slide")])
def test_sphere_on_inclined_facet(theta, mu, mode):
    s, down = _incline(theta, mu)
    th = math.radians(theta)
    assert (mu >= 2 / 7 * math.tan(th)) == (mode == "roll")
    a_exp = 5 / 7 * G * math.sin(th) if mode == "roll" else G * (math.sin(th) - mu * math.cos(th))
    s.run(200)
    t, v = [], []
    for _ in range(30):
        s.run(100)
        t.append(s.time)
        v.append(s.B.v[0] @ down)
    a = np.polyfit(t, v, 1)[0]
    assert a == pytest.approx(a_exp, rel=0.01)


# --------------------------------------------------------------------------- walls
def _static_wall_force(mesh_or_plane, pos, r=5e-4, period=(0, 0, 0), contact=None):
    """Force of a wall on a sphere held at ``pos`` (one evaluation, frictionless)."""
    s = System(period=period, gravity=(0, 0, 0), damping=0.0, threads=1, contact=contact)
    g = s.add_material(Material(friction_deg=0.0))
    s.add_spheres([pos], r, g)
    walls = mesh_or_plane if isinstance(mesh_or_plane, list) else [mesh_or_plane]
    for k, w in enumerate(walls):
        s.add_wall(f"w{k}", w, g)
    s.run(1)
    return s.B.F[0].copy(), s


def _plane_force(point, normal, pos, r=5e-4):
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    L = (np.asarray(pos) - point) @ n
    return max(r - L, 0.0) * 4 / 3 * E_C * r * n


def test_saw_tooth_valley_and_ridge_equal_analytic_planes():
    d50, Rn, r = 5e-4, 1.0, 5e-4
    D = 4e-3
    mesh = saw_tooth(Rn, d50, 0.0, 6e-3, D, ny=3)
    hg = Rn * d50
    # valley at x = 2 s_g = 2 mm: flanks through (2mm, 0) with inclination 45 deg
    xv = 2e-3
    a = math.atan(Rn)
    for depth in (0.005, 0.02):
        z = (r * (1 - depth)) / math.cos(a)  # centre on the valley axis touching both flanks
        pos = np.array([xv, 1.3e-3, z])
        F, s = _static_wall_force(mesh, pos, period=(0, D, 0))
        n_left = np.array([math.sin(a), 0, math.cos(a)])   # flank descending into the valley from the left
        n_right = np.array([-math.sin(a), 0, math.cos(a)])
        Fa = _plane_force([xv, 0, 0], n_left, pos) + _plane_force([xv, 0, 0], n_right, pos)
        assert np.allclose(F, Fa, rtol=1e-10, atol=1e-12 * np.abs(Fa).max())
        assert s.WS.ncontact[0] == 2
    # ridge (tip) at x = 2.5 mm: sphere right above touches the ridge line only once
    xr = 2.5e-3
    for y in (0.0, 1e-3, 4e-3 / 3):  # mid-strip, and exactly on internal/seam edges
        pos = np.array([xr, y, hg + 0.99 * r])
        F, s = _static_wall_force(mesh, pos, period=(0, D, 0))
        Fa = 0.01 * r * 4 / 3 * E_C * r * np.array([0, 0, 1.0])
        assert np.allclose(F, Fa, rtol=1e-9, atol=1e-12)
        assert s.WS.ncontact[0] == 1


def _closest_on_segment(x, z, prof_x, prof_z, k):
    """Distance from (x, z) to segment k of the 2D profile polyline, and the closest point."""
    p0 = np.array([prof_x[k], prof_z[k]])
    p1 = np.array([prof_x[k + 1], prof_z[k + 1]])
    t = np.clip((np.array([x, z]) - p0) @ (p1 - p0) / ((p1 - p0) @ (p1 - p0)), 0, 1)
    q = p0 + t * (p1 - p0)
    return np.hypot(x - q[0], z - q[1]), q


def test_facet_force_continuous_across_ridge_and_edges():
    """Scan a sphere across a ridge and along a flank: force = closest-point law of the profile."""
    d50, Rn, r = 5e-4, 0.5, 5e-4
    D = 4e-3
    mesh = saw_tooth(Rn, d50, 0.0, 6e-3, D, ny=4)
    xs = np.linspace(2.1e-3, 2.9e-3, 33)
    prof_x = np.array([2e-3, 2.5e-3, 3e-3])
    prof_z = np.array([0.0, Rn * d50, 0.0])
    for x in xs:
        z = 0.55e-3
        pos = np.array([x, 0.77e-3, z])
        F, _ = _static_wall_force(mesh, pos, period=(0, D, 0))
        # analytic: nearest point on the 2D polyline (each segment and the shared tip once)
        best = None
        for k in range(2):
            d, q = _closest_on_segment(x, z, prof_x, prof_z, k)
            if best is None or d < best[0]:
                best = (d, q)
        d, q = best
        # valley-free region: only one feature can touch; its force is along the closest-point normal
        U = max(r - d, 0)
        nvec = np.array([x - q[0], 0, z - q[1]]) / d
        Fa = U * 4 / 3 * E_C * r * nvec
        assert np.allclose(F, Fa, rtol=1e-9, atol=1e-9 * max(np.abs(Fa).max(), 1e-9))


def test_facet_double_edge_is_each_flank_on_its_own():
    """YADE's convention (ContactModel.facet_double_edge): every flank of the profile is a
    surface of its own, so the force is the sum over the segments of each one's closest-point
    law: twice the single force on the ridge, and the neighbouring flank's edge contact in
    front of a flank near the tip.  Internal diagonals and the y seam stay single."""
    d50, Rn, r = 5e-4, 0.5, 5e-4
    D = 4e-3
    mesh = saw_tooth(Rn, d50, 0.0, 6e-3, D, ny=4)
    yade = ContactModel(facet_double_edge=True)
    prof_x = np.array([2e-3, 2.5e-3, 3e-3])
    prof_z = np.array([0.0, Rn * d50, 0.0])
    kn = 4 / 3 * E_C * r
    n_double = 0
    for x in np.linspace(2.1e-3, 2.9e-3, 33):
        for y in (0.77e-3, 1e-3):  # mid-strip, and on a seam between strips
            z = 0.55e-3
            pos = np.array([x, y, z])
            F, s = _static_wall_force(mesh, pos, period=(0, D, 0), contact=yade)
            Fa = np.zeros(3)
            n_seg = 0
            for k in range(2):
                d, q = _closest_on_segment(x, z, prof_x, prof_z, k)
                if d < r:
                    Fa += (r - d) * kn * np.array([x - q[0], 0, z - q[1]]) / d
                    n_seg += 1
            assert np.allclose(F, Fa, rtol=1e-9, atol=1e-9 * max(np.abs(Fa).max(), 1e-9))
            assert s.WS.ncontact[0] == n_seg
            n_double += n_seg == 2
            assert list(s.contacts().w_wall) == [0] * n_seg  # the twin keys map to the wall
    assert n_double >= 8  # the scan crosses the band where both flanks reach the sphere
    # on the ridge: exactly twice the single contact
    pos = np.array([2.5e-3, 1.3e-3, Rn * d50 + 0.99 * r])
    F1, _ = _static_wall_force(mesh, pos, period=(0, D, 0))
    F2, s = _static_wall_force(mesh, pos, period=(0, D, 0), contact=yade)
    assert np.allclose(F2, 2 * F1, rtol=1e-12) and s.WS.ncontact[0] == 2
    # a flat facet pair has no crease: one contact with the flag too
    flat = rectangle((0, 0, 0), (4e-3, 0, 0), (0, 4e-3, 0), 4, 4)
    F, s = _static_wall_force(flat, np.array([1.25e-3, 1.25e-3, 0.98 * r]), contact=yade)
    assert np.allclose(F, _plane_force(np.zeros(3), (0, 0, 1), [0, 0, 0.98 * r]), rtol=1e-10)
    assert s.WS.ncontact[0] == 1


def test_flat_facets_count_shared_edges_and_vertices_once():
    mesh = rectangle((0, 0, 0), (4e-3, 0, 0), (0, 4e-3, 0), 4, 4)  # 32 triangles, 1 mm cells
    r = 5e-4
    for x, y in ((1e-3, 1e-3), (1e-3, 1.5e-3), (1.25e-3, 1.25e-3), (2.0e-3, 2.3e-3)):
        pos = np.array([x, y, 0.98 * r])
        F, s = _static_wall_force(mesh, pos)
        Fa = _plane_force(np.zeros(3), (0, 0, 1), pos)
        assert np.allclose(F, Fa, rtol=1e-10)
        assert s.WS.ncontact[0] == 1


@pytest.mark.filterwarnings("error::RuntimeWarning")   # an ASCII STL reads without warnings
def test_mesh_from_file_round_trip(tmp_path):
    import meshio

    from dem.walls import mesh_from_file

    mesh = saw_tooth(1.0, 5e-4, 0, 4e-3, 2e-3, ny=2)
    path = tmp_path / "teeth.stl"
    meshio.write(str(path), meshio.Mesh(mesh.vertices * 1e3, [("triangle", mesh.faces)]))
    back = mesh_from_file(path, scale=1e-3)
    pos = np.array([1e-3, 0.7e-3, 0.3e-3])
    F1, _ = _static_wall_force(mesh, pos)
    F2, _ = _static_wall_force(back, pos)
    assert np.allclose(F1, F2, rtol=1e-6)


def test_periodic_contact_equals_interior_contact():
    r, L = 5e-4, 6e-3
    out = []
    for y0 in (3e-3, L - 0.4e-3):  # second pair straddles y = L
        s = System(period=(0, L, 0), gravity=(0, 0, 0), damping=0.0, threads=1)
        g = s.add_material(Material(friction_deg=26.0))
        ya, yb = y0, (y0 + 1.98 * r) % L
        s.add_spheres([[1e-3, ya, 1e-3], [1.1e-3, yb, 1.05e-3]], r, g,
                      v=[[0.01, 0.002, 0], [-0.01, 0, 0.003]], w=[[1, 2, 3], [0, -1, 0]])
        s.run(3)
        out.append((s.B.F.copy(), s.B.T.copy(), s.P.fs.copy()))
    for a, b in zip(out[0], out[1]):
        assert np.allclose(a, b, rtol=1e-9, atol=1e-15)
    assert np.abs(out[0][2]).max() > 0  # shear history was active


def _first_step_loads(x, v, w, rad, mat, mats, period, dt):
    """Paper eqs 1-4 and the rolling law written pair by pair in numpy, for contacts
    without history (the first step): the load on every sphere (F, T)."""
    from dem.kernels.neighbours import brute_force_pairs

    n = len(rad)
    F = np.zeros((n, 3))
    T = np.zeros((n, 3))
    bi, bj = brute_force_pairs(x, rad, np.arange(n), np.asarray(period, float), 0.0)
    for i, j in zip(bi, bj):
        d = x[j] - x[i]
        for k in range(3):
            if period[k] > 0:
                d[k] -= period[k] * np.round(d[k] / period[k])
        dist = np.linalg.norm(d)
        ri, rj = rad[i], rad[j]
        if dist >= ri + rj:
            continue
        nrm, U = d / dist, ri + rj - dist
        a, b = mats[mat[i]], mats[mat[j]]
        kn = 2 * a.E_c * ri * b.E_c * rj / (a.E_c * ri + b.E_c * rj)
        ka, kb = a.E_c * a.nu_c * ri, b.E_c * b.nu_c * rj
        ks = 2 * ka * kb / (ka + kb)
        fn = kn * U
        vr = (ri + rj) / dist * (v[j] - v[i]) - np.cross(ri * w[i] + rj * w[j], nrm)
        fs = -ks * dt * (vr - vr.dot(nrm) * nrm)
        lim = np.tan(np.radians(min(a.friction_deg, b.friction_deg))) * fn
        if np.linalg.norm(fs) > lim:
            fs *= lim / np.linalg.norm(fs)
        q = np.cross(nrm, fs)
        M = np.zeros(3)
        if a.rolling and b.rolling:
            dth = (w[j] - w[i]) * dt
            M = -2 * a.beta * b.beta / (a.beta + b.beta) * ks * ri * rj * (dth - dth.dot(nrm) * nrm)
            mlim = min(a.eta * ri, b.eta * rj) * fn
            if np.linalg.norm(M) > mlim:
                M *= mlim / np.linalg.norm(M)
        F[j] += fn * nrm + fs
        F[i] -= fn * nrm + fs
        T[i] += -(ri - U / 2) * q - M
        T[j] += -(rj - U / 2) * q + M
    return F, T


@pytest.mark.parametrize("threads", [1, 2])
def test_batched_pair_kernel_equals_the_law_pair_by_pair(threads):
    """The pair kernel gathers contacts into batches of BATCH and scatters the results
    (kernels.pairs); here thousands of contacts over many batches, rows split between
    batches, two materials (one rolling) and the radius law must give every sphere the load
    of the law applied pair by pair.  Tolerance: both sum the same few terms in double
    precision, so they agree to round-off (1e-12 relative to the largest load)."""
    from dem.kernels.pairs import BATCH

    rng = np.random.default_rng(11)
    n, L = 1200, 3.6e-3
    rad = rng.uniform(1.0e-4, 1.6e-4, n)
    x = random_spheres(rad, (0, 0, 0), (L, L, L), period=(L, L, L), seed=4)
    rad = rad * 1.2  # overlaps of up to 20 % of the radius
    v = rng.normal(0, 0.05, (n, 3))
    w = rng.normal(0, 200.0, (n, 3))
    mats = [Material(E_c=300e6, nu_c=0.3, friction_deg=30.0, rolling=True, beta=0.7, eta=0.4),
            Material(E_c=150e6, nu_c=0.2, friction_deg=20.0)]
    s = System(period=(L, L, L), gravity=(0, 0, 0), damping=0.0, threads=threads)
    g = [s.add_material(m) for m in mats]
    half = n // 2
    s.add_spheres(x[:half], rad[:half], g[0], v=v[:half], w=w[:half])
    s.add_spheres(x[half:], rad[half:], g[1], v=v[half:], w=w[half:])
    s.finalize()
    assert s.threads == threads
    mat = np.r_[np.zeros(half, int), np.ones(n - half, int)]
    F, T = _first_step_loads(s.B.x.copy(), s.B.v.copy(), s.B.w.copy(), rad, mat, mats, (L, L, L), s.S.dt)
    contacts = int(np.count_nonzero(np.linalg.norm(F, axis=1)))
    s.run(1)
    assert int(np.count_nonzero(s.P.state)) > 20 * BATCH  # many batches
    assert contacts > 0.9 * n
    scale = np.abs(F).max()
    assert np.abs(s.B.F - F).max() < 1e-12 * scale
    assert np.abs(s.B.T - T).max() < 1e-12 * np.abs(T).max()
    assert abs(s.B.F.sum(axis=0)).max() < 1e-12 * scale  # Newton's third law


@pytest.mark.parametrize("period", [(0, 0, 0), (0, 3e-3, 0), (3e-3, 3e-3, 3e-3)])
@pytest.mark.parametrize("skin", [3e-5, 2.5e-4])
def test_neighbour_list_equals_brute_force(period, skin):
    """The list is exact: the one-pass build (rows of at most CAP neighbours) and, with the
    large skin, the two-pass build its longer rows need."""
    from dem.kernels.neighbours import CAP, brute_force_pairs, build_pairs

    rng = np.random.default_rng(7)
    n = 1500
    x = rng.uniform(0, 3e-3, (n, 3))
    rad = rng.uniform(0.5e-4, 1.5e-4, n)
    body = np.arange(n) // 2  # pairs of members share a body (clump-like): excluded
    period = np.array(period, float)
    rs, pj = build_pairs(x, rad, body, period, skin, 2 * rad.max() + skin)
    assert (np.diff(rs).max() > CAP) == (skin > 1e-4)  # which build ran
    bi, bj = brute_force_pairs(x, rad, body, period, skin)
    got = sorted(zip(np.repeat(np.arange(n), np.diff(rs)).tolist(), pj.tolist()))
    assert got == sorted(zip(bi.tolist(), bj.tolist()))
    assert len(got) > n  # non-trivial
    assert all(np.all(np.diff(pj[rs[i]:rs[i + 1]]) > 0) for i in range(n))


def test_history_survives_rebuild_bit_for_bit():
    r, L = 5e-4, 6e-3
    radii = np.random.default_rng(2).uniform(0.9, 1.1, 60) * r
    x = random_spheres(radii, (0, 0, 0), (L, L, L), period=(L, L, L), seed=5)

    def make():
        s = System(period=(L, L, L), gravity=(0, 0, 0), damping=0.0, threads=1)
        g = s.add_material(Material())
        s.add_spheres(x, radii * 1.25, g, v=np.random.default_rng(3).normal(0, 0.1, (60, 3)))
        return s

    a, b = make(), make()
    a.run(300)
    b.run(150)
    rebuild(b)  # forced extra rebuild halfway
    b.run(150)
    assert a.n_rebuilds < b.n_rebuilds
    assert np.array_equal(a.B.x, b.B.x) and np.array_equal(a.B.w, b.B.w)


def test_settled_packing_loads_the_plane_with_its_weight():
    """Spheres with contact moments (free rolling on a flat floor never stops otherwise)."""
    r = 5e-4
    L = 5e-3
    radii = np.random.default_rng(11).uniform(0.8, 1.2, 120) * r
    x = random_spheres(radii, (0, 0, 1.2 * r), (L, L, 10e-3), period=(L, L, 0), seed=1)
    s = System(period=(L, L, 0), gravity=(0, 0, -G), damping=0.4, threads=2)
    g = s.add_material(Material(E_c=10e6, rolling=True))
    s.add_spheres(x, radii, g)
    w = s.add_wall("ground", Plane((0, 0, 0), (0, 0, 1)), g)
    s.finalize()
    weight = s.B.m.sum() * G
    s.run(200_000, callback=lambda s: np.abs(s.B.v).max() < 1e-7, every=5000)
    assert np.abs(s.B.v).max() < 1e-7
    Fz = -s.wall_force(w)[2]  # grains push the ground downwards
    assert Fz == pytest.approx(weight, rel=1e-3)


def _random_run(threads, seed=9):
    r, L = 5e-4, 6e-3
    rng = np.random.default_rng(seed)
    radii = rng.uniform(0.8, 1.2, 80) * r
    x = random_spheres(radii, (0, 0, 2 * r), (L, L, 7e-3), period=(L, L, 0), seed=seed)
    s = System(period=(L, L, 0), gravity=(0, 0, -G), damping=0.08, threads=threads)
    g = s.add_material(Material())
    s.add_spheres(x, radii, g, v=rng.normal(0, 0.2, (80, 3)) - [0, 0, 1.5])
    s.add_wall("ground", saw_tooth(1.0, 5e-4, 0, L, L), g)
    s.seen = 0
    s.run(2000, callback=lambda s: setattr(s, "seen", s.seen + _active(s) + s.WS.ncontact[0]), every=50)
    return s


@pytest.mark.parametrize("threads", [1, 2])
def test_same_seed_and_threads_identical(threads):
    a, b = _random_run(threads), _random_run(threads)
    assert a.seen > 20  # sphere and wall contacts along the way
    for name in ("x", "v", "w", "q"):
        assert np.array_equal(getattr(a.B, name), getattr(b.B, name))


def test_body_loads_after_a_run_are_its_last_step_s(monkeypatch, tmp_path):
    """B.F/B.T are stored in the last step of each compiled loop only (the one step whose
    loads anyone reads): after run(n) they equal those of a copy advanced one step per call
    (which stores them every step), to the bit, through neighbour-list rebuilds (a falling,
    bouncing packing) and on two threads."""
    from dem import engine

    monkeypatch.setattr(engine, "RUN_CHUNK", 37)   # several compiled loops per run
    a = _random_run(2)
    a.save(tmp_path / "a.npz")
    b = System.load(tmp_path / "a.npz", threads=2)
    n0 = a.n_rebuilds
    a.run(300)
    for _ in range(300):
        b.run(1)
    assert a.n_rebuilds > n0            # the lists were rebuilt inside the run
    assert np.any(a.B.F != 0.0)
    for name in ("F", "T", "x", "v", "w"):
        assert np.array_equal(getattr(a.B, name), getattr(b.B, name)), name


def _chunk_ranges_by_definition(s):
    """Per member, the lowest and highest chunk that adds to its force buffers: the pair
    chunk of its own (non-empty) row and of every row listing it, the wall chunk of its row."""
    n = len(s.M.rad)
    lo, hi = np.full(n, 10 ** 9), np.full(n, -1)

    def mark(k, c):
        lo[k], hi[k] = min(lo[k], c), max(hi[k], c)
    P, WR = s.P, s.WR
    for c in range(len(P.chunk_rows) - 1):
        for i in range(P.chunk_rows[c], P.chunk_rows[c + 1]):
            listed = P.pj[P.row_start[i]:P.row_start[i + 1]]
            if len(listed):
                mark(i, c)
            for j in listed:
                mark(j, c)
    for c in range(len(WR.chunk_r) - 1):
        for r in range(WR.chunk_r[c], WR.chunk_r[c + 1]):
            mark(WR.rows[r], c)
    lo[hi < 0] = 0
    return lo, hi


def test_loads_are_summed_over_the_chunks_that_can_hold_them_with_the_same_bits(monkeypatch):
    """The integration sums a member's load over the force buffers of its chunk range only
    (kernels.integrate.load_chunks, set at each list build); the other buffers hold +0.0, so
    the run is bit-identical to one that sums every chunk (the code before 2026-12-24)."""
    import dem.engine as eng

    a = _random_run(2)
    lo, hi = _chunk_ranges_by_definition(a)
    assert np.array_equal(a.BUF.c_lo, lo) and np.array_equal(a.BUF.c_hi, hi)
    # the test can fail: some members need both chunks, most one, and some sit on the wall
    assert np.any(hi > lo) and np.any(hi == lo) and len(a.WR.rows) > 0

    def every_chunk(s):
        s.BUF.c_lo[:] = 0
        s.BUF.c_hi[:] = s.threads - 1
        s._load_chunks_for = (s.P, s.WR, s.BUF)
    monkeypatch.setattr(eng, "load_chunks", every_chunk)
    b = _random_run(2)
    assert np.all(b.BUF.c_lo == 0) and np.all(b.BUF.c_hi == 1)
    assert a.seen == b.seen
    for name in ("x", "v", "w", "theta", "F", "T"):
        assert np.array_equal(getattr(a.B, name), getattr(b.B, name)), name


def test_cundall_damping_amplitude_ratio():
    r, alpha = 1e-3, 0.1
    s = System(gravity=(0, 0, -G), damping=alpha, dt_safety=0.05, threads=1)
    g = s.add_material(Material())
    kn = 4 / 3 * E_C * r
    m = sphere_mass(r)
    z_eq = r - m * G / kn
    A0 = 0.3 * m * G / kn  # stays in contact
    s.add_spheres([[0, 0, z_eq + A0]], r, g)
    s.add_wall("ground", Plane((0, 0, 0), (0, 0, 1)), g)
    zs = []
    for _ in range(30000):
        s.run(1)
        zs.append(s.B.x[0, 2] - z_eq)
        if len(zs) > 3 and len([1 for k in range(1, len(zs) - 1)
                                if (zs[k] - zs[k - 1]) * (zs[k + 1] - zs[k]) < 0]) >= 6:
            break
    zs = np.array(zs)
    ext = [abs(zs[k]) for k in range(1, len(zs) - 1) if (zs[k] - zs[k - 1]) * (zs[k + 1] - zs[k]) < 0]
    ratios = np.array(ext[1:]) / np.array(ext[:-1])
    expected = math.sqrt((1 - alpha) / (1 + alpha))
    assert len(ratios) >= 4
    assert np.allclose(ratios, expected, rtol=5e-3)
    assert np.all(s.B.x[0, 2] < r)  # in contact throughout (never lifted off)


def test_free_spin_is_kept_exactly_with_damping_on():
    s = System(gravity=(0, 0, 0), damping=0.08, threads=1)
    g = s.add_material(Material())
    s.add_spheres([[0, 0, 0]], 1e-3, g, w=[[10.0, -3.0, 2.0]])
    s.run(1000)
    assert np.array_equal(s.B.w[0], [10.0, -3.0, 2.0])
    assert np.array_equal(s.B.v[0], [0.0, 0.0, 0.0])
    assert s.B.theta[0, 0] == pytest.approx(10.0 * s.time, rel=1e-12)


@pytest.mark.parametrize("mixed", [False, True])
def test_sphere_orientation_is_the_closed_form_rotation_and_changes_nothing_else(mixed):
    """With ``sphere_orientation`` a freely spinning sphere's q is the rotation by |w| t about
    w (q = (cos(|w|t/2), sin(|w|t/2) w/|w|); the Taylor form of the step is exact to
    round-off, 1000 steps accumulate < 1e-12); without it q keeps its initial value and every
    other array is bit-identical.  ``mixed``: a clump in the system too (the body path)."""
    from dem.clumps import paper_template

    w0 = np.array([10.0, -3.0, 2.0])
    runs = {}
    for on in (True, False):
        s = System(gravity=(0, 0, -9.81), damping=0.08, threads=1, sphere_orientation=on)
        g = s.add_material(Material(rolling=True))
        # sphere 0 spins freely; 1 and 2 press on each other and on the floor (rolling on)
        s.add_spheres([[0, 0, 10e-3], [0, 0, -0.05e-3], [1.95e-3, 0.2e-3, -0.05e-3]], 1e-3, g,
                      w=[w0, [0.0, 40.0, 0.0], [0.0, 0.0, 0.0]])
        if mixed:
            s.add_clumps(paper_template(), 1e-3, [[0.0, 0.0, 5e-3]], quat=[[1.0, 0, 0, 0]],
                         material=g, w=[[0.0, 5.0, 1.0]])
        s.add_wall("floor", Plane((0, 0, -1.0e-3), (0, 0, 1)), g)
        s.run(1000)
        runs[on] = s
    a, b = runs[True], runs[False]
    assert np.all(a.B.theta[2] != 0) and np.all(a.B.v[2] != 0)   # contacts did act on 2
    # the free sphere (index 0) touches nothing for these 1000 steps: exact spin
    t, wn = a.time, float(np.linalg.norm(w0))
    expect = np.r_[math.cos(0.5 * wn * t), math.sin(0.5 * wn * t) * w0 / wn]
    assert np.allclose(a.B.q[0], expect, rtol=0, atol=1e-12)
    assert np.array_equal(b.B.q[0], [1.0, 0.0, 0.0, 0.0])
    for name in ("x", "v", "w", "theta", "u", "F", "T"):
        assert np.array_equal(getattr(a.B, name), getattr(b.B, name)), name
    assert np.array_equal(b.B.q[1], [1.0, 0.0, 0.0, 0.0]) and a.B.q[1, 0] < 1.0
    if mixed:  # the clump's orientation is integrated either way, identically
        assert np.array_equal(a.B.q[3], b.B.q[3])
        assert np.max(np.abs(a.B.q[3] - [1.0, 0, 0, 0])) > 1e-6
    assert a.config()["sphere_orientation"] is True and b.config()["sphere_orientation"] is False


def test_sphere_orientation_survives_save_and_load(tmp_path):
    s = System(gravity=(0, 0, 0), threads=1, sphere_orientation=True)
    g = s.add_material(Material())
    s.add_spheres([[0, 0, 0]], 1e-3, g, w=[[10.0, 0.0, 0.0]])
    s.run(10)
    s.save(tmp_path / "state.npz")
    t = System.load(tmp_path / "state.npz")
    assert t.sphere_orientation is True
    s.run(10)
    t.run(10)
    assert np.array_equal(s.B.q, t.B.q) and not np.array_equal(s.B.q[0], [1, 0, 0, 0])
    with pytest.raises(ValueError, match="sphere_orientation = 'yes' must be True or False"):
        System(sphere_orientation="yes")


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("kw,match", [
    (dict(E_c=0.0), "E_c"), (dict(nu_c=0.0), "nu_c"), (dict(nu_c=1.5), "nu_c"),
    (dict(friction_deg=-1.0), "friction"),
])
def test_bad_material_is_rejected(kw, match):
    with pytest.raises(ValueError, match=match):
        Material(**kw)


def test_bad_system_input_is_rejected():
    from dem.packing import sample_diameters

    with pytest.raises(ValueError, match="d_min"):
        sample_diameters(10, 0.75e-3, 0.25e-3, np.random.default_rng(0))
    s = System(period=(0, 1e-2, 0), dt=1.0)
    g = s.add_material(Material())
    with pytest.raises(ValueError, match="outside the periodic cell"):
        s.add_spheres([[0, 2e-2, 0]], 1e-3, g)
    s.add_spheres([[0, 5e-3, 0]], 1e-3, g)
    with pytest.raises(ValueError, match="exceeds the critical"):
        s.run(1)
    s2 = System(domain=((0, 0, 0), (1, 1, 1)))
    g = s2.add_material(Material())
    with pytest.raises(ValueError, match="outside the domain"):
        s2.add_spheres([[0.5, 0.5, 2.0]], 1e-3, g)


def test_runaway_stops_with_step_and_saves_last_good_state(tmp_path):
    s = System(gravity=(0, 0, 0), damping=0.0, threads=1)
    g = s.add_material(Material())
    s.add_spheres([[0, 0, 0], [1.2e-3, 0, 0]], 1e-3, g)  # 80 % overlap: explodes
    s.fail_path = str(tmp_path / "failed.npz")
    with pytest.raises(SimulationError, match=r"step \d+") as err:
        s.run(1000)
    assert err.value.step >= 1
    back = System.load(err.value.path)
    assert back.step < err.value.step
    assert np.all(np.isfinite(back.B.x))


def test_finalize_is_explicit_and_idempotent_and_a_new_material_keeps_the_state():
    s = System(gravity=(0, 0, -G), damping=0.0, threads=1)
    g = s.add_material(Material())
    s.add_spheres([[0, 0, 0]], 1e-3, g, v=[[0.01, 0, 0]])
    with pytest.raises(AttributeError):
        s.B  # noqa: B018  (no lazy arrays: finalize() builds them)
    s.finalize()
    B = s.B
    s.finalize()
    assert s.B is B  # nothing rebuilt
    s.run(100)
    x = s.B.x.copy()
    g2 = s.add_material(Material(friction_deg=10.0))
    assert np.array_equal(s.B.x, x) and s.C.tanphi.shape == (2, 2)
    s.add_spheres([[5e-3, 0, 0]], 1e-3, g2)
    s.run(1)
    assert s.n_bodies == 2 and s.B.x[0, 0] > x[0, 0]  # the first sphere kept its motion


def test_save_load_continues_identically(tmp_path):
    a = _random_run(1)
    path = tmp_path / "state.npz"
    a.save(path)
    b = System.load(path)
    a.run(500)
    b.run(500)
    for name in ("x", "v", "w", "q", "theta"):
        assert np.array_equal(getattr(a.B, name), getattr(b.B, name))


def test_threading_layer_prefers_openmp_over_tbb():
    """TBB (picked by numba whenever libtbb is installed) made 2-thread runs of small systems
    ~80x slower on the 2-core machine; dem.kernels puts OpenMP first."""
    import os

    import numba

    if "NUMBA_THREADING_LAYER" in os.environ or "NUMBA_THREADING_LAYER_PRIORITY" in os.environ:
        pytest.skip("threading layer chosen by the user")
    s = _random_run(2)
    assert s.step == 2000
    layer = numba.threading_layer()
    try:
        from numba.np.ufunc import omppool  # noqa: F401
    except ImportError:
        pytest.skip(f"OpenMP layer not available here (running on {layer})")
    assert layer == "omp"


@pytest.mark.parametrize("moving", ["sphere", "wall"])
def test_mesh_contact_continuous_across_the_periodic_seam(moving):
    """A sphere resting with its weight on a flat periodic mesh while it (or the mesh)
    moves across the seam x = L between two neighbour-list builds: the wall must keep
    carrying m g.  (The candidate facets are those of the image found at the build; the
    contact used to vanish when the wrapped relative position jumped by L, and the
    sphere sank until the next build: the runaway of a sphere trapped in a groove apex of
    the moving top plate, spheres R_n = 0.5 seed 3.)"""
    L, W, r = 4e-3, 2e-3, 2.5e-4
    s = System(period=(L, W, 0), gravity=(0, 0, -G), damping=0.0, threads=1)
    g = s.add_material(Material(friction_deg=0.0))
    m = sphere_mass(r)
    k = 4.0 / 3.0 * E_C * r  # facet convention R_w = 2 r
    x0 = L - 2e-7 if moving == "sphere" else 2e-7
    s.add_spheres([[x0, 0.5 * W, r - m * G / k]], r, g,
                  v=[[0.02, 0, 0]] if moving == "sphere" else None)
    w = s.add_wall("floor", rectangle((0, 0, 0), (L, 0, 0), (0, W, 0), 4, 2), g)
    if moving == "wall":
        s.set_wall_velocity(w, (0.02, 0, 0))
    fz, rel = [], []
    for _ in range(400):
        s.run(1)
        fz.append(s.B.F[0, 2])  # contact forces only (gravity is added in the integrator)
        rel.append((s.B.x[0, 0] - s.WS.disp[w, 0]) % L)
    rel = np.array(rel)
    assert rel.min() < 1e-4 and rel.max() > L - 1e-4  # the seam was crossed
    assert s.n_rebuilds <= 1  # ... between two builds
    assert np.allclose(fz, m * G, rtol=1e-3)


def test_wrap_maps_into_the_period_with_the_values_of_the_plain_definition():
    """kernels.vec.wrap (in-range fast path): an in-range x is returned as it is (to the bit,
    -0.0 included); one period out, x -+ L; further out, x - L floor(x / L) to round-off;
    always in [0, L); NaN stays NaN; L <= 0 leaves x alone (not infinity: the step loop
    stops on a non-finite velocity first)."""
    import math

    from dem.kernels.vec import wrap

    L = 0.021423
    same = lambda a, b: a == b and math.copysign(1, a) == math.copysign(1, b)   # noqa: E731
    for x in (0.0, -0.0, 1e-300, 0.5 * L, L * (1 - 1e-16)):
        assert same(wrap(x, L), x), x
    for x in (L, 1.5 * L, 2 * L * (1 - 1e-16)):
        assert wrap(x, L) == x - L, x
    for x in (-L, -0.5 * L, -1e-3 * L):
        assert wrap(x, L) == x + L, x
    assert wrap(-1e-300, L) == 0.0        # x + L rounds to L: the round-off guard
    for x in (2.5 * L, -3.7 * L, 1e3 * L + 0.25 * L, -1e3 * L - 0.25 * L):
        got = wrap(x, L)
        assert 0.0 <= got < L
        # the floor form to the round-off of the subtractions (|x| / L periods of ulp)
        assert abs(got - (x - L * math.floor(x / L))) <= 8 * abs(x) * 2.0 ** -52, x
    assert math.isnan(wrap(math.nan, L))
    for period in (0.0, -1.0):
        for x in (-3.7 * L, 0.5 * L, 1e3 * L):
            assert same(wrap(x, period), x)


def test_branch_free_min_image_equals_the_branching_one_below_one_and_a_half_periods():
    """kernels.vec.min_image_near (the pair kernel's): the value of min_image, to the bit,
    for every separation |d| < 1.5 L away from the half-period ties |d| = L/2 (where either
    image is at the same distance, far from any contact) and from -0.0 (+0.0 then), and d
    itself when not periodic."""
    import math

    from dem.kernels.vec import inv_period, min_image, min_image_near

    L = 0.021423
    iL = inv_period(L)
    rng = np.random.default_rng(3)
    ds = np.concatenate([rng.uniform(-1.5 * L, 1.5 * L, 20_000),
                         [0.0, 1e-300, -1e-300, L, -L, 0.9999 * L, -1.4999 * L, 1.4999 * L,
                          0.49 * L, -0.49 * L, 0.51 * L, -0.51 * L]])
    for d in ds:
        if abs(abs(d) - 0.5 * L) < 1e-12 * L:
            continue
        a, b = min_image_near(d, L, iL), min_image(d, L)
        assert a == b and math.copysign(1, a) == math.copysign(1, b), d
    assert inv_period(0.0) == 0.0
    for period, inv in ((L, iL), (0.0, 0.0)):
        got = min_image_near(-0.0, period, inv)
        assert got == 0.0 and math.copysign(1, got) == 1.0      # the documented exception
    for d in (-3.7 * L, -1e-300, 0.5 * L, 1e3 * L):
        got = min_image_near(d, 0.0, 0.0)
        assert got == d and math.copysign(1, got) == math.copysign(1, d)


def test_unsigned_index_reads_the_same_element_as_the_signed_one():
    """kernels.vec.nonneg (the indices the kernels load from lists): the same integer value,
    unsigned, so that an access a[nonneg(k)] reads a[k] for every valid k, including k past
    2**31 in value and the last element.  (The kernels only index with it: Numba types
    uint64 +- int64 as float64.)"""
    from numba import njit, types

    from dem.kernels.vec import nonneg

    @njit
    def take(a, idx):
        out = np.empty(idx.shape[0])
        for q in range(idx.shape[0]):
            out[q] = a[nonneg(idx[q])]
        return out

    @njit
    def typ(k):
        return nonneg(k)

    a = np.arange(1000.0) * 1.5
    idx = np.array([0, 1, 499, 998, 999], dtype=np.int64)
    assert np.array_equal(take(a, idx), a[idx])
    assert typ(2**40 + 3) == 2**40 + 3
    assert typ.nopython_signatures[0].return_type == types.uint64


def test_damping_factor_is_one_minus_alpha_sign_to_the_bit():
    """integrate._damp_factor picks 1 - alpha sgn(x) from its three values: the same doubles
    as the product with sgn(0) = sgn(NaN) = 0 (eq 5; a body at rest is not damped)."""
    import math

    from dem.kernels.integrate import _damp_factor

    def sgn(x):
        return 1.0 if x > 0 else (-1.0 if x < 0 else 0.0)

    for alpha in (0.08, 0.3, 0.0, 1e-12):
        for x in (1.0, -1.0, 0.0, -0.0, 1e-308, -1e-308, 3.7e5, math.nan, math.inf):
            want = 1.0 - alpha * sgn(x)
            assert _damp_factor(x, alpha) == want, (x, alpha)
