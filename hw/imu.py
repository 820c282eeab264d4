"""Reading the OP3's IMU through its sub-controller (OpenCR, ID 200) on the Dynamixel bus.

:class:`ImuReader` reads the sub-controller's gyro, accelerometer and orientation items
(addresses 31-49, :mod:`hw.opencr` for the table, scales and axes) in one Read and returns
an :class:`ImuSample` in the robot's body frame (x forward, y left, z up), SI units. The
streamer calls it once per cycle when given one (:class:`~hw.streamer.Streamer`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hw.bus import DynamixelBus
from hw.errors import ServoError
from hw.opencr import ITEMS, MODEL_NUMBER, OPENCR_ID, imu_from_registers

__all__ = ["ImuReader", "ImuSample"]

_FIRST = ITEMS["present_voltage"].address
_GYRO = ITEMS["gyro_x"].address
_LENGTH = ITEMS["yaw"].address + ITEMS["yaw"].size - _FIRST


@dataclass(frozen=True)
class ImuSample:
    """One IMU reading, body frame.

    Attributes:
        gyro_rad_s: angular velocity [rad/s], shape (3,).
        accel_m_s2: specific force [m/s^2], shape (3,) (about (0, 0, 9.81) at rest).
        rpy_rad: roll, pitch, yaw [rad], shape (3,).
        voltage_v: battery voltage [V].
    """

    gyro_rad_s: NDArray[np.float64]
    accel_m_s2: NDArray[np.float64]
    rpy_rad: NDArray[np.float64]
    voltage_v: float

    @property
    def tilt_rad(self) -> float:
        """Angle [rad] between the body's z axis and the vertical (from roll and pitch).

        With ``R = Rz(yaw) Ry(pitch) Rx(roll)`` the body z axis's vertical component is
        ``cos(pitch) cos(roll)``.
        """
        c = float(np.cos(self.rpy_rad[0]) * np.cos(self.rpy_rad[1]))
        return float(np.arccos(min(1.0, max(-1.0, c))))


class ImuReader:
    """Reads the IMU of the sub-controller at ``servo_id`` on ``bus``.

    Args:
        bus: an open bus.
        servo_id: the sub-controller's ID (200 on the OP3).
        check_model: ping it first and refuse another model number.

    Raises:
        ServoError: the device at ``servo_id`` is not the sub-controller.
        BusTimeoutError: it does not answer.
    """

    def __init__(self, bus: DynamixelBus, servo_id: int = OPENCR_ID, *, check_model: bool = True):
        self.bus, self.servo_id = bus, int(servo_id)
        if check_model:
            info = bus.ping(self.servo_id)
            if info.model_number != MODEL_NUMBER:
                raise ServoError(f"ID {self.servo_id} on {bus.name} answers model "
                                 f"{info.model_number}, not the sub-controller "
                                 f"({MODEL_NUMBER})", self.servo_id)

    def read(self) -> ImuSample:
        """One reading (one Read instruction of 19 bytes)."""
        raw = self.bus.read_block(self.servo_id, _FIRST, _LENGTH)
        gyro, acc, rpy = imu_from_registers(raw[_GYRO - _FIRST:])
        return ImuSample(np.array(gyro), np.array(acc), np.array(rpy), raw[0] * 0.1)
