"""Numba kernels: friction law, radial return mapping and consistent tangent (note §3.4–3.7).

The only module of ``cosserat`` that uses Numba (``@njit(**JIT)``: the flags of
``dembc_common.jit``, shared with ``dem.kernels``; no fastmath).  All
arrays are C-contiguous and point-major: strains/stresses ``(npts, 7)``, tangents
``(npts, 7, 7)``, scalars per point ``(npts,)``.  7-vector layout and signs as in
:mod:`cosserat.material` (omega clockwise positive, compression negative, ``p' = -tr(sig)/3``).

Friction law (``code``; parameter vector ``prm``):

* 0 ``elastic``: never yields.
* 1 ``sand``: ``prm = [sin phi0, sin phip, sin phir, sin phicv, gamma_p, gamma_r, sin psi_max]``;
  C¹ hardening ``s_phi = s0 + (sp - s0) r (2 - r)``, ``r = g/gamma_p`` up to the peak, then
  ``s_phi = sr + (sp - sr) exp(-((g - gamma_p)/gamma_r)^2)``; Rowe dilatancy
  ``s_psi = (s_phi - s_cv)/(1 - s_phi s_cv)`` capped at ``sin psi_max``; ``k = 0``.
* 2 ``dp``: ``prm = [sin phi, sin psi, k]``, constant.
* 3 ``j2``: ``prm = [tau0, hs, floor]``; ``s_phi = s_psi = 0``, ``k = max(tau0 + hs g, floor tau0)``.

:func:`axial_path` is the step loop of the homogeneous axial element test
(:func:`bridge.calibrate.element_test`, which validates and documents it).

The per-point factor ``kfac`` scales ``k`` (used for the strength imperfection of note §6c).
"""
from __future__ import annotations

import math

import numba
import numpy as np

from dembc_common.jit import JIT

#: Point flags returned by :func:`return_map`.
ELASTIC, PLASTIC, APEX, FAILED = 0, 1, 2, -1


@numba.njit(**JIT)
def friction_law(g, code, prm):
    """Return ``(s_phi, ds_phi, s_psi, ds_psi, k, dk)`` at plastic strain ``g`` (derivatives d/dg)."""
    if code == 1:
        s0, sp, sr, scv, gp, gr, smax = prm[0], prm[1], prm[2], prm[3], prm[4], prm[5], prm[6]
        if g <= gp:
            r = g / gp
            sphi = s0 + (sp - s0) * r * (2.0 - r)
            dsphi = 2.0 * (sp - s0) * (1.0 - r) / gp
        else:
            z = (g - gp) / gr
            ex = math.exp(-z * z)
            sphi = sr + (sp - sr) * ex
            dsphi = -2.0 * (sp - sr) * z / gr * ex
        den = 1.0 - sphi * scv
        spsi = (sphi - scv) / den
        dspsi = (1.0 - scv * scv) / (den * den) * dsphi
        if spsi > smax:
            spsi = smax
            dspsi = 0.0
        return sphi, dsphi, spsi, dspsi, 0.0, 0.0
    elif code == 2:
        return prm[0], 0.0, prm[1], 0.0, prm[2], 0.0
    elif code == 3:
        tau0, hs, fl = prm[0], prm[1], prm[2]
        k = tau0 + hs * g
        if k > fl * tau0:
            return 0.0, 0.0, 0.0, 0.0, k, hs
        return 0.0, 0.0, 0.0, 0.0, fl * tau0, 0.0
    return 0.0, 0.0, 0.0, 0.0, 1e300, 0.0


@numba.njit(**JIT)
def eval_law(g, code, prm):
    """Vectorized :func:`friction_law`: returns a ``(6, n)`` array for the strains ``g`` (n,)."""
    out = np.empty((6, g.shape[0]))
    for i in range(g.shape[0]):
        r = friction_law(g[i], code, prm)
        for j in range(6):
            out[j, i] = r[j]
    return out


@numba.njit(**JIT)
def _keep_trial(p, tr, De, g0, sig, Dt, gam):
    """Point ``p`` keeps the elastic trial state: stress ``tr``, tangent ``De``, gamma_p ``g0``."""
    for i in range(7):
        sig[p, i] = tr[i]
        for j in range(7):
            Dt[p, i, j] = De[i, j]
    gam[p] = g0


@numba.njit(**JIT)
def return_map(eps, eps_n, sig_n, gam_n, kfac, De, Pi, G, K, code, prm, sig, Dt, gam, flag):
    """Implicit (radial) return mapping with the consistent tangent at all points.

    Inputs: total strain ``eps`` and committed strain ``eps_n`` (npts, 7), committed stress
    ``sig_n`` (npts, 7), committed plastic strain ``gam_n`` (npts,), strength factor ``kfac``
    (npts,), the 7x7 ``De`` and ``Pi``, moduli ``G``, ``K``, the law ``code`` and ``prm``.
    Outputs (written in place): ``sig`` (npts, 7), ``Dt`` (npts, 7, 7) (algorithmic tangent
    d sig / d eps; De at elastic points), ``gam`` (npts,), ``flag`` (npts,) int: 0 elastic,
    1 plastic, 2 apex, -1 local failure.  Returns the number of failed points.
    """
    npts = eps.shape[0]
    nfail = 0
    tr = np.empty(7)
    s = np.empty(7)
    nh = np.empty(7)
    a = np.empty(7)
    b = np.empty(7)
    sq2 = math.sqrt(2.0)
    for p in range(npts):
        for i in range(7):
            acc = sig_n[p, i]
            for j in range(7):
                acc += De[i, j] * (eps[p, j] - eps_n[p, j])
            tr[i] = acc
        ss = 0.0
        for i in range(7):
            acc = 0.0
            for j in range(7):
                acc += Pi[i, j] * tr[j]
            s[i] = acc
            ss += acc * acc
        tau = math.sqrt(0.5 * ss)
        pp = -(tr[0] + tr[1] + tr[2]) / 3.0
        g0 = gam_n[p]
        kf = kfac[p]
        sphi, dsphi, spsi, dspsi, k, dk = friction_law(g0, code, prm)
        k *= kf
        F = tau - pp * sphi - k
        if code == 0 or F <= 1e-12 * (tau + abs(pp) + abs(k)):
            _keep_trial(p, tr, De, g0, sig, Dt, gam)
            flag[p] = ELASTIC
            continue
        # local Newton on the plastic multiplier dl (= d gamma_p for the default coefficients)
        dl = 0.0
        ok = False
        apex = False
        H = G
        pn = pp
        for it in range(60):
            sphi, dsphi, spsi, dspsi, k, dk = friction_law(g0 + dl, code, prm)
            k *= kf
            dk *= kf
            pn = pp + K * dl * spsi
            f = tau - G * dl - pn * sphi - k
            H = G + K * sphi * (spsi + dl * dspsi) + pn * dsphi + dk
            if abs(f) <= 1e-10 * tau and it > 0:
                ok = True
                break
            if not (H > 0.0) or not math.isfinite(f):
                break
            dl += f / H
            if dl < 0.0:
                dl = 0.0
            if tau - G * dl <= 0.0:
                apex = True
                break
        if apex:
            # return to the apex: isotropic part zero (k = 0 sand), only the skew stress survives
            sk = 0.5 * (tr[3] - tr[4])
            for i in range(7):
                sig[p, i] = 0.0
            sig[p, 3] = sk
            sig[p, 4] = -sk
            for i in range(7):
                for j in range(7):
                    Dt[p, i, j] = 1e-6 * De[i, j]
            # skew block stays elastic: 2 Gc on the skew mode
            gc2 = 0.5 * (De[3, 3] - De[3, 4])
            Dt[p, 3, 3] += gc2
            Dt[p, 4, 4] += gc2
            Dt[p, 3, 4] -= gc2
            Dt[p, 4, 3] -= gc2
            gam[p] = g0 + tau / G
            flag[p] = APEX
            continue
        if not ok:
            _keep_trial(p, tr, De, g0, sig, Dt, gam)
            flag[p] = FAILED
            nfail += 1
            continue
        fac = G * dl / tau
        for i in range(7):
            sig[p, i] = tr[i] - fac * s[i]
        for i in range(3):
            sig[p, i] -= K * dl * spsi
        gam[p] = g0 + dl
        flag[p] = PLASTIC
        # consistent tangent (note §3.7)
        inv = 1.0 / (sq2 * tau)
        for i in range(7):
            nh[i] = s[i] * inv
            a[i] = sq2 * G * nh[i]
            b[i] = a[i]
        dpsi = K * (spsi + dl * dspsi)
        dphi = K * sphi
        for i in range(3):
            a[i] += dpsi
            b[i] += dphi
        c1 = 2.0 * G * G * dl / tau
        for i in range(7):
            for j in range(7):
                Dt[p, i, j] = De[i, j] - c1 * (Pi[i, j] - nh[i] * nh[j]) - a[i] * b[j] / H
    return nfail


# ---------------------------------------------------------------------- the element test
# The step loop of bridge.calibrate.element_test, here beside return_map (numba's cache keys
# a cached function by its own file only: a caller in another file would keep an old
# return_map).  Compiled because a calibration runs the test some 10^4 times (least squares
# with finite-difference Jacobians): as a Python loop it took 11 ms per 400-step test, 43 % of
# the calibrate, pipeline and examples test files under cProfile (2026-12-25); compiled 0.9 ms,
# with the same arithmetic in the same order (bit-identical histories).
@numba.njit(**JIT)
def point_state(sig0):
    """The arrays of a one-point :func:`return_map`: the committed state (``eps_c`` = 0,
    ``sig_c`` = ``sig0`` (7,), ``gam_c`` = 0), ``kfac`` = 1 and the outputs ``sig``, ``Dt``,
    ``gam``, ``flag`` (the element test here and :func:`cosserat.material.simple_shear_point`)."""
    sig_c = np.empty((1, 7))
    for j in range(7):
        sig_c[0, j] = sig0[j]
    return (np.zeros((1, 7)), sig_c, np.zeros(1), np.ones(1), np.empty((1, 7)),
            np.empty((1, 7, 7)), np.empty(1), np.zeros(1, dtype=np.int64))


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
    sig0 = np.zeros(7)
    for j in range(3):
        sig0[j] = -sigma_c
    eps_c, sig_c, gam_c, kf, sig, Dt, gam, flag = point_state(sig0)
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
