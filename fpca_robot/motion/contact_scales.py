"""Contact thresholds scaled to the body and to the motion's own speed and frame rate.

Fixed thresholds in metres and metres per second fit the clips they were chosen on: a
foot that counts as still at 0.5 m/s in a 1.1 m/s walk is, in a 10 m/s sprint, a foot
whose stance is never found (its speed relative to a guessed path varies by a metre per
second within a stance), and a 0.1 s shortest stance drops every sprint stance at 30 fps.
Here every threshold is a dimensionless number times a scale of the motion itself:

- **Lengths** (contact heights, the margin of a foot held in the air) are fractions of
  the leg length ``L``, measured from the pelvis-relative foot points (the median over
  frames of the larger pelvis-to-heel distance of the two feet).
- **Speeds**: a foot point is still below ``max(a sqrt(g L), b v(t))``, ``v(t)`` the
  travel speed at frame ``t`` (the running envelope of :mod:`fpca_robot.motion.relative_contacts`).
  ``sqrt(g L)`` is the speed of the Froude number (about 3 m/s for a 0.9 m leg), the
  floor for slow walking and standing; ``b v(t)`` takes over in runs and sprints, where
  the stance foot's residual speed along a guessed path grows with the body's speed.
  The detector sees ``speed / scale(t)`` against fixed thresholds, ``scale(t) =
  max(1, b v(t) / (a sqrt(g L)))``.
- **Durations**: the shortest stance is a fraction of the time the body takes to travel
  one leg length at the clip's fast speed (a stance covers about one leg length of
  travel, walking or sprinting), capped at ``max_min_stance_s``; at 30 fps and 10 m/s
  that is one frame, not three.

The numbers (:class:`ScaleRules`) are physical orders of magnitude, not fits; the
protocol of ``benchmarks/root_accuracy.py --protocol`` chooses them on one part of the
real clips and reports the other part.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.motion.contacts import ContactInputError, ContactParams
from fpca_robot.motion.stride_dips import DIP_FRACTION

__all__ = ["MIN_LEG_M", "ContactScales", "ScaleRules", "contact_scales", "leg_length"]

FloatArray = NDArray[np.float64]

MIN_LEG_M = 1e-3
"""Floor of the measured leg length [m]."""

GRAVITY = 9.81
"""Gravitational acceleration of the Froude speed [m/s^2]."""


@dataclass(frozen=True)
class ScaleRules:
    """Dimensionless rules from which the contact thresholds follow.

    Attributes:
        froude_on: still-speed floor as a fraction of ``sqrt(g L)``.
        travel_on: still speed as a fraction of the travel speed ``v(t)``.
        hysteresis: ``speed_off / speed_on`` and ``height_off / height_on`` (> 1).
        height_on: touch-down height as a fraction of ``L``.
        air_margin: a still run this far above its neighbours is a raised foot [L].
        stance_travel: the shortest stance lasts the time to travel this many leg
            lengths at the clip's fast speed (its 90th percentile).
        max_min_stance_s: upper bound of the shortest stance [s].
        min_swing_s: shorter swing gaps inside a stance are filled [s].
        dip_fraction: along a guessed path, a foot at a local minimum of its speed
            under this share of the travel speed is in stance whatever the speed
            thresholds (:mod:`fpca_robot.motion.stride_dips`; < 1).
    """

    froude_on: float = 0.17
    travel_on: float = 0.15
    hysteresis: float = 1.8
    height_on: float = 0.033
    air_margin: float = 0.11
    stance_travel: float = 0.25
    max_min_stance_s: float = 0.1
    min_swing_s: float = 0.05
    dip_fraction: float = DIP_FRACTION

    def __post_init__(self) -> None:
        for key, value in vars(self).items():
            if not (np.isfinite(value) and value > 0):
                raise ContactInputError(f"scale rule {key} = {value!r}: expected a "
                                        "positive number")
        if self.hysteresis < 1:
            raise ContactInputError(f"scale rule hysteresis = {self.hysteresis!r}: "
                                    "expected >= 1 (off thresholds above on thresholds)")
        if self.dip_fraction >= 1:
            raise ContactInputError(f"scale rule dip_fraction = {self.dip_fraction!r}: "
                                    "expected < 1 (a share of the travel speed)")


class ContactScales(NamedTuple):
    """Thresholds of one clip (:func:`contact_scales`).

    Attributes:
        params: the detector's thresholds (the speeds for ``scale = 1``).
        speed_scale: per frame, the factor of the speed thresholds, shape (T,).
        leg_length_m: the leg length ``L`` [m].
        speed_mps: the travel speed per frame [m/s], shape (T,).
    """

    params: ContactParams
    speed_scale: FloatArray
    leg_length_m: float
    speed_mps: FloatArray


def leg_length(rel: ArrayLike, up: int = 1) -> float:
    """Leg length [m] from pelvis-relative foot points.

    The median over frames of the larger pelvis-to-heel (first point) distance of the
    feet: the heel (ankle) joint hangs about a leg length below the pelvis in stance.

    Args:
        rel: foot points relative to the pelvis [m], shape (T, F, P, 3).
        up: index of the vertical axis (unused: the distance is three-dimensional).

    Returns:
        The leg length [m], at least :data:`MIN_LEG_M` (feet that coincide with the
        pelvis give that floor, and their thresholds are tiny but well defined).

    Raises:
        ContactInputError: the points are not (T, F, P, 3) or not finite.
    """
    p = np.asarray(rel, dtype=np.float64)
    if p.ndim != 4 or p.shape[-1] != 3 or p.shape[0] < 1:
        raise ContactInputError(f"pelvis-relative foot points have shape {p.shape}, "
                                "expected (T, feet, points, 3)")
    length = float(np.median(np.linalg.norm(p[:, :, 0], axis=-1).max(axis=1)))
    if not np.isfinite(length):
        raise ContactInputError("pelvis-relative foot points contain NaN or infinity")
    return max(length, MIN_LEG_M)


def contact_scales(rel: ArrayLike, speed: ArrayLike, fps: float, *, up: int = 1,
                   rules: ScaleRules | None = None) -> ContactScales:
    """Contact thresholds for one clip from its leg length, travel speed and frame rate.

    Args:
        rel: foot points relative to the pelvis [m], shape (T, F, P, 3).
        speed: travel speed per frame [m/s], shape (T,) (>= 0).
        fps: frame rate [1/s].
        up: index of the vertical axis.
        rules: the dimensionless rules; defaults when ``None``.

    Returns:
        The thresholds and the per-frame speed scale (:class:`ContactScales`).

    Raises:
        ContactInputError: malformed points or speeds, bad rate.
    """
    r = rules or ScaleRules()
    length = leg_length(rel, up)
    v = np.asarray(speed, dtype=np.float64)
    n = np.asarray(rel).shape[0]
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise ContactInputError(f"travel speed must be finite with shape ({n},), got "
                                f"shape {v.shape}")
    if not (np.isfinite(fps) and fps > 0):
        raise ContactInputError(f"frame rate {fps!r}: expected a positive number")
    v = np.maximum(v, 0.0)
    floor = r.froude_on * np.sqrt(GRAVITY * length)
    scale = np.maximum(1.0, r.travel_on * v / floor)
    fast = float(np.percentile(v, 90)) if v.size else 0.0
    min_stance = r.max_min_stance_s
    if fast > 1e-9:
        min_stance = min(min_stance, r.stance_travel * length / fast)
    min_stance = max(min_stance, 1.0 / fps)
    params = ContactParams(height_on=r.height_on * length,
                           height_off=r.hysteresis * r.height_on * length,
                           speed_on=floor, speed_off=r.hysteresis * floor,
                           min_stance_s=min_stance, min_swing_s=r.min_swing_s,
                           air_margin=r.air_margin * length)
    return ContactScales(params, np.asarray(scale, dtype=np.float64), length, v)
