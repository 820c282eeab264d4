"""``retarget(..., balance=True)``: the ordinary IK retargeting, then the walk re-planned.

1. The motion is retargeted as usual (``method="ik"``, foot separation and arm clearance,
   soles on the floor) at the human's pace; that is the *source*.
2. :func:`~fpca_robot.balance.walk.balance_walk` re-plans it (footsteps, ZMP preview
   CoM, full-body CoM iteration, leg IK) at the slowest pace the velocity limits need.
3. The arms are cleared against the re-planned body again, then the usual limits
   (rate limiting, no further time scaling: the plan already keeps the velocity limits),
   optional acceleration smoothing, and torque scaling: the walk is re-planned at slower
   paces (bisection) until the inverse-dynamics torques fit, so every pace tried is a
   balanced plan, not a slowed copy of one.

The trajectory's ``q`` is the planned pose; its ``goal_offset`` the servo compliance
feed-forward (:mod:`~fpca_robot.balance.compliance`; physics playback drives
``q + goal_offset``). The report's corrections gain ``balance``
(:meth:`BalanceResult.to_json`) and, at the top level, ``zmp_margin_mm``,
``stride_scale`` and ``speed_m_per_s``.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from fpca_robot.balance.config import BalanceConfig, balance_config
from fpca_robot.balance.footsteps import SIDES
from fpca_robot.balance.stairs import motion_climb
from fpca_robot.balance.walk import BalanceResult, balance_walk
from fpca_robot.motion.motion import Motion
from fpca_robot.retarget.calibration import Calibration
from fpca_robot.retarget.clearance import clear_arms
from fpca_robot.retarget.ik import FootTargets, foot_errors, robot_legs
from fpca_robot.retarget.limits import apply_limits
from fpca_robot.retarget.result import RetargetResult, joint_limits
from fpca_robot.retarget.smoothing import smoothed_trajectory
from fpca_robot.retarget.torque_scale import MAX_SLOWDOWN, torque_time_scale
from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.trajectory import Trajectory

__all__ = ["balanced_retarget"]


def _plan_targets(res: BalanceResult) -> FootTargets:
    """The plan's ankle targets in the torso frame (for the foot-error report)."""
    plan = res.plan
    h = res.schedule.heading
    yaw = float(np.arctan2(h[1], h[0]))
    rot = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0],
                    [0.0, 0.0, 1.0]])
    n = plan.t.shape[0]
    pos = {s: (plan.ankle_world[s] - plan.root_pos) @ rot for s in SIDES}
    return FootTargets(pos, {s: np.tile(np.eye(3), (n, 1, 1)) for s in SIDES}, 1.0)


def balanced_retarget(motion: Motion, robot: RobotConfig, source: RetargetResult, *,
                      solver: str = "batch",
                      calib: Calibration | None = None, periodic: bool = False,
                      smooth: bool = False, torque_scale: bool = False,
                      torque_max_slowdown: float = MAX_SLOWDOWN,
                      config: BalanceConfig | None = None) -> RetargetResult:
    """Retarget a walk and re-plan it for balance (see the module docstring).

    Args:
        motion: the human walk.
        robot: the robot config (with its ``[balance]`` table).
        source: the walk retargeted by IK (``retarget(motion, robot, "ik", periodic=...)``),
            whose contacts, footsteps and arms the plan starts from.
        solver: IK solver of the source retargeting.
        calib: a calibration to reuse.
        periodic: the motion is one cycle; the plan repeats it ``cycles`` times.
        smooth: limit accelerations by smoothing.
        torque_scale: slow the pace until the joint torques fit.
        torque_max_slowdown: the largest further slow-down tried.
        config: the balance settings; default the robot's ``[balance]`` table.

    Raises:
        RetargetError: the walk cannot be balanced (see :func:`balance_walk`).
    """
    cfg = config or balance_config(robot)
    src = source
    calib = src.calibration
    legs = robot_legs(robot, calib)
    limits = joint_limits(robot)
    corrections: dict[str, Any] = {"periodic": periodic, "ground": True, "balance": None}

    climb = motion_climb(motion, periodic=periodic) * float(src.scale)

    def build(min_factor: float) -> tuple[Trajectory, BalanceResult, Any, dict[str, Any]]:
        res = balance_walk(src.trajectory, robot, legs, cfg, periodic=periodic,
                           min_factor=min_factor, climb_m=climb)
        q, arms = clear_arms(res.trajectory.q, robot, calib, legs, cfg.plan_fps)
        traj = Trajectory.from_samples(q, robot.joint_names, cfg.plan_fps,
                                       res.trajectory.root_pos, res.trajectory.root_quat)
        traj, report = apply_limits(traj, limits)
        extra: dict[str, Any] = {"arm_clearance": {
            "margin_m": arms.margin_m, "frames": arms.frames,
            "max_abduction_rad": arms.max_abduction_rad,
            "min_distance_m": arms.min_distance_m}}
        if smooth:
            traj = smoothed_trajectory(traj, robot, legs, False, extra)
        offset = res.trajectory.goal_offset
        if offset is not None and offset.shape == traj.q.shape:
            lower, upper = robot.position_limits()
            offset = np.clip(traj.q + offset, lower, upper) - traj.q
            traj = Trajectory(traj.t, traj.q, traj.joint_names, traj.fps, traj.root_pos,
                              traj.root_quat, offset)
        return traj, res, report, extra

    traj, res, report, extra = build(1.0)
    base = res.schedule.factor
    corrections["torque_time_scale"] = 1.0
    if torque_scale:
        built: dict[int, tuple[Trajectory, BalanceResult, Any, dict[str, Any]]] = {}

        def slower(factor: float) -> tuple[Trajectory, float]:
            out = build(base * factor)
            built[id(out[0])] = out
            return out[0], out[1].schedule.factor / base

        traj, scaling = torque_time_scale(slower, robot, max_factor=torque_max_slowdown)
        traj, res, report, extra = built[id(traj)]
        corrections["torque_time_scale"] = scaling.factor
        corrections["torque_scaling"] = scaling.to_json()
    info = res.to_json()
    corrections.update(extra)
    corrections["balance"] = info
    for key in ("zmp_margin_mm", "stride_scale", "speed_m_per_s"):
        corrections[key] = info[key]
    report = replace(report, time_scale=res.schedule.factor)
    errors = foot_errors(traj.q, legs, _plan_targets(res)) \
        if traj.n_frames == res.plan.t.shape[0] else np.zeros((traj.n_frames, 2))
    return RetargetResult(traj, report, "ik", errors, src.scale, calib, motion.name, solver,
                          corrections)
