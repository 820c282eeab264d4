"""Gait cycle extraction: one foot's touch-down to its next touch-down.

The feet are found through the skeleton's roles (:func:`fpca_robot.motion.roles.detect_roles`),
their ankle (heel) and toe paths are expressed in metres with Y up, and the stance phases
come from :func:`fpca_robot.motion.contacts.detect_foot_contacts`. A cycle is kept when it is
*complete*: it starts and ends on a touch-down of the chosen foot inside the clip, the
other foot touches down in between (walks, runs and shuffles alternate feet), and its
duration is within ``max_deviation`` of the clip's median cycle (which drops the
start-up and stopping steps of start-walk-stop clips).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from fpca_robot.errors import FitError
from fpca_robot.motion.contacts import ContactParams, FootContacts, detect_foot_contacts
from fpca_robot.motion.kinematics import joint_positions, to_y_up_metres
from fpca_robot.motion.motion import Motion
from fpca_robot.motion.roles import detect_roles

__all__ = ["cycles_summary", "extract_cycles", "find_gait_cycles", "foot_contacts"]

FloatArray = NDArray[np.float64]

_SIDES = {"left": "l", "right": "r"}


def _side(foot: str) -> str:
    if foot not in _SIDES:
        raise FitError(f"foot {foot!r}: expected 'left' or 'right'")
    return _SIDES[foot]


def foot_contacts(motion: Motion, params: ContactParams | None = None,
                  positions: FloatArray | None = None) -> dict[str, FootContacts]:
    """Stance and touch-downs of both feet.

    Args:
        motion: the motion; its skeleton must follow a known naming convention.
        params: contact thresholds; defaults when ``None``.
        positions: ``joint_positions(motion)`` if already computed [file units].

    Returns:
        ``{"left": FootContacts, "right": FootContacts}``.

    Raises:
        RetargetError: the skeleton follows no known naming convention.
    """
    sk = motion.skeleton
    found = detect_roles(sk, motion.name, motion)
    roles = [f"{s}_{part}" for s in _SIDES.values() for part in ("ankle", "toe")]
    idx = [found.index(r) for r in roles]
    pos = joint_positions(motion, idx) if positions is None else positions[:, idx]
    pts = dict(zip(roles, to_y_up_metres(pos, sk).transpose(1, 0, 2), strict=True))
    return {foot: detect_foot_contacts(pts[f"{s}_ankle"], pts[f"{s}_toe"], motion.fps, up=1,
                                       params=params)
            for foot, s in _SIDES.items()}


def _complete_cycles(own: list[int], other: list[int], max_deviation: float | None,
                     ) -> list[tuple[int, int]]:
    """Consecutive touch-down pairs with a contralateral touch-down between them."""
    other_arr = np.asarray(other, dtype=np.int64)
    pairs = [(a, b) for a, b in zip(own[:-1], own[1:], strict=True)
             if np.any((other_arr > a) & (other_arr < b))]
    if max_deviation is None or not pairs:
        return pairs
    lengths = np.array([b - a for a, b in pairs], dtype=np.float64)
    median = float(np.median(lengths))
    limit = max_deviation * median
    return [p for p, n in zip(pairs, lengths, strict=True) if abs(n - median) <= limit]


def find_gait_cycles(motion: Motion, foot: str = "left", *,
                     params: ContactParams | None = None,
                     max_deviation: float | None = 0.5) -> list[tuple[int, int]]:
    """Complete gait cycles of one foot.

    Args:
        motion: a walk, run or shuffle clip on a skeleton with a known naming convention.
        foot: ``"left"`` or ``"right"``.
        params: contact thresholds; defaults when ``None``.
        max_deviation: drop cycles whose length differs from the median cycle by more than
            this fraction of it; ``None`` keeps every complete cycle.

    Returns:
        ``[(start, stop), ...]``: frame indices of a touch-down and of the same foot's next
        touch-down, increasing; empty when the clip holds no complete cycle.

    Raises:
        RetargetError: the skeleton follows no known naming convention.
        FitError: ``foot`` is neither left nor right.
    """
    _side(foot)
    contacts = foot_contacts(motion, params)
    other = "right" if foot == "left" else "left"
    return _complete_cycles(contacts[foot].footfalls, contacts[other].footfalls,
                            max_deviation)


def extract_cycles(motion: Motion, foot: str = "left", *,
                   params: ContactParams | None = None,
                   max_deviation: float | None = 0.5) -> list[Motion]:
    """The complete gait cycles of a clip as motions.

    Each cycle holds the frames from a touch-down up to, not including, the same foot's
    next touch-down: the periodic convention of :mod:`fpca_robot.fda.resample` (the frame
    after the last would be the first again). Its name is ``"<clip>[start:stop]"``.

    Args:
        motion: the clip.
        foot: ``"left"`` or ``"right"``.
        params: contact thresholds; defaults when ``None``.
        max_deviation: see :func:`find_gait_cycles`.

    Returns:
        One motion per cycle (possibly none).
    """
    return [motion.slice(a, b) for a, b in
            find_gait_cycles(motion, foot, params=params, max_deviation=max_deviation)]


def cycles_summary(motion: Motion, *, params: ContactParams | None = None,
                   max_deviation: float | None = 0.5) -> dict[str, Any]:
    """A JSON-ready description of a clip's contacts and gait cycles.

    Returns:
        ``{"name", "fps", "frames", "convention", "feet": {foot: {"footfalls",
        "stance_fraction", "cycles" ([start, stop] frames), "cycle_durations_s",
        "median_cycle_s"}}, "flight_fraction"}``; ``median_cycle_s`` is ``None`` without
        a complete cycle. ``flight_fraction`` is the share of frames with both feet in
        swing.
    """
    contacts = foot_contacts(motion, params)
    feet: dict[str, Any] = {}
    for foot in _SIDES:
        other = "right" if foot == "left" else "left"
        cycles = _complete_cycles(contacts[foot].footfalls, contacts[other].footfalls,
                                  max_deviation)
        durations = [(b - a) / motion.fps for a, b in cycles]
        feet[foot] = {
            "footfalls": list(contacts[foot].footfalls),
            "stance_fraction": float(np.mean(contacts[foot].stance)) if motion.n_frames
            else 0.0,
            "cycles": [[a, b] for a, b in cycles],
            "cycle_durations_s": durations,
            "median_cycle_s": float(np.median(durations)) if durations else None,
        }
    flight = ~(contacts["left"].stance | contacts["right"].stance)
    return {
        "name": motion.name,
        "fps": motion.fps,
        "frames": motion.n_frames,
        "convention": detect_roles(motion.skeleton, motion.name, motion).convention,
        "feet": feet,
        "flight_fraction": float(np.mean(flight)) if motion.n_frames else 0.0,
    }
