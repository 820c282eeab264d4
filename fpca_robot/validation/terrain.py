"""The terrain a trajectory is validated on: a flat floor, or stairs from its own footfalls.

``--terrain auto`` finds the trajectory's stance phases on its replayed feet along its
root path (:func:`still_stance`: where each foot is still at a low point of its path,
so no floor height is assumed), takes each phase's sole height (the median over the phase of the
foot's lowest sole corner) and extent along the heading, and builds the
:class:`~fpca_robot.robot.terrain.Staircase` of those footfalls. A periodic trajectory
(played several cycles in physics) has its footfalls repeated, each cycle shifted by the
root's travel and climb per cycle. When the heights stay within
:data:`~fpca_robot.robot.terrain.FLAT_THRESHOLD_M` of one another (a walk on the level)
the floor stays flat (at height 0, as it is without terrain); ``--terrain flat`` always
keeps it.

:func:`treads_reached` measures what a physics playback climbed: the treads the feet
stood on (loaded, the sole on the tread).

Units: positions [m], times [s].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.errors import ConfigError
from fpca_robot.robot.terrain import (
    FLAT_THRESHOLD_M,
    Footfall,
    Staircase,
    staircase_from_footfalls,
)
from sim.kinematics import FEET, Replay

__all__ = ["TERRAIN_MODES", "TerrainChoice", "TerrainMode", "choose_terrain",
           "replay_footfalls", "still_stance", "treads_reached"]

FloatArray = NDArray[np.float64]

TerrainMode = Literal["auto", "flat"]
TERRAIN_MODES: tuple[str, ...] = ("auto", "flat")

ON_TREAD_M = 0.01
"""A loaded sole this close to a tread's height stands on it [m]."""


@dataclass(frozen=True, eq=False)
class TerrainChoice:
    """The terrain used, and why.

    Attributes:
        mode: what was asked (``"auto"`` or ``"flat"``).
        stairs: the staircase (``None``: the flat floor at 0).
        footfalls: stance phases found (over every played cycle).
        note: why the floor stayed flat, or ``""``.
    """

    mode: str
    stairs: Staircase | None
    footfalls: int
    note: str = ""

    def to_json(self) -> dict[str, Any]:
        """``{"mode", "kind", "footfalls", "note", ...}`` (with the staircase's figures)."""
        base: dict[str, Any] = {"mode": self.mode, "footfalls": self.footfalls,
                                "note": self.note}
        if self.stairs is None:
            return {**base, "kind": "flat", "treads": 1, "heights_m": [0.0], "rises_m": [],
                    "runs_m": [], "edges_m": []}
        return {**base, **self.stairs.to_json()}


def _phases(flags: NDArray[np.bool_]) -> list[tuple[int, int]]:
    padded = np.concatenate([[False], flags, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


STILL_SHARE = 0.1
"""A foot is still below this share of its own fast (95th percentile) speed."""

MIN_STANCE_S = 0.1
"""Shortest stance phase [s]."""

LOW_POINT_M = 0.001
"""A stance's foot comes down to it and lifts from it by at least this much [m] (within
three times :data:`MIN_STANCE_S` of its ends)."""


def still_stance(replay: Replay, t: ArrayLike) -> NDArray[np.bool_]:
    """Stance of each foot without a known floor, shape (T, 2).

    A foot stands where its sole centre is still (below :data:`STILL_SHARE` of its own
    fast speed, so a motion slowed down keeps its phases) for at least
    :data:`MIN_STANCE_S`, and the run is a low point of the foot's path (the foot
    is higher just before and just after it, :data:`LOW_POINT_M`: a foot pausing in
    the air, between lifting and moving on or before coming down, is not standing).
    """
    ta = np.asarray(t, dtype=np.float64)
    n = ta.shape[0]
    out = np.zeros((n, len(FEET)), dtype=bool)
    if n < 3:
        out[:] = True
        return out
    dt = float(np.median(np.diff(ta)))
    need = max(int(np.ceil(MIN_STANCE_S / dt - 1e-9)), 2)
    for i, foot in enumerate(FEET):
        p = replay.sites[foot.sole]
        v = np.linalg.norm(np.gradient(p, ta, axis=0), axis=1)
        fast = float(np.percentile(v, 95))
        still = v <= max(STILL_SHARE * fast, 1e-4)
        for a, b in _phases(still):
            if b - a < need:
                continue
            z = float(np.median(p[a:b, 2]))
            before = p[max(a - 3 * need, 0):a, 2]
            after = p[b:b + 3 * need, 2]
            low = all(x.size == 0 or float(x.max()) >= z + LOW_POINT_M
                      for x in (before, after))
            if low:
                out[a:b, i] = True
    return out


def replay_footfalls(replay: Replay, t: ArrayLike, origin: ArrayLike,
                     heading: ArrayLike) -> list[tuple[int, Footfall]]:
    """The stance phases of a replayed trajectory, ``[(touch-down frame, footfall)]``.

    Args:
        replay: kinematics with the foot sites and sole corners.
        t: sample times [s], shape (T,).
        origin: world point of ``u = 0`` [m], shape (2,).
        heading: unit walking direction, shape (2,).

    Returns:
        In touch-down order.
    """
    stance = still_stance(replay, t)
    o = np.asarray(origin, dtype=np.float64)
    h = np.asarray(heading, dtype=np.float64)
    out = []
    for i, foot in enumerate(FEET):
        corners = np.concatenate([replay.sole_corners[g] for g in foot.geoms
                                  if g in replay.sole_corners], axis=1)
        low = corners[:, :, 2].min(axis=1)
        for a, b in _phases(stance[:, i]):
            mid = (a + b) // 2
            u = (corners[mid, :, :2] - o) @ h
            out.append((a, Footfall(float(u.min()), float(u.max()),
                                    float(np.median(low[a:b])), i)))
    out.sort(key=lambda x: (x[0], x[1].back))
    return out


def choose_terrain(replay: Replay, t: ArrayLike, root_pos: ArrayLike, *, mode: str,
                   periodic: bool, cycles: int, heading: ArrayLike,
                   threshold: float = FLAT_THRESHOLD_M) -> TerrainChoice:
    """The terrain to validate on (see the module docstring).

    Args:
        replay: kinematics of the trajectory along its root path.
        t: sample times [s], shape (T,).
        root_pos: the root path [m], shape (T, 3).
        mode: ``"auto"`` or ``"flat"``.
        periodic: the trajectory is one cycle, played ``cycles`` times.
        cycles: cycles played.
        heading: the planned walking direction, shape (2,).
        threshold: largest height difference within one tread [m].

    Raises:
        ConfigError: an unknown mode.
    """
    if mode not in TERRAIN_MODES:
        raise ConfigError(f"--terrain {mode!r}: expected one of {', '.join(TERRAIN_MODES)}")
    if mode == "flat":
        return TerrainChoice(mode, None, 0)
    root = np.asarray(root_pos, dtype=np.float64)
    h = np.asarray(heading, dtype=np.float64)
    origin = root[0, :2]
    found = replay_footfalls(replay, t, origin, h)
    falls = [f for _, f in found]
    if periodic and cycles > 1 and falls:
        n = root.shape[0]
        shift = (root[-1] - root[0]) * n / max(n - 1, 1)
        du, dz = float(shift[:2] @ h), float(shift[2])
        falls = [Footfall(f.back + c * du, f.front + c * du, f.z + c * dz, f.foot)
                 for c in range(cycles) for f in falls]
    if not falls:
        return TerrainChoice(mode, None, 0, "no stance phase found: flat floor")
    zs = np.array([f.z for f in falls])
    if float(np.ptp(zs)) <= threshold:
        return TerrainChoice(mode, None, len(falls),
                             f"footfall heights within {1000 * float(np.ptp(zs)):.0f} mm: "
                             "flat floor")
    try:
        stairs = staircase_from_footfalls(falls, origin, h, threshold=threshold)
    except ConfigError as exc:
        return TerrainChoice(mode, None, len(falls), f"no staircase fits: {exc}; flat floor")
    return TerrainChoice(mode, stairs, len(falls))


def treads_reached(stairs: Staircase, replay: Replay, foot_load: ArrayLike,
                   weight_n: float, *, share: float = 0.3) -> dict[str, Any]:
    """Which treads the feet stood on in a physics playback.

    A foot stands on a tread while it carries at least ``share`` of the weight and its
    lowest sole corner is within :data:`ON_TREAD_M` of the height of a tread under the
    sole (a sole may overhang the tread's edge).

    Args:
        stairs: the staircase.
        replay: kinematics of the simulated coordinates.
        foot_load: normal force per foot (left, right) at those samples [N], shape (N, 2).
        weight_n: the robot's weight [N].
        share: share of the weight that counts as standing.

    Returns:
        ``{"start_tread", "last_tread", "steps_climbed" (treads from the start tread to
        the farthest one stood on, along the stairs), "planned_steps" (treads from the
        first to the last), "last_tread_per_foot": [left, right]}``.
    """
    load = np.asarray(foot_load, dtype=np.float64)
    best: list[int | None] = [None, None]
    start: int | None = None
    for i, foot in enumerate(FEET):
        corners = np.concatenate([replay.sole_corners[g] for g in foot.geoms
                                  if g in replay.sole_corners], axis=1)
        low = corners[:, :, 2].min(axis=1)
        # the treads under the sole (a sole may overhang an edge): the one at its height
        idx = stairs.tread_index(corners[:, :, :2])
        lo_idx, hi_idx = idx.min(axis=1), idx.max(axis=1)
        loaded = load[:, i] >= share * weight_n
        first: int | None = None
        for k in np.flatnonzero(loaded):
            levels = np.arange(lo_idx[k], hi_idx[k] + 1)
            on = levels[np.abs(stairs.heights[levels] - low[k]) <= ON_TREAD_M]
            if on.size:
                tread = int(on.max())
                first = tread if first is None else first
                best[i] = tread if best[i] is None else max(best[i] or 0, tread)
        if first is not None:
            start = first if start is None else min(start, first)
    reached = [b for b in best if b is not None]
    s0 = 0 if start is None else start
    last = max(reached) if reached else s0
    return {"start_tread": s0, "last_tread": last, "steps_climbed": last - s0,
            "planned_steps": int(stairs.edges.size), "last_tread_per_foot": best}
