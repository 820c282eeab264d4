"""How an X-series servo's registers see its shaft: Homing Offset, reverse mode, one turn.

The emulator's shaft model works in register ticks (what Present Position reads). The
physical shaft, the *actual position* ``a`` [ticks, CCW positive, multi-turn], relates to it
as the e-manual states (X series, Homing Offset(20), Drive Mode(10)):

- "Present Position(132) = Actual Position + Homing Offset(20)";
- Drive Mode bit 0 (reverse): "rotational direction is inverted", so Goal / Present
  Position, velocity and current change sign; "the sign of Homing Offset value will not be
  reversed". Hence ``present = direction * a + offset`` with ``direction = -1`` in reverse
  mode;
- "In case of the Position Control Mode (Joint Mode) that rotates less than 360 degrees,
  any invalid Homing Offset values will be ignored (valid range: -1,024 ~ 1,024)": there the
  effective offset is 0.

Present Position is multi-turn while torque is off, but "is reset with the value within 1
rev (0 ~ 4,095) when Operating Mode(11) is changed to Position Control Mode", "when Torque
is turned on in Position Control Mode" and when the servo boots or reboots, and the reset
value "can be affected by Homing Offset(20)": :func:`fold` gives
``((present - offset) mod 4096) + offset``.
"""

from __future__ import annotations

import struct

from hw.control_table import X_ADDRESS

__all__ = ["Frame", "fold", "frame_of", "remap"]

_DRIVE = X_ADDRESS["drive_mode"]
_MODE = X_ADDRESS["operating_mode"]
_OFFSET = X_ADDRESS["homing_offset"]
_I32 = struct.Struct("<i")
_POSITION_MODE = 3
_JOINT_OFFSET_LIMIT = 1024

Frame = tuple[int, int]
"""``(direction, effective offset [ticks])`` of a servo's register frame."""


def frame_of(mem: bytearray) -> Frame:
    """The register frame the servo's memory sets now."""
    direction = -1 if mem[_DRIVE] & 0x01 else 1
    offset = int(_I32.unpack_from(mem, _OFFSET)[0])
    if mem[_MODE] == _POSITION_MODE and not -_JOINT_OFFSET_LIMIT <= offset <= \
            _JOINT_OFFSET_LIMIT:
        offset = 0
    return direction, offset


def remap(position: float, old: Frame, new: Frame) -> float:
    """A register position in frame ``old`` seen in frame ``new`` (the shaft stays put)."""
    if old == new:
        return position
    actual = old[0] * (position - old[1])
    return new[0] * actual + new[1]


def fold(position: float, frame: Frame, ticks_per_rev: int = 4096) -> float:
    """Present Position reset to one turn: ``((position - offset) mod rev) + offset``."""
    offset = frame[1]
    return (position - offset) % ticks_per_rev + offset
