"""Balance planning on stairs: footstep heights, swing over the step edge, the pelvis climbing.

A stair motion's footfalls come at heights of their own: on stairs climbed one step per
footfall (step over step), each landing is one rise above (or below) the landing before.
The rise is the motion's own: the human's climb (the root's height change over the clip,
or per cycle for a one-cycle clip, which has two footfalls), scaled to the robot like
the rest of the motion (:func:`rise_per_step`). :func:`stair_heights` gives every
footstep its tread height; the planner then

- puts each stance foot flat on its tread;
- swings a foot over the step edges: straight up first, then across with the sole
  ``lift`` above every tread under it (the one it leaves, the one the other foot stands
  on, the one it lands on: above the higher of the treads on either side of each edge
  before it gets there), then straight down onto its tread (:func:`stair_swing`), so the
  toe clears the riser in front of it and the heel the edge behind it;
- raises the pelvis with the support: at most crouched over the lower stance tread in
  double support, over the higher of the two in single support (:func:`support_ground`),
  and no higher than the legs reach (:func:`stair_pelvis_heights`);
- keeps the ZMP preview 2-D (x, y), the cart-table height over the support.

Tread runs: the feet of a double support stand on adjacent treads; the foot on the lower
one stands wholly on it, the one on the higher may overhang the edge
(:func:`~fpca_robot.robot.terrain.riser`) but keeps its single-support ZMP point on the
tread with the ZMP margin, which asks for a least step length
(:func:`stair_step_needed`); the stride is raised where the motion's is shorter.

Units: positions [m], times [s].
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fpca_robot.balance.footsteps import SIDES, SupportSchedule, stair_heights
from fpca_robot.motion.kinematics import up_index
from fpca_robot.motion.motion import Motion
from fpca_robot.robot.terrain import EDGE_GAP_M, riser

__all__ = ["LIFT_END", "MOVE_END", "PELVIS_RISE_SHARE", "STAIR_CROUCH_M",
           "STAIR_ZMP_MARGIN_M",
           "STAIR_ZMP_SHIFT_M", "motion_climb",
           "rise_per_step",
           "stair_heights", "stair_pelvis_heights", "stair_step_lengths", "stair_step_needed",
           "stair_swing",
           "support_ground"]

FloatArray = NDArray[np.float64]

PELVIS_RISE_SHARE = 0.3
"""Least share of a single support in which the pelvis rises by a rise on stairs
(quasi-static: the cart-table ZMP assumes a CoM at a constant height)."""

STAIR_ZMP_MARGIN_M = 0.03
"""Up stairs, the least distance of the single-support ZMP point of a foot whose heel
overhangs a step edge from that edge [m] (the tread's edge bounds the support polygon: a
robot lagging a little behind its plan in physics must not tip over it)."""

STAIR_ZMP_SHIFT_M = 0.022
"""Up stairs, the single-support ZMP point lies this much further ahead of the stance
ankle [m]: onto the tread, away from the edge the heel overhangs (and the steps can be
that much shorter)."""

LIFT_END = 0.15
"""Share of a stair swing spent lifting the foot straight up before it moves."""

MOVE_END = 0.9
"""Share of a stair swing by which the foot is over its footstep (then it comes down)."""

STAIR_CROUCH_M = 0.01
"""Least pelvis crouch over the support on stairs [m]: the pelvis is as high as the
stance legs reach (within ``max_reach``), which the swing leg needs to lift the foot a
rise and a clearance above its stance tread within the hip's and knee's limits."""


def motion_climb(motion: Motion, *, periodic: bool) -> float:
    """The human motion's height change [m]: root height at the end less at the start.

    For a one-cycle clip the climb of one cycle (the sample after the last is the next
    cycle's first).
    """
    n = motion.n_frames
    if n < 2:
        return 0.0
    up = up_index(motion.skeleton)
    root = motion.translations[:, 0, up] * motion.skeleton.unit_m
    climb = float(root[-1] - root[0])
    return climb * n / (n - 1) if periodic else climb


def rise_per_step(climb_m: float, *, periodic: bool, footfalls: int) -> float:
    """The rise of each step [m] from a clip's climb.

    Args:
        climb_m: the height change of the clip at robot scale [m] (per cycle for a
            one-cycle clip).
        periodic: the clip is one gait cycle (two footfalls).
        footfalls: landings in the clip (when not periodic).
    """
    steps = 2 if periodic else max(footfalls, 1)
    return float(climb_m) / steps


def stair_step_needed(sole: tuple[float, float], forward: float, margin: float,
                      rise: float) -> float:
    """Least distance between the feet of a double support on stairs [m].

    Going up, the riser stands just in front of the lower foot's toes and the upper foot
    must still have its ZMP point (``forward`` from the ankle) ``margin`` in front of the
    edge; going down, the riser is just behind the lower foot's heel and the upper foot's
    ZMP point must be ``margin`` behind it.

    Args:
        sole: the sole's ``(back, front)`` from the ankle [m].
        forward: the single-support ZMP point ahead of the ankle [m].
        margin: the ZMP margin [m] (going up at least :data:`STAIR_ZMP_MARGIN_M`).
        rise: the rise per step [m] (its sign: up or down).
    """
    back, front = sole
    if rise > 0:
        return front + EDGE_GAP_M - forward + max(margin, STAIR_ZMP_MARGIN_M)
    return forward + margin + EDGE_GAP_M - back


def stair_step_lengths(schedule: SupportSchedule) -> FloatArray:
    """Distance along the heading between the feet of every double support [m].

    Each landing against the other foot's stance at that time, and the first stances.
    """
    out = [abs(schedule.steps["l"][0].u - schedule.steps["r"][0].u)]
    for side in SIDES:
        other = schedule.steps["r" if side == "l" else "l"]
        for st in schedule.steps[side][1:]:
            under = [o for o in other if o.t_on <= st.t_on + 1e-9 <= o.t_off + 2e-9]
            if under:
                out.append(abs(st.u - under[-1].u))
    return np.asarray(out, dtype=np.float64)


def _smoothstep(s: FloatArray) -> FloatArray:
    s = np.clip(s, 0.0, 1.0)
    return np.asarray(s * s * (3.0 - 2.0 * s), dtype=np.float64)


def _min_jerk(s: FloatArray) -> FloatArray:
    s = np.clip(s, 0.0, 1.0)
    return np.asarray(s ** 3 * (10.0 - 15.0 * s + 6.0 * s * s), dtype=np.float64)


def stair_swing(tau: FloatArray, u: tuple[float, float, float], z: tuple[float, float, float],
                sole: tuple[float, float], lift: float) -> tuple[FloatArray, FloatArray]:
    """A swing over the step edges: horizontal progress and sole height.

    The foot leaves the tread at ``z[0]``, passes the tread the other foot stands on
    (``z[1]``) and lands on the one at ``z[2]``; each riser (edge) lies where
    :func:`~fpca_robot.robot.terrain.riser` puts it. The sole keeps ``lift`` above every tread
    under it (and under it a little before and after, so it is up before the edge comes),
    rises straight up before it moves (the first :data:`LIFT_END` of the swing), moves by
    minimum jerk until :data:`MOVE_END`, coming down over its footstep's tread once the
    riser is behind it, and comes straight down onto the tread.

    Args:
        tau: swing phase in [0, 1], shape (N,).
        u: ankle positions along the heading [m]: the footstep left, the other foot's,
            the footstep landed on.
        z: their tread heights [m].
        sole: the sole's ``(back, front)`` from the ankle along the foot [m].
        lift: clearance above the treads [m].

    Returns:
        ``(s, z)``: the share of the horizontal way done and the sole height [m], each
        shape (N,).
    """
    t = np.asarray(tau, dtype=np.float64)
    back, front = sole
    e1 = riser(u[0], z[0], u[1], z[1], sole)
    e2 = riser(u[1], z[1], u[2], z[2], sole)
    grid = np.linspace(0.0, 1.0, 401)
    sg = _min_jerk((grid - LIFT_END) / (MOVE_END - LIFT_END))
    ua = u[0] + sg * (u[2] - u[0])
    lo, hi = np.minimum(ua + back, ua + front), np.maximum(ua + back, ua + front)
    # over the tread it lands on the clearance tapers off over the last third of the way
    landing = lift * np.clip((1.0 - sg) / 0.3, 0.0, 1.0)
    levels = np.stack([np.where(lo < e1, z[0] + lift, -np.inf),
                       np.where((hi >= e1) & (lo < e2), z[1] + lift, -np.inf),
                       np.where(hi >= e2, z[2] + np.where(lo < e2 + 0.01, lift, landing),
                                -np.inf)])
    need = levels.max(axis=0)
    r = 20                                  # a twentieth of the swing either side
    padded = np.pad(need, r, mode="edge")
    dilated = np.array([padded[k:k + 2 * r + 1].max() for k in range(grid.size)])
    a = r // 2
    kernel = np.ones(2 * a + 1) / (2 * a + 1)
    smooth = np.convolve(np.pad(dilated, a, mode="edge"), kernel, mode="valid")
    k0, k1 = int(np.searchsorted(grid, LIFT_END)), int(np.searchsorted(grid, MOVE_END))
    zg = smooth.copy()
    zg[:k0] = z[0] + (smooth[k0] - z[0]) * _smoothstep(grid[:k0] / LIFT_END)
    zg[k1:] = smooth[k1] + (z[2] - smooth[k1]) * _smoothstep(
        (grid[k1:] - MOVE_END) / (1.0 - MOVE_END))
    s = _min_jerk((t - LIFT_END) / (MOVE_END - LIFT_END))
    return s, np.asarray(np.interp(t, grid, zg), dtype=np.float64)


def support_ground(tread: dict[str, FloatArray], stance: NDArray[np.bool_]) -> FloatArray:
    """Height of the support the pelvis is crouched over [m], shape (N,).

    In double support the lower of the two treads (the trailing leg reaches it); in
    single support the higher of the last and the next double support's values, so the
    stance leg can lift the body over the step while the other foot swings (how high the
    pelvis really goes is for the legs' reach, :func:`stair_pelvis_heights`).

    Args:
        tread: per foot, the height of its tread [m], ``{"l"|"r": (N,)}``.
        stance: stance flags (left, right), shape (N, 2).
    """
    n = stance.shape[0]
    both = stance[:, 0] & stance[:, 1]
    low = np.minimum(tread["l"], tread["r"])
    out = np.where(both, low, np.nan)
    padded = np.concatenate([[True], both, [True]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        before = out[a - 1] if a > 0 else low[0]
        after = out[b] if b < n else low[-1]
        out[a:b] = max(before, after)
    return np.asarray(out, dtype=np.float64)


def _erode(x: FloatArray, radius: int) -> FloatArray:
    """A smooth lower envelope of ``x``, nowhere above it.

    A running minimum over ``2 radius + 1`` samples, then a running mean over ``radius``.
    """
    if radius < 1 or x.size < 2:
        return x
    padded = np.pad(x, radius, mode="edge")
    low = np.array([padded[k:k + 2 * radius + 1].min() for k in range(x.size)])
    a = max(radius // 2, 1)
    kernel = np.ones(2 * a + 1) / (2 * a + 1)
    return np.asarray(np.convolve(np.pad(low, a, mode="edge"), kernel, mode="valid"),
                      dtype=np.float64)


def _rise_limited(x: FloatArray, step: float) -> FloatArray:
    """The highest path nowhere above ``x`` that rises by at most ``step`` a sample."""
    out = np.asarray(x, dtype=np.float64).copy()
    for k in range(1, out.size):
        out[k] = min(out[k], out[k - 1] + step)
    return out


def stair_pelvis_heights(ankles: dict[str, FloatArray], stance: NDArray[np.bool_],
                         pelvis_xy: FloatArray, rot: FloatArray,
                         hips: dict[str, FloatArray], reach_m: dict[str, float],
                         cap: FloatArray, rise: float, fps: float,
                         share: float = PELVIS_RISE_SHARE,
                         smooth_s: float = 0.05) -> FloatArray:
    """Pelvis heights on stairs [m], shape (N,): as high as the stance legs reach.

    Each leg bounds the pelvis from above (the stance legs, and the swing leg, which
    must reach down to its next tread): its hip may be at most ``reach_m`` from the
    ankle point (:data:`~fpca_robot.balance.config.BalanceConfig.max_reach` of
    the leg's length, less a margin); ``cap`` (the crouched height over the support)
    bounds it too. The bound is smoothed without rising above it (a running minimum over
    ``smooth_s`` either side, then a running mean), and the pelvis rises by a rise in no
    less than ``share`` of the median single support (a sudden lift of the body, as the
    swing foot leaves the lower tread, tips the robot back over the step edge); it may
    come down as fast as the bound does (going down, the swing leg must reach its
    tread).

    Args:
        ankles: ankle points in the world [m], ``{"l"|"r": (N, 3)}``.
        stance: stance flags (left, right), shape (N, 2) (every foot bounds the pelvis,
            kept for the callers' symmetry).
        pelvis_xy: the pelvis's horizontal path [m], shape (N, 2).
        rot: torso orientation (upright, yaw), shape (3, 3).
        hips: each leg's hip point in the torso frame [m], ``{"l"|"r": (3,)}``.
        reach_m: each leg's longest hip-to-ankle distance [m].
        cap: highest pelvis allowed [m], shape (N,).
        rise: the rise per step [m].
        fps: sample rate [1/s].
        share: least share of a single support the pelvis takes to rise by a rise.
        smooth_s: smoothing radius [s].
    """
    z = np.asarray(cap, dtype=np.float64).copy()
    for side in SIDES:
        hip = rot @ hips[side]
        dxy = ankles[side][:, :2] - (pelvis_xy + hip[:2])
        room = np.sqrt(np.maximum(reach_m[side] ** 2 - (dxy ** 2).sum(axis=1), 0.0))
        bound = ankles[side][:, 2] - hip[2] + room
        z = np.minimum(z, bound)
    single = stance.sum(axis=1) == 1
    padded = np.concatenate([[False], single, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    lengths = edges[1::2] - edges[::2]
    n_single = float(np.median(lengths)) if lengths.size else 1.0
    z = _erode(z, int(round(smooth_s * fps)))
    return _rise_limited(z, abs(rise) / max(share * n_single, 1.0))
