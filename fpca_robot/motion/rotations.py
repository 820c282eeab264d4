"""Vectorised rotation helpers: Euler angles, matrices, quaternions, rotation vectors.

Conventions:

- Euler angles follow BVH: an order such as ``"ZXY"`` is *intrinsic*, so
  ``euler_to_matrix(a, "ZXY") == Rz(a[..., 0]) @ Rx(a[..., 1]) @ Ry(a[..., 2])``, with the
  angles in degrees, listed in the order's letters.
- Quaternions are ``(w, x, y, z)``, unit norm.
- Rotation vectors (``log_map``) are axis * angle [rad], angle in [0, pi].

Every function takes arrays with any leading batch shape.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from scipy.spatial.transform import Rotation

__all__ = [
    "axis_rotation",
    "euler_to_matrix",
    "exp_map",
    "log_map",
    "matrix_to_euler",
    "matrix_to_quat",
    "quat_continuity",
    "quat_to_matrix",
]

FloatArray = NDArray[np.float64]

_AXES = {"X": 0, "Y": 1, "Z": 2}
_GIMBAL_EPS = 1e-10


def _check_order(order: str) -> tuple[int, int, int]:
    """Axis indices of a Tait-Bryan order such as ``"ZXY"``; raises ValueError otherwise."""
    letters = order.upper()
    if len(letters) != 3 or set(letters) != {"X", "Y", "Z"}:
        raise ValueError(f"rotation order {order!r}: expected a permutation of 'XYZ'")
    return _AXES[letters[0]], _AXES[letters[1]], _AXES[letters[2]]


def axis_rotation(angle_rad: ArrayLike, axis: int) -> FloatArray:
    """Rotation matrices about one coordinate axis.

    Args:
        angle_rad: angles [rad], any shape S.
        axis: 0 (X), 1 (Y) or 2 (Z).

    Returns:
        Rotation matrices, shape S + (3, 3).
    """
    a = np.asarray(angle_rad, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (3, 3))
    i, j = (axis + 1) % 3, (axis + 2) % 3
    out[..., axis, axis] = 1.0
    out[..., i, i] = c
    out[..., j, j] = c
    out[..., i, j] = -s
    out[..., j, i] = s
    return out


def euler_to_matrix(angles_deg: ArrayLike, order: str) -> FloatArray:
    """Rotation matrices from intrinsic Euler angles (BVH convention).

    Args:
        angles_deg: angles [deg], shape (..., 3), in the order's letters.
        order: e.g. ``"ZXY"``: ``R = Rz(a[..., 0]) @ Rx(a[..., 1]) @ Ry(a[..., 2])``.

    Returns:
        Rotation matrices, shape (..., 3, 3).
    """
    axes = _check_order(order)
    half = np.radians(np.asarray(angles_deg, dtype=np.float64)) * 0.5
    if half.shape[-1:] != (3,):
        raise ValueError(f"Euler angles have shape {half.shape}, expected (..., 3)")
    # Compose the three axis quaternions (w, v): cheap elementwise work on any batch.
    c, s = np.cos(half), np.sin(half)
    w = c[..., 0]
    v = [np.zeros_like(w) for _ in range(3)]
    v[axes[0]] = s[..., 0]
    for k in (1, 2):
        cw, sw, ax = c[..., k], s[..., k], axes[k]
        # (w, v) * (cw, sw e_ax) = (w cw - sw v_ax, cw v + w sw e_ax + sw (v x e_ax))
        nxt, prv = (ax + 1) % 3, (ax + 2) % 3
        new_w = w * cw - sw * v[ax]
        new_v = [vi * cw for vi in v]
        new_v[ax] = new_v[ax] + w * sw
        new_v[nxt] = new_v[nxt] + sw * v[prv]
        new_v[prv] = new_v[prv] - sw * v[nxt]
        w, v = new_w, new_v
    return _unit_quat_to_matrix(w, v[0], v[1], v[2])


def matrix_to_euler(R: ArrayLike, order: str) -> FloatArray:
    """Intrinsic Euler angles of rotation matrices; inverse of :func:`euler_to_matrix`.

    The middle angle is in [-90, 90] deg, the others in (-180, 180]. At gimbal lock
    (middle angle +-90 deg) the last angle is set to 0 and the first takes the whole
    remaining rotation, so ``euler_to_matrix(matrix_to_euler(R))`` still equals ``R``.

    Args:
        R: rotation matrices, shape (..., 3, 3).
        order: e.g. ``"ZXY"``.

    Returns:
        Angles [deg], shape (..., 3), in the order's letters.
    """
    i, j, k = _check_order(order)
    m = np.asarray(R, dtype=np.float64)
    if m.shape[-2:] != (3, 3):
        raise ValueError(f"rotation matrices have shape {m.shape}, expected (..., 3, 3)")
    e = 1.0 if (j - i) % 3 == 1 else -1.0
    cos_b = np.hypot(m[..., i, i], m[..., i, j])
    b = np.arctan2(e * m[..., i, k], cos_b)
    a = np.arctan2(-e * m[..., j, k], m[..., k, k])
    c = np.arctan2(-e * m[..., i, j], m[..., i, i])
    lock = cos_b < _GIMBAL_EPS
    if np.any(lock):
        a = np.where(lock, np.arctan2(e * m[..., k, j], m[..., j, j]), a)
        c = np.where(lock, 0.0, c)
    return np.degrees(np.stack([a, b, c], axis=-1))


def _as_rotation(R: FloatArray) -> tuple[Rotation, tuple[int, ...]]:
    """A flat scipy Rotation of matrices (..., 3, 3) and their batch shape.

    scipy is imported here, not at module level, so that BVH reading stays light.
    """
    from scipy.spatial.transform import Rotation
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"rotation matrices have shape {R.shape}, expected (..., 3, 3)")
    batch = R.shape[:-2]
    return Rotation.from_matrix(R.reshape(-1, 3, 3)), batch


def matrix_to_quat(R: ArrayLike) -> FloatArray:
    """Unit quaternions (w, x, y, z) of rotation matrices, with w >= 0.

    Args:
        R: rotation matrices, shape (..., 3, 3).

    Returns:
        Quaternions, shape (..., 4).
    """
    m = np.asarray(R, dtype=np.float64)
    if m.size == 0:
        return np.zeros(m.shape[:-2] + (4,))
    rot, batch = _as_rotation(m)
    xyzw = rot.as_quat(canonical=True)
    return np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1).reshape(batch + (4,))


def quat_to_matrix(q: ArrayLike) -> FloatArray:
    """Rotation matrices of quaternions (w, x, y, z); the quaternions are normalised first.

    Args:
        q: quaternions, shape (..., 4), non-zero.

    Returns:
        Rotation matrices, shape (..., 3, 3).
    """
    qa = np.asarray(q, dtype=np.float64)
    if qa.shape[-1:] != (4,):
        raise ValueError(f"quaternions have shape {qa.shape}, expected (..., 4)")
    norm = np.linalg.norm(qa, axis=-1, keepdims=True)
    if np.any(norm == 0):
        raise ValueError("a quaternion is zero; cannot convert it to a rotation")
    w, x, y, z = np.moveaxis(qa / norm, -1, 0)
    return _unit_quat_to_matrix(w, x, y, z)


def _unit_quat_to_matrix(w: FloatArray, x: FloatArray, y: FloatArray,
                         z: FloatArray) -> FloatArray:
    """Rotation matrices (..., 3, 3) of unit quaternion components, each shape (...)."""
    out = np.empty(np.shape(w) + (3, 3))
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    out[..., 0, 0] = 1 - 2 * (yy + zz)
    out[..., 0, 1] = 2 * (xy - wz)
    out[..., 0, 2] = 2 * (xz + wy)
    out[..., 1, 0] = 2 * (xy + wz)
    out[..., 1, 1] = 1 - 2 * (xx + zz)
    out[..., 1, 2] = 2 * (yz - wx)
    out[..., 2, 0] = 2 * (xz - wy)
    out[..., 2, 1] = 2 * (yz + wx)
    out[..., 2, 2] = 1 - 2 * (xx + yy)
    return out


def log_map(R: ArrayLike) -> FloatArray:
    """Rotation vectors (axis * angle [rad], angle in [0, pi]) of rotation matrices.

    Args:
        R: rotation matrices, shape (..., 3, 3).

    Returns:
        Rotation vectors [rad], shape (..., 3).
    """
    m = np.asarray(R, dtype=np.float64)
    if m.size == 0:
        return np.zeros(m.shape[:-2] + (3,))
    rot, batch = _as_rotation(m)
    return np.asarray(rot.as_rotvec(), dtype=np.float64).reshape(batch + (3,))


def exp_map(rotvec: ArrayLike) -> FloatArray:
    """Rotation matrices of rotation vectors; inverse of :func:`log_map`.

    Args:
        rotvec: rotation vectors [rad], shape (..., 3).

    Returns:
        Rotation matrices, shape (..., 3, 3).
    """
    v = np.asarray(rotvec, dtype=np.float64)
    if v.shape[-1:] != (3,):
        raise ValueError(f"rotation vectors have shape {v.shape}, expected (..., 3)")
    if v.size == 0:
        return np.zeros(v.shape[:-1] + (3, 3))
    from scipy.spatial.transform import Rotation

    mats = Rotation.from_rotvec(v.reshape(-1, 3)).as_matrix()
    return np.asarray(mats, dtype=np.float64).reshape(v.shape[:-1] + (3, 3))


def quat_continuity(q: ArrayLike) -> FloatArray:
    """Flip quaternion signs along time so consecutive ones have a non-negative dot product.

    ``q`` and ``-q`` are the same rotation; a curve that jumps between them fakes a
    discontinuity. The first frame keeps its sign.

    Args:
        q: quaternions (w, x, y, z), shape (T, ..., 4), time on the first axis.

    Returns:
        Quaternions of the same shape and rotations, continuous in sign.
    """
    qa = np.asarray(q, dtype=np.float64)
    if qa.ndim < 2 or qa.shape[-1] != 4:
        raise ValueError(f"quaternions have shape {qa.shape}, expected (T, ..., 4)")
    if qa.shape[0] < 2:
        return qa.copy()
    dots = np.sum(qa[1:] * qa[:-1], axis=-1)
    steps = np.where(dots < 0, -1.0, 1.0)
    signs: FloatArray = np.concatenate([np.ones((1,) + steps.shape[1:]),
                                        np.cumprod(steps, axis=0)])
    return np.asarray(qa * signs[..., None], dtype=np.float64)
