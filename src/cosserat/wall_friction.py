"""Coulomb limit of the wall shear stress: an elastic-perfectly plastic interface spring.

With a friction limit (``WallBC.tan_phi_w``) the wall's u_x DOFs move rigidly with the actual
wall slip ``u_s = B U + d``: the prescribed slip ``B U`` (in g(U)) plus one free unknown, the
excess slip ``d``.  Between them sits a stiff spring ``k_w`` [Pa/m] with a Coulomb cap
(docs/cosserat.md §5.1)::

    e     = d - g_p = u_s - B U - g_p          elastic excess slip, g_p the plastic one
    tau   = k_w e            if |k_w e_tr| <= tau_max = sigma_n tan(phi_w)        (stick)
    tau   = tau_max sign(e_tr), g_p += (|k_w e_tr| - tau_max) / k_w sign(e_tr)    (slip)

``tau`` is the wall shear stress (= sigma_xy, > 0 when the sand drags the wall in +x); the
force of the spring on the body is ``-tau W``.  The consistent tangent is ``dtau/du_s = k_w``
(stick) or 0 (slip).  The spring is evaluated on ``d`` itself, not on ``u_s - B U`` computed
from the full vector: that difference would carry the round-off of u_s (~1e-18 m at 7 mm), times
k_w above the Newton tolerance.  The plastic slip is committed only when the load step
converges, like the quadrature-point history.

**Slip weakening** (optional, ``tau_res`` and ``slip_soft`` given): the cap falls from its
peak ``tau_max`` to ``tau_res`` with the accumulated frictional slip gamma = sum |dg_p|,

    tau_cap(gamma) = tau_res + (tau_max - tau_res) exp(-gamma / slip_soft),

the wall's peak-to-residual drop of the DEM (docs/cosserat.md §5.1).  The cap of a load step
is that of the committed gamma (explicit in gamma: the cap lags the slip by one step, an
error of order dgamma/slip_soft of the drop; the tangent then needs no softening term).
Without them the cap is the constant ``tau_max`` (the original elastic-perfectly plastic
spring).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

#: default k_w H / G: the stick error of the slip is tau / k_w = (tau H / G) / K_W_REL, i.e.
#: 1e-7 of the layer's own elastic shear displacement -- far below the 2 % acceptance of
#: issue 18 and below the 1e-6 closed-form tolerance; 1e6 ... 1e8 give the same results to
#: < 1e-6 (tests/test_cosserat_friction.py), and k_w W stays < 1e6 G for the reduced solve.
K_W_REL = 1e7

#: relative slack on the Coulomb test, so that a state exactly at the limit counts as stick
#: (round-off of k_w e at the cap must not flip the state from one iteration to the next)
LIMIT_SLACK = 1e-12


@dataclass
class WallFriction:
    """State of the frictional wall spring (SI): stiffness ``k_w`` [Pa/m], cap ``tau_max`` [Pa],
    committed plastic slip ``gp_c`` [m]."""

    k_w: float
    tau_max: float
    tau_res: float | None = None   #: slip weakening: the residual cap [Pa] (None: constant cap)
    slip_soft: float | None = None  #: slip weakening: e-folding frictional slip [m]
    gamma_c: float = 0.0           #: committed accumulated frictional slip sum |dg_p| [m]
    gp_c: float = 0.0
    tau_c: float = 0.0
    dtau_c: float = math.nan       # committed tangent dtau/du_s (set in __post_init__)
    slip_c: bool = False
    gp: float = 0.0
    tau: float = 0.0
    dtau: float = math.nan
    slip: bool = False

    def __post_init__(self):
        if not (self.k_w > 0 and math.isfinite(self.k_w)):
            raise ValueError(f"wall spring k_w={self.k_w} must be a positive stiffness [Pa/m]")
        if not (self.tau_max >= 0 and math.isfinite(self.tau_max)):
            raise ValueError(f"wall friction limit tau_max={self.tau_max} must be >= 0 [Pa]")
        if (self.tau_res is None) != (self.slip_soft is None):
            raise ValueError("slip weakening needs both tau_res and slip_soft (or neither)")
        if self.tau_res is not None:
            if not (0 <= self.tau_res <= self.tau_max and math.isfinite(self.tau_res)):
                raise ValueError(f"residual cap tau_res={self.tau_res} must be in [0, tau_max = "
                                 f"{self.tau_max}] [Pa]")
            if not (self.slip_soft > 0 and math.isfinite(self.slip_soft)):
                raise ValueError(f"softening slip slip_soft={self.slip_soft} must be > 0 [m]")
        self.dtau_c = self.dtau = self.k_w

    def cap(self, gamma: float | None = None) -> float:
        """The cap [Pa] after the accumulated frictional slip ``gamma`` (default: the
        committed one)."""
        if self.tau_res is None:
            return self.tau_max
        g = self.gamma_c if gamma is None else gamma
        return self.tau_res + (self.tau_max - self.tau_res) * math.exp(-g / self.slip_soft)

    def trial(self, d: float) -> float:
        """Return map from the committed state for the excess slip ``d = u_s - B U`` [m]; sets
        the trial ``tau``, ``dtau`` (dtau/dd), ``gp``, ``slip``; returns tau [Pa]."""
        e_tr = d - self.gp_c
        tau_tr = self.k_w * e_tr
        cap = self.cap()
        if abs(tau_tr) <= cap * (1.0 + LIMIT_SLACK):
            self.tau, self.dtau, self.gp, self.slip = tau_tr, self.k_w, self.gp_c, False
        else:
            s = math.copysign(1.0, tau_tr)
            self.tau, self.dtau, self.slip = s * cap, 0.0, True
            self.gp = self.gp_c + s * (abs(tau_tr) - cap) / self.k_w
        return self.tau

    def commit(self) -> None:
        """Accept the trial state (called when the load step converges)."""
        self.gamma_c += abs(self.gp - self.gp_c)
        self.gp_c, self.tau_c, self.dtau_c, self.slip_c = self.gp, self.tau, self.dtau, self.slip

    @property
    def state(self) -> str:
        """``"stick"`` or ``"slip"`` of the committed state."""
        return "slip" if self.slip_c else "stick"
