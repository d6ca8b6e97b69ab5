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
* Wall friction limit (``WallBC.tan_phi_w``; docs/cosserat.md §5.1): the wall u_x DOFs are
  ``B U + d`` with one free excess slip ``d``, held to the law by a Coulomb-capped spring
  (:class:`~cosserat.wall_friction.WallFriction`) whose force ``tau W`` enters the d row (and
  ``c' tau W`` the static couple row instead of the folded wall-u_x rows); a fixed wall
  rotation becomes ``omega_w = a u_w``, a weighted slave of the d column (``P`` column weights
  ``cw``, its rows are reactions).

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

from .config import LayerConfig, TopBC, WallBC  # noqa: F401  (public names of this module)
from .forms import BOperator
from .material import Material
from .plasticity import return_map
from .wall_friction import WallFriction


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
    wall_state: list = field(default_factory=list)   #: "stick" / "slip" (limited wall only)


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
        self.fric = None
        if wall.limited:
            sn = config.sigma_n if top.uy == "lid" else 0.0
            soft = wall.tan_phi_w_peak is not None
            self.fric = WallFriction(k_w=wall.k_w_rel * material.G / self.H,
                                     tau_max=sn * (wall.tan_phi_w_peak if soft else wall.tan_phi_w),
                                     tau_res=sn * wall.tan_phi_w if soft else None,
                                     slip_soft=wall.slip_soft if soft else None)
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
        if wall.limited:             # the wall slips rigidly; a fixed omega follows the slip
            master[self.wall_ux] = self.wall_ux[0]
            if wall.omega == "fixed":
                master[self.wall_om] = self.wall_ux[0]
        for _ in range(10):  # resolve chains
            master = master[master]
        self.master = master

    def _dirichlet_dofs(self) -> None:
        """Dirichlet DOFs with their coefficient of U (values g = coef * U)."""
        wall, top, master = self.wall, self.top, self.master
        coef = {}
        for d in self.wall_ux if not wall.limited else ():
            coef[int(d)] = wall.ux_coef
        for d in self.wall_uy:
            coef[int(d)] = 0.0
        if wall.omega == "fixed" and not wall.limited:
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
        if wall.limited:   # u_w = B U + d with the excess slip d free (x = g + P z)
            self.gcoef[self.wall_ux] = wall.ux_coef
            if wall.omega == "fixed":
                self.gcoef[self.wall_om] = wall.omega_per_slip * wall.ux_coef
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
        self.cw = None                                                 # column weights (limited wall)
        if wall.omega == "static" and not wall.limited:
            om_red = red[self.wall_om[0]]
            self.rmap[self.wall_ux] = om_red
            self.rw[self.wall_ux] = -wall.c_prime
        if wall.limited:
            self._us, self._om_red = red[self.wall_ux[0]], red[self.wall_om[0]]
            self.cw = np.ones(self.N)
            if wall.omega == "fixed":   # omega_w = a u_w: weighted column, couple rows are reactions
                self.cw[self.wall_om] = wall.omega_per_slip
                self.rw[self.wall_om] = 0.0
        # sparse P and Q (for inspection / tests); the solver uses the maps directly
        i = np.nonzero(self.cmap >= 0)[0]
        pw = np.ones(i.size) if self.cw is None else self.cw[i]
        self.P = sp.csr_matrix((pw, (i, self.cmap[i])), shape=(self.N, self.nred))
        j = np.nonzero((self.rmap >= 0) & (self.rw != 0))[0]
        self.Q = sp.csr_matrix((self.rw[j], (j, self.rmap[j])), shape=(self.N, self.nred))
        # reduced tangent pattern: entries (e, a, b) with a valid row and column
        rows, cols = self.B._rows, self.B._cols
        ok = (self.rmap[rows] >= 0) & (self.rw[rows] != 0) & (self.cmap[cols] >= 0)
        self._red_sel = np.nonzero(ok)[0]
        wts = self.rw[rows[ok]] if self.cw is None else self.rw[rows[ok]] * self.cw[cols[ok]]
        self._red_pat = BOperator.pattern(self.rmap[rows[ok]], self.cmap[cols[ok]],
                                          wts, (self.nred, self.nred))
        # residual weights for the convergence norm: moment rows scaled by 1/l
        wnorm = np.ones(self.nred)
        om_all = np.asarray(basis.get_dofs(elements=True).all(_OM), dtype=np.int64)
        if wall.limited and wall.omega == "fixed":   # slaved wall rotations are not moment rows
            om_all = np.setdiff1d(om_all, self.wall_om)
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

    def reduced_tangent(self, Dt: np.ndarray, dtau: float | None = None):
        """``Q^T K_T P`` (CSR) from point tangents, together with the element matrices; with a
        limited wall plus the spring's ``W dtau/du_s`` (default: the last trial's tangent)."""
        Ke = self.B.element_matrices(Dt)
        K = BOperator.scatter(self._red_pat, Ke.ravel()[self._red_sel])
        if self.fric is not None:
            K = K + self._spring_matrix(self.fric.dtau if dtau is None else dtau)
        return K, Ke

    def _spring_rows(self, value: float) -> tuple:
        """Reduced rows and values of ``value * (e_us + c' e_omega)`` (the spring's force on
        the slip equation and, for the static wall, on the couple balance R_om - c' F = 0)."""
        if self.wall.omega == "static" and self.wall.c_prime != 0.0:
            return [self._us, self._om_red], [value, self.wall.c_prime * value]
        return [self._us], [value]

    def _spring_matrix(self, dtau: float):
        rows, vals = self._spring_rows(self.W * dtau)
        return sp.csr_matrix((vals, (rows, [self._us] * len(rows))), shape=(self.nred, self.nred))

    def _add_spring(self, rr: np.ndarray, tau: float) -> np.ndarray:
        """Add the spring's reduced residual ``tau W (e_us + c' e_omega)`` to ``rr`` (in place)."""
        rows, vals = self._spring_rows(tau * self.W)
        for i, v in zip(rows, vals):
            rr[i] += v
        return rr

    def prolong(self, z: np.ndarray) -> np.ndarray:
        """``P z``."""
        out = np.zeros(self.N)
        ok = self.cmap >= 0
        out[ok] = z[self.cmap[ok]] if self.cw is None else z[self.cmap[ok]] * self.cw[ok]
        return out

    def _eval_reduced(self, x, d=0.0):
        r, nfail = self.evaluate(x)
        if nfail:
            raise _StepFailure(f"return mapping failed at {nfail} points")
        rr = self.reduce_vector(r)
        if self.fric is not None:
            self._add_spring(rr, self.fric.trial(d))
        res = self._norm(rr)
        if not math.isfinite(res):
            raise _StepFailure("NaN residual")
        return r, rr, res

    def _norm(self, rr: np.ndarray) -> float:
        return float(np.linalg.norm(rr * self._wnorm))

    def _commit(self, x, r, U, d=0.0):
        self.x_c, self.r_c, self.U_c, self.d_c = x.copy(), r.copy(), float(U), float(d)
        self.sig_c = self.sig.copy()
        self.eps_c = self.eps.copy()
        self.gam_c = self.gam.copy()
        self.Dt_c = self.Dt.copy()
        self._Kc = None
        if getattr(self, "fric", None) is not None:
            self.fric.commit()

    # ------------------------------------------------------------------ one load step
    def step(self, U_new: float) -> int:
        """Advance from the committed state to ``U_new``; returns the Newton iterations.

        Raises ``_StepFailure`` (state untouched) when Newton fails.
        """
        cfg = self.config
        dg = self.g(U_new) - self.g(self.U_c)
        if self._Kc is None:
            Kred, Ke = self.reduced_tangent(self.Dt_c, None if self.fric is None else self.fric.dtau_c)
            self._Kc = (splu(Kred.tocsc(), permc_spec="MMD_AT_PLUS_A"), Ke)
        lu, Ke = self._Kc
        Kdg = np.bincount(self.B.ed.ravel(),
                          np.matmul(Ke, dg[self.B.ed][:, :, None])[:, :, 0].ravel(), minlength=self.N)
        rhs = self.reduce_vector(self.r_c + Kdg)
        if self.fric is not None:   # the committed spring force (at fixed excess slip d)
            self._add_spring(rhs, self.fric.tau_c)
        dz = lu.solve(-rhs)
        x = self.x_c + dg + self.prolong(dz)
        d = self.d_c + (dz[self._us] if self.fric is not None else 0.0)
        r, rr, res = self._eval_reduced(x, d)
        grow = 0
        for it in range(1, cfg.max_iter + 1):
            # force scale: the normal load sigma_n W, or the shear force tau W when larger
            ref = max(self.F_ref, abs(r[self.wall_ux].sum()), abs(r[self.top_ux].sum()))
            if res <= cfg.tol * ref:
                self._commit(x, r, U_new, d)
                return it
            Kred, _ = self.reduced_tangent(self.Dt)
            try:
                dz = splu(Kred.tocsc(), permc_spec="MMD_AT_PLUS_A").solve(-rr)
            except RuntimeError as exc:  # singular matrix
                raise _StepFailure(str(exc)) from None
            dx = self.prolong(dz)
            x_new = x + dx
            dd = dz[self._us] if self.fric is not None else 0.0
            r_new, rr_new, res_new = self._eval_reduced(x_new, d + dd)
            # backtracking line search when the full Newton step increases the residual: breaks
            # the loading/unloading cycles of points at the elastic-plastic boundary
            alpha = 1.0
            while res_new > res and alpha > 1.0 / 16:
                alpha *= 0.5
                self.stats["line_search"] = self.stats.get("line_search", 0) + 1
                x_new = x + alpha * dx
                r_new, rr_new, res_new = self._eval_reduced(x_new, d + alpha * dd)
            grow = grow + 1 if res_new > res else 0
            if grow >= 3:
                raise _StepFailure("residual grew in 3 consecutive iterations")
            x, r, rr, res, d = x_new, r_new, rr_new, res_new, d + alpha * dd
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
        if self.fric is not None:
            h.wall_state.append(self.fric.state)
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
