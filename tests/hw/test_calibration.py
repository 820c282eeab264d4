"""Calibration on the emulator: read with torque off, offsets, refusals, Homing Offset."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hw.bus import DynamixelBus
from hw.calibration import (
    calibrated_group,
    check_offsets,
    compute_offsets,
    read_pose,
    verify,
    write_homing_offsets,
)
from hw.emulator import VirtualBus
from hw.errors import SafetyError
from hw.ports import EmulatedPortHandler
from hw.units import ServoGroup, ServoSpec

pytestmark = pytest.mark.usefixtures("no_bus_left_open")
GROUP = ServoGroup([
    ServoSpec("r_knee", 13, min_rad=-2.199, max_rad=0.314),
    ServoSpec("l_knee", 14, min_rad=-0.314, max_rad=2.199, direction=-1),
    ServoSpec("head_pan", 19, min_rad=-1.571, max_rad=1.571),
])
# Horns mounted off by a few ticks: what the servos read with the robot at its zero pose.
PRESENT = {13: 2048 + 25, 14: 2048 - 40, 19: 2048 + 7}


def _rig(present: dict[int, int]) -> tuple[VirtualBus, DynamixelBus]:
    vbus = VirtualBus(wire_model=False)
    for i, ticks in present.items():
        vbus.add_servo(i, present_position=ticks, torque_enable=1)
    return vbus, DynamixelBus(EmulatedPortHandler(vbus), torque_off_on_close=False)


def test_offsets_from_the_zero_pose_written_as_homing_offset_read_as_zero() -> None:
    """Homing Offset(20): "Present Position(132) = Actual Position + Homing Offset(20)"."""
    vbus, bus = _rig(PRESENT)
    with bus:
        present, homing = read_pose(bus, GROUP)
        assert not any(vbus.servo(i).torque for i in PRESENT)  # read with torque off
        cal = compute_offsets(GROUP, present, np.zeros(3), homing)
        np.testing.assert_allclose(cal.offset_rad * 4096 / (2 * math.pi), [25, -40, 7])
        soft = calibrated_group(GROUP, cal)
        np.testing.assert_allclose(soft.ticks_to_rad(present), 0.0, atol=1e-12)
        written = write_homing_offsets(bus, GROUP, cal)
        assert written.tolist() == [-25, 40, -7]
        assert [vbus.servo(i).get("present_position") for i in PRESENT] == [2048] * 3
        verify(bus, GROUP, np.zeros(3))
        present2, homing2 = read_pose(bus, GROUP)
        again = compute_offsets(GROUP, present2, np.zeros(3), homing2)
        np.testing.assert_allclose(again.offset_rad, 0.0, atol=1e-12)
        assert write_homing_offsets(bus, GROUP, again).tolist() == [-25, 40, -7]  # idempotent


def test_an_offset_that_moves_a_range_outside_the_servo_is_refused() -> None:
    vbus, bus = _rig({13: 2048 + 25, 14: 2048 - 40, 19: 2048 + 1100})
    with bus:
        cal = compute_offsets(GROUP, read_pose(bus, GROUP)[0], np.zeros(3))
        with pytest.raises(SafetyError, match=r"calibration refused.*joint head_pan \(id 19\)"):
            check_offsets(GROUP, cal)
        with pytest.raises(SafetyError, match="calibration refused"):
            write_homing_offsets(bus, GROUP, cal)
        assert vbus.servo(13).get("homing_offset") == 0  # nothing written


def test_a_homing_offset_beyond_1024_is_refused_and_a_bad_pose_fails_verification() -> None:
    """Homing Offset(20): "In case of the Position Control Mode ... any invalid Homing
    Offset(20) values will be ignored (valid range : -1,024 ~ 1,024)"."""
    group = ServoGroup([ServoSpec("j", 1, min_rad=-0.2, max_rad=0.2)])
    vbus, bus = _rig({1: 2048 + 1500})
    with bus:
        cal = compute_offsets(group, read_pose(bus, group)[0], [0.0])
        with pytest.raises(SafetyError, match="Homing Offset of -1500 ticks"):
            write_homing_offsets(bus, group, cal)
        with pytest.raises(SafetyError, match=r"joint j \(id 1\) reads \+2.30"):
            verify(bus, group, [0.0])
    with pytest.raises(SafetyError, match="expected 1 values"):
        compute_offsets(group, [1, 2], [0.0])
