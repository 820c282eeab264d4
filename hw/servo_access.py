"""Memory access of an emulated servo with the firmware's checks and side effects.

:class:`ServoAccess` is the part of :class:`~hw.servo_emulator.ServoEmulator` that reads
and writes the control table as a packet does: Present Position alone is computed for the
streaming read; a Goal Position write alone takes a fast path (Data Range against the
Position Limits in Position Control Mode, Torque On by Goal Update); other writes are
checked (:mod:`hw.servo_memory`), go through the Indirect Addresses, and carry their side
effects: Torque Enable 0 -> 1 (goal to present, position folded into one turn in Position
Control Mode, nothing while a shutdown holds), a change of Drive Mode, Operating Mode or
Homing Offset (the shaft keeps its place, Present Position moves with the frame), the
Bus Watchdog fed, and the health limits re-checked.
"""

from __future__ import annotations

import struct

from hw.control_table import X_ADDRESS
from hw.protocol import ErrorCode
from hw.servo_frame import fold, frame_of, remap
from hw.servo_instructions import ServoInstructions
from hw.servo_motion import ShaftModel

__all__ = ["ServoAccess"]

_A = X_ADDRESS
_ID, _PROTOCOL = _A["id"], _A["protocol_type"]
_DRIVE, _MODE, _OFFSET = _A["drive_mode"], _A["operating_mode"], _A["homing_offset"]
_TEMP_LIMIT, _MIN_VOLT = _A["temperature_limit"], _A["min_voltage_limit"]
_TORQUE, _SHUTDOWN = _A["torque_enable"], _A["shutdown"]
_HW_ERROR, _WATCHDOG = _A["hardware_error_status"], _A["bus_watchdog"]
_GOAL_PWM, _GOAL = _A["goal_pwm"], _A["goal_position"]
_PRESENT_POS = _A["present_position"]
_GOAL_END = _GOAL + 4
_PRESENT_END = _PRESENT_POS + 4
_FRAME_BYTES = range(_DRIVE, _OFFSET + 4)  # Drive Mode, Operating Mode .. Homing Offset
_HEALTH_BYTES = range(_TEMP_LIMIT, _MIN_VOLT + 2)  # Temperature and Voltage Limits
_I32 = struct.Struct("<i")
_POSITION_LIMITS = struct.Struct("<ii")  # Max and Min Position Limit
_MAX_POSITION = _A["max_position_limit"]
_NONE = ErrorCode.NONE
_PLAIN_PUBLISH = ShaftModel.publish


def _covers(address: int, length: int, span: range) -> bool:
    return address < span.stop and span.start < address + length


class ServoAccess(ServoInstructions):
    """Reads and writes of one servo's control table (completed by the servo emulator)."""

    goal_history: list[tuple[float, int]]
    _stale: bool

    def _refresh(self) -> None:
        raise NotImplementedError

    def _check_health(self) -> None:
        raise NotImplementedError

    def _layout_changed(self) -> None:
        raise NotImplementedError

    def read(self, address: int, length: int) -> tuple[int, bytes]:
        """``(error, data)`` of a Read of ``length`` bytes from ``address``."""
        end = address + length
        if self._stale:
            if _PRESENT_POS <= address and end <= _PRESENT_END and length and \
                    self._t is not None and type(self.shaft).publish is _PLAIN_PUBLISH:
                # Present Position alone (the streaming read): the other present values
                # are computed when something observes them.
                self.shaft.publish_position()
                self._partial = True
                return _NONE, bytes(self.mem[address:end])
            self._refresh()
        return self.read_memory(address, length)

    def write(self, address: int, data: bytes, now: float) -> int:
        """Write ``data`` at ``address`` with the firmware's checks; returns the error code."""
        data = bytes(data)
        mem = self.mem
        if address == _GOAL and len(data) == 4:  # the streaming fast path: Goal Position alone
            goal = int(_I32.unpack(data)[0])
            self.goal_history.append((now, goal))
            if mem[_WATCHDOG] == 0xFF or not -1_048_575 <= goal <= 1_048_575:
                return ErrorCode.DATA_RANGE
            if mem[_MODE] == 3:
                high, low = _POSITION_LIMITS.unpack_from(mem, _MAX_POSITION)
                if not low <= goal <= high:
                    return ErrorCode.DATA_RANGE
            mem[_GOAL:_GOAL_END] = data
            self.shaft.goal_written()
            if not mem[_TORQUE] and mem[_DRIVE] & 0x08:
                self._torque_on(now, keep_goal=True)
            return ErrorCode.NONE
        if address <= _GOAL and address + len(data) >= _GOAL_END:
            self.goal_history.append((now, int.from_bytes(
                data[_GOAL - address:_GOAL_END - address], "little", signed=True)))
        if self.is_indirect(address):
            return self._write_indirect(address, data, now)
        err = self.check_write(address, data)
        if err:
            return err
        self._apply(address, data, now)
        return ErrorCode.NONE

    def _write_indirect(self, address: int, data: bytes, now: float) -> int:
        runs = self.indirect_runs(address, data)
        if runs is None:
            return ErrorCode.ACCESS
        for tgt, chunk in runs:
            err = self.check_write(tgt, chunk)
            if err:
                return err
        for tgt, chunk in runs:
            if tgt <= _GOAL and tgt + len(chunk) >= _GOAL_END:
                self.goal_history.append((now, int.from_bytes(
                    chunk[_GOAL - tgt:_GOAL_END - tgt], "little", signed=True)))
            self._apply(tgt, chunk, now)
        return ErrorCode.NONE

    def _torque_on(self, now: float, keep_goal: bool = False) -> None:
        """Torque 0 -> 1, unless a shutdown holds it off.

        In Position Control Mode the position folds into one turn; the goal is set to where
        the shaft is, unless a goal update switched torque on.
        """
        mem = self.mem
        if mem[_HW_ERROR] & mem[_SHUTDOWN] or mem[_TORQUE]:
            return
        if mem[_MODE] == 3:
            self.shaft.pos = fold(self.shaft.pos, frame_of(mem), self.spec.ticks_per_rev)
            self.shaft.invalidate()
        if not keep_goal:
            self._store("goal_position", round(self.shaft.pos))
            self.shaft.goal_written()
        mem[_TORQUE] = 1
        self._wd_last = now
        self._stale = True

    def _apply(self, address: int, data: bytes, now: float) -> None:
        mem = self.mem
        end = address + len(data)
        frame = _covers(address, len(data), _FRAME_BYTES)
        before = frame_of(mem) if frame else (1, 0)
        mode_before = mem[_MODE]
        torque_on = address <= _TORQUE < end and data[_TORQUE - address] == 1
        if torque_on:
            data = data[:_TORQUE - address] + bytes((mem[_TORQUE],)) + data[_TORQUE - address + 1:]
        mem[address:end] = data
        if address <= _PROTOCOL and _ID < end:  # ID, Secondary ID or Protocol Type
            self._layout_changed()
        if frame:
            shaft = self.shaft
            shaft.pos = remap(shaft.pos, before, frame_of(mem))
            if mem[_MODE] == 3 and mode_before != 3:
                shaft.pos = fold(shaft.pos, frame_of(mem), self.spec.ticks_per_rev)
            shaft.invalidate()
            self._stale = True
        if torque_on:
            self._torque_on(now)
        if address <= _WATCHDOG < end:
            self._wd_last = now
        if address < _GOAL_END and _GOAL < end:
            self.shaft.goal_written()
        if address <= _TORQUE < end and mem[_TORQUE] == 0:
            self.shaft.stop()
        elif address < _GOAL_END and _GOAL_PWM < end and not mem[_TORQUE] and mem[_DRIVE] & 0x08:
            self._torque_on(now, keep_goal=True)  # Torque On by Goal Update
        if _covers(address, len(data), _HEALTH_BYTES):
            self._check_health()
