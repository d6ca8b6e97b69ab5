"""Configuration of the shear layer: wall and lid conditions, geometry and solver settings.

Plain frozen dataclasses (SI units), re-exported by :mod:`cosserat.layer`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .wall_friction import K_W_REL


# ---------------------------------------------------------------------- boundary descriptions
@dataclass(frozen=True)
class WallBC:
    """Conditions at the wall ``y = 0`` as linear functions of the box displacement U.

    ``ux_coef``: wall slip ``u_w = ux_coef * U``.  ``omega``: ``"fixed"`` (``omega_w =
    omega_coef * U``, omega_coef in rad/m), ``"free"`` (couple-free, m_y = 0) or ``"static"``
    (wall couple ``mu = c_prime * t`` with t, mu the shear traction and couple of the wall on
    the body; c_prime in m).  ``u_y = 0`` always.

    ``tan_phi_w``: Coulomb limit ``|tau| <= sigma_n tan_phi_w`` (sigma_n of the lid; None: no
    limit, u_w is Dirichlet).  With a limit the wall slip u_w is a free DOF tied to ``ux_coef *
    U`` by a stiff spring ``k_w = k_w_rel * G / H`` with a Coulomb cap (:mod:`.wall_friction`);
    ``omega="fixed"`` then means ``omega_w = omega_slip_coef * u_w`` with the actual slip
    (default ``omega_coef / ux_coef``, rad/m of slip).

    ``tan_phi_w_peak`` and ``slip_soft`` [m] (both or neither): slip weakening of the limit,
    from ``sigma_n tan_phi_w_peak`` down to ``sigma_n tan_phi_w`` with the accumulated
    frictional slip, e-folding length ``slip_soft`` (:class:`~.wall_friction.WallFriction`).
    """

    ux_coef: float = 0.0
    omega: str = "fixed"
    omega_coef: float = 0.0
    c_prime: float = 0.0
    tan_phi_w: float | None = None
    omega_slip_coef: float | None = None
    k_w_rel: float = K_W_REL
    tan_phi_w_peak: float | None = None
    slip_soft: float | None = None

    def __post_init__(self):
        if self.omega not in ("fixed", "free", "static"):
            raise ValueError(f"WallBC omega={self.omega!r}; valid: fixed, free, static")
        for n in ("ux_coef", "omega_coef", "c_prime"):
            if not math.isfinite(getattr(self, n)):
                raise ValueError(f"WallBC {n}={getattr(self, n)} is not finite")
        if self.tan_phi_w is not None and not (math.isfinite(self.tan_phi_w) and self.tan_phi_w >= 0):
            raise ValueError(f"WallBC tan_phi_w={self.tan_phi_w} must be finite and >= 0")
        if (self.tan_phi_w_peak is None) != (self.slip_soft is None):
            raise ValueError("WallBC slip weakening needs both tan_phi_w_peak and slip_soft")
        if self.tan_phi_w_peak is not None:
            if self.tan_phi_w is None:
                raise ValueError("WallBC tan_phi_w_peak needs the residual limit tan_phi_w")
            if not (math.isfinite(self.tan_phi_w_peak) and self.tan_phi_w_peak >= self.tan_phi_w):
                raise ValueError(f"WallBC tan_phi_w_peak={self.tan_phi_w_peak} must be finite "
                                 f"and >= tan_phi_w={self.tan_phi_w}")
            if not (math.isfinite(self.slip_soft) and self.slip_soft > 0):
                raise ValueError(f"WallBC slip_soft={self.slip_soft} must be > 0 [m]")
        if not (math.isfinite(self.k_w_rel) and self.k_w_rel > 0):
            raise ValueError(f"WallBC k_w_rel={self.k_w_rel} must be > 0 (k_w H / G)")

    @property
    def limited(self) -> bool:
        """True when the wall shear stress has a Coulomb limit."""
        return self.tan_phi_w is not None

    @property
    def omega_per_slip(self) -> float:
        """Limited fixed-omega wall: ``omega_w / u_w`` [rad/m]."""
        if self.omega_slip_coef is not None:
            return float(self.omega_slip_coef)
        return self.omega_coef / self.ux_coef if self.ux_coef != 0 else 0.0


@dataclass(frozen=True)
class TopBC:
    """Conditions at the top ``y = H``: ``u_x = ux_coef * U``; omega ``"fixed"`` (``omega_coef *
    U``, rad/m; default 0 = rough lid) or ``"free"``; ``uy = "lid"`` (rigid lid, constant sigma_n)
    or ``"fixed"`` (u_y = 0, no normal load)."""

    ux_coef: float = 1.0
    omega: str = "fixed"
    omega_coef: float = 0.0
    uy: str = "lid"

    def __post_init__(self):
        if self.omega not in ("fixed", "free"):
            raise ValueError(f"TopBC omega={self.omega!r}; valid: fixed, free")
        if self.uy not in ("lid", "fixed"):
            raise ValueError(f"TopBC uy={self.uy!r}; valid: lid, fixed")


@dataclass(frozen=True)
class LayerConfig:
    """Geometry, loading and solver settings of the layer (SI units).

    Element height: ``y_nodes`` (explicit node heights) > ``ny`` > ``h`` > default ``d50/2``.
    Step sizes default to multiples of d50 (note §3.10): ``dU0 = 0.01``, ``dU_max = 0.04``,
    ``dU_min = 1e-6`` d50.  ``save_every`` [m]: spacing of saved profile/field snapshots (the
    final state is always saved; ``None`` = final only).  ``gamma0`` in ``gamma0_zone =
    (y0, y1)``: initial plastic strain (pre-softened wall zone, note A7); ``kfac`` in
    ``kfac_zone``: factor on the yield strength k (J2 imperfection, note §6c).  Zones are open
    intervals ``y0 < y < y1`` applied at the quadrature points.
    ``h_max_over_l``: reject meshes with element height > this * l (None: no check).
    """

    H: float = 0.02
    h: float | None = None
    ny: int | None = None
    nx: int = 3
    y_nodes: tuple | None = None
    element: str = "quad"
    sigma_n: float = 100e3
    U_max: float = 7e-3
    dU0: float | None = None
    dU_max: float | None = None
    dU_min: float | None = None
    grow: float = 1.5
    grow_iters: int = 4
    max_iter: int = 20
    tol: float = 1e-9
    save_every: float | None = 0.5e-3
    gamma0: float = 0.0
    gamma0_zone: tuple = (0.0, 0.0)
    kfac: float = 1.0
    kfac_zone: tuple = (0.0, 0.0)
    h_max_over_l: float | None = 1.0

    def __post_init__(self):
        if not (self.H > 0 and math.isfinite(self.H)):
            raise ValueError(f"layer height H={self.H} must be a positive length [m]")
        if self.nx < 1:
            raise ValueError(f"nx={self.nx} must be >= 1 element column")
        if self.element not in ("quad", "tri"):
            raise ValueError(f"element={self.element!r}; valid: quad (Q2/Q1), tri (P2/P1)")
        if not (self.sigma_n >= 0 and math.isfinite(self.sigma_n)):
            raise ValueError(f"sigma_n={self.sigma_n} must be >= 0 [Pa]")
        if not (self.U_max > 0 and math.isfinite(self.U_max)):
            raise ValueError(f"U_max={self.U_max} must be a positive displacement [m]")
        if self.h is not None and not self.h > 0:
            raise ValueError(f"element height h={self.h} must be > 0 [m]")
        if self.ny is not None and self.ny < 1:
            raise ValueError(f"ny={self.ny} must be >= 1")
        if self.save_every is not None and not self.save_every > 0:
            raise ValueError(f"save_every={self.save_every} must be > 0 [m] or None")

    def check_mesh(self, material) -> np.ndarray:
        """Node heights for ``material``; ValueError if the elements are too tall for its l."""
        y = self.node_heights(material.d50)
        hmax = float(np.max(np.diff(y)))
        if self.h_max_over_l is not None and hmax > self.h_max_over_l * material.l * (1 + 1e-9):
            raise ValueError(f"mesh too coarse for l: element height {hmax:.4g} m exceeds "
                             f"{self.h_max_over_l:g} * l = {self.h_max_over_l * material.l:.4g} m; "
                             f"refine (smaller h) or use a larger l")
        return y

    def node_heights(self, d50: float) -> np.ndarray:
        """Node heights of the strip, 0 .. H."""
        if self.y_nodes is not None:
            y = np.asarray(self.y_nodes, float)
            if y[0] != 0 or not np.isclose(y[-1], self.H) or np.any(np.diff(y) <= 0):
                raise ValueError("y_nodes must increase strictly from 0 to H")
            return y
        if self.ny is not None:
            ny = int(self.ny)
        else:
            h = self.h if self.h is not None else 0.5 * d50
            ny = max(1, int(round(self.H / h)))
        return np.linspace(0.0, self.H, ny + 1)
