"""The fixed-rate streamer over the emulator, on the emulator's clock (fast, deterministic).

Every scenario ends with the same check on the emulator's record of every Goal Position
written: none outside the joint's limits, no step above its velocity limit.
"""

from __future__ import annotations

import json
import math
import os
import signal
from collections.abc import Callable

import numpy as np
import pytest

from hw.bus import DynamixelBus
from hw.emulator import VirtualBus
from hw.errors import SafetyError
from hw.ports import EmulatedPortHandler
from hw.streamer import (
    StopReason,
    StreamConfig,
    Streamer,
    StreamStats,
    TorqueState,
    minimum_jerk,
)
from hw.units import ServoGroup, ServoSpec

V_MAX = 3.854
PERIOD = 1.0 / 125.0
GROUP = ServoGroup([
    ServoSpec("r_hip_pitch", 11, min_rad=-1.257, max_rad=1.257, max_velocity_rad_s=V_MAX),
    ServoSpec("l_hip_pitch", 12, min_rad=-1.257, max_rad=1.257, max_velocity_rad_s=V_MAX),
    ServoSpec("r_knee", 13, min_rad=-2.199, max_rad=0.314, max_velocity_rad_s=V_MAX),
    ServoSpec("l_knee", 14, min_rad=-0.314, max_rad=2.199, max_velocity_rad_s=V_MAX,
              direction=-1, offset_rad=0.03),
    ServoSpec("head_pan", 19, min_rad=-1.571, max_rad=1.571, max_velocity_rad_s=1.5),
])
pytestmark = pytest.mark.usefixtures("no_bus_left_open")


def _trajectory(duration: float = 1.5, freq: float = 0.8) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, duration, int(duration * 100) + 1)
    centre = (GROUP.min_rad + GROUP.max_rad) / 2
    amp = np.minimum(0.6, 0.4 * (GROUP.max_rad - GROUP.min_rad))
    amp = np.minimum(amp, 0.8 * GROUP.max_velocity_rad_s / (2 * math.pi * freq))
    q = centre + amp * np.sin(2 * math.pi * freq * t)[:, None]
    return t, q


def _virtual(**registers: int) -> VirtualBus:
    vbus = VirtualBus()
    for spec in GROUP.specs:
        vbus.add_servo(spec.servo_id, **registers)
    return vbus


def _run(vbus: VirtualBus, t: np.ndarray, q: np.ndarray, *,
         on_cycle: Callable[[int], None] | None = None,
         sleep: Callable[[float], None] | None = None, **config: object) -> StreamStats:
    with DynamixelBus(EmulatedPortHandler(vbus), torque_off_on_close=False) as bus:
        streamer = Streamer(bus, GROUP, config=StreamConfig(**config),  # type: ignore[arg-type]
                            clock=vbus.now, sleep=sleep or vbus.advance, on_cycle=on_cycle)
        return streamer.run(t, q)


def _assert_goal_record_safe(vbus: VirtualBus, initial: dict[int, int]) -> None:
    for j, spec in enumerate(GROUP.specs):
        ticks = [initial[spec.servo_id]] + [g for _, g in vbus.goal_history(spec.servo_id)]
        assert len(ticks) > 1, f"{spec.name}: no goal written"
        a = np.array(ticks[1:])
        assert a.min() >= GROUP.min_ticks[j] and a.max() <= GROUP.max_ticks[j], spec.name
        step = spec.max_step_ticks(PERIOD)
        assert np.abs(np.diff(ticks)).max() <= step, spec.name
        assert step * PERIOD < spec.max_velocity_rad_s * PERIOD * 4096 / (2 * math.pi) + 1e-9


def _present(vbus: VirtualBus) -> dict[int, int]:
    return {s.servo_id: vbus.servo(s.servo_id).get("present_position") for s in GROUP.specs}


@pytest.mark.parametrize("loops", [1, 2])
def test_a_completed_stream_keeps_rate_and_limits(
        loops: int, stream_issue_keys: tuple[str, ...]) -> None:
    vbus = _virtual()
    initial = _present(vbus)
    t, q = _trajectory()
    stats = _run(vbus, t, q, loops=loops)
    assert stats.stopped_reason is StopReason.COMPLETED, stats.stop_detail
    expected = math.floor((stats.start_duration_s + loops * 1.5) / PERIOD + 1e-6) + 1
    assert stats.cycles == expected
    assert stats.rate_hz_achieved == pytest.approx(125.0, rel=1e-6)
    assert stats.overruns == 0 and stats.read_failures == 0
    assert stats.limit_violations_sent == 0 and stats.limited_position == 0
    assert 0 < stats.max_goal_step_ticks <= max(GROUP.max_step_ticks(PERIOD))
    assert stats.final_torque is TorqueState.HOLDING and stats.read_mode == "fast_sync_read"
    assert all(vbus.servo(i).torque for i in GROUP.ids)
    assert all(vbus.servo(i).get("bus_watchdog") == 0 for i in GROUP.ids)
    assert all(vbus.servo(i).get("return_delay_time") == 0 for i in GROUP.ids)
    assert set(stream_issue_keys) <= set(stats.to_dict())
    vbus.advance(0.5)
    final = GROUP.ticks_to_rad(np.array([_present(vbus)[i] for i in GROUP.ids]))
    assert np.abs(final - q[-1]).max() < 0.05
    _assert_goal_record_safe(vbus, initial)


def test_safe_start_is_minimum_jerk_and_speed_capped() -> None:
    vbus = _virtual()
    vbus.servo(11).set("present_position", 2048 - 700)  # ~1.07 rad from the first frame
    initial = _present(vbus)
    t, q = _trajectory()
    stats = _run(vbus, t, q, start_speed_fraction=0.5)
    assert stats.stopped_reason is StopReason.COMPLETED
    delta = abs(q[0, 0] - GROUP.ticks_to_rad(np.array([1348, 0, 0, 0, 0]))[0])
    assert stats.start_duration_s == pytest.approx(1.875 * delta / (0.5 * V_MAX))
    assert stats.limited_step == 0
    goals = np.array([g for _, g in vbus.goal_history(11)])
    n_start = int(stats.start_duration_s / PERIOD)
    assert np.abs(np.diff(goals[:n_start])).max() <= 0.5 * V_MAX * PERIOD * 652 + 1
    assert minimum_jerk(0.5) == pytest.approx(0.5) and minimum_jerk(2.0) == 1.0
    _assert_goal_record_safe(vbus, initial)


def test_frames_beyond_limits_are_clamped_and_counted() -> None:
    vbus = _virtual()
    initial = _present(vbus)
    t, q = _trajectory()
    q[:, 2] = 0.6 + 0.3 * np.sin(np.linspace(0, 6, t.size))  # r_knee max is 0.314
    q[40:60, 4] = 5.0  # head_pan jumps far beyond its limit and speed
    stats = _run(vbus, t, q)
    assert stats.stopped_reason is StopReason.COMPLETED
    assert stats.limited_position > 0 and stats.limited_step > 0
    assert stats.limit_violations_sent == 0
    _assert_goal_record_safe(vbus, initial)


def test_lost_replies_are_counted_and_ridden_over() -> None:
    vbus = _virtual()
    vbus.faults.drop_probability = 0.02
    initial = _present(vbus)
    stats = _run(vbus, *_trajectory(), max_read_failures=10)
    assert stats.stopped_reason is StopReason.COMPLETED
    assert stats.read_failures > 0
    _assert_goal_record_safe(vbus, initial)


def test_a_servo_that_disappears_stops_the_stream_and_torque_goes_off() -> None:
    vbus = _virtual()
    initial = _present(vbus)

    def unplug(k: int) -> None:
        if k == 100:
            vbus.faults.missing_ids.add(13)

    stats = _run(vbus, *_trajectory(), on_cycle=unplug, max_read_failures=4)
    assert stats.stopped_reason is StopReason.READ_FAILURES
    assert "4 reads in a row failed" in stats.stop_detail
    assert "servo ids 13 do not answer" in stats.stop_detail
    assert stats.read_failures == 4 and stats.cycles == 104
    assert stats.final_torque is TorqueState.OFF
    assert not any(vbus.servo(i).torque for i in GROUP.ids if i != 13)
    _assert_goal_record_safe(vbus, initial)


def test_an_overload_shutdown_stops_the_stream_naming_the_servo() -> None:
    vbus = _virtual()
    initial = _present(vbus)

    def overload(k: int) -> None:
        if k == 90:
            vbus.servo(14).inject_overload()

    stats = _run(vbus, *_trajectory(), on_cycle=overload)
    assert stats.stopped_reason is StopReason.OVERLOAD
    assert (stats.stopped_servo, stats.stopped_joint) == (14, "l_knee")
    assert stats.stop_detail.startswith("servo 14 (l_knee) overload (Hardware Error Status "
                                        "0x20, on ")
    assert stats.final_torque is TorqueState.OFF
    assert not any(vbus.servo(i).torque for i in GROUP.ids)
    _assert_goal_record_safe(vbus, initial)


def test_a_vanished_port_leaves_the_servos_to_their_watchdog() -> None:
    vbus = _virtual()
    initial = _present(vbus)

    def unplug(k: int) -> None:
        if k == 120:
            vbus.faults.vanished = True

    stats = _run(vbus, *_trajectory(), on_cycle=unplug, watchdog_20ms=5)
    assert stats.stopped_reason is StopReason.PORT_LOST and "vanished" in stats.stop_detail
    assert stats.final_torque is TorqueState.UNKNOWN_PORT_LOST
    vbus.advance(0.2)
    before = _present(vbus)
    vbus.advance(0.5)
    assert _present(vbus) == before  # stopped by themselves
    assert all(vbus.servo(i).get("bus_watchdog") == -1 for i in GROUP.ids)  # tripped
    _assert_goal_record_safe(vbus, initial)


@pytest.mark.parametrize("signum, reason", [(signal.SIGINT, StopReason.INTERRUPTED),
                                            (signal.SIGTERM, StopReason.TERMINATED)])
def test_ctrl_c_and_sigterm_ramp_to_a_hold(signum: int, reason: StopReason) -> None:
    vbus = _virtual()
    initial = _present(vbus)

    def interrupt(k: int) -> None:
        if k == 110:
            os.kill(os.getpid(), signum)

    stats = _run(vbus, *_trajectory(), on_cycle=interrupt)
    assert stats.stopped_reason is reason and stats.cycles == 110
    assert stats.final_torque is TorqueState.HOLDING
    assert all(vbus.servo(i).torque for i in GROUP.ids)
    goals = np.array([g for _, g in vbus.goal_history(11)])
    ramp = np.abs(np.diff(goals[-31:]))
    assert ramp[-1] == 0 and ramp[-5:].max() <= max(1, ramp[:5].max())
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    _assert_goal_record_safe(vbus, initial)


def test_keyboard_interrupt_without_handlers_still_stops_safely() -> None:
    vbus = _virtual()
    initial = _present(vbus)

    def interrupt(k: int) -> None:
        if k == 70:
            raise KeyboardInterrupt

    with DynamixelBus(EmulatedPortHandler(vbus), torque_off_on_close=False) as bus:
        streamer = Streamer(bus, GROUP, config=StreamConfig(on_stop="torque_off"),
                            clock=vbus.now, sleep=vbus.advance, on_cycle=interrupt,
                            handle_signals=False)
        stats = streamer.run(*_trajectory())
    assert stats.stopped_reason is StopReason.INTERRUPTED and stats.final_torque is TorqueState.OFF
    assert not any(vbus.servo(i).torque for i in GROUP.ids)
    _assert_goal_record_safe(vbus, initial)


def test_tracking_error_stops_the_stream() -> None:
    vbus = _virtual()
    initial = _present(vbus)

    def jam(k: int) -> None:
        if k == 80:
            vbus.servo(12).set("torque_enable", 0)  # the joint no longer follows

    stats = _run(vbus, *_trajectory(), on_cycle=jam, max_tracking_error_rad=0.2)
    assert stats.stopped_reason is StopReason.TRACKING_ERROR
    assert "joint l_hip_pitch (id 12): tracking error" in stats.stop_detail
    assert stats.final_torque is TorqueState.OFF
    _assert_goal_record_safe(vbus, initial)


def test_absolute_deadlines_do_not_drift() -> None:
    vbus = _virtual()

    def late_sleep(dt: float) -> None:
        vbus.advance(dt + 0.0013)  # every wake-up 1.3 ms late

    stats = _run(vbus, *_trajectory(), sleep=late_sleep)
    assert stats.stopped_reason is StopReason.COMPLETED
    # A relative sleep would run at 1 / 9.3 ms = 107.5 Hz; absolute deadlines keep 125 Hz.
    assert stats.rate_hz_achieved == pytest.approx(125.0, rel=1e-3)
    assert stats.period_jitter_us_p50 < 1.0
    assert stats.lateness_us_max == pytest.approx(1300.0, abs=1.0)
    assert stats.overruns == 0


def test_a_stall_counts_an_overrun_and_skips_missed_deadlines() -> None:
    vbus = _virtual()
    initial = _present(vbus)

    def stall(k: int) -> None:
        if k == 100:
            vbus.advance(0.050)

    stats = _run(vbus, *_trajectory(), on_cycle=stall)
    assert stats.stopped_reason is StopReason.COMPLETED
    assert stats.overruns == 1 and stats.skipped_cycles == 5
    assert stats.period_jitter_us_max > 40_000
    assert stats.limit_violations_sent == 0
    _assert_goal_record_safe(vbus, initial)


def test_bad_trajectories_and_poses_are_refused_before_torque_on() -> None:
    t, q = _trajectory()
    cases = [(t[:1], q[:1], "T >= 2"), (t, q[:, :3], "expected shape"),
             (t[::-1], q, "strictly increasing")]
    nan_q = q.copy()
    nan_q[7, 3] = np.nan
    cases.append((t, nan_q, r"joint l_knee \(id 14\) is nan at frame 7"))
    for tt, qq, match in cases:
        vbus = _virtual()
        with pytest.raises(SafetyError, match=match):
            _run(vbus, tt, qq)
        assert not any(vbus.servo(i).torque for i in GROUP.ids)
    vbus = _virtual()
    vbus.servo(19).set("present_position", 2048 + 1500)  # 2.3 rad: beyond head_pan's limit
    with pytest.raises(SafetyError, match=r"joint head_pan \(id 19\): present position"):
        _run(vbus, t, q)
    assert not any(vbus.servo(i).torque for i in GROUP.ids)
    assert vbus.servo(19).get("bus_watchdog") == 0


@pytest.mark.parametrize("kw, match", [
    (dict(rate_hz=0.0), "rate_hz 0.0 must be in"), (dict(loops=0), "loops 0"),
    (dict(on_stop="drop"), "on_stop 'drop'"), (dict(watchdog_20ms=0), "watchdog_20ms 0"),
    (dict(return_delay_us=3), "return_delay_us 3 must be even"),
    (dict(start_speed_fraction=1.5), "start_speed_fraction 1.5"),
])
def test_stream_settings_are_validated(kw: dict[str, object], match: str) -> None:
    with pytest.raises(SafetyError, match=match):
        StreamConfig(**kw)  # type: ignore[arg-type]


def test_an_unexpected_error_switches_torque_off_and_propagates() -> None:
    vbus = _virtual()

    def boom(k: int) -> None:
        if k == 50:
            raise RuntimeError("bug in a callback")

    with pytest.raises(RuntimeError, match="bug in a callback"):
        _run(vbus, *_trajectory(), on_cycle=boom)
    assert not any(vbus.servo(i).torque for i in GROUP.ids)


def test_bus_time_per_cycle_is_the_wire_time_on_the_emulated_clock() -> None:
    vbus = VirtualBus(wire_model=True)
    for spec in GROUP.specs:
        vbus.add_servo(spec.servo_id, return_delay_time=0)
    stats = _run(vbus, *_trajectory(duration=0.5))
    assert stats.stopped_reason is StopReason.COMPLETED
    n = len(GROUP)
    wire_bytes = (14 + 5 * n) + (14 + n) + (11 + 8 * n - 3)  # sync write, fast read, reply
    assert stats.bus_time_us_mean == pytest.approx(wire_bytes * 10 / 2e6 * 1e6, rel=0.05)


def test_a_stalled_servo_overheats_and_the_stream_stops_naming_it() -> None:
    """A servo held against a load heats (stall current) past its Temperature Limit: the
    firmware's Overheating shutdown, seen as the Alert bit, stops the stream."""
    vbus = _virtual()
    initial = _present(vbus)
    vbus.servo(13).set("present_temperature", 79)

    def stall(k: int) -> None:
        if k == 10:
            vbus.servo(13).stall()

    stats = _run(vbus, *_trajectory(3.0), on_cycle=stall, max_tracking_error_rad=3.0)
    assert stats.stopped_reason is StopReason.OVERHEATING
    assert (stats.stopped_servo, stats.stopped_joint) == (13, "r_knee")
    assert stats.stop_detail.startswith("servo 13 (r_knee) overheating, ")
    assert " limit 80 C" in stats.stop_detail and "Status 0x04" in stats.stop_detail
    assert stats.stop_detail.endswith("; torque off until it is rebooted")
    assert stats.final_torque is TorqueState.OFF
    assert vbus.servo(13).get("hardware_error_status") == 0x04
    assert vbus.servo(13).get("present_temperature") >= 80
    assert not any(vbus.servo(i).torque for i in GROUP.ids)
    _assert_goal_record_safe(vbus, initial)


def test_a_voltage_limit_error_stops_the_stream_though_the_servo_keeps_torque() -> None:
    """Input Voltage Error is not in the default Shutdown (52): the servo keeps its torque
    but reports the Alert bit; the stream stops anyway and switches torque off."""
    vbus = _virtual()

    def brown_out(k: int) -> None:
        if k == 20:
            vbus.servo(12).set_input_voltage(9.0)  # below Min Voltage Limit 9.5 V

    stats = _run(vbus, *_trajectory(), on_cycle=brown_out)
    assert stats.stopped_reason is StopReason.INPUT_VOLTAGE
    assert (stats.stopped_servo, stats.stopped_joint) == (12, "l_hip_pitch")
    assert "servo 12 (l_hip_pitch) input voltage 9.0 V outside 9.5-16.0 V" in stats.stop_detail
    assert "keeps its torque" in stats.stop_detail
    assert stats.final_torque is TorqueState.OFF and not vbus.servo(12).torque


def test_stop_reasons_and_torque_states_keep_their_json_values() -> None:
    """The enums are str-valued: the stats JSON, f-strings and comparisons see the values."""
    stats = StreamStats(rate_hz_target=125.0, stopped_reason=StopReason.HARDWARE_ERROR,
                        final_torque=TorqueState.OFF)
    report = json.loads(json.dumps(stats.to_dict()))
    assert report["stopped_reason"] == "hardware_error" and report["final_torque"] == "off"
    assert type(stats.to_dict()["stopped_reason"]) is str
    assert f"{StopReason.PORT_LOST}: torque {TorqueState.HOLDING}" == \
        "port_lost: torque on (holding)"
    assert StreamStats(rate_hz_target=1.0).to_dict()["stopped_reason"] == ""
    assert [r.value for r in StopReason if r.clean] == ["completed", "interrupted", "terminated",
                                                       "stop_command", "duration", "imu_lost"]
    assert TorqueState.HOLDING.on and not TorqueState.UNKNOWN.on
    assert StopReason("terminated").interruption and not StopReason.SAFETY.interruption
    assert StopReason.for_hardware_status(0x24) is StopReason.OVERHEATING  # the worse bit
    assert StopReason.for_hardware_status(0x21) is StopReason.OVERLOAD
    assert StopReason.for_hardware_status(0x10) is StopReason.ELECTRICAL_SHOCK
    assert StopReason.for_hardware_status(0x08) is StopReason.MOTOR_ENCODER
    assert StopReason.for_hardware_status(None) is StopReason.HARDWARE_ERROR
    assert StopReason.for_hardware_status(0x40) is StopReason.HARDWARE_ERROR
    assert all(r.hardware and not r.clean for r in StopReason if r.value in (
        "overheating", "overload", "input_voltage", "electrical_shock", "motor_encoder"))
    assert report["stopped_servo"] is None and report["stopped_joint"] == ""


def test_request_stop_takes_only_stop_reasons() -> None:
    with DynamixelBus(EmulatedPortHandler(_virtual()), torque_off_on_close=False) as bus:
        streamer = Streamer(bus, GROUP, handle_signals=False)
        streamer.request_stop("terminated")
        assert streamer._stop_request is StopReason.TERMINATED
        with pytest.raises(ValueError):
            streamer.request_stop("tired")
