"""What the Dynamixel bus reports, and the control-table addresses it uses.

Addresses come from the X-series control table (:mod:`hw.control_table`; identical across
the X models). :class:`ServoInfo` is a Ping answer, :class:`PositionRead` one read of the
present positions, :func:`describe_hardware_error` words for Hardware Error Status, and
:func:`usb_latency_timer_ms` the latency timer of a USB serial adapter (Linux).
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from dynamixel_sdk import PortHandler
from numpy.typing import NDArray

from hw.control_table import BAUD_RATES, ERROR_BITS, MODELS

__all__ = [
    "ADDR",
    "ALERT",
    "MODEL_NUMBERS",
    "SUPPORTED_BAUDS",
    "LatencyTimerWarning",
    "PositionRead",
    "ServoInfo",
    "describe_fault",
    "describe_hardware_error",
    "usb_latency_timer_ms",
]

# Addresses used here, from the X-series control table (identical across the X models).
_TABLE = MODELS["XM430-W350"].table
ADDR = {key: _TABLE[name].address for key, name in (
    ("model_number", "model_number"), ("firmware", "firmware_version"),
    ("return_delay", "return_delay_time"), ("operating_mode", "operating_mode"),
    ("max_position", "max_position_limit"), ("min_position", "min_position_limit"),
    ("torque_enable", "torque_enable"), ("hardware_error", "hardware_error_status"),
    ("shutdown", "shutdown"), ("temperature_limit", "temperature_limit"),
    ("present_temperature", "present_temperature"), ("max_voltage", "max_voltage_limit"),
    ("min_voltage", "min_voltage_limit"), ("input_voltage", "present_input_voltage"),
    ("bus_watchdog", "bus_watchdog"), ("goal_position", "goal_position"),
    ("present_position", "present_position"))}
MODEL_NUMBERS = {name: spec.model_number for name, spec in MODELS.items()}
_MODEL_NAMES = {v: k for k, v in MODEL_NUMBERS.items()}
# Baud rates of the X series (register 8) that the SDK's port can also set.
SUPPORTED_BAUDS = tuple(sorted(b for b in BAUD_RATES.values()
                               if PortHandler.getCFlagBaud(None, b) > 0))
ALERT = 0x80


class LatencyTimerWarning(UserWarning):
    """The USB serial adapter's latency timer is above 1 ms (it throttles the loop)."""


@dataclass(frozen=True)
class ServoInfo:
    """What a servo answers to Ping.

    Attributes:
        servo_id: Dynamixel ID.
        model_number: model number (1020 for XM430-W350).
        firmware: firmware version.
    """

    servo_id: int
    model_number: int
    firmware: int

    @property
    def model(self) -> str:
        """Model name, or ``"unknown (N)"``."""
        return _MODEL_NAMES.get(self.model_number, f"unknown ({self.model_number})")


@dataclass(frozen=True)
class PositionRead:
    """One read of the present positions of a group.

    Attributes:
        ticks: present positions, shape (J,) [ticks] (signed).
        error: status ERR byte of each servo, shape (J,); bit 7 is the Alert bit.
        fast: whether Fast Sync Read was used.
    """

    ticks: NDArray[np.int64]
    error: NDArray[np.uint8]
    fast: bool

    @property
    def alert(self) -> NDArray[np.bool_]:
        """Servos reporting a hardware error (Alert bit), shape (J,)."""
        return (self.error & ALERT) != 0


def describe_hardware_error(status: int) -> str:
    """Hardware Error Status (address 70) as words, e.g. ``"0x20 (overload)"``."""
    names = [name for bit, name in ERROR_BITS.items() if status & bit]
    return f"0x{status:02x} ({', '.join(names) or 'no bit set'})"


def describe_fault(status: int, readings: dict[str, int | None]) -> str:
    """A servo's hardware error in words, with the readings that explain it.

    Args:
        status: Hardware Error Status (address 70).
        readings: registers read from the servo (keys of :data:`ADDR`; ``None`` where a
            read failed): ``present_temperature`` and ``temperature_limit`` [C] for
            overheating, ``input_voltage``, ``min_voltage`` and ``max_voltage`` [0.1 V] for
            an input voltage error.

    Returns:
        E.g. ``"overheating, 81 C > limit 80 C"`` (``"limit 80 C reached (now 79 C)"``
        when it has cooled since) or ``"input voltage 16.5 V outside
        9.5-16.0 V, overload"``.
    """
    parts = []
    for bit, name in ERROR_BITS.items():
        if not status & bit:
            continue
        temp, limit = readings.get("present_temperature"), readings.get("temperature_limit")
        volt = readings.get("input_voltage")
        low, high = readings.get("min_voltage"), readings.get("max_voltage")
        if bit == 0x04 and temp is not None and limit is not None:
            name += (f", {temp} C > limit {limit} C" if temp > limit else
                     f", {temp} C at limit {limit} C" if temp == limit else
                     f", limit {limit} C reached (now {temp} C)")  # cooling since
        elif bit == 0x01 and volt is not None and low is not None and high is not None:
            name += f" {volt / 10:.1f} V outside {low / 10:.1f}-{high / 10:.1f} V"
        parts.append(name)
    return ", ".join(parts) or f"hardware error 0x{status:02x}"


def usb_latency_timer_ms(port_name: str, sysfs: str | os.PathLike[str] = "/sys") -> int | None:
    """The latency timer [ms] of the USB serial adapter behind ``port_name``, if any.

    Reads ``/sys/bus/usb-serial/devices/<tty>/latency_timer`` (FTDI adapters, Linux);
    returns ``None`` elsewhere (pseudo-terminals, other systems, no such file).
    """
    if not sys.platform.startswith("linux"):
        return None
    try:
        tty = Path(os.path.realpath(port_name)).name
        text = (Path(sysfs) / "bus/usb-serial/devices" / tty / "latency_timer").read_text()
        return int(text.strip())
    except (OSError, ValueError):
        return None
