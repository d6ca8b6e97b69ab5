"""scikit-fem weak forms of the plane-strain Cosserat continuum (note §1.5, §7.5).

Internal virtual work ``int (sig_ij (v_i,j - e_ij eta) + m_j eta_,j) dA = int B(v,eta)^T sig_hat``
with the 7-vector strain operator :func:`strain7` (omega clockwise positive, ``e_xy = +1``).

Two equivalent implementations, cross-tested to round-off:

* :func:`residual_form` / :func:`tangent_form` -- plain scikit-fem ``LinearForm`` /
  ``BilinearForm`` assembly with the quadrature-point data passed as form arguments;
* :class:`BOperator` -- the precomputed B-operator of note §7.5 built from
  ``basis.basis`` (scikit-fem's local basis functions at the quadrature points) and
  ``basis.dx``; residual, tangent and strains by batched matrix products, the sparse
  matrix by a fixed COO->CSR pattern.  This is several times faster and is what the layer
  solver uses.

Point data are point-major, as in :mod:`cosserat.plasticity`: ``(ne*nq, 7)`` stresses and
``(ne*nq, 7, 7)`` tangents, flattened element-major from scikit-fem's ``(ne, nq)`` layout.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from skfem import BilinearForm, LinearForm


def strain7(u, om, l):
    """7-vector ``[e_xx, e_yy, e_zz, e_xy, e_yx, l k_x, l k_y]`` of a (trial/test) field pair.

    ``u`` is the displacement DiscreteField (``u.grad[i, j] = du_i/dx_j``), ``om`` the rotation
    DiscreteField (clockwise positive); ``e_ij = u_i,j - e_ij omega``, ``e_xy = +1``.
    """
    w = np.asarray(om)
    z = 0.0 * w
    return np.array([u.grad[0, 0], u.grad[1, 1], z, u.grad[0, 1] - w, u.grad[1, 0] + w,
                     l * om.grad[0], l * om.grad[1]])


def _points_to_form(a: np.ndarray, ne: int, nq: int) -> np.ndarray:
    """Point-major ``(ne*nq, ...)`` -> scikit-fem ``(..., ne, nq)``."""
    a = a.reshape((ne, nq) + a.shape[1:])
    return np.moveaxis(np.moveaxis(a, 0, -1), 0, -1)


@LinearForm
def _f_int(v, eta, w):
    return np.einsum("i...,i...->...", np.asarray(w["sig"]), strain7(v, eta, np.asarray(w["ell"])[0, 0]))


@BilinearForm
def _k_tan(u, om, v, eta, w):
    ell = np.asarray(w["ell"])[0, 0]
    return np.einsum("i...,ij...,j...->...", strain7(v, eta, ell), np.asarray(w["Dt"]), strain7(u, om, ell))


def residual_form(basis, sig: np.ndarray, l: float) -> np.ndarray:
    """Internal force vector ``int B^T sig_hat dA`` by scikit-fem ``LinearForm`` assembly.

    ``sig`` is point-major ``(ne*nq, 7)``; returns the global vector (N,).
    """
    ne, nq = basis.dx.shape
    return _f_int.assemble(basis, sig=_points_to_form(sig, ne, nq), ell=np.full((ne, nq), float(l)))


def tangent_form(basis, Dt: np.ndarray, l: float):
    """Tangent stiffness ``int B^T Dt B dA`` by scikit-fem ``BilinearForm`` assembly (CSR)."""
    ne, nq = basis.dx.shape
    return _k_tan.assemble(basis, Dt=_points_to_form(Dt, ne, nq), ell=np.full((ne, nq), float(l))).tocsr()


class BOperator:
    """Precomputed strain operator on a Cosserat composite basis (note §7.5, fast path).

    ``B[E, q, k, i]`` is component k of :func:`strain7` of local basis function i of element E
    at quadrature point q.  ``dx[E, q]`` are the quadrature weights times |J|.
    """

    def __init__(self, basis, l: float):
        self.basis = basis
        self.l = float(l)
        ne, nq = basis.dx.shape
        self.ne, self.nq, self.npts = ne, nq, ne * nq
        self.N = basis.N
        Bop = np.array([strain7(bi[0], bi[1], self.l) for bi in basis.basis])  # (nloc, 7, ne, nq)
        self.nloc = Bop.shape[0]
        self.B = np.ascontiguousarray(np.transpose(Bop, (2, 3, 1, 0)))       # (ne, nq, 7, nloc)
        self.dx = np.ascontiguousarray(basis.dx)
        self.Bdx = self.B * self.dx[:, :, None, None]
        # stacked over (q, k): (ne, nq*7, nloc)
        self._Bs = self.B.reshape(ne, nq * 7, self.nloc)
        self._Bdxs = self.Bdx.reshape(ne, nq * 7, self.nloc)
        self.ed = np.ascontiguousarray(basis.element_dofs.T)                 # (ne, nloc)
        rows = np.broadcast_to(self.ed[:, :, None], (ne, self.nloc, self.nloc)).ravel()
        cols = np.broadcast_to(self.ed[:, None, :], (ne, self.nloc, self.nloc)).ravel()
        self._rows, self._cols = rows, cols
        self._pattern = self.pattern(rows, cols, np.ones(rows.size), (self.N, self.N))

    # ------------------------------------------------------------------ sparse pattern helper
    @staticmethod
    def pattern(rows, cols, weights, shape):
        """Fixed scatter of weighted COO entries into a CSR pattern: ``(inv, w, indptr, indices)``."""
        n_r, n_c = shape
        keys = rows.astype(np.int64) * n_c + cols
        uniq, inv = np.unique(keys, return_inverse=True)
        r = uniq // n_c
        indices = (uniq % n_c).astype(np.int32)
        indptr = np.zeros(n_r + 1, dtype=np.int64)
        np.add.at(indptr, r + 1, 1)
        return inv, np.asarray(weights, float), np.cumsum(indptr), indices, shape

    @staticmethod
    def scatter(pat, values):
        """CSR matrix of the pattern ``pat`` filled with ``values`` (one per COO entry)."""
        inv, w, indptr, indices, shape = pat
        data = np.bincount(inv, weights=w * values, minlength=indices.size)
        return sp.csr_matrix((data, indices, indptr), shape=shape)

    # ------------------------------------------------------------------ operations
    def strain(self, x: np.ndarray) -> np.ndarray:
        """Strain 7-vectors at all points, point-major ``(ne*nq, 7)``, for the DOF vector x."""
        xe = x[self.ed]                                   # (ne, nloc)
        return np.matmul(self._Bs, xe[:, :, None]).reshape(self.npts, 7)

    def element_forces(self, sig: np.ndarray) -> np.ndarray:
        """Element internal force vectors ``(ne, nloc)`` for point-major stresses (ne*nq, 7)."""
        s = sig.reshape(self.ne, self.nq * 7, 1)
        return np.matmul(np.transpose(self._Bdxs, (0, 2, 1)), s)[:, :, 0]

    def residual(self, sig: np.ndarray) -> np.ndarray:
        """Internal force vector ``int B^T sig_hat dA`` (N,)."""
        return np.bincount(self.ed.ravel(), self.element_forces(sig).ravel(), minlength=self.N)

    def element_matrices(self, Dt: np.ndarray) -> np.ndarray:
        """Element tangent matrices ``(ne, nloc, nloc)`` (row = test function)."""
        D = Dt.reshape(self.ne, self.nq, 7, 7)
        DB = np.matmul(D, self.B).reshape(self.ne, self.nq * 7, self.nloc)      # (ne, 7nq, nloc)
        return np.matmul(np.transpose(self._Bdxs, (0, 2, 1)), DB)

    def tangent(self, Dt: np.ndarray):
        """Global tangent stiffness (CSR, N x N) for point-major tangents (ne*nq, 7, 7)."""
        return self.scatter(self._pattern, self.element_matrices(Dt).ravel())

    def points(self) -> np.ndarray:
        """Physical coordinates of the quadrature points, point-major ``(ne*nq, 2)``."""
        b = self.basis
        X = b.mapping.F(b.X)                              # (2, ne, nq)
        return np.ascontiguousarray(X.reshape(2, -1).T)
