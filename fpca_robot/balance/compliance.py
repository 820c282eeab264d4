"""Servo compliance compensation: goals that make loaded position servos settle on the plan.

A position servo of stiffness ``k_p`` holding a load torque ``tau`` settles ``tau / k_p``
short of its goal; under the robot's weight a stance hip or ankle sags by a degree or two,
enough to keep the centre of mass from reaching the stance foot. The static torques the
plan needs come from the floor's force on each stance foot: the foot's share of the
weight (from where the ZMP reference lies between the feet), pushing up at that foot's
ZMP point; with the torso frame as the base, ``tau = -J^T f`` with ``J`` the point's
position Jacobian over the leg's joints (finite differences of the leg's kinematics). The
goal is then ``q + tau / k_p``. The legs' own weight and the motion's accelerations are
left out (quasi-static, light legs).

A moving servo lags too: the joint's damping ``d`` (the motor's back-EMF in the model)
asks ``d qdot`` of it, which it gives only ``d qdot / k_p`` behind its goal, a first-order
lag of ``d / k_p`` seconds (about 50 ms on the OP3), enough for a swing foot to land a
centimetre short and the pelvis to fall behind step by step. :func:`lag_offsets` leads the
goals by that lag (``q + (d / k_p) qdot``); the joint's own motion ``q`` is unchanged.

Units: angles [rad], forces [N], torques [N m], stiffness [N m/rad].
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from fpca_robot.retarget.ik import RobotLegs
from fpca_robot.retarget.legs import legs_fk

__all__ = ["compliance_offsets", "lag_offsets", "servo_stiffness"]

FloatArray = NDArray[np.float64]

_EPS = 1e-6


def servo_stiffness(legs: RobotLegs) -> FloatArray:
    """Each joint's position-servo stiffness [N m/rad] from the MJCF, shape (J,).

    A joint without a position actuator gets infinity (no compensation).
    """
    return _stiffness(legs.model, list(legs.joint_names))


def _stiffness(model: mujoco.MjModel, names: list[str]) -> FloatArray:
    out = np.full(len(names), np.inf)
    for a in range(model.nu):
        j = int(model.actuator_trnid[a, 0])
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
        if name in names and float(model.actuator_gainprm[a, 0]) > 0:
            out[names.index(name)] = float(model.actuator_gainprm[a, 0])
    return out


def compliance_offsets(legs: RobotLegs, q: FloatArray, share: dict[str, FloatArray],
                       point_local: dict[str, FloatArray], weight_n: float) -> FloatArray:
    """Goal offsets [rad], shape (T, J), that cancel the servos' sag under the weight.

    Args:
        legs: the robot's legs.
        q: the planned joint angles [rad], shape (T, J).
        share: each foot's share of the weight, ``{"l"|"r": (T,)}`` in [0, 1].
        point_local: each foot's force point from its ankle in the foot frame [m],
            ``{"l"|"r": (3,)}``.
        weight_n: the robot's weight [N].
    """
    kp = servo_stiffness(legs)
    out = np.zeros_like(q)
    for side, leg in legs.legs.items():
        cols = list(leg.columns)
        ql = q[:, cols]
        ankle, rot = legs_fk(leg, ql)
        p0 = ankle + rot @ point_local[side]
        jac = np.zeros((q.shape[0], 3, len(cols)))
        for i in range(len(cols)):
            dq = ql.copy()
            dq[:, i] += _EPS
            a, r = legs_fk(leg, dq)
            jac[:, :, i] = ((a + r @ point_local[side]) - p0) / _EPS
        force = np.zeros((q.shape[0], 3))
        force[:, 2] = share[side] * weight_n
        tau = -np.einsum("tak,ta->tk", jac, force)
        out[:, cols] = tau / kp[cols]
    return out


def lag_offsets(model: mujoco.MjModel, joint_names: list[str], q: FloatArray,
                fps: float) -> FloatArray:
    """Goal offsets [rad], shape (T, J), that cancel the servos' lag behind a moving goal.

    ``(d / k_p) qdot`` per joint, with ``d`` the joint's damping and ``k_p`` its servo
    stiffness from the MJCF, ``qdot`` by central differences (zero at the ends: the
    walk starts and ends standing still); joints without a position actuator get none.

    Args:
        model: the robot's MJCF model (joint damping, position actuators).
        joint_names: the joints of ``q``, shape (J,).
        q: joint angles [rad], shape (T, J).
        fps: sample rate [1/s].
    """
    kp = _stiffness(model, list(joint_names))
    damping = np.array([float(model.dof_damping[model.jnt_dofadr[mujoco.mj_name2id(
        model, mujoco.mjtObj.mjOBJ_JOINT, name)]]) for name in joint_names])
    lag = np.where(np.isfinite(kp), damping / kp, 0.0)
    qdot = np.zeros_like(q)
    if q.shape[0] >= 3:
        qdot[1:-1] = 0.5 * (q[2:] - q[:-2]) * fps
    return np.asarray(qdot * lag, dtype=np.float64)
