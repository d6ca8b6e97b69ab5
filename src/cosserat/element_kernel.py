"""The step loop of the homogeneous axial element test (numba), called by
:func:`bridge.calibrate.element_test`, which validates the input and documents the test.

One material point, tension-positive 7-vectors (``yy`` axial): the axial strain ``e_yy`` is
driven, the lateral stresses are held at ``-sigma_c`` by Newton on ``e_xx`` (and ``e_zz`` in
the triaxial test) with the consistent tangent of :func:`~cosserat.plasticity.return_map`.
Compiled because a calibration runs the test some 10^4 times (least squares with
finite-difference Jacobians): in Python the loop took 9 ms per test, 43 % of the calibrate
and pipeline test files' time (cProfile, 2026-12-25).  The arithmetic is the Python loop's,
in the same order.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from dembc_common.jit import JIT

from .plasticity import FAILED, return_map


@numba.njit(**JIT)
def _axial_step(de, tri, sigma_c, tol, max_iter, eps, eps_c, sig_c, gam_c, kf, De, Pi, G, K,
                code, prm, sig, Dt, gam, flag, Dc):
    """One increment ``de`` of e_yy from the committed state (eps_c, sig_c, gam_c, Dc: the
    tangent of the last committed step); commits and returns True when the lateral residuals
    are within ``tol`` [Pa] in at most ``max_iter`` passes (the first is the predictor with
    the last tangent, zero lateral stress increment)."""
    for j in range(7):
        eps[0, j] = eps_c[0, j]
    eps[0, 1] += de
    D = Dc
    r0 = D[0, 1] * de
    r2 = D[2, 1] * de
    for _ in range(max_iter):
        if tri:
            a, b, c, d = D[0, 0], D[0, 2], D[2, 0], D[2, 2]
            det = a * d - b * c
            eps[0, 0] -= (d * r0 - b * r2) / det
            eps[0, 2] -= (a * r2 - c * r0) / det
        else:
            eps[0, 0] -= r0 / D[0, 0]
        return_map(eps, eps_c, sig_c, gam_c, kf, De, Pi, G, K, code, prm, sig, Dt, gam, flag)
        if flag[0] == FAILED:
            return False
        r0 = sig[0, 0] + sigma_c
        r2 = sig[0, 2] + sigma_c if tri else 0.0
        D = Dt[0]
        if abs(r0) <= tol and abs(r2) <= tol:
            for i in range(7):
                for j in range(7):
                    Dc[i, j] = Dt[0, i, j]
                sig_c[0, i] = sig[0, i]
                eps_c[0, i] = eps[0, i]
            gam_c[0] = gam[0]
            return True
        if not (math.isfinite(r0) and math.isfinite(r2)):
            return False
    return False


@numba.njit(**JIT)
def axial_path(De, Pi, G, K, code, prm, sigma_c, e1, tri, tol, max_iter, max_sub, sub_round,
               out, fail):
    """Drive e_yy = -e1[i] (compression positive e1, e1[0] = 0) from the isotropic state
    ``sigma = -sigma_c I``.  A failing increment is split in halves, up to ``max_sub`` pieces
    (the state committed piece by piece; ``sub_round``: rounding slack of that bookkeeping).

    Writes ``out[i]`` = (eps1, eps_v = tr e, sigma1 = -s_yy, sigma3 = -s_xx, sigma2 = -s_zz,
    eps3 = -e_xx, gamma_p), compression positive except eps_v (dilation positive).  Returns
    0, or the row i whose increment failed with ``max_sub`` pieces (``fail[0]``: the eps1
    reached; rows from i on are not written)."""
    sig_c = np.zeros((1, 7))
    for j in range(3):
        sig_c[0, j] = -sigma_c
    eps_c = np.zeros((1, 7))
    gam_c = np.zeros(1)
    kf = np.ones(1)
    sig = np.empty((1, 7))
    Dt = np.empty((1, 7, 7))
    gam = np.empty(1)
    flag = np.zeros(1, dtype=np.int64)
    eps = np.zeros((1, 7))
    Dc = De.copy()
    out[0, 0] = 0.0
    out[0, 1] = 0.0
    out[0, 2] = sigma_c
    out[0, 3] = sigma_c
    out[0, 4] = sigma_c
    out[0, 5] = 0.0
    out[0, 6] = 0.0
    for i in range(1, e1.shape[0]):
        de = -(e1[i] - e1[i - 1])
        done = 0.0
        nsub = 1
        while done < 1.0 - sub_round:
            part = min(1.0 / nsub, 1.0 - done)
            if _axial_step(part * de, tri, sigma_c, tol, max_iter, eps, eps_c, sig_c, gam_c, kf,
                           De, Pi, G, K, code, prm, sig, Dt, gam, flag, Dc):
                done += part
            elif nsub < max_sub:
                nsub *= 2
            else:
                fail[0] = e1[i - 1] - done * de
                return i
        out[i, 0] = e1[i]
        out[i, 1] = eps[0, 0] + eps[0, 1] + eps[0, 2]
        out[i, 2] = -sig[0, 1]
        out[i, 3] = -sig[0, 0]
        out[i, 4] = -sig[0, 2]
        out[i, 5] = -eps[0, 0]
        out[i, 6] = gam[0]
    return 0
