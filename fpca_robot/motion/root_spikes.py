"""Stance steps that no still foot can give: a pinned foot that was moving after all.

Array-only. A stance foot is pinned, so each frame step of the root is minus its contact
point's motion relative to the pelvis. Where the contacts are wrong, a foot called still
while it slides or swings, that step jumps: the root runs backward at three times its
walking speed for one frame, then walks on. A body cannot do that: its velocity changes
smoothly over a stride, by a share of its speed per frame even at a sprint's touch-down.

:func:`spike_steps` flags the supported steps whose horizontal velocity departs from the
median of the other supported steps around them (``window_s`` each side) by more than
:data:`SPIKE_RATIO` times the larger of that median's speed and a floor speed (the
contact detector's still speed, for a body that stands); the root estimator
(:func:`fpca_robot.motion.root.estimate_root`) then takes the median instead. On the shared
Bandai clips (walks, runs, sprints) no step is flagged; on the CMU clips, whose feet slide
in the capture and whose contacts go wrong in places, a few are.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.errors import FpcaRobotError

__all__ = ["SPIKE_RATIO", "SPIKE_WINDOW_S", "RootStepError", "spike_steps"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

class RootStepError(FpcaRobotError, ValueError):
    """Root steps, support flags or spike parameters are malformed."""


SPIKE_RATIO = 2.0
"""A step departs from its neighbours' median velocity by more than this many times the
larger of their speed and the floor: backward at more than the body's speed, or forward
at three times it. The true pelvis of the 76 shared Bandai clips (walks, runs, and the runs
played 2-3 times faster at 30 fps) departs by at most 0.63 times (walks; 0.27 for the
sprints), so 2 leaves a margin of three; a motion that truly jerks faster than that (a
CMU dance step played twice as fast at 30 fps reaches 3.2) is smoothed over one frame."""

SPIKE_WINDOW_S = 0.2
"""Half-width of the neighbourhood whose median a step is compared with [s]."""


def spike_steps(steps: ArrayLike, supported: ArrayLike, fps: float, floor_speed: float, *,
                up: int = 1, ratio: float = SPIKE_RATIO,
                window_s: float = SPIKE_WINDOW_S) -> tuple[BoolArray, FloatArray]:
    """Supported root steps that jump away from their neighbours, and what to take instead.

    Args:
        steps: root displacement per frame step [m], shape (T-1, 3).
        supported: per step, whether a stance foot gave it, shape (T-1,).
        fps: frame rate [1/s].
        floor_speed: the speed below which no departure counts [m/s] (>= 0).
        up: index of the vertical axis (left out of the comparison and kept).
        ratio: see :data:`SPIKE_RATIO` (> 0).
        window_s: see :data:`SPIKE_WINDOW_S` (> 0).

    Returns:
        ``(flags (T-1,), replacements (T-1, 3))``: the replacement of a flagged step is the
        median of the other supported steps in its window horizontally, the step itself
        vertically; elsewhere the step itself.

    Raises:
        RootStepError: shapes, rate or parameters are malformed.
    """
    s = np.asarray(steps, dtype=np.float64)
    sup = np.asarray(supported, dtype=bool)
    if s.ndim != 2 or s.shape[1] != 3 or sup.shape != s.shape[:1]:
        raise RootStepError(f"root steps {s.shape} and support flags {sup.shape}: expected "
                         "(T-1, 3) and (T-1,)")
    if not (np.isfinite(fps) and fps > 0 and np.isfinite(floor_speed) and floor_speed >= 0
            and ratio > 0 and window_s > 0):
        raise RootStepError(f"spike steps: fps {fps!r}, floor {floor_speed!r} m/s, ratio "
                         f"{ratio!r}, window {window_s!r} s: expected positive numbers "
                         "(floor >= 0)")
    horiz = [k for k in range(3) if k != up]
    out = s.copy()
    flags = np.zeros(len(s), dtype=bool)
    half = max(1, int(round(window_s * fps)))
    idx = np.flatnonzero(sup)
    for k in idx:
        lo, hi = np.searchsorted(idx, [k - half, k + half + 1])
        near = idx[lo:hi]
        near = near[near != k]
        if not near.size:
            continue
        median = np.median(s[near][:, horiz], axis=0)
        departure = float(np.linalg.norm(s[k, horiz] - median)) * fps
        if departure > ratio * max(float(np.linalg.norm(median)) * fps, floor_speed):
            flags[k] = True
            out[k, horiz] = median
    return flags, out
