"""Quaternion helpers for the pose features: products, log/exp maps, means.

Quaternions are ``(w, x, y, z)``, unit norm, with any leading batch shape.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["matrix_to_quat_fast", "quat_conj", "quat_exp", "quat_log", "quat_mean",
           "quat_mul"]

FloatArray = NDArray[np.float64]


def quat_mul(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Hamilton products ``a * b`` of quaternions (w, x, y, z), shape (..., 4)."""
    p, q = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    w1, x1, y1, z1 = (p[..., i] for i in range(4))
    w2, x2, y2, z2 = (q[..., i] for i in range(4))
    out = np.empty(np.broadcast_shapes(p.shape, q.shape))
    out[..., 0] = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
    out[..., 1] = w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2
    out[..., 2] = w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2
    out[..., 3] = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2
    return out


def quat_conj(q: FloatArray) -> FloatArray:
    """Conjugates (inverse rotations) of unit quaternions (w, x, y, z), shape (..., 4)."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_log(q: ArrayLike) -> FloatArray:
    """Rotation vectors [rad] of unit quaternions taken in the hemisphere ``w >= 0``.

    Args:
        q: unit quaternions (w, x, y, z), shape (..., 4).

    Returns:
        rotation vectors (axis * angle, angle in [0, pi]), shape (..., 3).
    """
    qa = np.asarray(q, dtype=np.float64)
    qa = np.where(qa[..., :1] < 0, -qa, qa)
    v = qa[..., 1:]
    n = np.sqrt(np.einsum("...i,...i->...", v, v))[..., None]
    angle = 2.0 * np.arctan2(n, qa[..., :1])
    small = n < 1e-12
    scale = np.where(small, 2.0 / np.maximum(qa[..., :1], 1e-300), angle / np.where(small, 1.0, n))
    out: FloatArray = v * scale
    return out


def quat_exp(r: ArrayLike) -> FloatArray:
    """Unit quaternions (w, x, y, z) of rotation vectors [rad], shape (..., 3) -> (..., 4)."""
    rv = np.asarray(r, dtype=np.float64)
    angle = np.sqrt(np.einsum("...i,...i->...", rv, rv))[..., None]
    half_sinc = 0.5 * np.sinc(angle / (2.0 * np.pi))  # sin(angle / 2) / angle
    return np.concatenate([np.cos(0.5 * angle), rv * half_sinc], axis=-1)


def quat_mean(q: FloatArray) -> FloatArray:
    """Chordal mean of unit quaternions (N, 4): top eigenvector of sum q q^T, w >= 0."""
    scatter = q.T @ q
    _, vecs = np.linalg.eigh(scatter)
    mean: FloatArray = vecs[:, -1]
    return -mean if mean[0] < 0 else mean


def matrix_to_quat_fast(R: FloatArray) -> FloatArray:
    """Quaternions (w >= 0) of rotation matrices (..., 3, 3).

    Shepperd's method: the trace formula where ``w > 1/8`` (accurate there, and most
    joint rotations are), elsewhere the formula of the largest diagonal element.
    """
    m = R.reshape(-1, 3, 3)
    w4 = 2.0 * np.sqrt(np.maximum(1.0 + m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2], 0.0))
    q = np.empty((m.shape[0], 4))
    q[:, 0] = 0.25 * w4
    inv = 1.0 / np.where(w4 > 0.5, w4, 1.0)
    q[:, 1] = (m[:, 2, 1] - m[:, 1, 2]) * inv
    q[:, 2] = (m[:, 0, 2] - m[:, 2, 0]) * inv
    q[:, 3] = (m[:, 1, 0] - m[:, 0, 1]) * inv
    low = np.flatnonzero(w4 <= 0.5)
    if low.size:
        q[low] = _by_diagonal(m[low])
    return q.reshape(R.shape[:-2] + (4,))


def _by_diagonal(m: FloatArray) -> FloatArray:
    """Quaternions (w >= 0) of rotations (k, 3, 3) from their largest diagonal element."""
    d = np.stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=1)
    i = np.argmax(d, axis=1)
    j, k = (i + 1) % 3, (i + 2) % 3
    r = np.arange(m.shape[0])
    s = 2.0 * np.sqrt(np.maximum(1.0 + d[r, i] - d[r, j] - d[r, k], 1e-300))  # 4 |q_i|
    q = np.empty((m.shape[0], 4))
    q[r, 1 + i] = 0.25 * s
    q[:, 0] = (m[r, k, j] - m[r, j, k]) / s
    q[r, 1 + j] = (m[r, j, i] + m[r, i, j]) / s
    q[r, 1 + k] = (m[r, k, i] + m[r, i, k]) / s
    out: FloatArray = np.where(q[:, :1] < 0, -q, q)
    return out
