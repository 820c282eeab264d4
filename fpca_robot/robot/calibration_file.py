"""Calibration files: per-joint offsets measured by ``fpca-robot calibrate``.

A calibration file is TOML::

    [calibration]
    robot = "op3"                 # the config's robot name; another robot's file is refused
    reference = "zero"            # the pose the robot was held in: every joint at 0 rad

    [offsets]                     # offset_rad per joint [rad], in the servo's frame
    r_sho_pitch = 0.0123
    ...

Its offsets replace the config's ``offset_rad`` of the joints it lists
(:func:`apply_calibration`; the others keep theirs), so every command that reads the
config (``play``, ``validate``, ``retarget``, ``mock-bus``) uses them. A command takes the
file given by ``--calibration FILE``, or else ``calibration.toml`` beside the config when
that file is for the same robot.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Mapping
from pathlib import Path

from fpca_robot.errors import ConfigError
from fpca_robot.fileio import atomic_write
from fpca_robot.robot.config import RobotConfig

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["BESIDE_CONFIG", "MAX_OFFSET_RAD", "Calibration", "apply_calibration",
           "calibration_beside", "read_calibration", "write_calibration"]

BESIDE_CONFIG = "calibration.toml"
"""The calibration file a config picks up from its own directory."""

MAX_OFFSET_RAD = math.pi
"""Largest offset a calibration file may hold [rad] (half a turn)."""

_REFERENCES = ("zero",)
_MAX_BYTES = 1 << 20


@dataclasses.dataclass(frozen=True)
class Calibration:
    """The contents of a calibration file.

    Attributes:
        robot: the robot name it was measured on.
        reference: the reference pose's name (``"zero"``: every joint at 0 rad).
        offsets: ``{joint name: offset_rad}`` [rad].
        source: the file read, or ``None``.
    """

    robot: str
    reference: str
    offsets: Mapping[str, float]
    source: Path | None = None


def read_calibration(path: str | Path) -> Calibration:
    """Read and check a calibration file.

    Raises:
        ConfigError: the message names the file, the table, the key and the value.
    """
    path = Path(path)
    try:
        if path.stat().st_size > _MAX_BYTES:
            raise ConfigError(f"{path}: {path.stat().st_size} bytes is too large for a "
                              f"calibration file (at most {_MAX_BYTES})")
        text = path.read_bytes().decode("utf-8")
        doc = tomllib.loads(text)
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not UTF-8 text (a calibration file is TOML)") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    extra = sorted(set(doc) - {"calibration", "offsets"})
    if extra:
        raise ConfigError(f"{path}: unknown table {extra[0]!r}; expected [calibration] and "
                          "[offsets]")
    head, offsets = doc.get("calibration"), doc.get("offsets")
    if not isinstance(head, dict) or not isinstance(offsets, dict):
        raise ConfigError(f"{path}: expected a [calibration] table and an [offsets] table")
    robot, reference = head.get("robot"), head.get("reference", "zero")
    if not isinstance(robot, str) or not robot:
        raise ConfigError(f"{path}: [calibration] robot: expected the robot's name, got "
                          f"{robot!r}")
    if reference not in _REFERENCES:
        raise ConfigError(f"{path}: [calibration] reference: {reference!r} is not one of "
                          f"{', '.join(_REFERENCES)}")
    values: dict[str, float] = {}
    for name, value in offsets.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                not math.isfinite(value) or abs(value) > MAX_OFFSET_RAD:
            raise ConfigError(f"{path}: [offsets] {name}: {value!r} is not an offset in "
                              f"[-pi, pi] rad")
        values[str(name)] = float(value)
    return Calibration(robot, str(reference), values, path)


def apply_calibration(robot: RobotConfig, calibration: Calibration) -> RobotConfig:
    """The config with the calibration's offsets as its joints' ``offset_rad``.

    Raises:
        ConfigError: the file is for another robot, names a joint the config lacks, or an
            offset puts a joint's range outside its servo's (0-4095 ticks).
    """
    where = calibration.source or "calibration"
    if calibration.robot != robot.name:
        raise ConfigError(f"{where}: [calibration] robot: {calibration.robot!r} is not the "
                          f"config's robot {robot.name!r}")
    names = set(robot.joint_names)
    unknown = [n for n in calibration.offsets if n not in names]
    if unknown:
        raise ConfigError(f"{where}: [offsets] {unknown[0]}: no such joint in {robot.name} "
                          f"(joints: {', '.join(robot.joint_names)})")
    joints = tuple(dataclasses.replace(j, offset_rad=calibration.offsets.get(j.name,
                                                                             j.offset_rad))
                   for j in robot.joints)
    calibrated = dataclasses.replace(robot, joints=joints)
    try:
        calibrated.servo_specs()
    except Exception as exc:  # hw's SafetyError names the joint and the ticks
        raise ConfigError(f"{where}: [offsets]: {exc}") from None
    return calibrated


def calibration_beside(robot: RobotConfig) -> Path | None:
    """``calibration.toml`` beside the config's file, if it exists and is for this robot."""
    source = getattr(robot, "source", None)
    if source is None:
        return None
    path = Path(source).parent / BESIDE_CONFIG
    if not path.is_file():
        return None
    return path if read_calibration(path).robot == robot.name else None


def write_calibration(path: str | Path, robot: str, offsets: Mapping[str, float],
                      reference: str = "zero") -> None:
    """Write a calibration file atomically (it appears whole or not at all).

    Args:
        path: the file to write.
        robot: the robot's name.
        offsets: ``{joint name: offset_rad}`` [rad], each finite and within [-pi, pi].
        reference: the reference pose's name.

    Raises:
        ConfigError: an offset out of range (nothing is written).
    """
    for name, value in offsets.items():
        if not math.isfinite(value) or abs(value) > MAX_OFFSET_RAD:
            raise ConfigError(f"calibration of {name}: {value} rad is not in [-pi, pi]")
    lines = ["# Joint offsets measured by 'fpca-robot calibrate' [rad, servo frame].",
             "[calibration]", f"robot = {_quote(robot)}", f"reference = {_quote(reference)}",
             "", "[offsets]"]
    lines += [f"{_key(name)} = {float(value)!r}" for name, value in offsets.items()]
    with atomic_write(path) as fh:
        fh.write("\n".join(lines) + "\n")


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _key(name: str) -> str:
    bare = name and all(c.isascii() and (c.isalnum() or c in "_-") for c in name)
    return name if bare else _quote(name)
