"""Exception types of the Dynamixel side.

:class:`BusError` is the root; subclasses also inherit the matching built-in exception so
that callers can catch either (``except TimeoutError`` catches :class:`BusTimeoutError`).
"""

from __future__ import annotations

__all__ = [
    "BusError",
    "BusTimeoutError",
    "PacketError",
    "PortError",
    "SafetyError",
    "ServoError",
    "ServoHardwareError",
]


class BusError(Exception):
    """Root of every error raised by :mod:`hw`."""


class PacketError(BusError, ValueError):
    """A Protocol 2.0 packet is malformed (bad header, length, CRC or stuffing)."""


class PortError(BusError, OSError):
    """A serial port cannot be opened, is busy, or vanished."""


class BusTimeoutError(BusError, TimeoutError):
    """A servo did not answer in time."""


class ServoError(BusError):
    """A servo answered with an error, or its answer cannot be used.

    Attributes:
        servo_id: the Dynamixel ID concerned, if known.
    """

    def __init__(self, message: str, servo_id: int | None = None):
        super().__init__(message)
        self.servo_id = servo_id


class ServoHardwareError(ServoError):
    """A servo reports a hardware error (Alert bit; Hardware Error Status, address 70).

    Attributes:
        servo_id: the Dynamixel ID concerned, if known.
        status: its Hardware Error Status (the e-manual's bits), ``None`` if unreadable.
        joint: the joint the servo drives, if known.
    """

    def __init__(self, message: str, servo_id: int | None = None, status: int | None = None,
                 joint: str | None = None):
        super().__init__(message, servo_id)
        self.status = status
        self.joint = joint


class SafetyError(BusError, ValueError):
    """A command would violate a joint's limits or speed limit and was refused."""
