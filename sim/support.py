"""Foot skating and the zero-moment point of a replayed trajectory.

The stance flags are an input (the caller detects the contacts on the replayed foot
sites). The ZMP follows the cart-table model from the whole-body centre of mass and its
acceleration; the support polygon is the convex hull of the stance feet's sole rectangles.

Positions [m] in the world frame (Z up); times [s].
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sim.checks import CheckResult, finite_differences
from sim.errors import SimError
from sim.kinematics import FEET, FootNames, Replay

__all__ = [
    "GRAVITY",
    "check_foot_skating",
    "check_zmp",
    "convex_hull",
    "polygon_signed_distance",
    "stance_phases",
    "zmp_cart_table",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

GRAVITY = 9.81
"""Gravitational acceleration [m/s^2]."""

def stance_phases(stance: ArrayLike) -> list[tuple[int, int]]:
    """The stance phases of one foot as half-open frame ranges ``[start, stop)``.

    Args:
        stance: stance flags of one foot, shape (T,).
    """
    padded = np.concatenate([[False], np.asarray(stance, dtype=bool), [False]])
    edges = np.flatnonzero(padded[1:] != padded[:-1])
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def check_foot_skating(replay: Replay, t: ArrayLike, stance: ArrayLike, *,
                       feet: Sequence[FootNames] = FEET, threshold_mm: float = 10.0,
                       load_band: float = 0.005, hard: bool = False) -> CheckResult:
    """Horizontal slip of stance feet, per step.

    Within each stance phase, the heel and the toe each count while *loaded* (within
    ``load_band`` of the foot's lowest point in that frame, so a heel rolling up no longer
    counts); a step's slip is the largest horizontal distance a loaded point moves from
    where it was first loaded in that step. The value is the worst step's slip [mm].

    Args:
        replay: kinematics recording each foot's heel and toe sites.
        t: sample times [s], shape (T,).
        stance: stance flags, shape (T, F) (see :func:`fpca_robot.validation.stance.foot_stance`).
        feet: the feet, in ``stance`` column order.
        threshold_mm: slip tolerated per step [mm].
        load_band: height band [m] above the foot's lowest point that bears load.
        hard: whether a failure is fatal (default: a warning).
    """
    ta = np.asarray(t, dtype=np.float64)
    st = np.asarray(stance, dtype=bool)
    worst = 0.0
    where = ""
    steps = 0
    for i, f in enumerate(feet):
        heel = replay.sites[f.heel]
        toe = replay.sites[f.toe]
        low = np.minimum(heel[:, 2], toe[:, 2])
        for a, b in stance_phases(st[:, i]):
            if b - a < 2:
                continue
            steps += 1
            slip = 0.0
            for p in (heel, toe):
                loaded = np.flatnonzero(p[a:b, 2] - low[a:b] <= load_band)
                if loaded.size < 2:
                    continue
                xy = p[a + loaded, :2]
                slip = max(slip, float(np.linalg.norm(xy - xy[0], axis=1).max()))
            if slip * 1000.0 > worst:
                worst = slip * 1000.0
                where = f"{f.label} foot, stance t = {ta[a]:.2f}-{ta[b - 1]:.2f} s"
    if worst < 1e-6:
        worst, where = 0.0, ""
    detail = (f"worst step: {where}; {steps} stance phase(s)" if where
              else f"no slip; {steps} stance phase(s)")
    return CheckResult("foot_skating", worst, threshold_mm, "mm", worst <= threshold_mm, hard,
                       detail)


def zmp_cart_table(com: ArrayLike, t: ArrayLike, *, floor_z: ArrayLike = 0.0,
                   gravity: float = GRAVITY) -> FloatArray:
    """Zero-moment point on the floor from the centre of mass (cart-table model).

    ``p = c_xy - (c_z - floor_z) / (g + c''_z) * c''_xy``, with the CoM acceleration from
    second differences at the sample times (the end samples take their neighbours').

    Args:
        com: centre of mass [m], shape (T, 3).
        t: sample times [s], shape (T,).
        floor_z: floor height [m], scalar or per sample, shape (T,) (the support's height
            on stairs).
        gravity: gravitational acceleration [m/s^2].

    Returns:
        ZMP [m] on the floor, shape (T, 2).
    """
    c = np.asarray(com, dtype=np.float64)
    ta = np.asarray(t, dtype=np.float64)
    if c.shape[0] < 3:
        return c[:, :2].copy()
    _, _, inner, _ = finite_differences(c, ta)
    acc = np.concatenate([inner[:1], inner, inner[-1:]])
    denom = np.maximum(gravity + acc[:, 2], 1e-3)
    floor = np.asarray(floor_z, dtype=np.float64)
    return np.asarray(c[:, :2] - ((c[:, 2] - floor) / denom)[:, None] * acc[:, :2],
                      dtype=np.float64)


def convex_hull(points: ArrayLike) -> FloatArray:
    """Counter-clockwise convex hull of 2-D points (Andrew's monotone chain), shape (H, 2)."""
    p = np.unique(np.asarray(points, dtype=np.float64).reshape(-1, 2), axis=0)
    if p.shape[0] < 3:
        return p

    def cross(o: FloatArray, a: FloatArray, b: FloatArray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    lower: list[FloatArray] = []
    for q in p:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    upper: list[FloatArray] = []
    for q in p[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    return np.array(lower[:-1] + upper[:-1])


def polygon_signed_distance(point: ArrayLike, hull: ArrayLike) -> float:
    """Distance [m] from a point to a convex polygon: positive outside, negative inside.

    Args:
        point: shape (2,).
        hull: counter-clockwise vertices, shape (H, 2) (H >= 1).
    """
    x = np.asarray(point, dtype=np.float64)
    h = np.asarray(hull, dtype=np.float64)
    if h.shape[0] == 0:
        raise SimError("empty support polygon")
    if h.shape[0] == 1:
        return float(np.linalg.norm(x - h[0]))
    a = h
    b = np.roll(h, -1, axis=0)
    e = b - a
    length2 = np.maximum((e ** 2).sum(axis=1), 1e-18)
    s = np.clip(((x - a) * e).sum(axis=1) / length2, 0.0, 1.0)
    nearest = float(np.min(np.linalg.norm(a + s[:, None] * e - x, axis=1)))
    if h.shape[0] < 3:
        return nearest
    side = e[:, 0] * (x[1] - a[:, 1]) - e[:, 1] * (x[0] - a[:, 0])
    return -nearest if bool(np.all(side >= 0)) else nearest


def check_zmp(replay: Replay, t: ArrayLike, stance: ArrayLike, *,
              feet: Sequence[FootNames] = FEET, floor_z: ArrayLike = 0.0,
              min_fraction: float = 0.95, max_outside_mm: float = 20.0,
              hard: bool = False) -> tuple[CheckResult, CheckResult]:
    """ZMP inside the support polygon of the stance feet.

    Frames without a stance foot (flight) are left out.

    Args:
        replay: kinematics with the centre of mass and the sole corners of each foot geom.
        t: sample times [s], shape (T,).
        stance: stance flags, shape (T, F).
        feet: the feet, in ``stance`` column order.
        floor_z: floor height [m], scalar or per sample, shape (T,).
        min_fraction: fraction of supported frames that must have the ZMP inside.
        max_outside_mm: worst distance outside tolerated [mm].
        hard: whether a failure is fatal (default: a warning).

    Returns:
        ``(zmp_support: fraction of frames inside, zmp_outside: worst distance [mm])``.
    """
    ta = np.asarray(t, dtype=np.float64)
    st = np.asarray(stance, dtype=bool)
    zmp = zmp_cart_table(replay.com, ta, floor_z=floor_z)
    dist = np.full(ta.shape[0], np.nan)
    for k in range(ta.shape[0]):
        corners = [replay.sole_corners[g][k, :, :2] for i, f in enumerate(feet)
                   if st[k, i] for g in f.geoms if g in replay.sole_corners]
        if corners:
            dist[k] = polygon_signed_distance(zmp[k], convex_hull(np.concatenate(corners)))
    supported = ~np.isnan(dist)
    n_sup = int(supported.sum())
    flight = ta.shape[0] - n_sup
    if n_sup == 0:
        note = "no frame has a stance foot"
        return (CheckResult("zmp_support", 0.0, min_fraction, "fraction", False, hard, note,
                            op=">="),
                CheckResult("zmp_outside", 0.0, max_outside_mm, "mm", True, hard, note))
    inside = dist[supported] <= 0.0
    fraction = float(inside.mean())
    worst_k = int(np.nanargmax(dist))
    worst_mm = max(float(dist[worst_k]) * 1000.0, 0.0)
    first_out = np.flatnonzero(supported & (dist > 0))
    detail = (f"{int(inside.sum())} of {n_sup} supported frames inside"
              + (f", first outside at t = {ta[first_out[0]]:.3f} s" if first_out.size else "")
              + f"; {flight} frame(s) without support")
    out_detail = (f"worst at t = {ta[worst_k]:.3f} s" if worst_mm > 0
                  else f"inside everywhere; smallest margin {-float(np.nanmax(dist)) * 1000:.1f}"
                  " mm")
    return (CheckResult("zmp_support", fraction, min_fraction, "fraction",
                        fraction >= min_fraction, hard, detail, op=">="),
            CheckResult("zmp_outside", worst_mm, max_outside_mm, "mm",
                        worst_mm <= max_outside_mm, hard, out_detail))
