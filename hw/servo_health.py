"""What can go wrong inside an emulated X-series servo: heat, supply voltage, error bits.

:class:`ThermalModel` is a first-order model of the winding temperature: the copper loss
``I^2 R`` (``R`` = supply voltage over stall current) heats it toward
``idle + thermal_resistance * I^2 R`` with the model's time constant, solved in closed form
for a step of any length at a constant current, so a stall of minutes costs one call.
:meth:`ThermalModel.time_to_reach` gives the instant a limit is crossed, so a shutdown happens
when it would on the servo, not at the next packet. The figures are per model
(:class:`~hw.control_table.ModelSpec`; defined there, not from the manual).

:func:`limit_errors` is the firmware's check of Hardware Error Status bits that a register
value can cause (e-manual, X series, Shutdown(63) and Temperature / Voltage Limit(31-34)):

- Overheating (bit 2): Present Temperature(146) above Temperature Limit(31);
- Input Voltage (bit 0): Present Input Voltage(144) above Max Voltage Limit(32) or below
  Min Voltage Limit(34).

:func:`describe_error_bits` words them (``"overheating"``, ``"input voltage"``...).
"""

from __future__ import annotations

import math

from hw.control_table import ERROR_BITS, X_ADDRESS, ModelSpec

__all__ = [
    "ELECTRICAL_SHOCK",
    "ENCODER_ERROR",
    "ERROR_BITS",
    "OVERHEATING",
    "OVERLOAD",
    "VOLTAGE_ERROR",
    "ThermalModel",
    "describe_error_bits",
    "limit_errors",
]

VOLTAGE_ERROR = 0x01
OVERHEATING = 0x04
ENCODER_ERROR = 0x08
ELECTRICAL_SHOCK = 0x10
OVERLOAD = 0x20

_TEMP_LIMIT = X_ADDRESS["temperature_limit"]
_MAX_V = X_ADDRESS["max_voltage_limit"]
_MIN_V = X_ADDRESS["min_voltage_limit"]
_VOLTAGE = X_ADDRESS["present_input_voltage"]
_TEMPERATURE = X_ADDRESS["present_temperature"]


def describe_error_bits(bits: int) -> str:
    """Hardware error bits as words, e.g. ``"overheating, overload"`` (``"none"`` for 0)."""
    names = [name for bit, name in ERROR_BITS.items() if bits & bit]
    return ", ".join(names) or "none"


def limit_errors(mem: bytearray) -> int:
    """Hardware Error Status bits that the present temperature and voltage cause now.

    Args:
        mem: the servo's control-table memory (X-series layout).
    """
    bits = 0
    if mem[_TEMPERATURE] > mem[_TEMP_LIMIT]:
        bits |= OVERHEATING
    volts = mem[_VOLTAGE] | mem[_VOLTAGE + 1] << 8
    if volts > (mem[_MAX_V] | mem[_MAX_V + 1] << 8) or \
            volts < (mem[_MIN_V] | mem[_MIN_V + 1] << 8):
        bits |= VOLTAGE_ERROR
    return bits


class ThermalModel:
    """Winding temperature of one servo.

    Args:
        spec: the servo model (resistance, thermal resistance and time constant, idle
            temperature).

    Attributes:
        temperature_c: the present temperature [C].
        time_constant_s: the time constant of the rise [s] (the model's; a test may
            shorten it to see a stall overheat in seconds).
    """

    def __init__(self, spec: ModelSpec):
        self.idle_c = spec.idle_temperature_c
        self.temperature_c = self.idle_c
        self._rise_per_a2 = spec.thermal_resistance_c_w * spec.winding_resistance_ohm
        self.time_constant_s = spec.thermal_time_constant_s

    def steady_c(self, current_a: float) -> float:
        """Temperature [C] a constant current [A] would settle at."""
        return self.idle_c + self._rise_per_a2 * current_a * current_a

    def heat(self, dt: float, current_a: float) -> None:
        """Run ``dt`` seconds at ``current_a`` amperes (exact for a constant current)."""
        if dt <= 0.0:
            return
        target = self.steady_c(current_a)
        if self.temperature_c != target:
            self.temperature_c = target + (self.temperature_c - target) * math.exp(
                -dt / self.time_constant_s)

    def time_to_reach(self, limit_c: float, current_a: float) -> float:
        """Seconds at ``current_a`` until the temperature exceeds ``limit_c`` (inf: never)."""
        temp = self.temperature_c
        if temp > limit_c:
            return 0.0
        target = self.steady_c(current_a)
        if target <= limit_c:
            return math.inf
        # T(t) = target + (T0 - target) exp(-t/tau) crosses limit_c (just above it).
        return self.time_constant_s * math.log((target - temp) / (target - limit_c)) + 1e-9
