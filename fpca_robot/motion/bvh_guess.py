"""Guess a BVH file's length unit and up axis from its skeleton.

BVH stores neither. The up axis is the axis (Y or Z) along which head minus feet is
largest and positive, in the rest pose (all rotations zero) when that pose stands upright,
else in the first frame (some files, such as the Bandai ones, have a lying rest pose). The
unit is the common one that makes that head-over-feet height closest to a standing human's
(about 1.6 m from the feet to the head joint): ~160 means centimetres, ~1.6 metres, ~63
inches.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from fpca_robot.errors import RetargetError
from fpca_robot.motion.kinematics import end_site_positions, global_transforms, rest_pose_positions
from fpca_robot.motion.motion import Motion, Skeleton
from fpca_robot.motion.roles import detect_roles

__all__ = ["UNIT_CANDIDATES", "guess_unit_and_up", "head_and_feet"]

FloatArray = NDArray[np.float64]

UNIT_CANDIDATES: dict[str, float] = {
    "m": 1.0,
    "cm": 0.01,
    "mm": 0.001,
    "inch": 0.0254,
    "foot": 0.3048,
    "cmu": 0.0254 / 0.45,
}
"""Length units a BVH file may use [m per unit]; ``cmu`` is the CMU ASF unit (1/0.45 inch)."""

_HEAD_TO_FEET_M = 1.6
_UPRIGHT = 0.7


def head_and_feet(skeleton: Skeleton, motion: Motion | None = None,
                  up_axis: str | None = None) -> tuple[list[int], list[int]]:
    """Joint indices standing for the head and for the feet.

    Uses the roles the joint names give (:func:`fpca_robot.motion.roles.detect_roles`);
    otherwise, given the motion, the roles its shape gives with Y or Z (or ``up_axis``)
    up, whichever stands the head above the feet along that axis in the first frame;
    otherwise joint names that contain ``head`` and ``foot``/``ankle``/``toe``; otherwise
    the leaf farthest from the root in the rest pose (head) and the two lowest-numbered
    other leaves.
    """
    feet_roles = ("l_ankle", "r_ankle", "l_toe", "r_toe")
    try:
        roles = detect_roles(skeleton, use_shape=False)
        return [roles.index("head")], [roles.index(r) for r in feet_roles]
    except RetargetError:
        pass
    if motion is not None and motion.n_frames:
        pos0 = global_transforms(motion.slice(0, 1))[1][0]
        for axis in (up_axis,) if up_axis else ("Y", "Z"):
            try:
                found = detect_roles(replace(skeleton, up_axis=axis), motion=motion)
            except RetargetError:
                continue
            head, feet = [found.index("head")], [found.index(r) for r in feet_roles]
            if _upright_axis(_head_minus_feet(pos0, {}, head, feet)) == axis:
                return head, feet
    lower = [n.lower() for n in skeleton.names]
    head = [j for j, n in enumerate(lower) if "head" in n]
    feet = [j for j, n in enumerate(lower) if any(w in n for w in ("foot", "ankle", "toe"))]
    if head and feet:
        return head, feet
    leaves = [j for j in range(skeleton.n_joints) if not skeleton.children(j)]
    pos, _ = rest_pose_positions(skeleton)
    dist = np.linalg.norm(pos[leaves] - pos[0], axis=1)
    far = leaves[int(np.argmax(dist))]
    others = [j for j in leaves if j != far][:2] or [0]
    return [far], others


def _head_minus_feet(pos: FloatArray, ends: dict[int, FloatArray], head: list[int],
                     feet: list[int]) -> FloatArray:
    """Head position (its End Site when it has one) minus the feet's mean, shape (3,)."""
    top = np.mean([ends.get(j, pos[j]) for j in head], axis=0)
    return np.asarray(top - pos[feet].mean(axis=0), dtype=np.float64)


def _upright_axis(v: FloatArray) -> str | None:
    """``"Y"`` or ``"Z"`` if ``v`` points mostly up along that axis, else ``None``."""
    norm = float(np.linalg.norm(v))
    if norm == 0:
        return None
    axis = int(np.argmax(v))
    if axis == 0 or v[axis] < _UPRIGHT * norm:
        return None
    return "Y" if axis == 1 else "Z"


def guess_unit_and_up(motion: Motion, up_axis: str | None = None) -> tuple[float, str]:
    """Guess (metres per unit, up axis) for a motion read from a BVH file.

    Args:
        motion: the motion (its skeleton's ``unit_m`` and ``up_axis`` are ignored).
        up_axis: the up axis when the caller knows it; the unit is then measured along it.

    Returns:
        ``(unit_m, up_axis)``, ``up_axis`` in ``{"Y", "Z"}``; ``"Y"`` when no pose stands
        upright along Y or Z.
    """
    sk = motion.skeleton
    head, feet = head_and_feet(sk, motion, up_axis)
    pos, ends = rest_pose_positions(sk)
    poses = [_head_minus_feet(pos, ends, head, feet)]
    if motion.n_frames:
        first = motion.slice(0, 1)
        transforms = global_transforms(first)
        frame_ends = {j: p[0] for j, p in end_site_positions(first, transforms).items()}
        poses.append(_head_minus_feet(transforms[1][0], frame_ends, head, feet))
    up, v = None, poses[0]
    for candidate in poses:
        found = _upright_axis(candidate)
        if found is not None and (up_axis is None or found == up_axis):
            up, v = found, candidate
            break
    up = up_axis or up or "Y"
    height = float(v[1 if up == "Y" else 2])
    if not height > 0:
        height = float(np.linalg.norm(v))
    if not height > 0:
        return 1.0, up
    units = np.array(list(UNIT_CANDIDATES.values()))
    score = np.abs(np.log(height * units / _HEAD_TO_FEET_M))
    return float(units[int(np.argmin(score))]), up
