"""A virtual Dynamixel bus: any number of emulated servos answering byte for byte.

``VirtualBus(servos=None, *, baud=2_000_000, wire_model=True, clock=None, seed=0)``:

- ``servos``: ``{id: ServoEmulator}``; each servo's ID and Baud Rate registers are set to
  match its key and the bus.
- ``baud``: the line rate [bit/s]; a servo whose Baud Rate register names another rate
  ignores the bus, as a real one would.
- ``wire_model``: when on (the default, as on a real bus), bytes take 10 bits each at
  ``baud`` on the wire, each reply starts after the replying servo's Return Delay Time
  (factory 250 = 500 us), and replies queue behind each other; when off (for speed, where
  timing does not matter), replies are there as soon as the request is written.
- ``clock``: a callable returning seconds (``time.monotonic`` for real time). ``None``
  uses the bus's own emulated clock, which moves only with :meth:`VirtualBus.advance`,
  with writes (by their wire time) and with ports waiting for bytes; tests are then
  deterministic. Servos run lazily: each catches up with the clock when a packet reaches
  it or a register is read (:meth:`~hw.servo_emulator.ServoEmulator.get`).
- ``seed``: seed of the fault-injection random generator.

``bus.lock`` (a re-entrant lock) serialises threads that share the bus, such as a
:class:`~hw.ports.PtyBridge` thread and a test reading registers; a servo's
:meth:`~hw.servo_emulator.ServoEmulator.get` takes it and catches up with the bus clock.

``VirtualBus.add_servo(id, model="XM430-W350", **initial_registers)`` adds a servo and
returns it (set its ``fast_read`` to ``False`` for firmware without Fast Sync / Fast Bulk
Read; registers by item name, e.g. ``return_delay_time=0``; note that ``torque_enable=1`` set
this way leaves Goal Position at 0, while a Torque Enable write sets it to the present
position). Host side: :meth:`VirtualBus.write`
(request bytes in), :meth:`VirtualBus.read` (reply bytes that have arrived by now),
:meth:`VirtualBus.transact` (write, then every reply byte, advancing the emulated clock).

Replies follow the servos: Ping (broadcast too: every servo, by ascending ID), Read,
Write, Reg Write / Action, Reboot, Factory Reset, Clear, Sync Read (one reply per listed
servo, in order), Fast Sync Read (one reply from 0xFE; it stops at the first listed servo
that does not answer, such as one whose firmware lacks it), Bulk Read / Fast Bulk Read,
Sync / Bulk Write (no reply), Status Return Level, CRC errors (the addressed servo answers
with the CRC error code). A broadcast Factory Reset with option 0xFF is ignored by servos
with firmware 42 or later ("In case of when Packet ID is a Broadcast ID 0xFE and Option is
Reset All 0xFF, Factory Reset Instruction(0x06) will NOT be activated", protocol2.md).

Addressing: a servo also executes Write, Reg Write and Action sent to its Secondary ID (12,
0-252), without a reply and without touching EEPROM ("The EEPROM area of the Control Table
cannot be modified with Secondary ID(12)", "the Status Packet will not be returned"); a
servo's own ID takes priority. Two servos on one ID both execute what is sent to it and
their replies collide: the bytes on the line are the wired AND of both, as on a shared
half-duplex line, so the host sees a garbled packet (:meth:`VirtualBus.collide`). A servo
whose Protocol Type (13) is 1 ignores Protocol 2.0 and speaks Protocol 1.0
(:mod:`hw.protocol1`).

Every request dropped because it is malformed (bad CRC, an unstuffed ``FF FF FD`` inside
it, a bad length) is logged on the ``hw.emulator`` logger, naming what and why.

Faults (:class:`BusFaults`, at ``bus.faults``): lost replies and corrupted replies (one bit
flipped) with given probabilities, servos that are missing, extra latency on every reply,
and a vanished port (every host access raises :class:`~hw.errors.PortError`, an
``OSError`` like pyserial's ``SerialException``).

:meth:`VirtualBus.goal_history` gives ``[(time_s, ticks)]`` of every Goal Position value a
packet carried to a servo.
"""

from __future__ import annotations

import logging
import random
from collections.abc import Callable, Mapping
from typing import Any

from hw.emulator_devices import BusDevices
from hw.emulator_routing import Device, collide, dispatch_protocol1, secondary_execute
from hw.errors import PortError
from hw.protocol import (
    BROADCAST_ID,
    ErrorCode,
    Instruction,
    Packet,
    PacketError,
    PacketParser,
    encode_status,
)
from hw.protocol1 import BROADCAST_ID1, Packet1, Protocol1Parser
from hw.protocol_forms import (
    encode_fast_reply,
    parse_bulk_read_params,
    parse_bulk_write_params,
    parse_sync_read_params,
    parse_sync_write_params,
)
from hw.servo_emulator import ServoEmulator
from hw.wire import BusFaults, ReplyQueue

__all__ = ["BusFaults", "ServoEmulator", "VirtualBus"]

_log = logging.getLogger("hw.emulator")
_FACTORY_RESET_GUARD_FIRMWARE = 42  # broadcast Reset All is ignored from this firmware on
_NO_OTHERS: list[tuple[Device, tuple[int, bytes]]] = []  # shared, never appended to

_READS = (Instruction.SYNC_READ, Instruction.FAST_SYNC_READ, Instruction.BULK_READ,
          Instruction.FAST_BULK_READ)


class VirtualBus(BusDevices):
    """Emulated servos on one half-duplex line (see the module docstring)."""

    def __init__(self, servos: Mapping[int, ServoEmulator] | None = None, *,
                 baud: int = 2_000_000, wire_model: bool = True,
                 clock: Callable[[], float] | None = None, seed: int = 0):
        super().__init__(baud=baud, clock=clock)
        self.wire_model = wire_model
        self.rng = random.Random(seed)
        self._parser1 = Protocol1Parser()
        self._rx = ReplyQueue()
        self._line_free = 0.0
        self.stats = {"requests": 0, "replies": 0, "bad_packets": 0, "dropped": 0,
                      "corrupted": 0, "collisions": 0}
        self._parser = PacketParser(on_error=self._on_bad_packet)
        self._pending: list[tuple[float, bytes]] = []
        for servo_id, servo in (servos or {}).items():
            self._attach(servo_id, servo)

    # -- host side -----------------------------------------------------------------------------

    def _check_port(self) -> None:
        if self.faults.vanished:
            raise PortError("the serial port vanished (device disconnected)")

    def byte_time(self) -> float:
        """Wire time of one byte [s] (0 without the wire model)."""
        return 10.0 / self.baud if self.wire_model else 0.0

    def write(self, data: bytes) -> int:
        """Put request bytes on the bus now; returns the number of bytes written.

        Raises:
            PortError: the port vanished.
        """
        self._check_port()
        bt = self.byte_time()
        start = max(self.now(), self._line_free) if self.wire_model else self.now()
        t_end = start + len(data) * bt
        self._line_free = t_end
        if self._clock is None:
            self.advance_to(t_end)
        self._pending = []
        for packet in self._parser.feed(bytes(data), t_end):
            self.stats["requests"] += 1
            self._dispatch(packet, t_end)
            self._rekey()
        if self._protocol1:
            for packet1 in self._parser1.feed(bytes(data)):
                self.stats["requests"] += 1
                self._dispatch1(packet1, t_end)
                self._rekey()
        self._flush_pending(t_end)
        return len(data)

    def _flush_pending(self, t_end: float) -> None:
        bt = self.byte_time()
        t = t_end
        for delay, reply in self._pending:
            if self.faults.corrupt_probability and self.rng.random() < \
                    self.faults.corrupt_probability:
                buf = bytearray(reply)
                buf[self.rng.randrange(len(buf))] ^= 1 << self.rng.randrange(8)
                reply = bytes(buf)
                self.stats["corrupted"] += 1
            t += delay if self.wire_model else 0.0
            self._rx.push(reply, t + bt + self.faults.extra_latency_s, bt)
            t += len(reply) * bt
            self.stats["replies"] += 1
        self._line_free = max(self._line_free, t)
        self._pending = []

    def in_waiting(self) -> int:
        """Reply bytes that have arrived at the host by now."""
        self._check_port()
        return self._rx.arrived(self.now()) if len(self._rx) else 0

    def pending(self) -> int:
        """Reply bytes queued, arrived or not."""
        return len(self._rx)

    def arrival_time(self, n: int) -> float | None:
        """Time [s] at which the first ``n`` queued bytes will all have arrived."""
        return self._rx.arrival_time(n)

    def read(self, max_bytes: int | None = None) -> bytes:
        """Take up to ``max_bytes`` reply bytes that have arrived by now."""
        self._check_port()
        rx = self._rx
        n = rx.arrived(self.now(), max_bytes) if len(rx) else 0
        return rx.take(n) if n else b""

    def clear_input(self) -> None:
        """Discard every reply byte queued (like flushing a serial input buffer)."""
        self._check_port()
        self._rx.clear()

    def transact(self, request: bytes) -> bytes:
        """Write ``request`` and return every reply byte it causes (emulated clock advances).

        With an external clock the replies are returned without waiting for their time.
        """
        self.clear_input()
        self.write(request)
        last = self._rx.arrival_time(len(self._rx))
        if self._clock is None and last is not None:
            self.advance_to(last)
        return self._rx.take(len(self._rx))

    # -- servo side ----------------------------------------------------------------------------

    def _queue(self, servo: Device, reply: bytes) -> None:
        if self.faults.drop_probability and self.rng.random() < self.faults.drop_probability:
            self.stats["dropped"] += 1
            return
        self._pending.append((servo.return_delay_s, reply))

    def queue_replies(self, replies: list[tuple[Device, bytes]]) -> None:
        """Put replies sent at once on the line: one as it is, several colliding."""
        if len(replies) == 1:
            self._queue(*replies[0])
        elif replies:
            self.stats["collisions"] += 1
            delay, garbled = collide([(s.return_delay_s, r) for s, r in replies],
                                     self.byte_time())
            _log.info("replies of %d servos on ID %d collided", len(replies), replies[0][0].id)
            self._pending.append((delay, garbled))

    def collide(self, replies: list[tuple[float, bytes]]) -> tuple[float, bytes]:
        """What the host receives when ``[(delay_s, reply)]`` are sent at once."""
        return collide(replies, self.byte_time())

    def _status(self, servo: Device, error: int, params: bytes = b"") -> bytes:
        return encode_status(servo.id, servo.error_byte(error), params)

    def _on_bad_packet(self, exc: PacketError) -> None:
        self.stats["bad_packets"] += 1
        _log.warning("dropped a request on the bus: %s", exc)
        packet_id = getattr(exc, "packet_id", None)
        instruction = getattr(exc, "instruction", None)
        if packet_id is None or instruction is None or packet_id == BROADCAST_ID:
            return
        servo = self._listening(packet_id)
        if servo is not None and servo.replies_to(instruction):
            servo.touch(self._line_free)
            self._queue(servo, self._status(servo, ErrorCode.CRC))

    def _dispatch(self, packet: Packet, now: float) -> None:
        if packet.is_status:
            return
        inst = packet.instruction
        if packet.id != BROADCAST_ID:
            targets = self._all_listening(packet.id)
            replies: list[tuple[Device, bytes]] = []
            for servo in targets:
                servo.touch(now)
                reply_id = servo.id
                error: int
                params: bytes
                if inst in _READS:
                    error, params = ErrorCode.INSTRUCTION, b""
                else:
                    error, params = servo.execute(inst, packet.params, now)
                if servo.replies_to(inst):
                    # the reply leaves under the ID the packet addressed (before an ID change)
                    replies.append((servo, encode_status(reply_id, servo.error_byte(error),
                                                         params)))
            self.queue_replies(replies)
            for servo in targets:
                servo.after_reply(inst, packet.params, now)
            if self._secondary:
                for servo in self._secondary.get(packet.id, ()):
                    if servo not in targets and self._hears(servo):
                        secondary_execute(servo, inst, packet.params, now)
            return
        try:
            self._broadcast(inst, packet.params, now)
        except PacketError:
            return

    def _dispatch1(self, packet: Packet1, now: float) -> None:
        if packet.id == BROADCAST_ID1:
            targets = [d for group in self._protocol1.values() for d in group]
        else:
            targets = list(self._protocol1.get(packet.id, ()))
        dispatch_protocol1([d for d in targets if self._hears(d)], packet, now,
                           self.queue_replies)

    def _broadcast(self, inst: int, params: bytes, now: float) -> None:
        if inst == Instruction.PING:
            for servo_id in sorted(self._servos):
                replies = []
                for servo in self._all_listening(servo_id):
                    servo.touch(now)
                    error, data = servo.execute(inst, params, now)
                    replies.append((servo, self._status(servo, error, data)))
                self.queue_replies(replies)
        elif inst in (Instruction.SYNC_READ, Instruction.FAST_SYNC_READ):
            address, length, ids = parse_sync_read_params(params)
            self._reads(inst == Instruction.FAST_SYNC_READ,
                        [(i, address, length) for i in ids], now)
        elif inst in (Instruction.BULK_READ, Instruction.FAST_BULK_READ):
            self._reads(inst == Instruction.FAST_BULK_READ, parse_bulk_read_params(params), now)
        elif inst == Instruction.SYNC_WRITE:
            if len(params) < 4:
                parse_sync_write_params(params)  # raises, naming the problem
            address, length = params[0] | params[1] << 8, params[2] | params[3] << 8
            step = length + 1
            if length == 0 or (len(params) - 4) % step:
                parse_sync_write_params(params)
            servos, code, missing = self._servos, self._baud_code, self.faults.missing_ids
            dupes = self._dupes
            for i in range(4, len(params), step):
                if dupes and params[i] in dupes:
                    for twin in self._all_listening(params[i]):
                        twin.receive_write(address, params[i + 1:i + step], now)
                    continue
                target = servos.get(params[i])
                if target is not None and target.baud_code == code and params[i] not in missing:
                    target.receive_write(address, params[i + 1:i + step], now)
        elif inst == Instruction.BULK_WRITE:
            for servo_id, address, data in parse_bulk_write_params(params):
                for servo in self._all_listening(servo_id):
                    servo.touch(now)
                    servo.write(address, data, now)
        else:
            reset_all = inst == Instruction.FACTORY_RESET and params == b"\xff"
            for servo in list(self._all):
                if self._hears(servo) and servo.protocol == 2:
                    if reset_all and servo.firmware >= _FACTORY_RESET_GUARD_FIRMWARE:
                        _log.info("servo ID %d (firmware %d) ignores a broadcast Factory "
                                  "Reset of everything (option 0xFF)", servo.id, servo.firmware)
                        continue
                    servo.touch(now)
                    servo.execute(inst, params, now)
                    servo.after_reply(inst, params, now)

    def _reads(self, fast: bool, entries: list[tuple[int, int, int]], now: float) -> None:
        blocks: list[tuple[int, int, bytes]] = []
        clashing: list[tuple[int, int, bytes]] = []
        first: Device | None = None
        faults = self.faults
        servos, code, missing = self._servos, self._baud_code, faults.missing_ids
        dupes = self._dupes
        for servo_id, address, length in entries:
            servo = servos.get(servo_id)
            if servo is None or servo.baud_code != code or servo_id in missing:
                if fast:
                    break
                continue
            answer = servo.receive_read(address, length, now, fast)
            if answer is None:
                if fast:
                    break
                continue
            error, data = answer
            others: list[tuple[Device, tuple[int, bytes]]] = _NO_OTHERS
            if dupes and servo_id in dupes:
                others = []
                for other in self._all_listening(servo_id)[1:]:
                    got = other.receive_read(address, length, now, fast)
                    if got is not None:
                        others.append((other, got))
            if fast:
                if faults.drop_probability and self.rng.random() < faults.drop_probability:
                    self.stats["dropped"] += 1
                    break
                if first is None:
                    first = servo
                block = (error, servo.id, data if not error & 0x7F else bytes(length))
                blocks.append(block)
                if dupes:
                    clashing.append((others[0][1][0], servo.id, others[0][1][1]) if others
                                    else block)
            elif not others:
                self._queue(servo, encode_status(servo.id, error, data))
            else:
                self.queue_replies([(servo, encode_status(servo.id, error, data))] + [
                    (o, encode_status(o.id, e, d)) for o, (e, d) in others])
        if fast and blocks and first is not None:
            reply = encode_fast_reply(blocks)
            if dupes and clashing != blocks:
                reply = collide([(0.0, reply), (0.0, encode_fast_reply(clashing))], 0.0)[1]
            self._pending.append((first.return_delay_s, reply))

    def __repr__(self) -> str:
        extra: dict[str, Any] = {"baud": self.baud, "wire_model": self.wire_model}
        return f"VirtualBus(ids={sorted(self._servos)}, {extra})"
