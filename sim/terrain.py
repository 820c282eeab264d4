"""Terrain in the scene: a scene compiled with static boxes (stair treads) on its floor.

:func:`load_with_boxes` adds box geoms to the world body of an MJCF scene (through
``mujoco.MjSpec``, the file is not changed) and may lower or raise the floor plane, so a
staircase whose lowest tread lies below zero still stands on the floor. The boxes take
the floor geom's friction, contact parameters and material; they are named
``terrain_0``, ``terrain_1``, ... (:func:`terrain_geom_names`).

Units: positions and half sizes [m], yaw [rad] about Z.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

from sim.errors import SimError
from sim.model import _compile, _spec

__all__ = ["TERRAIN_PREFIX", "TerrainBox", "load_with_boxes", "terrain_geom_names"]

FloatArray = NDArray[np.float64]

TERRAIN_PREFIX = "terrain_"
"""Name prefix of the terrain boxes."""


@dataclass(frozen=True)
class TerrainBox:
    """One static box.

    Attributes:
        centre: box centre in the world [m], shape (3,).
        half: half sizes along its axes [m], shape (3,), each > 0.
        yaw: rotation about the world Z axis [rad].
    """

    centre: tuple[float, float, float]
    half: tuple[float, float, float]
    yaw: float = 0.0


def terrain_geom_names(model: mujoco.MjModel) -> tuple[str, ...]:
    """Names of the terrain boxes in a compiled model (empty for a flat scene)."""
    return tuple(model.geom(g).name for g in range(model.ngeom)
                 if model.geom(g).name.startswith(TERRAIN_PREFIX))


def load_with_boxes(path: str | Path, boxes: Sequence[TerrainBox], *,
                    floor_geom: str = "floor", floor_z: float = 0.0) -> mujoco.MjModel:
    """Compile an MJCF scene with static boxes added to its world body.

    Args:
        path: the scene (with a floor plane named ``floor_geom``).
        boxes: the boxes to add.
        floor_geom: the floor plane; the boxes copy its friction, solref, solimp and
            material.
        floor_z: height the floor plane is moved to [m].

    Raises:
        SimError: the file is missing or does not compile, has no ``floor_geom``, or a box
            has a size that is not positive.
    """
    spec = _spec(path)
    floor = next((g for g in spec.geoms if g.name == floor_geom), None)
    if floor is None:
        raise SimError(f"{path}: no floor geom {floor_geom!r} to put terrain on")
    floor.pos = [float(floor.pos[0]), float(floor.pos[1]), float(floor_z)]
    for k, box in enumerate(boxes):
        half = [float(h) for h in box.half]
        if not all(math.isfinite(h) and h > 0 for h in half):
            raise SimError(f"terrain box {k}: half sizes {half} must be positive")
        geom = spec.worldbody.add_geom(
            name=f"{TERRAIN_PREFIX}{k}", type=mujoco.mjtGeom.mjGEOM_BOX, size=half,
            pos=[float(c) for c in box.centre],
            quat=[math.cos(box.yaw / 2), 0.0, 0.0, math.sin(box.yaw / 2)])
        geom.friction = np.array(floor.friction, dtype=np.float64)
        geom.solref = np.array(floor.solref, dtype=np.float64)
        geom.solimp = np.array(floor.solimp, dtype=np.float64)
        geom.rgba = [0.55, 0.6, 0.65, 1.0]
    return _compile(spec, path)
