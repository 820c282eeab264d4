"""The built-in demo skeleton and the sole points of its feet.

21 joints in the "builtin" naming convention: metres, Y up, X left, Z forward, ZXY
rotation order, ``Hips`` with 6 channels (position and rotation) and the others with 3,
End Sites on the head, hands and toes. Adult proportions: thigh 0.43 m, shank 0.42 m,
foot 0.20 m from ankle to toe tip, pelvis width 0.18 m between the hip joints, standing
hip height 0.93 m, shoulder height 1.41 m, stature about 1.75 m. The rest pose (every
rotation the identity) stands upright with the arms hanging down along the body.
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import NDArray

from fpca_robot.motion.kinematics import global_transforms
from fpca_robot.motion.motion import Motion, Skeleton

__all__ = ["SOLE_POINTS", "STANDING_HIP_HEIGHT", "builtin_skeleton", "sole_points",
           "sole_positions"]

FloatArray = NDArray[np.float64]

# Joint name, parent name, rest offset [m] in the parent's frame.
_JOINTS: tuple[tuple[str, str, tuple[float, float, float]], ...] = (
    ("Hips", "", (0.0, 0.0, 0.0)),
    ("Spine", "Hips", (0.0, 0.10, 0.0)),
    ("Chest", "Spine", (0.0, 0.18, 0.0)),
    ("Neck", "Chest", (0.0, 0.22, 0.0)),
    ("Head", "Neck", (0.0, 0.10, 0.0)),
    ("LeftShoulder", "Chest", (0.03, 0.20, 0.0)),
    ("LeftArm", "LeftShoulder", (0.15, 0.0, 0.0)),
    ("LeftForeArm", "LeftArm", (0.0, -0.29, 0.0)),
    ("LeftHand", "LeftForeArm", (0.0, -0.25, 0.0)),
    ("RightShoulder", "Chest", (-0.03, 0.20, 0.0)),
    ("RightArm", "RightShoulder", (-0.15, 0.0, 0.0)),
    ("RightForeArm", "RightArm", (0.0, -0.29, 0.0)),
    ("RightHand", "RightForeArm", (0.0, -0.25, 0.0)),
    ("LeftUpLeg", "Hips", (0.09, 0.0, 0.0)),
    ("LeftLeg", "LeftUpLeg", (0.0, -0.43, 0.0)),
    ("LeftFoot", "LeftLeg", (0.0, -0.42, 0.0)),
    ("LeftToe", "LeftFoot", (0.0, -0.06, 0.14)),
    ("RightUpLeg", "Hips", (-0.09, 0.0, 0.0)),
    ("RightLeg", "RightUpLeg", (0.0, -0.43, 0.0)),
    ("RightFoot", "RightLeg", (0.0, -0.42, 0.0)),
    ("RightToe", "RightFoot", (0.0, -0.06, 0.14)),
)
_END_SITES = {"Head": (0.0, 0.18, 0.0), "LeftHand": (0.0, -0.18, 0.0),
              "RightHand": (0.0, -0.18, 0.0), "LeftToe": (0.0, 0.0, 0.06),
              "RightToe": (0.0, 0.0, 0.06)}
STANDING_HIP_HEIGHT = 0.93
"""Height of the ``Hips`` joint above the ground when standing in the rest pose [m]."""

SOLE_POINTS: dict[str, tuple[str, tuple[float, float, float]]] = {
    "heel": ("Foot", (0.0, -0.08, -0.05)),
    "ball": ("Toe", (0.0, -0.02, 0.0)),
    "tip": ("Toe", (0.0, -0.008, 0.06)),
}
"""Points of the shoe sole, as (segment, offset [m] in its frame); they are at height 0 in
the rest pose. The segment is ``Left<segment>`` or ``Right<segment>``."""


@functools.lru_cache(maxsize=1)
def builtin_skeleton() -> Skeleton:
    """The built-in 21-joint skeleton ("builtin" convention, metres, Y up, ZXY)."""
    names = tuple(j[0] for j in _JOINTS)
    parents = np.array([names.index(p) if p else -1 for _, p, _ in _JOINTS])
    offsets = np.array([off for _, _, off in _JOINTS], dtype=np.float64)
    rot = ("Zrotation", "Xrotation", "Yrotation")
    layout = tuple((("Xposition", "Yposition", "Zposition") + rot) if p < 0 else rot
                   for p in parents)
    return Skeleton(names=names, parents=parents, offsets=offsets,
                    rotation_orders=("ZXY",) * len(names),
                    position_channels=tuple("XYZ" if p < 0 else "" for p in parents),
                    channel_layout=layout,
                    end_sites={names.index(k): np.array(v) for k, v in _END_SITES.items()},
                    up_axis="Y", unit_m=1.0)


def sole_points(glob_r: FloatArray, glob_p: FloatArray) -> FloatArray:
    """Sole points from global joint transforms of a builtin-skeleton motion.

    Args:
        glob_r: global joint rotations, shape (T, J, 3, 3).
        glob_p: global joint positions [m], shape (T, J, 3).

    Returns:
        Positions [m], shape (T, 2, 3, 3): frame, foot (left, right), point (heel, ball,
        tip), xyz.
    """
    names = builtin_skeleton().names
    feet = []
    for side in ("Left", "Right"):
        pts = []
        for segment, offset in SOLE_POINTS.values():
            j = names.index(side + segment)
            pts.append(glob_p[:, j] + glob_r[:, j] @ np.asarray(offset))
        feet.append(np.stack(pts, axis=1))
    return np.stack(feet, axis=1)


def sole_positions(motion: Motion) -> FloatArray:
    """World positions of the :data:`SOLE_POINTS` of both feet of a builtin-skeleton motion.

    Args:
        motion: a motion on :func:`builtin_skeleton` (or one with the same joint names).

    Returns:
        Positions [m], shape (T, 2, 3, 3): frame, foot (left, right), point (heel, ball,
        tip), xyz.
    """
    return sole_points(*global_transforms(motion))
