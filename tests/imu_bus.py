"""An emulated bus with a group's servos and the OP3 sub-controller (its IMU), for tests."""

from __future__ import annotations

from hw.emulator import VirtualBus
from hw.opencr import OpenCrEmulator
from hw.units import ServoGroup


def imu_bus(group: ServoGroup, rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
            ) -> tuple[VirtualBus, OpenCrEmulator]:
    """Factory-default servos of ``group`` and an OpenCR at rest, torso at ``rpy`` [rad]."""
    vbus = VirtualBus()
    for spec in group.specs:
        vbus.add_servo(spec.servo_id)
    board = OpenCrEmulator()
    vbus.add_device(board)
    board.set_imu((0.0, 0.0, 0.0), (0.0, 0.0, 9.80665), rpy)
    return vbus, board
