"""Cell lists and the Verlet half list of member-sphere pairs (CSR rows sorted by j).

A pair (i, j), i < j, of members of *different* bodies is listed when its gap is
below the skin: |x_j - x_i| < r_i + r_j + skin (minimum image in periodic
directions).  The list is rebuilt when the largest member displacement since the
last build exceeds skin/2.  Contact history is carried across rebuilds by a
two-pointer merge of the old and new rows (both sorted by j).

One pass over the cells finds each row's neighbours and keeps up to ``CAP`` of them; only
when a row has more does a second pass write the rows in place.
"""
import math

import numpy as np
from numba import njit, prange

from . import JIT, JIT_PAR
from .vec import min_image, nonneg, wrap


@njit(**JIT)
def grid_shape(x, box_lo, box_hi, period, h):
    """Cell grid for members x (N,3): origin (3,), cell sizes (3,), counts (3,).

    Periodic directions (period > 0) span [0, period) exactly; the others span the
    members' bounding box (box_lo/box_hi ignored when NaN).
    """
    origin = np.zeros(3)
    size = np.zeros(3)
    ncell = np.zeros(3, dtype=np.int64)
    for d in range(3):
        if period[d] > 0.0:
            n = max(1, int(math.floor(period[d] / h)))
            origin[d] = 0.0
            size[d] = period[d] / n
            ncell[d] = n
        else:
            lo = np.inf
            hi = -np.inf
            for i in range(x.shape[0]):
                lo = min(lo, x[i, d])
                hi = max(hi, x[i, d])
            if x.shape[0] == 0:
                lo = 0.0
                hi = 0.0
            n = max(1, int(math.floor((hi - lo) / h)) + 1)
            n = min(n, 4096)
            origin[d] = lo
            size[d] = max(h, (hi - lo) / n * (1.0 + 1e-9) + 1e-300)
            ncell[d] = n
    return origin, size, ncell


@njit(**JIT)
def cell_index(px, py, pz, origin, size, ncell, period):
    ix = int(math.floor((wrap(px, period[0]) - origin[0]) / size[0]))
    iy = int(math.floor((wrap(py, period[1]) - origin[1]) / size[1]))
    iz = int(math.floor((wrap(pz, period[2]) - origin[2]) / size[2]))
    ix = min(max(ix, 0), ncell[0] - 1)
    iy = min(max(iy, 0), ncell[1] - 1)
    iz = min(max(iz, 0), ncell[2] - 1)
    return ix, iy, iz


@njit(**JIT)
def bin_members(x, origin, size, ncell, period):
    """Counting sort of members into cells -> (cell_start (nc+1,), cell_members (N,), cell_of (N,))."""
    n = x.shape[0]
    nc = ncell[0] * ncell[1] * ncell[2]
    cell_of = np.empty(n, dtype=np.int64)
    count = np.zeros(nc + 1, dtype=np.int64)
    for i in range(n):
        ix, iy, iz = cell_index(x[i, 0], x[i, 1], x[i, 2], origin, size, ncell, period)
        c = (ix * ncell[1] + iy) * ncell[2] + iz
        cell_of[i] = c
        count[c + 1] += 1
    for c in range(nc):
        count[c + 1] += count[c]
    fill = count[:-1].copy()
    members = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = cell_of[i]
        members[fill[c]] = i
        fill[c] += 1
    return count, members, cell_of


@njit(**JIT)
def _stencil(n, periodic):
    """Distinct neighbour offsets (-1, 0, 1) along one axis, deduplicated for short periodic axes."""
    if periodic and n == 1:
        return np.array([0], dtype=np.int64)
    if periodic and n == 2:
        return np.array([0, 1], dtype=np.int64)
    return np.array([-1, 0, 1], dtype=np.int64)


#: neighbours j > i a row may have for the one-pass build (more: a second pass)
CAP = 32


@njit(**JIT, inline="always")
def _sort_row(a, s, e):
    """Insertion sort of a[s:e] (rows are short)."""
    for k in range(s + 1, e):
        v = a[k]
        b = k - 1
        while b >= s and a[b] > v:
            a[b + 1] = a[b]
            b -= 1
        a[b + 1] = v


@njit(**JIT_PAR)
def _copy_rows(first, row_start, pj):
    for i in prange(row_start.shape[0] - 1):
        s = row_start[i]
        for k in range(row_start[i + 1] - s):
            pj[s + k] = first[i, k]
        _sort_row(pj, s, row_start[i + 1])


@njit(**JIT_PAR)
def _pairs_pass(x, rad, body, period, skin, origin, ncell, cell_start, cell_members, cell_of,
                row_count, out_j, row_start, fill, first):
    """fill=False: count the neighbours j > i of each row and write the first ``CAP`` of them
    to first[i]; fill=True: write them all at row_start[i] in out_j (rows then sorted)."""
    n = x.shape[0]
    sx = _stencil(ncell[0], period[0] > 0.0)
    sy = _stencil(ncell[1], period[1] > 0.0)
    sz = _stencil(ncell[2], period[2] > 0.0)
    for i in prange(n):
        c = cell_of[i]
        iz = c % ncell[2]
        iy = (c // ncell[2]) % ncell[1]
        ix = c // (ncell[1] * ncell[2])
        xi = x[i, 0]
        yi = x[i, 1]
        zi = x[i, 2]
        ri = rad[i]
        bi = body[i]
        cnt = 0
        pos = row_start[i] if fill else 0
        for ox in sx:
            jx = ix + ox
            if period[0] > 0.0:
                jx %= ncell[0]
            elif jx < 0 or jx >= ncell[0]:
                continue
            for oy in sy:
                jy = iy + oy
                if period[1] > 0.0:
                    jy %= ncell[1]
                elif jy < 0 or jy >= ncell[1]:
                    continue
                for oz in sz:
                    jz = iz + oz
                    if period[2] > 0.0:
                        jz %= ncell[2]
                    elif jz < 0 or jz >= ncell[2]:
                        continue
                    cj = (jx * ncell[1] + jy) * ncell[2] + jz
                    # a cell lists its members in ascending order: visit only j > i
                    q0 = cell_start[cj]
                    for q in range(cell_start[cj + 1] - 1, q0 - 1, -1):
                        j = cell_members[q]
                        if j <= i:
                            break
                        ju = nonneg(j)
                        if body[ju] == bi:
                            continue
                        dx = min_image(x[ju, 0] - xi, period[0])
                        dy = min_image(x[ju, 1] - yi, period[1])
                        dz = min_image(x[ju, 2] - zi, period[2])
                        cut = ri + rad[ju] + skin
                        if dx * dx + dy * dy + dz * dz < cut * cut:
                            if fill:
                                out_j[pos] = j
                                pos += 1
                            elif cnt < CAP:
                                first[i, cnt] = j
                            cnt += 1
        if fill:
            _sort_row(out_j, row_start[i], row_start[i] + cnt)
        else:
            row_count[i] = cnt


@njit(**JIT)
def build_pairs(x, rad, body, period, skin, h):
    """Verlet half list: returns (row_start (N+1,), pj (P,)) with rows sorted by j."""
    n = x.shape[0]
    nan3 = np.full(3, np.nan)
    origin, size, ncell = grid_shape(x, nan3, nan3, period, h)
    cell_start, cell_members, cell_of = bin_members(x, origin, size, ncell, period)
    row_count = np.zeros(n, dtype=np.int64)
    first = np.empty((n, CAP), dtype=np.int32)
    row_start = np.zeros(n + 1, dtype=np.int64)
    _pairs_pass(x, rad, body, period, skin, origin, ncell, cell_start, cell_members, cell_of,
                row_count, first[0], row_start, False, first)
    most = 0
    for i in range(n):
        row_start[i + 1] = row_start[i] + row_count[i]
        most = max(most, row_count[i])
    pj = np.empty(row_start[n], dtype=np.int64)
    if most <= CAP:
        _copy_rows(first, row_start, pj)
    else:
        _pairs_pass(x, rad, body, period, skin, origin, ncell, cell_start, cell_members,
                    cell_of, row_count, pj, row_start, True, first)
    return row_start, pj


@njit(**JIT_PAR)
def merge_history(old_start, old_j, old_state, old_fs, old_n, old_mr,
                  new_start, new_j, new_state, new_fs, new_n, new_mr):
    """Copy the history of pairs present in both lists (two-pointer merge per row).

    Returns the number of active old contacts that are missing from the new list
    (0 unless the skin criterion was violated).
    """
    n = new_start.shape[0] - 1
    lost = np.zeros(n, dtype=np.int64)
    roll = old_mr.shape[0] == old_fs.shape[0] and new_mr.shape[0] == new_fs.shape[0]
    for i in prange(n):
        a = old_start[i]
        a_end = old_start[i + 1] if i + 1 < old_start.shape[0] else a
        b = new_start[i]
        b_end = new_start[i + 1]
        while a < a_end and b < b_end:
            ja = old_j[a]
            jb = new_j[b]
            if ja == jb:
                new_state[b] = old_state[a]
                for d in range(3):
                    new_fs[b, d] = old_fs[a, d]
                    new_n[b, d] = old_n[a, d]
                    if roll:
                        new_mr[b, d] = old_mr[a, d]
                a += 1
                b += 1
            elif ja < jb:
                if old_state[a] != 0:
                    lost[i] += 1
                a += 1
            else:
                b += 1
        while a < a_end:
            if old_state[a] != 0:
                lost[i] += 1
            a += 1
    return lost.sum()


@njit(**JIT)
def brute_force_pairs(x, rad, body, period, skin):
    """O(N^2) reference of ``build_pairs`` (tests only): returns (i, j) arrays, i < j."""
    n = x.shape[0]
    cnt = 0
    for i in range(n):
        for j in range(i + 1, n):
            if body[i] == body[j]:
                continue
            dx = min_image(x[j, 0] - x[i, 0], period[0])
            dy = min_image(x[j, 1] - x[i, 1], period[1])
            dz = min_image(x[j, 2] - x[i, 2], period[2])
            cut = rad[i] + rad[j] + skin
            if dx * dx + dy * dy + dz * dz < cut * cut:
                cnt += 1
    pi = np.empty(cnt, dtype=np.int64)
    pj = np.empty(cnt, dtype=np.int64)
    k = 0
    for i in range(n):
        for j in range(i + 1, n):
            if body[i] == body[j]:
                continue
            dx = min_image(x[j, 0] - x[i, 0], period[0])
            dy = min_image(x[j, 1] - x[i, 1], period[1])
            dz = min_image(x[j, 2] - x[i, 2], period[2])
            cut = rad[i] + rad[j] + skin
            if dx * dx + dy * dy + dz * dz < cut * cut:
                pi[k] = i
                pj[k] = j
                k += 1
    return pi, pj
