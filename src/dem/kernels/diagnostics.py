"""Diagnostics recomputed from the state: elastic energy and the list of active contacts."""
import math

import numpy as np
from numba import njit

from . import JIT
from .pairs import stiffness
from .vec import min_image


@njit(**JIT)
def elastic_energy(row_start, pj, state, fs, mr, x, rad, mat, E, nu, roll_on, roll_beta, period,
                   stiff_mode, kn_c, ks_c, wrows, wkey, wrec, feat_wall, w_mat, w_radf):
    """Sum of F_n^2/(2K_n) + |F_s|^2/(2K_s) (+ |M|^2/(2K_r)) over pair and wall contacts (J)."""
    e = 0.0
    has_roll = mr.shape[0] == fs.shape[0] and mr.shape[0] > 0
    n = row_start.shape[0] - 1
    for i in range(n):
        for p in range(row_start[i], row_start[i + 1]):
            j = pj[p]
            dx = min_image(x[j, 0] - x[i, 0], period[0])
            dy = min_image(x[j, 1] - x[i, 1], period[1])
            dz = min_image(x[j, 2] - x[i, 2], period[2])
            U = rad[i] + rad[j] - math.sqrt(dx * dx + dy * dy + dz * dz)
            if U <= 0.0 or state[p] == 0:
                continue
            kn, ks = stiffness(stiff_mode, kn_c, ks_c, E[mat[i]], nu[mat[i]], rad[i],
                               E[mat[j]], nu[mat[j]], rad[j])
            e += 0.5 * kn * U * U
            if ks > 0.0:
                e += 0.5 * (fs[p, 0] ** 2 + fs[p, 1] ** 2 + fs[p, 2] ** 2) / ks
            if has_roll and roll_on[mat[i], mat[j]]:
                b1 = roll_beta[mat[i]]
                b2 = roll_beta[mat[j]]
                beta = 2.0 * b1 * b2 / (b1 + b2) if b1 > 0.0 and b2 > 0.0 else 0.0
                kr = beta * ks * rad[i] * rad[j]
                if kr > 0.0:
                    e += 0.5 * (mr[p, 0] ** 2 + mr[p, 1] ** 2 + mr[p, 2] ** 2) / kr
    for row in range(wrows.shape[0]):
        k = wrows[row]
        for s in range(wkey.shape[1]):
            if wkey[row, s] < 0:
                continue
            w = feat_wall[wkey[row, s]]
            U = wrec[row, s, 15]
            kn, ks = stiffness(stiff_mode, kn_c, ks_c, E[w_mat[w]], nu[w_mat[w]], w_radf[w] * rad[k],
                               E[mat[k]], nu[mat[k]], rad[k])
            e += 0.5 * kn * U * U
            if ks > 0.0:
                e += 0.5 * (wrec[row, s, 0] ** 2 + wrec[row, s, 1] ** 2 + wrec[row, s, 2] ** 2) / ks
    return e


@njit(**JIT)
def active_pairs(row_start, pj, state, fs, x, rad, mat, E, nu, period, stiff_mode, kn_c, ks_c):
    """Active sphere-sphere contacts: (i, j, n (P,3), U (P,), fn (P,), fs (P,3), c (P,3)).

    n points from i to j, the force on j is fn n + fs, c is the contact point
    (x_i + (r_i - U/2) n, possibly outside the periodic cell).
    """
    cnt = 0
    n = row_start.shape[0] - 1
    for i in range(n):
        for p in range(row_start[i], row_start[i + 1]):
            if state[p] != 0:
                cnt += 1
    I = np.empty(cnt, np.int64)
    J = np.empty(cnt, np.int64)
    N = np.empty((cnt, 3))
    Uo = np.empty(cnt)
    Fn = np.empty(cnt)
    Fs = np.empty((cnt, 3))
    Cp = np.empty((cnt, 3))
    q = 0
    for i in range(n):
        for p in range(row_start[i], row_start[i + 1]):
            if state[p] == 0:
                continue
            j = pj[p]
            dx = min_image(x[j, 0] - x[i, 0], period[0])
            dy = min_image(x[j, 1] - x[i, 1], period[1])
            dz = min_image(x[j, 2] - x[i, 2], period[2])
            dist = math.sqrt(dx * dx + dy * dy + dz * dz)
            U = rad[i] + rad[j] - dist
            kn, ks = stiffness(stiff_mode, kn_c, ks_c, E[mat[i]], nu[mat[i]], rad[i],
                               E[mat[j]], nu[mat[j]], rad[j])
            I[q] = i
            J[q] = j
            N[q, 0] = dx / dist
            N[q, 1] = dy / dist
            N[q, 2] = dz / dist
            Uo[q] = U
            Fn[q] = kn * max(U, 0.0)
            for d in range(3):
                Fs[q, d] = fs[p, d]
            a = rad[i] - 0.5 * U
            Cp[q, 0] = x[i, 0] + a * N[q, 0]
            Cp[q, 1] = x[i, 1] + a * N[q, 1]
            Cp[q, 2] = x[i, 2] + a * N[q, 2]
            q += 1
    return I, J, N, Uo, Fn, Fs, Cp
