"""A stream that reads the IMU stops as ``fallen`` when the torso tilts past the limit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from imu_bus import imu_bus

from hw.bus import DynamixelBus
from hw.emulator import VirtualBus
from hw.errors import SafetyError
from hw.imu import ImuReader, ImuSample
from hw.opencr import OpenCrEmulator
from hw.ports import EmulatedPortHandler
from hw.streamer import StopReason, StreamConfig, Streamer, StreamStats
from hw.units import ServoGroup, ServoSpec

GROUP = ServoGroup([
    ServoSpec("r_knee", 11, min_rad=-2.3, max_rad=0.1, max_velocity_rad_s=3.0),
    ServoSpec("l_knee", 12, min_rad=-0.1, max_rad=2.3, max_velocity_rad_s=3.0),
])
pytestmark = pytest.mark.usefixtures("no_bus_left_open")



def _stream(vbus: VirtualBus, board: OpenCrEmulator, tip_at: int, rpy: tuple[float, ...],
            max_tilt_deg: float | None = 45.0) -> StreamStats:
    """A 1 s wave of the knees; at cycle ``tip_at`` the IMU reads ``rpy`` [rad]."""
    t = np.linspace(0.0, 1.0, 101)
    q = np.stack([-0.3 * np.sin(np.pi * t), 0.3 * np.sin(np.pi * t)], axis=1)

    def tip(k: int) -> None:
        if k == tip_at:
            board.set_imu((0.0, 0.0, 0.0), (0.0, 0.0, 9.80665), rpy)

    with DynamixelBus(EmulatedPortHandler(vbus), torque_off_on_close=False) as bus:
        streamer = Streamer(bus, GROUP, config=StreamConfig(max_tilt_deg=max_tilt_deg),
                            clock=vbus.now, sleep=vbus.advance, imu=ImuReader(bus),
                            on_cycle=tip, handle_signals=False)
        return streamer.run(t, q)


def test_tilt_of_a_reading_combines_roll_and_pitch() -> None:
    sample = ImuSample(np.zeros(3), np.zeros(3), np.array([math.radians(30.0),
                                                           math.radians(40.0), 2.0]), 12.0)
    expected = math.degrees(math.acos(math.cos(math.radians(30)) * math.cos(math.radians(40))))
    assert math.degrees(sample.tilt_rad) == pytest.approx(expected)
    assert ImuSample(np.zeros(3), np.zeros(3), np.array([0.0, 0.0, 3.0]), 12.0).tilt_rad == 0.0


def test_a_fall_stops_the_stream_with_torque_off_at_once() -> None:
    vbus, board = imu_bus(GROUP)
    stats = _stream(vbus, board, tip_at=80, rpy=(0.0, math.radians(60.0), 0.0))
    assert stats.stopped_reason is StopReason.FALLEN and str(stats.stopped_reason) == "fallen"
    assert not stats.stopped_reason.clean
    assert "torso tilt 60.0 deg" in stats.stop_detail and "45 deg" in stats.stop_detail
    assert "ID 200" in stats.stop_detail
    assert stats.final_torque == "off"
    assert stats.max_tilt_deg == pytest.approx(60.0, abs=0.05)
    # stopped in the cycle that read the tilt: no further goals, no stop ramp
    assert stats.cycles == 81
    for spec in GROUP.specs:
        servo = vbus.servos[spec.servo_id]
        assert not servo.torque
        assert len(vbus.goal_history(spec.servo_id)) <= stats.cycles + 1


def test_a_tilt_inside_the_limit_or_no_limit_completes() -> None:
    vbus, board = imu_bus(GROUP)
    stats = _stream(vbus, board, tip_at=50, rpy=(math.radians(20.0), math.radians(20.0), 0.0))
    assert stats.stopped_reason == "completed"
    assert stats.max_tilt_deg == pytest.approx(28.0, abs=0.3)
    vbus, board = imu_bus(GROUP)
    stats = _stream(vbus, board, tip_at=50, rpy=(0.0, math.radians(80.0), 0.0),
                    max_tilt_deg=None)
    assert stats.stopped_reason == "completed" and stats.max_tilt_deg > 79.0


@pytest.mark.parametrize("bad", [0.0, -5.0, 181.0, math.nan])
def test_bad_tilt_limits_are_refused(bad: float) -> None:
    with pytest.raises(SafetyError, match="max_tilt_deg"):
        StreamConfig(max_tilt_deg=bad)
