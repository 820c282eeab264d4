"""Stance phases with sub-frame touch-down and lift-off times and a confidence each.

Array-only. Given the stance flags of each foot and its points' world paths (along a
root estimate), each stance phase is reported with

- **Touch-down and lift-off times** between frames. At 30 fps a sprint stance lasts two
  or three frames, so a whole frame of error is a third of the stance. The touch-down of
  a phase that starts at frame ``a`` lies in the step ``a-1 -> a``: a point still at
  ``a`` that approached at the speed of its step before, ``d_prev`` per frame, and moved
  ``d_in < d_prev`` in that step, landed at ``a - 1 + d_in / d_prev``. Likewise a phase
  whose last frame is ``b-1`` lifts off at ``b - d_out / d_next``. The foot's touch-down
  is its first point's, its lift-off its last point's.
- **Ambiguous frames**: frames where the foot's still speed (the slower of its points,
  over the speed scale of the frame) lies between the detector's ``speed_on`` and
  ``speed_off``, so that only the hysteresis decided, or where a second detection (for
  example the first pass of :mod:`fpca_robot.motion.relative_contacts`) disagrees.
- **Confidence** in [0, 1]: the share of unambiguous frames among the phase's frames and
  the frame on each side of it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.motion.contacts import ContactInputError, ContactParams, runs

__all__ = ["StancePhase", "ambiguous_frames", "stance_phases", "still_speed"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class StancePhase(NamedTuple):
    """One stance phase of one foot.

    Attributes:
        foot: foot index.
        start: first stance frame.
        stop: frame after the last stance frame.
        touchdown: sub-frame touch-down time [frames], or ``None`` when the phase starts
            with the clip.
        liftoff: sub-frame lift-off time [frames], or ``None`` when it ends with the clip.
        confidence: share of unambiguous frames around the phase, in [0, 1].
        ambiguous: number of ambiguous frames among them.
    """

    foot: int
    start: int
    stop: int
    touchdown: float | None
    liftoff: float | None
    confidence: float
    ambiguous: int


def _check(world: ArrayLike, stance: ArrayLike) -> tuple[FloatArray, BoolArray]:
    w = np.asarray(world, dtype=np.float64)
    s = np.asarray(stance, dtype=bool)
    if w.ndim != 4 or w.shape[-1] != 3 or s.shape != w.shape[:2]:
        raise ContactInputError(f"foot points have shape {w.shape} and stance {s.shape}; "
                                "expected (T, feet, points, 3) and (T, feet)")
    if not np.all(np.isfinite(w)):
        raise ContactInputError("foot points contain NaN or infinity")
    return w, s


def still_speed(world: ArrayLike, fps: float,
                speed_scale: ArrayLike | None = None) -> FloatArray:
    """Per frame and foot, the slower point's one-sided speed over the speed scale [m/s].

    Args:
        world: foot points [m], shape (T, F, P, 3).
        fps: frame rate [1/s].
        speed_scale: factor of the speed thresholds per frame, shape (T,) or scalar.

    Returns:
        Speeds, shape (T, F): per point the smaller of the backward and forward
        differences (as the detector measures), then the smallest over the points.
    """
    w = np.asarray(world, dtype=np.float64)
    if w.shape[0] < 2:
        return np.zeros(w.shape[:2])
    step = np.linalg.norm(np.diff(w, axis=0), axis=-1) * fps          # (T-1, F, P)
    one_sided = np.minimum(np.concatenate([step[:1], step]), np.concatenate([step, step[-1:]]))
    speed = one_sided.min(axis=-1)
    if speed_scale is not None:
        scale = np.broadcast_to(np.asarray(speed_scale, dtype=np.float64), (w.shape[0],))
        speed = speed / scale[:, None]
    return np.asarray(speed, dtype=np.float64)


def ambiguous_frames(world: ArrayLike, stance: ArrayLike, fps: float, params: ContactParams,
                     speed_scale: ArrayLike | None = None,
                     other: ArrayLike | None = None) -> BoolArray:
    """Frames whose stance flag only the hysteresis, or a disagreement, decided.

    Args:
        world: foot points [m], shape (T, F, P, 3).
        stance: stance flags, shape (T, F).
        fps: frame rate [1/s].
        params: the detector's thresholds.
        speed_scale: factor of the speed thresholds per frame, shape (T,) or scalar.
        other: stance flags of a second detection, shape (T, F); frames where they differ
            are ambiguous too.

    Returns:
        Flags, shape (T, F).
    """
    w, s = _check(world, stance)
    q = still_speed(w, fps, speed_scale)
    amb = (q >= params.speed_on) & (q <= params.speed_off)
    if other is not None:
        o = np.asarray(other, dtype=bool)
        if o.shape != s.shape:
            raise ContactInputError(f"second stance flags have shape {o.shape}, expected "
                                    f"{s.shape}")
        amb |= o != s
    return np.asarray(amb, dtype=bool)


def _touchdown(pts: FloatArray, a: int, still: BoolArray) -> float:
    """Sub-frame touch-down in the step ``a-1 -> a`` of the still points ``pts[:, still]``."""
    times = []
    for k in np.flatnonzero(still):
        d_in = float(np.linalg.norm(pts[a, k] - pts[a - 1, k]))
        d_prev = float(np.linalg.norm(pts[a - 1, k] - pts[a - 2, k])) if a >= 2 else d_in
        times.append(a - 1 + (min(1.0, d_in / d_prev) if d_prev > 1e-12 else 0.0))
    return min(times) if times else float(a)


def _liftoff(pts: FloatArray, b: int, still: BoolArray) -> float:
    """Sub-frame lift-off in the step ``b-1 -> b`` of the still points ``pts[:, still]``."""
    n = pts.shape[0]
    times = []
    for k in np.flatnonzero(still):
        d_out = float(np.linalg.norm(pts[b, k] - pts[b - 1, k]))
        d_next = float(np.linalg.norm(pts[b + 1, k] - pts[b, k])) if b + 1 < n else d_out
        times.append(b - (min(1.0, d_out / d_next) if d_next > 1e-12 else 0.0))
    return max(times) if times else float(b - 1)


def stance_phases(world: ArrayLike, stance: ArrayLike, fps: float, params: ContactParams,
                  speed_scale: ArrayLike | None = None,
                  other: ArrayLike | None = None) -> list[StancePhase]:
    """Every stance phase of every foot, in foot then time order.

    Args:
        world: foot points along the root path the contacts were detected on [m],
            shape (T, F, P, 3).
        stance: stance flags, shape (T, F).
        fps: frame rate [1/s].
        params: the detector's thresholds (a point is still below ``speed_off``).
        speed_scale: factor of the speed thresholds per frame, shape (T,) or scalar.
        other: stance flags of a second detection, shape (T, F), or ``None``.

    Returns:
        The phases (:class:`StancePhase`).

    Raises:
        ContactInputError: malformed points or flags.
    """
    w, s = _check(world, stance)
    n = s.shape[0]
    amb = ambiguous_frames(w, s, fps, params, speed_scale, other)
    step = np.linalg.norm(np.diff(w, axis=0), axis=-1) * fps          # (T-1, F, P)
    scale = (np.ones(n) if speed_scale is None
             else np.broadcast_to(np.asarray(speed_scale, dtype=np.float64), (n,)))
    out = []
    for f in range(s.shape[1]):
        for a, b, on in runs(s[:, f]):
            if not on:
                continue
            td = lo = None
            if a > 0:
                speed_in = step[a, f] if a < n - 1 else step[a - 1, f]
                td = _touchdown(w[:, f], a, speed_in / scale[a] <= params.speed_off)
            if b < n:
                speed_out = step[b - 2, f] if b >= 2 else step[b - 1, f]
                lo = _liftoff(w[:, f], b, speed_out / scale[b - 1] <= params.speed_off)
            lo_w, hi_w = max(a - 1, 0), min(b + 1, n)
            k = int(amb[lo_w:hi_w, f].sum())
            out.append(StancePhase(f, a, b, td, lo, 1.0 - k / (hi_w - lo_w), k))
    return out
