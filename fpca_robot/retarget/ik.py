"""The *ik* retargeting method: the robot's feet follow the human's, scaled.

Each foot's target, relative to the pelvis (which is held at the origin; the root path is
carried separately, see :mod:`fpca_robot.retarget.root`), is the human ankle relative to
the human hip in the body frame, scaled by the ratio of robot to human leg length and
added to the robot's hip point; its orientation is the human foot's relative to the
pelvis, from the neutral pose. Inverse kinematics on the robot's MJCF, with the joint
limits as hard constraints, starts from the *map* solution. Arms and head keep the map
angles.

Two solvers give the same answer (a test checks):

- ``"batch"`` (default): Levenberg-Marquardt on every frame at once
  (:func:`fpca_robot.retarget.legs.solve_legs`);
- ``"mink"``: mink's differential IK, one QP per iteration (solver ``daqp``) with
  ``ConfigurationLimit``, frame by frame, each frame warm-started from the previous
  frame's solution (the first from the map solution), with a weak posture task toward
  the map solution that keeps the knee branch. About 20-30 times slower; kept as the
  reference.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from fpca_robot.errors import RetargetError
from fpca_robot.motion.kinematics import global_transforms, up_index
from fpca_robot.motion.motion import Motion
from fpca_robot.retarget.calibration import BODY_TO_ROBOT, Calibration, segment_rotations
from fpca_robot.retarget.legs import LegChain, leg_chain, legs_fk, solve_legs
from fpca_robot.retarget.role_map import skeleton_joint_map
from fpca_robot.robot.config import RobotConfig

__all__ = ["BODY_TO_ROBOT", "SOLVERS", "FootTargets", "RobotLegs", "flat_foot_correction",
           "foot_errors", "foot_targets", "load_fixed_base", "robot_legs", "solve_ik"]

FloatArray = NDArray[np.float64]


SOLVERS = ("batch", "mink")


@dataclass(frozen=True, eq=False)
class RobotLegs:
    """The robot's two legs and the fixed-base model they come from.

    Attributes:
        model: the robot's MJCF compiled with its free joint removed.
        legs: ``{"l": LegChain, "r": LegChain}``.
        length_m: mean hip-to-ankle length of the two legs at the zero pose [m].
        hip_mid: midpoint of the two hip points in the torso frame [m], shape (3,).
        joint_names: the robot's joints in config order (columns of ``q``).
        foot_bodies: ``{"l"|"r": name of the foot body}``.
        mjcf: the MJCF file.
    """

    model: mujoco.MjModel
    legs: dict[str, LegChain]
    length_m: float
    hip_mid: FloatArray
    joint_names: tuple[str, ...]
    foot_bodies: dict[str, str]
    mjcf: str


def _fixed_base_spec(path: str) -> mujoco.MjSpec:
    """The MJCF at ``path`` as a spec with its free joints removed (torso fixed)."""
    from sim.errors import SimError
    from sim.model import fixed_base_spec

    try:
        return fixed_base_spec(path)
    except SimError as exc:
        raise RetargetError(f"cannot load the robot MJCF: {exc}") from None


def load_fixed_base(robot: RobotConfig) -> mujoco.MjModel:
    """The robot's MJCF compiled with its free joints removed (torso fixed).

    The model is shared (:func:`fpca_robot.robot.scene.compiled`): compiled once.

    Raises:
        RetargetError: the MJCF does not load, or its joints are not the config's.
        sim.errors.ModelMismatchError: the config's joints, ranges, axes or actuators differ
            from the MJCF's.
    """
    from fpca_robot.robot.scene import check_against_mjcf, compiled
    from sim.errors import ModelMismatchError, SimError

    path = str(robot.mjcf_path)
    try:
        check_against_mjcf(robot)
        model = compiled(path, "fixed_base")
    except ModelMismatchError:
        raise
    except SimError as exc:
        raise RetargetError(f"the robot MJCF does not compile: {exc}") from None
    joints = [model.joint(j).name for j in range(model.njnt)]
    if sorted(joints) != sorted(robot.joint_names):
        missing = [n for n in robot.joint_names if n not in joints]
        extra = [n for n in joints if n not in robot.joint_names]
        raise RetargetError(f"{path}: MJCF joints do not match robot {robot.name}: missing "
                            f"{missing}, extra {extra}")
    return model


def robot_legs(robot: RobotConfig, calib: Calibration) -> RobotLegs:
    """The two leg chains, found from the robot's joint map for the skeleton's convention.

    A leg's joints are those driven by the human hip, knee and ankle of that side; the hip
    point is where the hip joints' axes meet, the ankle point where the ankle joints' do.

    Raises:
        RetargetError: the map drives no hip or no ankle joint on a side, or the model's
            chain is not a serial chain of hinges.
    """
    model = load_fixed_base(robot)
    table = skeleton_joint_map(robot, calib)
    names = {role: calib.role_name(role) for role in calib.roles}
    lower, upper = robot.position_limits()
    legs = {}
    for side in "lr":
        def driven(role: str, side: str = side) -> tuple[str, ...]:
            return tuple(j for j in robot.joint_names
                         if j in table and table[j].source == names[f"{side}_{role}"])
        hips, knees, ankles = driven("hip"), driven("knee"), driven("ankle")
        if not hips or not ankles:
            raise RetargetError(f"robot {robot.name}: map [map.{calib.convention}] drives no "
                                f"{'hip' if not hips else 'ankle'} joint on the "
                                f"{'left' if side == 'l' else 'right'} leg; ik needs both")
        legs[side] = leg_chain(model, "left" if side == "l" else "right", robot.joint_names,
                               hips + knees + ankles, hips, ankles, lower, upper)
    length = float(np.mean([leg.length for leg in legs.values()]))
    hip_mid = 0.5 * (legs["l"].hip_point + legs["r"].hip_point)
    feet = {side: model.body(int(model.jnt_bodyid[mujoco.mj_name2id(
        model, mujoco.mjtObj.mjOBJ_JOINT, robot.joint_names[leg.columns[-1]])])).name
        for side, leg in legs.items()}
    return RobotLegs(model, legs, length, hip_mid, robot.joint_names, feet,
                     str(robot.mjcf_path))


@dataclass(frozen=True, eq=False)
class FootTargets:
    """Per foot, the ankle point and foot orientation to reach, in the torso frame.

    Attributes:
        pos: ``{"l"|"r": ankle point [m], shape (T, 3)}``.
        rot: ``{"l"|"r": foot rotation, shape (T, 3, 3)}``.
        scale: robot leg length over human leg length.
    """

    pos: dict[str, FloatArray]
    rot: dict[str, FloatArray]
    scale: float


def foot_targets(motion: Motion, calib: Calibration, legs: RobotLegs) -> FootTargets:
    """The human feet's paths relative to the pelvis, scaled to the robot's legs.

    The foot orientation is levelled (:func:`flat_foot_correction`): where the human foot
    is flat on its ground, so is the robot's sole.
    """
    skel = motion.skeleton
    glob_r, glob_p = global_transforms(motion)
    pelvis = calib.roles["pelvis"]
    f_pelvis = glob_r[:, pelvis] @ calib.segment_frames[pelvis]
    scale = legs.length_m / calib.leg_length_m
    pos, rot = {}, {}
    for side in "lr":
        hip, ankle = calib.roles[f"{side}_hip"], calib.roles[f"{side}_ankle"]
        delta = (glob_p[:, ankle] - glob_p[:, hip]) * skel.unit_m
        body = np.einsum("tba,tb->ta", f_pelvis, delta)
        pos[side] = legs.legs[side].hip_point + scale * body @ BODY_TO_ROBOT.T
        rel = segment_rotations(motion, calib, ankle, pelvis)
        level = flat_foot_correction(motion, calib, side, glob_r, glob_p)
        rot[side] = BODY_TO_ROBOT @ rel @ level @ BODY_TO_ROBOT.T
    return FootTargets(pos, rot, scale)


def flat_foot_correction(motion: Motion, calib: Calibration, side: str,
                         glob_r: FloatArray, glob_p: FloatArray,
                         tolerance_m: float = 0.01) -> FloatArray:
    """Rotation (body frame, 3 x 3) that levels a foot's segment frame when it is flat.

    The foot's segment frame is the identity in the neutral pose, which for an upright rest
    pose carries the shank's rest tilt (a few degrees of roll), so a foot flat on the floor
    need not have a level frame. The frames where the foot is flat (its ankle and toe
    joints both within ``tolerance_m`` of their lowest heights in the clip) give the
    world's up axis in the foot frame on average, ``u``; the correction is the smallest
    rotation taking the frame's up axis ``(0, 1, 0)`` to ``u``. With fewer than three flat
    frames it is the identity.

    Args:
        motion: the human motion.
        calib: its calibration.
        side: ``"l"`` or ``"r"``.
        glob_r: world rotations of the joints, shape (T, J, 3, 3).
        glob_p: world positions of the joints [file units], shape (T, J, 3).
        tolerance_m: height above the lowest that still counts as on the ground [m].
    """
    ankle, toe = calib.roles[f"{side}_ankle"], calib.roles[f"{side}_toe"]
    axis = up_index(motion.skeleton)
    unit = motion.skeleton.unit_m
    h_a = glob_p[:, ankle, axis] * unit
    h_t = glob_p[:, toe, axis] * unit
    flat = (h_a - h_a.min() < tolerance_m) & (h_t - h_t.min() < tolerance_m)
    if int(flat.sum()) < 3:
        return np.eye(3)
    frame = glob_r[flat, ankle] @ calib.segment_frames[ankle]
    u = frame[:, axis, :].mean(axis=0)
    u /= np.linalg.norm(u)
    d0 = np.array([0.0, 1.0, 0.0])
    cross = np.cross(d0, u)
    s = float(np.linalg.norm(cross))
    if s < 1e-12:
        return np.eye(3)
    return np.asarray(Rotation.from_rotvec(cross / s * np.arctan2(s, float(d0 @ u)))
                      .as_matrix())


def foot_errors(q: FloatArray, legs: RobotLegs, targets: FootTargets) -> FloatArray:
    """Ankle point distance from its target [m], shape (T, 2) (left, right)."""
    out = []
    for side in "lr":
        leg = legs.legs[side]
        ankle, _ = legs_fk(leg, q[:, list(leg.columns)])
        out.append(np.linalg.norm(ankle - targets.pos[side], axis=1))
    return np.stack(out, axis=1)


def solve_ik(q_map: FloatArray, legs: RobotLegs, targets: FootTargets,
             solver: str = "batch") -> FloatArray:
    """Leg angles that follow the targets, the other joints as in ``q_map``.

    Args:
        q_map: the map solution [rad], shape (T, J) in config order (the start).
        legs: the robot's legs.
        targets: the foot targets.
        solver: ``"batch"`` or ``"mink"`` (see the module docstring).

    Returns:
        Joint angles [rad], shape (T, J), the legs inside their position limits.
    """
    if solver not in SOLVERS:
        raise RetargetError(f"unknown ik solver {solver!r}; expected one of "
                            f"{', '.join(SOLVERS)}")
    q = np.array(q_map, dtype=np.float64)
    if solver == "mink":
        return _solve_mink(q, legs, targets)
    for side in "lr":
        leg = legs.legs[side]
        cols = list(leg.columns)
        q[:, cols] = solve_legs(leg, q[:, cols], targets.pos[side], targets.rot[side])
    return q


def _solve_mink(q: FloatArray, legs: RobotLegs, targets: FootTargets,
                iterations: int = 30, tol: float = 1e-7,
                posture_cost: float = 1e-3) -> FloatArray:
    """Frame-by-frame mink IK, warm-started from the previous frame's solution.

    A weak posture task toward the frame's map solution keeps each leg on the map's
    branch (knee forward) when a straight knee is passed; at ``posture_cost`` 1e-3 it
    moves the feet by well under a millimetre.
    """
    import mink

    spec = _fixed_base_spec(legs.mjcf)
    sites = {}
    for side, body in legs.foot_bodies.items():
        site = spec.body(body).add_site()
        site.name = f"fpca_ankle_point_{side}"
        site.pos = legs.legs[side].ankle_local.tolist()
        sites[side] = site.name
    model = spec.compile()
    adr = np.array([int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)])
                    for n in legs.joint_names])
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    torso = int(model.body_parentid[model.site_bodyid[mujoco.mj_name2id(
        model, mujoco.mjtObj.mjOBJ_SITE, sites["l"])]])
    while int(model.body_parentid[torso]) != 0:
        torso = int(model.body_parentid[torso])
    t_rot = np.array(data.xmat[torso]).reshape(3, 3)
    t_pos = np.array(data.xpos[torso])
    cfg = mink.Configuration(model)
    feet = [mink.FrameTask(sites[side], "site", position_cost=1.0, orientation_cost=0.05,
                           lm_damping=1e-6) for side in "lr"]
    posture = mink.PostureTask(model, cost=posture_cost)
    tasks = [*feet, posture]
    limits = [mink.ConfigurationLimit(model)]
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    leg_cols = np.array(sorted(c for leg in legs.legs.values() for c in leg.columns))
    out = q.copy()
    qpos = np.zeros(model.nq)

    def qpos_map(t: int) -> FloatArray:
        full = np.zeros(model.nq)
        full[adr] = q[t]
        return full

    for t in range(q.shape[0]):
        keep = qpos[adr[leg_cols]].copy() if t else q[0, leg_cols]
        qpos[adr] = q[t]
        qpos[adr[leg_cols]] = keep
        cfg.update(np.clip(qpos, lo, hi))
        posture.set_target(np.clip(qpos_map(t), lo, hi))
        for side, task in zip("lr", feet, strict=True):
            task.set_target(mink.SE3.from_rotation_and_translation(
                mink.SO3.from_matrix(t_rot @ targets.rot[side][t]),
                t_pos + t_rot @ targets.pos[side][t]))
        for _ in range(iterations):
            vel = mink.solve_ik(cfg, tasks, 1.0, "daqp", damping=1e-9, limits=limits)
            cfg.integrate_inplace(vel, 1.0)
            if float(np.abs(vel).max()) < tol:
                break
        qpos = np.clip(np.array(cfg.q), lo, hi)
        out[t] = qpos[adr]
    return out
