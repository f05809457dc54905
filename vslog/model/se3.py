"""Rigid-body helpers: skew matrices, homogeneous transforms and the SE(3) exponential.

Transforms are named by their frames: ``a_T_b`` is the pose of frame b in frame a (it maps
coordinates in b to coordinates in a). Everything broadcasts over leading batch dimensions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def skew(w: np.ndarray) -> np.ndarray:
    """``[w]x`` with ``[w]x p = w x p``; (..., 3) -> (..., 3, 3)."""
    w = np.asarray(w, dtype=float)
    S = np.zeros(w.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -w[..., 2], w[..., 1]
    S[..., 1, 0], S[..., 1, 2] = w[..., 2], -w[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -w[..., 1], w[..., 0]
    return S


def make_transform(R: np.ndarray | None = None, t: np.ndarray | None = None) -> np.ndarray:
    """Homogeneous 4x4 transform from a rotation (default identity) and a translation (default 0)."""
    R = np.eye(3) if R is None else np.asarray(R, dtype=float)
    t = np.zeros(3) if t is None else np.asarray(t, dtype=float)
    # one transform (the loop's /tf, every step): no batch shape to broadcast
    batch = () if R.ndim == 2 and t.ndim == 1 else np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    T = np.zeros(batch + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def translation(x: float, y: float, z: float) -> np.ndarray:
    """``Trans(x, y, z)``."""
    return make_transform(t=np.array([x, y, z], dtype=float))


def invert(a_T_b: np.ndarray) -> np.ndarray:
    """``b_T_a`` from ``a_T_b`` (closed form, no general inverse)."""
    R = a_T_b[..., :3, :3]
    t = a_T_b[..., :3, 3]
    Rt = R.swapaxes(-1, -2)  # the method: np.swapaxes without its dispatch (/tf inverts a pose every step)
    return make_transform(Rt, -np.einsum("...ij,...j->...i", Rt, t))


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion in (x, y, z, w) order (scalar last, as ROS and Foxglove
    write it); (..., 4) -> (..., 3, 3). ``q`` need not be unit: it is normalised (a zero
    quaternion gives the identity)."""
    q = np.asarray(q, dtype=float)
    nq = np.sum(q * q, axis=-1, keepdims=True)
    zero = nq < 1e-300
    q = np.where(zero, np.array([0.0, 0.0, 0.0, 1.0]), q * np.sqrt(2.0 / np.where(zero, 1.0, nq)))
    q = np.where(zero, np.array([0.0, 0.0, 0.0, np.sqrt(2.0)]), q)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 0, 2] = 1 - y * y - z * z, x * y - z * w, x * z + y * w
    R[..., 1, 0], R[..., 1, 1], R[..., 1, 2] = x * y + z * w, 1 - x * x - z * z, y * z - x * w
    R[..., 2, 0], R[..., 2, 1], R[..., 2, 2] = x * z - y * w, y * z + x * w, 1 - x * x - y * y
    return R


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion in (x, y, z, w) order (scalar last) of a rotation matrix, by Shepperd's
    method; (..., 3, 3) -> (..., 4). The symmetric matrix ``K = 4 q q^T`` (w, x, y, z order) is
    linear in ``R``; its row with the largest diagonal entry (4 w^2 = 1 + trace, 4 x^2 =
    1 + R00 - R11 - R22, ...) is ``4 q_k q``: normalised, it is ``q`` with ``q_k > 0``, stable
    everywhere. (``q`` and ``-q`` are the same rotation.)"""
    R = np.asarray(R, dtype=float)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    t = m00 + m11 + m22
    a = R[..., 2, 1] - R[..., 1, 2]  # 4 w x
    b = R[..., 0, 2] - R[..., 2, 0]  # 4 w y
    c = R[..., 1, 0] - R[..., 0, 1]  # 4 w z
    d = R[..., 0, 1] + R[..., 1, 0]  # 4 x y
    e = R[..., 0, 2] + R[..., 2, 0]  # 4 x z
    f = R[..., 1, 2] + R[..., 2, 1]  # 4 y z
    K = np.stack([np.stack([1.0 + t, a, b, c], axis=-1),
                  np.stack([a, 1.0 + m00 - m11 - m22, d, e], axis=-1),
                  np.stack([b, d, 1.0 + m11 - m00 - m22, f], axis=-1),
                  np.stack([c, e, f, 1.0 + m22 - m00 - m11], axis=-1)], axis=-2)
    case = np.where(t > 0, 0, np.where((m00 > m11) & (m00 > m22), 1, np.where(m11 > m22, 2, 3)))
    row = np.take_along_axis(K, case[..., None, None], axis=-2)[..., 0, :]
    q = row[..., [1, 2, 3, 0]]
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def matrix_to_quat_one(R: Sequence[Sequence[float]]) -> tuple[float, float, float, float]:
    """:func:`matrix_to_quat` of one matrix given as rows of floats (``T.tolist()`` of a 4x4
    will do: only its upper-left 3x3 is read), in scalar arithmetic: the same operations in the
    same order (numpy's norm adds the four squares left to right), so the same bits (tested), at
    a fraction of numpy's per-call cost (the log's ``/tf``, every step)."""
    (m00, m01, m02, *_), (m10, m11, m12, *_), (m20, m21, m22, *_) = R[0], R[1], R[2]
    t = m00 + m11 + m22
    if t > 0:
        q = (m21 - m12, m02 - m20, m10 - m01, 1.0 + t)
    elif m00 > m11 and m00 > m22:
        q = (1.0 + m00 - m11 - m22, m01 + m10, m02 + m20, m21 - m12)
    elif m11 > m22:
        q = (m01 + m10, 1.0 + m11 - m00 - m22, m12 + m21, m02 - m20)
    else:
        q = (m02 + m20, m12 + m21, 1.0 + m22 - m00 - m11, m10 - m01)
    x, y, z, w = q
    n = math.sqrt(x * x + y * y + z * z + w * w)  # >= 1: the chosen diagonal entry of K is, for finite R
    return x / n, y / n, z / n, w / n


def transform_points(a_T_b: np.ndarray, p_b: np.ndarray) -> np.ndarray:
    """Points given in b, expressed in a; (..., 3) -> (..., 3)."""
    return np.einsum("...ij,...j->...i", a_T_b[..., :3, :3], p_b) + a_T_b[..., :3, 3]


def so3_exp(w: np.ndarray) -> np.ndarray:
    """Rodrigues: rotation matrix ``exp([w]x)`` of a rotation vector; (..., 3) -> (..., 3, 3)."""
    w = np.asarray(w, dtype=float)
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    K = skew(w)
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    return np.eye(3) + a * K + b * (K @ K)


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector of a rotation matrix (angle in [0, pi)); (..., 3, 3) -> (..., 3)."""
    R = np.asarray(R, dtype=float)
    cos = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    theta = np.arccos(cos)[..., None]
    v = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    small = theta < 1e-8
    s = np.where(small, 1.0, np.sin(np.where(small, 1.0, theta)))
    return np.where(small, 0.5 * v, theta / (2.0 * s) * v)


def se3_exp(twist: np.ndarray) -> np.ndarray:
    """``exp`` of a twist ``(T, W)`` held constant for unit time, as a 4x4 transform.

    With ``a_T_b`` the pose of a body frame b and ``v`` its twist expressed in b (about b's
    origin), the pose after ``dt`` is ``a_T_b @ se3_exp(v * dt)`` -- exact for constant ``v``.
    """
    twist = np.asarray(twist, dtype=float)
    rho, w = twist[..., :3], twist[..., 3:]
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    K = skew(w)
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    c = np.where(small, 1.0 / 6.0 - theta**2 / 120.0, (safe - np.sin(safe)) / safe**3)
    V = np.eye(3) + b * K + c * (K @ K)
    return make_transform(so3_exp(w), np.einsum("...ij,...j->...i", V, rho))


def se3_log(T: np.ndarray) -> np.ndarray:
    """Inverse of :func:`se3_exp`: the twist ``(T, W)`` with ``se3_exp(twist) == T``."""
    w = so3_log(T[..., :3, :3])
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    K = skew(w)
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    half = safe / 2.0
    coef = np.where(small, 1.0 / 12.0, (1.0 - half * np.cos(half) / np.sin(half)) / safe**2)
    V_inv = np.eye(3) - 0.5 * K + coef * (K @ K)
    return np.concatenate([np.einsum("...ij,...j->...i", V_inv, T[..., :3, 3]), w], -1)
