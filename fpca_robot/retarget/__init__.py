"""Retargeting: human :class:`~fpca_robot.motion.motion.Motion` to a robot trajectory.

Two methods, both calibrated against the human's neutral pose
(:mod:`~fpca_robot.retarget.calibration`):

- ``"map"`` (:mod:`~fpca_robot.retarget.mapping`): each mapped human joint's rotation
  read in the robot chain's axes, with the robot config's signs;
- ``"ik"`` (:mod:`~fpca_robot.retarget.ik`): the feet follow the human's scaled foot
  paths relative to the pelvis by inverse kinematics on the robot's MJCF, starting from
  the map solution.

Corrections on top (:mod:`~fpca_robot.retarget.clearance`, on by default): the ik feet keep
the ankles apart, and the shoulders abduct where an arm would touch the body. Either way
the result then goes through :func:`~fpca_robot.retarget.limits.apply_limits`: every
sample inside the position and velocity limits, with a report of what was limited, and
optionally time scaling; then, on request, acceleration limiting by smoothing
(:mod:`~fpca_robot.retarget.smoothing`) and a further slow-down until the validation's
inverse-dynamics torques fit the servos (:mod:`~fpca_robot.retarget.torque_scale`).
The root path is carried in ``root_pos`` / ``root_quat``; its height puts the lower sole
on the floor (:mod:`~fpca_robot.retarget.ground`, on by default). A *periodic* clip (one cycle) is
closed at the wrap and limited, retimed and smoothed around it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from fpca_robot.errors import RetargetError
from fpca_robot.motion.motion import Motion
from fpca_robot.retarget.calibration import Calibration
from fpca_robot.retarget.clearance import (
    clear_arms,
    foot_outline,
    required_separation,
    separate_feet,
)
from fpca_robot.retarget.ground import ground_clearance, root_heights, sole_boxes
from fpca_robot.retarget.ik import (
    FootTargets,
    RobotLegs,
    foot_errors,
    foot_targets,
    robot_legs,
    solve_ik,
)
from fpca_robot.retarget.limits import (
    apply_limits,
    retime,
    retime_periodic,
    retime_trajectory,
)
from fpca_robot.retarget.mapping import map_angles
from fpca_robot.retarget.result import RetargetResult, joint_limits
from fpca_robot.retarget.root import root_path
from fpca_robot.retarget.smoothing import close_cycle, smoothed_trajectory
from fpca_robot.retarget.torque_scale import MAX_SLOWDOWN, torque_time_scale
from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.trajectory import Trajectory

__all__ = ["METHODS", "RetargetResult", "joint_limits", "retarget"]

FloatArray = NDArray[np.float64]

METHODS = ("map", "ik")


def retarget(motion: Motion, robot: RobotConfig, method: str = "map", *,
             time_scale: bool = False, solver: str = "batch",
             calib: Calibration | None = None, periodic: bool = False,
             smooth: bool = False, clearance: bool = True,
             ground: bool = True, torque_scale: bool = False,
             torque_max_slowdown: float = MAX_SLOWDOWN,
             balance: bool = False) -> RetargetResult:
    """Retarget a human motion onto the robot.

    Args:
        motion: the human motion.
        robot: the robot config (joint map, limits, MJCF).
        method: ``"map"`` or ``"ik"``.
        time_scale: slow the motion uniformly so the velocity limits hold without
            rate limiting (the output then has more frames).
        solver: IK solver for ``method="ik"``: ``"batch"`` or ``"mink"``.
        calib: a calibration to reuse (e.g. of the full clip when retargeting a slice).
        periodic: the motion is one cycle (the frame after its last is its first): the
            output is closed at the wrap, and limits, time scaling and smoothing run
            around it, so the trajectory repeats without a jump.
        smooth: limit accelerations to torque limit over rotor inertia (the validation's
            bound) by Gaussian smoothing of the joints over it.
        clearance: keep the ik feet apart and abduct the shoulders where an arm would
            touch the body.
        ground: choose the root height so the lower sole touches the floor (in flight and
            on stairs: the human's scaled clearance above its ground); otherwise the
            human's pelvis height, scaled.
        torque_scale: after the velocity time scaling (implied) and smoothing, slow the
            motion further, by the smallest uniform factor (bisection) that brings the
            peak inverse-dynamics joint torque (the validation's ``joint_torque`` check)
            inside the config's torque limits; reported as ``torque_time_scale`` and
            ``torque_scaling`` (which says so if the limit cannot be met by slowing).
        torque_max_slowdown: the largest further slow-down torque scaling tries.
        balance: re-plan the walk so the robot can walk it on its own feet
            (:mod:`fpca_robot.balance.retarget`: footsteps from the contacts, ZMP preview
            control, full-body CoM, leg IK, at a pace inside the velocity limits); implies
            ``method="ik"``, clearance and ground; ``time_scale`` is then the plan's pace.

    Returns:
        The trajectory (at the motion's frame rate), the limit report and the foot-path
        errors (ankle points against the scaled human ankle paths).

    Raises:
        RetargetError: unknown method or solver, unknown skeleton naming (listing the
            joints it could not map and how to add a map), or a robot MJCF whose joints
            do not match the config.
        ConfigError: the robot has no map for the skeleton's naming convention, or
            ``torque_scale`` for a robot without a scene.
    """
    if method not in METHODS:
        raise RetargetError(f"unknown retarget method {method!r}; expected one of "
                            f"{', '.join(METHODS)}")
    if balance:
        from fpca_robot.balance.retarget import balanced_retarget

        source = retarget(motion, robot, "ik", solver=solver, calib=calib, periodic=periodic)
        return balanced_retarget(motion, robot, source, solver=solver,
                                 periodic=periodic, smooth=smooth, torque_scale=torque_scale,
                                 torque_max_slowdown=torque_max_slowdown)
    q, calib = map_angles(motion, robot, calib)
    legs = robot_legs(robot, calib)
    targets = foot_targets(motion, calib, legs)
    corrections: dict[str, Any] = {"periodic": periodic, "ground": ground}
    if method == "ik":
        ik_targets = targets
        if clearance:
            sep = required_separation(targets, foot_outline(legs))
            ik_targets = separate_feet(targets, sep)
            corrections["foot_separation_m"] = {"min": float(sep.min()),
                                                "max": float(sep.max())}
        q = solve_ik(q, legs, ik_targets, solver)
    if clearance:
        q, arms = clear_arms(q, robot, calib, legs, motion.fps, periodic=periodic)
        corrections["arm_clearance"] = {
            "margin_m": arms.margin_m, "frames": arms.frames,
            "max_abduction_rad": arms.max_abduction_rad,
            "min_distance_m": arms.min_distance_m}
    root_pos, root_quat = root_path(motion, calib, targets.scale, legs.hip_mid)
    lift = targets.scale * ground_clearance(motion, calib)
    if periodic:
        q, lift = close_cycle(q), close_cycle(lift)
    raw = Trajectory.from_samples(q, robot.joint_names, motion.fps, root_pos, root_quat)
    traj, report = apply_limits(raw, joint_limits(robot),
                                time_scale=time_scale or torque_scale, periodic=periodic)
    if smooth:
        traj = smoothed_trajectory(traj, robot, legs, periodic, corrections)
    lift = _resampled(lift, report.time_scale, traj.n_frames, periodic)
    retimed = _retimed_targets(targets, report.time_scale, traj.n_frames, periodic)
    corrections["torque_time_scale"] = 1.0
    if torque_scale:
        closed = periodic and raw.n_frames >= 3

        def build(factor: float) -> tuple[Trajectory, float]:
            slow, applied = retime_trajectory(traj, factor, closed)
            lifted = _resampled(lift, applied, slow.n_frames, closed)
            return (_grounded(slow, legs, lifted) if ground else slow), applied

        traj, scaling = torque_time_scale(build, robot, max_factor=torque_max_slowdown)
        retimed = _retimed_targets(retimed, scaling.factor, traj.n_frames, closed)
        corrections["torque_time_scale"] = scaling.factor
        corrections["torque_scaling"] = scaling.to_json()
    elif ground:
        traj = _grounded(traj, legs, lift)
    return RetargetResult(traj, report, method, foot_errors(traj.q, legs, retimed),
                          targets.scale, calib, motion.name,
                          solver if method == "ik" else None, corrections)


def _grounded(traj: Trajectory, legs: RobotLegs, lift: FloatArray) -> Trajectory:
    """The trajectory with its root height putting the lowest sole corner at ``lift``."""
    if traj.root_pos is None or traj.root_quat is None:
        return traj
    soles = sole_boxes(legs.model, legs.foot_bodies,
                       {s: leg.ankle_local for s, leg in legs.legs.items()})
    pos = traj.root_pos.copy()
    pos[:, 2] = root_heights(legs, soles, traj.q, traj.root_quat, lift)
    return Trajectory.from_samples(traj.q, traj.joint_names, traj.fps, pos, traj.root_quat)


def _resampled(values: FloatArray, factor: float, n_out: int, periodic: bool) -> FloatArray:
    """A per-frame signal on the time-scaled timeline (``n_out`` samples)."""
    if periodic:
        return retime_periodic(values, n_out)
    return retime(values, factor)


def _retimed_targets(targets: FootTargets, factor: float, n_out: int,
                     periodic: bool) -> FootTargets:
    """Foot targets on the time-scaled timeline (positions interpolated linearly)."""
    if factor == 1.0:
        return targets
    return FootTargets({s: _resampled(p, factor, n_out, periodic)
                        for s, p in targets.pos.items()}, targets.rot, targets.scale)
