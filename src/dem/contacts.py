"""Snapshot of the active contacts (sphere-sphere and sphere-wall) for measurements.

Sign conventions: for a pair (i, j) the normal n points from member i to member j
and ``force`` is the force on j (i receives -force).  For wall contacts the normal
points from the wall into the sphere and ``force`` is the force on the sphere.
Contact points are global coordinates (not wrapped into the periodic cell).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class ContactSet:
    i: np.ndarray  # (P,) member ids
    j: np.ndarray  # (P,)
    normal: np.ndarray  # (P, 3)
    overlap: np.ndarray  # (P,) m
    fn: np.ndarray  # (P,) |F_n|, N
    force: np.ndarray  # (P, 3) force on j, N
    point: np.ndarray  # (P, 3)
    moment: np.ndarray  # (P, 3) rolling moment on j (zeros without rolling), N m
    w_member: np.ndarray  # (Q,) member ids of wall contacts
    w_wall: np.ndarray  # (Q,) wall ids
    w_normal: np.ndarray  # (Q, 3)
    w_overlap: np.ndarray  # (Q,)
    w_force: np.ndarray  # (Q, 3) force on the sphere
    w_point: np.ndarray  # (Q, 3)
    w_moment: np.ndarray  # (Q, 3) rolling moment on the sphere

    @property
    def w_fn(self) -> np.ndarray:
        return np.einsum("qi,qi->q", self.w_force, self.w_normal)


def collect(system) -> ContactSet:
    from .kernels.diagnostics import active_pairs

    s = system
    P, M, C = s.P, s.M, s.C
    i, j, n, U, fn, fs, cp = active_pairs(P.row_start, P.pj, P.state, P.fs, M.x, M.rad, M.mat, C.E,
                                          C.nu, s.S.period, C.stiff_mode, C.kn, C.ks)
    force = fn[:, None] * n + fs
    if P.mr.shape[0] == P.fs.shape[0] and len(P.mr):
        mom = P.mr[P.state != 0]
    else:
        mom = np.zeros_like(force)
    WR = s.WR
    rows, slots = np.nonzero(WR.key >= 0)
    members = WR.rows[rows]
    rec = WR.rec[rows, slots]
    wall = s.G.feat_wall[WR.key[rows, slots]]
    wn = rec[:, 3:6]
    wU = rec[:, 15]
    wF = rec[:, 12:15]
    wM = rec[:, 6:9]
    wpt = M.x[members] - (M.rad[members] - 0.5 * wU)[:, None] * wn
    return ContactSet(i, j, n, U, fn, force, cp, mom, members, wall, wn, wU, wF, wpt, wM)
