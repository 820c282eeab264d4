"""Stairs from a motion's own footfalls: treads, their rises and runs, and the scene with them.

A :class:`Staircase` is a run of level treads along a walking direction (the *heading*):
tread ``i`` spans ``edges[i - 1] <= u < edges[i]`` along it (the first and the last
reach on without end) at height ``heights[i]``; across the heading it is as wide as the
scene. :func:`staircase_from_footfalls` builds one from the stance phases of a motion,
each a foot's extent along the heading and its height: footfalls in time order whose
heights differ by at most ``threshold`` stand on one tread; a new height starts the next
tread. The edge between two treads (the riser) leaves every foot on the *lower* tread
wholly on it, :data:`EDGE_GAP_M` from the riser (going up: in front of its toes; going
down: behind its heels), while a foot on the higher tread may overhang the edge (its
heel going up, its toes going down: over the lower tread, in the air). Heights stay the
motion's own, so a trajectory's feet stand on the treads exactly where they stood.

:func:`terrain_scene` compiles the robot's scene with the treads as boxes (once per
process, file version and staircase), the floor plane moved to the lowest tread.

Units: positions [m] (world, Z up).
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.errors import ConfigError

__all__ = ["EDGE_GAP_M", "FLAT_THRESHOLD_M", "Footfall", "Staircase", "staircase_from_footfalls",
           "terrain_scene"]

FloatArray = NDArray[np.float64]

FLAT_THRESHOLD_M = 0.015
"""Footfall heights closer than this are one level [m] (about a third of the OP3's
scaled stair rise, 4-5 cm, and above the height noise of its stance feet)."""

EDGE_GAP_M = 0.01
"""Distance from the feet on the lower tread to the riser [m] (room for the servos' tracking
error: a swing foot landing a few millimetres long must not stub its toe on the next riser)."""

TREAD_EXTENT_M = 1.0
"""How far the first and the last tread reach beyond the footfalls [m]."""

WIDTH_M = 2.0
"""Width of the treads across the heading [m]."""


@dataclass(frozen=True)
class Footfall:
    """One stance phase of one foot.

    Attributes:
        back: rearmost point of the sole along the heading [m].
        front: foremost point [m].
        z: height of the sole [m].
        foot: 0 left, 1 right.
    """

    back: float
    front: float
    z: float
    foot: int = 0


@dataclass(frozen=True, eq=False)
class Staircase:
    """Level treads along a heading.

    Attributes:
        origin: world point of ``u = 0`` [m], shape (2,).
        heading: unit walking direction, shape (2,).
        edges: tread boundaries along the heading [m], shape (K,), increasing.
        heights: tread heights [m], shape (K + 1,).
    """

    origin: FloatArray
    heading: FloatArray
    edges: FloatArray
    heights: FloatArray

    @property
    def flat(self) -> bool:
        """Whether there is one tread only (a flat floor at ``heights[0]``)."""
        return self.edges.size == 0

    @property
    def rises(self) -> FloatArray:
        """Height change at each edge [m], shape (K,) (+ up along the heading)."""
        return np.diff(self.heights)

    @property
    def runs(self) -> FloatArray:
        """Depth of each inner tread along the heading [m], shape (K - 1,)."""
        return np.diff(self.edges)

    def along(self, xy: ArrayLike) -> FloatArray:
        """Position along the heading [m] of world points, shape (...,) from (..., 2)."""
        p = np.asarray(xy, dtype=np.float64)
        return np.asarray((p - self.origin) @ self.heading, dtype=np.float64)

    def tread_index(self, xy: ArrayLike) -> NDArray[np.int64]:
        """Index of the tread under world points, shape (...,) from (..., 2)."""
        return np.asarray(np.searchsorted(self.edges, self.along(xy), side="right"),
                          dtype=np.int64)

    def height_at(self, xy: ArrayLike) -> FloatArray:
        """Height [m] of the tread under world points, shape (...,) from (..., 2)."""
        return np.asarray(self.heights[self.tread_index(xy)], dtype=np.float64)

    def to_json(self) -> dict[str, Any]:
        """The JSON form.

        Keys: ``kind`` (``"stairs"`` or ``"flat"``), ``treads``, ``heights_m``,
        ``rises_m``, ``runs_m``, ``edges_m``, ``heading``.
        """
        return {"kind": "flat" if self.flat else "stairs",
                "treads": int(self.heights.size),
                "heights_m": self.heights.tolist(), "rises_m": self.rises.tolist(),
                "runs_m": self.runs.tolist(), "edges_m": self.edges.tolist(),
                "heading": self.heading.tolist()}

    def key(self) -> tuple[float, ...]:
        """A hashable summary (rounded to 0.1 mm) for caching compiled scenes."""
        vals = np.concatenate([self.origin, self.heading, self.edges, self.heights])
        return tuple(np.round(vals, 4).tolist())

    def boxes(self, extent: float = TREAD_EXTENT_M, width: float = WIDTH_M) -> list[Any]:
        """The treads above the lowest as :class:`sim.terrain.TerrainBox` es."""
        from sim.terrain import TerrainBox

        base = float(self.heights.min())
        bounds = np.concatenate([[self.edges[0] - extent] if self.edges.size else [-extent],
                                 self.edges,
                                 [self.edges[-1] + extent] if self.edges.size else [extent]])
        yaw = float(np.arctan2(self.heading[1], self.heading[0]))
        out = []
        for i, z in enumerate(self.heights):
            if z - base < 1e-4:
                continue
            a, b = float(bounds[i]), float(bounds[i + 1])
            mid = self.origin + 0.5 * (a + b) * self.heading
            out.append(TerrainBox((float(mid[0]), float(mid[1]), 0.5 * (base + float(z))),
                                  (0.5 * (b - a), 0.5 * width, 0.5 * (float(z) - base)),
                                  yaw))
        return out


def riser(u_behind: float, z_behind: float, u_ahead: float, z_ahead: float,
          sole: tuple[float, float]) -> float:
    """The edge between two treads with a foot on each (see the module docstring) [m].

    Args:
        u_behind: ankle of the foot on the tread behind, along the heading [m].
        z_behind: that tread's height [m].
        u_ahead: ankle of the foot on the tread ahead [m].
        z_ahead: that tread's height [m].
        sole: the sole's ``(back, front)`` from the ankle [m].
    """
    back, front = sole
    if z_ahead > z_behind:
        return u_behind + front + EDGE_GAP_M
    return u_ahead + back - EDGE_GAP_M


def staircase_from_footfalls(footfalls: Sequence[Footfall], origin: ArrayLike,
                             heading: ArrayLike, *,
                             threshold: float = FLAT_THRESHOLD_M) -> Staircase:
    """Treads from footfalls in time order (see the module docstring).

    Args:
        footfalls: the stance phases in time order (by touch-down).
        origin: world point of ``u = 0`` [m], shape (2,).
        heading: walking direction, shape (2,) (normalised here).
        threshold: largest height difference within one tread [m].

    Raises:
        ConfigError: no footfall, a heading of zero length, or treads that do not follow
            one another along the heading (the motion walks back over its own steps).
    """
    if not footfalls:
        raise ConfigError("stairs need at least one footfall (stance phase)")
    h = np.asarray(heading, dtype=np.float64)
    norm = float(np.linalg.norm(h))
    if not norm > 1e-9:
        raise ConfigError("stairs need a walking direction; the heading has zero length")
    h = h / norm
    levels: list[list[Footfall]] = [[footfalls[0]]]
    for f in footfalls[1:]:
        level = float(np.mean([g.z for g in levels[-1]]))
        if abs(f.z - level) <= threshold:
            levels[-1].append(f)
        else:
            levels.append([f])
    heights = np.array([float(np.mean([g.z for g in lv])) for lv in levels])
    edges = []
    for behind, ahead, zb, za in zip(levels[:-1], levels[1:], heights[:-1], heights[1:],
                                     strict=True):
        if za > zb:             # up: the riser just in front of the lower feet's toes
            edges.append(max(g.front for g in behind) + EDGE_GAP_M)
        else:                   # down: just behind the lower feet's heels
            edges.append(min(g.back for g in ahead) - EDGE_GAP_M)
    e = np.asarray(edges, dtype=np.float64)
    if e.size > 1 and not np.all(np.diff(e) > 0):
        raise ConfigError(f"the footfalls' levels do not follow one another along the "
                          f"heading (tread edges at {np.round(e, 3).tolist()} m)")
    return Staircase(np.asarray(origin, dtype=np.float64).reshape(2), h, e, heights)


_CACHE: dict[tuple[Any, ...], Any] = {}
_LOCK = threading.Lock()


def terrain_scene(scene_path: str | Path, stairs: Staircase) -> Any:
    """The scene compiled with the staircase's treads (cached; a shared model).

    A flat staircase gives the scene with its floor plane at ``heights[0]``.

    Raises:
        sim.errors.SimError: the scene does not compile or has no floor plane.
    """
    from sim.terrain import load_with_boxes

    target = Path(scene_path).resolve()
    try:
        stamp = target.stat().st_mtime_ns
    except OSError:
        stamp = -1
    key = (str(target), stamp, stairs.key())
    with _LOCK:
        model = _CACHE.get(key)
        if model is None:
            model = load_with_boxes(target, stairs.boxes(),
                                    floor_z=float(stairs.heights.min()))
            if len(_CACHE) > 32:
                _CACHE.clear()
            _CACHE[key] = model
    return model
