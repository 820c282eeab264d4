"""The instructions an emulated X-series servo executes (the Protocol 2.0 side).

:class:`ServoInstructions` is the part of :class:`~hw.servo_emulator.ServoEmulator` that
answers packets (e-manual, ``docs/en/dxl/protocol2.md``): Ping (model number and firmware),
Read, Write, Reg Write / Action (Registered Instruction 69), Reboot and Factory Reset (they
reply first, then take effect), Clear (multi-turn reset to one turn, Result Fail while
moving), the servo's part of Sync / Bulk Read and Write, the Alert bit (0x80) while
Hardware Error Status is non-zero, and Status Return Level (68: 0 Ping only, 1 and reads,
2 all). The memory, time and motion it relies on are the servo's.
"""

from __future__ import annotations

from hw.control_table import X_ADDRESS
from hw.protocol import ErrorCode, Instruction, PacketError
from hw.protocol_forms import parse_read_params, parse_write_params
from hw.servo_frame import fold, frame_of
from hw.servo_memory import ServoMemory
from hw.servo_motion import ShaftModel

__all__ = ["ServoInstructions"]

_A = X_ADDRESS
_SRL, _REGISTERED = _A["status_return_level"], _A["registered_instruction"]
_HW_ERROR, _FIRMWARE = _A["hardware_error_status"], _A["firmware_version"]
_CLEAR_KEY = bytes((0x01, 0x44, 0x58, 0x4C, 0x22))
_READ_CODES = frozenset((Instruction.READ, Instruction.SYNC_READ, Instruction.BULK_READ,
                         Instruction.FAST_SYNC_READ, Instruction.FAST_BULK_READ))


class ServoInstructions(ServoMemory):
    """Instruction handling of one servo (completed by the servo emulator)."""

    fast_read: bool
    shaft: ShaftModel
    _t: float | None
    _partial: bool
    _wd_last: float
    _registered: tuple[int, bytes] | None

    def advance(self, now: float) -> None:
        """Catch up with time ``now`` [s] (the servo's)."""
        raise NotImplementedError

    def read(self, address: int, length: int) -> tuple[int, bytes]:
        """A Read (the servo's, with the present values brought up to date)."""
        raise NotImplementedError

    def write(self, address: int, data: bytes, now: float) -> int:
        """A checked Write (the servo's)."""
        raise NotImplementedError

    def reboot(self, now: float) -> None:
        """Reboot (the servo's)."""
        raise NotImplementedError

    def _factory_reset(self, option: int) -> None:
        raise NotImplementedError

    def _set(self, name: str, value: int) -> None:
        raise NotImplementedError

    # -- instructions -------------------------------------------------------------------------

    def touch(self, now: float) -> None:
        """A packet for this servo arrived at ``now``: advance and feed the watchdog."""
        if self._t is None or now > self._t or self._partial:
            self.advance(now)
        self._wd_last = now

    def receive_write(self, address: int, data: bytes, now: float) -> int:
        """This servo's part of a Sync / Bulk Write arrives at ``now``: touch, then write.

        Returns:
            The error code of the write (Sync and Bulk Write send no reply).
        """
        if self._t is None or now > self._t or self._partial:
            self.advance(now)
        self._wd_last = now
        return self.write(address, data, now)

    def receive_read(self, address: int, length: int, now: float,
                     fast: bool = False) -> tuple[int, bytes] | None:
        """This servo's part of a Sync / Bulk (or Fast) Read arrives at ``now``.

        Returns:
            ``(error byte with the Alert bit, data)`` of its answer, or ``None`` when it
            does not answer (Status Return Level 0, or a Fast Read without firmware support).
        """
        if self._t is None or now > self._t or self._partial:
            self.advance(now)
        self._wd_last = now
        mem = self.mem
        if not mem[_SRL] or (fast and not self.fast_read):
            return None
        error, data = self.read(address, length)
        return ((error | 0x80) if mem[_HW_ERROR] else error), data

    def execute(self, instruction: int, params: bytes, now: float) -> tuple[int, bytes]:
        """Execute a unicast or broadcast instruction (not the Sync/Bulk forms).

        Returns:
            ``(error, reply_params)``; the caller decides whether a reply is sent.
        """
        try:
            if instruction == Instruction.PING:
                model = self._raw("model_number")
                return ErrorCode.NONE, bytes((model & 0xFF, model >> 8, self.mem[_FIRMWARE]))
            if instruction == Instruction.READ:
                return self.read(*parse_read_params(params))
            if instruction == Instruction.WRITE:
                return self.write(*parse_write_params(params), now), b""
            if instruction == Instruction.REG_WRITE:
                address, data = parse_write_params(params)
                err = self.check_write(address, data)
                if not err:
                    self._registered = (address, data)
                    self.mem[_REGISTERED] = 1
                return err, b""
            if instruction == Instruction.ACTION:
                if self._registered is None:
                    return ErrorCode.INSTRUCTION, b""
                address, data = self._registered
                self._registered = None
                self.mem[_REGISTERED] = 0
                return self.write(address, data, now), b""
            if instruction in (Instruction.REBOOT, Instruction.FACTORY_RESET):
                if instruction == Instruction.FACTORY_RESET and (
                        len(params) != 1 or params[0] not in (0x01, 0x02, 0xFF)):
                    return (ErrorCode.DATA_LENGTH if len(params) != 1
                            else ErrorCode.DATA_RANGE), b""
                return ErrorCode.NONE, b""
            if instruction == Instruction.CLEAR:
                if params != _CLEAR_KEY:
                    return ErrorCode.DATA_RANGE, b""
                if self.shaft.vel != 0.0:
                    return ErrorCode.RESULT_FAIL, b""
                self._set("present_position", round(fold(
                    self.shaft.pos, frame_of(self.mem), self.spec.ticks_per_rev)))
                self.shaft.publish()
                return ErrorCode.NONE, b""
        except PacketError:
            return ErrorCode.DATA_LENGTH, b""
        return ErrorCode.INSTRUCTION, b""

    def after_reply(self, instruction: int, params: bytes, now: float) -> None:
        """Effects that follow the reply: Reboot and Factory Reset."""
        if instruction == Instruction.REBOOT:
            self.reboot(now)
        elif instruction == Instruction.FACTORY_RESET and len(params) == 1 \
                and params[0] in (0x01, 0x02, 0xFF):
            self._factory_reset(params[0])
            self.reboot(now)

    def error_byte(self, error: int) -> int:
        """``error`` with the Alert bit added while a hardware error is present."""
        return (error | ErrorCode.ALERT) if self.mem[_HW_ERROR] else error

    def replies_to(self, instruction: int) -> bool:
        """Whether Status Return Level lets this servo answer ``instruction``."""
        if instruction == Instruction.PING:
            return True
        if instruction in _READ_CODES:
            return self.mem[_SRL] >= 1
        return self.mem[_SRL] >= 2
