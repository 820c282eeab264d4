"""Dynamixel Protocol 1.0, as an X-series servo speaks it after Protocol Type(13) = 1.

Source: ROBOTIS e-manual, ``docs/en/dxl/protocol1.md``; X series, Protocol Type(13):
"1: Protocol 1.0 ... 2: Protocol 2.0 (default)". Wire format::

    instruction  FF FF | ID | LEN | INST | params... | CHKSUM
    status       FF FF | ID | LEN | ERR  | params... | CHKSUM

``LEN`` = parameters + 2; ``CHKSUM = ~(ID + LEN + INST/ERR + params) & 0xFF``; no byte
stuffing; IDs 0-253, 254 broadcast. Instructions: Ping 0x01, Read 0x02 (address 1 B,
length 1 B), Write 0x03 (address 1 B, data), Reg Write 0x04, Action 0x05, Reset 0x06,
Reboot 0x08, Sync Write 0x83 (address, length, then ``ID data`` per servo). The status ERR
byte is a bit field: 0 input voltage, 1 angle limit, 2 overheating, 3 range, 4 checksum,
5 overload, 6 instruction (the hardware bits sit where Shutdown(63) has them).

:class:`Protocol1Parser` splits a byte stream into :class:`Packet1` values;
:func:`encode1` builds a packet; :func:`error1` maps a Protocol 2.0 error code and the
Hardware Error Status onto the 1.0 ERR byte. Bulk Read (0x92) is not modelled: a servo
answers it with an Instruction error.
"""

from __future__ import annotations

from typing import NamedTuple

from hw.protocol import ErrorCode

__all__ = ["BROADCAST_ID1", "Packet1", "Protocol1Parser", "checksum1", "encode1", "error1"]

BROADCAST_ID1 = 0xFE
_HEADER = b"\xff\xff"
RANGE_ERROR, CHECKSUM_ERROR, INSTRUCTION_ERROR = 0x08, 0x10, 0x40
_HARDWARE_BITS = 0x25  # input voltage, overheating, overload


class Packet1(NamedTuple):
    """One Protocol 1.0 packet (``checksum_ok`` False: it was damaged)."""

    id: int
    instruction: int
    params: bytes
    checksum_ok: bool = True


def checksum1(body: bytes) -> int:
    """Checksum of ``ID LEN INST params``: the inverted low byte of their sum."""
    return ~sum(body) & 0xFF


def encode1(packet_id: int, instruction: int, params: bytes = b"") -> bytes:
    """A whole Protocol 1.0 packet (``instruction`` is the ERR byte of a status packet)."""
    body = bytes((packet_id, len(params) + 2, instruction)) + bytes(params)
    return _HEADER + body + bytes((checksum1(body),))


def error1(error: int, hardware: int) -> int:
    """The 1.0 ERR byte for a Protocol 2.0 error code and Hardware Error Status bits."""
    code = error & 0x7F
    bits = hardware & _HARDWARE_BITS
    if code == ErrorCode.INSTRUCTION:
        bits |= INSTRUCTION_ERROR
    elif code == ErrorCode.CRC:
        bits |= CHECKSUM_ERROR
    elif code:
        bits |= RANGE_ERROR
    return bits


class Protocol1Parser:
    """Streaming parser of Protocol 1.0 packets (garbage before a header is skipped)."""

    def __init__(self) -> None:
        self._buf = bytearray()

    def reset(self) -> None:
        """Forget any partial packet."""
        self._buf.clear()

    def feed(self, data: bytes) -> list[Packet1]:
        """Add bytes; return the packets they complete (damaged ones flagged)."""
        buf = self._buf
        buf += data
        out: list[Packet1] = []
        while True:
            start = buf.find(_HEADER)
            if start < 0:
                del buf[:max(0, len(buf) - 1)]
                return out
            del buf[:start]
            if len(buf) < 4:
                return out
            packet_id, length = buf[2], buf[3]
            if packet_id == 0xFF or length < 2:
                del buf[:1]  # not a start after all (e.g. FF FF FF, or a 2.0 header)
                continue
            total = 4 + length
            if len(buf) < total:
                return out
            body = bytes(buf[2:total - 1])
            ok = checksum1(body) == buf[total - 1]
            out.append(Packet1(packet_id, body[2], body[3:], ok))
            del buf[:total]
