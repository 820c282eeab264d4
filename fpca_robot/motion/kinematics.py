"""Vectorised forward kinematics of a :class:`~fpca_robot.motion.motion.Motion`.

All frames are computed at once; the only Python loop is over joints (parents come before
children in a skeleton, so one pass suffices). Positions are in the file's length unit
unless a function says otherwise; :func:`to_y_up_metres` converts them to the project's
frame (metres, Y up, X left, Z forward).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.motion.motion import Motion, Skeleton

__all__ = [
    "end_site_positions",
    "global_transforms",
    "joint_positions",
    "rest_pose_positions",
    "to_y_up_metres",
    "up_index",
]

FloatArray = NDArray[np.float64]

# Z-up files are taken to face -Y with X left (Blender's front view); this proper rotation
# maps them to the project's Y-up frame: (x, y, z) -> (x, z, -y).
_Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def _needed(parents: NDArray[np.int64], joints: list[int] | None) -> list[int]:
    """The requested joints and all their ancestors, in skeleton order."""
    if joints is None:
        return list(range(len(parents)))
    need: set[int] = set()
    for j in joints:
        if not 0 <= j < len(parents):
            raise IndexError(f"joint index {j} out of range for {len(parents)} joints")
        while j >= 0 and j not in need:
            need.add(j)
            j = int(parents[j])
    return sorted(need)


def _chain(parents: NDArray[np.int64], rotations: FloatArray, translations: FloatArray,
           joints: list[int] | None = None) -> dict[int, tuple[FloatArray, FloatArray]]:
    """Global rotation (..., 3, 3) and position (..., 3) of each needed joint.

    Only ``joints`` and their ancestors are computed (all joints when ``None``). Each
    joint's frames are copied out contiguously first, which keeps the batched 3 x 3
    products fast.
    """
    out: dict[int, tuple[FloatArray, FloatArray]] = {}
    for j in _needed(parents, joints):
        local_r = np.ascontiguousarray(rotations[..., j, :, :])
        local_t = np.ascontiguousarray(translations[..., j, :])
        p = int(parents[j])
        if p < 0:
            out[j] = (local_r, local_t)
        else:
            parent_r, parent_p = out[p]
            out[j] = (parent_r @ local_r,
                      parent_p + np.einsum("...ab,...b->...a", parent_r, local_t))
    return out


def _stack(chain: dict[int, tuple[FloatArray, FloatArray]], joints: list[int],
           part: int, axis: int) -> FloatArray:
    return np.stack([chain[j][part] for j in joints], axis=axis)


def global_transforms(motion: Motion) -> tuple[FloatArray, FloatArray]:
    """World rotation and position of every joint at every frame.

    Args:
        motion: the motion.

    Returns:
        ``(R, p)``: rotations, shape (T, J, 3, 3), and positions [file units],
        shape (T, J, 3).
    """
    sk = motion.skeleton
    chain = _chain(sk.parents, motion.rotations, motion.translations)
    joints = list(range(sk.n_joints))
    return _stack(chain, joints, 0, -3), _stack(chain, joints, 1, -2)


def joint_positions(motion: Motion, joints: list[int] | None = None) -> FloatArray:
    """World positions of joints at every frame [file units].

    Args:
        motion: the motion.
        joints: joint indices to compute (with only their ancestors' work); all when
            ``None``.

    Returns:
        Positions, shape (T, J, 3), or (T, len(joints), 3) in the order given.
    """
    sk = motion.skeleton
    chain = _chain(sk.parents, motion.rotations, motion.translations, joints)
    return _stack(chain, list(range(sk.n_joints)) if joints is None else joints, 1, -2)


def end_site_positions(motion: Motion,
                       transforms: tuple[FloatArray, FloatArray] | None = None,
                       ) -> dict[int, FloatArray]:
    """World positions of the End Sites [file units].

    Args:
        motion: the motion.
        transforms: ``global_transforms(motion)`` if already computed.

    Returns:
        ``{joint index: positions, shape (T, 3)}`` for each joint that has an End Site.
    """
    glob_r, glob_p = transforms if transforms is not None else global_transforms(motion)
    return {j: glob_p[:, j] + glob_r[:, j] @ np.asarray(off, dtype=np.float64)
            for j, off in motion.skeleton.end_sites.items()}


def rest_pose_positions(skeleton: Skeleton) -> tuple[FloatArray, dict[int, FloatArray]]:
    """Joint and End Site positions with every rotation the identity [file units].

    Args:
        skeleton: the skeleton.

    Returns:
        ``(positions, end_sites)``: joint positions, shape (J, 3), and
        ``{joint index: End Site position, shape (3,)}``.
    """
    n = skeleton.n_joints
    rot = np.broadcast_to(np.eye(3), (n, 3, 3))
    chain = _chain(skeleton.parents, rot, skeleton.offsets)
    pos = _stack(chain, list(range(n)), 1, 0)
    ends = {j: pos[j] + np.asarray(off, dtype=np.float64)
            for j, off in skeleton.end_sites.items()}
    return pos, ends


def up_index(skeleton: Skeleton) -> int:
    """Index of the skeleton's up axis in file coordinates (1 for Y, 2 for Z)."""
    return 1 if skeleton.up_axis == "Y" else 2


def to_y_up_metres(points: ArrayLike, skeleton: Skeleton) -> FloatArray:
    """Express points given in a skeleton's file frame in metres, Y up.

    Args:
        points: positions [file units], shape (..., 3).
        skeleton: the skeleton whose ``unit_m`` and ``up_axis`` describe the file frame.

    Returns:
        Positions [m], shape (..., 3), in the project frame (X left, Y up, Z forward for a
        Y-up file; Z-up files are rotated by (x, y, z) -> (x, z, -y)).
    """
    pts = np.asarray(points, dtype=np.float64) * skeleton.unit_m
    if pts.shape[-1:] != (3,):
        raise ValueError(f"points have shape {pts.shape}, expected (..., 3)")
    if skeleton.up_axis == "Z":
        pts = pts @ _Z_UP_TO_Y_UP.T
    return pts
