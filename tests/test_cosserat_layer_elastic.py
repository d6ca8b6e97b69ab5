"""Elastic Cosserat layer against the closed forms of note §6a, §6a', §6b (and MOOSE's glide test)."""
import math

import numpy as np
import pytest
from skfem import FacetBasis, Functional

from cosserat.interface import resolve_wall
from cosserat.layer import LayerConfig, ShearLayer, TopBC, WallBC
from cosserat.material import Material
from cosserat_closed_form import ElasticLayer, dirichlet_layer, static_layer, symmetric_tau

# note §6a reference table (G=1, nu=0.25, Gc=0.5, l=1, Mc=2, H=10, U=1)
TABLE = {(0.0, 0.0): (0.1088853994, 0.2334604, 0.0472552, 0.0526068, 0.0888540, 0.0362951, 0.1064376),
         (0.05, -0.02): (0.1062197795, 0.2632410, 0.0525486, 0.0518248, 0.0050105, 0.1020733, 0.1045063)}


def _mat(G=1.0, Gc=0.5, l=1.0):
    return Material(G=G, nu=0.25, Gc=Gc, l=l, d50=l, model="elastic")


def _layer(mat, wall, top, H, ny=None, y_nodes=None):
    cfg = LayerConfig(H=H, ny=ny, y_nodes=y_nodes, sigma_n=0.0, U_max=1.0, dU0=1.0, dU_max=1.0,
                      save_every=None, h_max_over_l=None)
    return ShearLayer(mat, wall, top, cfg).run()


def _dirichlet(om0, omH, ny, H=10.0, mat=None):
    mat = mat or _mat()
    return _layer(mat, WallBC(0.0, "fixed", om0), TopBC(1.0, "fixed", omH, "fixed"), H, ny)


def _nodal_errors(lay, cf, U=1.0):
    yl = lay.basis.doflocs[1]
    d = lay.basis.get_dofs(elements=True)
    ux, om = d.all("u^1^1"), d.all("u^2")
    fu, fo = cf.fields(yl[ux]), cf.fields(yl[om])
    eu = np.abs(lay.x_c[ux] - fu["u_x"]).max() / U
    eo = np.abs(lay.x_c[om] - fo["omega"]).max() / np.abs(fo["omega"]).max()
    return eu, eo


def test_closed_form_reference_numbers():
    for (o0, oH), ref in TABLE.items():
        cf = dirichlet_layer(1, 0.5, 10, 1, 1, o0, oH)
        f = cf.fields(np.array([0.0, 2.5, 5.0]))
        got = (cf.tau, f["u_x"][1], f["omega"][1], f["omega"][2], f["m_y"][0], f["sigma_yx"][0],
               f["sigma_yx"][2])
        assert np.allclose(got, ref, rtol=0, atol=6e-8)
    assert symmetric_tau(1, 0.5, 10, 1, 1, 0.0) == pytest.approx(dirichlet_layer(1, 0.5, 10, 1, 1, 0, 0).tau, rel=1e-12)
    cs = static_layer(1, 0.5, 20, 1, 1, 0.5, 2, 1)
    assert cs.tau == pytest.approx(0.0251993881, abs=1e-10)
    f = cs.fields(np.array([0.0, 10.0]))
    assert f["omega"][0] == pytest.approx(0.0203153973, abs=1e-10)
    assert f["m_y"][0] == pytest.approx(-0.0125996940, abs=1e-10)
    assert f["u_x"][1] == pytest.approx(0.7582890093, abs=1e-10)


@pytest.mark.parametrize("om0,omH", [(0.0, 0.0), (0.05, -0.02)])
def test_elastic_layer_6a(om0, omH):
    cf = dirichlet_layer(1, 0.5, 10, 1, 1, om0, omH)
    errs = {}
    for ny in (20, 40):
        lay = _dirichlet(om0, omH, ny)
        errs[ny] = _nodal_errors(lay, cf)
    lay40 = lay
    eu, eo = errs[40]
    assert eu <= 3e-4 and eo <= 3e-3
    # O(h^2): error ratio between ny = 20 and 40 >= 3.5
    assert errs[20][0] / eu >= 3.5 and errs[20][1] / eo >= 3.5
    ws = lay40.wall_state()
    assert abs(ws["tau"] - cf.tau) <= 5e-4 * cf.tau
    my0 = cf.fields(np.array([0.0]))["m_y"][0]
    assert abs(ws["mu_w"] - (-my0)) <= 2e-2 * abs(my0)       # wall couple mu = -m_y(0)
    # point-wise sigma_xy uniformity
    s = lay40.sig_c
    assert np.abs(s[:, 3] - cf.tau).max() <= 5e-4 * cf.tau
    # facet cross-check of the wall shear traction (agrees with the reactions)
    fb = FacetBasis(lay40.mesh, lay40.elem, facets="bottom", intorder=4)
    m = lay40.material

    @Functional
    def tx(w):
        u, o = w["x"]
        sxy = (m.G + m.Gc) * (u.grad[0, 1] - o) + (m.G - m.Gc) * (u.grad[1, 0] + o)
        return sxy * w.n[1]

    t_facet = tx.assemble(fb, x=fb.interpolate(lay40.x_c)) / lay40.W
    assert t_facet == pytest.approx(-ws["tau"], rel=1e-6)


def test_moose_glide():
    """MOOSE 'Cosserat glide' (Forest): G=2, Gc=3, Mc=1.2, H=1; tau = 0, omega = -sinh 2y."""
    G, Gc, Mc = 2.0, 3.0, 1.2
    l = math.sqrt(Mc / (2 * G))
    cf = ElasticLayer(G, Gc, 1.0, Mc=Mc).solve([("u", 0.0, 0.0), ("omega", 0.0, 0.0),
                                                 ("u", 1.0, -1.65731741465), ("omega", 1.0, -3.626860407847)])
    assert abs(cf.tau) <= 1e-11
    y = np.linspace(0, 1, 11)
    f = cf.fields(y)
    assert np.allclose(f["omega"], -np.sinh(2 * y), atol=1e-10)
    assert np.allclose(f["u_x"], 0.6 * (1 - np.cosh(2 * y)), atol=1e-10)
    assert np.allclose(f["m_y"], -2.4 * np.cosh(2 * y), atol=1e-9)
    assert np.allclose(f["sigma_yx"], -4.8 * np.sinh(2 * y), atol=1e-9)
    mat = Material(G=G, nu=0.25, Gc=Gc, l=l, d50=l, model="elastic")
    lay = _layer(mat, WallBC(0.0, "fixed", 0.0), TopBC(-1.65731741465, "fixed", -3.626860407847, "fixed"),
                 1.0, ny=20)
    eu, eo = _nodal_errors(lay, cf, U=1.65731741465)
    assert eu <= 3e-4 and eo <= 3e-3            # the tolerances of note §6a
    # reaction tau -> 0 at O(h^2), relative to the stress scale max|sigma_yx| = 4.8 sinh 2
    assert abs(lay.wall_state()["tau"]) <= 5e-4 * 4.8 * math.sinh(2.0)


def test_static_wall_6a():
    """Static wall: u(0) = B U, m_y(0) = -(d50/C) tau (Petrov–Galerkin), R_n = 0.5, H = 20."""
    cs = static_layer(1, 0.5, 20, 1, 1, 0.5, 2, 1)
    wc = resolve_wall("static", 0.5, d50=1.0)
    assert wc.c_prime == -0.5
    lay = _layer(_mat(), wc.bc(), TopBC(1.0, "fixed", 0.0, "fixed"), 20.0, ny=80)
    ws = lay.wall_state()
    assert abs(ws["tau"] - cs.tau) <= 2e-4 * cs.tau
    om_w = cs.fields(np.array([0.0]))["omega"][0]
    assert abs(ws["omega_w"] - om_w) <= 2e-3 * om_w
    assert abs(ws["mu_w"] / ws["t"] - wc.c_prime) <= 1e-10
    assert ws["u_w"] == 0.5
    # all wall rotations equal (tied), the wall drives the rotation above the macro-rotation
    assert np.ptp(lay.x_c[lay.wall_om]) == 0.0 and ws["omega_w"] > ws["tau"] / 2


def test_classical_limit_Gc_to_zero():
    G, H, U, o0, oH = 1.0, 10.0, 1.0, 0.05, -0.02
    lay = _dirichlet(o0, oH, 20, mat=_mat(Gc=1e-8 * G))
    ws = lay.wall_state()
    assert ws["tau"] == pytest.approx(G * U / H, rel=1e-6)
    yl = lay.basis.doflocs[1]
    om = lay.basis.get_dofs(elements=True).all("u^2")
    lin = o0 + (oH - o0) * yl[om] / H
    assert np.abs(lay.x_c[om] - lin).max() <= 1e-6 * abs(o0)
    s = lay.sig_c
    assert np.abs(s[:, 3] - s[:, 4]).max() <= 1e-6 * ws["tau"]


def test_classical_limit_l_to_zero():
    """l = 0.05 H/10: tau H/(G U) = H/(H - alpha T); interior omega -> u'/2, sigma_yx -> sigma_xy."""
    G, H, U, l = 1.0, 10.0, 1.0, 0.05
    cf = dirichlet_layer(G, 0.5, H, l, U, 0.0, 0.0)
    # graded mesh: h = l/4 within 10 l of the walls, then geometric growth to <= 0.25
    hw = l / 4
    y = list(np.arange(0, 10 * l + 1e-12, hw))
    h = hw
    while y[-1] < H / 2 - 1e-12:
        h = min(h * 1.2, 0.25)
        y.append(min(y[-1] + h, H / 2))
    y = np.array(y)
    y = np.unique(np.r_[y, H - y[::-1]])
    lay = _layer(_mat(l=l), WallBC(0.0, "fixed", 0.0), TopBC(1.0, "fixed", 0.0, "fixed"), H,
                 y_nodes=tuple(y))
    ws = lay.wall_state()
    assert ws["tau"] == pytest.approx(cf.tau, rel=1e-3)
    assert cf.tau * H / (G * U) == pytest.approx(1 + math.sqrt(2 / 3) * l / H, rel=1e-3)
    inner = (lay.qp_y > 20 * l) & (lay.qp_y < H - 20 * l)
    q = lay.qp_fields()
    assert np.abs(q["omega"][inner] - ws["tau"] / (2 * G)).max() <= 1e-3 * ws["tau"] / (2 * G)
    s = lay.sig_c[inner]
    assert np.abs(s[:, 4] - s[:, 3]).max() <= 1e-3 * ws["tau"]
