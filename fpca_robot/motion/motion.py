"""The :class:`Skeleton` and :class:`Motion` value types.

A motion is a skeleton (joint names, parents, rest offsets, per-joint BVH channel layout)
plus, per frame, every joint's local rotation and local translation. Conventions:

- A joint's local transform maps child coordinates to parent coordinates:
  ``x_parent = R_local @ x_child + t_local``.
- ``rotations[f, j]`` is the 3 x 3 rotation matrix ``R_local`` of joint ``j`` at frame ``f``.
  For a BVH joint with channel order ``Zrotation Xrotation Yrotation`` it is
  ``Rz(z) @ Rx(x) @ Ry(y)`` (angles in the file's degrees).
- ``translations[f, j]`` is ``t_local``: for joints without position channels it equals the
  rest ``offsets[j]`` at every frame; for joints with position channels (every BVH root,
  and every joint of some files) it is the per-frame value from the file.
- Lengths are in the file's unit; ``unit_m`` says how many metres one unit is.
  ``up_axis`` is ``"Y"`` or ``"Z"``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from fpca_robot.errors import MotionFormatError

__all__ = ["Motion", "Skeleton"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_ROTATION_ORDERS = {a + b + c for a in "XYZ" for b in "XYZ" for c in "XYZ" if len({a, b, c}) == 3}


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A joint hierarchy.

    Attributes:
        names: joint names, shape (J,), unique, in depth-first BVH order (parents first).
        parents: parent index per joint, shape (J,); ``-1`` for the root (index 0 only).
        offsets: rest offset of each joint in its parent's frame [file units], shape (J, 3).
        rotation_orders: per joint, the BVH rotation channel order, e.g. ``"ZXY"``.
        position_channels: per joint, the BVH position channel order (e.g. ``"XYZ"``), or
            ``""`` for a joint without position channels.
        channel_layout: per joint, the full channel list in file order, e.g.
            ``("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")``.
        end_sites: ``{joint index: End Site offset [file units], shape (3,)}``.
        up_axis: ``"Y"`` or ``"Z"``.
        unit_m: metres per file length unit (0.01 for centimetres).
        roles: ``{role: joint name}`` given by a skeleton map file
            (:mod:`fpca_robot.motion.roles_map`); roles not given here are detected from
            the names or the shape (:mod:`fpca_robot.motion.roles`).
    """

    names: tuple[str, ...]
    parents: IntArray
    offsets: FloatArray
    rotation_orders: tuple[str, ...]
    position_channels: tuple[str, ...]
    channel_layout: tuple[tuple[str, ...], ...]
    end_sites: dict[int, FloatArray] = field(default_factory=dict)
    up_axis: str = "Y"
    unit_m: float = 1.0
    roles: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.names)
        parents = np.asarray(self.parents, dtype=np.int64)
        offsets = np.asarray(self.offsets, dtype=np.float64)
        object.__setattr__(self, "parents", parents)
        object.__setattr__(self, "offsets", offsets)
        if n == 0:
            raise MotionFormatError("skeleton has no joints")
        if len(set(self.names)) != n:
            dup = sorted({x for x in self.names if self.names.count(x) > 1})
            raise MotionFormatError(f"duplicate joint names {dup}")
        if parents.shape != (n,) or offsets.shape != (n, 3):
            raise MotionFormatError(
                f"skeleton arrays disagree: {n} names, parents {parents.shape}, "
                f"offsets {offsets.shape} (expected ({n},) and ({n}, 3))"
            )
        if parents[0] != -1 or np.any(parents[1:] < 0) or np.any(parents[1:] >= np.arange(1, n)):
            raise MotionFormatError("parents must list the root first (-1) and each parent "
                                    "before its children")
        for name, seq in (("rotation_orders", self.rotation_orders),
                          ("position_channels", self.position_channels),
                          ("channel_layout", self.channel_layout)):
            if len(seq) != n:
                raise MotionFormatError(f"skeleton {name} has {len(seq)} entries, expected {n}")
        for j, order in enumerate(self.rotation_orders):
            if order not in _ROTATION_ORDERS:
                raise MotionFormatError(
                    f"joint {self.names[j]!r}: rotation order {order!r} is not a permutation "
                    "of XYZ")
        if self.up_axis not in ("Y", "Z"):
            raise MotionFormatError(f"up_axis {self.up_axis!r}: expected 'Y' or 'Z'")
        if not (np.isfinite(self.unit_m) and self.unit_m > 0):
            raise MotionFormatError(f"unit_m {self.unit_m!r}: expected a positive number")
        if not np.all(np.isfinite(offsets)):
            raise MotionFormatError("skeleton offsets contain NaN or infinity")

    @property
    def n_joints(self) -> int:
        """Number of joints J (End Sites not counted)."""
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of joint ``name``; raises :class:`KeyError` listing the joints."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"joint {name!r} not in skeleton; available: "
                           f"{', '.join(self.names)}") from None

    def children(self, j: int) -> list[int]:
        """Indices of the direct children of joint ``j``."""
        return [int(k) for k in np.nonzero(self.parents == j)[0]]

    def same_topology(self, other: Skeleton) -> bool:
        """Whether ``other`` has the same joint names and parents (offsets may differ)."""
        return self.names == other.names and np.array_equal(self.parents, other.parents)


@dataclass(frozen=True, eq=False)
class Motion:
    """A skeletal motion sampled at a fixed frame rate.

    Attributes:
        skeleton: the joint hierarchy.
        rotations: local rotation matrices, shape (T, J, 3, 3).
        translations: local translations [file units], shape (T, J, 3).
        fps: frames per second (> 0).
        name: where the motion came from (a file path or a label), used in messages.
    """

    skeleton: Skeleton
    rotations: FloatArray
    translations: FloatArray
    fps: float
    name: str = "<motion>"

    def __post_init__(self) -> None:
        rot = np.asarray(self.rotations, dtype=np.float64)
        tr = np.asarray(self.translations, dtype=np.float64)
        object.__setattr__(self, "rotations", rot)
        object.__setattr__(self, "translations", tr)
        n = self.skeleton.n_joints
        if rot.ndim != 4 or rot.shape[1:] != (n, 3, 3):
            raise MotionFormatError(f"{self.name}: rotations have shape {rot.shape}, "
                                    f"expected (T, {n}, 3, 3)")
        if tr.shape != (rot.shape[0], n, 3):
            raise MotionFormatError(f"{self.name}: translations have shape {tr.shape}, "
                                    f"expected ({rot.shape[0]}, {n}, 3)")
        if rot.shape[0] == 0:
            raise MotionFormatError(f"{self.name}: motion has no frames")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise MotionFormatError(f"{self.name}: frame rate {self.fps!r} is not a positive "
                                    "number")
        for label, arr in (("rotations", rot), ("translations", tr)):
            bad = ~np.isfinite(arr).reshape(arr.shape[0], -1).all(axis=1)
            if bad.any():
                raise MotionFormatError(f"{self.name}: {label} contain NaN or infinity at "
                                        f"frame {int(np.argmax(bad))}")

    @property
    def n_frames(self) -> int:
        """Number of frames T."""
        return int(self.rotations.shape[0])

    @property
    def duration(self) -> float:
        """Duration [s]: ``n_frames / fps``."""
        return self.n_frames / self.fps

    @property
    def times(self) -> FloatArray:
        """Frame times [s], shape (T,), starting at 0."""
        return np.arange(self.n_frames, dtype=np.float64) / self.fps

    def with_frames(self, rotations: FloatArray, translations: FloatArray,
                    fps: float | None = None, name: str | None = None) -> Motion:
        """A new motion on the same skeleton with other frames."""
        return Motion(self.skeleton, rotations, translations,
                      self.fps if fps is None else fps, self.name if name is None else name)

    def slice(self, start: int, stop: int) -> Motion:
        """Frames ``start`` (inclusive) to ``stop`` (exclusive) as a new motion."""
        return self.with_frames(self.rotations[start:stop], self.translations[start:stop],
                                name=f"{self.name}[{start}:{stop}]")
