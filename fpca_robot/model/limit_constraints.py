"""The robot's limits as linear constraints on the coefficients of a robot motion model.

A :class:`~fpca_robot.model.robot_model.RobotMotionModel` synthesizes joint angles that are
affine in the coefficients ``alpha``, and so are their time derivatives. At every check
time the constraints

- position ``q_min <= q_j(t) <= q_max`` and analytic velocity
  ``|dq_j/dt| <= qdot_max`` (``dq/dt = (dq/dtau) / duration``) at ``n_check`` uniform
  normalised times plus every playback frame,
- finite-difference velocity ``|q_j(t_{k+1}) - q_j(t_k)| * fps <= qdot_max`` between
  consecutive playback frames (what a servo commanded frame by frame actually moves),

are rows ``lower <= offset + A alpha <= upper`` (:func:`build_constraints`). Frames of
later cycles fold onto the first cycle's normalised times, so a row's time is within the
first cycle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.errors import SynthesisError
from fpca_robot.model.robot_model import RobotMotionModel

__all__ = ["KINDS", "LimitConstraints", "build_constraints"]

FloatArray = NDArray[np.float64]

KINDS = ("position", "velocity", "step velocity")
"""Row kinds: position [rad], analytic velocity [rad/s], frame-to-frame velocity [rad/s]."""


@dataclass(frozen=True, eq=False)
class LimitConstraints:
    """Rows ``lower <= offset + A alpha <= upper`` and what each row means.

    Attributes:
        a: coefficient rows, shape (n, m).
        offset: value at ``alpha = 0``, shape (n,).
        lower: lower bounds, shape (n,).
        upper: upper bounds, shape (n,).
        kind: index into :data:`KINDS` per row, shape (n,).
        joint: joint index per row, shape (n,).
        time: time [s] within the first cycle per row, shape (n,).
        scale: the limit's size per row (position range [rad] or velocity limit [rad/s]),
            shape (n,).
        n_check: number of distinct check times.
    """

    a: FloatArray
    offset: FloatArray
    lower: FloatArray
    upper: FloatArray
    kind: NDArray[np.int64]
    joint: NDArray[np.int64]
    time: FloatArray
    scale: FloatArray
    n_check: int

    def values(self, alpha: FloatArray) -> FloatArray:
        """Constrained quantities at ``alpha``, shape (n,)."""
        out: FloatArray = self.offset + self.a @ alpha
        return out

    def excess(self, alpha: FloatArray) -> FloatArray:
        """How far each row is outside its bounds (<= 0 inside), shape (n,)."""
        v = self.values(alpha)
        out: FloatArray = np.maximum(v - self.upper, self.lower - v)
        return out


def _limits(model: RobotMotionModel, q_min: ArrayLike, q_max: ArrayLike, qdot_max: ArrayLike
            ) -> tuple[FloatArray, FloatArray, FloatArray]:
    j = model.n_joints
    arrays = []
    for label, value in (("q_min", q_min), ("q_max", q_max), ("qdot_max", qdot_max)):
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
        if arr.shape != (j,) or not np.all(np.isfinite(arr)):
            raise SynthesisError(f"{label} has shape {arr.shape} (or non-finite values); "
                                 f"expected {j} finite numbers for joints "
                                 f"{list(model.joint_names)}")
        arrays.append(arr)
    lo, hi, vel = arrays
    bad = np.flatnonzero(~(lo < hi))
    if bad.size:
        k = int(bad[0])
        raise SynthesisError(f"joint {model.joint_names[k]}: q_min {lo[k]:.6g} rad is not below "
                             f"q_max {hi[k]:.6g} rad")
    bad = np.flatnonzero(~(vel > 0))
    if bad.size:
        k = int(bad[0])
        raise SynthesisError(f"joint {model.joint_names[k]}: qdot_max {vel[k]:.6g} rad/s is "
                             "not positive")
    return lo, hi, vel


def _rows(offset: FloatArray, rows: FloatArray, lo: FloatArray, hi: FloatArray,
          scale: FloatArray, kind: int, times: FloatArray) -> tuple[FloatArray, ...]:
    """Rows of one kind from a map sampled at S times over J joints (row = s * J + j)."""
    s, j = offset.shape
    return (rows, offset.reshape(-1), np.tile(lo, s), np.tile(hi, s),
            np.full(s * j, kind, dtype=np.float64), np.tile(np.arange(j, dtype=np.float64), s),
            np.repeat(times, j), np.tile(scale, s))


def build_constraints(model: RobotMotionModel, duration: float, q_min: ArrayLike,
                      q_max: ArrayLike, qdot_max: ArrayLike, *, n_check: int = 200,
                      fps: float | None = None, cycles: int = 1) -> LimitConstraints:
    """The linear constraints of the limits (see the module docstring).

    Args:
        model: the robot motion model.
        duration: seconds per cycle (or of the clip).
        q_min: lower position limits [rad], shape (J,), in ``model.joint_names`` order.
        q_max: upper position limits [rad], shape (J,).
        qdot_max: velocity limits [rad/s], shape (J,).
        n_check: uniform check times over the normalised cycle (>= 2).
        fps: playback rate [1/s]; its frames (:meth:`RobotMotionModel.frame_times`) are
            checked too, with finite-difference velocities between them.
        cycles: cycles played (periodic models); frames of later cycles fold onto the
            first cycle's normalised times.

    Raises:
        SynthesisError: limits of the wrong shape, min >= max, non-positive velocity
            limits, or a bad duration, rate or ``n_check``.
    """
    lo, hi, vel = _limits(model, q_min, q_max, qdot_max)
    if isinstance(n_check, bool) or not isinstance(n_check, (int, np.integer)) or n_check < 2:
        raise SynthesisError(f"n_check {n_check!r} is not an integer >= 2")
    if not (np.isfinite(duration) and duration > 0):
        raise SynthesisError(f"duration {duration!r} s is not a positive number")
    dense = np.arange(n_check) / n_check if model.periodic else np.linspace(0, 1, n_check)
    parts: list[tuple[FloatArray, ...]] = []
    if fps is not None:
        _, frames = model.frame_times(duration, fps, cycles)
        tau = np.unique(np.round(np.concatenate([dense, frames]), 12))
        # Consecutive frames: one step of constant length, keyed by its first frame.
        steps = np.unique(np.round(frames[:-1], 12))
        dtau = 1.0 / (duration * fps)
        ends = np.minimum(steps + dtau, 1.0) if not model.periodic else steps + dtau
        o0, c0 = model.linear_rows(steps)
        o1, c1 = model.linear_rows(ends)
        parts.append(_rows((o1 - o0) * fps, (c1 - c0) * fps, -vel, vel, vel, 2,
                           steps * duration))
    else:
        tau = dense
    offset, comps = model.linear_rows(tau)
    parts.insert(0, _rows(offset, comps, lo, hi, hi - lo, 0, tau * duration))
    d_off, d_comps = model.linear_rows(tau, derivative=1)
    parts.insert(1, _rows(d_off / duration, d_comps / duration, -vel, vel, vel, 1,
                          tau * duration))
    a, off, lower, upper, kind, joint, times, scale = (np.concatenate(p) for p in zip(*parts,
                                                                                  strict=True))
    return LimitConstraints(np.ascontiguousarray(a), off, lower, upper,
                            kind.astype(np.int64), joint.astype(np.int64), times, scale,
                            int(tau.shape[0]))
