"""The robot description: joints, servos, limits, bus settings and the human joint map.

A robot is a TOML file (``configs/op3.toml`` is the default robot; ``configs/template.toml``
documents every key) plus an MJCF model. :func:`load_robot` reads and validates the file into
the frozen value objects of this module; the parsing and its file/table/key error messages
live in :mod:`fpca_robot.robot.config_toml`.

Units: angles [rad], angular speeds [rad/s], torques [N m]. Arrays returned by
:class:`RobotConfig` are in config order (the order of the ``[joints.*]`` tables).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from fpca_robot.errors import ConfigError
from fpca_robot.robot.servos import SERVO_MODELS, ServoModel

if TYPE_CHECKING:  # pragma: no cover
    from hw.units import ServoSpec

__all__ = [
    "AXES",
    "SERVO_MODELS",
    "BusSpec",
    "JointSpec",
    "MapEntry",
    "RobotConfig",
    "ServoModel",
    "bus_field_problem",
]

FloatArray = NDArray[np.float64]

AXES: tuple[str, ...] = ("x", "y", "z")
"""Human body-frame axes a :class:`MapEntry` may name (X left, Y up, Z forward)."""

_BAUDRATES = (9_600, 57_600, 115_200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000)


@dataclass(frozen=True)
class JointSpec:
    """One joint of the robot and the servo that drives it.

    Attributes:
        name: joint name, as in the MJCF and in trajectories' ``joint_names``.
        id: Dynamixel ID, 0-252.
        model: servo model name (a key of the config's servo models).
        axis: joint axis in the parent link's frame (unit vector, as in the MJCF).
        direction: +1, or -1 when the servo turns against ``axis``.
        offset_rad: calibration offset in the servo's frame [rad]: the servo angle is
            ``direction * q + offset_rad``.
        min_rad: lower position limit [rad].
        max_rad: upper position limit [rad], above ``min_rad``.
        max_velocity_rad_s: velocity limit [rad/s], positive.
        max_torque_nm: torque limit [N m], positive.

    Raises:
        ConfigError: on an invalid field (the message names the joint and the field).
    """

    name: str
    id: int
    model: str
    axis: tuple[float, float, float]
    direction: int
    offset_rad: float
    min_rad: float
    max_rad: float
    max_velocity_rad_s: float
    max_torque_nm: float

    def __post_init__(self) -> None:
        label = f"joint {self.name}"
        if not isinstance(self.name, str) or not self.name.strip():
            raise ConfigError(f"joint name {self.name!r} must be a non-empty string")
        if isinstance(self.id, bool) or not isinstance(self.id, int) or not 0 <= self.id <= 252:
            raise ConfigError(f"{label}: id {self.id!r} must be an integer in [0, 252]")
        if self.direction not in (1, -1) or isinstance(self.direction, bool):
            raise ConfigError(f"{label}: direction {self.direction!r} must be +1 or -1")
        axis = np.asarray(self.axis, dtype=np.float64)
        norm = float(np.linalg.norm(axis)) if axis.shape == (3,) else 0.0
        if not (math.isfinite(norm) and norm > 1e-9):
            raise ConfigError(f"{label}: axis {self.axis!r} must be a non-zero 3-vector")
        object.__setattr__(self, "axis", tuple(float(a) for a in axis / norm))
        for key in ("offset_rad", "min_rad", "max_rad", "max_velocity_rad_s", "max_torque_nm"):
            if not math.isfinite(getattr(self, key)):
                raise ConfigError(f"{label}: {key} {getattr(self, key)!r} must be finite")
        if not self.min_rad < self.max_rad:
            raise ConfigError(f"{label}: min_rad {self.min_rad} must be below max_rad "
                              f"{self.max_rad}")
        if self.max_velocity_rad_s <= 0 or self.max_torque_nm <= 0:
            raise ConfigError(f"{label}: max_velocity_rad_s {self.max_velocity_rad_s} and "
                              f"max_torque_nm {self.max_torque_nm} must be positive")

    def contains(self, q: float) -> bool:
        """Whether angle ``q`` [rad] is inside ``[min_rad, max_rad]``."""
        return self.min_rad <= q <= self.max_rad


def bus_field_problem(key: str, value: object) -> str | None:
    """What is wrong with ``value`` for :class:`BusSpec` field ``key``, or ``None``."""
    if key == "port":
        return None if isinstance(value, str) and value else "must be a device name"
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return "must be a finite number"
    if key == "baudrate" and value not in _BAUDRATES:
        return f"is not one of {', '.join(map(str, _BAUDRATES))}"
    if key == "protocol" and value != 2.0:
        return "is not supported (only 2.0)"
    if key == "return_delay_us" and not (isinstance(value, int) and 0 <= value <= 508
                                         and value % 2 == 0):
        return "must be an even integer number of microseconds in [0, 508]"
    if key == "rate_hz" and not 0 < value <= 1000:
        return "must be in (0, 1000]"
    return None


@dataclass(frozen=True)
class BusSpec:
    """Settings of the Dynamixel bus.

    Attributes:
        port: serial device, e.g. ``"/dev/ttyUSB0"`` (may be overridden at run time).
        baudrate: line rate [bit/s], one the X series supports (57,600 ... 4,500,000).
        protocol: Dynamixel protocol version; only 2.0 is supported.
        return_delay_us: servos' Return Delay Time [us], 0-508, even.
        rate_hz: control loop rate [Hz], in (0, 1000].
    """

    port: str = "/dev/ttyUSB0"
    baudrate: int = 2_000_000
    protocol: float = 2.0
    return_delay_us: int = 0
    rate_hz: float = 125.0

    def __post_init__(self) -> None:
        for key in ("port", "baudrate", "protocol", "return_delay_us", "rate_hz"):
            problem = bus_field_problem(key, getattr(self, key))
            if problem:
                raise ConfigError(f"bus: {key} {getattr(self, key)!r} {problem}")

    @property
    def period_s(self) -> float:
        """Control period [s]."""
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class MapEntry:
    """How one robot joint follows the human (see ``configs/op3.toml``, ``[map.*]``).

    The robot angle is ``neutral + sign * scale * angle`` [rad], where ``angle`` is the
    component about ``axis`` of the rotation of human joint ``source`` relative to
    ``relative_to``, measured from the human's neutral pose in the body frame
    (X left, Y up, Z forward).

    Attributes:
        source: human joint whose rotation drives the robot joint.
        relative_to: human joint the rotation is relative to; ``None`` for the parent.
        axis: ``"x"``, ``"y"`` or ``"z"``.
        sign: +1 or -1.
        scale: positive gain (dimensionless).
        neutral: robot angle [rad] at the human's neutral pose.
    """

    source: str
    relative_to: str | None = None
    axis: str = "x"
    sign: int = 1
    scale: float = 1.0
    neutral: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.source, str) or not self.source:
            raise ConfigError(f"map: source {self.source!r} must be a joint name")
        if self.axis not in AXES:
            raise ConfigError(f"map {self.source}: axis {self.axis!r} must be one of "
                              f"{', '.join(AXES)}")
        if self.sign not in (1, -1) or isinstance(self.sign, bool):
            raise ConfigError(f"map {self.source}: sign {self.sign!r} must be +1 or -1")
        if not (math.isfinite(self.scale) and self.scale > 0):
            raise ConfigError(f"map {self.source}: scale {self.scale!r} must be positive")
        if not math.isfinite(self.neutral):
            raise ConfigError(f"map {self.source}: neutral {self.neutral!r} must be finite")

    @property
    def axis_index(self) -> int:
        """0, 1 or 2 for ``axis`` x, y or z."""
        return AXES.index(self.axis)


@dataclass(frozen=True)
class RobotConfig:
    """A validated robot description.

    Attributes:
        name: robot name, e.g. ``"op3"``.
        joints: the joints in config order, shape (J,).
        bus: bus settings.
        mjcf: the robot's MJCF file (the robot alone).
        scene: an MJCF scene that includes the robot (floor, lights), or ``None``.
        standing_pose: standing joint angles [rad] in config order, shape (J,).
        joint_maps: ``{convention: {robot joint: MapEntry}}``.
        servo_models: servo models the joints may use, by name.
        velocity_margin: fraction of the no-load speed used as default velocity limit.
        torque_margin: fraction of the stall torque used as default torque limit.
        description: free text.
        source: the TOML file this came from, or ``None``.

    Raises:
        ConfigError: on duplicate names or IDs, an unknown servo model, a standing angle
            outside its limits, or a map naming an unknown joint.
    """

    name: str
    joints: tuple[JointSpec, ...]
    bus: BusSpec
    mjcf: Path
    scene: Path | None = None
    standing_pose: tuple[float, ...] = ()
    joint_maps: Mapping[str, Mapping[str, MapEntry]] = field(default_factory=dict)
    servo_models: Mapping[str, ServoModel] = field(default_factory=lambda: SERVO_MODELS)
    velocity_margin: float = 0.8
    torque_margin: float = 0.8
    description: str = ""
    source: Path | None = None

    def __post_init__(self) -> None:
        if not self.joints:
            raise ConfigError(f"robot {self.name}: no joints")
        names = [j.name for j in self.joints]
        for what, values in (("name", names), ("id", [j.id for j in self.joints])):
            seen: dict[object, str] = {}
            for joint, value in zip(self.joints, values, strict=True):
                if value in seen:
                    raise ConfigError(f"robot {self.name}: duplicate joint {what} {value!r} "
                                      f"({seen[value]} and {joint.name})")
                seen[value] = joint.name
        for joint in self.joints:
            if joint.model not in self.servo_models:
                raise ConfigError(f"joint {joint.name}: unknown servo model {joint.model!r}; "
                                  f"known: {', '.join(sorted(self.servo_models))}")
        pose = tuple(float(q) for q in self.standing_pose) or (0.0,) * len(names)
        if len(pose) != len(names):
            raise ConfigError(f"robot {self.name}: standing_pose has {len(pose)} angles, "
                              f"expected {len(names)}")
        object.__setattr__(self, "standing_pose", pose)
        for joint, q in zip(self.joints, pose, strict=True):
            if not joint.contains(q):
                raise ConfigError(f"joint {joint.name}: standing angle {q} rad is outside "
                                  f"[{joint.min_rad}, {joint.max_rad}]")
        maps = {}
        for convention, entries in self.joint_maps.items():
            for robot_joint in entries:
                if robot_joint not in names:
                    raise ConfigError(f"map {convention}: {robot_joint!r} is not a joint of "
                                      f"robot {self.name}")
            maps[convention] = MappingProxyType(dict(entries))
        object.__setattr__(self, "joint_maps", MappingProxyType(maps))
        object.__setattr__(self, "servo_models", MappingProxyType(dict(self.servo_models)))

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names in config order, shape (J,)."""
        return tuple(j.name for j in self.joints)

    @property
    def n_joints(self) -> int:
        """Number of joints J."""
        return len(self.joints)

    @property
    def mjcf_path(self) -> Path:
        """The robot's MJCF file."""
        return self.mjcf

    @property
    def scene_path(self) -> Path | None:
        """The MJCF scene that includes the robot, if the config names one."""
        return self.scene

    @property
    def conventions(self) -> tuple[str, ...]:
        """Naming conventions that have a joint map."""
        return tuple(self.joint_maps)

    def index(self, name: str) -> int:
        """Config-order index of joint ``name``; raises :class:`ConfigError` if unknown."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise ConfigError(f"robot {self.name} has no joint {name!r}; joints: "
                              f"{', '.join(self.joint_names)}") from None

    def joint(self, name: str) -> JointSpec:
        """The :class:`JointSpec` of joint ``name``."""
        return self.joints[self.index(name)]

    def _array(self, key: str) -> FloatArray:
        return np.array([getattr(j, key) for j in self.joints], dtype=np.float64)

    def lower_limits(self) -> FloatArray:
        """Lower position limits [rad], shape (J,)."""
        return self._array("min_rad")

    def upper_limits(self) -> FloatArray:
        """Upper position limits [rad], shape (J,)."""
        return self._array("max_rad")

    def position_limits(self) -> tuple[FloatArray, FloatArray]:
        """``(lower, upper)`` position limits [rad], each shape (J,)."""
        return self.lower_limits(), self.upper_limits()

    def velocity_limits(self) -> FloatArray:
        """Velocity limits [rad/s], shape (J,)."""
        return self._array("max_velocity_rad_s")

    def torque_limits(self) -> FloatArray:
        """Torque limits [N m], shape (J,)."""
        return self._array("max_torque_nm")

    def standing_q(self) -> FloatArray:
        """Standing pose [rad], shape (J,)."""
        return np.array(self.standing_pose, dtype=np.float64)

    def standing_dict(self) -> dict[str, float]:
        """Standing pose as ``{joint name: angle [rad]}``."""
        return dict(zip(self.joint_names, self.standing_pose, strict=True))

    def joint_map(self, convention: str) -> Mapping[str, MapEntry]:
        """The human-to-robot map of ``convention`` (``{robot joint: MapEntry}``).

        Raises:
            ConfigError: if the config has no map for ``convention``; the message lists the
                conventions it has and how to add one.
        """
        try:
            return self.joint_maps[convention]
        except KeyError:
            where = f" ({self.source})" if self.source else ""
            raise ConfigError(
                f"robot {self.name}{where} has no joint map for convention {convention!r}; "
                f"maps: {', '.join(self.conventions) or 'none'}; add a [map.{convention}] "
                "table naming a source joint per robot joint") from None

    def servo_specs(self) -> list[ServoSpec]:
        """One :class:`hw.units.ServoSpec` per joint, in config order."""
        from hw.units import ServoSpec

        return [ServoSpec(name=j.name, servo_id=j.id, model=j.model, offset_rad=j.offset_rad,
                          direction=j.direction, min_rad=j.min_rad, max_rad=j.max_rad,
                          max_velocity_rad_s=j.max_velocity_rad_s) for j in self.joints]

    def summary(self) -> dict[str, Any]:
        """A JSON-ready description (joints, limits, bus, files)."""
        return {
            "robot": self.name,
            "config": str(self.source) if self.source else None,
            "mjcf": str(self.mjcf),
            "scene": str(self.scene) if self.scene else None,
            "bus": {"port": self.bus.port, "baudrate": self.bus.baudrate,
                    "protocol": self.bus.protocol, "return_delay_us": self.bus.return_delay_us,
                    "rate_hz": self.bus.rate_hz},
            "velocity_margin": self.velocity_margin,
            "torque_margin": self.torque_margin,
            "joints": [{"name": j.name, "id": j.id, "model": j.model, "axis": list(j.axis),
                        "direction": j.direction, "offset_rad": j.offset_rad,
                        "min_rad": j.min_rad, "max_rad": j.max_rad,
                        "max_velocity_rad_s": j.max_velocity_rad_s,
                        "max_torque_nm": j.max_torque_nm, "standing_rad": q}
                       for j, q in zip(self.joints, self.standing_pose, strict=True)],
            "maps": list(self.conventions),
        }
