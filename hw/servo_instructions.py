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
from hw.instruction_dispatch import FACTORY_RESET_OPTIONS, InstructionDispatch
from hw.protocol import ErrorCode, Instruction
from hw.servo_frame import fold, frame_of
from hw.servo_memory import ServoMemory
from hw.servo_motion import ShaftModel

__all__ = ["ServoInstructions"]

_A = X_ADDRESS
_SRL, _REGISTERED = _A["status_return_level"], _A["registered_instruction"]
_HW_ERROR, _FIRMWARE = _A["hardware_error_status"], _A["firmware_version"]
_CLEAR_KEY = bytes((0x01, 0x44, 0x58, 0x4C, 0x22))


class ServoInstructions(ServoMemory, InstructionDispatch):
    """Instruction handling of one servo (completed by the servo emulator).

    The instructions every device answers alike are
    :class:`~hw.instruction_dispatch.InstructionDispatch`'s; a servo adds Clear, the Alert
    bit and its part of Sync / Bulk reads and writes.
    """

    _srl_address = _SRL

    fast_read: bool
    shaft: ShaftModel
    _t: float | None
    _partial: bool
    _wd_last: float
    _registered: tuple[int, bytes] | None

    def advance(self, now: float) -> None:
        """Catch up with time ``now`` [s] (the servo's)."""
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

    def ping_params(self) -> bytes:
        """Ping's answer: model number and firmware version."""
        model = self._raw("model_number")
        return bytes((model & 0xFF, model >> 8, self.mem[_FIRMWARE]))

    def registered(self, flag: bool) -> None:
        """Registered Instruction (69) shows a stored Reg Write."""
        self.mem[_REGISTERED] = int(flag)

    def execute_own(self, instruction: int, params: bytes,
                    now: float) -> tuple[int, bytes] | None:
        """Clear: the multi-turn position back to one turn (Result Fail while moving)."""
        if instruction != Instruction.CLEAR:
            return None
        if params != _CLEAR_KEY:
            return ErrorCode.DATA_RANGE, b""
        if self.shaft.vel != 0.0:
            return ErrorCode.RESULT_FAIL, b""
        self._set("present_position", round(fold(
            self.shaft.pos, frame_of(self.mem), self.spec.ticks_per_rev)))
        self.shaft.publish()
        return ErrorCode.NONE, b""

    def after_reply(self, instruction: int, params: bytes, now: float) -> None:
        """Effects that follow the reply: Reboot and Factory Reset."""
        if instruction == Instruction.REBOOT:
            self.reboot(now)
        elif instruction == Instruction.FACTORY_RESET and len(params) == 1 \
                and params[0] in FACTORY_RESET_OPTIONS:
            self._factory_reset(params[0])
            self.reboot(now)

    def error_byte(self, error: int) -> int:
        """``error`` with the Alert bit added while a hardware error is present."""
        return (error | ErrorCode.ALERT) if self.mem[_HW_ERROR] else error
