"""The pace of a balanced walk, support phase by support phase.

A uniform time scale slows the whole walk for its one most demanding moment (the first
step from standing, a long stride, a quick human double support), so every other step
is slower than the servos need. Here each support phase (a single support: one foot's
swing; a double support: the weight shifting) gets its own time scale: the walk is
planned, each sample's demand measured, as its largest joint speed over the velocity
limit and (with torque scaling) its largest inverse-dynamics torque over the torque limit,
each over a target just below 1, and every phase's time scale multiplied by its peak
demand, until the peaks are near the targets. The plan is re-made at each pace (the ZMP
preview, the CoM iteration and the legs see the new timing), so every pace tried is a
balanced plan.

The targets leave room for what one re-plan changes in the neighbouring phases; the plan
itself then keeps the velocity limits (:func:`~fpca_robot.balance.walk.balance_walk`
slows the whole walk if a joint is still over) and torque scaling slows it uniformly if a
torque is still over, so neither limit depends on the pacing converging.

Units: times [s]; demands and factors are ratios.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fpca_robot.balance.footsteps import SupportSchedule
from fpca_robot.retarget.limits import velocity_ratio
from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.trajectory import Trajectory

__all__ = ["PACE_ITERATIONS", "TORQUE_TARGET", "VELOCITY_TARGET", "phase_peaks",
           "Pacer", "sample_demand", "torque_ratios", "velocity_ratios"]

FloatArray = NDArray[np.float64]

VELOCITY_TARGET = 0.98
"""Joint speed over its limit that a phase is paced to."""

TORQUE_TARGET = 0.98
"""Joint torque over its limit that a phase is paced to."""

PACE_ITERATIONS = 8
"""Re-plans of the per-phase pace at most."""

MAX_CHANGE = 1.6
"""Largest factor by which one re-plan changes a phase's time scale (either way)."""

FIRST_CHANGE = 3.0
"""Largest factor of the first update (from the uniform pace)."""

GAIN = 0.6
"""Exponent on a phase's peak demand in its new time scale: the torques of the swing
fall faster than the pace slows (damping with the speed, inertia with its square), so
the full ratio would overshoot."""


def velocity_ratios(robot: RobotConfig, traj: Trajectory) -> FloatArray:
    """Per sample, the largest joint speed over its limit, shape (N,).

    Both the planned angles and the servo goals (``q + goal_offset``) count; a sample's
    figure is the larger of the steps before and after it.
    """
    v_max = robot.velocity_limits()
    n = traj.n_frames
    out = np.zeros(n)
    if n < 2:
        return out
    for q in (traj.q, traj.q if traj.goal_offset is None else traj.q + traj.goal_offset):
        step = velocity_ratio(q, traj.fps, v_max).max(axis=1)
        out[:-1] = np.maximum(out[:-1], step)
        out[1:] = np.maximum(out[1:], step)
    return out


def torque_ratios(robot: RobotConfig, traj: Trajectory) -> FloatArray:
    """Per sample, the largest inverse-dynamics joint torque over its limit, shape (N,).

    Computed as the validation's ``joint_torque`` check and
    :func:`~fpca_robot.retarget.torque_scale.peak_torque` compute it (the config's scene,
    stance from contact kinematics, :func:`sim.torques.joint_torque_terms`).
    """
    from fpca_robot.retarget.torque_scale import joint_torques

    tau, limit, _ = joint_torques(robot, traj, where="<balanced trajectory>")
    return np.asarray((np.abs(tau) / limit).max(axis=1), dtype=np.float64)


def sample_demand(robot: RobotConfig, traj: Trajectory, torque: bool
                  ) -> tuple[FloatArray, float, float]:
    """Per sample demand over the targets, and the peak ratios.

    Returns:
        The demand, shape (N,): the larger of the velocity ratio over
        ``VELOCITY_TARGET`` and (with ``torque``) the torque ratio over ``TORQUE_TARGET``;
        the peak velocity ratio; the peak torque ratio (0 without ``torque``).
    """
    vel = velocity_ratios(robot, traj)
    demand = vel / VELOCITY_TARGET
    peak_tau = 0.0
    if torque:
        tau = torque_ratios(robot, traj)
        if tau.shape == demand.shape:
            demand = np.maximum(demand, tau / TORQUE_TARGET)
            peak_tau = float(tau.max()) if tau.size else 0.0
    return demand, float(vel.max()) if vel.size else 0.0, peak_tau


def phase_peaks(demand: FloatArray, t: FloatArray, schedule: SupportSchedule) -> FloatArray:
    """The largest demand in each support phase, shape (P,) (0 where none is sampled).

    Args:
        demand: per sample demand, shape (N,).
        t: the samples' times [s], shape (N,).
        schedule: the walk's schedule (its phases and frame times).
    """
    peaks = np.zeros(schedule.n_phases)
    if peaks.size:
        np.maximum.at(peaks, schedule.phase_at(t), demand)
    return peaks


class Pacer:
    """Per-phase time scales from pass to pass: a bracket per phase, bisected.

    A phase whose peak demand is above 1 at a time scale is too fast there (the bracket's
    lower end rises to it), one at or below 1 fits (the upper end falls to it). The next
    time scale is the geometric midpoint of the bracket once both ends are known;
    before that, the time scale times the peak demand to the power ``GAIN`` (at most
    ``MAX_CHANGE`` either way). A demand is not smooth in the pace (the stance detection
    of the torque check switches with the timing), hence bisection rather than
    rescaling alone. Time scales stay at or above ``floor`` (1: the human's pace).

    Args:
        n: the number of phases.
        floor: the fastest time scale allowed.
    """

    def __init__(self, n: int, floor: float = 1.0) -> None:
        self.lo = np.zeros(n)
        self.hi = np.full(n, np.inf)
        self.floor = floor
        self.first = True

    def update(self, factors: FloatArray, peaks: FloatArray) -> FloatArray:
        """The next time scales, shape (P,), from this pass's and its peak demands.

        A phase without samples (peak 0) keeps its time scale. The first update scales
        by the whole peak demand (within ``1 / FIRST_CHANGE`` to ``FIRST_CHANGE``): the
        first pass is the uniform pace, where most phases are far slower than they need
        be. A bracket whose ends cross (a phase that failed at a slower pace than one at
        which it fitted: its neighbours changed) is dropped.
        """
        f = np.asarray(factors, dtype=np.float64)
        over = peaks > 1.0
        self.lo = np.where(over, np.maximum(self.lo, f), self.lo)
        self.hi = np.where(~over & (peaks > 0), np.minimum(self.hi, f), self.hi)
        crossed = self.lo >= self.hi
        self.lo = np.where(crossed, np.where(over, f, 0.0), self.lo)
        self.hi = np.where(crossed, np.where(over, np.inf, f), self.hi)
        demand = np.where(peaks > 0, peaks, 1.0)
        if self.first:
            step = np.clip(demand, 1.0 / FIRST_CHANGE, FIRST_CHANGE)
            self.first = False
        else:
            step = np.clip(demand ** GAIN, 1.0 / MAX_CHANGE, MAX_CHANGE)
        new = f * step
        both = (self.lo > 0) & np.isfinite(self.hi)
        mid = np.sqrt(np.maximum(self.lo, 1e-9) * np.where(both, self.hi, 1.0))
        new = np.where(both, mid, new)
        # never back past a known end
        new = np.where(np.isfinite(self.hi), np.minimum(new, self.hi), new)
        new = np.maximum(new, self.lo * (1.0 + 1e-3))
        return np.asarray(np.maximum(new, self.floor), dtype=np.float64)
