"""Random sequential addition of spheres (numba), the loop of :func:`dem.packing.random_spheres`.

Draws from the caller's ``numpy.random.Generator`` in the order the numpy loop it replaced
drew (three uniforms per try: numba's ``Generator.random`` reads the same bit stream), and
accepts a try by the same test, so a seed gives the same packing as before (checked equal on
the tiny, ci and quick specimens, 2026-12-25).  Placed spheres are kept in cell lists (the
cells of :func:`random_spheres`, side >= the largest diameter + gap: only the 27 cells around
a try can hold an overlapping sphere).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from . import JIT

#: ``place_spheres`` return codes (with the index into ``order`` of the sphere concerned)
PLACED, DOES_NOT_FIT, BOX_TOO_FULL = 0, 1, 2


@njit(**JIT)
def place_spheres(radii, order, lo, hi, period, origin, size, ncell, gap, max_tries, rng, pos,
                  status):
    """Place the spheres ``order[0], order[1], ...`` (radii [m]) one by one in the box: a try
    is ``a + U(0, 1)^3 (b - a)`` (``[a, b]`` = [0, period) on periodic axes, [lo + r, hi - r]
    elsewhere), accepted when its surface is at least ``gap`` from every placed sphere's
    (centre distance >= r_i + r_j + gap, minimum image on periodic axes); ``max_tries`` tries
    per sphere.

    Writes ``pos[k]`` (N, 3) of every sphere placed.  ``status`` (2,) int64: (PLACED, n) or
    (DOES_NOT_FIT | BOX_TOO_FULL, t), t the index into ``order`` of the sphere that failed.
    """
    n = order.shape[0]
    n0, n1, n2 = ncell[0], ncell[1], ncell[2]
    head = np.full(n0 * n1 * n2, -1, np.int64)
    nxt = np.full(radii.shape[0], -1, np.int64)
    a = np.empty(3)
    b = np.empty(3)
    p = np.empty(3)
    c = np.empty(3, np.int64)
    cc = np.empty(3, np.int64)
    for t in range(n):
        k = order[t]
        r = radii[k]
        for ax in range(3):
            if period[ax] > 0:
                a[ax] = 0.0
                b[ax] = period[ax]
            else:
                a[ax] = lo[ax] + r
                b[ax] = hi[ax] - r
            if b[ax] < a[ax]:
                status[0] = DOES_NOT_FIT
                status[1] = t
                return
        placed = False
        for _ in range(max_tries):
            for ax in range(3):
                p[ax] = a[ax] + rng.random() * (b[ax] - a[ax])
            for ax in range(3):
                c[ax] = int(np.floor((p[ax] - origin[ax]) / size[ax]))
            ok = True
            for dx in range(-1, 2):
                for dy in range(-1, 2):
                    for dz in range(-1, 2):
                        cc[0] = c[0] + dx
                        cc[1] = c[1] + dy
                        cc[2] = c[2] + dz
                        inside = True
                        for ax in range(3):
                            if period[ax] > 0:
                                cc[ax] = cc[ax] % ncell[ax]          # numpy's mod: >= 0
                            elif cc[ax] < 0 or cc[ax] >= ncell[ax]:
                                inside = False                       # no sphere is kept there
                        if not inside:
                            continue
                        j = head[(cc[0] * n1 + cc[1]) * n2 + cc[2]]
                        while j >= 0:
                            d2 = 0.0
                            for ax in range(3):
                                d = pos[j, ax] - p[ax]
                                if period[ax] > 0:
                                    d = d - period[ax] * np.rint(d / period[ax])
                                d2 += d * d
                            lim = r + radii[j] + gap
                            if d2 < lim * lim:
                                ok = False
                                break
                            j = nxt[j]
                        if not ok:
                            break
                    if not ok:
                        break
                if not ok:
                    break
            if ok:
                for ax in range(3):
                    pos[k, ax] = p[ax]
                    cs = min(c[ax], ncell[ax] - 1)
                    if period[ax] > 0:
                        cs = cs % ncell[ax]
                    cc[ax] = cs
                cell = (cc[0] * n1 + cc[1]) * n2 + cc[2]
                nxt[k] = head[cell]
                head[cell] = k
                placed = True
                break
        if not placed:
            status[0] = BOX_TOO_FULL
            status[1] = t
            return
    status[0] = PLACED
    status[1] = n
