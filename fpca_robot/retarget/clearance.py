"""Keeping the robot's limbs apart: feet spread laterally, arms abducted clear of the body.

Human motion scaled onto the robot's shorter, wider-hipped body brings limbs together that
were apart on the human: the feet pass closer than the robot's ankle servos are wide, and
an arm that hangs with the elbow bent (the OP3's elbow bends toward the midline) crosses
the thigh or the hip.

- **Feet** (:func:`separate_feet`): the lateral distance between the two ankle targets in
  the torso frame is kept at least a minimum by a smooth maximum (softplus of width
  ``softness``), each foot moving out by half the deficit. The minimum, per frame
  (:func:`required_separation`), is how far the two ankles' collision geoms (ankle servo
  blocks, sole boxes), turned by the target foot orientations, reach toward each other
  from the ankle points, plus a gap.
- **Arms** (:func:`clear_arms`): per frame, the distance from each arm's collision geoms
  (upper arm, forearm) to every other robot collision geom not attached to the arm
  (torso, head, hips, thighs, shins, ankles) by ``mj_geomDistance``; where it is under
  ``margin``, the shoulder roll abducts (moves the arm out, away from the midline) by the
  least angle, found by bisection, that restores the margin. That angle is then spread in
  time by a running maximum and a running mean of the same width (``spread_s``), which
  keeps it at least the frame's need and removes steps; around the wrap for a cycle.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import maximum_filter1d, uniform_filter1d

from fpca_robot.errors import RetargetError
from fpca_robot.retarget.calibration import Calibration
from fpca_robot.retarget.ik import FootTargets, RobotLegs
from fpca_robot.retarget.legs import body_depth
from fpca_robot.retarget.role_map import skeleton_joint_map
from fpca_robot.robot.config import RobotConfig

__all__ = ["ArmClearance", "clear_arms", "foot_outline", "required_separation",
           "separate_feet"]

FloatArray = NDArray[np.float64]

FOOT_GAP_M = 0.012
"""Gap kept between the two ankles' collision geoms [m]."""


def _collides(model: mujoco.MjModel, g: int) -> bool:
    return bool(model.geom_contype[g] or model.geom_conaffinity[g])


def _subtree(model: mujoco.MjModel, body: int) -> set[int]:
    out = {body}
    for b in range(model.nbody):
        p = b
        while p > 0 and p not in out:
            p = int(model.body_parentid[p])
        if p in out:
            out.add(b)
    return out


def foot_outline(legs: RobotLegs) -> dict[str, FloatArray]:
    """Points outlining each ankle's collision geoms, in its foot frame [m].

    The corners of the collision geoms of the ankle joints' bodies (ankle servo blocks,
    sole box; a geom that is not a box counts as the box around its bounding sphere) at
    the zero pose, relative to the ankle point, in the foot body's axes.

    Returns:
        ``{"l"|"r": points, shape (P, 3)}``.
    """
    model = legs.model
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    signs = np.array([[x, y, z] for x in (-1.0, 1.0) for y in (-1.0, 1.0)
                      for z in (-1.0, 1.0)])
    out = {}
    for side in "lr":
        leg = legs.legs[side]
        first = legs.joint_names[leg.columns[-2] if len(leg.columns) >= 2 else leg.columns[-1]]
        bodies = _subtree(model, int(model.jnt_bodyid[model.joint(first).id]))
        foot = model.body(legs.foot_bodies[side]).id
        f_rot = np.array(data.xmat[foot]).reshape(3, 3)
        ankle = np.array(data.xpos[foot]) + f_rot @ leg.ankle_local
        pts = []
        for g in range(model.ngeom):
            if int(model.geom_bodyid[g]) not in bodies or not _collides(model, g):
                continue
            rot = np.array(data.geom_xmat[g]).reshape(3, 3)
            half = model.geom_size[g] if int(model.geom_type[g]) == int(
                mujoco.mjtGeom.mjGEOM_BOX) else np.full(3, model.geom_rbound[g])
            world = data.geom_xpos[g] + (signs * half) @ rot.T
            pts.append((world - ankle) @ f_rot)
        out[side] = np.concatenate(pts, axis=0) if pts else np.zeros((1, 3))
    return out


def required_separation(targets: FootTargets, outline: dict[str, FloatArray],
                        gap: float = FOOT_GAP_M, ramp: float = 0.02) -> FloatArray:
    """Least lateral distance [m] between the ankle targets, per frame, shape (T,).

    Each foot's outline, turned by its target orientation, reaches toward the other foot
    by its inner extent; the two extents plus ``gap`` keep the outlines apart where the
    feet are side by side. Where one foot is ahead of the other the requirement fades
    out: it is weighted by a smoothstep of the fore-aft overlap of the two outlines (1 at
    an overlap of ``gap`` or more, 0 once they are ``ramp`` apart fore and aft).
    """
    turned = {s: np.einsum("tab,pb->tpa", targets.rot[s], outline[s]) for s in "lr"}
    reach_l = np.maximum(-turned["l"][:, :, 1].min(axis=1), 0.0)
    reach_r = np.maximum(turned["r"][:, :, 1].max(axis=1), 0.0)
    x = {s: targets.pos[s][:, 0, None] + turned[s][:, :, 0] for s in "lr"}
    overlap = np.minimum(x["l"].max(axis=1), x["r"].max(axis=1)) - np.maximum(
        x["l"].min(axis=1), x["r"].min(axis=1))
    u = np.clip((overlap + ramp) / (gap + ramp), 0.0, 1.0)
    weight = u * u * (3.0 - 2.0 * u)
    return np.asarray(weight * (reach_l + reach_r + gap))


def separate_feet(targets: FootTargets, min_separation: float | FloatArray,
                  softness: float = 0.004) -> FootTargets:
    """Ankle targets at least ``min_separation`` apart laterally (torso Y).

    The separation ``s = y_left - y_right`` becomes ``m + w log(1 + exp((s - m) / w))``
    (``m`` the minimum, ``w`` the softness): never below ``m``, within ``w log 2`` of
    ``s`` where ``s`` is well above ``m``, smooth everywhere.

    Args:
        targets: the foot targets.
        min_separation: least lateral distance between the ankle points [m], a number
            or one per frame, shape (T,).
        softness: width of the smooth maximum [m].
    """
    pos = {s: p.copy() for s, p in targets.pos.items()}
    sep = pos["l"][:, 1] - pos["r"][:, 1]
    soft = min_separation + softness * np.logaddexp(0.0, (sep - min_separation) / softness)
    push = 0.5 * (soft - sep)
    pos["l"][:, 1] += push
    pos["r"][:, 1] -= push
    return FootTargets(pos, targets.rot, targets.scale)


@dataclass(frozen=True)
class ArmClearance:
    """What :func:`clear_arms` did.

    Attributes:
        margin_m: clearance kept between arm and body geoms [m].
        frames: per arm (``"l"``, ``"r"``), frames that needed abduction.
        max_abduction_rad: per arm, the largest abduction added [rad].
        min_distance_m: per arm, the least arm-to-body distance after [m] (capped at the
            search distance).
    """

    margin_m: float
    frames: dict[str, int]
    max_abduction_rad: dict[str, float]
    min_distance_m: dict[str, float]


def _arm_joints(robot: RobotConfig, calib: Calibration, side: str) -> tuple[str, ...]:
    table = skeleton_joint_map(robot, calib)
    sources = {calib.role_name(f"{side}_shoulder"), calib.role_name(f"{side}_elbow")}
    return tuple(j for j in robot.joint_names if j in table and table[j].source in sources)


class _ArmProbe:
    """Distances from one arm's geoms to the rest of the robot, per pose."""

    def __init__(self, model: mujoco.MjModel, arm_joints: tuple[str, ...],
                 reach: float) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.adr = np.array([model.jnt_qposadr[model.joint(j).id] for j in arm_joints])
        top = min((int(model.jnt_bodyid[model.joint(j).id]) for j in arm_joints),
                  key=lambda b: body_depth(model, b))
        arm_bodies = _subtree(model, top)
        geoms = [g for g in range(model.ngeom) if _collides(model, g)]
        parent = model.body_parentid
        self.pairs = [(a, b) for a in geoms if int(model.geom_bodyid[a]) in arm_bodies
                      for b in geoms if int(model.geom_bodyid[b]) not in arm_bodies
                      and int(parent[model.geom_bodyid[a]]) != int(model.geom_bodyid[b])
                      and int(parent[model.geom_bodyid[b]]) != int(model.geom_bodyid[a])]
        self.reach = reach

    def distance(self, qpos: FloatArray) -> float:
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        best = self.reach
        for a, b in self.pairs:
            best = min(best, float(mujoco.mj_geomDistance(self.model, self.data, a, b,
                                                          self.reach, None)))
        return best


def clear_arms(q: FloatArray, robot: RobotConfig, calib: Calibration, legs: RobotLegs,
               fps: float, *, margin: float = 0.008, spread_s: float = 0.15,
               periodic: bool = False) -> tuple[FloatArray, ArmClearance]:
    """Abduct the shoulders where an arm comes within ``margin`` of the body.

    Args:
        q: joint angles [rad], shape (T, J) in config order.
        robot: the robot (joint map, limits).
        calib: the skeleton's calibration (which human joints drive the arms).
        legs: the robot's legs (the fixed-base model).
        fps: sample rate [1/s].
        margin: clearance to keep [m].
        spread_s: width of the running maximum and mean that spread the abduction [s].
        periodic: ``q`` is one cycle.

    Returns:
        The angles with the abduction added, and an :class:`ArmClearance` report.

    Raises:
        RetargetError: an arm has no shoulder joint about the forward axis (no roll).
    """
    model = legs.model
    lower, upper = robot.position_limits()
    out = np.array(q, dtype=np.float64)
    frames, biggest, least = {}, {}, {}
    names = robot.joint_names
    jadr = np.array([model.jnt_qposadr[model.joint(n).id] for n in names])
    for side in "lr":
        joints = _arm_joints(robot, calib, side)
        if not joints:
            continue
        probe = _ArmProbe(model, joints, reach=margin * 4.0)
        roll, sign = _abduction(model, robot, joints, jadr, side)
        c = names.index(roll)
        room = upper[c] - out[:, c] if sign > 0 else out[:, c] - lower[c]
        need = np.zeros(out.shape[0])
        qpos = np.zeros(model.nq)
        for t in range(out.shape[0]):
            qpos[jadr] = out[t]
            if probe.distance(qpos) >= margin:
                continue
            lo_d, hi_d = 0.0, float(max(room[t], 0.0))
            qpos[jadr[c]] = out[t, c] + sign * hi_d
            if probe.distance(qpos) < margin:
                need[t] = hi_d
                continue
            for _ in range(10):
                mid = 0.5 * (lo_d + hi_d)
                qpos[jadr[c]] = out[t, c] + sign * mid
                if probe.distance(qpos) >= margin:
                    hi_d = mid
                else:
                    lo_d = mid
            need[t] = hi_d
        width = max(int(round(spread_s * fps)) | 1, 1)
        mode = "wrap" if periodic else "nearest"
        spread = uniform_filter1d(maximum_filter1d(need, width, mode=mode), width, mode=mode)
        spread = np.maximum(spread, need)
        out[:, c] = np.clip(out[:, c] + sign * spread, lower[c], upper[c])
        dist = []
        for t in range(out.shape[0]):
            qpos[jadr] = out[t]
            dist.append(probe.distance(qpos))
        frames[side] = int(np.count_nonzero(need > 0))
        biggest[side] = float(spread.max()) if spread.size else 0.0
        least[side] = float(min(dist)) if dist else probe.reach
    return out, ArmClearance(margin, frames, biggest, least)


def _abduction(model: mujoco.MjModel, robot: RobotConfig, joints: tuple[str, ...],
               jadr: NDArray[np.int64], side: str) -> tuple[str, float]:
    """The arm's roll joint (axis nearest the torso's forward axis) and its outward sign."""
    data = mujoco.MjData(model)
    stand = robot.standing_q()
    data.qpos[jadr] = stand
    mujoco.mj_kinematics(model, data)
    best, roll = 0.0, ""
    for j in joints:
        axis = np.array(data.xaxis[model.joint(j).id])
        if abs(axis[0]) > best:
            best, roll = abs(axis[0]), j
    if best < 0.7:
        raise RetargetError(f"robot {robot.name}: the {'left' if side == 'l' else 'right'} "
                            "arm has no shoulder joint about the forward axis to abduct")
    body = int(model.jnt_bodyid[model.joint(roll).id])
    tip = max(_subtree(model, body), key=lambda b: body_depth(model, b))
    outward = 1.0 if side == "l" else -1.0
    y0 = float(data.xpos[tip][1])
    data.qpos[jadr[robot.joint_names.index(roll)]] += 0.05
    mujoco.mj_kinematics(model, data)
    return roll, 1.0 if (float(data.xpos[tip][1]) - y0) * outward > 0 else -1.0
