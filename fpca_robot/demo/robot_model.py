"""The demo's robot model for live use: FPCA on balanced, retargeted, closed gait cycles.

Built-in one-cycle walks (the ``shuffle`` and ``walk`` families at 30 fps) are retargeted
with ``balance=True, periodic=True`` (:func:`fpca_robot.balance.retarget.balanced_retarget`:
footsteps, ZMP preview CoM, the cycle repeated between a still start and stop). One
steady cycle is cut from the middle of each balanced walk: its period is the lag, near
the planned cycle time, at which the walk best repeats itself (least squares over the
walk's middle), and it starts where the walk repeats itself best (away from the first
and last cycles), so the cut cycle closes on itself; the first clip's cycle starts
nearest the standing pose (in double support) and the others are rolled to the same gait
phase; the servo goals (``q + goal_offset``, the compliance feed-forward included) of
that cycle are the clip. A
:class:`~fpca_robot.model.robot_model.RobotMotionModel` (Fourier basis) is fitted on the
clips; a coefficient vector then maps linearly to a joint cycle the robot can walk.
``fpca-robot live`` streams it. A walk the balance planner refuses is left out (the
summary names it).

Units: angles [rad], times [s].
"""

from __future__ import annotations

import copy
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fpca_robot.errors import FitError, RetargetError
from fpca_robot.model.robot_model import RobotMotionModel
from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.trajectory import Trajectory

__all__ = ["CLIPS", "align_phase", "closed_cycle", "fit_live_model"]

FloatArray = NDArray[np.float64]

CLIPS = (("shuffle", 0), ("walk", 0), ("shuffle", 1), ("walk", 1), ("walk", 2),
         ("shuffle", 2))
"""Built-in clips (family, index) tried, in order, for the demo's robot model."""
WANTED = 3
"""Balanced walks the model is fitted on (a few: each takes seconds to plan)."""


def closed_cycle(traj: Trajectory, cycles: int, settle_s: float,
                 rest: FloatArray | None = None) -> tuple[FloatArray, float, float]:
    """One steady cycle of a repeated balanced walk.

    Args:
        traj: the balanced walk (``cycles`` cycles between ``settle_s`` still ends).
        cycles: cycles in the walk.
        settle_s: the still time at each end [s].
        rest: a pose [rad], shape (J,): among the starts where the walk repeats itself
            (within twice the best closure), the one nearest it (the standing pose: the
            cycle then starts in double support, where a safe start can reach it).

    Returns:
        ``(goals (T, J) [rad], period [s], closure [rad])``: the middle cycle's servo goals
        (``T`` frames at the walk's rate, the frame after the last being the first again),
        its period, and the largest joint difference between its start and one period on.
    """
    goal = traj.q if traj.goal_offset is None else traj.q + traj.goal_offset
    fps = traj.fps
    walk = traj.duration - 2.0 * settle_s
    guess = walk / cycles
    lags = np.arange(int(0.8 * guess * fps), int(1.2 * guess * fps) + 1)
    mid0 = int((settle_s + 0.5 * guess) * fps)
    span = max(int((walk - 1.3 * guess) * fps) - int(0.5 * guess * fps), 1)
    errs = [float(np.mean((goal[mid0 + lag:mid0 + lag + span] - goal[mid0:mid0 + span]) ** 2))
            for lag in lags]
    lag = int(lags[int(np.argmin(errs))])
    # Start where the walk repeats itself best, away from the first and last cycles.
    first = int((settle_s + guess) * fps)
    last = max(int((traj.duration - settle_s - guess) * fps) - lag, first + 1)
    starts = np.arange(first, min(last, goal.shape[0] - lag - 1))
    gaps = np.abs(goal[starts + lag] - goal[starts]).max(axis=1)
    best = int(np.argmin(gaps))
    if rest is not None:
        ok = np.flatnonzero(gaps <= 2.0 * gaps[best] + 1e-3)
        near = np.abs(goal[starts[ok]] - rest).max(axis=1)
        best = int(ok[int(np.argmin(near))])
    start = int(starts[best])
    closure = float(gaps[best])
    return goal[start:start + lag].copy(), lag / fps, closure


_CACHE: dict[tuple[str, str, tuple[tuple[str, int], ...], int],
             tuple[RobotMotionModel, dict[str, Any]]] = {}


def align_phase(cycle: FloatArray, reference: FloatArray, samples: int = 100) -> FloatArray:
    """``cycle`` (T, J) rolled to the start that best matches ``reference`` (T', J).

    Both are closed cycles; they are compared on ``samples`` normalised times (least
    squares), so cycles of different lengths start at the same gait phase.
    """
    from fpca_robot.fda.resample import resample

    ref = resample(reference, samples, periodic=True)
    errs = [float(np.sum((resample(np.roll(cycle, -k, axis=0), samples, periodic=True)
                          - ref) ** 2)) for k in range(cycle.shape[0])]
    out: FloatArray = np.roll(cycle, -int(np.argmin(errs)), axis=0)
    return out


def fit_live_model(robot: RobotConfig, clips: tuple[tuple[str, int], ...] = CLIPS, *,
                   seed: int = 0) -> tuple[RobotMotionModel, dict[str, Any]]:
    """Balanced cycles of the built-in walks and the robot model fitted on them.

    The clips are tried in order until :data:`WANTED` walks are balanced.

    The result is kept for the process, per robot config file, clips and seed (the
    balanced walks take seconds; the demo run twice in one process plans them once).

    Returns:
        ``(model, summary)``; the summary has per clip the period, the closure and the
        planned speed, and the clips left out with the reason.

    Raises:
        FitError: fewer than 2 walks could be balanced.
    """
    key = (str(robot.source), robot.name, tuple(clips), int(seed))
    if key not in _CACHE:
        _CACHE[key] = _fit_live_model(robot, clips, seed)
    model, summary = _CACHE[key]
    return model, copy.deepcopy(summary)


def _fit_live_model(robot: RobotConfig, clips: tuple[tuple[str, int], ...], seed: int
                    ) -> tuple[RobotMotionModel, dict[str, Any]]:
    from fpca_robot.balance.config import balance_config
    from fpca_robot.balance.retarget import balanced_retarget
    from fpca_robot.demo.family import generate_clip
    from fpca_robot.retarget import retarget

    cfg = balance_config(robot)
    if cfg.cycles < 4:
        cfg = replace(cfg, cycles=4)  # a steady cycle between the first and the last
    goals: list[FloatArray] = []
    durations: list[float] = []
    names: list[str] = []
    summary: dict[str, Any] = {"clips": {}, "left_out": {}}
    for family, index in clips:
        if len(goals) >= WANTED:
            break
        name = f"{family}_{index:03d}"
        motion = generate_clip(family, seed=seed, clip_index=index, n_cycles=1, fps=30.0)
        try:
            source = retarget(motion, robot, "ik", periodic=True)
            result = balanced_retarget(motion, robot, source, periodic=True, config=cfg)
        except RetargetError as exc:
            summary["left_out"][name] = str(exc)
            continue
        q, period, closure = closed_cycle(result.trajectory, cfg.cycles, cfg.settle_s,
                                         robot.standing_q())
        goals.append(q if not goals else align_phase(q, goals[0]))
        durations.append(q.shape[0] / result.trajectory.fps)
        names.append(name)
        summary["clips"][name] = {"period_s": period, "closure_rad": closure,
                                  "speed_m_per_s": result.corrections["speed_m_per_s"]}
    if len(goals) < 2:
        raise FitError(f"only {len(goals)} built-in walk(s) could be balanced "
                       f"({summary['left_out']}); the robot model needs 2")
    model = RobotMotionModel.fit(goals, robot.joint_names, durations, names=names,
                                 n_basis=15, n_components=min(len(goals) - 1, 3))
    summary.update(n_components=model.n_components, cycle_s=model.mean_duration,
                   stddevs=[float(v) for v in model.stddevs])
    return model, summary
