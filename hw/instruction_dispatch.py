"""The Protocol 2.0 instructions every emulated device answers alike (servos and the OpenCR).

:class:`InstructionDispatch` is the one dispatch of the unicast and broadcast instructions
(e-manual, ``docs/en/dxl/protocol2.md``): Ping, Read, Write, Reg Write / Action, Reboot and
Factory Reset (checked here; they take effect after the reply, in the device's own
``after_reply``), and Status Return Level (0 Ping only, 1 and reads, 2 all). A device
supplies its memory access (:meth:`read`, :meth:`write`, :meth:`check_write`), its Ping
answer, where its Status Return Level lives, and the instructions only it knows (a
servo's Clear).
"""

from __future__ import annotations

from hw.protocol import ErrorCode, Instruction, PacketError
from hw.protocol_forms import parse_read_params, parse_write_params

__all__ = ["FACTORY_RESET_OPTIONS", "READ_INSTRUCTIONS", "InstructionDispatch"]

READ_INSTRUCTIONS = frozenset((Instruction.READ, Instruction.SYNC_READ, Instruction.BULK_READ,
                               Instruction.FAST_SYNC_READ, Instruction.FAST_BULK_READ))
"""Instructions a Status Return Level of 1 still answers (with Ping)."""
FACTORY_RESET_OPTIONS = (0x01, 0x02, 0xFF)
"""Factory Reset parameters: all but ID, all but ID and baud rate, everything."""


class InstructionDispatch:
    """Instruction handling shared by the emulated devices (completed by each device)."""

    mem: bytearray
    _registered: tuple[int, bytes] | None
    _srl_address: int  # Status Return Level's address in the device's control table

    def read(self, address: int, length: int) -> tuple[int, bytes]:
        """``(error, data)`` of a Read (the device's)."""
        raise NotImplementedError

    def write(self, address: int, data: bytes, now: float) -> int:
        """A checked Write (the device's); returns the error code."""
        raise NotImplementedError

    def check_write(self, address: int, data: bytes) -> int:
        """The error code a Write of ``data`` at ``address`` would get (nothing written)."""
        raise NotImplementedError

    def ping_params(self) -> bytes:
        """Ping's reply parameters: model number (2 bytes, little-endian) and firmware."""
        raise NotImplementedError

    def registered(self, flag: bool) -> None:
        """A Reg Write was stored (``True``) or carried out by Action (``False``)."""

    def execute_own(self, instruction: int, params: bytes,
                    now: float) -> tuple[int, bytes] | None:
        """An instruction only this device knows: ``(error, reply params)``, or ``None``."""
        return None

    def execute(self, instruction: int, params: bytes, now: float) -> tuple[int, bytes]:
        """Execute a unicast or broadcast instruction (not the Sync/Bulk forms).

        Returns:
            ``(error, reply_params)``; the caller decides whether a reply is sent.
        """
        try:
            if instruction == Instruction.PING:
                return ErrorCode.NONE, self.ping_params()
            if instruction == Instruction.READ:
                return self.read(*parse_read_params(params))
            if instruction == Instruction.WRITE:
                return self.write(*parse_write_params(params), now), b""
            if instruction == Instruction.REG_WRITE:
                address, data = parse_write_params(params)
                err = self.check_write(address, data)
                if not err:
                    self._registered = (address, data)
                    self.registered(True)
                return err, b""
            if instruction == Instruction.ACTION:
                if self._registered is None:
                    return ErrorCode.INSTRUCTION, b""
                address, data = self._registered
                self._registered = None
                self.registered(False)
                return self.write(address, data, now), b""
            if instruction == Instruction.REBOOT:
                return ErrorCode.NONE, b""
            if instruction == Instruction.FACTORY_RESET:
                if len(params) != 1:
                    return ErrorCode.DATA_LENGTH, b""
                if params[0] not in FACTORY_RESET_OPTIONS:
                    return ErrorCode.DATA_RANGE, b""
                return ErrorCode.NONE, b""
            own = self.execute_own(instruction, params, now)
            if own is not None:
                return own
        except PacketError:
            return ErrorCode.DATA_LENGTH, b""
        return ErrorCode.INSTRUCTION, b""

    def replies_to(self, instruction: int) -> bool:
        """Whether Status Return Level lets this device answer ``instruction``."""
        if instruction == Instruction.PING:
            return True
        if instruction in READ_INSTRUCTIONS:
            return self.mem[self._srl_address] >= 1
        return self.mem[self._srl_address] >= 2
