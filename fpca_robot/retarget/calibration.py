"""Calibration of a human skeleton against its neutral pose.

Retargeting compares each human segment with the robot link it drives. Both are measured
from a neutral pose in one canonical body frame (X left, Y up, Z forward):

- the human's **neutral pose**: standing, legs straight down, arms hanging, head up;
- the **rest pose** of a BVH skeleton: its rotations all zero (the offsets alone). Most
  rigs (the built-in one, CMU) rest upright, so the rest pose is the neutral pose up to
  small differences of bone direction. Rigs with joint orientations baked into the
  rotations (Bandai-Namco's, Maya-style: every bone along its joint's X axis) rest in a
  folded, non-upright pose; their rest local rotations are then taken as the clip's mean
  local rotation snapped to the nearest of the 24 axis-aligned rotations (the joint
  orientations of such rigs are axis-aligned), with the pelvis at its mean orientation.

From the rest pose come the body frame ``B`` (left = left hip minus right hip, up = the
file's up axis) and, per segment ``j``, a constant matrix ``A_j`` such that the segment
frame ``F_j(t) = G_j(t) @ A_j`` (``G_j`` the joint's world rotation) equals ``B`` in the
neutral pose. ``A_j = G0_j.T @ B @ S_j``: ``G0_j`` the joint's world rotation at rest and
``S_j`` the smallest rotation taking the segment's neutral direction (down for legs and
arms, up for neck and head) to its rest direction.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from fpca_robot.errors import RetargetError
from fpca_robot.motion.kinematics import global_transforms, up_index
from fpca_robot.motion.motion import Motion, Skeleton
from fpca_robot.motion.roles import detect_roles
from fpca_robot.motion.skeletons import role_indices

__all__ = ["BODY_TO_ROBOT", "Calibration", "calibrate", "segment_rotations", "upright_problem"]

FloatArray = NDArray[np.float64]

BODY_TO_ROBOT = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
"""Body frame (X left, Y up, Z forward) to robot frame (X forward, Y left, Z up)."""

# Segment -> (child role its bone points to, neutral direction in the body frame).
_DOWN = (0.0, -1.0, 0.0)
_UP = (0.0, 1.0, 0.0)
_SWING: dict[str, tuple[str, tuple[float, float, float]]] = {
    **{f"{s}_hip": (f"{s}_knee", _DOWN) for s in "lr"},
    **{f"{s}_knee": (f"{s}_ankle", _DOWN) for s in "lr"},
    **{f"{s}_shoulder": (f"{s}_elbow", _DOWN) for s in "lr"},
    **{f"{s}_elbow": (f"{s}_wrist", _DOWN) for s in "lr"},
    "neck": ("head", _UP),
}
_UPRIGHT_COS = np.cos(np.radians(40.0))
_MIN_BONE = 1e-6


@dataclass(frozen=True, eq=False)
class Calibration:
    """A skeleton's neutral-pose calibration.

    Attributes:
        convention: the skeleton's naming convention (a table of
            :mod:`fpca_robot.motion.skeletons`), or how its roles were found
            (``"pattern"``, ``"shape"``, ``"map"``: :mod:`fpca_robot.motion.roles`).
        roles: ``{role: joint index}``.
        rest_mode: ``"offsets"`` (the zero-rotation pose is upright) or ``"mean-pose"``
            (axis-aligned snap of the clip's mean local rotations).
        rest_local: rest local rotations, shape (J, 3, 3).
        rest_global: rest world rotations, shape (J, 3, 3).
        rest_positions: rest joint positions [m, file axes], shape (J, 3).
        body: the body frame at rest, columns left, up, forward in file axes, shape (3, 3).
        segment_frames: ``A_j`` per joint, shape (J, 3, 3).
        leg_length_m: mean hip-to-ankle bone length of the two legs [m].
        joint_names: the skeleton's joint names, shape (J,).
    """

    convention: str
    roles: dict[str, int]
    rest_mode: str
    rest_local: FloatArray
    rest_global: FloatArray
    rest_positions: FloatArray
    body: FloatArray
    segment_frames: FloatArray
    leg_length_m: float
    joint_names: tuple[str, ...] = ()

    def role_name(self, role: str) -> str:
        """The skeleton's joint name for ``role``."""
        return self.joint_names[self.roles[role]]


def _rest_fk(skeleton: Skeleton, local: FloatArray) -> tuple[FloatArray, FloatArray]:
    """World rotations (J, 3, 3) and positions [m] (J, 3) of the skeleton at ``local``."""
    rest = Motion(skeleton, local[None], skeleton.offsets[None], 1.0, "<rest>")
    glob_r, glob_p = global_transforms(rest)
    return glob_r[0], glob_p[0] * skeleton.unit_m


def upright_problem(skeleton: Skeleton, roles: dict[str, int], glob_p: FloatArray) -> str:
    """Why the pose ``glob_p`` (J, 3) is not upright, or ``""`` if it is.

    Upright: each leg (hip to ankle) within 40 deg of down and the neck within 40 deg of
    straight above the pelvis, along the file's up axis.
    """
    up = np.zeros(3)
    up[up_index(skeleton)] = 1.0
    checks = [("left leg", "l_hip", "l_ankle", -up), ("right leg", "r_hip", "r_ankle", -up),
              ("spine", "pelvis", "neck", up)]
    for label, a, b, want in checks:
        d = glob_p[roles[b]] - glob_p[roles[a]]
        n = float(np.linalg.norm(d))
        if n < _MIN_BONE or float(d @ want) / n < _UPRIGHT_COS:
            return f"{label} ({skeleton.names[roles[a]]} to {skeleton.names[roles[b]]}) is " \
                   f"not along the {'down' if want @ up < 0 else 'up'} axis"
    return ""


def _snapped_rest(motion: Motion, roles: dict[str, int]) -> FloatArray:
    """Rest local rotations of a rig whose zero-rotation pose is not upright.

    The joints down to the pelvis take their mean rotation. Every other joint takes an
    axis-aligned rotation: for a segment with a neutral direction (legs and arms down,
    spine, neck and head up) one that points its bone that way (within 20 deg of the best),
    and among those, or for other joints, the one nearest the clip's mean local rotation.
    """
    skel = motion.skeleton
    cube = Rotation.create_group("O")
    cube_m = cube.as_matrix()
    upper = set()
    j = roles["pelvis"]
    while j >= 0:
        upper.add(j)
        j = int(skel.parents[j])
    up = np.zeros(3)
    up[up_index(skel)] = 1.0
    wanted = {roles[r]: (roles[c], np.asarray(d) @ np.diag([0.0, 1.0, 0.0]))
              for r, (c, d) in _SWING.items()}
    for r, c in (("pelvis", "spine"), ("spine", "chest"), ("chest", "neck")):
        if roles[r] != roles[c]:
            wanted.setdefault(roles[r], (roles[c], np.asarray(_UP)))
    local = np.empty((skel.n_joints, 3, 3))
    glob = np.empty((skel.n_joints, 3, 3))
    for j in range(skel.n_joints):
        mean = Rotation.from_matrix(motion.rotations[:, j]).mean()
        p = int(skel.parents[j])
        parent = glob[p] if p >= 0 else np.eye(3)
        if j in upper:
            local[j] = mean.as_matrix()
        else:
            dist = (cube * mean.inv()).magnitude()
            if j in wanted:
                child, d = wanted[j]
                bone = _bone_in_frame(skel, j, child)
                if bone is not None:
                    target = up * float(np.sign(d[1]))
                    cos = np.einsum("ab,kbc,c->ka", parent, cube_m, bone) @ target
                    angle = np.arccos(np.clip(cos, -1.0, 1.0))
                    dist = np.where(angle <= angle.min() + np.radians(20.0), dist, np.inf)
            local[j] = cube_m[int(np.argmin(dist))]
        glob[j] = parent @ local[j]
    return local


def _bone_in_frame(skeleton: Skeleton, joint: int, child: int) -> FloatArray | None:
    """Unit direction from ``joint`` to descendant ``child`` in ``joint``'s frame at rest.

    Only the first offset along the path is in ``joint``'s frame; it is used when the
    joints in between carry no offset of their own, else ``None`` is returned.
    """
    path = []
    j = child
    while j >= 0 and j != joint:
        path.append(j)
        j = int(skeleton.parents[j])
    if j != joint or not path:
        return None
    first = path[-1]
    off = skeleton.offsets[first]
    n = float(np.linalg.norm(off))
    if n < _MIN_BONE:
        off = sum((skeleton.offsets[k] for k in path), np.zeros(3))
        n = float(np.linalg.norm(off))
        if n < _MIN_BONE:
            return None
    return np.asarray(off / n)


def _segment_swings(motion: Motion, roles: dict[str, int], glob_p: FloatArray,
                    body: FloatArray, mode: str) -> FloatArray:
    """``S_j`` per joint, shape (J, 3, 3).

    A joint with a neutral direction (legs, arms, neck; the feet of mean-pose rigs) gets
    its own swing; any other takes its parent's (a hand keeps its rest relation to the
    forearm).
    """
    skel = motion.skeleton
    own: dict[int, tuple[int, FloatArray]] = {
        roles[r]: (roles[c], np.asarray(d)) for r, (c, d) in _SWING.items()}
    if mode == "mean-pose":
        for side in "lr":
            j, toe = roles[f"{side}_ankle"], roles[f"{side}_toe"]
            length = float(np.linalg.norm(glob_p[toe] - glob_p[j])) / skel.unit_m
            if length >= _MIN_BONE:
                tilt = _foot_tilt(motion, roles, side, length)
                own[j] = (toe, np.array([0.0, -np.sin(tilt), np.cos(tilt)]))
    out = np.empty((skel.n_joints, 3, 3))
    for j in range(skel.n_joints):
        p = int(skel.parents[j])
        out[j] = out[p] if p >= 0 else np.eye(3)
        if j in own:
            child, d0 = own[j]
            bone = body.T @ (glob_p[child] - glob_p[j])
            n = float(np.linalg.norm(bone))
            if n >= _MIN_BONE:
                out[j] = _swing(d0, bone / n)
    return out


def _foot_tilt(motion: Motion, roles: dict[str, int], side: str, foot_length: float) -> float:
    """Downward tilt [rad] of the ankle-to-toe bone when the foot is flat on the ground.

    Taken as ``asin((lowest ankle height - lowest toe height) / foot length)`` over the
    clip: the foot is flat when ankle and toe are both at their lowest.
    """
    _, pos = global_transforms(motion)
    axis = up_index(motion.skeleton)
    drop = float(pos[:, roles[f"{side}_ankle"], axis].min()
                 - pos[:, roles[f"{side}_toe"], axis].min())
    return float(np.arcsin(np.clip(drop / foot_length, 0.0, 0.9)))


def _swing(d0: FloatArray, d1: FloatArray) -> FloatArray:
    """Smallest rotation taking unit vector ``d0`` to unit vector ``d1``, shape (3, 3)."""
    axis = np.cross(d0, d1)
    s = float(np.linalg.norm(axis))
    c = float(np.clip(d0 @ d1, -1.0, 1.0))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        raise RetargetError("a bone points opposite to its neutral direction at rest")
    return np.asarray(Rotation.from_rotvec(axis / s * np.arctan2(s, c)).as_matrix())


def calibrate(motion: Motion, convention: str | None = None) -> Calibration:
    """Calibrate a motion's skeleton against the human neutral pose.

    Args:
        motion: the human motion (its frames are used only for rigs whose zero-rotation
            pose is not upright).
        convention: a naming convention of :data:`fpca_robot.motion.skeletons.CONVENTIONS`;
            when ``None`` the roles are detected (map file, names, shape:
            :func:`fpca_robot.motion.roles.detect_roles`).

    Raises:
        RetargetError: the skeleton's roles cannot be found, or no upright rest pose can
            be found.
    """
    skel = motion.skeleton
    if convention is None:
        found = detect_roles(skel, motion.name, motion)
        conv, roles = found.convention, dict(found.joints)
    else:
        conv, roles = convention, role_indices(skel, convention)
    local = np.broadcast_to(np.eye(3), (skel.n_joints, 3, 3)).copy()
    glob_r, glob_p = _rest_fk(skel, local)
    mode = "offsets"
    problem = upright_problem(skel, roles, glob_p)
    if problem:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            local = _snapped_rest(motion, roles)
        glob_r, glob_p = _rest_fk(skel, local)
        mode = "mean-pose"
        second = upright_problem(skel, roles, glob_p)
        if second:
            raise RetargetError(f"{motion.name}: cannot find an upright rest pose: with zero "
                                f"rotations the {problem}; with the mean pose the {second}")
    up = np.zeros(3)
    up[up_index(skel)] = 1.0
    left = glob_p[roles["l_hip"]] - glob_p[roles["r_hip"]]
    left = left - (left @ up) * up
    if np.linalg.norm(left) < _MIN_BONE:
        raise RetargetError(f"{motion.name}: the hips coincide at rest; cannot find left")
    left /= np.linalg.norm(left)
    body = np.stack([left, up, np.cross(left, up)], axis=1)

    swings = _segment_swings(motion, roles, glob_p, body, mode)
    frames = np.einsum("jba,bc,jcd->jad", glob_r, body, swings)
    legs = [np.linalg.norm(glob_p[roles[f"{s}_knee"]] - glob_p[roles[f"{s}_hip"]])
            + np.linalg.norm(glob_p[roles[f"{s}_ankle"]] - glob_p[roles[f"{s}_knee"]])
            for s in "lr"]
    return Calibration(conv, roles, mode, local, glob_r, glob_p, body, frames,
                       float(np.mean(legs)), skel.names)


def segment_rotations(motion: Motion, calib: Calibration, source: int,
                      relative_to: int) -> FloatArray:
    """Rotation of segment ``source`` relative to ``relative_to`` from the neutral pose.

    ``M(t) = F_rel(t).T @ F_src(t)``, expressed in the body frame (X left, Y up,
    Z forward); the identity in the neutral pose.

    Args:
        motion: the human motion.
        calib: its calibration.
        source: joint index of the moving segment.
        relative_to: joint index of an ancestor (or any joint) of ``source``.

    Returns:
        Rotation matrices, shape (T, 3, 3).
    """
    g_src = _path_rotation(motion, source, relative_to)
    a_src = calib.segment_frames[source]
    a_rel = calib.segment_frames[relative_to]
    return np.einsum("ba,tbc,cd->tad", a_rel, g_src, a_src)


def _path_rotation(motion: Motion, child: int, ancestor: int) -> FloatArray:
    """``G_ancestor(t).T @ G_child(t)``, shape (T, 3, 3), without the world rotations."""
    parents = motion.skeleton.parents
    chain = []
    j = child
    while j != ancestor:
        if j < 0:
            return _world(motion, ancestor).transpose(0, 2, 1) @ _world(motion, child)
        chain.append(j)
        j = int(parents[j])
    out = np.broadcast_to(np.eye(3), (motion.n_frames, 3, 3)).copy()
    for j in reversed(chain):
        out = out @ motion.rotations[:, j]
    return out


def _world(motion: Motion, joint: int) -> FloatArray:
    """World rotation of one joint, shape (T, 3, 3)."""
    parents = motion.skeleton.parents
    out = motion.rotations[:, joint].copy()
    j = int(parents[joint])
    while j >= 0:
        out = motion.rotations[:, j] @ out
        j = int(parents[j])
    return out
