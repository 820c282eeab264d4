"""A Dynamixel Protocol 2.0 bus over the real ``dynamixel_sdk``.

:class:`DynamixelBus` opens a port (by name, or an already-built ``PortHandler`` such as
the emulator's in-process port), scans and pings, configures servos for streaming, switches
torque, sync-writes goal positions through the :class:`~hw.safety.SafetyGuard`, and reads
present positions with Fast Sync Read (falling back to Sync Read). Every failure is raised
as an :mod:`hw.errors` type whose message names the port, the servo and the cause. The
values it reports and the addresses it uses live in :mod:`hw.bus_types` (re-exported).
"""

from __future__ import annotations

import os
import struct
import warnings
import weakref
from collections.abc import Callable, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, TypeVar

import dynamixel_sdk as sdk
import numpy as np
from numpy.typing import NDArray

from hw.bus_streaming import BusStreaming
from hw.bus_types import (
    ADDR,
    ALERT,
    MODEL_NUMBERS,
    SUPPORTED_BAUDS,
    LatencyTimerWarning,
    PositionRead,
    ServoInfo,
    describe_fault,
    describe_hardware_error,
    usb_latency_timer_ms,
)
from hw.errors import BusTimeoutError, PortError, ServoError, ServoHardwareError
from hw.safety import SafetyGuard
from hw.units import ServoGroup

__all__ = [
    "ADDR",
    "MODEL_NUMBERS",
    "SUPPORTED_BAUDS",
    "DynamixelBus",
    "LatencyTimerWarning",
    "PositionRead",
    "ServoInfo",
    "describe_hardware_error",
    "usb_latency_timer_ms",
]

_RETRYABLE = (sdk.COMM_RX_TIMEOUT, sdk.COMM_RX_CORRUPT, sdk.COMM_RX_FAIL)
_T = TypeVar("_T")
# What a vanished serial device raises from pyserial: OSError (SerialException), and
# termios.error (not an OSError) from tcflush / tcgetattr on POSIX.
_PORT_FAILURES: tuple[type[BaseException], ...] = (OSError,)
try:
    import termios

    _PORT_FAILURES += (termios.error,)
except ImportError:  # pragma: no cover - Windows
    pass


_GOAL_PARAM = np.dtype([("id", "u1"), ("goal", "<i4")])  # packed: 5 bytes per servo


class DynamixelBus(BusStreaming):
    """A Protocol 2.0 bus on one serial port.

    Args:
        port: a device name (``"/dev/ttyUSB0"``, ``"/dev/pts/5"``) or an already-built
            ``dynamixel_sdk.PortHandler`` (for example the emulator's in-process port).
        baud: baud rate [bit/s], one of :data:`SUPPORTED_BAUDS`.
        retries: extra attempts for a request that got no (or a corrupt) reply.
        torque_off_on_close: switch every servo's torque off (broadcast) on :meth:`close`.
        read_mode: ``"fast"`` (Fast Sync Read), ``"sync"`` (Sync Read), or ``"auto"``:
            :meth:`configure` tries Fast Sync Read and settles on Sync Read only if the
            servos never answer it (firmware without it).
        sysfs: root of sysfs, where the USB latency timer is read.

    The bus is opened on construction and is a context manager; :meth:`close` is
    idempotent. :meth:`open_buses` lists the buses not yet closed (tests check it).
    """

    _open: weakref.WeakSet[DynamixelBus] = weakref.WeakSet()

    @classmethod
    def open_buses(cls) -> list[DynamixelBus]:
        """Every bus of this process that is open."""
        return [bus for bus in list(cls._open) if bus.is_open]

    def __init__(self, port: str | sdk.PortHandler, *, baud: int = 2_000_000,
                 retries: int = 2, torque_off_on_close: bool = True, read_mode: str = "auto",
                 sysfs: str | os.PathLike[str] = "/sys"):
        if baud not in SUPPORTED_BAUDS:
            raise PortError(f"baud rate {baud} is not supported; use one of "
                            f"{', '.join(map(str, SUPPORTED_BAUDS))}")
        if read_mode not in ("auto", "fast", "sync"):
            raise PortError(f"read_mode {read_mode!r} must be 'auto', 'fast' or 'sync'")
        self.baud = baud
        self.retries = max(0, int(retries))
        self.torque_off_on_close = torque_off_on_close
        self._read_mode = read_mode
        self.is_open = False
        self.port = sdk.PortHandler(port) if isinstance(port, str) else port
        self.name = str(self.port.getPortName())
        self.packet = sdk.PacketHandler(2.0)
        self.group: ServoGroup | None = None
        self.guard: SafetyGuard | None = None
        self._goal_param: NDArray[np.void] | None = None  # [(ID, goal)] as Sync Write sends it
        self._id_bytes = b""
        self._fast_form: struct.Struct | None = None
        try:
            opened = self.port.setBaudRate(baud)  # opens the port at that rate
        except Exception as exc:  # serial.SerialException is an OSError; others vary
            raise PortError(f"port {self.name} cannot be opened: {exc}") from exc
        if not opened:
            raise PortError(f"port {self.name} cannot be opened at {baud} bps")
        self.is_open = True
        self._lock_exclusive()
        DynamixelBus._open.add(self)
        latency = usb_latency_timer_ms(self.name, sysfs)
        if latency is not None and latency > 1:
            tty = Path(os.path.realpath(self.name)).name
            warnings.warn(
                f"USB latency timer of {tty} is {latency} ms, which throttles the bus; fix: "
                f"echo 1 | sudo tee /sys/bus/usb-serial/devices/{tty}/latency_timer",
                LatencyTimerWarning, stacklevel=2)

    def _lock_exclusive(self) -> None:
        ser = getattr(self.port, "ser", None)
        if ser is None or not hasattr(ser, "exclusive"):
            return
        try:
            ser.exclusive = True
        except Exception as exc:
            self.port.closePort()
            self.is_open = False
            raise PortError(f"port {self.name} is busy (another program holds it): "
                            f"{exc}") from exc

    # -- lifetime -------------------------------------------------------------------------
    def __enter__(self) -> DynamixelBus:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "open" if self.is_open else "closed"
        return f"DynamixelBus({self.name!r}, baud={self.baud}, {state})"

    def close(self) -> None:
        """Switch torque off (if configured) and close the port; safe to call twice."""
        if not self.is_open:
            return
        try:
            if self.torque_off_on_close:
                self.torque_off_broadcast()
        except PortError:
            pass
        finally:
            self.is_open = False
            DynamixelBus._open.discard(self)
            try:
                self.port.closePort()
            except Exception:  # noqa: BLE001 - the port may already be gone
                pass

    def torque_off_broadcast(self) -> None:
        """Switch torque off on every servo at once (broadcast Write, sent twice, no reply)."""
        for _ in range(2):
            self._call(self.packet.write1ByteTxRx, self.port, sdk.BROADCAST_ID,
                       ADDR["torque_enable"], 0)

    # -- low level ------------------------------------------------------------------------
    def _call(self, fn: Callable[..., _T], *args: Any) -> _T:
        """Call into the SDK, turning a vanished port into :class:`PortError`."""
        if not self.is_open:
            raise PortError(f"port {self.name} is closed")
        try:
            return fn(*args)
        except PortError:
            self.port.is_using = False
            raise
        except _PORT_FAILURES as exc:
            self.port.is_using = False
            raise PortError(f"port {self.name} vanished or failed: {exc}") from exc
        except BaseException:
            self.port.is_using = False
            raise

    def _where(self, servo_id: int) -> str:
        name = ""
        if self.group is not None and servo_id in self.group.ids:
            name = f" ({self.group.names[self.group.ids.index(servo_id)]})"
        return f"servo id {servo_id}{name} on {self.name} at {self.baud} bps"

    def _check(self, servo_id: int, result: int, error: int, what: str) -> None:
        """Raise for a failed request; the Alert bit alone is left to :meth:`raise_for_alerts`."""
        if result != sdk.COMM_SUCCESS:
            if result in _RETRYABLE:
                raise BusTimeoutError(f"{self._where(servo_id)} does not answer ({what}): "
                                      f"{self.packet.getTxRxResult(result)}", )
            raise PortError(f"{what} on {self.name} failed: {self.packet.getTxRxResult(result)}")
        if error & ~ALERT:
            raise ServoError(f"{self._where(servo_id)} refused {what}: "
                             f"{self.packet.getRxPacketError(error & ~ALERT)}", servo_id)

    def _hardware_error(self, servo_id: int) -> ServoHardwareError:
        """The error of a servo whose Alert bit is set, after reading why from the servo."""
        joint = None
        if self.group is not None and servo_id in self.group.ids:
            joint = self.group.names[self.group.ids.index(servo_id)]
        who = f"servo {servo_id}{f' ({joint})' if joint else ''}"
        where = f"on {self.name} at {self.baud} bps"

        def read(key: str, size: int) -> int | None:
            fn = self.packet.read1ByteTxRx if size == 1 else self.packet.read2ByteTxRx
            value, result, _ = self._call(fn, self.port, servo_id, ADDR[key])
            return int(value) if result == sdk.COMM_SUCCESS else None

        status = read("hardware_error", 1)
        if status is None:
            return ServoHardwareError(
                f"{who} reports a hardware error {where} (Hardware Error Status unreadable); "
                "reboot it to clear a shutdown", servo_id, None, joint)
        shutdown = read("shutdown", 1)
        readings = {key: read(key, size) for key, size in (
            ("present_temperature", 1), ("temperature_limit", 1), ("input_voltage", 2),
            ("min_voltage", 2), ("max_voltage", 2))}
        if shutdown is not None and not status & shutdown:
            after = ("not a Shutdown bit, so the servo keeps its torque (it stays reported "
                     "until a reboot)")
        else:
            after = "torque off until it is rebooted"
        return ServoHardwareError(
            f"{who} {describe_fault(status, readings)} (Hardware Error Status 0x{status:02x}, "
            f"{where}); {after}", servo_id, status, joint)

    def _retry(self, servo_id: int, what: str, fn: Callable[[], tuple[_T, int, int]]) -> _T:
        for attempt in range(self.retries + 1):
            value, result, error = fn()
            if result in _RETRYABLE and attempt < self.retries:
                continue
            self._check(servo_id, result, error, what)
            return value
        raise AssertionError("unreachable")  # pragma: no cover

    def read(self, servo_id: int, address: int, size: int) -> int:
        """Read an unsigned register of ``size`` (1, 2 or 4) bytes, with retries."""
        fn = {1: self.packet.read1ByteTxRx, 2: self.packet.read2ByteTxRx,
              4: self.packet.read4ByteTxRx}[size]
        return int(self._retry(servo_id, f"read of address {address}",
                               lambda: self._call(fn, self.port, servo_id, address)))

    def read_block(self, servo_id: int, address: int, length: int) -> bytes:
        """Read ``length`` bytes from ``address`` in one Read, with retries."""
        data = self._retry(servo_id, f"read of {length} bytes at address {address}",
                           lambda: self._call(self.packet.readTxRx, self.port, servo_id,
                                              address, length))
        if len(data) != length:
            raise BusTimeoutError(f"{self._where(servo_id)} answered {len(data)} of {length} "
                                  f"bytes at address {address}")
        return bytes(data)

    def write(self, servo_id: int, address: int, size: int, value: int) -> None:
        """Write a register of ``size`` (1, 2 or 4) bytes and check the reply, with retries."""
        fn = {1: self.packet.write1ByteTxRx, 2: self.packet.write2ByteTxRx,
              4: self.packet.write4ByteTxRx}[size]

        def once() -> tuple[None, int, int]:
            result, error = self._call(fn, self.port, servo_id, address, int(value) & 0xFFFFFFFF)
            return None, result, error

        self._retry(servo_id, f"write of {value} to address {address}", once)

    # -- discovery ------------------------------------------------------------------------
    def ping(self, servo_id: int) -> ServoInfo:
        """Ping one servo; raises :class:`BusTimeoutError` if it does not answer."""
        number = self._retry(servo_id, "ping",
                             lambda: self._call(self.packet.ping, self.port, servo_id))
        return ServoInfo(servo_id, int(number), self.read(servo_id, ADDR["firmware"], 1))

    def scan(self, tries: int = 2) -> list[ServoInfo]:
        """Every servo on the bus (broadcast Ping, up to ``tries`` times), sorted by ID.

        A broadcast Ping waits for all 253 possible replies: about 0.8 s at 2 Mbps.
        """
        found: dict[int, Any] = {}
        for _ in range(max(1, tries)):
            data, result = self._call(self.packet.broadcastPing, self.port)
            if result == sdk.COMM_SUCCESS or data:
                found.update(data)
                break
        return [ServoInfo(int(i), int(v[0]), int(v[1])) for i, v in sorted(found.items())]

    def ping_all(self, ids: Sequence[int]) -> list[ServoInfo]:
        """Ping each of ``ids``; raises :class:`BusTimeoutError` listing those that are silent."""
        infos, silent = [], []
        for servo_id in ids:
            try:
                infos.append(self.ping(servo_id))
            except BusTimeoutError:
                silent.append(servo_id)
        if silent:
            raise BusTimeoutError(f"servo ids {', '.join(map(str, silent))} do not answer on "
                                  f"{self.name} at {self.baud} bps (check power, wiring, IDs "
                                  "and baud rate)")
        return infos

    def hardware_errors(self, ids: Sequence[int] | None = None) -> dict[int, int]:
        """Hardware Error Status (address 70) of each servo (the group's by default)."""
        ids = self._ids(ids)
        return {i: self.read(i, ADDR["hardware_error"], 1) for i in ids}

    def _ids(self, ids: Sequence[int] | None) -> tuple[int, ...]:
        if ids is not None:
            return tuple(ids)
        if self.group is None:
            raise ServoError("no servo group: call configure() first")
        return self.group.ids

    # -- configuration --------------------------------------------------------------------
    def configure(self, group: ServoGroup, guard: SafetyGuard, *, return_delay: int = 0,
                  operating_mode: int = 3) -> list[ServoInfo]:
        """Check and set the group's servos for streaming; attach the safety guard.

        Pings every servo (checking its model), then writes Return Delay Time, Operating
        Mode and the Min/Max Position Limits from the joint limits, each only where it
        differs; these are EEPROM registers, written only with torque off.

        Raises:
            BusTimeoutError: listing the servos that do not answer.
            ServoError: a model mismatch, or an EEPROM change needed with torque on.
        """
        if guard.group is not group:
            raise ServoError("the safety guard was built for another servo group")
        self.group, self.guard = group, guard
        self._id_bytes = bytes(group.ids)
        self._fast_form = struct.Struct("<" + "BBiH" * len(group))  # ERR ID data CRC blocks
        infos = self.ping_all(group.ids)
        for spec, info in zip(group.specs, infos, strict=True):
            want = MODEL_NUMBERS.get(spec.model)
            if want is not None and info.model_number != want:
                raise ServoError(f"{spec.label}: config says {spec.model} ({want}), the servo "
                                 f"answers model {info.model}", spec.servo_id)
            wanted = [("return_delay", 1, return_delay), ("operating_mode", 1, operating_mode),
                      ("min_position", 4, spec.min_ticks), ("max_position", 4, spec.max_ticks)]
            changes = [(k, n, v) for k, n, v in wanted
                       if self.read(spec.servo_id, ADDR[k], n) != v]
            if changes and self.read(spec.servo_id, ADDR["torque_enable"], 1):
                raise ServoError(
                    f"{spec.label}: torque is on, so EEPROM settings "
                    f"({', '.join(k for k, _, _ in changes)}) cannot be written; switch its "
                    "torque off first", spec.servo_id)
            for key, size, value in changes:
                self.write(spec.servo_id, ADDR[key], size, value)
        self._goal_param = np.zeros(len(group), dtype=_GOAL_PARAM)
        self._goal_param["id"] = group.ids
        self._probe_read_mode()
        return infos

    def set_torque(self, enable: bool, ids: Sequence[int] | None = None) -> None:
        """Switch torque on or off on each servo (the group's by default), checking replies."""
        for servo_id in self._ids(ids):
            self.write(servo_id, ADDR["torque_enable"], 1, int(bool(enable)))

    def set_watchdog(self, units_20ms: int, ids: Sequence[int] | None = None) -> None:
        """Arm the Bus Watchdog (address 98): a servo stops when silent this long (x 20 ms).

        ``0`` disarms it (and clears a tripped watchdog).
        """
        if not 0 <= units_20ms <= 127:
            raise ServoError(f"bus watchdog {units_20ms} must be in [0, 127] x 20 ms")
        for servo_id in self._ids(ids):
            self.write(servo_id, ADDR["bus_watchdog"], 1, units_20ms)

    def reboot(self, servo_id: int) -> None:
        """Reboot one servo (clears a hardware-error shutdown; torque comes back off)."""
        def attempt() -> tuple[None, int, int]:
            result, error = self._call(self.packet.reboot, self.port, servo_id)
            return None, result, error

        self._retry(servo_id, "reboot", attempt)
