"""Joint position and velocity limits on robot trajectories, never silently.

:func:`apply_limits` returns a trajectory whose every sample is inside the position limits
and whose every finite-difference velocity is inside the velocity limits, together with a
:class:`LimitReport` that says, per joint, how many samples had to change and how far the
request was over. Velocities are enforced by a symmetric rate limiter: the mean of a
forward and a backward rate-limited pass. Each pass is feasible (inside the position box,
steps no larger than ``v_max / fps``) and the feasible set is convex, so the mean is
feasible too, without the lag of a one-sided limiter. With ``time_scale=True`` the motion
is first slowed uniformly by the factor that brings the largest velocity ratio to 1, so the
velocity limits hold without changing the path.

A *periodic* trajectory (one cycle: the sample after the last is the first again) is
limited circularly: the step from the last sample back to the first counts as a step, the
rate limiter runs around the cycle until it repeats, and time scaling resamples the cycle
to a whole number of samples (the factor rounds up to ``T' / T``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fpca_robot.errors import RetargetError
from fpca_robot.retarget.smoothing import second_difference
from fpca_robot.robot.trajectory import Trajectory

__all__ = ["JointLimits", "LimitReport", "apply_limits", "periodic_length", "retime",
           "retime_periodic", "retime_trajectory", "velocity_ratio"]

FloatArray = NDArray[np.float64]

_CHANGED_TOL = 1e-9
_STEP_MARGIN = 1.0 - 1e-9


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Per-joint limits of a robot.

    Attributes:
        names: joint names, shape (J,).
        lower: lower position limits [rad], shape (J,).
        upper: upper position limits [rad], shape (J,), each > lower.
        velocity: velocity limits [rad/s], shape (J,), each > 0.
        acceleration: acceleration limits [rad/s^2], shape (J,), or ``None`` (reported
            only, not enforced).
    """

    names: tuple[str, ...]
    lower: FloatArray
    upper: FloatArray
    velocity: FloatArray
    acceleration: FloatArray | None = None

    def __post_init__(self) -> None:
        n = len(self.names)
        for name in ("lower", "upper", "velocity", "acceleration"):
            value = getattr(self, name)
            if value is None:
                continue
            arr = np.asarray(value, dtype=np.float64)
            object.__setattr__(self, name, arr)
            if arr.shape != (n,):
                raise RetargetError(f"joint limits: {name} has shape {arr.shape}, expected "
                                    f"({n},) for joints {list(self.names)}")
            if not np.all(np.isfinite(arr)):
                raise RetargetError(f"joint limits: {name} contains NaN or infinity")
        bad = np.nonzero(self.upper <= self.lower)[0]
        if bad.size:
            j = int(bad[0])
            raise RetargetError(f"joint {self.names[j]}: position limits [{self.lower[j]}, "
                                f"{self.upper[j]}] have min >= max")
        bad = np.nonzero(self.velocity <= 0)[0]
        if bad.size:
            j = int(bad[0])
            raise RetargetError(f"joint {self.names[j]}: velocity limit {self.velocity[j]} "
                                "rad/s is not positive")


@dataclass(frozen=True)
class LimitReport:
    """What :func:`apply_limits` changed.

    Attributes:
        joint_names: joints, in trajectory order.
        limited_samples: per joint, output samples that differ from the requested motion
            (after time scaling, if any).
        position_limited: per joint, requested samples outside the position limits.
        velocity_limited: per joint, samples the rate limiter moved.
        max_velocity_ratio: largest ``|qdot| / v_max`` of the request (before limiting).
        max_velocity_joint: the joint where it occurs.
        output_max_velocity_ratio: the same ratio on the output (<= 1).
        time_scale: factor by which the motion was slowed (1.0 = not slowed).
        max_acceleration_ratio: largest ``|qddot| / a_max`` of the output, or ``None``
            where no acceleration limits are given.
    """

    joint_names: tuple[str, ...]
    limited_samples: dict[str, int]
    position_limited: dict[str, int]
    velocity_limited: dict[str, int]
    max_velocity_ratio: float
    max_velocity_joint: str
    output_max_velocity_ratio: float
    time_scale: float = 1.0
    max_acceleration_ratio: float | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def total_limited(self) -> int:
        """Sum of ``limited_samples`` over joints."""
        return int(sum(self.limited_samples.values()))

    def to_json(self) -> dict[str, Any]:
        """The report as JSON-ready values."""
        return {
            "limited_samples": dict(self.limited_samples),
            "position_limited": dict(self.position_limited),
            "velocity_limited": dict(self.velocity_limited),
            "max_velocity_ratio": self.max_velocity_ratio,
            "max_velocity_joint": self.max_velocity_joint,
            "output_max_velocity_ratio": self.output_max_velocity_ratio,
            "time_scale": self.time_scale,
            "max_acceleration_ratio": self.max_acceleration_ratio,
        }


def velocity_ratio(q: FloatArray, fps: float, v_max: FloatArray,
                   periodic: bool = False) -> FloatArray:
    """Finite-difference speed over the limit, ``|q[k+1] - q[k]| * fps / v_max``.

    Args:
        q: joint angles [rad], shape (T, J).
        fps: sample rate [1/s].
        v_max: velocity limits [rad/s], shape (J,).
        periodic: also count the step from the last sample to the first.

    Returns:
        Ratios, shape (T - 1, J), or (T, J) when periodic.
    """
    steps = np.diff(q, axis=0, append=q[:1]) if periodic and q.shape[0] > 1 else \
        np.diff(q, axis=0)
    return np.abs(steps) * fps / v_max


def _rate_limit(q: FloatArray, step: FloatArray) -> FloatArray:
    """Symmetric rate limit: mean of forward and backward passes, ``|dq| <= step``."""
    n = q.shape[0]
    fwd = q.copy()
    bwd = q.copy()
    for k in range(1, n):
        fwd[k] = np.clip(q[k], fwd[k - 1] - step, fwd[k - 1] + step)
        r = n - 1 - k
        bwd[r] = np.clip(q[r], bwd[r + 1] - step, bwd[r + 1] + step)
    return 0.5 * (fwd + bwd)


def _rate_limit_circular(q: FloatArray, step: FloatArray) -> FloatArray:
    """:func:`_rate_limit` around a cycle: each pass runs until it repeats itself.

    A pass is started from the cycle's own samples and run round and round (at most a few
    turns); once a turn's end state equals the previous turn's, the pass is a fixed point
    and its wrap step is inside the limit like every other step.
    """
    n = q.shape[0]

    def one_way(x: FloatArray) -> FloatArray:
        y = x.copy()
        prev = x[-1].copy()
        for _ in range(8):
            for k in range(n):
                y[k] = np.clip(x[k], prev - step, prev + step)
                prev = y[k]
            if np.all(np.abs(y[0] - np.clip(x[0], y[-1] - step, y[-1] + step)) < 1e-15):
                break
        return y

    fwd = one_way(q)
    bwd = one_way(q[::-1])[::-1]
    return 0.5 * (fwd + bwd)


def _time_scale_factor(q: FloatArray, fps: float, v_max: FloatArray,
                       periodic: bool = False) -> float:
    """Slow-down factor >= 1 that brings the largest velocity ratio to (just under) 1."""
    if q.shape[0] < 2:
        return 1.0
    worst = float(velocity_ratio(q, fps, v_max, periodic).max())
    return max(1.0, worst / _STEP_MARGIN) if worst > _STEP_MARGIN else 1.0


def periodic_length(n: int, factor: float) -> int:
    """Samples of a cycle of ``n`` samples slowed by at least ``factor``: ``ceil(n f)``."""
    return max(n, int(np.ceil(n * factor - 1e-9)))


def retime_periodic(values: FloatArray, n_out: int,
                    after_last: FloatArray | None = None) -> FloatArray:
    """Resample one cycle of ``n`` samples to ``n_out`` samples (linear interpolation).

    Output sample ``k`` is at input time ``k n / n_out``; between the last sample and the
    end of the cycle the interpolation runs to ``after_last`` (the sample after the last:
    the first again by default, or e.g. the first plus a cycle's travel).

    Args:
        values: samples of one cycle, shape (T, ...).
        n_out: output samples (>= 1).
        after_last: the sample after the last, shape (...); default ``values[0]``.

    Returns:
        Samples, shape (n_out, ...).
    """
    n = values.shape[0]
    if n_out == n or n < 2:
        return values.copy()
    nxt = values[0] if after_last is None else after_last
    ext = np.concatenate([values, np.asarray(nxt, dtype=np.float64)[None]], axis=0)
    src = np.arange(n_out, dtype=np.float64) * (n / n_out)
    i0 = np.clip(np.floor(src).astype(np.int64), 0, n - 1)
    w = (src - i0).reshape((-1,) + (1,) * (values.ndim - 1))
    return (1.0 - w) * ext[i0] + w * ext[i0 + 1]


def retime(values: FloatArray, factor: float) -> FloatArray:
    """Slow a uniformly sampled signal by ``factor`` (linear interpolation, same rate).

    Linear interpolation keeps every value inside the range of its neighbours and every
    step no larger than the largest original step divided by ``factor``.

    Args:
        values: samples, shape (T, ...).
        factor: slow-down factor >= 1.

    Returns:
        Samples, shape (T', ...) with ``T' = floor((T - 1) * factor) + 1``.
    """
    n = values.shape[0]
    if factor == 1.0 or n < 2:
        return values.copy()
    n_out = int(np.floor((n - 1) * factor + 1e-9)) + 1
    src = np.arange(n_out, dtype=np.float64) / factor
    i0 = np.clip(np.floor(src).astype(np.int64), 0, n - 2)
    w = (src - i0).reshape((-1,) + (1,) * (values.ndim - 1))
    return (1.0 - w) * values[i0] + w * values[i0 + 1]


def _retime_quat(quat: FloatArray, factor: float) -> FloatArray:
    """Retime unit quaternions (wxyz) by normalised linear interpolation."""
    q = quat.copy()
    for k in range(1, q.shape[0]):
        if np.dot(q[k], q[k - 1]) < 0:
            q[k] = -q[k]
    out = retime(q, factor)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def _retime_root(traj: Trajectory, factor: float, periodic: bool
                 ) -> tuple[FloatArray | None, FloatArray | None]:
    """The root path on the retimed clock (a cycle's next sample extrapolated linearly)."""
    pos, quat = traj.root_pos, traj.root_quat
    if not periodic:
        return (None if pos is None else retime(pos, factor),
                None if quat is None else _retime_quat(quat, factor))
    n_out = periodic_length(traj.n_frames, factor)
    new_pos = None if pos is None else retime_periodic(pos, n_out, 2.0 * pos[-1] - pos[-2])
    new_quat = None
    if quat is not None:
        q = quat.copy()
        for k in range(1, q.shape[0]):
            if np.dot(q[k], q[k - 1]) < 0:
                q[k] = -q[k]
        new_quat = retime_periodic(q, n_out, q[-1])
        new_quat /= np.linalg.norm(new_quat, axis=1, keepdims=True)
    return new_pos, new_quat


def retime_trajectory(traj: Trajectory, factor: float, periodic: bool = False
                      ) -> tuple[Trajectory, float]:
    """Slow a whole trajectory (joints and root path) uniformly, at the same rate.

    Args:
        traj: the trajectory (uniformly sampled at ``traj.fps``).
        factor: slow-down factor >= 1.
        periodic: the trajectory is one cycle: it is resampled to ``ceil(T factor)``
            samples of one cycle (see :func:`periodic_length`).

    Returns:
        The slowed trajectory and the factor applied (a cycle's rounds up to ``T' / T``).

    Raises:
        RetargetError: a factor below 1 or not finite.
    """
    if not np.isfinite(factor) or factor < 1.0:
        raise RetargetError(f"time scale factor {factor} is not a slow-down; expected a "
                            "finite factor >= 1")
    periodic = periodic and traj.n_frames >= 3
    if periodic:
        n_out = periodic_length(traj.n_frames, factor)
        factor = n_out / traj.n_frames
        q = retime_periodic(traj.q, n_out)
    else:
        q = retime(traj.q, factor)
    root_pos, root_quat = _retime_root(traj, factor, periodic)
    return Trajectory.from_samples(q, traj.joint_names, traj.fps, root_pos, root_quat), factor


def apply_limits(traj: Trajectory, limits: JointLimits, time_scale: bool = False, *,
                 periodic: bool = False) -> tuple[Trajectory, LimitReport]:
    """Bring a trajectory inside position and velocity limits, and say what changed.

    Args:
        traj: the requested robot motion (uniformly sampled at ``traj.fps``).
        limits: the robot's limits; ``limits.names`` must equal ``traj.joint_names``.
        time_scale: slow the motion uniformly so the velocity limits hold without
            changing the path (the output then has more samples at the same rate).
        periodic: the trajectory is one cycle (the sample after the last is the first,
            but for the root's horizontal travel and heading): limits apply around the
            cycle, and time scaling keeps it one cycle of ``ceil(T factor)`` samples.

    Returns:
        The limited trajectory and the report.

    Raises:
        RetargetError: the joint names of the trajectory and the limits differ.
    """
    if traj.joint_names != limits.names:
        raise RetargetError(f"joint limits are for {list(limits.names)}, the trajectory has "
                            f"{list(traj.joint_names)}")
    fps = traj.fps
    q_req = traj.q
    names = traj.joint_names
    periodic = periodic and traj.n_frames >= 3
    ratio_in = velocity_ratio(q_req, fps, limits.velocity, periodic)
    if ratio_in.size:
        flat = int(np.argmax(ratio_in))
        worst_in = float(ratio_in.reshape(-1)[flat])
        worst_joint = names[flat % len(names)]
    else:
        worst_in, worst_joint = 0.0, names[0]
    outside = (q_req < limits.lower) | (q_req > limits.upper)
    q_box = np.clip(q_req, limits.lower, limits.upper)

    factor = _time_scale_factor(q_box, fps, limits.velocity, periodic) if time_scale \
        else 1.0
    step = limits.velocity / fps * _STEP_MARGIN
    if periodic:
        n_out = periodic_length(traj.n_frames, factor)
        factor = n_out / traj.n_frames
        reference = retime_periodic(q_req, n_out)
        q_box = retime_periodic(q_box, n_out)
        q_out = _rate_limit_circular(q_box, step)
    else:
        reference = retime(q_req, factor)
        q_box = retime(q_box, factor)
        q_out = _rate_limit(q_box, step)
    q_out = np.clip(q_out, limits.lower, limits.upper)
    root_pos, root_quat = _retime_root(traj, factor, periodic)
    out = Trajectory.from_samples(q_out, names, fps, root_pos, root_quat)

    ratio_out = velocity_ratio(q_out, fps, limits.velocity, periodic)
    acc_ratio = None
    if limits.acceleration is not None and q_out.shape[0] >= 3:
        acc = np.abs(second_difference(q_out, periodic)) * fps * fps
        acc_ratio = float((acc / limits.acceleration).max())
    changed = np.abs(q_out - reference) > _CHANGED_TOL
    rate_moved = np.abs(q_out - q_box) > _CHANGED_TOL
    report = LimitReport(
        joint_names=names,
        limited_samples={n: int(c) for n, c in zip(names, changed.sum(axis=0), strict=True)},
        position_limited={n: int(c) for n, c in zip(names, outside.sum(axis=0), strict=True)},
        velocity_limited={n: int(c) for n, c in zip(names, rate_moved.sum(axis=0), strict=True)},
        max_velocity_ratio=worst_in,
        max_velocity_joint=worst_joint,
        output_max_velocity_ratio=float(ratio_out.max()) if ratio_out.size else 0.0,
        time_scale=factor,
        max_acceleration_ratio=acc_ratio,
    )
    return out, report
