"""Rolling contact: how far a foot joint travels while its foot rolls on the ground.

A foot that rolls without slipping, on its heel at touch-down and over the ball of the
foot at push-off, keeps a material point of its sole still at each instant: the point
touching the ground. A joint above that point is not still: with the foot turning by the
rotation vector ``w`` over a frame, the joint moves by ``w x (r up)`` horizontally, ``r``
its height above the ground (for a foot pitching forward about its ball, the ball's joint
advances by ``r`` times the pitch angle, like the hub of a wheel). Only the height of the
joint over the contact matters for the horizontal motion, not where along the sole the
contact is; a turn about the vertical axis is taken about the point under the joint.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["rolling_steps", "rotation_increments"]

FloatArray = NDArray[np.float64]


def rotation_increments(rotations: ArrayLike) -> FloatArray:
    """Rotation vectors of the frame-to-frame turns of orientations, in world axes.

    Args:
        rotations: orientations (local to world), shape (T, ..., 3, 3).

    Returns:
        Rotation vectors ``log(R[t+1] R[t]^T)`` [rad], shape (T-1, ..., 3).
    """
    r = np.asarray(rotations, dtype=np.float64)
    d = np.einsum("...ij,...kj->...ik", r[1:], r[:-1])
    vee = 0.5 * np.stack([d[..., 2, 1] - d[..., 1, 2], d[..., 0, 2] - d[..., 2, 0],
                          d[..., 1, 0] - d[..., 0, 1]], axis=-1)
    s = np.linalg.norm(vee, axis=-1, keepdims=True)
    c = 0.5 * (np.trace(d, axis1=-2, axis2=-1)[..., None] - 1.0)
    angle = np.arctan2(s, c)
    scale = np.where(s > 1e-12, angle / np.maximum(s, 1e-12), 1.0)
    return np.asarray(vee * scale, dtype=np.float64)


def rolling_steps(rotations: ArrayLike, heights: ArrayLike, up: int) -> FloatArray:
    """World displacement, per frame step, of a joint rolling on the ground below it.

    Args:
        rotations: orientations of the rolling body (the foot), shape (T, F, 3, 3).
        heights: height of the joint above the ground at each step [m], shape (T-1, F).
        up: index of the vertical axis.

    Returns:
        Displacements [m], shape (T-1, F, 3), horizontal (zero along ``up``).
    """
    rv = rotation_increments(rotations)
    e_up = np.zeros(3)
    e_up[up] = 1.0
    h = np.asarray(heights, dtype=np.float64)
    return np.asarray(np.cross(rv, e_up) * h[..., None], dtype=np.float64)
