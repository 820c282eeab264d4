"""``retarget(..., balance=True)``: the ordinary IK retargeting, then the walk re-planned.

1. The motion is retargeted as usual (``method="ik"``, foot separation and arm clearance,
   soles on the floor) at the human's pace; that is the *source*.
2. :func:`~fpca_robot.balance.walk.balance_walk` re-plans it (footsteps, ZMP preview
   CoM, full-body CoM iteration, leg IK) at the slowest pace the velocity limits need.
3. The arms are cleared against the re-planned body again, then the usual limits
   (rate limiting, no further time scaling: the plan already keeps the velocity limits),
   optional acceleration smoothing.
4. The pace, phase by phase (:mod:`~fpca_robot.balance.pace`): each single and double
   support gets the time scale its own peak joint speed (and, with torque scaling, peak
   torque) needs, re-planned a few times; then torque scaling: the walk is re-planned at
   uniformly slower paces (bisection) until the inverse-dynamics torques fit, so every
   pace tried is a balanced plan, not a slowed copy of one.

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
from fpca_robot.balance.pace import PACE_ITERATIONS, Pacer, phase_peaks, sample_demand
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

SETTLED = 0.05
"""The pacing stops once no phase's time scale would change by more than this share."""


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

    def build(min_factor: float, phases: Any = None
              ) -> tuple[Trajectory, BalanceResult, Any, dict[str, Any]]:
        res = balance_walk(src.trajectory, robot, legs, cfg, periodic=periodic,
                           min_factor=min_factor, phase_factors=phases, climb_m=climb)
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

    traj, res, report, extra, pacing = _paced(build, robot, torque_scale)
    base = res.schedule.factor
    phases = pacing["phase_factors"] / base
    corrections["torque_time_scale"] = 1.0
    corrections["pacing"] = {k: v for k, v in pacing.items() if k != "phase_factors"}
    if torque_scale and pacing["peak_torque_ratio"] > 1.0:
        built: dict[int, tuple[Trajectory, BalanceResult, Any, dict[str, Any]]] = {}

        def slower(factor: float) -> tuple[Trajectory, float]:
            out = build(base * factor, phases)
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
    report = replace(report, time_scale=res.schedule.mean_factor)
    errors = foot_errors(traj.q, legs, _plan_targets(res)) \
        if traj.n_frames == res.plan.t.shape[0] else np.zeros((traj.n_frames, 2))
    return RetargetResult(traj, report, "ik", errors, src.scale, calib, motion.name, solver,
                          corrections)


def _paced(build: Any, robot: RobotConfig, torque: bool
           ) -> tuple[Trajectory, BalanceResult, Any, dict[str, Any], dict[str, Any]]:
    """The walk re-planned with a time scale per support phase (module docstring, 4).

    Starts at the uniform pace the velocity limits need; each pass scales every phase by
    its peak demand (:func:`~fpca_robot.balance.pace.repace`). Of the passes, the
    shortest whose peak velocity ratio is at most 1 (and, with ``torque``, whose peak
    torque ratio is too) is kept; without one, the pass with the lowest peak torque.

    Returns:
        ``build``'s four results and the pacing figures: ``passes``, ``phase_factors``
        (the kept phases' time scales), ``peak_velocity_ratio``, ``peak_torque_ratio``
        (0 without ``torque``), ``duration_s``.
    """
    phases: Any = None
    pacer: Pacer | None = None
    best: tuple[Any, ...] | None = None
    best_key = (np.inf, np.inf)
    passes = 0
    for _ in range(PACE_ITERATIONS):
        out = build(1.0, phases)
        traj, res = out[0], out[1]
        passes += 1
        demand, vel, tau = sample_demand(robot, traj, torque)
        fits = vel <= 1.0 + 1e-9 and (not torque or tau <= 1.0)
        key = (0.0 if fits else tau, res.schedule.duration)
        if key < best_key:
            best, best_key = (*out, vel, tau), key
        factors = res.schedule.phase_factors
        if not factors.size:
            break
        pacer = pacer or Pacer(factors.shape[0])
        new = pacer.update(factors, phase_peaks(demand, traj.t, res.schedule))
        if fits and float(np.abs(new / factors - 1.0).max()) < SETTLED:
            break
        phases = new
    assert best is not None
    traj, res, report, extra, vel, tau = best
    info = {"passes": passes, "phase_factors": res.schedule.phase_factors,
            "peak_velocity_ratio": vel, "peak_torque_ratio": tau,
            "duration_s": res.schedule.duration}
    return traj, res, report, extra, info
