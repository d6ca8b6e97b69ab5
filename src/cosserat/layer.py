"""The infinite Cosserat shear layer: periodic strip, wall and lid conditions, Newton solver.

Geometry (note §4.1): the sand occupies ``0 < y < H`` above the wall ``y = 0``; the strip is
``W = nx * h`` wide and periodic in x (all fields of the ideal problem depend on y only).
Q2 displacement / Q1 rotation on quadrilaterals (or P2/P1 triangles), ``intorder=4``.

Unknowns are written ``x = g(U) + P z`` (note §3.10, §4.3):

* ``P`` (prolongation) ties the right boundary DOFs to the left ones (periodicity), all top
  ``u_y`` to one master (rigid lid), and in the ``static`` wall mode all wall ``omega`` to one
  master; Dirichlet DOFs are dropped from ``P`` and carry their value in ``g(U)``.  Periodicity
  is *not* imposed with ``skfem.utils.mpc`` (it drops the slave equations, note §7.4) nor with
  the periodic DG meshes (no ``FacetBasis``).
* ``Q`` (test matrix) equals ``P`` except in the static mode, where every wall-``u_x`` row also
  carries ``-c'`` in the wall-omega master column: the master's equation becomes the total
  balance ``R_omega - c' R_x = 0``, i.e. wall couple ``mu = c' t`` (Petrov–Galerkin).
* Equations ``Q^T r(x) = 0`` with ``r = F_int - F_ext``; Jacobian ``Q^T K_T P``.  At Dirichlet
  DOFs ``r`` is the reaction of the support on the body (used for wall tractions).

Loading: top ``u_x = U`` (``TopBC.ux_coef * U``), top omega fixed (rough lid) or free, top
``u_y`` either a rigid lid under the constant normal stress ``sigma_n`` (consistent nodal
loads from a ``FacetBasis`` on the top) or fixed.  Wall ``u_y = 0`` always.  Initial state:
geostatic stress ``diag(-K0 sn, -sn, -K0 sn)`` at zero displacement (note §3.11).

Solver: displacement control in U with a tangent predictor (the last converged tangent applied
to the boundary increment), full Newton with the consistent tangent, SuperLU
(``MMD_AT_PLUS_A``), adaptive steps (grow x1.5 after <= 4 iterations, halve on failure) and
a :class:`ConvergenceError` carrying the last converged state when the step falls below
``dU_min``.  Quadrature-point history is committed only on convergence.

Signs: omega clockwise positive; ``tau = sigma_xy`` (wall shear stress, positive when the box
moves in +x); ``eps_v = v_top / H`` dilation positive.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from .forms import BOperator
from .material import Material
from .plasticity import return_map


# ---------------------------------------------------------------------- boundary descriptions
@dataclass(frozen=True)
class WallBC:
    """Conditions at the wall ``y = 0`` as linear functions of the box displacement U.

    ``ux_coef``: wall slip ``u_w = ux_coef * U``.  ``omega``: ``"fixed"`` (``omega_w =
    omega_coef * U``, omega_coef in rad/m), ``"free"`` (couple-free, m_y = 0) or ``"static"``
    (wall couple ``mu = c_prime * t`` with t, mu the shear traction and couple of the wall on
    the body; c_prime in m).  ``u_y = 0`` always.
    """

    ux_coef: float = 0.0
    omega: str = "fixed"
    omega_coef: float = 0.0
    c_prime: float = 0.0

    def __post_init__(self):
        if self.omega not in ("fixed", "free", "static"):
            raise ValueError(f"WallBC omega={self.omega!r}; valid: fixed, free, static")
        for n in ("ux_coef", "omega_coef", "c_prime"):
            if not math.isfinite(getattr(self, n)):
                raise ValueError(f"WallBC {n}={getattr(self, n)} is not finite")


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


class ConvergenceError(RuntimeError):
    """Newton did not converge even with the smallest step; ``result`` holds the last converged state."""

    def __init__(self, message: str, result=None):
        super().__init__(message)
        self.result = result


class _StepFailure(Exception):
    pass


# ---------------------------------------------------------------------- results
@dataclass
class History:
    """Per converged step (SI): box displacement U [m], wall shear stress tau [Pa] (= sigma_xy,
    > 0 for +x shear), wall couple mu_w [N/m] (couple of the wall on the body per unit wall area,
    clockwise +), wall slip u_w [m], wall rotation omega_w [rad], lid displacement v_top [m] (+ up),
    Newton iterations and the number of plastic points."""

    U: list = field(default_factory=list)
    tau: list = field(default_factory=list)
    mu_w: list = field(default_factory=list)
    u_w: list = field(default_factory=list)
    omega_w: list = field(default_factory=list)
    v_top: list = field(default_factory=list)
    iterations: list = field(default_factory=list)
    n_plastic: list = field(default_factory=list)


@dataclass
class Snapshot:
    """Saved state at one U: quadrature-point fields (point-major) and nodal fields."""

    U: float
    qp: dict
    nodal: dict
    cell: dict


# ---------------------------------------------------------------------- the layer
#: names of the displacement and rotation DOFs in the scikit-fem basis
_UX, _UY, _OM = "u^1^1", "u^2^1", "u^2"


class ShearLayer:
    """Periodic Cosserat shear layer of height H under a rigid lid (see the module docstring).

    Parameters
    ----------
    material : :class:`~cosserat.material.Material` (elastic or plastic).
    wall : :class:`WallBC` (build it from the wall laws with ``cosserat.interface``).
    top : :class:`TopBC` (default: rough rigid lid, u_x = U, omega = 0, constant sigma_n).
    config : :class:`LayerConfig`.
    """

    def __init__(self, material: Material, wall: WallBC, top: TopBC = TopBC(),
                 config: LayerConfig = LayerConfig()):
        self.material, self.wall, self.top, self.config = material, wall, top, config
        self._build_mesh()
        self._tie_dofs()
        self._dirichlet_dofs()
        self._reduced_maps()
        self._external_load()
        self._init_state()

    def _build_mesh(self) -> None:
        """The periodic strip W x H (nx elements across, the element heights of the config)
        and its Taylor-Hood-like basis: quadratic displacement, linear rotation."""
        from skfem import (Basis, ElementQuad1, ElementQuad2, ElementTriP1, ElementTriP2,
                           ElementVector, MeshQuad, MeshTri)

        mat, cfg = self.material, self.config
        y = cfg.check_mesh(mat)
        hmax = float(np.max(np.diff(y)))
        self.H = float(cfg.H)
        self.h = hmax
        self.ny = len(y) - 1
        self.W = cfg.nx * self.H / self.ny
        xs = np.linspace(0.0, self.W, cfg.nx + 1)
        H, W = self.H, self.W
        Mesh = MeshQuad if cfg.element == "quad" else MeshTri
        mesh = Mesh.init_tensor(xs, y).with_boundaries({
            "bottom": lambda p: np.isclose(p[1], 0.0), "top": lambda p: np.isclose(p[1], H),
            "left": lambda p: np.isclose(p[0], 0.0), "right": lambda p: np.isclose(p[0], W)})
        if cfg.element == "quad":
            elem = ElementVector(ElementQuad2()) * ElementQuad1()
        else:
            elem = ElementVector(ElementTriP2()) * ElementTriP1()
        self.mesh, self.elem = mesh, elem
        self.basis = basis = Basis(mesh, elem, intorder=4)
        self.B = BOperator(basis, mat.l)
        self.N = basis.N
        self.npts = self.B.npts

    def _dofs(self, facets, name) -> np.ndarray:
        return np.asarray(self.basis.get_dofs(facets).all(name), dtype=np.int64)

    def _tie_dofs(self) -> None:
        """DOF sets of wall and lid; ties: periodic right -> left, the lid's vertical
        displacement, the static wall's rotation (one master DOF each)."""
        basis, wall, top, H = self.basis, self.wall, self.top, self.H
        dofs = self._dofs
        self.wall_ux, self.wall_uy, self.wall_om = (dofs("bottom", n) for n in (_UX, _UY, _OM))
        self.top_ux, self.top_uy, self.top_om = (dofs("top", n) for n in (_UX, _UY, _OM))
        master = np.arange(self.N)
        yloc = basis.doflocs[1]
        for name in (_UX, _UY, _OM):
            L, R = dofs("left", name), dofs("right", name)
            L, R = L[np.argsort(yloc[L], kind="stable")], R[np.argsort(yloc[R], kind="stable")]
            if len(L) != len(R) or not np.allclose(yloc[L], yloc[R], atol=1e-12 * H):
                raise RuntimeError("left and right boundary DOFs do not match (periodic tie)")
            master[R] = L
        if top.uy == "lid":
            master[self.top_uy] = self.top_uy[0]
        if wall.omega == "static":
            master[self.wall_om] = self.wall_om[0]
        for _ in range(10):  # resolve chains
            master = master[master]
        self.master = master

    def _dirichlet_dofs(self) -> None:
        """Dirichlet DOFs with their coefficient of U (values g = coef * U)."""
        wall, top, master = self.wall, self.top, self.master
        coef = {}
        for d in self.wall_ux:
            coef[int(d)] = wall.ux_coef
        for d in self.wall_uy:
            coef[int(d)] = 0.0
        if wall.omega == "fixed":
            for d in self.wall_om:
                coef[int(d)] = wall.omega_coef
        for d in self.top_ux:
            coef[int(d)] = top.ux_coef
        if top.omega == "fixed":
            for d in self.top_om:
                coef[int(d)] = top.omega_coef
        if top.uy == "fixed":
            for d in self.top_uy:
                coef[int(d)] = 0.0
        Dset = np.array(sorted(coef), dtype=np.int64)
        is_dir = np.zeros(self.N, bool)
        is_dir[master[Dset]] = True          # map slaves to masters first (note §7.4 pitfall)
        gcoef_m = np.zeros(self.N)
        for d, c in coef.items():
            gcoef_m[master[d]] = c
        self.is_dirichlet = is_dir[master]  # per full DOF
        self.gcoef = np.where(self.is_dirichlet, gcoef_m[master], 0.0)
        # check consistency of tied Dirichlet values
        for d, c in coef.items():
            if not np.isclose(gcoef_m[master[d]], c):
                raise RuntimeError("tied Dirichlet DOFs with different values")

    def _reduced_maps(self) -> None:
        """Full DOF -> reduced column/row maps (ties and Dirichlet DOFs eliminated; the static
        wall's couple row folded into its rotation), the reduced tangent pattern and the
        residual weights of the convergence norm."""
        basis, wall, master, mat = self.basis, self.wall, self.master, self.material
        free_masters = np.unique(master[~self.is_dirichlet])
        red = -np.ones(self.N, dtype=np.int64)
        red[free_masters] = np.arange(len(free_masters))
        self.nred = len(free_masters)
        self.cmap = np.where(self.is_dirichlet, -1, red[master])      # full DOF -> reduced column
        self.rmap = self.cmap.copy()                                   # full row -> reduced row
        self.rw = (self.cmap >= 0).astype(float)                       # row weight
        if wall.omega == "static":
            om_red = red[self.wall_om[0]]
            self.rmap[self.wall_ux] = om_red
            self.rw[self.wall_ux] = -wall.c_prime
        # sparse P and Q (for inspection / tests); the solver uses the maps directly
        i = np.nonzero(self.cmap >= 0)[0]
        self.P = sp.csr_matrix((np.ones(i.size), (i, self.cmap[i])), shape=(self.N, self.nred))
        j = np.nonzero((self.rmap >= 0) & (self.rw != 0))[0]
        self.Q = sp.csr_matrix((self.rw[j], (j, self.rmap[j])), shape=(self.N, self.nred))
        # reduced tangent pattern: entries (e, a, b) with a valid row and column
        rows, cols = self.B._rows, self.B._cols
        ok = (self.rmap[rows] >= 0) & (self.rw[rows] != 0) & (self.cmap[cols] >= 0)
        self._red_sel = np.nonzero(ok)[0]
        self._red_pat = BOperator.pattern(self.rmap[rows[ok]], self.cmap[cols[ok]],
                                          self.rw[rows[ok]], (self.nred, self.nred))
        # residual weights for the convergence norm: moment rows scaled by 1/l
        wnorm = np.ones(self.nred)
        om_all = np.asarray(basis.get_dofs(elements=True).all(_OM), dtype=np.int64)
        wnorm[self.cmap[om_all][self.cmap[om_all] >= 0]] = 1.0 / mat.l
        self._wnorm = wnorm

    def _external_load(self) -> None:
        """Constant normal stress on the lid (consistent nodal loads)."""
        from skfem import FacetBasis, LinearForm

        cfg, top, W = self.config, self.top, self.W
        self.f_ext = np.zeros(self.N)
        if top.uy == "lid" and cfg.sigma_n > 0:
            fb = FacetBasis(self.mesh, self.elem, facets="top", intorder=4)
            sn = float(cfg.sigma_n)
            self.f_ext = LinearForm(lambda v, eta, w: -sn * v[1]).assemble(fb)
        self.F_ref = max(cfg.sigma_n * W, 1e-300)

    def _init_state(self) -> None:
        """Quadrature-point state (initial stress, the imperfection zones) and the committed
        state at U = 0."""
        mat, cfg, top = self.material, self.config, self.top
        xy = self.B.points()
        self.qp_y = xy[:, 1].copy()
        self.De = np.ascontiguousarray(mat.De())
        self.Pi = np.ascontiguousarray(mat.Pi())
        self.prm = np.ascontiguousarray(mat.law_params())
        sig0 = mat.initial_stress(cfg.sigma_n if top.uy == "lid" else 0.0)
        self.sig_c = np.ascontiguousarray(np.tile(sig0, (self.npts, 1)))
        self.eps_c = np.zeros((self.npts, 7))
        self.gam_c = np.zeros(self.npts)
        self.kfac = np.ones(self.npts)
        y0, y1 = cfg.gamma0_zone
        if cfg.gamma0 and y1 > y0:
            self.gam_c[(self.qp_y > y0) & (self.qp_y < y1)] = cfg.gamma0
        y0, y1 = cfg.kfac_zone
        if cfg.kfac != 1.0 and y1 > y0:
            self.kfac[(self.qp_y > y0) & (self.qp_y < y1)] = cfg.kfac
        self.sig = self.sig_c.copy()
        self.Dt = np.empty((self.npts, 7, 7))
        self.gam = self.gam_c.copy()
        self.flag = np.zeros(self.npts, dtype=np.int64)
        self.U_c = 0.0
        self.x_c = np.zeros(self.N)
        self.r_c = self.evaluate(self.x_c)[0]
        self.Dt_c = self.Dt.copy()
        self._commit(self.x_c, self.r_c, 0.0)
        self.history = History()
        self.stats = {"steps": 0, "iterations": 0, "cuts": 0, "wall_time_s": 0.0}
        self.snapshots: list[Snapshot] = []
        self._peak_tau, self._peak_snap = 0.0, None
        self._record(0)

    # ------------------------------------------------------------------ state evaluation
    def g(self, U: float) -> np.ndarray:
        """Full vector of the prescribed values at box displacement U (0 at free DOFs)."""
        return self.gcoef * U

    def evaluate(self, x: np.ndarray):
        """Material update at all points from the committed state; returns ``(r, nfail)``.

        Writes the trial ``sig``, ``Dt``, ``gam``, ``flag`` and ``eps``; ``r = F_int - F_ext``.
        """
        self.eps = self.B.strain(x)
        mat = self.material
        nfail = return_map(self.eps, self.eps_c, self.sig_c, self.gam_c, self.kfac, self.De,
                           self.Pi, mat.G, mat.K, mat.code, self.prm, self.sig, self.Dt,
                           self.gam, self.flag)
        r = self.B.residual(self.sig) - self.f_ext
        return r, nfail

    def reduce_vector(self, r: np.ndarray) -> np.ndarray:
        """``Q^T r``."""
        ok = self.rmap >= 0
        return np.bincount(self.rmap[ok], weights=self.rw[ok] * r[ok], minlength=self.nred)

    def reduced_tangent(self, Dt: np.ndarray):
        """``Q^T K_T P`` (CSR) from point tangents, together with the element matrices."""
        Ke = self.B.element_matrices(Dt)
        return BOperator.scatter(self._red_pat, Ke.ravel()[self._red_sel]), Ke

    def prolong(self, z: np.ndarray) -> np.ndarray:
        """``P z``."""
        out = np.zeros(self.N)
        ok = self.cmap >= 0
        out[ok] = z[self.cmap[ok]]
        return out

    def _eval_reduced(self, x):
        r, nfail = self.evaluate(x)
        if nfail:
            raise _StepFailure(f"return mapping failed at {nfail} points")
        rr = self.reduce_vector(r)
        res = self._norm(rr)
        if not math.isfinite(res):
            raise _StepFailure("NaN residual")
        return r, rr, res

    def _norm(self, rr: np.ndarray) -> float:
        return float(np.linalg.norm(rr * self._wnorm))

    def _commit(self, x, r, U):
        self.x_c, self.r_c, self.U_c = x.copy(), r.copy(), float(U)
        self.sig_c = self.sig.copy()
        self.eps_c = self.eps.copy()
        self.gam_c = self.gam.copy()
        self.Dt_c = self.Dt.copy()
        self._Kc = None

    # ------------------------------------------------------------------ one load step
    def step(self, U_new: float) -> int:
        """Advance from the committed state to ``U_new``; returns the Newton iterations.

        Raises ``_StepFailure`` (state untouched) when Newton fails.
        """
        cfg = self.config
        dg = self.g(U_new) - self.g(self.U_c)
        if self._Kc is None:
            Kred, Ke = self.reduced_tangent(self.Dt_c)
            self._Kc = (splu(Kred.tocsc(), permc_spec="MMD_AT_PLUS_A"), Ke)
        lu, Ke = self._Kc
        Kdg = np.bincount(self.B.ed.ravel(),
                          np.matmul(Ke, dg[self.B.ed][:, :, None])[:, :, 0].ravel(), minlength=self.N)
        dz = lu.solve(-(self.reduce_vector(self.r_c + Kdg)))
        x = self.x_c + dg + self.prolong(dz)
        r, rr, res = self._eval_reduced(x)
        grow = 0
        for it in range(1, cfg.max_iter + 1):
            # force scale: the normal load sigma_n W, or the shear force tau W when larger
            ref = max(self.F_ref, abs(r[self.wall_ux].sum()), abs(r[self.top_ux].sum()))
            if res <= cfg.tol * ref:
                self._commit(x, r, U_new)
                return it
            Kred, _ = self.reduced_tangent(self.Dt)
            try:
                dz = splu(Kred.tocsc(), permc_spec="MMD_AT_PLUS_A").solve(-rr)
            except RuntimeError as exc:  # singular matrix
                raise _StepFailure(str(exc)) from None
            dx = self.prolong(dz)
            x_new = x + dx
            r_new, rr_new, res_new = self._eval_reduced(x_new)
            # backtracking line search when the full Newton step increases the residual: breaks
            # the loading/unloading cycles of points at the elastic-plastic boundary
            alpha = 1.0
            while res_new > res and alpha > 1.0 / 16:
                alpha *= 0.5
                self.stats["line_search"] = self.stats.get("line_search", 0) + 1
                x_new = x + alpha * dx
                r_new, rr_new, res_new = self._eval_reduced(x_new)
            grow = grow + 1 if res_new > res else 0
            if grow >= 3:
                raise _StepFailure("residual grew in 3 consecutive iterations")
            x, r, rr, res = x_new, r_new, rr_new, res_new
        raise _StepFailure(f"no convergence in {cfg.max_iter} iterations (residual {res:.3e})")

    # ------------------------------------------------------------------ the loading history
    def run(self, U_max: float | None = None, callback=None) -> "ShearLayer":
        """Shear to ``U_max`` (default ``config.U_max``) with adaptive steps.

        ``callback(layer)`` is called after every converged step.  Raises
        :class:`ConvergenceError` (``.result`` is this layer, at its last converged state, with
        that state appended to the snapshots) when the step size falls below ``dU_min``.
        """
        cfg, d50 = self.config, self.material.d50
        U_max = cfg.U_max if U_max is None else float(U_max)
        dU = cfg.dU0 if cfg.dU0 is not None else 0.01 * d50
        dU_max = cfg.dU_max if cfg.dU_max is not None else 0.04 * d50
        dU_min = cfg.dU_min if cfg.dU_min is not None else 1e-6 * d50
        saves = []
        if cfg.save_every:
            n = int(math.floor(U_max / cfg.save_every + 1e-9))
            saves = [k * cfg.save_every for k in range(1, n + 1)]
        saves = [s for s in saves if s > self.U_c + 1e-12 * U_max]
        if not saves or not math.isclose(saves[-1], U_max):
            saves.append(U_max)
        t0 = time.perf_counter()
        eps = 1e-12 * max(U_max, d50)
        while self.U_c < U_max - eps:
            nxt = saves[0]
            target = min(self.U_c + dU, nxt)
            if nxt - target < 1e-3 * dU:   # avoid a sliver step before a save point
                target = nxt
            try:
                it = self.step(target)
            except _StepFailure as exc:
                self.stats["cuts"] += 1
                dU *= 0.5
                if dU < dU_min:
                    self.stats["wall_time_s"] += time.perf_counter() - t0
                    self.save_snapshot()
                    self._finish_snapshots()
                    raise ConvergenceError(
                        f"no convergence at U = {target:.6g} m (last converged U = {self.U_c:.6g} m, "
                        f"step below dU_min = {dU_min:.3g} m): {exc}", self) from None
                continue
            self.stats["steps"] += 1
            self.stats["iterations"] += it
            self._record(it)
            if math.isclose(self.U_c, nxt, rel_tol=0, abs_tol=eps):
                self.save_snapshot()
                saves.pop(0)
            if it <= cfg.grow_iters:
                dU = min(dU * cfg.grow, dU_max)
            if callback is not None:
                callback(self)
        self.stats["wall_time_s"] += time.perf_counter() - t0
        self._finish_snapshots()
        return self

    # ------------------------------------------------------------------ wall quantities
    def wall_state(self, x=None, r=None) -> dict:
        """Wall and lid quantities of a state (default: the committed one), SI units.

        ``tau = -sum(R_x wall)/W`` (= sigma_xy at the wall), ``t = -tau`` (shear traction of the
        wall on the body), ``mu_w = sum(R_omega wall)/W`` (couple of the wall on the body,
        clockwise +), ``u_w``, ``omega_w`` (wall slip and rotation), ``v_top`` (lid, + up),
        ``R_top_x`` (top horizontal reaction / W).
        """
        x = self.x_c if x is None else x
        r = self.r_c if r is None else r
        W = self.W
        tau = -r[self.wall_ux].sum() / W
        return {
            "tau": tau, "t": -tau, "mu_w": r[self.wall_om].sum() / W,
            "u_w": float(np.mean(x[self.wall_ux])), "omega_w": float(np.mean(x[self.wall_om])),
            "v_top": float(np.mean(x[self.top_uy])), "R_top_x": r[self.top_ux].sum() / W,
            "R_wall_x": r[self.wall_ux].sum() / W,
        }

    def _record(self, it):
        s = self.wall_state()
        h = self.history
        h.U.append(self.U_c)
        for k in ("tau", "mu_w", "u_w", "omega_w", "v_top"):
            getattr(h, k).append(float(s[k]))
        h.iterations.append(int(it))
        h.n_plastic.append(int(np.count_nonzero(self.flag == 1)))
        if abs(s["tau"]) > self._peak_tau:   # keep the state at the peak wall shear stress
            self._peak_tau = abs(s["tau"])
            self._peak_snap = self._snapshot()

    def _finish_snapshots(self):
        """Add the peak state to the snapshots (kept sorted by U)."""
        p = self._peak_snap
        if p is not None and p.U > 0 and not any(math.isclose(s.U, p.U, rel_tol=0, abs_tol=1e-15)
                                                 for s in self.snapshots):
            self.snapshots.append(p)
            self.snapshots.sort(key=lambda s: s.U)

    # ------------------------------------------------------------------ fields
    def qp_fields(self) -> dict:
        """Committed fields at the quadrature points (point-major, SI): y, weights dx, u_x, u_y,
        omega, J (= det F), the 7-vector stress ``sig`` (m_x/l, m_y/l in entries 5, 6), gamma_p."""
        u, om = self.basis.interpolate(self.x_c)
        npts = self.npts
        e = self.eps_c
        w = np.asarray(om).reshape(npts)
        uxy, uyx = e[:, 3] + w, e[:, 4] - w
        J = (1.0 + e[:, 0]) * (1.0 + e[:, 1]) - uxy * uyx
        return {"y": self.qp_y, "dx": self.B.dx.reshape(npts),
                "u_x": np.asarray(u)[0].reshape(npts), "u_y": np.asarray(u)[1].reshape(npts),
                "omega": w, "J": J, "sig": self.sig_c.copy(), "gamma_p": self.gam_c.copy()}

    def nodal_fields(self) -> dict:
        """Vertex values of u (nverts, 2) and omega (nverts,) of the committed state."""
        nd = self.basis.nodal_dofs
        return {"u": np.c_[self.x_c[nd[0]], self.x_c[nd[1]]], "omega": self.x_c[nd[2]].copy()}

    def cell_fields(self, q: dict | None = None) -> dict:
        """Element averages of the point data (gamma_p, stresses, couple stress, void ratio)."""
        dx = self.B.dx
        ne, nq = dx.shape
        avg = lambda a: (a.reshape(ne, nq) * dx).sum(1) / dx.sum(1)  # noqa: E731
        q = self.qp_fields() if q is None else q
        l = self.material.l
        s = q["sig"]
        return {"gamma_p": avg(q["gamma_p"]), "sigma_xx": avg(s[:, 0]), "sigma_yy": avg(s[:, 1]),
                "sigma_xy": avg(s[:, 3]), "sigma_yx": avg(s[:, 4]), "m_y": avg(s[:, 6] * l),
                "void_ratio": avg((1 + self.material.e0) * q["J"] - 1)}

    def save_snapshot(self):
        """Append the committed state to ``snapshots`` (once per U)."""
        if any(math.isclose(s.U, self.U_c, rel_tol=0, abs_tol=1e-15) for s in self.snapshots):
            return
        self.snapshots.append(self._snapshot())

    def _snapshot(self) -> Snapshot:
        q = self.qp_fields()
        return Snapshot(self.U_c, q, self.nodal_fields(), self.cell_fields(q))

    def parameters(self) -> dict:
        """Geometry, mesh, loading and solver parameters actually used (SI)."""
        cfg = self.config
        d = dataclasses.asdict(cfg)
        d.update(H=self.H, W=self.W, h=self.h, ny=self.ny, ndofs=self.N, nred=self.nred,
                 elements="Q2/Q1" if cfg.element == "quad" else "P2/P1", intorder=4,
                 wall_bc=dataclasses.asdict(self.wall), top_bc=dataclasses.asdict(self.top))
        d["y_nodes"] = None if cfg.y_nodes is None else list(map(float, cfg.y_nodes))
        return d
