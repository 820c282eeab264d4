"""Reading a robot description from TOML, with errors that name the file, table and key.

The layout of the file is documented in ``configs/template.toml``; the value objects it
becomes are in :mod:`fpca_robot.robot.config`.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from fpca_robot.errors import ConfigError
from fpca_robot.robot.config import (
    SERVO_MODELS,
    BusSpec,
    JointSpec,
    MapEntry,
    RobotConfig,
    ServoModel,
    bus_field_problem,
)
from fpca_robot.robot.servos import check_control_table, rpm_to_rad_s

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["CONFIG_DIR", "PACKAGE_SCHEME", "load_robot", "parse_robot_file",
           "resolve_config_path", "resolve_resource"]

CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs"
"""The repository's robot descriptions (``op3.toml``, ``template.toml``)."""

PACKAGE_SCHEME = "package://"
"""Prefix of a file shipped inside an installed package: ``package://sim/robot.xml``."""

_TOP_KEYS = {"robot", "limits", "bus", "servo_models", "joints", "standing_pose", "map",
             "balance", "stabilizer"}
_JOINT_KEYS = {"id", "model", "axis", "direction", "offset_rad", "min_rad", "max_rad",
               "max_velocity_rad_s", "max_torque_nm"}
_JOINT_REQUIRED = {"id", "model", "axis", "min_rad", "max_rad"}
_BUS_DEFAULTS: dict[str, Any] = {"port": "/dev/ttyUSB0", "baudrate": 2_000_000, "protocol": 2.0,
                                 "return_delay_us": 0, "rate_hz": 125.0}
_MAP_KEYS = {"source", "relative_to", "axis", "sign", "scale", "neutral"}


class _Table:
    """One TOML table being read: knows its file and name for error messages."""

    def __init__(self, path: Path, name: str, data: object, allowed: set[str],
                 required: frozenset[str] | set[str] = frozenset()):
        self.path = path
        self.name = name
        if not isinstance(data, Mapping):
            raise ConfigError(f"{path}: [{name}]: expected a table, got {data!r}")
        self.data: Mapping[str, Any] = data
        for key in data:
            if key not in allowed:
                raise self.error(key, f"unknown key; allowed keys: {', '.join(sorted(allowed))}")
        for key in sorted(required):
            if key not in data:
                raise self.error(key, "missing key")

    def error(self, key: str, message: str) -> ConfigError:
        """A :class:`ConfigError` naming this file, table and ``key``."""
        return ConfigError(f"{self.path}: [{self.name}] {key}: {message}")

    def number(self, key: str, default: float | None = None) -> float:
        """A finite number (int or float)."""
        value = self.data.get(key, default)
        if value is None:
            raise self.error(key, "missing key")
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            raise self.error(key, f"{value!r} is not a finite number")
        return float(value)

    def positive(self, key: str, default: float | None = None) -> float:
        """A finite number > 0."""
        value = self.number(key, default)
        if value <= 0:
            raise self.error(key, f"{value!r} must be positive")
        return value

    def integer(self, key: str, default: int | None = None) -> int:
        """An integer."""
        value = self.data.get(key, default)
        if value is None:
            raise self.error(key, "missing key")
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"{value!r} is not an integer")
        return value

    def unit_sign(self, key: str, default: int = 1) -> int:
        """+1 or -1."""
        value = self.integer(key, default)
        if value not in (1, -1):
            raise self.error(key, f"{value!r} must be +1 or -1")
        return value

    def string(self, key: str, default: str | None = None) -> str:
        """A non-empty string."""
        value = self.data.get(key, default)
        if value is None:
            raise self.error(key, "missing key")
        if not isinstance(value, str) or not value:
            raise self.error(key, f"{value!r} is not a non-empty string")
        return value


def resolve_config_path(path_or_name: str | Path) -> Path:
    """A robot config file: an existing path, or a name in :data:`CONFIG_DIR`.

    Raises:
        ConfigError: if there is no such file (the message lists the known names).
    """
    text = str(path_or_name)
    looks_like_path = isinstance(path_or_name, Path) or "/" in text or text.endswith(".toml")
    path = Path(text) if looks_like_path else CONFIG_DIR / f"{text}.toml"
    if not path.is_file():
        known = sorted(p.stem for p in CONFIG_DIR.glob("*.toml")) if CONFIG_DIR.is_dir() else []
        raise ConfigError(f"robot config {text!r} not found ({path}); give a .toml file or "
                          f"one of: {', '.join(known) or 'none'}")
    return path


def resolve_resource(ref: str, base: Path) -> Path:
    """A file named in a config: relative to ``base`` or ``package://PKG/FILE``."""
    if ref.startswith(PACKAGE_SCHEME):
        package, _, name = ref[len(PACKAGE_SCHEME):].partition("/")
        if not package or not name:
            raise ValueError(f"{ref!r}: expected {PACKAGE_SCHEME}PACKAGE/FILE")
        try:
            root = resources.files(package)
        except ModuleNotFoundError as exc:
            raise ValueError(f"{ref!r}: no installed package {package!r}") from exc
        return Path(str(root.joinpath(name)))
    path = Path(ref)
    return path if path.is_absolute() else (base / path).resolve()


def _servo_models(path: Path, data: object) -> dict[str, ServoModel]:
    models = dict(SERVO_MODELS)
    if data is None:
        return models
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: [servo_models]: expected a table of servo models")
    for name, table in data.items():
        t = _Table(path, f"servo_models.{name}", table,
                   {"model_number", "stall_torque_nm", "no_load_speed_rpm", "voltage_v"},
                   {"model_number", "stall_torque_nm", "no_load_speed_rpm"})
        check_control_table(name, t.integer("model_number"), f"{path}: [servo_models.{name}]")
        models[name] = ServoModel(
            name, t.integer("model_number"), t.positive("stall_torque_nm"),
            rpm_to_rad_s(t.positive("no_load_speed_rpm")), t.positive("voltage_v", 12.0))
    return models


def _joint(path: Path, name: str, data: object, models: Mapping[str, ServoModel],
           velocity_margin: float, torque_margin: float) -> JointSpec:
    t = _Table(path, f"joints.{name}", data, _JOINT_KEYS, _JOINT_REQUIRED)
    servo_id = t.integer("id")
    if not 0 <= servo_id <= 252:
        raise t.error("id", f"{servo_id} is not a Dynamixel ID in [0, 252]")
    model_name = t.string("model")
    if model_name not in models:
        raise t.error("model", f"unknown servo model {model_name!r}; known: "
                      f"{', '.join(sorted(models))} (or add a [servo_models.NAME] table)")
    model = models[model_name]
    axis = t.data["axis"]
    if (not isinstance(axis, list) or len(axis) != 3
            or not all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in axis)
            or not any(a != 0 for a in axis)):
        raise t.error("axis", f"{axis!r} is not a non-zero vector of 3 numbers")
    lo, hi = t.number("min_rad"), t.number("max_rad")
    if not lo < hi:
        raise t.error("min_rad", f"{lo} is not below max_rad {hi} (expected min_rad < max_rad)")
    velocity = t.positive("max_velocity_rad_s", velocity_margin * model.no_load_speed_rad_s)
    if velocity > model.no_load_speed_rad_s:
        raise t.error("max_velocity_rad_s", f"{velocity} exceeds the {model_name} no-load speed "
                      f"{model.no_load_speed_rad_s:.3f} rad/s")
    torque = t.positive("max_torque_nm", torque_margin * model.stall_torque_nm)
    if torque > model.stall_torque_nm:
        raise t.error("max_torque_nm", f"{torque} exceeds the {model_name} stall torque "
                      f"{model.stall_torque_nm} N m")
    return JointSpec(name=name, id=servo_id, model=model_name,
                     axis=(float(axis[0]), float(axis[1]), float(axis[2])),
                     direction=t.unit_sign("direction"), offset_rad=t.number("offset_rad", 0.0),
                     min_rad=lo, max_rad=hi, max_velocity_rad_s=velocity, max_torque_nm=torque)


def _joint_maps(path: Path, data: object, joints: dict[str, JointSpec]
                ) -> dict[str, dict[str, MapEntry]]:
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: [map]: expected one table per naming convention")
    maps: dict[str, dict[str, MapEntry]] = {}
    for convention, table in data.items():
        conv = _Table(path, f"map.{convention}", table, set(joints))
        entries = {}
        for robot_joint, spec in conv.data.items():
            t = _Table(path, f"map.{convention}.{robot_joint}", spec, _MAP_KEYS, {"source"})
            axis = t.string("axis", "x")
            if axis not in ("x", "y", "z"):
                raise t.error("axis", f"{axis!r} must be \"x\", \"y\" or \"z\"")
            relative_to = t.string("relative_to") if "relative_to" in t.data else None
            neutral = t.number("neutral", 0.0)
            joint = joints[robot_joint]
            if not joint.contains(neutral):
                raise t.error("neutral", f"{neutral} rad is outside joint {robot_joint}'s "
                              f"limits [{joint.min_rad}, {joint.max_rad}]")
            entries[robot_joint] = MapEntry(
                source=t.string("source"), relative_to=relative_to, axis=axis,
                sign=t.unit_sign("sign"), scale=t.positive("scale", 1.0), neutral=neutral)
        maps[convention] = entries
    return maps


def parse_robot_file(path: Path, *, require_mjcf: bool = True) -> RobotConfig:
    """Read and validate the robot description in ``path``.

    Args:
        path: a TOML robot description.
        require_mjcf: check that the MJCF (and scene) files it names exist.

    Raises:
        ConfigError: the message names the file, the table and the key at fault.
    """
    try:
        with open(path, "rb") as fh:
            doc = tomllib.load(fh)
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text at byte {exc.start} (a robot config is "
                          "TOML, UTF-8)") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    top = _Table(path, "top level", doc, _TOP_KEYS, {"robot", "joints"})
    from fpca_robot.balance.config import parse_balance_tables

    parse_balance_tables(path, doc)  # read when needed; checked here so errors show early
    robot = _Table(path, "robot", doc["robot"], {"name", "description", "mjcf", "scene"},
                   {"name", "mjcf"})
    files: dict[str, Path | None] = {"mjcf": None, "scene": None}
    for key in files:
        if key in robot.data:
            where = robot.string(key)  # its own error already names the file and key
            try:
                files[key] = resolve_resource(where, path.parent)
            except ValueError as exc:
                raise robot.error(key, str(exc)) from None
            found = files[key]
            if require_mjcf and found is not None and not found.is_file():
                raise robot.error(key, f"{found} is not a file" if found.exists()
                                  else f"file {found} not found")
    limits = _Table(path, "limits", top.data.get("limits", {}),
                    {"velocity_margin", "torque_margin"})
    margins = {}
    for key in ("velocity_margin", "torque_margin"):
        margins[key] = limits.positive(key, 0.8)
        if margins[key] > 1.0:
            raise limits.error(key, f"{margins[key]} must be a fraction in (0, 1]")
    models = _servo_models(path, top.data.get("servo_models"))
    joint_tables = doc["joints"]
    if not isinstance(joint_tables, Mapping) or not joint_tables:
        raise ConfigError(f"{path}: [joints]: expected one [joints.NAME] table per joint")
    joints: dict[str, JointSpec] = {}
    seen_ids: dict[int, str] = {}
    for name, table in joint_tables.items():
        joint = _joint(path, name, table, models, margins["velocity_margin"],
                       margins["torque_margin"])
        if joint.id in seen_ids:
            raise ConfigError(f"{path}: [joints.{name}] id: {joint.id} is already the id of "
                              f"joint {seen_ids[joint.id]} (IDs must be unique)")
        seen_ids[joint.id] = name
        joints[name] = joint
    pose_table = _Table(path, "standing_pose", top.data.get("standing_pose", {}), set(joints))
    pose = []
    for name, joint in joints.items():
        q = pose_table.number(name, 0.0)
        if not joint.contains(q):
            raise pose_table.error(name, f"{q} rad is outside the joint's limits "
                                   f"[{joint.min_rad}, {joint.max_rad}]")
        pose.append(q)
    bus = _Table(path, "bus", top.data.get("bus", {}), set(_BUS_DEFAULTS))
    bus_values = {key: bus.data.get(key, default) for key, default in _BUS_DEFAULTS.items()}
    for key, value in bus_values.items():
        problem = bus_field_problem(key, value)
        if problem:
            raise bus.error(key, f"{value!r} {problem}")
    mjcf = files["mjcf"]
    if mjcf is None:  # pragma: no cover - "mjcf" is a required key
        raise robot.error("mjcf", "missing key")
    description = robot.data.get("description", "")
    if not isinstance(description, str):
        raise robot.error("description", f"{description!r} is not a string")
    return RobotConfig(
        name=robot.string("name"), joints=tuple(joints.values()), bus=BusSpec(**bus_values),
        mjcf=mjcf, scene=files["scene"], standing_pose=tuple(pose),
        joint_maps=_joint_maps(path, top.data.get("map"), joints), servo_models=models,
        velocity_margin=margins["velocity_margin"], torque_margin=margins["torque_margin"],
        description=description,
        source=path)

def load_robot(path_or_name: str | Path = "op3", *, require_mjcf: bool = True,
               calibration: str | Path | None = None, beside: bool = False) -> RobotConfig:
    """Load and validate a robot description, with its calibration if asked.

    Args:
        path_or_name: a TOML file, or a name such as ``"op3"`` for the repository's
            ``configs/op3.toml``.
        require_mjcf: check that the MJCF (and scene) files the config names exist.
        calibration: a calibration file (``fpca-robot calibrate``) whose offsets become the
            joints' ``offset_rad``.
        beside: without ``calibration``, take ``calibration.toml`` beside the config when
            it is there and for this robot (what the commands do).

    Raises:
        ConfigError: the message names the file, the table and the key at fault.
    """
    robot = parse_robot_file(resolve_config_path(path_or_name), require_mjcf=require_mjcf)
    if calibration is None and not beside:
        return robot
    from fpca_robot.robot.calibration_file import (
        apply_calibration,
        calibration_beside,
        read_calibration,
    )

    path = Path(calibration) if calibration is not None else calibration_beside(robot)
    return robot if path is None else apply_calibration(robot, read_calibration(path))
