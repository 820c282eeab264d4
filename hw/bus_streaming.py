"""The streaming half of :class:`~hw.bus.DynamixelBus`: goals out, present positions in.

:class:`BusStreaming` sync-writes goal positions through the bus's
:class:`~hw.safety.SafetyGuard` (one packed Sync Write per cycle) and reads the group's
present positions by Fast Sync Read or Sync Read (``read_mode``; ``"auto"`` probes Fast
Sync Read and falls back when the servos never answer it). The port, the SDK calls and the
error messages are the bus's (:mod:`hw.bus`).
"""

from __future__ import annotations

import struct
import warnings
from collections.abc import Callable
from typing import Any, TypeVar

import dynamixel_sdk as sdk
import numpy as np
from numpy.typing import NDArray

from hw.bus_types import ADDR, ALERT, PositionRead
from hw.errors import BusTimeoutError, PortError, ServoError, ServoHardwareError
from hw.safety import SafetyGuard
from hw.units import ServoGroup

__all__ = ["BusStreaming"]

_FAST_PROBES = 3  # unanswered Fast Sync Reads (Sync Read answering) before falling back
_GOAL_POSITION = ADDR["goal_position"]
_PRESENT_POSITION = ADDR["present_position"]
_T = TypeVar("_T")


def _to_signed32(value: int) -> int:
    return value - (1 << 32) if value & 0x80000000 else value


class BusStreaming:
    """Goal writes and position reads of a configured bus (completed by the bus)."""

    name: str
    port: Any
    packet: Any
    group: ServoGroup | None
    guard: SafetyGuard | None
    retries: int
    _read_mode: str
    _goal_param: NDArray[np.void] | None
    _id_bytes: bytes
    _fast_form: struct.Struct | None

    def _call(self, fn: Callable[..., _T], *args: Any) -> _T:
        raise NotImplementedError

    def _where(self, servo_id: int) -> str:
        raise NotImplementedError

    def _hardware_error(self, servo_id: int) -> ServoHardwareError:
        raise NotImplementedError

    # -- streaming ------------------------------------------------------------------------
    def write_goal_positions(self, ticks: NDArray[np.int64]) -> None:
        """Sync-write goal positions [ticks], shape (J,), after the guard's final check.

        Raises:
            SafetyError: the guard refused a goal (nothing was written).
            PortError: the port failed; the guard's reference is left as it was.
        """
        if self.guard is None or self.group is None or self._goal_param is None:
            raise ServoError("no safety guard: call configure() before writing goals")
        before = None if self.guard.last_sent is None else self.guard.last_sent.copy()
        goal = self.guard.check_goals(ticks)
        try:
            self._goal_param["goal"] = goal
            param = self._goal_param.tobytes()
            result = self._call(self.packet.syncWriteTxOnly, self.port, _GOAL_POSITION,
                                4, param, len(param))
            if result != sdk.COMM_SUCCESS:
                raise PortError(f"sync write on {self.name} failed: "
                                f"{self.packet.getTxRxResult(result)}")
        except BaseException:
            self.guard.last_sent = before
            raise

    @property
    def read_mode(self) -> str:
        """``"fast"``, ``"sync"``, or ``"auto"`` until :meth:`configure` has probed."""
        return self._read_mode

    def _probe_read_mode(self) -> None:
        """In ``"auto"`` mode, settle on Fast Sync Read unless the servos never answer it."""
        if self._read_mode != "auto":
            return
        if not hasattr(self.packet, "fastSyncReadRx"):
            self._read_mode = "sync"
            return
        for _ in range(_FAST_PROBES):
            try:
                self._read_fast()
                self._read_mode = "fast"
                return
            except BusTimeoutError:
                continue
        self._read_sync()  # raises, naming the servo, if Sync Read fails too
        warnings.warn(f"servos on {self.name} do not answer Fast Sync Read; using Sync Read",
                      stacklevel=3)
        self._read_mode = "sync"

    def read_present_positions(self, *, retries: int | None = None) -> PositionRead:
        """Present positions of the group, by Fast Sync Read or Sync Read (see ``read_mode``).

        Raises:
            BusTimeoutError: no complete answer after the retries (Sync Read names the
                first silent servo).
        """
        if self.group is None:
            raise ServoError("no servo group: call configure() first")
        tries = self.retries if retries is None else max(0, retries)
        read = self._read_sync if self._read_mode == "sync" else self._read_fast
        for attempt in range(tries + 1):
            try:
                return read()
            except BusTimeoutError:
                if attempt == tries:
                    raise
        raise AssertionError("unreachable")  # pragma: no cover

    def _read_fast(self) -> PositionRead:
        assert self.group is not None and self._fast_form is not None
        ids, n = self._id_bytes, 4
        result = self._call(self.packet.syncReadTx, self.port, _PRESENT_POSITION, n,
                            ids, len(ids), True)
        if result != sdk.COMM_SUCCESS:
            raise PortError(f"fast sync read on {self.name} failed: "
                            f"{self.packet.getTxRxResult(result)}")
        size = (n + 4) * len(ids)
        raw, result, _ = self._call(self.packet.fastSyncReadRx, self.port, sdk.BROADCAST_ID,
                                    size)
        if result != sdk.COMM_SUCCESS or len(raw) < size:
            raise BusTimeoutError(f"fast sync read of ids {', '.join(map(str, ids))} on "
                                  f"{self.name} got no complete answer: "
                                  f"{self.packet.getTxRxResult(result)}")
        fields = self._fast_form.unpack(bytes(raw[:size]))  # ERR, ID, ticks, CRC per servo
        if bytes(fields[1::4]) != ids:
            raise BusTimeoutError(f"fast sync read on {self.name}: the answer lists ids "
                                  f"{list(fields[1::4])}, expected {list(ids)}")
        return PositionRead(np.array(fields[2::4], dtype=np.int64),
                            np.array(fields[0::4], dtype=np.uint8), True)

    def _read_sync(self) -> PositionRead:
        assert self.group is not None
        ids, n = self.group.ids, 4
        result = self._call(self.packet.syncReadTx, self.port, _PRESENT_POSITION, n,
                            self._id_bytes, len(ids), False)
        if result != sdk.COMM_SUCCESS:
            raise PortError(f"sync read on {self.name} failed: "
                            f"{self.packet.getTxRxResult(result)}")
        ticks = np.empty(len(ids), dtype=np.int64)
        error = np.empty(len(ids), dtype=np.uint8)
        for j, servo_id in enumerate(ids):
            data, result, err = self._call(self.packet.readRx, self.port, servo_id, n)
            if result != sdk.COMM_SUCCESS or len(data) < n:
                raise BusTimeoutError(f"{self._where(servo_id)} does not answer (sync read): "
                                      f"{self.packet.getTxRxResult(result)}")
            error[j] = err
            ticks[j] = _to_signed32(data[0] | data[1] << 8 | data[2] << 16 | data[3] << 24)
        return PositionRead(ticks, error, False)

    def raise_for_alerts(self, read: PositionRead) -> None:
        """Raise :class:`ServoHardwareError` naming the first servo whose Alert bit is set."""
        if self.group is None or not int(read.error.max(initial=0)) & ALERT:  # uint8: bit 7
            return
        servo_id = self.group.ids[int(np.argmax(read.alert))]
        raise self._hardware_error(servo_id)
