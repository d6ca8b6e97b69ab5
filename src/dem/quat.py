"""Unit quaternions on numpy arrays (the build phase and diagnostics; kernels use ``kernels.vec``).

Quaternions are (w, x, y, z) and map the body frame to the global frame: v_global = R(q) v_body.
"""
from __future__ import annotations

import numpy as np

__all__ = ["random_quaternions", "conj", "mul", "rotation_vector", "rotmat", "rotate",
           "angular_momentum"]


def random_quaternions(n, rng) -> np.ndarray:
    """n uniformly distributed unit quaternions (Shoemake 1992)."""
    u1, u2, u3 = rng.random((3, n))
    a, b = np.sqrt(1 - u1), np.sqrt(u1)
    return np.stack([a * np.sin(2 * np.pi * u2), a * np.cos(2 * np.pi * u2),
                     b * np.sin(2 * np.pi * u3), b * np.cos(2 * np.pi * u3)], axis=1)


def conj(q):
    """Conjugate (= inverse of a unit quaternion), arrays (N, 4)."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def mul(a, b) -> np.ndarray:
    """Hamilton products a b of quaternion arrays (N, 4): the rotation b, then a."""
    aw, ax, ay, az = np.asarray(a, float).T
    bw, bx, by, bz = np.asarray(b, float).T
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=1)


def rotation_vector(q) -> np.ndarray:
    """Rotation vectors (N, 3) [rad], axis times angle with the angle in [0, pi], of unit
    quaternions q (N, 4); what YADE's ``State.rot()`` returns of ``refOri^-1 ori``."""
    q = np.asarray(q, float)
    q = np.where(q[:, :1] < 0.0, -q, q)            # the same rotation, angle in [0, pi]
    s = np.linalg.norm(q[:, 1:], axis=1)
    angle = 2.0 * np.arctan2(s, q[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(s > 0.0, angle / np.where(s > 0.0, s, 1.0), 2.0)
    return scale[:, None] * q[:, 1:]


def rotmat(q):
    """Rotation matrices R(q) (N, 3, 3) of unit quaternions q (N, 4)."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def rotate(q, v):
    """R(q) v for arrays q (N,4), v (N,3)."""
    return np.einsum("nij,nj->ni", rotmat(q), v)


def angular_momentum(q, w, inertia):
    """Global angular momentum L = R diag(I) R^T w (kg m^2/s) of bodies with orientation q (N, 4),
    global angular velocity w (N, 3, rad/s) and principal moments ``inertia`` (N, 3)."""
    Rm = rotmat(q)
    wb = np.einsum("nji,nj->ni", Rm, w) * inertia
    return np.einsum("nij,nj->ni", Rm, wb)
