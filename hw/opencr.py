"""The OP3's sub-controller (an OpenCR board, Dynamixel ID 200) as a device on a virtual bus.

The ROBOTIS OP3 reads its IMU through the OpenCR, which sits on the Dynamixel bus like a
servo (``op3_manager/config/OP3.robot``: ``sensor | ... | 200 | OPEN-CR | 2.0 | open-cr``).
Its control table, from ROBOTIS-Framework ``robotis_device/devices/sensor/OPEN-CR.device``:

| addr | size | item | access |
|---|---|---|---|
| 0 | 2 | model_number | R |
| 2 | 1 | firmware_version | R |
| 3 | 1 | id | RW (EEPROM) |
| 4 | 1 | baud_rate | RW (EEPROM) |
| 5 | 1 | return_delay_time | RW (EEPROM) |
| 16 | 1 | status_return_level | RW (EEPROM) |
| 24 | 1 | torque_enable (Dynamixel power) | RW |
| 25 | 1 | led | RW |
| 26 | 2 | led_rgb | RW |
| 28 | 2 | buzzer | RW |
| 30 | 1 | button (bit 0 mode, 1 start, 2 user) | R |
| 31 | 1 | present_voltage (0.1 V) | R |
| 32 / 34 / 36 | 2 each | gyro_x / y / z, signed | R |
| 38 / 40 / 42 | 2 each | acc_x / y / z, signed | R |
| 44 / 46 / 48 | 2 each | roll / pitch / yaw | R |
| 50 | 1 | imu_control | RW |

Scales and axes, from ROBOTIS-OP3 ``open_cr_module/src/open_cr_module.cpp``: gyro
"-2000 ~ 2000dps(-32800 ~ 32800), scale factor : 16.4" (1 unit = 1/16.4 deg/s); accelerometer
"-2.0 ~ 2.0g(-32768 ~ 32768)" (1 unit = 1/16384 g, g = 9.80665 m/s^2 here); the module
negates x and y of both (``-getGyroValue(gyro_x)``...) to align them with the robot's body
frame, so the board's axes are the body's turned half a turn about z.

Defined here, because the sources do not give them: the model number (:data:`MODEL_NUMBER`,
0x7400) and firmware version (:data:`FIRMWARE`, 1); the Baud Rate values (those of the X
series, :data:`~hw.control_table.BAUD_RATES`); the unit of roll / pitch / yaw (signed,
0.01 degree; the device file lists 0-4096 without a unit, and the OP3 module does not use
them); the defaults (ID 200, 2 Mbps, Return Delay Time 0, Status Return Level 2, 12.0 V).

:class:`OpenCrEmulator` answers Ping, Read, Write, Reg Write / Action, Reboot, Factory
Reset and its part of Sync / Bulk Read and Write like a servo (Access error for read-only or
undefined bytes, Data Length for partial items). :meth:`OpenCrEmulator.set_imu` is what a
simulation calls every physics step, in body-frame SI units.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager, nullcontext
from typing import NamedTuple

from hw.control_table import BAUD_RATES
from hw.errors import BusError
from hw.instruction_dispatch import FACTORY_RESET_OPTIONS, InstructionDispatch
from hw.protocol import ErrorCode, Instruction

__all__ = ["FIRMWARE", "ITEMS", "MODEL_NUMBER", "OPENCR_ID", "OpenCrEmulator", "OpenCrItem",
           "imu_from_registers"]

MODEL_NUMBER = 0x7400
FIRMWARE = 1
OPENCR_ID = 200
GYRO_UNITS_PER_DEG_S = 16.4
ACC_UNITS_PER_G = 16384.0
RPY_UNITS_PER_DEG = 100.0
G = 9.80665
#: Board axis sign relative to the body frame, x y z (half a turn about z).
AXIS_SIGN = (-1, -1, 1)


class OpenCrItem(NamedTuple):
    """One item of the OpenCR's control table."""

    address: int
    size: int
    access: str
    default: int
    signed: bool = False


ITEMS: dict[str, OpenCrItem] = {
    "model_number": OpenCrItem(0, 2, "R", MODEL_NUMBER),
    "firmware_version": OpenCrItem(2, 1, "R", FIRMWARE),
    "id": OpenCrItem(3, 1, "RW", OPENCR_ID),
    "baud_rate": OpenCrItem(4, 1, "RW", 4),
    "return_delay_time": OpenCrItem(5, 1, "RW", 0),
    "status_return_level": OpenCrItem(16, 1, "RW", 2),
    "torque_enable": OpenCrItem(24, 1, "RW", 0),
    "led": OpenCrItem(25, 1, "RW", 0),
    "led_rgb": OpenCrItem(26, 2, "RW", 0),
    "buzzer": OpenCrItem(28, 2, "RW", 0),
    "button": OpenCrItem(30, 1, "R", 0),
    "present_voltage": OpenCrItem(31, 1, "R", 120),
    "gyro_x": OpenCrItem(32, 2, "R", 0, True),
    "gyro_y": OpenCrItem(34, 2, "R", 0, True),
    "gyro_z": OpenCrItem(36, 2, "R", 0, True),
    "acc_x": OpenCrItem(38, 2, "R", 0, True),
    "acc_y": OpenCrItem(40, 2, "R", 0, True),
    "acc_z": OpenCrItem(42, 2, "R", 0, True),
    "roll": OpenCrItem(44, 2, "R", 0, True),
    "pitch": OpenCrItem(46, 2, "R", 0, True),
    "yaw": OpenCrItem(48, 2, "R", 0, True),
    "imu_control": OpenCrItem(50, 1, "RW", 0),
}
_SIZE = 51
_EEPROM_END = 24
_IMU = struct.Struct("<9h")  # gyro x y z, acc x y z, roll pitch yaw (32..49)
_BY_ADDRESS = {it.address: (name, it) for name, it in ITEMS.items()}


def _i16(value: float) -> int:
    return max(-32768, min(32767, round(value)))


def imu_from_registers(raw: bytes) -> tuple[tuple[float, float, float], ...]:
    """Body-frame ``(gyro [rad/s], accel [m/s^2], roll pitch yaw [rad])`` from bytes 32-49."""
    v = _IMU.unpack(bytes(raw[:_IMU.size]))
    gyro = tuple(math.radians(s * v[k] / GYRO_UNITS_PER_DEG_S) for k, s in enumerate(AXIS_SIGN))
    acc = tuple(s * v[3 + k] / ACC_UNITS_PER_G * G for k, s in enumerate(AXIS_SIGN))
    rpy = tuple(math.radians(v[6 + k] / RPY_UNITS_PER_DEG) for k in range(3))
    return gyro, acc, rpy  # type: ignore[return-value]


class OpenCrEmulator(InstructionDispatch):
    """The OpenCR sub-controller (see the module docstring).

    It answers the instructions every device answers alike
    (:class:`~hw.instruction_dispatch.InstructionDispatch`; Status Return Level at 16).

    Args:
        servo_id: its ID (200 on the OP3).

    Attributes:
        mem: its control-table memory.
        imu_updates: how many times :meth:`set_imu` was called.
    """

    fast_read = True
    _srl_address = 16

    def __init__(self, servo_id: int = OPENCR_ID):
        if not 0 <= servo_id <= 252:
            raise BusError(f"OpenCR ID {servo_id} is outside 0-252")
        self.mem = bytearray(_SIZE)
        self.clock: Callable[[], float] | None = None
        self.lock: AbstractContextManager[object] = nullcontext()
        self._registered: tuple[int, bytes] | None = None
        self.layout_changed: Callable[[], None] | None = None  # the bus's routing hook
        self.imu_updates = 0
        self._defaults(eeprom=True)
        self.mem[3] = servo_id

    # -- registers ------------------------------------------------------------------------------

    def _defaults(self, eeprom: bool) -> None:
        for it in ITEMS.values():
            if eeprom or it.address >= _EEPROM_END:
                self.mem[it.address:it.address + it.size] = (
                    it.default & ((1 << (8 * it.size)) - 1)).to_bytes(it.size, "little")

    def get(self, name: str) -> int:
        """Item ``name`` (signed items signed)."""
        it = self._item(name)
        with self.lock:
            return int.from_bytes(self.mem[it.address:it.address + it.size], "little",
                                  signed=it.signed)

    def set(self, name: str, value: int) -> None:
        """Store item ``name`` directly (no checks)."""
        it = self._item(name)
        with self.lock:
            self.mem[it.address:it.address + it.size] = (
                int(value) & ((1 << (8 * it.size)) - 1)).to_bytes(it.size, "little")
        if name == "id":
            self._layout_changed()

    def _layout_changed(self) -> None:
        if self.layout_changed is not None:
            self.layout_changed()

    @staticmethod
    def _item(name: str) -> OpenCrItem:
        try:
            return ITEMS[name]
        except KeyError:
            raise BusError(f"the OpenCR has no control-table item {name!r}") from None

    def set_imu(self, gyro_rad_s: Sequence[float], accel_m_s2: Sequence[float],
                rpy_rad: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """Set the IMU readings, body frame (x forward, y left, z up), SI units.

        Args:
            gyro_rad_s: angular velocity [rad/s], shape (3,).
            accel_m_s2: specific force [m/s^2], shape (3,) (``(0, 0, +g)`` standing still).
            rpy_rad: roll, pitch, yaw [rad], shape (3,).

        Raises:
            BusError: a vector without 3 finite components.
        """
        vectors = [tuple(float(x) for x in v) for v in (gyro_rad_s, accel_m_s2, rpy_rad)]
        for name, v in zip(("gyro_rad_s", "accel_m_s2", "rpy_rad"), vectors, strict=True):
            if len(v) != 3 or not all(math.isfinite(x) for x in v):
                raise BusError(f"OpenCR IMU {name}: expected 3 finite values, got {v}")
        gyro, acc, rpy = vectors
        raw = [_i16(s * math.degrees(gyro[k]) * GYRO_UNITS_PER_DEG_S)
               for k, s in enumerate(AXIS_SIGN)]
        raw += [_i16(s * acc[k] / G * ACC_UNITS_PER_G) for k, s in enumerate(AXIS_SIGN)]
        raw += [_i16(math.degrees(a) * RPY_UNITS_PER_DEG) for a in rpy]
        with self.lock:
            _IMU.pack_into(self.mem, ITEMS["gyro_x"].address, *raw)
            self.imu_updates += 1

    def set_buttons(self, mode: bool = False, start: bool = False, user: bool = False) -> None:
        """Press or release the three buttons."""
        self.set("button", int(mode) | int(start) << 1 | int(user) << 2)

    def set_voltage(self, volts: float) -> None:
        """The battery voltage [V] (0.1 V units)."""
        self.set("present_voltage", max(0, min(255, round(volts * 10.0))))

    # -- what the bus needs ---------------------------------------------------------------------

    @property
    def id(self) -> int:
        """Current ID."""
        return self.mem[3]

    @property
    def baud_code(self) -> int:
        """Baud Rate register (X-series codes)."""
        return self.mem[4]

    @property
    def baud(self) -> int:
        """Line rate [bit/s]."""
        return BAUD_RATES.get(self.mem[4], 0)

    @property
    def secondary_id(self) -> int:
        """No Secondary ID."""
        return 255

    @property
    def protocol(self) -> int:
        """Protocol 2.0 only."""
        return 2

    @property
    def firmware(self) -> int:
        """Firmware Version."""
        return self.mem[2]

    @property
    def return_delay_s(self) -> float:
        """Return Delay Time [s] (2 us units)."""
        return self.mem[5] * 2e-6

    def advance(self, now: float) -> None:
        """Nothing runs on its own: the simulation sets the IMU."""

    def touch(self, now: float) -> None:
        """A packet arrived."""

    def error_byte(self, error: int) -> int:
        """No hardware errors: the error as it is."""
        return error

    def read(self, address: int, length: int) -> tuple[int, bytes]:
        """``(error, data)`` of a Read."""
        if length == 0:
            return ErrorCode.DATA_LENGTH, b""
        if address + length > _SIZE:
            return ErrorCode.ACCESS, b""
        return ErrorCode.NONE, bytes(self.mem[address:address + length])

    def check_write(self, address: int, data: bytes) -> int:
        """The error code a write of ``data`` at ``address`` gets (nothing written)."""
        end = address + len(data)
        if not data or end > _SIZE:
            return ErrorCode.DATA_LENGTH if not data else ErrorCode.ACCESS
        k = address
        while k < end:
            found = _BY_ADDRESS.get(k)
            if found is None:
                return ErrorCode.ACCESS
            _, it = found
            if k + it.size > end:
                return ErrorCode.DATA_LENGTH
            if it.access == "R":
                return ErrorCode.ACCESS
            k += it.size
        return ErrorCode.NONE

    def write(self, address: int, data: bytes, now: float) -> int:
        """A checked write; returns the error code."""
        err = self.check_write(address, bytes(data))
        if not err:
            with self.lock:
                self.mem[address:address + len(data)] = data
            if address <= 3 < address + len(data):
                self._layout_changed()
        return err

    def receive_write(self, address: int, data: bytes, now: float) -> int:
        """Its part of a Sync / Bulk Write."""
        return self.write(address, data, now)

    def receive_read(self, address: int, length: int, now: float,
                     fast: bool = False) -> tuple[int, bytes] | None:
        """Its part of a Sync / Bulk (or Fast) Read."""
        if not self.mem[16]:
            return None
        return self.read(address, length)

    def ping_params(self) -> bytes:
        """Ping's answer: model number and firmware version."""
        return bytes((self.mem[0], self.mem[1], self.mem[2]))

    def after_reply(self, instruction: int, params: bytes, now: float) -> None:
        """Reboot (RAM to defaults, IMU kept) and Factory Reset."""
        if instruction == Instruction.REBOOT:
            imu = bytes(self.mem[32:50])
            self._defaults(eeprom=False)
            self.mem[32:50] = imu
        elif instruction == Instruction.FACTORY_RESET and len(params) == 1 \
                and params[0] in FACTORY_RESET_OPTIONS:
            keep_id, keep_baud = self.mem[3], self.mem[4]
            self._defaults(eeprom=True)
            if params[0] in (0x01, 0x02):
                self.mem[3] = keep_id
            if params[0] == 0x02:
                self.mem[4] = keep_baud
            self._layout_changed()
