"""Acceleration limiting by Gaussian smoothing, and closing a cycle.

:func:`limit_acceleration` smooths each joint whose peak acceleration (second finite
difference) is over its bound with the narrowest Gaussian, from a fixed ladder of widths,
that brings it under. A Gaussian kernel is non-negative and sums to one, so each smoothed
sample is a weighted mean of nearby samples: a trajectory inside its position box and
velocity limits stays inside them, and only the accelerations change. The ends of a clip
are padded by point reflection (``2 q[0] - q[k]``, clipped to the box), which continues
the end's trend; a cycle is smoothed around the wrap.

The bound used by default is the validation's: a joint's torque limit over its rotor
inertia (the MJCF's ``armature``), the most the servo could accelerate with no load.

:func:`close_cycle` makes a cycle whose last sample does not lead back to its first (a
gait cycle cut from mocap) periodic, by adding a linear ramp that removes the jump and
keeps the cycle's mean.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter1d

from fpca_robot.errors import RetargetError
from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.trajectory import Trajectory

if TYPE_CHECKING:
    from fpca_robot.retarget.ik import RobotLegs

__all__ = ["SIGMA_LADDER_S", "Smoothing", "acceleration_bounds", "close_cycle",
           "limit_acceleration", "second_difference", "smoothed_trajectory"]

FloatArray = NDArray[np.float64]

SIGMA_LADDER_S = (0.004, 0.006, 0.008, 0.011, 0.016, 0.022, 0.032, 0.045, 0.064, 0.09)
"""Gaussian widths tried, narrowest first [s]."""


@dataclass(frozen=True)
class Smoothing:
    """What :func:`limit_acceleration` did.

    Attributes:
        bound: acceleration bound per joint [rad/s^2], shape (J,) as a tuple.
        sigma_s: Gaussian width used per joint [s] (0 where nothing was smoothed).
        before: peak |acceleration| per joint before [rad/s^2].
        after: peak |acceleration| per joint after [rad/s^2].
    """

    bound: tuple[float, ...]
    sigma_s: tuple[float, ...]
    before: tuple[float, ...]
    after: tuple[float, ...]

    @property
    def within(self) -> bool:
        """Every joint's peak is within its bound."""
        return all(a <= b * (1.0 + 1e-9) for a, b in zip(self.after, self.bound, strict=True))


def acceleration_bounds(robot: RobotConfig, model: mujoco.MjModel) -> FloatArray:
    """Torque limit over rotor inertia per joint [rad/s^2], shape (J,) in config order.

    Args:
        robot: the robot (its torque limits).
        model: its MJCF (joint ``armature``); a joint with none gets no bound (inf).

    Raises:
        RetargetError: a robot joint is not in the model.
    """
    arm = []
    for name in robot.joint_names:
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if j < 0:
            raise RetargetError(f"joint {name!r} is not in the robot's MJCF")
        arm.append(float(model.dof_armature[int(model.jnt_dofadr[j])]))
    armature = np.array(arm)
    with np.errstate(divide="ignore"):
        return np.where(armature > 0, robot.torque_limits() / np.maximum(armature, 1e-300),
                        np.inf)


def second_difference(q: FloatArray, periodic: bool = False) -> FloatArray:
    """``q[k+1] - 2 q[k] + q[k-1]`` along axis 0: (T - 2, ...) or, around a cycle, (T, ...)."""
    if periodic:
        return np.asarray(np.roll(q, -1, axis=0) - 2.0 * q + np.roll(q, 1, axis=0))
    return np.diff(q, 2, axis=0)


def _smooth(x: FloatArray, sigma: float, periodic: bool, lo: float, hi: float) -> FloatArray:
    """One joint's samples (T,) smoothed by a Gaussian of ``sigma`` samples."""
    if periodic:
        return np.asarray(gaussian_filter1d(x, sigma, mode="wrap"))
    pad = min(int(np.ceil(4.0 * sigma)) + 1, x.shape[0] - 1)
    head = np.clip(2.0 * x[0] - x[pad:0:-1], lo, hi)
    tail = np.clip(2.0 * x[-1] - x[-2:-pad - 2:-1], lo, hi)
    ext = np.concatenate([head, x, tail])
    return np.asarray(gaussian_filter1d(ext, sigma, mode="nearest")[pad:pad + x.shape[0]])


def limit_acceleration(q: FloatArray, fps: float, bound: FloatArray, lower: FloatArray,
                       upper: FloatArray, periodic: bool = False
                       ) -> tuple[FloatArray, Smoothing]:
    """Smooth the joints whose accelerations exceed ``bound``.

    Args:
        q: joint angles [rad], shape (T, J), inside ``[lower, upper]``.
        fps: sample rate [1/s].
        bound: acceleration bound per joint [rad/s^2], shape (J,).
        lower: lower position limits [rad], shape (J,).
        upper: upper position limits [rad], shape (J,).
        periodic: ``q`` is one cycle (smoothing and accelerations wrap around).

    Returns:
        The smoothed angles, shape (T, J), and a :class:`Smoothing` report. A joint the
        widest Gaussian cannot bring under its bound keeps that widest smoothing (the
        report's ``within`` is then false).
    """
    qa = np.asarray(q, dtype=np.float64)
    n, n_j = qa.shape
    out = qa.copy()
    sigmas = np.zeros(n_j)
    before = np.zeros(n_j)
    after = np.zeros(n_j)
    if n < 3:
        return out, Smoothing(tuple(bound.tolist()), tuple(sigmas.tolist()),
                              tuple(before.tolist()), tuple(after.tolist()))
    scale = fps * fps
    for j in range(n_j):
        peak = float(np.abs(second_difference(qa[:, j], periodic)).max()) * scale
        before[j] = after[j] = peak
        if peak <= bound[j]:
            continue
        for sigma_s in SIGMA_LADDER_S:
            sigma = sigma_s * fps
            if not periodic and 4.0 * sigma >= n - 1:
                break
            cand = np.clip(_smooth(qa[:, j], sigma, periodic, lower[j], upper[j]),
                           lower[j], upper[j])
            peak = float(np.abs(second_difference(cand, periodic)).max()) * scale
            out[:, j], sigmas[j], after[j] = cand, sigma_s, peak
            if peak <= bound[j]:
                break
    return out, Smoothing(tuple(bound.tolist()), tuple(sigmas.tolist()),
                          tuple(before.tolist()), tuple(after.tolist()))


def close_cycle(values: FloatArray) -> FloatArray:
    """Add the linear ramp that makes a cycle's wrap step equal its end velocity.

    With ``w = q[0] - q[T-1]`` the wrap step and ``v`` the mean of the first and last
    steps, adding ``c (k / (T - 1) - 1/2)`` to sample ``k`` with ``c = (w - v) (T - 1) / T``
    makes the new wrap step the mean of the new first and last steps (each step grows by
    ``c / (T - 1)``, the wrap shrinks by ``c``); the mean is kept, and a cycle that
    already closes is unchanged.

    Args:
        values: one cycle, shape (T, ...) with T >= 4 (shorter input is returned as is).

    Returns:
        The closed cycle, same shape.
    """
    v = np.asarray(values, dtype=np.float64)
    n = v.shape[0]
    if n < 4:
        return v.copy()
    step = 0.5 * ((v[1] - v[0]) + (v[-1] - v[-2]))
    c = (v[0] - v[-1] - step) * (n - 1) / n
    ramp = (np.arange(n, dtype=np.float64) / (n - 1) - 0.5).reshape((-1,) + (1,) * (v.ndim - 1))
    return np.asarray(v + ramp * c)


def smoothed_trajectory(traj: Trajectory, robot: RobotConfig, legs: RobotLegs,
                        periodic: bool, corrections: dict[str, Any]) -> Trajectory:
    """The trajectory with accelerations limited; what was done goes in ``corrections``."""
    lower, upper = robot.position_limits()
    bound = acceleration_bounds(robot, legs.model)
    q, info = limit_acceleration(traj.q, traj.fps, bound, lower, upper, periodic)
    names = robot.joint_names
    corrections["smoothing"] = {
        "within_bound": info.within,
        "bound_rad_s2": dict(zip(names, info.bound, strict=True)),
        "sigma_s": {n: s for n, s in zip(names, info.sigma_s, strict=True) if s > 0},
        "peak_before_rad_s2": max(info.before, default=0.0),
        "peak_after_rad_s2": max(info.after, default=0.0)}
    return Trajectory.from_samples(q, traj.joint_names, traj.fps, traj.root_pos,
                                   traj.root_quat)
