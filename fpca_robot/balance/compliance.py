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

Units: angles [rad], forces [N], torques [N m], stiffness [N m/rad].
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from fpca_robot.retarget.ik import RobotLegs
from fpca_robot.retarget.legs import legs_fk

__all__ = ["compliance_offsets", "servo_stiffness"]

FloatArray = NDArray[np.float64]

_EPS = 1e-6


def servo_stiffness(legs: RobotLegs) -> FloatArray:
    """Each joint's position-servo stiffness [N m/rad] from the MJCF, shape (J,).

    A joint without a position actuator gets infinity (no compensation).
    """
    model = legs.model
    out = np.full(len(legs.joint_names), np.inf)
    for a in range(model.nu):
        j = int(model.actuator_trnid[a, 0])
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
        if name in legs.joint_names and float(model.actuator_gainprm[a, 0]) > 0:
            out[legs.joint_names.index(name)] = float(model.actuator_gainprm[a, 0])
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
