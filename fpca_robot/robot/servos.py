"""Figures of the Dynamixel servo models a robot description may name.

The figures come from :mod:`hw.control_table` (ROBOTIS e-manual: stall torque and no-load
speed at 12 V), the one source of servo facts. A config can add models of its own in a
``[servo_models.NAME]`` table (the same servo at another supply voltage, say), but only
with a model number whose control table :mod:`hw` knows, so the bus and the emulator can
drive it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

from fpca_robot.errors import ConfigError
from hw.control_table import MODELS

__all__ = ["SERVO_MODELS", "TABLE_VOLTAGE_V", "ServoModel", "check_control_table",
           "rpm_to_rad_s"]

TABLE_VOLTAGE_V = 12.0
"""Supply voltage the figures of :mod:`hw.control_table` are quoted at [V]."""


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


SERVO_MODELS: Mapping[str, ServoModel] = MappingProxyType({
    name: ServoModel(name, spec.model_number, spec.stall_torque_nm, spec.no_load_speed_rad_s,
                     TABLE_VOLTAGE_V)
    for name, spec in MODELS.items()
})
"""Servo models known without a ``[servo_models]`` table in the config: every model
:mod:`hw.control_table` has a control table for, with its figures (the one source)."""


def check_control_table(name: str, model_number: int, where: str) -> None:
    """Raise :class:`ConfigError` unless :mod:`hw` knows the model number's control table.

    A servo the bus cannot address (and the emulator cannot emulate) is refused when the
    config is read, not when streaming starts.

    Args:
        name: the servo model's name in the config.
        model_number: its Model Number register value.
        where: file and table, for the message.
    """
    known = {spec.model_number: spec.name for spec in MODELS.values()}
    if model_number not in known:
        listed = ", ".join(f"{n} ({v})" for n, v in sorted(known.items()))
        raise ConfigError(f"{where}: servo model {name} has model number {model_number}, "
                          f"which has no control table here; expected one of {listed}")
