"""Servo specifications and the radians <-> ticks conversion of each joint.

A Dynamixel X-series servo in position mode counts 4096 ticks per revolution, with tick
2048 at 0 rad (ROBOTIS convention; facts.md). A joint angle ``q`` [rad] maps to the servo
angle ``direction * q + offset_rad`` [rad], and that to ticks::

    ticks = 2048 + (direction * q + offset_rad) * 4096 / (2 pi)

so ``direction = -1`` mirrors a joint (OP3's left and right sides) and ``offset_rad`` is
the calibration offset in the servo's own frame. Limits are given in joint radians; their
tick counterparts are rounded inward, so that no integer tick inside them maps outside the
radian limits.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hw.control_table import MODELS
from hw.errors import SafetyError

__all__ = [
    "CENTER_TICK",
    "MAX_TICK",
    "TICKS_PER_REV",
    "ServoGroup",
    "ServoSpec",
    "rad_per_tick",
]

TICKS_PER_REV = MODELS["XM430-W350"].ticks_per_rev  # the same for every X model in MODELS
assert all(m.ticks_per_rev == TICKS_PER_REV for m in MODELS.values())
CENTER_TICK = TICKS_PER_REV // 2
MAX_TICK = TICKS_PER_REV - 1
_TICKS_PER_RAD = TICKS_PER_REV / (2.0 * math.pi)
# Limits may reach this many ticks past the servo's range (+-pi reaches tick 4096); the tick
# limits are then the range's ends.
_SLACK = 2
# Rounding tolerance [rad]: limits given as whole ticks map back to those ticks.
_RAD_TOL = 1e-12


def rad_per_tick() -> float:
    """Angle of one tick [rad] (about 1.53e-3 rad, 0.088 deg)."""
    return 1.0 / _TICKS_PER_RAD


def _finite(name: str, field_name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise SafetyError(f"joint {name}: {field_name} must be a number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise SafetyError(f"joint {name}: {field_name} must be finite, got {out!r}")
    return out


@dataclass(frozen=True)
class ServoSpec:
    """One joint driven by one Dynamixel servo.

    Attributes:
        name: joint name, as in the trajectory's ``joint_names``.
        servo_id: Dynamixel ID, 0-252.
        model: servo model name, e.g. ``"XM430-W350"``.
        offset_rad: calibration offset in the servo's frame [rad].
        direction: +1, or -1 for a mirrored joint.
        min_rad: lower joint limit [rad].
        max_rad: upper joint limit [rad], greater than ``min_rad``.
        max_velocity_rad_s: speed limit of the joint [rad/s], positive.
        min_ticks: lower limit in ticks (derived, rounded inward).
        max_ticks: upper limit in ticks (derived, rounded inward).

    Raises:
        SafetyError: on any invalid field; the message names the joint, the value and what
            was expected.
    """

    name: str
    servo_id: int
    model: str = "XM430-W350"
    offset_rad: float = 0.0
    direction: int = 1
    min_rad: float = -math.pi
    max_rad: float = math.pi
    max_velocity_rad_s: float = 4.8
    min_ticks: int = field(init=False)
    max_ticks: int = field(init=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise SafetyError(f"servo name must be a non-empty string, got {self.name!r}")
        name = self.name
        sid = self.servo_id
        if isinstance(sid, bool) or not isinstance(sid, (int, np.integer)) or not 0 <= sid <= 252:
            raise SafetyError(f"joint {name}: servo_id {sid!r} is not an integer in [0, 252]")
        object.__setattr__(self, "servo_id", int(sid))
        label = f"joint {name} (id {int(sid)})"
        if not isinstance(self.model, str) or not self.model:
            raise SafetyError(f"{label}: model must be a non-empty string, got {self.model!r}")
        if self.direction not in (1, -1) or isinstance(self.direction, bool):
            raise SafetyError(f"{label}: direction {self.direction!r} must be +1 or -1")
        object.__setattr__(self, "direction", int(self.direction))
        for key in ("offset_rad", "min_rad", "max_rad", "max_velocity_rad_s"):
            object.__setattr__(self, key, _finite(label, key, getattr(self, key)))
        if not self.min_rad < self.max_rad:
            raise SafetyError(f"{label}: min_rad {self.min_rad} must be below max_rad "
                              f"{self.max_rad}")
        if self.max_velocity_rad_s <= 0:
            raise SafetyError(f"{label}: max_velocity_rad_s {self.max_velocity_rad_s} must be "
                              "positive")
        a = self.rad_to_ticks_float(self.min_rad)
        b = self.rad_to_ticks_float(self.max_rad)
        lo = math.ceil(min(a, b) - 1e-9)
        hi = math.floor(max(a, b) + 1e-9)
        # Guard against rounding: every tick in [lo, hi] must map inside [min_rad, max_rad].
        while lo <= hi and not self._inside(lo):
            lo += 1
        while hi >= lo and not self._inside(hi):
            hi -= 1
        if lo > hi:
            raise SafetyError(f"{label}: limits [{self.min_rad}, {self.max_rad}] rad contain no "
                              "whole tick")
        if lo < -_SLACK or hi > MAX_TICK + _SLACK:
            raise SafetyError(
                f"{label}: limits [{self.min_rad}, {self.max_rad}] rad with offset "
                f"{self.offset_rad} rad map to ticks [{lo}, {hi}], outside the servo's range "
                f"[0, {MAX_TICK}]")
        object.__setattr__(self, "min_ticks", max(0, int(lo)))
        object.__setattr__(self, "max_ticks", min(MAX_TICK, int(hi)))

    def _inside(self, tick: int) -> bool:
        q = self.ticks_to_rad(tick)
        return self.min_rad - _RAD_TOL <= q <= self.max_rad + _RAD_TOL

    @property
    def label(self) -> str:
        """``"joint NAME (id N)"``, the way messages name this joint."""
        return f"joint {self.name} (id {self.servo_id})"

    def rad_to_ticks_float(self, q: float) -> float:
        """Joint angle [rad] to ticks, unrounded."""
        return CENTER_TICK + (self.direction * q + self.offset_rad) * _TICKS_PER_RAD

    def ticks_to_rad(self, ticks: float) -> float:
        """Ticks to joint angle [rad]."""
        return self.direction * ((ticks - CENTER_TICK) / _TICKS_PER_RAD - self.offset_rad)

    def max_step_ticks(self, period_s: float) -> int:
        """Largest goal change in one cycle of ``period_s`` [s] within the speed limit [ticks].

        Raises:
            SafetyError: if the speed limit allows less than one tick per cycle.
        """
        step = math.floor(self.max_velocity_rad_s * period_s * _TICKS_PER_RAD)
        if step < 1:
            raise SafetyError(
                f"{self.label}: max_velocity_rad_s {self.max_velocity_rad_s} allows less than "
                f"one tick per {period_s * 1e3:.3g} ms cycle; raise it or lower the rate")
        return step


class ServoGroup:
    """An ordered set of joints, with conversions vectorised over them.

    Args:
        specs: one :class:`ServoSpec` per joint; names and IDs must be unique.

    Raises:
        SafetyError: on an empty set or a duplicate name or ID.
    """

    def __init__(self, specs: Iterable[ServoSpec]):
        self.specs: tuple[ServoSpec, ...] = tuple(specs)
        if not self.specs:
            raise SafetyError("no servos given")
        for spec in self.specs:
            if not isinstance(spec, ServoSpec):
                raise SafetyError(f"expected ServoSpec, got {type(spec).__name__}")
        seen_names: dict[str, int] = {}
        seen_ids: dict[int, str] = {}
        for spec in self.specs:
            if spec.name in seen_names:
                raise SafetyError(f"joint {spec.name} is listed twice")
            if spec.servo_id in seen_ids:
                raise SafetyError(f"servo id {spec.servo_id} is used by both joint "
                                  f"{seen_ids[spec.servo_id]} and joint {spec.name}")
            seen_names[spec.name] = spec.servo_id
            seen_ids[spec.servo_id] = spec.name
        self.names: tuple[str, ...] = tuple(s.name for s in self.specs)
        self.ids: tuple[int, ...] = tuple(s.servo_id for s in self.specs)
        self.direction = np.array([s.direction for s in self.specs], dtype=float)
        self.offset_rad = np.array([s.offset_rad for s in self.specs], dtype=float)
        self.min_rad = np.array([s.min_rad for s in self.specs], dtype=float)
        self.max_rad = np.array([s.max_rad for s in self.specs], dtype=float)
        self.max_velocity_rad_s = np.array([s.max_velocity_rad_s for s in self.specs])
        self.min_ticks = np.array([s.min_ticks for s in self.specs], dtype=np.int64)
        self.max_ticks = np.array([s.max_ticks for s in self.specs], dtype=np.int64)

    def __len__(self) -> int:
        return len(self.specs)

    def __repr__(self) -> str:
        return f"ServoGroup({', '.join(self.names)})"

    def label(self, j: int) -> str:
        """How messages name joint ``j`` (``"joint l_knee (id 14)"``)."""
        return self.specs[j].label

    def index_of(self, names: Sequence[str]) -> NDArray[np.int64]:
        """Column of each joint of this group in a list of ``names``.

        Args:
            names: joint names of a trajectory, shape (J',).

        Returns:
            For each joint of the group, its index in ``names``, shape (J,).

        Raises:
            SafetyError: naming the joints of the group that ``names`` lacks.
        """
        where = {str(n): i for i, n in enumerate(names)}
        missing = [n for n in self.names if n not in where]
        if missing:
            raise SafetyError(f"joints {', '.join(missing)} are not in the given names "
                              f"({', '.join(map(str, names))})")
        return np.array([where[n] for n in self.names], dtype=np.int64)

    def _check_shape(self, a: NDArray[np.float64], what: str) -> None:
        if a.ndim == 0 or a.shape[-1] != len(self):
            raise SafetyError(f"{what}: expected a last axis of {len(self)} joints "
                              f"({', '.join(self.names)}), got shape {a.shape}")

    def rad_to_ticks_float(self, q: ArrayLike) -> NDArray[np.float64]:
        """Joint angles [rad], shape (..., J), to unrounded ticks, same shape (NaN stays NaN)."""
        a = np.asarray(q, dtype=float)
        self._check_shape(a, "joint angles")
        if np.isfinite(a).all() and np.abs(a).max(initial=0.0) < 1e6:
            return CENTER_TICK + (self.direction * a + self.offset_rad) * _TICKS_PER_RAD
        with np.errstate(over="ignore", invalid="ignore"):
            return CENTER_TICK + (self.direction * a + self.offset_rad) * _TICKS_PER_RAD

    def rad_to_ticks(self, q: ArrayLike) -> NDArray[np.int64]:
        """Joint angles [rad], shape (..., J), to the nearest ticks, same shape.

        Raises:
            SafetyError: on a non-finite angle or one beyond the servo's tick range, naming
                the joint.
        """
        t = self.rad_to_ticks_float(q)
        bad = ~np.isfinite(t) | (t < -0.5) | (t >= MAX_TICK + 0.5)
        if bad.any():
            idx = np.argwhere(bad)[0]
            j = int(idx[-1])
            value = np.asarray(q, dtype=float)[tuple(idx)]
            raise SafetyError(f"{self.label(j)}: angle {value} rad cannot be converted to a "
                              f"tick in [0, {MAX_TICK}]")
        return np.rint(t).astype(np.int64)

    def ticks_to_rad(self, ticks: ArrayLike) -> NDArray[np.float64]:
        """Ticks, shape (..., J), to joint angles [rad], same shape."""
        t = np.asarray(ticks, dtype=float)
        self._check_shape(t, "ticks")
        return self.direction * ((t - CENTER_TICK) / _TICKS_PER_RAD - self.offset_rad)

    def max_step_ticks(self, period_s: float) -> NDArray[np.int64]:
        """Per-joint goal change allowed in one cycle of ``period_s`` [s], shape (J,) [ticks]."""
        if not (math.isfinite(period_s) and period_s > 0):
            raise SafetyError(f"period {period_s!r} s must be a positive number")
        return np.array([s.max_step_ticks(period_s) for s in self.specs], dtype=np.int64)
