"""The streamer's goal correction (a closed-loop controller) and its stop on a lost IMU."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from imu_bus import imu_bus

from hw.bus import DynamixelBus
from hw.emulator import VirtualBus
from hw.imu import ImuReader, ImuSample
from hw.ports import EmulatedPortHandler
from hw.streamer import GoalCorrection, StreamConfig, Streamer, StreamStats
from hw.units import ServoGroup, ServoSpec

PERIOD = 1.0 / 125.0
GROUP = ServoGroup([
    ServoSpec("r_ank_pitch", 15, min_rad=-1.2, max_rad=1.2, max_velocity_rad_s=3.0),
    ServoSpec("l_ank_pitch", 16, min_rad=-1.2, max_rad=1.2, max_velocity_rad_s=3.0),
])
pytestmark = pytest.mark.usefixtures("no_bus_left_open")



def _stream(vbus: VirtualBus, correct: GoalCorrection,
            on_cycle: Callable[[int], None] | None = None) -> StreamStats:
    t = np.linspace(0.0, 1.0, 101)
    q = np.zeros((t.size, 2))
    with DynamixelBus(EmulatedPortHandler(vbus), torque_off_on_close=False) as bus:
        streamer = Streamer(bus, GROUP, config=StreamConfig(), clock=vbus.now,
                            sleep=vbus.advance, imu=ImuReader(bus),
                            correct=correct, imu_required=True, on_cycle=on_cycle,
                            handle_signals=False)
        return streamer.run(t, q)


def test_corrections_from_the_imu_pass_the_guard() -> None:
    vbus, _ = imu_bus(GROUP, (0.0, 0.2, 0.0))
    seen: list[tuple[float | None, float | None]] = []

    def correct(t: float | None, goal: np.ndarray, imu: ImuSample | None) -> np.ndarray:
        seen.append((t, None if imu is None else float(imu.rpy_rad[1])))
        # a big correction: the guard must still cap every step at the speed limit
        return goal + (10.0 * imu.rpy_rad[1] if imu is not None else 0.0)

    stats = _stream(vbus, correct)
    assert stats.stopped_reason == "completed"
    assert seen[0][1] is None and seen[-1][1] == pytest.approx(0.2, abs=1e-4)
    assert any(t is None for t, _ in seen) and seen[-1][0] == pytest.approx(1.0, abs=PERIOD)
    assert stats.limit_violations_sent == 0 and stats.limited_step > 0
    for j, spec in enumerate(GROUP.specs):
        ticks = np.array([g for _, g in vbus.goal_history(spec.servo_id)])
        assert ticks.max() == GROUP.max_ticks[j]  # the correction reached the limit
        assert np.abs(np.diff(ticks)).max() <= spec.max_step_ticks(PERIOD)


def test_a_lost_imu_stops_with_imu_lost_and_holds() -> None:
    vbus, board = imu_bus(GROUP, (0.0, 0.2, 0.0))

    def unplug(k: int) -> None:
        if k == 60:
            vbus.remove_servo(board.id)

    stats = _stream(vbus, lambda t, goal, imu: goal, unplug)
    assert stats.stopped_reason == "imu_lost"
    assert "5 IMU reads in a row failed (ID 200)" in stats.stop_detail
    assert stats.imu_failures == 5 and stats.final_torque == "on (holding)"
