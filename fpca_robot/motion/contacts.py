"""Foot contact (stance / swing) detection from heel and toe trajectories.

Array-only: positions in metres, time in frames at a given rate. A foot point is in
contact when it is both *slow* and *low* (close to the ground under it); entering each
state needs the strict threshold (``speed_on``, ``height_on``), leaving it needs the loose
one to be exceeded (``speed_off``, ``height_off``): hysteresis, so that noise does not
make the state flicker. A foot is in stance when its heel or its toe is in contact;
phases shorter than a minimum duration are merged into their neighbours.

The ground is estimated locally: each still run of a point rests at its own level (the
lower envelope of its height over that run), so a marker offset above the sole, a floor
that is not at zero, a slope or a staircase need no calibration; a run held far above the
levels around it (a raised, motionless foot) is not a contact. Walks, runs (flight
phases have both feet in swing) and small-step shuffles work with the defaults.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.errors import FpcaRobotError

__all__ = [
    "ContactInputError",
    "ContactParams",
    "FootContacts",
    "clean_phases",
    "detect_foot_contacts",
    "point_contact",
    "runs",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]



class ContactInputError(FpcaRobotError, ValueError):
    """Foot trajectories or contact parameters are malformed (shape, NaN, bad threshold)."""


@dataclass(frozen=True)
class ContactParams:
    """Thresholds of the contact detector.

    Attributes:
        height_on: a point may touch down below this height above the ground [m].
        height_off: a point in contact lifts off above this height [m] (>= height_on).
        speed_on: a point may touch down below this speed [m/s].
        speed_off: a point in contact lifts off above this speed [m/s] (>= speed_on).
        min_stance_s: shorter stance phases are dropped [s].
        min_swing_s: shorter swing phases (flicker inside a stance) are filled [s].
        air_margin: a still run whose level is this much above the runs before and after
            it is a foot held in the air, not a contact [m].
    """

    height_on: float = 0.03
    height_off: float = 0.05
    speed_on: float = 0.65
    speed_off: float = 1.0
    min_stance_s: float = 0.1
    min_swing_s: float = 0.05
    air_margin: float = 0.10

    def __post_init__(self) -> None:
        for key, value in vars(self).items():
            if not (np.isfinite(value) and value >= 0):
                raise ContactInputError(f"contact parameter {key} = {value!r}: expected a "
                                        "non-negative number")
        if self.height_off < self.height_on or self.speed_off < self.speed_on:
            raise ContactInputError(
                f"contact hysteresis reversed: height_on {self.height_on} / height_off "
                f"{self.height_off}, speed_on {self.speed_on} / speed_off {self.speed_off} "
                "(each 'off' must be >= its 'on')")


class FootContacts(NamedTuple):
    """Result of :func:`detect_foot_contacts`.

    Attributes:
        stance: per frame, whether the foot is on the ground, shape (T,).
        footfalls: touch-down frames (first frame of each stance that starts inside the
            clip), increasing.
    """

    stance: BoolArray
    footfalls: list[int]


def _check_points(points: ArrayLike, label: str, up: int) -> FloatArray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ContactInputError(f"{label} trajectory has shape {p.shape}, expected (T, 3)")
    if not np.all(np.isfinite(p)):
        bad = int(np.argmax(~np.isfinite(p).all(axis=1)))
        raise ContactInputError(f"{label} trajectory contains NaN or infinity at frame {bad}")
    if up not in (0, 1, 2):
        raise ContactInputError(f"up axis index {up!r}: expected 0, 1 or 2")
    return p


def runs(mask: ArrayLike) -> list[tuple[int, int, bool]]:
    """Runs of equal values: ``[(start, stop, value), ...]`` with ``stop`` exclusive."""
    m = np.asarray(mask, dtype=bool)
    if m.size == 0:
        return []
    edges = np.flatnonzero(m[1:] != m[:-1]) + 1
    starts = np.concatenate([[0], edges])
    stops = np.concatenate([edges, [m.size]])
    return [(int(a), int(b), bool(m[a])) for a, b in zip(starts, stops, strict=True)]


def _hysteresis(on: BoolArray, off: BoolArray, initial: bool) -> BoolArray:
    """State that turns on where ``on`` holds, off where ``off`` holds, else keeps."""
    events = np.where(on, 1, np.where(off, 0, -1))
    idx = np.where(events >= 0, np.arange(events.size), -1)
    last = np.maximum.accumulate(idx)
    state = np.where(last >= 0, events[np.maximum(last, 0)] == 1, initial)
    return np.asarray(state, dtype=bool)


def _stillness_speed(p: FloatArray, fps: float) -> FloatArray:
    """Per frame, the smaller of the backward and forward finite-difference speeds [m/s].

    A point that lands at frame ``f`` is still from ``f`` on, and one that lifts off after
    ``f`` was still up to ``f``: the smaller one-sided speed is low at both ends of a
    contact, where a central difference would blur the event over two frames.
    """
    if p.shape[0] < 2:
        return np.zeros(p.shape[0])
    step = np.linalg.norm(np.diff(p, axis=0), axis=1) * fps
    backward = np.concatenate([step[:1], step])
    forward = np.concatenate([step, step[-1:]])
    return np.asarray(np.minimum(backward, forward), dtype=np.float64)


def _run_levels(height: FloatArray, still: BoolArray,
                air_margin: float) -> list[tuple[int, int, float]]:
    """Still runs ``(start, stop, level)`` that rest on the ground.

    ``level`` is the run's lowest height. A run is dropped as *held in the air* when its
    level is more than ``air_margin`` above the levels of both the run before it and the
    run after it (a raised, motionless foot); a slope or a staircase climbs or descends
    monotonically, so its steps are kept, and so are the first and last runs.
    """
    cand = [(a, b, float(height[a:b].min())) for a, b, v in runs(still) if v]
    kept = []
    for i, (a, b, level) in enumerate(cand):
        if (0 < i < len(cand) - 1 and level > cand[i - 1][2] + air_margin
                and level > cand[i + 1][2] + air_margin):
            continue
        kept.append((a, b, level))
    return kept


def point_contact(points: ArrayLike, fps: float, *, up: int = 1,
                  params: ContactParams | None = None,
                  ground: ArrayLike | None = None,
                  speed_scale: ArrayLike | None = None) -> BoolArray:
    """Contact state of one foot point (heel or toe).

    The point is *still* while its speed stays low (hysteresis between ``speed_on`` and
    ``speed_off``). Each still run rests at its own level (its lowest height), so floors
    at any height, slopes and stairs need no calibration; within a run the point is in
    contact while it stays near that level (hysteresis between ``height_on`` and
    ``height_off``), which ends the heel's contact when it rolls up before toe-off.

    Args:
        points: positions [m], shape (T, 3).
        fps: frame rate [1/s].
        up: index of the vertical axis in ``points``.
        params: thresholds; defaults when ``None``.
        ground: known ground height under the point [m], shape (T,) or scalar; when
            given, heights are measured from it instead of from each run's level.
        speed_scale: per frame, a factor (> 0) the speed thresholds are multiplied by,
            shape (T,) or scalar (for thresholds that follow the motion's own speed,
            :mod:`fpca_robot.motion.contact_scales`); 1 when ``None``.

    Returns:
        Per frame, whether the point touches the ground, shape (T,).
    """
    prm = params or ContactParams()
    p = _check_points(points, "foot point", up)
    if not (np.isfinite(fps) and fps > 0):
        raise ContactInputError(f"frame rate {fps!r}: expected a positive number")
    n = p.shape[0]
    contact = np.zeros(n, dtype=bool)
    if n == 0:
        return contact
    speed = _stillness_speed(p, fps)
    if speed_scale is not None:
        scale = np.broadcast_to(np.asarray(speed_scale, dtype=np.float64), (n,))
        if not np.all(np.isfinite(scale) & (scale > 0)):
            raise ContactInputError("speed scale must be finite and > 0 in every frame")
        speed = speed / scale
    still = _hysteresis(speed < prm.speed_on, speed > prm.speed_off,
                        initial=bool(speed[0] <= prm.speed_off))
    height = p[:, up]
    if ground is not None:
        height = height - np.broadcast_to(np.asarray(ground, dtype=np.float64), (n,))
        levels = [(a, b, 0.0) for a, b, v in runs(still) if v]
    else:
        levels = _run_levels(height, still, prm.air_margin)
    if not levels:
        return contact
    in_run = np.zeros(n, dtype=bool)
    level = np.zeros(n)
    starts = np.array([a for a, _, _ in levels])
    for a, b, lv in levels:
        in_run[a:b] = True
        level[a:b] = lv
    rel = height - level
    on = in_run & (rel < prm.height_on)
    on[starts] |= rel[starts] <= prm.height_off
    off = ~in_run | (rel > prm.height_off)
    off[starts] &= ~on[starts]
    return _hysteresis(on, off, initial=False)


def clean_phases(stance: BoolArray, min_stance: int, min_swing: int) -> BoolArray:
    """Fill short swing gaps, then drop short stances (lengths in frames).

    Phases touching the clip ends are kept whatever their length.
    """
    s = stance.copy()
    n = s.size
    for a, b, value in runs(s):
        if not value and b - a < min_swing and a > 0 and b < n:
            s[a:b] = True
    for a, b, value in runs(s):
        if value and b - a < min_stance and a > 0 and b < n:
            s[a:b] = False
    return s


def detect_foot_contacts(heel: ArrayLike, toe: ArrayLike, fps: float, *, up: int = 1,
                         params: ContactParams | None = None,
                         speed_scale: ArrayLike | None = None) -> FootContacts:
    """Stance phases and touch-down frames of one foot.

    Args:
        heel: heel (or ankle) positions [m], shape (T, 3).
        toe: toe positions [m], shape (T, 3).
        fps: frame rate [1/s].
        up: index of the vertical axis (1 for Y up, 2 for Z up).
        params: thresholds; defaults when ``None``.
        speed_scale: per-frame factor of the speed thresholds, shape (T,) or scalar
            (see :func:`point_contact`); 1 when ``None``.

    Returns:
        ``FootContacts(stance (T,), footfalls)``.

    Raises:
        ContactInputError: shapes differ or are not (T, 3), NaN values, bad rate.
    """
    prm = params or ContactParams()
    h = _check_points(heel, "heel", up)
    t = _check_points(toe, "toe", up)
    if h.shape != t.shape:
        raise ContactInputError(f"heel trajectory has shape {h.shape} but toe has {t.shape}; "
                                "expected the same (T, 3)")
    stance = (point_contact(h, fps, up=up, params=prm, speed_scale=speed_scale)
              | point_contact(t, fps, up=up, params=prm, speed_scale=speed_scale))
    min_stance = int(np.ceil(prm.min_stance_s * fps - 1e-9))
    min_swing = int(np.ceil(prm.min_swing_s * fps - 1e-9))
    stance = clean_phases(stance, min_stance, min_swing)
    falls = [int(i) + 1 for i in np.flatnonzero(~stance[:-1] & stance[1:])]
    return FootContacts(stance, falls)
