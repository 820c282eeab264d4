"""Servos and the OpenCR answer the common instructions through one dispatch, alike.

E-manual (Protocol 2.0): Ping answers model number and firmware; Reg Write stores a write
that Action carries out (Action with nothing stored is an Instruction Error); Reboot and
Factory Reset reply before they act, Factory Reset takes one parameter (0x01, 0x02, 0xFF:
Data Length Error for another length, Data Range Error for another value); an unknown
instruction is an Instruction Error; Status Return Level 0 answers Ping only, 1 also reads.
"""

from __future__ import annotations

import pytest

from hw.instruction_dispatch import InstructionDispatch
from hw.opencr import OpenCrEmulator
from hw.protocol import ErrorCode, Instruction
from hw.servo_emulator import ServoEmulator

LED = {"servo": 65, "opencr": 25}  # the LED, a 1-byte RW item of each


def _device(kind: str) -> InstructionDispatch:
    return ServoEmulator(1) if kind == "servo" else OpenCrEmulator(200)


@pytest.mark.parametrize("kind", ["servo", "opencr"])
def test_common_instructions_behave_alike(kind: str) -> None:
    dev = _device(kind)
    error, params = dev.execute(Instruction.PING, b"", 0.0)
    assert error == ErrorCode.NONE and len(params) == 3
    led = LED[kind]
    assert dev.execute(Instruction.ACTION, b"", 0.0) == (ErrorCode.INSTRUCTION, b"")
    assert dev.execute(Instruction.REG_WRITE, bytes((led, 0, 1)), 0.0) == (ErrorCode.NONE, b"")
    assert dev.read(led, 1) == (ErrorCode.NONE, b"\x00")  # stored, not yet written
    assert dev.execute(Instruction.ACTION, b"", 0.0) == (ErrorCode.NONE, b"")
    assert dev.read(led, 1) == (ErrorCode.NONE, b"\x01")
    assert dev.execute(Instruction.ACTION, b"", 0.0) == (ErrorCode.INSTRUCTION, b"")
    assert dev.execute(Instruction.FACTORY_RESET, b"", 0.0)[0] == ErrorCode.DATA_LENGTH
    assert dev.execute(Instruction.FACTORY_RESET, b"\x03", 0.0)[0] == ErrorCode.DATA_RANGE
    assert dev.execute(Instruction.FACTORY_RESET, b"\x02", 0.0)[0] == ErrorCode.NONE
    assert dev.execute(Instruction.REBOOT, b"", 0.0)[0] == ErrorCode.NONE
    assert dev.execute(Instruction.READ, b"\x00", 0.0)[0] == ErrorCode.DATA_LENGTH
    assert dev.execute(0x7E, b"", 0.0) == (ErrorCode.INSTRUCTION, b"")
    assert all(dev.replies_to(i) for i in (Instruction.PING, Instruction.READ,
                                           Instruction.WRITE))  # factory level 2
    dev.mem[dev._srl_address] = 1
    assert dev.replies_to(Instruction.FAST_SYNC_READ) and not dev.replies_to(Instruction.WRITE)
    dev.mem[dev._srl_address] = 0
    assert dev.replies_to(Instruction.PING) and not dev.replies_to(Instruction.READ)


def test_only_a_servo_knows_clear() -> None:
    key = bytes((0x01, 0x44, 0x58, 0x4C, 0x22))
    assert ServoEmulator(1).execute(Instruction.CLEAR, key, 0.0) == (ErrorCode.NONE, b"")
    assert OpenCrEmulator(200).execute(Instruction.CLEAR, key, 0.0)[0] == \
        ErrorCode.INSTRUCTION
