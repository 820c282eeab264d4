"""How packets reach the devices of a virtual bus beyond one-ID-one-servo.

- :class:`Device`: what a :class:`~hw.emulator.VirtualBus` needs of a device
  (:class:`~hw.servo_emulator.ServoEmulator`, :class:`~hw.opencr.OpenCrEmulator`).
- :func:`collide`: replies that two devices on one ID send at once. On a shared
  half-duplex TTL line a driven 0 wins over an idle 1, so the line carries the AND of the
  bit streams (offset by the devices' Return Delay Time difference when the wire model is
  on, and never aligned to the bit): a garbled packet, usually a CRC error.
- :func:`secondary_execute`: a packet to a device's Secondary ID(12). The e-manual (X
  series, Secondary ID(12)): "The EEPROM area of the Control Table cannot be modified with
  Secondary ID(12). Only the RAM area can be modified", "If Instruction Packet ID is the same
  as Secondary ID(12), the Status Packet will not be returned".
- :func:`dispatch_protocol1`: a Protocol 1.0 packet (:mod:`hw.protocol1`) to the devices
  whose Protocol Type(13) is 1.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager
from typing import Protocol

from hw.control_table import X_ADDRESS
from hw.protocol import ErrorCode, Instruction
from hw.protocol1 import BROADCAST_ID1, CHECKSUM_ERROR, Packet1, encode1, error1

__all__ = ["Device", "collide", "dispatch_protocol1", "secondary_execute"]

_EEPROM_END = X_ADDRESS["torque_enable"]  # the first RAM address
_HW_ERROR = X_ADDRESS["hardware_error_status"]
_SECONDARY_INSTRUCTIONS = (Instruction.WRITE, Instruction.REG_WRITE, Instruction.ACTION)


class Device(Protocol):
    """A device on a virtual bus (the servo emulator's interface)."""

    clock: Callable[[], float] | None
    lock: AbstractContextManager[object]
    layout_changed: Callable[[], None] | None
    mem: bytearray
    fast_read: bool

    @property
    def id(self) -> int:
        """Current ID."""

    @property
    def baud_code(self) -> int:
        """Current Baud Rate register value."""

    @property
    def secondary_id(self) -> int:
        """Secondary ID (255: none)."""

    @property
    def protocol(self) -> int:
        """Protocol Type: 1 or 2."""

    @property
    def firmware(self) -> int:
        """Firmware Version."""

    @property
    def return_delay_s(self) -> float:
        """Return Delay Time [s]."""

    def set(self, name: str, value: int) -> None:
        """Store a register by name."""

    def advance(self, now: float) -> None:
        """Catch up with time ``now`` [s]."""

    def touch(self, now: float) -> None:
        """A packet arrived at ``now``."""

    def execute(self, instruction: int, params: bytes, now: float) -> tuple[int, bytes]:
        """Execute an instruction: ``(error, reply params)``."""

    def after_reply(self, instruction: int, params: bytes, now: float) -> None:
        """Effects after the reply (Reboot, Factory Reset)."""

    def replies_to(self, instruction: int) -> bool:
        """Whether Status Return Level lets it answer ``instruction``."""

    def error_byte(self, error: int) -> int:
        """``error`` with the Alert bit when a hardware error is present."""

    def write(self, address: int, data: bytes, now: float) -> int:
        """A checked write; the error code."""

    def read(self, address: int, length: int) -> tuple[int, bytes]:
        """A read: ``(error, data)``."""

    def receive_write(self, address: int, data: bytes, now: float) -> int:
        """Its part of a Sync / Bulk Write."""

    def receive_read(self, address: int, length: int, now: float,
                     fast: bool = False) -> tuple[int, bytes] | None:
        """Its part of a Sync / Bulk Read, or ``None`` when it does not answer."""


def collide(replies: list[tuple[float, bytes]], byte_time: float) -> tuple[float, bytes]:
    """The bytes the host receives when ``[(delay_s, reply)]`` start at once.

    Each reply is a UART bit stream (start bit 0, 8 data bits LSB first, stop bit 1); the
    line carries the AND of the streams, each offset by its delay, and by one more bit per
    extra device (two servos' clocks never line up to the bit); the host frames the result
    on the first reply's byte boundaries.

    Args:
        replies: each device's Return Delay Time [s] and reply bytes.
        byte_time: wire time of a byte [s] (0 without the wire model: delays count 0).

    Returns:
        ``(delay of the first reply [s], the bytes the host frames)``.
    """
    start = min(d for d, _ in replies)
    bit_time = byte_time / 10.0
    streams = []
    for k, (delay, reply) in enumerate(replies):
        shift = (round((delay - start) / bit_time) if bit_time > 0 else 0) + k
        bits = [1] * shift
        for byte in reply:
            bits += [0] + [(byte >> i) & 1 for i in range(8)] + [1]
        streams.append(bits)
    size = max(len(b) for b in streams)
    line = [1] * size
    for bits in streams:
        for i, bit in enumerate(bits):
            line[i] &= bit
    out = bytearray()
    for f in range(0, size - 9, 10):
        out.append(sum(line[f + 1 + i] << i for i in range(8)))
    return start, bytes(out)


def secondary_execute(device: Device, instruction: int, params: bytes, now: float) -> None:
    """Carry out a packet sent to ``device``'s Secondary ID: RAM writes only, no reply."""
    if instruction not in _SECONDARY_INSTRUCTIONS:
        return
    if instruction != Instruction.ACTION:
        if len(params) < 3 or (params[0] | params[1] << 8) < _EEPROM_END:
            return
    device.touch(now)
    device.execute(instruction, params, now)


def _as_protocol2(instruction: int, params: bytes) -> tuple[int, bytes] | None:
    """A Protocol 1.0 instruction in the Protocol 2.0 form the servo executes."""
    if instruction == Instruction.PING:
        return instruction, b""
    if instruction == Instruction.READ:
        if len(params) != 2:
            return instruction, b""  # a Data Length error
        return instruction, bytes((params[0], 0, params[1], 0))
    if instruction in (Instruction.WRITE, Instruction.REG_WRITE):
        if not params:
            return instruction, b""
        return instruction, bytes((params[0], 0)) + params[1:]
    if instruction == Instruction.ACTION:
        return instruction, b""
    if instruction == Instruction.FACTORY_RESET:  # 1.0 Reset: everything
        return instruction, b"\xff"
    if instruction == Instruction.REBOOT:
        return instruction, b""
    return None


def dispatch_protocol1(targets: list[Device], packet: Packet1, now: float,
                       queue: Callable[[list[tuple[Device, bytes]]], None]) -> None:
    """Carry out a Protocol 1.0 packet on ``targets`` and queue the replies.

    ``targets`` are the Protocol 1.0 devices that hear it; ``queue`` takes the replies sent
    at once (several collide).
    """
    if not targets:
        return
    broadcast = packet.id == BROADCAST_ID1
    if packet.instruction == Instruction.SYNC_WRITE and broadcast and packet.checksum_ok:
        _sync_write1(targets, packet.params, now)
        return
    replies: list[tuple[Device, bytes]] = []
    form = _as_protocol2(packet.instruction, packet.params) if packet.checksum_ok else None
    for device in targets:
        device.touch(now)
        if not packet.checksum_ok:
            if not broadcast:
                replies.append((device, encode1(device.id, CHECKSUM_ERROR | error1(
                    0, _hardware(device)))))
            continue
        if form is None:
            error, data, inst = int(ErrorCode.INSTRUCTION), b"", packet.instruction
        else:
            inst = form[0]
            error, data = device.execute(inst, form[1], now)
            if inst == Instruction.PING:
                data = b""
        if not broadcast and device.replies_to(inst):
            replies.append((device, encode1(device.id, error1(error, _hardware(device)), data)))
    queue(replies)
    if form is not None:
        for device in targets:
            device.after_reply(form[0], form[1], now)


def _hardware(device: Device) -> int:
    return device.mem[_HW_ERROR] if len(device.mem) > _HW_ERROR else 0


def _sync_write1(targets: list[Device], params: bytes, now: float) -> None:
    if len(params) < 3:
        return
    address, length = params[0], params[1]
    step = length + 1
    by_id = {d.id: d for d in targets}
    for i in range(2, len(params) - length, step):
        device = by_id.get(params[i])
        if device is not None:
            device.receive_write(address, params[i + 1:i + step], now)
