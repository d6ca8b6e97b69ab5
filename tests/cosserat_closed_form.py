"""Closed-form linear-elastic Cosserat layer (design note §6a, §6a'), shared by the tests.

Fields depend on y only, u_y = 0.  With k^2 = 4 G Gc / (Mc (G + Gc)) and alpha = 2 Gc /
((G + Gc) k), in the well-conditioned exponential basis::

    omega = tau/(2G) + D1 exp(-k y) + D2 exp(-k (H - y))
    u_x   = tau y / G + alpha (-D1 exp(-k y) + D2 exp(-k (H - y))) + C3
    m_y   = Mc k (-D1 exp(-k y) + D2 exp(-k (H - y)))
    s_yx  = tau + Mc k^2 (D1 exp(-k y) + D2 exp(-k (H - y))),   s_xy = tau

The four constants follow from four linear boundary conditions.  Signs: omega clockwise
positive, ``t_i = s_ij n_j``, ``m_y' = s_yx - s_xy``.
"""
from __future__ import annotations

import math

import numpy as np


class ElasticLayer:
    """Closed-form solution of the elastic Cosserat layer of height H (Mc = 2 G l^2 unless given)."""

    def __init__(self, G, Gc, H, l=None, Mc=None):
        self.G, self.Gc, self.H = float(G), float(Gc), float(H)
        self.Mc = float(Mc) if Mc is not None else 2.0 * G * l ** 2
        self.k = math.sqrt(4 * G * Gc / (self.Mc * (G + Gc)))
        self.alpha = 2 * Gc / ((G + Gc) * self.k)

    def _rows(self, y):
        """Rows of (u, omega, m_y) at y with respect to the unknowns (tau, D1, D2, C3)."""
        G, k, a, H, Mc = self.G, self.k, self.alpha, self.H, self.Mc
        e1, e2 = math.exp(-k * y), math.exp(-k * (H - y))
        return {"u": [y / G, -a * e1, a * e2, 1.0],
                "omega": [1 / (2 * G), e1, e2, 0.0],
                "m_y": [0.0, -Mc * k * e1, Mc * k * e2, 0.0]}

    def solve(self, conditions):
        """``conditions``: four tuples ``(field, y, value)`` with field in u, omega, m_y, or
        ``("static", c_prime)`` for ``m_y(0) = c_prime * tau``.  Returns self (constants set)."""
        A, b = [], []
        for c in conditions:
            if c[0] == "static":
                A.append(np.array(self._rows(0.0)["m_y"]) - np.array([c[1], 0, 0, 0]))
                b.append(0.0)
            else:
                A.append(self._rows(c[1])[c[0]])
                b.append(c[2])
        self.tau, self.D1, self.D2, self.C3 = np.linalg.solve(np.array(A, float), np.array(b, float))
        return self

    def fields(self, y):
        """Dict of u_x, omega, m_y, sigma_xy, sigma_yx at heights y (array)."""
        y = np.asarray(y, float)
        G, k, a, H, Mc = self.G, self.k, self.alpha, self.H, self.Mc
        e1, e2 = np.exp(-k * y), np.exp(-k * (H - y))
        return {"u_x": self.tau * y / G + a * (-self.D1 * e1 + self.D2 * e2) + self.C3,
                "omega": self.tau / (2 * G) + self.D1 * e1 + self.D2 * e2,
                "m_y": Mc * k * (-self.D1 * e1 + self.D2 * e2),
                "sigma_xy": np.full_like(y, self.tau),
                "sigma_yx": self.tau + Mc * k ** 2 * (self.D1 * e1 + self.D2 * e2)}


def symmetric_tau(G, Gc, H, l, U, omega_b):
    """tau of the symmetric case u(0)=0, u(H)=U, omega(0)=omega(H)=omega_b (note §6a)."""
    lay = ElasticLayer(G, Gc, H, l)
    T = math.tanh(lay.k * H / 2)
    return G * (U - 2 * lay.alpha * omega_b * T) / (H - lay.alpha * T)


def dirichlet_layer(G, Gc, H, l, U, omega0, omegaH):
    """u(0)=0, u(H)=U, omega(0)=omega0, omega(H)=omegaH."""
    return ElasticLayer(G, Gc, H, l).solve([("u", 0.0, 0.0), ("u", H, U), ("omega", 0.0, omega0),
                                            ("omega", H, omegaH)])


def static_layer(G, Gc, H, l, U, B, C, d50):
    """Static wall (note §6a'): u(H)=U, omega(H)=0, u(0)=B U, m_y(0) = -(d50/C) tau."""
    return ElasticLayer(G, Gc, H, l).solve([("u", H, U), ("omega", H, 0.0), ("u", 0.0, B * U),
                                            ("static", -d50 / C)])


# ---------------------------------------------------------------------- frictional wall (issue 18)
def kinematic_wall_coefficients(G, Gc, H, l, couple_free=False):
    """Linear layer response ``tau = c_u (U - u_0) + c_w omega_0`` [Pa/m, Pa/rad] for u(H) = U,
    u(0) = u_0 and omega(0) = omega_0 (rough lid omega(H) = 0).

    Translation invariance makes tau depend on U - u_0 only.  The rigid wall (omega_0 = 0) has
    ``c_u = G_eff / H`` with the effective shear modulus of the Cosserat layer
    ``G_eff = G H / (H - alpha tanh(k H / 2))`` (:func:`symmetric_tau`; the rotation boundary
    layers stiffen it, G_eff -> G for l/H -> 0).  ``couple_free=True``: m_y(0) = m_y(H) = 0
    instead of the omega conditions; the solution is the homogeneous shear (omega = tau/2G,
    m_y = 0), ``c_u = G / H`` and ``c_w = 0``.
    """
    if couple_free:
        return G / H, 0.0
    lay = ElasticLayer(G, Gc, H, l)
    c_u = lay.solve([("u", 0.0, 0.0), ("u", H, 1.0), ("omega", 0.0, 0.0), ("omega", H, 0.0)]).tau
    c_w = lay.solve([("u", 0.0, 0.0), ("u", H, 0.0), ("omega", 0.0, 1.0), ("omega", H, 0.0)]).tau
    return float(c_u), float(c_w)


def frictional_wall(c_u, c_w, U, *, B, a, k_w, tau_max):
    """Elastic layer on a frictional wall under monotonic shear to U (docs/cosserat.md §5.1).

    Layer: ``tau = c_u (U - u_s) + c_w a u_s`` (wall rotation omega_w = a u_s from the actual
    slip u_s); wall: spring ``tau = k_w (u_s - B U - g_p)`` capped at ``|tau| = tau_max``.
    Stick (g_p = 0): ``tau = U (c_u (1 - B) + c_w a B) / (1 + (c_u - c_w a) / k_w)``, linear in U
    up to ``U* = tau_max (1 + (c_u - c_w a)/k_w) / (c_u (1 - B) + c_w a B)``; slip (U > U*):
    ``tau = tau_max`` and ``u_s = (c_u U - tau_max) / (c_u - c_w a)``.  Rigid wall (B = a = 0):
    ``U* = tau_max (H / G_eff + 1 / k_w)``.  Returns ``(tau, u_s, state)``; the lid force per
    unit strip width is tau.
    """
    s = c_u - c_w * a
    tau = U * (c_u * (1.0 - B) + c_w * a * B) / (1.0 + s / k_w)
    if abs(tau) <= tau_max:
        return tau, B * U + tau / k_w, "stick"
    tau = math.copysign(tau_max, tau)
    return tau, (c_u * U - tau) / s, "slip"


def stick_slip_transition(c_u, c_w, *, B, a, k_w, tau_max):
    """U* of :func:`frictional_wall` (the box displacement at which the wall starts to slip)."""
    return tau_max * (1.0 + (c_u - c_w * a) / k_w) / (c_u * (1.0 - B) + c_w * a * B)
