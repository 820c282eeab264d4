"""Dynamixel Protocol 2.0 codec: packets, CRC-16, byte stuffing, parameter forms.

Source: ROBOTIS e-manual, ``docs/en/dxl/protocol2.md`` (summarised in
``../shared/design/facts.md``).

Wire format::

    instruction  FF FF FD 00 | ID | LEN_L LEN_H | INST | params...      | CRC_L CRC_H
    status       FF FF FD 00 | ID | LEN_L LEN_H | 55   | ERR | params.. | CRC_L CRC_H

``LEN`` counts INST, (ERR), the stuffed parameters and the CRC. The CRC-16 (polynomial
0x8005, initial value 0, not reflected, no final XOR) covers every byte from the header to the
last (stuffed) parameter. Stuffing inserts an extra ``FD`` after every ``FF FF FD`` between INST
and the CRC. Fast Sync Read and Fast Bulk Read replies are one status packet from the
broadcast ID, made of ``ERR ID data CRC`` blocks, and are never stuffed; the CRC of each
block is the running CRC of the packet up to that block, so the last block's CRC is the
packet CRC.

Main entry points: :func:`crc16`, :func:`stuff` / :func:`unstuff`,
:func:`encode_instruction`, :func:`encode_status`, :func:`decode_packet`, and
:class:`PacketParser` (a streaming parser). The parameter forms of Read, Write, Sync, Bulk
and the Fast Read replies are in :mod:`hw.protocol_forms`, which builds on this module (this
module imports nothing from it).
"""

from __future__ import annotations

import enum
import struct
from collections.abc import Callable
from typing import NamedTuple

from hw.errors import PacketError

__all__ = [
    "BROADCAST_ID",
    "HEADER",
    "MAX_ID",
    "STATUS",
    "ErrorCode",
    "Instruction",
    "Packet",
    "PacketCrcError",
    "PacketParser",
    "crc16",
    "decode_packet",
    "encode_instruction",
    "encode_status",
    "stuff",
    "unstuff",
]

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
MAX_ID = 252
STATUS = 0x55
_PATTERN = b"\xff\xff\xfd"
_STUFFED = b"\xff\xff\xfd\xfd"


class Instruction(enum.IntEnum):
    """Protocol 2.0 instruction codes."""

    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    FACTORY_RESET = 0x06
    REBOOT = 0x08
    CLEAR = 0x10
    CONTROL_TABLE_BACKUP = 0x20
    STATUS = 0x55
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83
    FAST_SYNC_READ = 0x8A
    BULK_READ = 0x92
    BULK_WRITE = 0x93
    FAST_BULK_READ = 0x9A


class ErrorCode(enum.IntEnum):
    """Values of the status packet's ERR byte (low 7 bits) and the Alert bit (bit 7)."""

    NONE = 0
    RESULT_FAIL = 1
    INSTRUCTION = 2
    CRC = 3
    DATA_RANGE = 4
    DATA_LENGTH = 5
    DATA_LIMIT = 6
    ACCESS = 7
    ALERT = 0x80


def _make_table() -> tuple[int, ...]:
    table = []
    for i in range(256):
        c = i << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x8005) if c & 0x8000 else (c << 1)
        table.append(c & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _make_table()


def _make_word_table() -> list[int]:
    """The two-bytes-at-a-time table: ``new_crc = table[crc ^ (b0 << 8 | b1)]``."""
    table = _CRC_TABLE
    words: list[int] = []
    for a in range(256):
        hi, lo = (table[a] << 8) & 0xFFFF, table[a] >> 8
        words += [hi ^ table[lo ^ b] for b in range(256)]
    return words


_CRC_WORDS = _make_word_table()


def _word_crc_table() -> list[int]:
    """The two-bytes-at-a-time CRC table (65536 entries), for codecs that inline the CRC."""
    return _CRC_WORDS


def crc16(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """CRC-16 of Protocol 2.0 (poly 0x8005, MSB first, init 0, no final XOR).

    Two bytes per table lookup (a 65536-entry table), the byte pairs unpacked by
    :mod:`struct` in one call.

    Args:
        data: bytes to checksum.
        crc: running value to continue from (0 to start).

    Returns:
        The 16-bit CRC; on the wire it is sent low byte first.
    """
    n = len(data)
    if n < 8:
        table = _CRC_TABLE
        for b in data:
            crc = ((crc << 8) & 0xFFFF) ^ table[(crc >> 8) ^ b]
        return crc
    words = _CRC_WORDS
    if n & 1:
        crc = ((crc << 8) & 0xFFFF) ^ _CRC_TABLE[(crc >> 8) ^ data[0]]
        data = memoryview(data)[1:]
        n -= 1
    form = _WORD_FORMS.get(n)
    if form is None:
        form = struct.Struct(f">{n >> 1}H")
        if len(_WORD_FORMS) < 1024:
            _WORD_FORMS[n] = form
    for w in form.unpack(data):
        crc = words[crc ^ w]
    return crc


_WORD_FORMS: dict[int, struct.Struct] = {}  # big-endian 16-bit words, by byte count


def stuff(payload: bytes) -> bytes:
    """Insert ``FD`` after every ``FF FF FD`` (payload = INST through the last parameter)."""
    return payload.replace(_PATTERN, _STUFFED) if _PATTERN in payload else payload


def unstuff(payload: bytes) -> bytes:
    """Drop the ``FD`` that stuffing added after every ``FF FF FD``.

    Raises:
        PacketError: the payload holds an ``FF FF FD`` that is not followed by ``FD``.
    """
    if _PATTERN not in payload:
        return payload
    if payload.count(_PATTERN) != payload.count(_STUFFED):
        raise PacketError(f"unstuffed FF FF FD inside packet payload {payload.hex(' ')}")
    return payload.replace(_STUFFED, _PATTERN)


class Packet(NamedTuple):
    """One decoded packet.

    Attributes:
        id: Dynamixel ID (0-252, or 254 broadcast).
        instruction: instruction code (0x55 for a status packet).
        params: parameters after unstuffing (without the ERR byte of a status packet).
        error: the ERR byte of a status packet, ``None`` for an instruction packet.
    """

    id: int
    instruction: int
    params: bytes
    error: int | None = None

    @property
    def is_status(self) -> bool:
        """Whether this is a status (reply) packet."""
        return self.instruction == STATUS


class PacketCrcError(PacketError):
    """A whole packet arrived whose CRC does not match.

    Attributes:
        packet_id: the ID byte of the damaged packet.
        instruction: its instruction byte.
    """

    def __init__(self, message: str, packet_id: int, instruction: int):
        super().__init__(message)
        self.packet_id = packet_id
        self.instruction = instruction


def _check_id(packet_id: int) -> None:
    if not (0 <= packet_id <= MAX_ID or packet_id == BROADCAST_ID):
        raise PacketError(f"packet ID {packet_id} is outside 0-{MAX_ID} and not broadcast 254")


def _frame(packet_id: int, body: bytes) -> bytes:
    length = len(body) + 2
    if length > 0xFFFF:
        raise PacketError(f"packet length {length} exceeds 65535 bytes")
    head = HEADER + bytes((packet_id, length & 0xFF, length >> 8))
    crc = crc16(body, crc16(head))
    return head + body + bytes((crc & 0xFF, crc >> 8))


def encode_instruction(packet_id: int, instruction: int, params: bytes = b"") -> bytes:
    """An instruction packet, stuffed and with its CRC.

    Args:
        packet_id: target ID, 0-252 or 254 (broadcast).
        instruction: instruction code (see :class:`Instruction`).
        params: parameters, unstuffed.

    Raises:
        PacketError: bad ID, instruction code or length.
    """
    _check_id(packet_id)
    if not 0 <= instruction <= 0xFF or instruction == STATUS:
        raise PacketError(f"instruction code {instruction} is not a byte or is 0x55 (status)")
    return _frame(packet_id, stuff(bytes((instruction,)) + bytes(params)))


def encode_status(packet_id: int, error: int, params: bytes = b"") -> bytes:
    """A status packet (INST 0x55, then ERR, then the parameters), stuffed, with its CRC.

    Raises:
        PacketError: bad ID or error byte.
    """
    _check_id(packet_id)
    if not 0 <= error <= 0xFF:
        raise PacketError(f"error byte {error} is not in 0-255")
    return _frame(packet_id, stuff(bytes((STATUS, error)) + bytes(params)))


def _body_to_packet(packet_id: int, body: bytes) -> Packet:
    instruction = body[0]
    if instruction == STATUS:
        if len(body) < 2:
            raise PacketError(f"status packet from ID {packet_id} has no ERR byte")
        if packet_id == BROADCAST_ID:  # Fast Sync/Bulk Read replies are not stuffed
            return Packet(packet_id, instruction, bytes(body[2:]), body[1])
        raw = unstuff(bytes(body))
        return Packet(packet_id, instruction, raw[2:], raw[1])
    return Packet(packet_id, instruction, unstuff(bytes(body))[1:], None)


def decode_packet(data: bytes) -> Packet:
    """Decode exactly one whole packet.

    Raises:
        PacketError: bad header, length, CRC (:class:`PacketCrcError`) or stuffing, or
            trailing bytes.
    """
    data = bytes(data)
    if len(data) < 10:
        raise PacketError(f"packet of {len(data)} bytes is shorter than the 10-byte minimum")
    if data[:4] != HEADER:
        raise PacketError(f"bad header {data[:4].hex(' ')}, expected ff ff fd 00")
    length = data[5] | (data[6] << 8)
    if length < 3:
        raise PacketError(f"LEN field {length} is below the minimum 3")
    if len(data) != 7 + length:
        raise PacketError(f"LEN field says {7 + length} bytes but the packet has {len(data)}")
    crc = data[-2] | (data[-1] << 8)
    if crc16(data[:-2]) != crc:
        raise PacketCrcError(
            f"CRC mismatch in packet {data.hex(' ')}: computed {crc16(data[:-2]):#06x}, "
            f"received {crc:#06x}", data[4], data[7])
    return _body_to_packet(data[4], data[7:-2])


class PacketParser:
    """Streaming parser: feed bytes as they arrive, get whole packets back.

    Garbage before a header is skipped; a packet whose CRC fails is dropped and reported
    through ``on_error`` (and counted in ``crc_errors``); a partial packet older than
    ``gap_timeout`` seconds when more bytes arrive is dropped, as a servo drops a packet
    with a gap of more than 1.5 ms inside it.

    Args:
        on_error: called with a :class:`PacketError` for every dropped packet.
        gap_timeout: inter-byte gap [s] after which a partial packet is dropped; ``None``
            keeps partial packets forever.
    """

    def __init__(self, on_error: Callable[[PacketError], None] | None = None,
                 gap_timeout: float | None = 1.5e-3):
        self._buf = bytearray()
        self._on_error = on_error
        self._gap = gap_timeout
        self._last: float | None = None
        self.crc_errors = 0
        self.dropped_bytes = 0

    def reset(self) -> None:
        """Forget any partial packet."""
        self.dropped_bytes += len(self._buf)
        self._buf.clear()

    def _report(self, exc: PacketError) -> None:
        if self._on_error is not None:
            self._on_error(exc)

    def feed(self, data: bytes, now: float | None = None) -> list[Packet]:
        """Add bytes received at time ``now`` [s]; return the packets completed by them."""
        if now is not None and self._gap is not None and self._buf and self._last is not None \
                and now - self._last > self._gap:
            self.reset()
        if now is not None:
            self._last = now
        self._buf += data
        out: list[Packet] = []
        buf = self._buf
        while True:
            start = buf.find(HEADER)
            if start < 0:
                keep = 3 if len(buf) >= 3 else len(buf)
                self.dropped_bytes += len(buf) - keep
                del buf[:len(buf) - keep]
                return out
            if start:
                self.dropped_bytes += start
                del buf[:start]
            if len(buf) < 7:
                return out
            length = buf[5] | (buf[6] << 8)
            if length < 3:
                self._report(PacketError(f"LEN field {length} is below the minimum 3"))
                self.dropped_bytes += 4
                del buf[:4]
                continue
            total = 7 + length
            bad_id = buf[4] > MAX_ID and buf[4] != BROADCAST_ID
            fast = buf[4] == BROADCAST_ID and len(buf) > 7 and buf[7] == STATUS
            if bad_id or (not fast and buf.find(HEADER, 4, min(len(buf), total - 2)) >= 0):
                # A stuffed packet never holds a header: this one is garbage.
                self._report(PacketError(f"bad packet start {bytes(buf[:7]).hex(' ')} "
                                         "(invalid ID or a header inside it)"))
                self.dropped_bytes += 4
                del buf[:4]
                continue
            if len(buf) < total:
                return out
            frame = bytes(buf[:total])
            crc = frame[-2] | (frame[-1] << 8)
            if crc16(memoryview(frame)[:-2]) != crc:
                self.crc_errors += 1
                self._report(PacketCrcError(
                    f"CRC mismatch in packet from/to ID {frame[4]} (instruction "
                    f"{frame[7]:#04x}), received {crc:#06x}", frame[4], frame[7]))
                self.dropped_bytes += 4
                del buf[:4]
                continue
            del buf[:total]
            try:
                out.append(_body_to_packet(frame[4], frame[7:-2]))
            except PacketError as exc:
                self.dropped_bytes += total
                self._report(PacketError(
                    f"packet for ID {frame[4]} (instruction {frame[7]:#04x}) dropped: {exc}"
                    " (a sender must stuff it as FF FF FD FD)" if "unstuffed" in str(exc)
                    else f"packet for ID {frame[4]} dropped: {exc}"))

