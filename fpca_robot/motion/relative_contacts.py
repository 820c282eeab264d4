"""Foot contacts from pelvis-relative foot motion alone, without a root path.

A stance foot stands still in the world, so relative to the pelvis it moves backward at
the body's travel speed; a swinging foot moves forward relative to the pelvis, and in a
flight phase no foot moves backward that fast. The travel velocity is not known (the
root path is what is being estimated), but it changes slowly over a stride, so it is
taken as the upper envelope of the feet's backward speeds relative to the pelvis:

1. **Heading**: the direction of travel of the lowest-point path (the lowest foot point
   of each frame kept still), smoothed over a few strides.
2. **Travel speed**: per frame, the fastest backward speed along the heading of any foot
   point relative to the pelvis; its running maximum over ``window_s`` (which always
   holds a stance frame, a flight of a run lasting about 0.2 s), then its running mean
   over the same window.
3. **Guessed path**: the travel velocity integrated, horizontal only (the heights along
   it are unknown).
4. **Contacts**: the ordinary heel-and-toe detector
(:func:`fpca_robot.motion.contacts.detect_foot_contacts`)
   on the horizontal foot motion along the guessed path. The travel speed within a
   stride varies about its envelope by a share of the speed itself, so the speed
   thresholds are looser than on a true world path and follow the clip's leg length and
   travel speed (:func:`relative_scales`, :mod:`fpca_robot.motion.contact_scales`); fixed thresholds
   (:data:`RELATIVE_CONTACT_PARAMS`) are still accepted. With scaled thresholds, above
   Froude 1 every stride dip of a foot's speed (:mod:`fpca_robot.motion.stride_dips`)
   counts as still too: at sprint speed the guessed path strays from the body within a
   stride by more than any one travel share of the thresholds allows.
5. **Long flights**: a flight longer than :data:`MAX_FLIGHT_S` is not one (the envelope
   was wrong there: a foot gesturing or sliding low while the body stays); inside it the
   contacts come from the lowest-point path instead.

:func:`refine_contacts` repeats step 4 along a root path estimated from these contacts
(:func:`fpca_robot.motion.root.estimate_root`), its horizontal velocity smoothed over ``smooth_s``:
the estimate holds its stance feet exactly still whatever the contacts, so unsmoothed it
would only confirm them, while smoothing keeps the ballistic flights and the travel speed
that the first contacts gave.

Limits: the envelope cannot follow a body that nearly stops within every stride. The
built-in demo gaits (:mod:`fpca_robot.demo.family`) do: their pelvis slows to about zero in
double support, and on their stairs the trailing foot swings back as it lifts, so that
foot, not the stance foot, moves backward at the envelope's speed; false flights of
0.1-0.2 s appear and the stair clips measure 20-38 cm/m (walks 2.4-2.7, jogs 0.3-2.6,
shuffles 0.2). Human mocap walks and runs vary their speed much less.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import maximum_filter1d, uniform_filter1d

from fpca_robot.motion.contact_phases import still_speed
from fpca_robot.motion.contact_scales import (
    GRAVITY,
    ContactScales,
    ScaleRules,
    contact_scales,
    leg_length,
)
from fpca_robot.motion.contacts import ContactInputError, ContactParams, detect_foot_contacts, runs
from fpca_robot.motion.root import lowest_point_root
from fpca_robot.motion.stride_dips import DIP_FROUDE, dip_speed_scales

__all__ = [
    "MAX_FLIGHT_S",
    "RELATIVE_CONTACT_PARAMS",
    "guessed_path",
    "pelvis_relative_contacts",
    "relative_scales",
    "smoothed_path",
    "thresholds",
    "refine_contacts",
    "travel_velocity",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

RELATIVE_CONTACT_PARAMS = ContactParams(speed_on=0.5, speed_off=0.8)
"""Fixed contact thresholds on the guessed world paths (the default before the scaled
ones; they find no stance in a 10 m/s sprint). Over
the 46 Bandai clips, with ``window_s`` 0.2 s and one refinement, speeds (0.4, 0.7),
(0.5, 0.8) and (0.6, 0.9) m/s all keep the runs under 2.7 cm/m and the walks under 0.31;
(0.3, 0.5), the thresholds on true world paths, leaves runs up to 10.7 and walks up to
4.2, and (0.8, 1.2) runs up to 4.6. (0.5, 0.8) is the middle and the best on the CMU
clips (``benchmarks/root_accuracy.py --contacts``)."""

WINDOW_S = 0.2
"""Window of the travel speed's running maximum and mean [s]."""

HEADING_WINDOW_S = 0.8
"""Window over which the heading is smoothed [s] (about a stride)."""

MAX_FLIGHT_S = 0.3
"""Longest flight [s]: a ballistic flight of duration ``d`` lifts the pelvis by
``g d^2 / 8`` above take-off, 0.11 m for 0.3 s; a run's flights last 0.1-0.2 s. Where the
travel velocity is poor (a foot sliding or gesturing low while the body stays), the
guessed path makes the stance foot move and a long false flight appears; inside such a
stretch the contacts come from the lowest-point path instead."""

RUN_FROUDE = 0.5
"""Froude number ``v^2 / (g L)`` of the walk-run transition: slower bodies walk, with a
foot always on the ground, so trimming a stance's ends never opens a flight there."""

SMOOTH_S = 0.1
"""Half-width of the smoothing of the estimated root velocity in :func:`refine_contacts` [s]."""


def _check(rel: ArrayLike, fps: float, up: int) -> FloatArray:
    p = np.asarray(rel, dtype=np.float64)
    if p.ndim != 4 or p.shape[-1] != 3 or p.shape[0] < 2 or p.shape[2] < 2:
        raise ContactInputError(f"pelvis-relative foot points have shape {p.shape}, "
                                "expected (T >= 2, feet, points >= 2 (heel, toe), 3)")
    if not np.all(np.isfinite(p)):
        bad = int(np.argmax(~np.isfinite(p).reshape(p.shape[0], -1).all(axis=1)))
        raise ContactInputError(f"pelvis-relative foot points contain NaN or infinity at "
                                f"frame {bad}")
    if not (np.isfinite(fps) and fps > 0):
        raise ContactInputError(f"frame rate {fps!r}: expected a positive number")
    if up not in (0, 1, 2):
        raise ContactInputError(f"up axis index {up!r}: expected 0, 1 or 2")
    return p


def _frames(seconds: float, fps: float) -> int:
    return max(1, int(round(seconds * fps)))


def travel_velocity(rel: ArrayLike, fps: float, *, up: int = 1,
                    window_s: float = WINDOW_S) -> FloatArray:
    """The body's horizontal travel velocity from the feet's motion relative to the pelvis.

    Args:
        rel: foot points relative to the pelvis, world-oriented [m], shape (T, F, P, 3).
        fps: frame rate [1/s].
        up: index of the vertical axis.
        window_s: window of the speed envelope's running maximum and mean [s].

    Returns:
        Velocities [m/s], shape (T, 3) (zero along ``up``).

    Raises:
        ContactInputError: malformed points, rate or axis.
    """
    p = _check(rel, fps, up)
    n = p.shape[0]
    horiz = [k for k in range(3) if k != up]
    flat = p.reshape(n, -1, 3)
    low = np.argmin(flat[:-1, :, up], axis=1)
    rows = np.arange(n - 1)
    base = -(flat[1:][rows, low] - flat[:-1][rows, low])[:, horiz] * fps
    base = np.concatenate([base, base[-1:]])
    heading = uniform_filter1d(base, 2 * _frames(HEADING_WINDOW_S / 2, fps) + 1, axis=0,
                               mode="nearest")
    norm = np.linalg.norm(heading, axis=1, keepdims=True)
    heading = np.where(norm > 1e-9, heading / np.maximum(norm, 1e-9), 0.0)
    vel = np.gradient(flat[..., horiz], axis=0) * fps                  # (T, F*P, 2)
    backward = (-np.einsum("tpc,tc->tp", vel, heading)).max(axis=1)
    w = 2 * _frames(window_s, fps) + 1
    speed = uniform_filter1d(maximum_filter1d(backward, w, mode="nearest"), w,
                             mode="nearest")
    out = np.zeros((n, 3))
    out[:, horiz] = np.maximum(speed, 0.0)[:, None] * heading
    return out


def guessed_path(rel: ArrayLike, fps: float, *, up: int = 1,
                 window_s: float = WINDOW_S) -> FloatArray:
    """A horizontal root path to detect contacts along: the travel velocity integrated.

    Args:
        rel: foot points relative to the pelvis, world-oriented [m], shape (T, F, P, 3).
        fps: frame rate [1/s].
        up: index of the vertical axis.
        window_s: window of the speed envelope [s].

    Returns:
        Root positions [m], shape (T, 3), from the origin; zero along ``up``.
    """
    p = _check(rel, fps, up)
    vel = travel_velocity(p, fps, up=up, window_s=window_s)
    return np.asarray(np.concatenate([np.zeros((1, 3)),
                                      np.cumsum(0.5 * (vel[1:] + vel[:-1]) / fps, axis=0)]),
                      dtype=np.float64)


def relative_scales(rel: ArrayLike, fps: float, *, up: int = 1,
                    rules: ScaleRules | None = None,
                    window_s: float = WINDOW_S) -> ContactScales:
    """Contact thresholds scaled to the clip (:mod:`fpca_robot.motion.contact_scales`).

    The leg length comes from the foot points, the travel speed from
    :func:`travel_velocity`.

    Args:
        rel: foot points relative to the pelvis, world-oriented [m], shape (T, F, P, 3).
        fps: frame rate [1/s].
        up: index of the vertical axis.
        rules: the dimensionless rules; defaults when ``None``.
        window_s: window of the speed envelope [s].

    Returns:
        The clip's thresholds and per-frame speed scale.
    """
    p = _check(rel, fps, up)
    speed = np.linalg.norm(travel_velocity(p, fps, up=up, window_s=window_s), axis=1)
    return contact_scales(p, speed, fps, up=up, rules=rules)


Thresholds = tuple[ContactParams, FloatArray | None]
"""Contact parameters and the per-frame factor of their speeds (``None``: 1)."""


def thresholds(rel: ArrayLike, fps: float, *, up: int = 1,
               params: ContactParams | None = None, rules: ScaleRules | None = None,
               window_s: float = WINDOW_S) -> Thresholds:
    """The detector's thresholds and per-frame speed factor for a clip.

    Args:
        rel: foot points relative to the pelvis, world-oriented [m], shape (T, F, P, 3).
        fps: frame rate [1/s].
        up: index of the vertical axis.
        params: fixed thresholds (returned with no speed factor), or ``None`` for the
            scaled ones (:func:`relative_scales` with ``rules``).
        rules: the dimensionless rules of the scaled thresholds.
        window_s: window of the speed envelope [s].

    Returns:
        ``(params, speed_scale (T,) or None)``.
    """
    return _thresholds(_check(rel, fps, up), fps, up, params, rules, window_s)


def _thresholds(rel: FloatArray, fps: float, up: int, params: ContactParams | None,
                rules: ScaleRules | None, window_s: float) -> Thresholds:
    if params is not None:
        return params, None
    sc = relative_scales(rel, fps, up=up, rules=rules, window_s=window_s)
    return sc.params, sc.speed_scale


def _dip(params: ContactParams | None, rules: ScaleRules | None) -> float | None:
    """The stride-dip share of the scaled thresholds; ``None`` for fixed ones."""
    return None if params is not None else (rules or ScaleRules()).dip_fraction


def _detect(rel: FloatArray, path: FloatArray, fps: float, up: int, th: Thresholds,
            *, horizontal: bool, dip: float | None = None) -> BoolArray:
    """Stance per foot of ``rel`` moved along ``path``; heights zeroed if ``horizontal``.

    With ``dip`` (a share of the travel speed), every stride dip of a foot's speed along
    the path (:mod:`fpca_robot.motion.stride_dips`) counts as still where the body moves
    too fast to walk (:data:`fpca_robot.motion.stride_dips.DIP_FROUDE`); walks keep the
    thresholds.
    """
    world = rel + path[:, None, None, :]
    if horizontal:
        world[..., up] = 0.0
    horiz = [k for k in range(3) if k != up]
    speed = np.linalg.norm(np.gradient(path[:, horiz], axis=0), axis=1) * fps
    length = leg_length(rel, up)
    may_fly = speed >= np.sqrt(RUN_FROUDE * GRAVITY * length)
    base = np.ones(len(rel)) if th[1] is None else np.asarray(th[1], dtype=np.float64)
    scales = np.repeat(base[:, None], world.shape[1], axis=1)
    if dip is not None:
        running = speed >= np.sqrt(DIP_FROUDE * GRAVITY * length)
        scales = dip_speed_scales(world, rel, np.where(running, speed, 0.0), fps, th[0],
                                  th[1], up=up, fraction=dip)
    stance = np.stack([detect_foot_contacts(world[:, f, 0], world[:, f, -1], fps, up=up,
                                            params=th[0], speed_scale=scales[:, f]).stance
                       for f in range(world.shape[1])], axis=1)
    trimmed = _trim_edges(stance, still_speed(world, fps, th[1]), th[0])
    # below the walk-run transition no trimmed frame may leave the body without support
    keep = ~trimmed.any(axis=1) & stance.any(axis=1) & ~may_fly
    trimmed[keep] = stance[keep]
    return trimmed


def _trim_edges(stance: BoolArray, speed: FloatArray, params: ContactParams) -> BoolArray:
    """Stance phases without their first and last frames that are not strictly still.

    The hysteresis keeps a stance whole while its speed stays under ``speed_off``, which
    is what it is for inside a stance; at its ends, though, a foot between ``speed_on``
    and ``speed_off`` is landing or pushing off, and pinning it drags the root. Each
    phase is cut to its frames from the first to the last with a speed under
    ``speed_on``, or, in a phase that never gets that slow (one filled in from the
    lowest-point path, where the guessed travel speed was off), under its own slowest
    speed times ``speed_off / speed_on``.
    """
    speed_on = params.speed_on
    ratio = params.speed_off / params.speed_on if params.speed_on > 0 else 1.0
    out = stance.copy()
    n = stance.shape[0]
    for f in range(stance.shape[1]):
        for a, b, on in runs(stance[:, f]):
            if not on:
                continue
            limit = max(speed_on, ratio * float(speed[a:b, f].min()))
            calm = np.flatnonzero(speed[a:b, f] <= limit)
            if calm.size:
                if a > 0:
                    out[a:a + calm[0], f] = False
                if b < n:
                    out[a + calm[-1] + 1:b, f] = False
    return out


def _fill_long_flights(stance: BoolArray, rel: FloatArray, fps: float, up: int,
                       params: Thresholds, dip: float | None = None) -> BoolArray:
    """``stance`` with its flights longer than :data:`MAX_FLIGHT_S` redetected.

    Inside those the contacts come from the lowest-point path (horizontal speeds only).
    """
    max_frames = _frames(MAX_FLIGHT_S, fps)
    long = [(a, b) for a, b, on in runs(stance.any(axis=1)) if not on and b - a > max_frames]
    if not long:
        return stance
    fallback = _detect(rel, lowest_point_root(rel, up=up), fps, up, params, horizontal=True,
                       dip=dip)
    out = stance.copy()
    for a, b in long:
        out[a:b] = fallback[a:b]
    return out


def pelvis_relative_contacts(rel: ArrayLike, fps: float, *, up: int = 1,
                             params: ContactParams | None = None,
                             window_s: float = WINDOW_S,
                             rules: ScaleRules | None = None) -> BoolArray:
    """Stance flags of each foot from its motion relative to the pelvis.

    The heel-and-toe detector runs on the horizontal motion along :func:`guessed_path`
    (the heights along it are not known, so they are left out), with the stride dips
    above Froude 1 when the thresholds are scaled; flights longer than
    :data:`MAX_FLIGHT_S` are detected along the lowest-point path instead.

    Args:
        rel: foot points relative to the pelvis, world-oriented [m], shape (T, F, P, 3),
            the heel (or ankle) first and the toe last.
        fps: frame rate [1/s].
        up: index of the vertical axis.
        params: fixed thresholds on the guessed world paths; when ``None`` they are
            scaled to the clip (:func:`relative_scales` with ``rules``).
        window_s: window of the speed envelope [s].
        rules: the dimensionless rules of the scaled thresholds; defaults when ``None``.

    Returns:
        Stance flags, shape (T, F).

    Raises:
        ContactInputError: malformed points, rate or axis.
    """
    p = _check(rel, fps, up)
    th = _thresholds(p, fps, up, params, rules, window_s)
    dip = _dip(params, rules)
    stance = _detect(p, guessed_path(p, fps, up=up, window_s=window_s), fps, up, th,
                     horizontal=True, dip=dip)
    return _fill_long_flights(stance, p, fps, up, th, dip)


def smoothed_path(root: ArrayLike, fps: float, *, up: int = 1,
                  smooth_s: float = SMOOTH_S) -> FloatArray:
    """A root path with its horizontal steps averaged over ``2 smooth_s`` (heights kept).

    Args:
        root: root positions [m], shape (T, 3).
        fps: frame rate [1/s].
        up: index of the vertical axis.
        smooth_s: half-width of the running mean of the horizontal steps [s].

    Returns:
        Positions [m], shape (T, 3), starting where ``root`` starts.
    """
    r = np.asarray(root, dtype=np.float64)
    horiz = [k for k in range(3) if k != up]
    steps = uniform_filter1d(np.diff(r[:, horiz], axis=0), 2 * _frames(smooth_s, fps) + 1,
                             axis=0, mode="nearest")
    path = r.copy()
    path[:, horiz] = r[0, horiz] + np.concatenate([np.zeros((1, 2)),
                                                   np.cumsum(steps, axis=0)])
    return path


def refine_contacts(rel: ArrayLike, root: ArrayLike, fps: float, *, up: int = 1,
                    params: ContactParams | None = None,
                    smooth_s: float = SMOOTH_S,
                    rules: ScaleRules | None = None) -> BoolArray:
    """Stance flags detected again along an estimated root path, its velocity smoothed.

    The detector sees the heights along the estimate (each footfall's ground, ballistic
    flights) and the horizontal motion along the estimate with its horizontal steps
    averaged over ``2 smooth_s``; flights longer than :data:`MAX_FLIGHT_S` are detected
    along the lowest-point path instead.

    Args:
        rel: foot points relative to the pelvis, world-oriented [m], shape (T, F, P, 3).
        root: estimated root positions [m], shape (T, 3).
        fps: frame rate [1/s].
        up: index of the vertical axis.
        params: fixed thresholds; when ``None`` scaled to the clip
            (:func:`relative_scales` with ``rules``).
        smooth_s: half-width of the running mean of the root's horizontal steps [s].
        rules: the dimensionless rules of the scaled thresholds; defaults when ``None``.

    Returns:
        Stance flags, shape (T, F).

    Raises:
        ContactInputError: malformed points, root path, rate or axis.
    """
    p = _check(rel, fps, up)
    r = np.asarray(root, dtype=np.float64)
    if r.shape != (p.shape[0], 3) or not np.all(np.isfinite(r)):
        raise ContactInputError(f"root path must be finite with shape {(p.shape[0], 3)}, "
                                f"got shape {r.shape}")
    path = smoothed_path(r, fps, up=up, smooth_s=smooth_s)
    th = _thresholds(p, fps, up, params, rules, WINDOW_S)
    return _fill_long_flights(_detect(p, path, fps, up, th, horizontal=False), p, fps, up, th)
