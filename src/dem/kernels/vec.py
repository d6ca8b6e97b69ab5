"""Scalar 3-vector and quaternion helpers for kernels (tuples of floats, no allocation).

Quaternions are (w, x, y, z); ``quat_rotate(q, v)`` maps body-frame v to global.
"""
import math

import numpy as np
from numba import njit

from . import JIT


@njit(**JIT, inline="always")
def cross(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@njit(**JIT, inline="always")
def add_load(f_buf, t_buf, c, k, fx, fy, fz, tx, ty, tz):
    """Add a force (fx, fy, fz) and a torque (tx, ty, tz) to row k of chunk c of the
    per-chunk load buffers f_buf, t_buf (nchunk, n, 3)."""
    f_buf[c, k, 0] += fx
    f_buf[c, k, 1] += fy
    f_buf[c, k, 2] += fz
    t_buf[c, k, 0] += tx
    t_buf[c, k, 1] += ty
    t_buf[c, k, 2] += tz


@njit(**JIT, inline="always")
def min_image(d, L):
    """Minimum-image component for period L (L <= 0: not periodic)."""
    if L > 0.0:
        h = 0.5 * L
        if d > h:
            d -= L
            if d > h:
                d -= L * math.floor(d / L + 0.5)
        elif d < -h:
            d += L
            if d < -h:
                d -= L * math.floor(d / L + 0.5)
    return d


@njit(**JIT, inline="always")
def inv_period(L):
    """1/L for :func:`min_image_near` (0 where L <= 0: not periodic)."""
    return 1.0 / L if L > 0.0 else 0.0


@njit(**JIT, inline="always")
def min_image_near(d, L, inv_L):
    """:func:`min_image` without branches, for |d| < 1.5 L (two positions wrapped into the
    period, clump members up to their lever outside it): d - L rint(d/L), with ``inv_L`` =
    :func:`inv_period` (L).  The value is min_image's, to the bit, for every such d but two:
    within round-off of |d| = L/2 the two may pick opposite images of a pair half a period
    apart, far out of contact either way; and d = -0.0 comes back as +0.0 (a difference of
    two coordinates is -0.0 only when one of them is stored as -0.0).  A select keeping
    -0.0 cost the 2 % gained again.
    (The contact / no-contact test over the listed pairs mispredicts at the periodic seams;
    this form took the pair kernel 1.6-3 % faster on the 10k packing, docs/engine.md.)"""
    return d - L * np.rint(d * inv_L)


@njit(**JIT, inline="always")
def nonneg(k):
    """An array index known to be >= 0, as an unsigned integer, for indices loaded from
    arrays (neighbour lists, member -> material maps).  Numba supports negative indices, so
    for a signed index it emits ``k < 0 ? k + n : k`` on every access; with an unsigned one it
    emits none.  Use it for indexing only: arithmetic mixing uint64 and int64 gives float64.
    (In the pair kernel's gather and scatter this took 8-9 % off the 10k packing's time,
    docs/engine.md, "Eighth session".)"""
    return np.uint64(k)


@njit(**JIT, inline="always")
def wrap(x, L):
    """Wrap a coordinate into [0, L) (L <= 0: unchanged).

    The in-range test first: one predictable branch for nearly every call (the periodic wrap
    was 0.08 ms of the 0.39 ms integration of 10k spheres; this path saves 0.03 ms of it,
    docs/engine.md); the values are the same for every input."""
    if L > 0.0:
        if x >= 0.0 and x < L:
            return x
        if x < 0.0:
            x += L
            if x < 0.0:
                x -= L * math.floor(x / L)
        elif x >= L:
            x -= L
            if x >= L:
                x -= L * math.floor(x / L)
        if x >= L or x < 0.0:  # round-off guard
            x = 0.0
    return x


@njit(**JIT, inline="always")
def quat_mul(aw, ax, ay, az, bw, bx, by, bz):
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


@njit(**JIT, inline="always")
def quat_rotate(qw, qx, qy, qz, vx, vy, vz):
    """R(q) v for a unit quaternion (body frame -> global)."""
    # t = 2 q_vec x v ; v' = v + w t + q_vec x t
    tx, ty, tz = cross(qx, qy, qz, vx, vy, vz)
    tx *= 2.0
    ty *= 2.0
    tz *= 2.0
    ux, uy, uz = cross(qx, qy, qz, tx, ty, tz)
    return vx + qw * tx + ux, vy + qw * ty + uy, vz + qw * tz + uz


@njit(**JIT, inline="always")
def quat_rotate_inv(qw, qx, qy, qz, vx, vy, vz):
    """R(q)^T v (global -> body frame)."""
    return quat_rotate(qw, -qx, -qy, -qz, vx, vy, vz)


@njit(**JIT, inline="always")
def quat_normalize(qw, qx, qy, qz):
    s = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    return qw * s, qx * s, qy * s, qz * s
