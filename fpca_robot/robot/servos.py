"""Figures of the Dynamixel servo models a robot description may name.

A config can add models of its own in a ``[servo_models.NAME]`` table; these are the ones
known without it (ROBOTIS e-manual: stall torque and no-load speed at the quoted voltage).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

from fpca_robot.errors import ConfigError

__all__ = ["SERVO_MODELS", "ServoModel", "rpm_to_rad_s"]


def rpm_to_rad_s(rpm: float) -> float:
    """Revolutions per minute to [rad/s]."""
    return rpm * 2.0 * math.pi / 60.0


@dataclass(frozen=True)
class ServoModel:
    """Figures of one Dynamixel servo model.

    Attributes:
        name: model name, e.g. ``"XM430-W350"``.
        model_number: value of the Model Number register (address 0).
        stall_torque_nm: stall torque at ``voltage_v`` [N m], positive.
        no_load_speed_rad_s: no-load speed at ``voltage_v`` [rad/s], positive.
        voltage_v: supply voltage the figures are quoted at [V].
    """

    name: str
    model_number: int
    stall_torque_nm: float
    no_load_speed_rad_s: float
    voltage_v: float = 12.0

    def __post_init__(self) -> None:
        for key in ("stall_torque_nm", "no_load_speed_rad_s", "voltage_v"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"servo model {self.name}: {key} {value!r} must be a "
                                  "positive number")


# ROBOTIS e-manual figures (stall torque / no-load speed at the quoted voltage).
SERVO_MODELS: Mapping[str, ServoModel] = MappingProxyType({
    m.name: m for m in (
        ServoModel("XM430-W350", 1020, 4.1, rpm_to_rad_s(46.0), 12.0),
        ServoModel("XM430-W210", 1030, 3.0, rpm_to_rad_s(77.0), 12.0),
        ServoModel("XL430-W250", 1060, 1.5, rpm_to_rad_s(57.0), 12.0),
        ServoModel("XM540-W270", 1120, 10.6, rpm_to_rad_s(39.0), 12.0),
        ServoModel("XL330-M288", 1200, 0.52, rpm_to_rad_s(103.0), 5.0),
        ServoModel("XL-320", 350, 0.39, rpm_to_rad_s(114.0), 7.4),
    )
})
"""Servo models known without a ``[servo_models]`` table in the config."""
