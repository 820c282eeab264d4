"""The *map* retargeting method: human joint rotations read in the robot's axes.

For each group of robot joints that share a human source joint (hip yaw-roll-pitch, knee,
ankle pitch-roll, shoulder pitch-roll, elbow, head pan-tilt), the rotation of the human
segment relative to its ``relative_to`` segment, measured from the neutral pose in the body
frame (X left, Y up, Z forward, see :mod:`fpca_robot.retarget.calibration`), is composed
with the rotation of the robot's neutral angles and decomposed into intrinsic Euler angles
about the group's axes, parent joint first. Each robot angle is then
``neutral + sign * scale * (angle - angle_at_neutral)``; the map data (source, axis, sign,
scale, neutral) comes from the robot config's ``[map.<convention>]`` table.

For two-axis groups the third Euler axis is chosen so the decomposition is well away from
gimbal lock at the neutral pose: a Tait-Bryan order (three distinct axes) unless the
neutral middle angle is nearer 90 deg than 0, then a proper order (first axis repeated;
the shoulder, whose neutral roll of 90 deg hangs the arm, is the case).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from fpca_robot.errors import RetargetError
from fpca_robot.motion.motion import Motion
from fpca_robot.retarget.calibration import Calibration, calibrate, segment_rotations
from fpca_robot.retarget.role_map import skeleton_joint_map
from fpca_robot.robot.config import MapEntry, RobotConfig

__all__ = ["JointGroup", "map_angles", "plan_groups"]

FloatArray = NDArray[np.float64]

_LETTERS = "XYZ"
_SINGULAR_EPS = float(np.sin(np.radians(10.0)))


@dataclass(frozen=True)
class JointGroup:
    """Robot joints driven by one human segment.

    Attributes:
        source: joint index of the human segment.
        relative_to: joint index of the segment it is measured against.
        columns: config-order indices of the robot joints, parent first.
        axes: body-frame axis index (0 X, 1 Y, 2 Z) per robot joint.
        signs: +1 / -1 per robot joint.
        scales: gain per robot joint.
        neutrals: robot angle [rad] at the human neutral pose, per robot joint.
        order: intrinsic Euler order for :mod:`scipy` (upper case, e.g. ``"YZX"``).
    """

    source: int
    relative_to: int
    columns: tuple[int, ...]
    axes: tuple[int, ...]
    signs: tuple[int, ...]
    scales: tuple[float, ...]
    neutrals: tuple[float, ...]
    order: str

    @property
    def neutral_angles(self) -> FloatArray:
        """Body-frame angles [rad] of the robot's neutral, one per robot joint."""
        return np.array([s * n for s, n in zip(self.signs, self.neutrals, strict=True)])


def _euler_order(axes: tuple[int, ...], neutral: FloatArray) -> str:
    """Intrinsic Euler order for the group's axes (see the module docstring)."""
    letters = [_LETTERS[a] for a in axes]
    rest = [c for c in _LETTERS if c not in letters]
    if len(letters) == 3:
        return "".join(letters)
    if len(letters) == 1:
        return letters[0] + "".join(rest)
    if abs(np.cos(neutral[1])) >= abs(np.sin(neutral[1])):
        return "".join(letters) + rest[0]
    return "".join(letters) + letters[0]


def plan_groups(robot: RobotConfig, motion: Motion, calib: Calibration) -> list[JointGroup]:
    """Resolve the robot's map for the calibrated skeleton against the motion's skeleton.

    The map is the robot's table for the skeleton's convention, or one read through the
    roles (:func:`fpca_robot.retarget.role_map.skeleton_joint_map`).

    Raises:
        RetargetError: a map entry names a human joint the skeleton lacks (all such
            joints are listed, with how to fix the map), or joints sharing a source
            disagree on ``relative_to`` or repeat an axis.
        ConfigError: the robot has no map for the skeleton.
    """
    skel = motion.skeleton
    convention = calib.convention
    table: Mapping[str, MapEntry] = skeleton_joint_map(robot, calib)
    missing = sorted({name for e in table.values() for name in (e.source, e.relative_to)
                      if name is not None and name not in skel.names})
    if missing:
        where = f" in {robot.source}" if robot.source else ""
        raise RetargetError(
            f"{motion.name}: robot {robot.name} map [map.{convention}]{where} names joints "
            f"the skeleton does not have: {', '.join(missing)}; skeleton joints: "
            f"{', '.join(skel.names)}. Fix the map's source/relative_to entries or add a "
            "[map.NAME] table for this skeleton")
    by_source: dict[str, list[str]] = {}
    for robot_joint in robot.joint_names:
        if robot_joint in table:
            by_source.setdefault(table[robot_joint].source, []).append(robot_joint)
    groups = []
    for source, joints in by_source.items():
        entries = [table[j] for j in joints]
        rel = {e.relative_to for e in entries}
        if len(rel) != 1:
            raise RetargetError(f"map [map.{convention}]: robot joints {', '.join(joints)} "
                                f"share source {source} but not relative_to "
                                f"({sorted(map(str, rel))})")
        axes = tuple(e.axis_index for e in entries)
        if len(set(axes)) != len(axes):
            raise RetargetError(f"map [map.{convention}]: robot joints {', '.join(joints)} "
                                f"share source {source} and repeat an axis")
        src = skel.index(source)
        rel_name = entries[0].relative_to
        rel_idx = skel.index(rel_name) if rel_name is not None else int(skel.parents[src])
        if rel_idx < 0:
            raise RetargetError(f"map [map.{convention}]: source {source} is the root; give "
                                "it a relative_to joint")
        signs = tuple(e.sign for e in entries)
        neutrals = tuple(e.neutral for e in entries)
        neutral_angles = np.array([s * n for s, n in zip(signs, neutrals, strict=True)])
        groups.append(JointGroup(
            source=src, relative_to=rel_idx,
            columns=tuple(robot.index(j) for j in joints), axes=axes, signs=signs,
            scales=tuple(e.scale for e in entries), neutrals=neutrals,
            order=_euler_order(axes, neutral_angles)))
    return groups


def _wrap(angle: FloatArray, centre: FloatArray) -> FloatArray:
    """``angle`` shifted by multiples of 2 pi into ``(centre - pi, centre + pi]``."""
    return centre + np.mod(angle - centre + np.pi, 2 * np.pi) - np.pi


def _branches(rot: FloatArray, group: JointGroup) -> tuple[FloatArray, FloatArray]:
    """The two Euler solutions [rad] of the group's rotations, each shape (T, 3).

    Both are wrapped into a window of 2 pi around the neutral angles; the first ``k``
    columns are about the group's axes, the rest about the discarded axis.
    """
    k = len(group.axes)
    full_neutral = np.zeros(3)
    full_neutral[:k] = group.neutral_angles
    r_neutral = Rotation.from_euler(group.order, full_neutral).as_matrix()
    total = rot @ r_neutral
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = Rotation.from_matrix(total).as_euler(group.order)
    proper = group.order[0] == group.order[2]
    b = a.copy()
    b[:, 0] += np.pi
    b[:, 1] = -a[:, 1] if proper else np.pi - a[:, 1]
    b[:, 2] += np.pi
    return _wrap(a, full_neutral), _wrap(b, full_neutral)


def _to_robot(angles: FloatArray, group: JointGroup) -> FloatArray:
    """Robot angles [rad] (T, k) of body-frame Euler angles (T, 3)."""
    k = len(group.axes)
    neutral = group.neutral_angles
    sign = np.asarray(group.signs, dtype=np.float64)
    return np.asarray(group.neutrals) + sign * np.asarray(group.scales) * (
        angles[:, :k] - neutral)


def _choose(a: FloatArray, b: FloatArray, qa: FloatArray, qb: FloatArray,
            lower: FloatArray, upper: FloatArray, start: FloatArray) -> FloatArray:
    """Per frame, the body-frame angles (T, 3) of branch ``a`` or ``b``.

    A branch whose robot angles (``qa``, ``qb``) are outside the robot's limits costs its
    excess ten times over; otherwise the branch nearer the previous frame's wins (the
    first frame: nearer ``start``, the neutral angles), so a pass near gimbal lock does
    not flip between the branches.
    """
    excess_a = 10.0 * (np.maximum(qa - upper, 0) + np.maximum(lower - qa, 0)).sum(axis=1)
    excess_b = 10.0 * (np.maximum(qb - upper, 0) + np.maximum(lower - qb, 0)).sum(axis=1)
    n = a.shape[0]
    if n == 0:
        return a.copy()
    # cost of branch a / b at frame t after branch a / b at frame t - 1
    from_a = (excess_a[1:] + np.abs(a[1:] - a[:-1]).sum(axis=1),
              excess_b[1:] + np.abs(b[1:] - a[:-1]).sum(axis=1))
    from_b = (excess_a[1:] + np.abs(a[1:] - b[:-1]).sum(axis=1),
              excess_b[1:] + np.abs(b[1:] - b[:-1]).sum(axis=1))
    after_a = (from_a[1] < from_a[0]).tolist()
    after_b = (from_b[1] < from_b[0]).tolist()
    pick_b = [bool(excess_b[0] + np.abs(b[0] - start).sum()
                   < excess_a[0] + np.abs(a[0] - start).sum())]
    for t in range(n - 1):
        pick_b.append(after_b[t] if pick_b[-1] else after_a[t])
    return np.where(np.array(pick_b)[:, None], b, a)


def _damp_singular(angles: FloatArray, eps: float = _SINGULAR_EPS) -> FloatArray:
    """Hold the first angle of a proper Euler order near its singularity.

    With the middle angle ``b`` near 0 the first and the (discarded) third axes align, the
    first angle becomes ill-defined and would spin. Each frame moves it toward its value
    by the weight ``sin(b)^2 / (sin(b)^2 + eps^2)`` only, which follows it exactly away
    from the singularity and holds it through.
    """
    s2 = np.sin(angles[:, 1]) ** 2
    weight = (s2 / (s2 + eps * eps)).tolist()
    raw = angles[:, 0].tolist()
    first = [raw[0]]
    two_pi = 2 * np.pi
    for t in range(1, len(raw)):
        step = (raw[t] - first[-1] + np.pi) % two_pi - np.pi
        first.append(first[-1] + weight[t] * step)
    out = angles.copy()
    out[:, 0] = first
    return out


def map_angles(motion: Motion, robot: RobotConfig,
               calib: Calibration | None = None) -> tuple[FloatArray, Calibration]:
    """Robot joint angles of a human motion by the *map* method (no limits applied).

    Args:
        motion: the human motion.
        robot: the robot (its joint map for the skeleton's convention is used).
        calib: the motion's calibration, computed when ``None``.

    Returns:
        ``(q, calib)``: joint angles [rad], shape (T, J) in config order (joints without a
        map entry hold their standing angle), and the calibration used.

    Raises:
        RetargetError: unknown skeleton naming, or a map entry names a joint the skeleton
            lacks (the message lists them and says how to add a map).
    """
    calib = calibrate(motion) if calib is None else calib
    groups = plan_groups(robot, motion, calib)
    q = np.repeat(robot.standing_q()[None], motion.n_frames, axis=0)
    lower, upper = robot.position_limits()
    for group in groups:
        rot = segment_rotations(motion, calib, group.source, group.relative_to)
        a, b = _branches(rot, group)
        cols = list(group.columns)
        start = np.zeros(3)
        start[:len(cols)] = group.neutral_angles
        angles = _choose(a, b, _to_robot(a, group), _to_robot(b, group), lower[cols],
                         upper[cols], start)
        if group.order[0] == group.order[2]:
            angles = _damp_singular(angles)
        q[:, cols] = _to_robot(angles, group)
    return q, calib
