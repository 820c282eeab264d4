"""Torque-aware time scaling: slow a trajectory until its joint torques fit the servos.

Slowing a motion by a factor ``s`` divides its joint speeds by ``s`` and its
accelerations by ``s^2``, so the joint-damping and inertial parts of the torque fall
while gravity's part stays. :func:`torque_time_scale` finds, by bisection on ``s``
(geometric midpoints), the smallest further uniform slow-down whose peak inverse-dynamics
torque is inside the robot config's torque limits, computed exactly as the validation's
``joint_torque`` check does (:func:`peak_torque`: the config's scene, stance from contact
kinematics, :func:`sim.torques.joint_torque_terms`). Beyond a maximum slow-down the limit
is reported as out of reach by slowing (:attr:`TorqueScaling.within_limit` false, with a
message), never silently.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from fpca_robot.errors import RetargetError
from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.trajectory import Trajectory

__all__ = ["MAX_SLOWDOWN", "PeakTorque", "TorqueScaling", "joint_torques", "peak_torque",
           "torque_time_scale"]

MAX_SLOWDOWN = 4.0
"""Default largest further slow-down tried [-]."""

_ITERATIONS = 6
_REL_TOL = 0.02

Build = Callable[[float], tuple[Trajectory, float]]


@dataclass(frozen=True)
class PeakTorque:
    """The joint nearest its torque limit.

    Attributes:
        ratio: its peak |torque| over its limit (<= 1: inside every limit).
        joint: the joint.
        peak_nm: its peak |torque| [N m].
        limit_nm: its torque limit [N m].
    """

    ratio: float
    joint: str
    peak_nm: float
    limit_nm: float


@dataclass(frozen=True)
class TorqueScaling:
    """What :func:`torque_time_scale` chose.

    Attributes:
        factor: further slow-down applied (1.0: none needed).
        within_limit: the output's peak torque is inside every joint's limit.
        before: the peak of the trajectory as given.
        after: the peak of the output.
        max_factor: the largest slow-down tried.
        evaluations: inverse-dynamics runs made.
        message: a one-line account (why the limit was not met, if it was not).
    """

    factor: float
    within_limit: bool
    before: PeakTorque
    after: PeakTorque
    max_factor: float
    evaluations: int
    message: str

    def to_json(self) -> dict[str, Any]:
        """JSON-ready values (the retarget summary's ``torque_scaling``)."""
        return {
            "factor": self.factor, "within_limit": self.within_limit,
            "peak_ratio_before": self.before.ratio, "joint_before": self.before.joint,
            "peak_torque_before_nm": self.before.peak_nm,
            "peak_ratio_after": self.after.ratio, "joint_after": self.after.joint,
            "peak_torque_after_nm": self.after.peak_nm, "limit_nm": self.after.limit_nm,
            "max_factor": self.max_factor, "evaluations": self.evaluations,
            "message": self.message}


def joint_torques(robot: RobotConfig, traj: Trajectory, *,
                  where: str = "<retargeted trajectory>"
                  ) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Inverse-dynamics joint torques of a trajectory, as ``validate``'s check computes them.

    The config's scene, stance from contact kinematics, :func:`sim.torques.joint_torque_terms`.

    Args:
        robot: the robot config (with a scene).
        traj: the trajectory.
        where: the trajectory's name, for messages.

    Returns:
        ``(torque, limit, joint_names)``: torques [N m], shape (N, J); each joint's torque
        limit [N m], shape (J,); the joints' names.

    Raises:
        ConfigError: the config names no scene.
        TrajectoryFileError: the trajectory's joints are not the robot's.
    """
    from fpca_robot.robot.scene import prepare
    from fpca_robot.validation.stance import foot_stance
    from sim import kinematics, torques

    prep = prepare(robot, traj, where=where)
    rep = kinematics.replay(prep.model, prep.qpos, contacts=True)
    stance = foot_stance(rep, prep.t)
    tau = torques.joint_torque_terms(prep.model, prep.qpos, prep.t, prep.joint_names,
                                     stance=stance).torque
    limit = np.broadcast_to(robot.torque_limits(), (tau.shape[1],))
    return tau, limit, list(prep.joint_names)


def peak_torque(robot: RobotConfig, traj: Trajectory) -> PeakTorque:
    """Peak inverse-dynamics joint torque against the limits, as ``validate`` checks it.

    Args:
        robot: the robot config (with a scene).
        traj: the trajectory.

    Returns:
        The joint with the largest peak |torque| over its limit.

    Raises:
        ConfigError: the config names no scene.
        TrajectoryFileError: the trajectory's joints are not the robot's.
    """
    tau, limit, names = joint_torques(robot, traj)
    peak = np.abs(tau).max(axis=0)
    j = int(np.argmax(peak / limit))
    return PeakTorque(float(peak[j] / limit[j]), names[j], float(peak[j]), float(limit[j]))


def torque_time_scale(build: Build, robot: RobotConfig, *,
                      max_factor: float = MAX_SLOWDOWN, iterations: int = _ITERATIONS,
                      rel_tol: float = _REL_TOL) -> tuple[Trajectory, TorqueScaling]:
    """The smallest further slow-down that brings the peak torque inside the limits.

    The limit holds at the returned factor; the smallest such factor lies within
    ``rel_tol`` (relative) below it, or within the bracket left after ``iterations``
    bisections. If even ``max_factor`` does not meet the limit, the factor with the lower
    peak of 1 and ``max_factor`` is returned, with ``within_limit`` false.

    Args:
        build: the trajectory slowed by a factor (>= 1), and the factor it really applied
            (a cycle rounds to whole samples): ``build(s) -> (trajectory, s')``.
        robot: the robot config (torque limits, scene).
        max_factor: the largest slow-down to try (> 1).
        iterations: bisection steps at most.
        rel_tol: stop once the bracket's ends are within this ratio.

    Returns:
        The chosen trajectory and the :class:`TorqueScaling`.

    Raises:
        RetargetError: ``max_factor`` not above 1.
    """
    if not np.isfinite(max_factor) or max_factor <= 1.0:
        raise RetargetError(f"torque time scaling: maximum slow-down {max_factor} must be a "
                            "finite factor > 1")
    base, _ = build(1.0)
    first = peak_torque(robot, base)
    evaluations = 1
    if first.ratio <= 1.0:
        return base, TorqueScaling(1.0, True, first, first, max_factor, evaluations,
                                   "peak torque already inside the limit")
    slow, hi = build(max_factor)
    top = peak_torque(robot, slow)
    evaluations += 1
    if top.ratio > 1.0:
        keep_slow = top.ratio < first.ratio
        traj, factor, after = (slow, hi, top) if keep_slow else (base, 1.0, first)
        message = (f"torque limit cannot be met by slowing: {top.joint} still needs "
                   f"{top.peak_nm:.3g} N m > {top.limit_nm:.3g} N m slowed x{hi:.3g}; "
                   f"kept x{factor:.3g}")
        return traj, TorqueScaling(factor, False, first, after, max_factor, evaluations,
                                   message)
    lo = 1.0
    for _ in range(iterations):
        if hi / lo <= 1.0 + rel_tol:
            break
        cand, applied = build(float(np.sqrt(lo * hi)))
        peak = peak_torque(robot, cand)
        evaluations += 1
        if peak.ratio <= 1.0:
            slow, hi, top = cand, applied, peak
        else:
            lo = applied
    message = (f"slowed x{hi:.3g}: peak {top.peak_nm:.3g} N m at {top.joint} "
               f"(limit {top.limit_nm:.3g} N m), from {first.peak_nm:.3g} N m at {first.joint}")
    return slow, TorqueScaling(hi, True, first, top, max_factor, evaluations, message)
