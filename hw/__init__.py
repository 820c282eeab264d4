"""Dynamixel Protocol 2.0 side of fpca-robot.

Codec (Protocol 2.0, and 1.0 as far as a servo switched to it speaks it), control tables,
the servo emulator (memory, instructions, motion, heat and supply, register frame), the
OP3 sub-controller with its IMU, ports, the bus over ``dynamixel_sdk``, units and safety,
the fixed-rate streamer, the IMU reader and calibration.

This package knows nothing of :mod:`fpca_robot` or :mod:`sim`: it takes arrays, names and
servo specifications.
"""

from hw.errors import BusError

__all__ = ["BusError"]
