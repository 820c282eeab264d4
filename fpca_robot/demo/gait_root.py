"""The root translation of a periodic gait cycle, from its foot contacts.

Given the sole points of both feet relative to the root over one cycle, and each foot's
gait phase, the root is moved so that the loaded stance foot's contact point stays still
and on its ground: the lowest sole point, chosen softly, is the contact point (so the foot
rolls from heel to ball to toe), and of two feet in stance the one that asks for the higher
root carries the load (the other is lifted a little). Without a foot on the ground the
root moves at the interpolated velocity and falls freely (a ballistic arc). On stairs each
new stance foot is one step higher (or lower); the rise is the one the leg kinematics
agree with at double support.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["GRAVITY", "root_from_contacts"]

FloatArray = NDArray[np.float64]

GRAVITY = 9.81
"""Gravitational acceleration [m/s^2] of the flight phases."""

_CONTACT_SOFTNESS = 0.005  # [m] temperature of the soft choice of the contact point
_LOAD_SOFTNESS = 0.005  # [m] how sharply the foot asking for the higher root takes the load
_LIGHT_LOAD = 0.15  # total stance weight below which the feet no longer carry the root
_EARLY_CONTACT = 0.05  # [cycles] before heel strike in which a foot may already touch


def _fill_periodic(values: FloatArray, known: NDArray[np.bool_], offset: FloatArray,
                   ballistic: bool, dt: float) -> FloatArray:
    """Fill unknown frames of a periodic series by interpolation (plus a ballistic arc).

    Args:
        values: series, shape (n, c); ``values[f + n] = values[f] + offset``.
        known: frames whose values are given, shape (n,); at least one.
        offset: per-period offset, shape (c,).
        ballistic: add the free-fall term ``g/2 (t - t0)(t1 - t)`` between known frames.
        dt: frame period [s].
    """
    n = values.shape[0]
    ext = np.concatenate([values - offset, values, values + offset])
    idx = np.nonzero(np.tile(known, 3))[0]
    frames = np.arange(n, 2 * n)
    out = np.stack([np.interp(frames, idx, ext[idx, c]) for c in range(values.shape[1])],
                   axis=1)
    if ballistic:
        after = np.searchsorted(idx, frames)
        t1 = idx[np.minimum(after, idx.size - 1)]
        t0 = idx[np.maximum(after - 1, 0)]
        arc = 0.5 * GRAVITY * (frames - t0) * (t1 - frames) * dt * dt
        out[:, 0] += np.where(known, 0.0, arc)
    return np.where(known[:, None], values, out)


def root_from_contacts(sole: FloatArray, phases: FloatArray, stance: float, dt: float, *,
                       stairs: bool = False) -> tuple[FloatArray, FloatArray]:
    """Root positions over one gait cycle from stance-foot contact, and the travel per cycle.

    The cycle starts at the left heel strike (frame 0) and the right heel strikes at frame
    ``n // 2``; the series are periodic (frame ``n`` is frame 0 of the next cycle).

    Args:
        sole: sole points (heel, ball, tip, or any set) of the left and right foot relative
            to the root position (root rotation applied), shape (n, 2, P, 3) [m], Y up.
        phases: gait phase of each foot, shape (n, 2); stance while below ``stance``.
        stance: stance fraction of the cycle, in (0, 1).
        dt: frame period [s].
        stairs: each new stance foot stands one step higher (or lower) than the other;
            the step rise is the one the two feet agree on at double support.

    Returns:
        ``(root, travel)``: root positions with the first at zero forward and lateral
        travel, shape (n, 3) [m], and the travel per cycle, shape (3,) [m] (lateral 0,
        twice the step rise, forward stride).
    """
    n = sole.shape[0]
    height = sole[..., 1]
    soft = np.exp(-(height - height.min(axis=2, keepdims=True)) / _CONTACT_SOFTNESS)
    soft /= soft.sum(axis=2, keepdims=True)
    low = np.sum(soft * height, axis=2)  # (n, 2)
    vel = (np.roll(sole, -1, axis=0) - np.roll(sole, 1, axis=0)) / (2.0 * dt)
    contact_vel = np.einsum("nfp,nfpc->nfc", soft, vel)
    phi = np.arange(n) / n
    weights = np.where(phases < stance, np.sin(np.pi * np.minimum(phases / stance, 1.0)),
                       0.0)
    total = weights.sum(axis=1)
    known = total > _LIGHT_LOAD
    rise = 0.0
    both = weights[:, 0] * weights[:, 1]
    if stairs and both.sum() > 0:
        sign = np.where(np.arange(n) >= n // 2, 1.0, -1.0)
        rise = float(np.sum(both * sign * (low[:, 1] - low[:, 0])) / both.sum())
    # Ground under each foot: its current step, or the next one just before it lands.
    early = phases >= 1.0 - _EARLY_CONTACT
    ground = np.stack([np.where(early[:, 0], 2.0 * rise, 0.0),
                       np.where((np.arange(n) >= n // 2) | early[:, 1], rise, -rise)], axis=1)
    # The root height each foot asks for (its contact point on its ground); the foot that
    # asks for the higher root bears the load, the other one is lifted off a little.
    need = ground - low
    need_top = np.max(np.where(weights > 0, need, -np.inf), axis=1, keepdims=True)
    load = weights * np.exp(np.minimum(need - np.where(known[:, None], need_top, 0.0), 0.0)
                            / _LOAD_SOFTNESS)
    load_sum = np.where(known, load.sum(axis=1), 1.0)
    horiz = -np.einsum("nf,nfc->nc", load, contact_vel[..., [0, 2]]) / load_sum[:, None]
    vert = (np.sum(load * need, axis=1) / load_sum)[:, None]
    horiz = _fill_periodic(horiz, known, np.zeros(2), False, dt)
    vert = _fill_periodic(vert, known, np.array([2.0 * rise]), True, dt)[:, 0]
    # No foot about to land or in stance goes through its ground.
    guard = np.where(early | (phases < stance), need, -np.inf).max(axis=1)
    vert = np.maximum(vert, guard)
    steps = 0.5 * (horiz + np.roll(horiz, -1, axis=0)) * dt
    travel_h = steps.sum(axis=0)
    path_h = np.concatenate([np.zeros((1, 2)), np.cumsum(steps[:-1], axis=0)])
    path_h[:, 0] -= travel_h[0] * phi  # a straight path: no lateral drift per cycle
    root = np.stack([path_h[:, 0], vert, path_h[:, 1]], axis=1)
    return root, np.array([0.0, 2.0 * rise, travel_h[1]])
