"""The robot config's ``[balance]`` and ``[stabilizer]`` tables.

``[balance]`` shapes balance-aware retargeting (:mod:`fpca_robot.balance.plan`);
``[stabilizer]`` gives the closed-loop stabilizer's gains
(:mod:`fpca_robot.balance.stabilizer`). Both tables are optional; every key has a default.
Errors name the file, the table, the key, the value and what was expected.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from fpca_robot.errors import ConfigError
from fpca_robot.robot.config import RobotConfig

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["BalanceConfig", "StabilizerGains", "balance_config", "parse_balance_tables",
           "stabilizer_gains"]


@dataclass(frozen=True)
class BalanceConfig:
    """How balance-aware retargeting reshapes a walk.

    Attributes:
        lift_m: swing foot lift above the floor at mid-swing [m].
        stride_scale: largest factor on the human's (leg-scaled) stride; lowered until
            the legs reach every footstep.
        crouch_m: pelvis lowered below its straight-leg height [m].
        zmp_margin_m: the single-support ZMP reference lies this far inside the stance
            sole's inner edge [m].
        zmp_travel_m: the single-support ZMP reference moves this far from heel to toe
            through each single support [m] (the CoM keeps moving forward over the stance
            foot, so the swing foot travels less relative to the pelvis).
        max_reach: largest hip-to-ankle distance over the leg length the plan may use.
        step_width_m: lateral distance between the ankle points [m]; 0 means the
            standing pose's.
        preview_s: ZMP preview horizon [s].
        com_iterations: passes matching the model's full-body CoM to the planned one.
        settle_s: double support held still at the start and the end [s].
        min_double_support_s: shortest double support of the walk [s] (the human's is
            a tenth of a second; the ZMP must pass from foot to foot in it).
        cycles: a one-cycle (periodic) clip is repeated this many times.
        plan_fps: sample rate of the planned trajectory [1/s].
        compliance: add to the goals what the loaded servos sag by
            (:mod:`~fpca_robot.balance.compliance`).
        lag_compensation: with ``compliance``, also lead the goals by the servos' lag
            behind a moving goal (joint damping over servo stiffness, times the speed).
    """

    lift_m: float = 0.025
    stride_scale: float = 0.5
    crouch_m: float = 0.04
    zmp_margin_m: float = 0.012
    zmp_travel_m: float = 0.07
    max_reach: float = 0.95
    step_width_m: float = 0.0
    preview_s: float = 1.6
    com_iterations: int = 3
    settle_s: float = 0.3
    min_double_support_s: float = 0.12
    cycles: int = 7
    plan_fps: float = 50.0
    compliance: bool = True
    lag_compensation: bool = True


@dataclass(frozen=True)
class StabilizerGains:
    """Gains of the torso-attitude stabilizer (per radian of tilt, per rad/s of rate).

    Attributes:
        pitch_kp: correction [rad] per radian of forward torso pitch.
        pitch_kd: correction [rad] per rad/s of pitch rate.
        roll_kp: correction [rad] per radian of torso roll.
        roll_kd: correction [rad] per rad/s of roll rate.
        hip_weight: share of the correction on the stance hip.
        knee_weight: share on the stance knee (pitch only).
        ankle_weight: share on the stance ankle.
        max_correction_rad: largest correction added to any joint [rad].
        control_hz: rate the controller runs at [1/s].
        fall_tilt_deg: torso tilt from the vertical [deg] beyond which a stream that reads
            the IMU over the bus (``play --stabilizer``, the servo twin) stops as
            ``fallen`` and switches torque off (:attr:`hw.streamer.StreamConfig.max_tilt_deg`).
    """

    pitch_kp: float = 0.8
    pitch_kd: float = 0.05
    roll_kp: float = 0.8
    roll_kd: float = 0.05
    hip_weight: float = 0.5
    knee_weight: float = 0.0
    ankle_weight: float = 0.5
    max_correction_rad: float = 0.35
    control_hz: float = 125.0
    fall_tilt_deg: float = 45.0


_INT_KEYS = {"com_iterations", "cycles"}
_BOOL_KEYS = {"compliance", "lag_compensation"}
_NON_NEGATIVE = {"step_width_m", "settle_s", "min_double_support_s", "pitch_kp", "pitch_kd",
                 "roll_kp", "roll_kd", "hip_weight", "knee_weight", "ankle_weight", "lift_m",
                 "crouch_m", "zmp_margin_m", "zmp_travel_m"}
_FRACTION = {"stride_scale", "max_reach"}
_DEGREES = {"fall_tilt_deg"}


def _parse(path: Path, name: str, table: object, cls: type[Any]) -> Any:
    if table is None:
        return cls()
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: [{name}]: expected a table, got {table!r}")
    known = {f.name for f in fields(cls)}
    values: dict[str, Any] = {}
    for key, value in table.items():
        where = f"{path}: [{name}] {key}"
        if key not in known:
            raise ConfigError(f"{where}: unknown key; allowed keys: {', '.join(sorted(known))}")
        if key in _BOOL_KEYS:
            if not isinstance(value, bool):
                raise ConfigError(f"{where}: {value!r} is not true or false")
            values[key] = value
            continue
        if key in _INT_KEYS:
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"{where}: {value!r} is not a whole number >= 1")
            values[key] = value
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: {value!r} is not a number")
        x = float(value)
        if key in _FRACTION and not 0.0 < x <= 1.0:
            raise ConfigError(f"{where}: {x} must be a fraction in (0, 1]")
        if key in _DEGREES and not 0.0 < x <= 180.0:
            raise ConfigError(f"{where}: {x} must be an angle in (0, 180] degrees")
        if key in _NON_NEGATIVE and x < 0.0:
            raise ConfigError(f"{where}: {x} must be >= 0")
        if key not in _NON_NEGATIVE and key not in _FRACTION and x <= 0.0:
            raise ConfigError(f"{where}: {x} must be > 0")
        values[key] = x
    return cls(**values)


def parse_balance_tables(path: Path, doc: dict[str, Any]
                         ) -> tuple[BalanceConfig, StabilizerGains]:
    """The ``[balance]`` and ``[stabilizer]`` tables of a parsed robot TOML document.

    Raises:
        ConfigError: an unknown key or a value of the wrong kind or range.
    """
    bal = _parse(path, "balance", doc.get("balance"), BalanceConfig)
    stab = _parse(path, "stabilizer", doc.get("stabilizer"), StabilizerGains)
    return bal, stab


def _tables(robot: RobotConfig) -> tuple[BalanceConfig, StabilizerGains]:
    if robot.source is None:
        return BalanceConfig(), StabilizerGains()
    path = Path(robot.source)
    try:
        with open(path, "rb") as fh:
            doc = tomllib.load(fh)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read the balance tables: {exc}") from None
    return parse_balance_tables(path, doc)


def balance_config(robot: RobotConfig) -> BalanceConfig:
    """The robot's ``[balance]`` table (defaults where absent)."""
    return _tables(robot)[0]


def stabilizer_gains(robot: RobotConfig) -> StabilizerGains:
    """The robot's ``[stabilizer]`` table (defaults where absent)."""
    return _tables(robot)[1]


def fall_tilt_deg(robot: RobotConfig) -> float:
    """The ``[stabilizer]`` table's torso tilt that stops a stream as fallen [deg]."""
    return float(stabilizer_gains(robot).fall_tilt_deg)
