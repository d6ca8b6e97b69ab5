"""Clumps in the engine and spheres with contact moments (issue 3).  Damping off unless stated."""
import math

import numpy as np
import pytest

from dem.clumps import ClumpTemplate, paper_template
from dem.materials import Material
from dem.quat import rotmat as _rotmat
from dem.system import System
from dem.walls import Plane, rectangle

# the DEM kernels compiled once for the whole run (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("dem_kernels_compiled")

G = 9.81
E_C = 300e6
RHO = 2600.0


def test_one_member_clump_behaves_exactly_like_a_sphere():
    def run(as_clump):
        s = System(gravity=(0, 0, -G), damping=0.08, threads=1)
        g = s.add_material(Material(friction_deg=26.0))
        x = np.array([[0.0, 0.0, 1.02e-3], [1.5e-3, 0.2e-3, 1.01e-3]])
        v = [[0.05, 0.0, 0.0], [-0.05, 0.01, 0.0]]
        w = [[0.0, 30.0, 0.0], [5.0, 0.0, -10.0]]
        if as_clump:
            s.add_clumps(ClumpTemplate.sphere(), 2e-3, x, quat=[[1, 0, 0, 0]] * 2, material=g, v=v, w=w)
        else:
            s.add_spheres(x, 1e-3, g, v=v, w=w)
        s.add_wall("ground", Plane((0, 0, 0), (0, 0, 1)), g)
        s.run(3000)
        return s

    a, b = run(False), run(True)
    assert np.all(b.B.flag & 1 == 0)  # integrated by the spherical branch
    for name in ("x", "v", "w", "theta"):
        assert np.allclose(getattr(a.B, name), getattr(b.B, name), rtol=1e-12, atol=1e-15)
    assert np.abs(a.B.x[0, 0]) > 1e-5  # it moved


def _free_clump(omega_body, dt_factor=0.5):
    tpl = paper_template()
    s = System(gravity=(0, 0, 0), damping=0.0, dt_safety=dt_factor, threads=1)
    g = s.add_material(Material())
    s.add_clumps(tpl, 10e-3, [[0, 0, 0]], quat=[[1, 0, 0, 0]], material=g)
    s.finalize()
    s.set_velocities([0], angular_velocity=np.asarray(omega_body, float))  # body frame = global at q0
    return s


def _energy_and_L(s):
    q = s.B.q[0]

    R = _rotmat(q[None])[0]
    wb = R.T @ s.B.w[0]
    ke = 0.5 * np.sum(s.B.I[0] * wb ** 2)
    return ke, s.B.L[0].copy()


def test_torque_free_clump_near_intermediate_axis_conserves_energy_and_momentum():
    s = _free_clump([20.0, 300.0, 20.0])  # principal moments ascending: y is the intermediate axis
    I = s.B.I[0]
    assert I[0] < I[1] < I[2]
    ke0, L0 = _energy_and_L(s)
    flips = 0
    last = np.sign(s.B.w[0] @ _body_axis(s, 1))
    kes, Ls = [], []
    for _ in range(100):
        s.run(1000)
        ke, L = _energy_and_L(s)
        kes.append(ke)
        Ls.append(L)
        sg = np.sign(s.B.w[0] @ _body_axis(s, 1))
        flips += sg != last
        last = sg
    assert s.step == 100_000
    assert flips >= 2  # the intermediate-axis (Dzhanibekov) flips are resolved
    assert np.max(np.abs(np.array(kes) / ke0 - 1)) < 1e-4
    assert np.max(np.linalg.norm(np.array(Ls) - L0, axis=1)) / np.linalg.norm(L0) < 1e-4


def _body_axis(s, k):

    return _rotmat(s.B.q[:1])[0][:, k]


def _dumbbell_on_incline(theta_deg, mu):
    th = math.radians(theta_deg)
    down = np.array([math.cos(th), 0, -math.sin(th)])
    nrm = np.array([math.sin(th), 0, math.cos(th)])
    r = 1e-3
    # two touching spheres along the x axis of the body frame; the body x axis is put down-slope
    tpl = ClumpTemplate(np.array([[-r, 0, 0], [r, 0, 0]]), np.array([r, r]), "dumbbell")
    d_eq = (2 * (2 * r) ** 3) ** (1 / 3)
    s = System(gravity=(0, 0, -G), damping=0.0, dt_safety=0.2, threads=1)
    g = s.add_material(Material(friction_deg=math.degrees(math.atan(mu))))
    kn = 4.0 / 3.0 * E_C * r
    m_half = RHO * 4 / 3 * math.pi * r ** 3
    h = r - m_half * G * math.cos(th) / kn
    # rotation taking body x to the down-slope direction: about +y by theta
    q = [math.cos(th / 2), 0.0, math.sin(th / 2), 0.0]
    s.add_clumps(tpl, d_eq, [h * nrm], quat=[q], material=g)
    s.add_wall("slope", rectangle(-0.05 * down - [0, 0.01, 0], 0.2 * down, (0, 0.02, 0), 4, 2), g)
    return s, down


def test_two_sphere_clump_on_incline_sticks_or_slides():
    s, down = _dumbbell_on_incline(10.0, 0.3)  # tan 10 deg = 0.18 < 0.3: stays put
    s.finalize()
    x0 = s.B.x[0].copy()
    s.run(4000)
    assert abs((s.B.x[0] - x0) @ down) < 1e-8  # elastic creep of the tangential springs only
    assert abs(s.B.v[0] @ down) < 1e-5
    s, down = _dumbbell_on_incline(30.0, 0.3)  # tan 30 deg = 0.58 > 0.3: slides
    th = math.radians(30.0)
    s.run(300)
    t, v = [], []
    for _ in range(30):
        s.run(100)
        t.append(s.time)
        v.append(s.B.v[0] @ down)
    a = np.polyfit(t, v, 1)[0]
    assert a == pytest.approx(G * (math.sin(th) - 0.3 * math.cos(th)), rel=0.01)


def test_clump_dropped_on_plane_rests_with_plane_carrying_its_weight():
    s = System(gravity=(0, 0, -G), damping=0.3, threads=1)
    g = s.add_material(Material(E_c=30e6))
    s.add_clumps(paper_template(), 1e-3, [[0, 0, 1.2e-3]], material=g, seed=4)
    w = s.add_wall("ground", Plane((0, 0, 0), (0, 0, 1)), g)
    s.finalize()
    weight = s.B.m[0] * G
    s.run(400_000, callback=lambda s: np.abs(s.B.v).max() < 1e-8 and np.abs(s.B.w).max() < 1e-5,
          every=2000)
    assert np.abs(s.B.v).max() < 1e-8
    assert s.WS.ncontact[w] >= 3  # resting on three or more members
    assert -s.wall_force(w)[2] == pytest.approx(weight, rel=1e-3)
    # union mass, not the member sum (YADE's default overcounts by ~15 %)
    assert s.B.m[0] == pytest.approx(RHO * math.pi / 6 * 1e-9, rel=1e-3)


def test_clump_members_never_interact_and_void_volume_is_the_union():
    from dem.kernels.neighbours import build_pairs

    s = System(gravity=(0, 0, 0), damping=0.0, threads=1)
    g = s.add_material(Material())
    s.add_clumps(paper_template(), 1e-3, [[0, 0, 0], [5e-3, 0, 0]], material=g)
    s.run(10)
    rs, pj = build_pairs(s.M.x, s.M.rad, s.M.body, s.S.period, 1e-3, 2e-3)
    assert len(pj) == 0  # overlapping members of one clump are not listed
    assert np.allclose(s.B.v, 0) and np.allclose(s.B.w, 0)  # no self-forces


# --------------------------------------------------------------------------- rolling resistance
def _rolling_pair(beta, eta, omega):
    """Sphere 2 pressed on (kinematic) sphere 1 and turned about an axis normal to n."""
    r = 1e-3
    s = System(gravity=(0, 0, 0), damping=0.0, threads=1)
    g = s.add_material(Material(friction_deg=89.0, rolling=True, beta=beta, eta=eta))
    U = 2e-6
    s.add_spheres([[0, 0, 0], [0, 0, 2 * r - U]], r, g)
    s.set_kinematic([0, 1], velocity=np.zeros(3), angular_velocity=[[0, 0, 0], [0, omega, 0]])
    return s, r, U


def test_rolling_moment_grows_with_kr_and_plateaus_at_eta_r_fn():
    beta, eta, omega = 0.7, 0.4, 2.0
    s, r, U = _rolling_pair(beta, eta, omega)
    kn = E_C * r
    ks = 0.3 * kn
    kr = beta * ks * r * r
    mmax = eta * r * kn * U
    ms, ths = [], []
    for _ in range(200):
        s.run(20)
        ms.append(np.linalg.norm(s.P.mr[0]))
        ths.append(s.B.theta[1, 1])
    ms, ths = np.array(ms), np.array(ths)
    elastic = ms < 0.9 * mmax
    assert elastic.sum() > 5 and (~elastic).sum() > 5
    # the moment lags the spin by one step (it uses the rotation of the previous half step)
    slope = np.polyfit(ths[elastic], ms[elastic], 1)[0]
    assert slope == pytest.approx(kr, rel=1e-3)
    assert np.allclose(ms[ms > 0.999 * mmax], mmax, rtol=1e-12)
    assert ms.max() <= mmax * (1 + 1e-12)


def _rolling_on_plane(eta, v0=0.05):
    r = 1e-3
    s = System(gravity=(0, 0, -G), damping=0.0, dt_safety=0.2, threads=1)
    g = s.add_material(Material(friction_deg=30.0, rolling=True, beta=0.7, eta=eta))
    kn = 4.0 / 3.0 * E_C * r
    m = RHO * 4 / 3 * math.pi * r ** 3
    s.add_spheres([[0, 0, r - m * G / kn]], r, g, v=[[v0, 0, 0]], w=[[0, v0 / r, 0]])
    s.add_wall("ground", Plane((0, 0, 0), (0, 0, 1)), g)
    return s


def test_rolling_sphere_decelerates_at_analytic_rate_and_stops():
    eta, v0 = 0.05, 0.05
    s = _rolling_on_plane(eta, v0)
    a_exp = 5.0 / 7.0 * eta * G  # M = eta r F_n (facet radii: min(2r, r) = r), I = 2/5 m r^2
    t_stop = v0 / a_exp
    t, v = [], []
    while s.time < 0.8 * t_stop:
        s.run(200)
        t.append(s.time)
        v.append(s.B.v[0, 0])
    a = -np.polyfit(t[5:], v[5:], 1)[0]
    assert a == pytest.approx(a_exp, rel=0.01)
    s.run(int(0.5 * t_stop / s.dt))
    x_stop = s.B.x[0, 0]
    s.run(int(0.2 * t_stop / s.dt))
    assert abs(s.B.v[0, 0]) < 1e-3 * v0
    assert abs(s.B.x[0, 0] - x_stop) < 1e-3 * v0 * t_stop  # it has stopped (elastic rocking only)
    assert s.B.x[0, 0] == pytest.approx(v0 * v0 / (2 * a_exp), rel=0.02)


def test_rolling_with_zero_eta_rolls_on():
    v0 = 0.05
    s = _rolling_on_plane(0.0, v0)
    s.run(20000)
    assert s.B.v[0, 0] == pytest.approx(v0, rel=1e-6)


@pytest.mark.parametrize("threads", [1, 2])
def test_clumps_rotated_in_batches_move_each_as_if_alone_to_the_bit(threads):
    """The integration rotates a chunk's aspherical bodies in batches of BODY_BATCH (a block of
    fields, then each slot's body gets its L, q, w and members back): 150 separated
    torque-free clumps of different orientations and spins, three batches per chunk on one
    thread and a split on two, with spheres in between (integrated one by one), each move
    exactly as the same clump alone in its system (a batch of one): the same bits of q, L,
    w, the position and its members' positions after 200 steps.  A slot given the wrong
    body, or a batch not flushed, moves some clump differently."""
    from dem.kernels.integrate import BODY_BATCH

    tpl = paper_template()
    rng = np.random.default_rng(7)
    n = 150
    assert n > 2 * BODY_BATCH
    x = np.array([[0.03 * (k % 6), 0.03 * ((k // 6) % 5), 0.03 * (k // 30)] for k in range(n)])
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    w = rng.normal(scale=200.0, size=(n, 3))
    sph = np.arange(n) % 10 == 3            # these are spheres
    dt = 1e-6

    def system(ks, threads):
        s = System(gravity=(0, 0, 0), damping=0.0, dt=dt, threads=threads)
        g = s.add_material(Material())
        for k in ks:
            if sph[k]:
                s.add_spheres(x[k:k + 1], 1e-3, g, w=w[k:k + 1])
            else:
                s.add_clumps(tpl, 2e-3, x[k:k + 1], quat=q[k:k + 1], material=g, w=w[k:k + 1])
        s.run(200)
        return s

    every = system(range(n), threads)
    assert np.count_nonzero(every.B.flag & 1) == n - np.count_nonzero(sph)
    for k in (0, 1, 62, 64, 65, 66, 70, 127, 128, 140, 149):
        assert not sph[k]
        alone = system([k], 1)
        for name in ("q", "L", "w", "x"):
            assert getattr(every.B, name)[k].tobytes() == getattr(alone.B, name)[0].tobytes(), (k, name)
        a, b = every.B.first[k], every.B.first[k + 1]
        assert every.M.x[a:b].tobytes() == alone.M.x.tobytes(), k
    # the clumps turned: the test is not of bodies at rest
    turned = np.abs(every.B.q - q)[~sph].max(axis=1)
    assert turned.min() > 1e-4
