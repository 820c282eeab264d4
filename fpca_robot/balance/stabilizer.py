"""Closed-loop torso stabilizer: IMU tilt and rate to corrections on the stance leg.

Pure numpy, no simulator: the same object runs in physics playback
(:func:`sim.playback.play`'s controller hook), in the servo twin and on the robot, fed
with whatever reads the IMU there.

Each cycle it reads the torso's tilt from its orientation (``up``, the world's up axis in
the torso frame: forward pitch ``theta = atan2(-up_x, up_z)``, roll
``phi = atan2(up_y, up_z)``, positive when the top leans right) and its angular rate from
the gyro (torso frame), and forms PD corrections

    d_pitch = k_p,pitch (theta - theta_ref) + k_d,pitch omega_y
    d_roll  = k_p,roll  (phi - phi_ref)     + k_d,roll  omega_x

With the foot flat, the torso's pitch relative to the foot is minus the sum of the leg's
pitch-axis joint angles, each signed by its axis' Y component (roll likewise with X), so
adding ``sign_i * w_i * d`` to joint ``i`` of the leg turns the torso back toward upright
by ``sum w_i * d``: on the ankle this shifts the centre of pressure toward the fall (the
ankle strategy), on the hip it turns the torso back (the hip strategy). Each leg's
correction is weighted by its share of the measured foot load, so a swing leg (no load)
is left alone. Every correction is clipped to ``max_correction_rad``.

Units: angles [rad], rates [rad/s], forces [N].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from fpca_robot.balance.config import StabilizerGains
from fpca_robot.errors import ConfigError
from fpca_robot.robot.config import RobotConfig

__all__ = ["LEG_ROLES", "ImuLike", "LegJoints", "Stabilizer", "op3_like_leg_joints",
           "tilt_from_quat"]

FloatArray = NDArray[np.float64]

LEG_ROLES = ("hip_pitch", "knee", "ankle_pitch", "hip_roll", "ankle_roll")
"""The stance-leg joints the stabilizer drives, by role."""


class ImuLike(Protocol):
    """An IMU reading: ``quat`` (wxyz, torso in world) and ``gyro`` (torso frame, rad/s)."""

    @property
    def quat(self) -> FloatArray:
        """Orientation ``wxyz``, shape (4,)."""
        ...

    @property
    def gyro(self) -> FloatArray:
        """Angular velocity in the torso frame [rad/s], shape (3,)."""
        ...


@dataclass(frozen=True)
class LegJoints:
    """Names of each leg's joints by role.

    Attributes:
        left: ``{role: joint name}`` for the left leg (roles of :data:`LEG_ROLES`).
        right: the same for the right leg.
    """

    left: dict[str, str]
    right: dict[str, str]


def op3_like_leg_joints(robot: RobotConfig) -> LegJoints:
    """The OP3 naming (``l_hip_pitch``, ``l_knee``, ``l_ank_pitch``, ...).

    Raises:
        ConfigError: the robot lacks one of these joints.
    """
    names = {"hip_pitch": "hip_pitch", "knee": "knee", "ankle_pitch": "ank_pitch",
             "hip_roll": "hip_roll", "ankle_roll": "ank_roll"}
    legs = {}
    for side in "lr":
        legs[side] = {role: f"{side}_{n}" for role, n in names.items()}
        missing = [j for j in legs[side].values() if j not in robot.joint_names]
        if missing:
            raise ConfigError(f"robot {robot.name}: the stabilizer needs leg joints "
                              f"{', '.join(missing)} (OP3 naming)")
    return LegJoints(legs["l"], legs["r"])


def tilt_from_quat(quat: FloatArray) -> tuple[float, float]:
    """``(pitch, roll)`` [rad] of a body from its orientation ``wxyz``.

    Pitch is positive leaning forward (+X), roll positive with the top leaning right
    (a rotation about +X).
    """
    w, x, y, z = (float(v) for v in quat)
    # the world up axis in body axes: the third row of R
    up_x = 2.0 * (x * z - w * y)
    up_y = 2.0 * (y * z + w * x)
    up_z = 1.0 - 2.0 * (x * x + y * y)
    return math.atan2(-up_x, up_z), math.atan2(up_y, up_z)


class Stabilizer:
    """The torso stabilizer for one robot (see the module docstring).

    Args:
        robot: the robot config (joint order of the goals, joint axes).
        gains: the ``[stabilizer]`` gains.
        legs: the leg joints by role; default the OP3 naming.
    """

    def __init__(self, robot: RobotConfig, gains: StabilizerGains,
                 legs: LegJoints | None = None) -> None:
        self.gains = gains
        legs = legs or op3_like_leg_joints(robot)
        weight = {"hip_pitch": gains.hip_weight, "knee": gains.knee_weight,
                  "ankle_pitch": gains.ankle_weight, "hip_roll": gains.hip_weight,
                  "ankle_roll": gains.ankle_weight}
        n = robot.n_joints
        self._pitch = np.zeros((2, n))
        self._roll = np.zeros((2, n))
        for i, side in enumerate((legs.left, legs.right)):
            for role in LEG_ROLES:
                j = robot.index(side[role])
                axis = robot.joints[j].axis
                if role in ("hip_roll", "ankle_roll"):
                    self._roll[i, j] = weight[role] * float(np.sign(axis[0]))
                else:
                    self._pitch[i, j] = weight[role] * float(np.sign(axis[1]))
        self._lower, self._upper = robot.position_limits()
        self.reference = (0.0, 0.0)

    @property
    def leg_weights(self) -> tuple[FloatArray, FloatArray]:
        """The signed joint weights of the pitch and the roll correction per leg.

        Returns:
            ``(pitch, roll)``, each shape (2, J) (left leg, right leg; robot joint order):
            :meth:`correction` is ``share @ (pitch * d_pitch + roll * d_roll)``, clipped.
        """
        return self._pitch.copy(), self._roll.copy()

    def correction(self, imu: ImuLike, foot_load: FloatArray) -> FloatArray:
        """The joint corrections [rad], shape (J,), for one reading."""
        g = self.gains
        pitch, roll = tilt_from_quat(np.asarray(imu.quat))
        rate = np.asarray(imu.gyro, dtype=np.float64)
        d_pitch = g.pitch_kp * (pitch - self.reference[0]) + g.pitch_kd * float(rate[1])
        d_roll = g.roll_kp * (roll - self.reference[1]) + g.roll_kd * float(rate[0])
        load = np.maximum(np.asarray(foot_load, dtype=np.float64)[:2], 0.0)
        total = float(load.sum())
        share = load / total if total > 1e-6 else np.full(2, 0.5)
        corr = share @ (self._pitch * d_pitch + self._roll * d_roll)
        return np.asarray(np.clip(corr, -g.max_correction_rad, g.max_correction_rad),
                          dtype=np.float64)

    def __call__(self, t: float, imu: ImuLike, foot_load: FloatArray,
                 goal: FloatArray) -> FloatArray:
        """The corrected goal [rad], shape (J,), inside the joint limits."""
        del t
        out = np.asarray(goal, dtype=np.float64) + self.correction(imu, foot_load)
        return np.asarray(np.clip(out, self._lower, self._upper), dtype=np.float64)
