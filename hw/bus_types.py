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
    ("shutdown", "shutdown"),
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
