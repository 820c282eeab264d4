"""Stance from the slowest moment of each stride, at any speed and frame rate.

Array-only. The contact detector calls a foot still below a speed threshold that grows with
the travel speed (:mod:`fpca_robot.motion.contact_scales`); how fast a stance foot seems to
move along a *guessed* root path, though, depends on how well that path follows the body
within a stride, which at sprint speed and 30 fps is a share of the speed that no single
threshold fits (a stance of two or three frames, the body braking at touch-down and pushing
off after it). A threshold chosen on runs then misses sprint stances, the body flies for
too long and the root overshoots.

Another property of running holds at every speed: a foot on the ground is the slowest it
gets in its stride, while in swing it moves forward faster than the body (on average the
stride length over the swing time, more than the travel speed). So a frame where a foot's
speed (along the path horizontally, relative to the pelvis vertically) has a local
minimum (in time, between two frames) well under the travel speed ``v(t)``,
below :data:`DIP_FRACTION` ``* v(t)``, with the foot low under the pelvis (within the
detector's ``air_margin`` of its lowest), is a stance frame whatever the thresholds say.
:func:`dip_speed_scales` turns those frames into a per-foot speed factor for the detector,
raised exactly where a dip must count as still, so the detector's hysteresis, height rules
and clean-up still decide the phase around it. At walking speed ``DIP_FRACTION * v`` is
under the detector's own floor; the caller applies the dips only above the speed of
:data:`DIP_FROUDE`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.motion.contact_phases import still_speed
from fpca_robot.motion.contacts import ContactInputError, ContactParams

__all__ = ["DIP_FRACTION", "DIP_FROUDE", "dip_speed_scales", "stride_dips"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

DIP_FRACTION = 1 / 3
"""A foot at a local minimum of its speed under this share of the travel speed is on the
ground: a swinging foot moves faster than the body, a stance foot along a guessed path at
most a fifth of it at sprint speed (0.2 v measured at 30 fps on the shared runs played 2-3
times faster, against 1-2 v for a foot in swing)."""

DIP_FROUDE = 1.0
"""The dips count where the Froude number ``v^2 / (g L)`` of the travel speed is at least
this: at 1 the centripetal acceleration of the pelvis vaulting over a straight stance leg
would exceed gravity, so no one walks that fast and every stride has a flight and a
stance per foot. Slower, a walk's double support and a body that nearly stops in it
(the guessed path running ahead of it) make slow moments of a swinging foot, and the
detector's thresholds, which fit walks, decide alone."""


def _dip_speed(world: FloatArray, rel: FloatArray, fps: float, up: int) -> FloatArray:
    """Still speed (:func:`still_speed`) with the heights taken relative to the pelvis.

    Along a guessed path the heights are unknown; relative to the pelvis they are not,
    and a foot still above the ground drops fast to land (3-4 m/s at 30 fps in a run)
    while the pelvis moves up and down at well under a metre per second.
    """
    w = world.copy()
    w[..., up] = rel[..., up]
    return still_speed(w, fps)


def stride_dips(world: ArrayLike, rel: ArrayLike, travel_speed: ArrayLike, fps: float,
                params: ContactParams, *, up: int = 1,
                fraction: float = DIP_FRACTION) -> BoolArray:
    """Frames where a foot's speed dips, low and slow, to a stride's stance.

    Args:
        world: foot points along the path the contacts are detected on [m], shape
            (T, F, P, 3) (their heights are not read: those relative to the pelvis are).
        rel: the same points relative to the pelvis, world-oriented [m], shape (T, F, P, 3);
            their heights tell a low foot from a raised one.
        travel_speed: the body's horizontal speed per frame [m/s], shape (T,).
        fps: frame rate [1/s].
        params: the detector's thresholds (``air_margin`` bounds how high a dip may be
            above the foot's lowest point relative to the pelvis over the clip).
        up: index of the vertical axis.
        fraction: a dip is slower than ``fraction * travel_speed``.

    Returns:
        Flags, shape (T, F).

    Raises:
        ContactInputError: shapes disagree, non-finite values, bad rate or fraction.
    """
    w = np.asarray(world, dtype=np.float64)
    r = np.asarray(rel, dtype=np.float64)
    v = np.asarray(travel_speed, dtype=np.float64)
    if w.ndim != 4 or w.shape != r.shape or v.shape != w.shape[:1]:
        raise ContactInputError(f"stride dips: foot points {w.shape}, relative points "
                                f"{r.shape} and travel speed {v.shape} must be (T, F, P, 3), "
                                "(T, F, P, 3) and (T,)")
    if not (np.all(np.isfinite(w)) and np.all(np.isfinite(r)) and np.all(np.isfinite(v))):
        raise ContactInputError("stride dips: points or travel speed contain NaN or infinity")
    if not (np.isfinite(fps) and fps > 0):
        raise ContactInputError(f"frame rate {fps!r}: expected a positive number")
    if not (np.isfinite(fraction) and 0 < fraction < 1):
        raise ContactInputError(f"dip fraction {fraction!r}: expected a number in (0, 1)")
    n = w.shape[0]
    if n < 3:
        return np.zeros(w.shape[:2], dtype=bool)
    q = _dip_speed(w, r, fps, up)                                     # (T, F)
    # a minimum between two frames: the first and last frames have one side only
    local_min = np.zeros(q.shape, dtype=bool)
    local_min[1:-1] = (q[1:-1] <= q[:-2]) & (q[1:-1] <= q[2:])
    low = r[..., up].min(axis=2)                                      # (T, F)
    near_floor = low <= low.min(axis=0, keepdims=True) + params.air_margin
    return np.asarray(local_min & near_floor & (q < fraction * np.maximum(v, 0.0)[:, None]),
                      dtype=bool)


def dip_speed_scales(world: ArrayLike, rel: ArrayLike, travel_speed: ArrayLike, fps: float,
                     params: ContactParams, speed_scale: ArrayLike | None, *, up: int = 1,
                     fraction: float = DIP_FRACTION) -> FloatArray:
    """Per foot, the detector's speed factor raised so that every stride dip is still.

    Args:
        world: foot points along the detection path [m], shape (T, F, P, 3).
        rel: the points relative to the pelvis [m], shape (T, F, P, 3).
        travel_speed: the body's horizontal speed per frame [m/s], shape (T,).
        fps: frame rate [1/s].
        params: the detector's thresholds.
        speed_scale: the detector's speed factor per frame, shape (T,), or ``None`` (1).
        up: index of the vertical axis.
        fraction: see :func:`stride_dips`.

    Returns:
        Factors, shape (T, F): ``speed_scale`` except at the dips, where the foot's
        slower point falls just under ``speed_on``.
    """
    w = np.asarray(world, dtype=np.float64)
    n, n_feet = w.shape[:2]
    base = (np.ones(n) if speed_scale is None
            else np.broadcast_to(np.asarray(speed_scale, dtype=np.float64), (n,)))
    out = np.repeat(base[:, None], n_feet, axis=1)
    if params.speed_on <= 0:
        return out
    dips = stride_dips(w, rel, travel_speed, fps, params, up=up, fraction=fraction)
    need = still_speed(w, fps) / params.speed_on * (1 + 1e-6)   # as the detector measures
    return np.asarray(np.where(dips, np.maximum(out, need), out), dtype=np.float64)
