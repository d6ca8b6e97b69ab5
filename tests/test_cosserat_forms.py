"""Weak forms: B-operator = scikit-fem forms; patch tests on distorted meshes (note §6d)."""
import numpy as np
import pytest
from skfem import (Basis, ElementQuad1, ElementQuad2, ElementTriP1, ElementTriP2, ElementVector,
                   MeshQuad, MeshTri, condense, solve)

from cosserat.forms import BOperator, residual_form, strain7, tangent_form
from cosserat.material import Material
from cosserat.plasticity import ELASTIC, return_map


def _basis(kind, distort=0.04, n=6, seed=0):
    xs = np.linspace(0, 1, n + 1)
    m = (MeshTri if kind == "tri" else MeshQuad).init_tensor(xs, xs)
    p = m.p.copy()
    inner = ~(np.isclose(p[0], 0) | np.isclose(p[0], 1) | np.isclose(p[1], 0) | np.isclose(p[1], 1))
    rng = np.random.default_rng(seed)
    p[:, inner] += rng.uniform(-distort, distort, size=(2, inner.sum()))
    m = type(m)(p, m.t)
    e = (ElementVector(ElementTriP2()) * ElementTriP1() if kind == "tri"
         else ElementVector(ElementQuad2()) * ElementQuad1())
    return Basis(m, e, intorder=4)


def _field(basis, ux, uy, om):
    """DOF vector of a field given as functions of (x, y) (exact for the polynomial fields used)."""
    x = np.zeros(basis.N)
    d = basis.get_dofs(elements=True)
    X = basis.doflocs
    for name, f in (("u^1^1", ux), ("u^2^1", uy), ("u^2", om)):
        i = d.all(name)
        x[i] = f(X[0, i], X[1, i])
    return x


@pytest.mark.parametrize("kind", ["quad", "tri"])
def test_boperator_equals_forms(kind):
    b = _basis(kind)
    l = 0.07
    B = BOperator(b, l)
    rng = np.random.default_rng(1)
    sig = rng.normal(size=(B.npts, 7))
    Dt = rng.normal(size=(B.npts, 7, 7))
    r1, r2 = residual_form(b, sig, l), B.residual(sig)
    assert np.abs(r1 - r2).max() <= 1e-13 * np.abs(r1).max()
    K1, K2 = tangent_form(b, Dt, l), B.tangent(Dt)
    assert abs(K1 - K2).max() <= 1e-13 * abs(K1).max()
    x = rng.normal(size=b.N)
    u, om = b.interpolate(x)
    e1 = strain7(u, om, l).reshape(7, -1).T
    assert np.abs(e1 - B.strain(x)).max() <= 1e-13 * np.abs(e1).max()


@pytest.mark.parametrize("kind", ["tri", "quad"])
def test_rigid_rotation_patch(kind):
    """Rigid clockwise rotation u = (phi y, -phi x), omega = phi: zero strain, stress, residual."""
    b = _basis(kind)
    m = Material(G=1.0, nu=0.25, Gc=0.5, l=0.1, d50=0.1, model="elastic")
    B = BOperator(b, m.l)
    phi = 0.013
    x = _field(b, lambda X, Y: phi * Y, lambda X, Y: -phi * X, lambda X, Y: phi + 0 * X)
    K = B.tangent(np.broadcast_to(m.De(), (B.npts, 7, 7)).copy())
    assert np.abs(K @ x).max() <= 1e-12 * m.G * phi
    eps = B.strain(x)
    assert np.abs(eps).max() <= 1e-14
    # the return map stays elastic and the geostatic stress is unchanged
    sm = Material.S0()
    sig0 = np.tile(sm.initial_stress(1e5), (B.npts, 1))
    sig, Dt, gam = np.empty_like(sig0), np.empty((B.npts, 7, 7)), np.empty(B.npts)
    flag = np.zeros(B.npts, dtype=np.int64)
    return_map(eps, np.zeros_like(eps), sig0, np.zeros(B.npts), np.ones(B.npts), sm.De(), sm.Pi(),
               sm.G, sm.K, sm.code, sm.law_params(), sig, Dt, gam, flag)
    assert np.all(flag == ELASTIC) and np.abs(sig - sig0).max() <= 1e-12 * 1e5


@pytest.mark.parametrize("kind", ["tri", "quad"])
def test_homogeneous_deformation_patch(kind):
    """u = E x, omega = macro-rotation: boundary data from the exact field, interior reproduced."""
    b = _basis(kind)
    m = Material(G=1.0, nu=0.25, Gc=0.5, l=0.1, d50=0.1, model="elastic")
    B = BOperator(b, m.l)
    E = np.array([[2e-3, 5e-3], [-1e-3, -3e-3]])
    om = 0.5 * (E[0, 1] - E[1, 0])
    xe = _field(b, lambda X, Y: E[0, 0] * X + E[0, 1] * Y, lambda X, Y: E[1, 0] * X + E[1, 1] * Y,
                lambda X, Y: om + 0 * X)
    K = B.tangent(np.broadcast_to(m.De(), (B.npts, 7, 7)).copy())
    D = b.get_dofs().all()   # all boundary DOFs
    xs = solve(*condense(K, np.zeros(b.N), x=xe, D=D))
    assert np.abs(xs - xe).max() <= 1e-12 * np.abs(xe).max()
    # uniform symmetric stress, no couple stress
    sig = B.strain(xe) @ m.De().T
    assert np.abs(sig[:, 3] - sig[:, 4]).max() <= 1e-14 and np.abs(sig[:, 5:]).max() <= 1e-14
    assert np.ptp(sig, axis=0).max() <= 1e-14


@pytest.mark.parametrize("kind", ["tri", "quad"])
def test_translation_zero_residual(kind):
    b = _basis(kind)
    m = Material(G=1.0, nu=0.25, Gc=0.5, l=0.1, d50=0.1, model="elastic")
    B = BOperator(b, m.l)
    x = _field(b, lambda X, Y: 0.01 + 0 * X, lambda X, Y: 0 * X, lambda X, Y: 0 * X)
    K = B.tangent(np.broadcast_to(m.De(), (B.npts, 7, 7)).copy())
    assert np.abs(K @ x).max() <= 1e-15
