"""Cadence steering: ``cadence=F`` scales the phase rate, blended, inside the joint limits
(emulated bus, emulated clock)."""

from __future__ import annotations

import numpy as np
import pytest
from live_model import live_model

from fpca_robot.live.commands import CommandError, parse_command
from fpca_robot.live.session import prepare_commands, run_live
from fpca_robot.live.synth import LiveSynth
from hw.bus import DynamixelBus
from hw.emulator import VirtualBus
from hw.ports import EmulatedPortHandler
from hw.streamer import StreamConfig, Streamer
from hw.units import ServoGroup

MODEL, ROBOT = live_model()
RATE = 125.0
IDX = [ROBOT.index(n) for n in MODEL.joint_names]


def _synth(speed_scale: float = 1.0) -> LiveSynth:
    lo, hi = ROBOT.position_limits()
    return LiveSynth(MODEL, lo[IDX], hi[IDX], speed_scale * ROBOT.velocity_limits()[IDX])


def test_cadence_commands_parse_within_their_range() -> None:
    c = parse_command("2 cadence=1.25")
    assert c is not None and c.kind == "cadence" and c.cadence == 1.25 and c.t_s == 2.0
    for bad, words in (("1 cadence=3", r"outside \[0.7, 1.4\]"),
                       ("1 cadence=fast", "not a number"), ("1 cadence=0.5", "outside")):
        with pytest.raises(CommandError, match=words):
            parse_command(bad, "cmds line 2")


@pytest.mark.parametrize("speed_scale", [1.0, 0.33], ids=["limits", "tight_limits"])
def test_cadence_scales_the_phase_rate_blended_and_inside_the_limits(speed_scale: float
                                                                      ) -> None:
    """With tight velocity limits (a third of the servos') the faster pace needs smaller
    coefficients: the limit QP shrinks them and every joint stays inside its limit."""
    synth = _synth(speed_scale)
    sd = MODEL.stddevs
    script = f"2 cadence=1.4\n6 cadence=0.7\n8.5 coef={2 * sd[0]},{-sd[1]}\n11 cadence=1\n"
    prepare_commands(synth, [c for c in (parse_command(x) for x in script.splitlines())
                             if c is not None])
    goals: list[np.ndarray] = []
    phases: list[float] = []
    inner = synth.goal

    def goal(u: float) -> np.ndarray:
        q = inner(u)
        goals.append(q.copy())
        phases.append(synth.last_phase)
        return q

    synth.goal = goal  # type: ignore[method-assign]
    group = ServoGroup({s.name: s for s in ROBOT.servo_specs()}[n] for n in MODEL.joint_names)
    standing = group.rad_to_ticks(np.clip(ROBOT.standing_q()[IDX], group.min_rad,
                                          group.max_rad))
    vbus = VirtualBus(baud=2_000_000, wire_model=True)
    for spec, ticks in zip(group.specs, standing.tolist(), strict=True):
        vbus.add_servo(spec.servo_id, spec.model, present_position=int(ticks),
                       return_delay_time=0)
    with DynamixelBus(EmulatedPortHandler(vbus), torque_off_on_close=False) as bus:
        streamer = Streamer(bus, group, config=StreamConfig(rate_hz=RATE), clock=vbus.now,
                            sleep=vbus.advance, handle_signals=False)
        report = run_live(streamer, synth, 14.0)
    assert report["stopped_reason"] == "duration"
    cmds = report["commands"]
    assert [c["cadence"] for c in cmds] == [1.4, 0.7, 0.7, 1.0]
    # Each change is reached within one gait cycle at the faster of the two paces.
    for c, before in zip(cmds, [1.0, 1.4, 0.7, 0.7], strict=True):
        assert c["applied_t_s"] - c["t_s"] < 1.0 / RATE + 1e-9
        assert c["reached_t_s"] - c["t_s"] <= synth.cycle_s / max(c["cadence"], before) + 1e-9
    # The phase rate follows the cadence: F / cycle_s once a blend is over.
    u = np.arange(len(phases)) / RATE
    rate = np.diff(np.unwrap(np.array(phases) * 2 * np.pi)) / (2 * np.pi) * RATE * synth.cycle_s
    for lo, hi, pace in ((0.0, 2.0, 1.0), (3.0, 6.0, 1.4), (7.0, 8.5, 0.7), (12.0, 14.0, 1.0)):
        sel = (u[1:] > lo) & (u[1:] < hi)
        assert np.allclose(rate[sel], pace, atol=1e-6)
    assert np.all(rate > 0.7 - 1e-9) and np.all(rate < 1.4 + 1e-9)  # smooth in between
    # Inside the limits without the guard's help: positions, and every joint's speed.
    q = np.array(goals)
    lo, hi = ROBOT.position_limits()
    assert np.all(q >= lo[IDX]) and np.all(q <= hi[IDX])
    speed = np.abs(np.diff(q, axis=0)).max(axis=0) * RATE
    assert np.all(speed <= synth.qdot_max)
    assert report["limit_violations_sent"] == 0 and report["limited_step"] == 0
    assert report["goals_outside_limits"] == 0
    # Faster is faster: the hip's peak speed at 1.4 is above that at 0.7.
    hip = list(MODEL.joint_names).index("l_hip_pitch")
    v = np.abs(np.diff(q[:, hip])) * RATE
    fast, slow = v[int(3 * RATE):int(6 * RATE)].max(), v[int(7 * RATE):int(8.5 * RATE)].max()
    limited = [c["limited"] for c in cmds]
    if speed_scale == 1.0:
        assert fast > 1.5 * slow and not any(limited)
    else:  # 1.4 x the pace is too fast for the mean motion: smaller coefficients
        assert limited[0]
        assert not np.allclose(cmds[0]["coef_applied"], cmds[0]["coef"])
    # Continuous: no cycle-to-cycle jump of the goal's rate at any change.
    dv = np.abs(np.diff(q, n=2, axis=0)).max(axis=1) * RATE * RATE
    steady = dv[int(3.5 * RATE):int(6 * RATE)].max()
    assert dv.max() < 3.0 * steady
    assert report["cadence"] == 1.0
