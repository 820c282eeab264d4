"""The pelvis of a skeleton and its heading-free world path (for :mod:`fpca_robot.model.features`).

The pelvis is the ``pelvis`` role of :mod:`fpca_robot.motion.skeletons`, or the root; its
heading is the direction of the clip's travel, first to last frame.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fpca_robot.motion.motion import Motion, Skeleton
from fpca_robot.motion.quaternions import matrix_to_quat_fast as _matrix_to_quat
from fpca_robot.motion.rotations import axis_rotation

__all__ = ["ancestors", "descends_from", "heading_of", "pelvis_index", "pelvis_world",
           "raw_quaternions", "up_forward", "up_forward_axes"]

FloatArray = NDArray[np.float64]


def up_forward_axes(up_axis: str) -> tuple[int, int, int]:
    """Axis indices (up, forward, left) of a world frame with ``up_axis`` "Y" or "Z"."""
    return (1, 2, 0) if up_axis == "Y" else (2, 0, 1)


def up_forward(skeleton: Skeleton) -> tuple[int, int, int]:
    """Axis indices (up, forward, left) of a skeleton's world frame."""
    return up_forward_axes(skeleton.up_axis)


def pelvis_index(skeleton: Skeleton, motion: Motion | None = None) -> int:
    """Index of the pelvis joint; the root where no pelvis is found.

    The roles come from :func:`fpca_robot.motion.roles.detect_roles`: from the names, or
    from the shape of ``motion``'s poses.
    """
    from fpca_robot.errors import RetargetError
    from fpca_robot.motion.roles import detect_roles

    try:
        return detect_roles(skeleton, motion=motion).index("pelvis")
    except RetargetError:
        return 0


def ancestors(skeleton: Skeleton, joint: int) -> list[int]:
    """Joints from the root down to ``joint`` (inclusive)."""
    chain = [joint]
    while skeleton.parents[chain[-1]] >= 0:
        chain.append(int(skeleton.parents[chain[-1]]))
    return chain[::-1]


def descends_from(skeleton: Skeleton, joint: int, ancestor: int) -> bool:
    """Whether ``ancestor`` is ``joint`` or above it in the hierarchy."""
    while joint >= 0:
        if joint == ancestor:
            return True
        joint = int(skeleton.parents[joint])
    return False


def pelvis_world(motion: Motion, pelvis: int) -> tuple[FloatArray, FloatArray]:
    """World rotation (T, 3, 3) and position (T, 3) of the pelvis."""
    chain = ancestors(motion.skeleton, pelvis)
    rot = motion.rotations[:, chain[0]]
    pos = motion.translations[:, chain[0]]
    for j in chain[1:]:
        pos = pos + np.einsum("tij,tj->ti", rot, motion.translations[:, j])
        rot = rot @ motion.rotations[:, j]
    return rot, pos


def heading_of(motion: Motion, pos: FloatArray) -> float:
    """Angle [rad] of the pelvis travel (first to last frame) from forward toward left.

    0 for a clip that travels less than 5 cm (no direction to remove).
    """
    _, fwd, left = up_forward(motion.skeleton)
    travel = pos[-1] - pos[0]
    if np.hypot(travel[fwd], travel[left]) * motion.skeleton.unit_m < 0.05:
        return 0.0
    return float(np.arctan2(travel[left], travel[fwd]))


def raw_quaternions(motion: Motion, pelvis: int,
         joints: list[int]) -> tuple[FloatArray, float, FloatArray]:
    """Quaternions, heading and root path of one motion.

    Returns:
        quaternions (T, n, 4) of ``joints`` (the pelvis heading-free in the world), the
        heading [rad] and the root path (T, 3).
    """
    rot, pos = pelvis_world(motion, pelvis)
    up = up_forward(motion.skeleton)[0]
    heading = heading_of(motion, pos)
    yaw = axis_rotation(-heading, up)
    mats = motion.rotations[:, joints].copy()
    for k, j in enumerate(joints):
        if j == pelvis:
            mats[:, k] = yaw @ rot
    root = (pos - pos[0]) @ yaw.T
    root[:, up] = pos[:, up]
    return _matrix_to_quat(mats), heading, root
