"""Live synthesis: commands, the coefficient blend, the per-cycle frame and a scripted
session on the emulated bus (emulated clock: faster than real time, deterministic)."""

from __future__ import annotations

import io
import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
from live_model import live_model

from fpca_robot.cli import main
from fpca_robot.live.blend import Blend
from fpca_robot.live.commands import CommandError, parse_command, read_commands
from fpca_robot.live.session import prepare_commands, read_stream, run_live
from fpca_robot.live.synth import FrameEvaluator, LiveSynth
from fpca_robot.model.robot_file import save_robot_model
from hw.bus import DynamixelBus
from hw.emulator import VirtualBus
from hw.ports import EmulatedPortHandler
from hw.streamer import StreamConfig, Streamer
from hw.units import ServoGroup

MODEL, ROBOT = live_model()
RATE = 125.0


def _limits() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    idx = [ROBOT.index(n) for n in MODEL.joint_names]
    lo, hi = ROBOT.position_limits()
    return lo[idx], hi[idx], ROBOT.velocity_limits()[idx]


# -- commands ---------------------------------------------------------------------------


def test_commands_parse_and_bad_lines_name_the_line(tmp_path: Path) -> None:
    c = parse_command("2.5 coef=0.1,-0.2")
    assert c is not None and c.t_s == 2.5 and c.kind == "coef" and c.coef == (0.1, -0.2)
    c = parse_command("6 clip=walk_001  # comment")
    assert c is not None and c.kind == "clip" and c.clip == "walk_001"
    c = parse_command("stop", time_optional=True)
    assert c is not None and c.kind == "stop" and c.t_s is None
    assert parse_command("   # nothing") is None
    for bad, words in (("coef=1", "does not start with a time"), ("1 speed=2", "not a command"),
                       ("1 coef=a,b", "not a number"), ("-1 stop", "negative"),
                       ("1 stop coef=1", "2 actions"), ("nan stop", "not finite")):
        with pytest.raises(CommandError, match=words):
            parse_command(bad, "cmds line 7")
    path = tmp_path / "cmds.txt"
    path.write_text("3 coef=1\n1 clip=a\nbogus\n")
    with pytest.raises(CommandError, match="cmds.txt line 3"):
        read_commands(path)
    errors: list[tuple[str, str]] = []
    cmds = read_commands(path, errors)
    assert [c.t_s for c in cmds] == [1.0, 3.0]
    assert errors and errors[0][0] == "bogus" and "line 3" in errors[0][1]


# -- the blend --------------------------------------------------------------------------


def test_blend_is_continuous_and_reaches_the_target_at_rest() -> None:
    b = Blend([0.0, 1.0])
    b.start(1.0, [1.0, -1.0], 2.0)
    t = np.linspace(0.0, 4.0, 4001)
    p = np.array([b.alpha(x) for x in t])
    # From rest: the minimum-jerk ramp, on the segment between start and target.
    s = (p[:, 0] - 0.0) / 1.0
    assert np.allclose(p[:, 1], 1.0 - 2.0 * s)
    assert s.min() >= 0.0 and s.max() <= 1.0 and np.all(np.diff(s) >= -1e-15)
    assert np.allclose(b.alpha(3.0), [1.0, -1.0]) and b.end_s == 3.0
    # A new target mid-blend: value, rate and acceleration carry over.
    before = b.state(2.0)
    b.start(2.0, [0.0, 0.0], 0.5)
    after = b.state(2.0)
    for x, y in zip(before, after, strict=True):
        assert np.allclose(x, y)
    pos, vel, acc = b.state(2.5 - 1e-9)
    assert np.allclose(pos, 0.0, atol=1e-7) and np.allclose(vel, 0.0, atol=1e-5)
    with pytest.raises(ValueError, match="coefficients"):
        b.start(3.0, [1.0], 1.0)


def test_frame_evaluator_equals_the_models_synthesis() -> None:
    ev = FrameEvaluator(MODEL)
    rng = np.random.default_rng(1)
    for _ in range(20):
        a = rng.normal(size=MODEL.n_components) * MODEL.stddevs
        ph = float(rng.uniform())
        assert np.allclose(ev.frame(a, ph), MODEL.joint_curves(a, [ph])[0], atol=1e-12)


# -- a scripted session -----------------------------------------------------------------


def _session(script: str, duration: float, record: list[np.ndarray] | None = None
             ) -> tuple[dict, VirtualBus, LiveSynth]:
    group = ServoGroup({s.name: s for s in ROBOT.servo_specs()}[n] for n in MODEL.joint_names)
    lo, hi, vmax = _limits()
    synth = LiveSynth(MODEL, lo, hi, vmax)
    standing = group.rad_to_ticks(np.clip(ROBOT.standing_q()[[ROBOT.index(n) for n in
                                                              MODEL.joint_names]],
                                          group.min_rad, group.max_rad))
    vbus = VirtualBus(baud=2_000_000, wire_model=True)
    for spec, ticks in zip(group.specs, standing.tolist(), strict=True):
        vbus.add_servo(spec.servo_id, spec.model, present_position=int(ticks),
                       return_delay_time=0)
    cmds = [parse_command(line, f"script line {i}") for i, line in
            enumerate(script.splitlines(), 1)]
    prepare_commands(synth, [c for c in cmds if c is not None])
    if record is not None:
        inner = synth.goal

        def goal(u: float) -> np.ndarray:
            q = inner(u)
            record.append(q.copy())
            return q

        synth.goal = goal  # type: ignore[method-assign]
    with DynamixelBus(EmulatedPortHandler(vbus), torque_off_on_close=False) as bus:
        streamer = Streamer(bus, group, config=StreamConfig(rate_hz=RATE), clock=vbus.now,
                            sleep=vbus.advance, handle_signals=False)
        report = run_live(streamer, synth, duration)
    return report, vbus, synth


SCRIPT = """\
4 coef={a}
9 coef={b}
14 clip=clip_003
19 coef=0,0
"""


def test_scripted_24s_session_applies_every_change_within_a_cycle() -> None:
    sd = MODEL.stddevs
    script = SCRIPT.format(a=f"{2 * sd[0]},{-sd[1]}", b=f"{-2 * sd[0]},{1.5 * sd[1]}")
    goals: list[np.ndarray] = []
    wall = time.perf_counter()
    report, vbus, synth = _session(script, 24.0, goals)
    wall = time.perf_counter() - wall
    assert report["stopped_reason"] == "duration"
    assert report["final_torque"] == "on (holding)"
    cmds = report["commands"]
    assert len(cmds) == 4 and not any(c["refused"] for c in cmds)
    for c in cmds:
        assert c["applied_t_s"] - c["t_s"] < 1.0 / RATE + 1e-9
        assert c["reached_t_s"] - c["t_s"] <= synth.cycle_s
    assert np.allclose(cmds[2]["coef"], MODEL.scores[3])
    # The last goal synthesized is the last target's motion at its phase.
    assert np.allclose(synth.blend.alpha(report["commands"][-1]["reached_t_s"] + 1), 0.0)
    # Inside the limits: before the guard, after it, and on the servos themselves.
    assert report["goals_outside_limits"] == 0
    assert report["limit_violations_sent"] == 0
    assert report["limited_position"] == 0 and report["limited_step"] == 0
    group = ServoGroup({s.name: s for s in ROBOT.servo_specs()}[n] for n in MODEL.joint_names)
    step = group.max_step_ticks(1.0 / RATE)
    for j, spec in enumerate(group.specs):
        ticks = np.array([g for _, g in vbus.goal_history(spec.servo_id)])
        assert ticks.min() >= group.min_ticks[j] and ticks.max() <= group.max_ticks[j]
        assert np.abs(np.diff(ticks)).max() <= step[j]
    # The rate on the emulated clock: 24 s of walking at 125 Hz, within 1 %.
    assert abs(report["rate_hz_achieved"] - RATE) <= 0.01 * RATE
    assert report["cycles"] >= 24.0 * RATE
    # Continuous in position and velocity: no change makes the goal's rate jump. The
    # largest cycle-to-cycle change of the goal velocity stays that of the smooth motion.
    q = np.array(goals)
    dv = np.abs(np.diff(q, n=2, axis=0)).max(axis=1) * RATE * RATE  # rad/s^2
    change = np.zeros(len(q), dtype=bool)
    for c in cmds:
        k0 = int(round(c["applied_t_s"] * RATE))
        change[k0:int(round(c["reached_t_s"] * RATE)) + 1] = True
    steady = dv[~change[1:-1]]
    assert dv[change[1:-1]].max() < 3.0 * steady.max()
    assert report["compute_us_p50"] > 0 and report["compute_us_p99"] >= report["compute_us_p50"]
    print(f"\n24 s session: wall {wall:.2f} s, compute (CPU) p50/p99 "
          f"{report['compute_us_p50']:.0f}/{report['compute_us_p99']:.0f} us, wall p99 "
          f"{report['compute_wall_us_p99']:.0f} us, rate {report['rate_hz_achieved']:.3f} Hz")


def test_stop_command_stops_safely_and_bad_stdin_lines_are_refused() -> None:
    group_report, _, synth = _session("2 stop\n", 10.0)
    assert group_report["stopped_reason"] == "stop_command"
    assert group_report["final_torque"] == "on (holding)"
    assert 2.0 <= synth.last_u < 2.0 + 2.0 / RATE
    lo, hi, vmax = _limits()
    s = LiveSynth(MODEL, lo, hi, vmax)
    said: list[str] = []
    thread = read_stream(s, io.StringIO("coef=0.01\nwalk faster\n1 clip=nobody\n"),
                         say=said.append)
    thread.join(timeout=30)
    assert not thread.is_alive()
    assert said[0] == "accepted: coef=0.01"
    assert "refused" in said[1] and "'walk'" in said[1] and "the robot goes on" in said[1]
    assert "clip 'nobody' is not one of the model's clips" in said[2]
    s.goal(0.0)
    rec = s.stats()["commands"]
    assert [r["refused"] for r in rec] == [False, True, True]


def test_cli_live_on_the_mock_bus(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model_path = tmp_path / "robot_model.npz"
    save_robot_model(MODEL, model_path)
    cmds = tmp_path / "cmds.txt"
    cmds.write_text("0.5 coef=0.05,0\n1 coef=1,2,3\nnonsense\n1.5 clip=clip_001\n")
    stats = tmp_path / "stats.json"
    code = main(["live", str(model_path), "--robot", "op3", "--mock", "--clock", "emulated",
                 "--duration", "3", "--commands", str(cmds), "--no-stdin",
                 "--stats-json", str(stats)])
    assert code == 0
    err = capsys.readouterr().err
    assert "refused" in err and "3 coefficients given; the model has 2 eigen-motions" in err
    data = json.loads(stats.read_text())
    for key in ("rate_hz_target", "rate_hz_achieved", "period_jitter_us_p99", "overruns",
                "limit_violations_sent", "max_goal_step_ticks", "compute_us_p50",
                "compute_us_p99", "commands", "stopped_reason"):
        assert key in data
    assert data["stopped_reason"] == "duration"
    assert [c["refused"] for c in data["commands"]] == [False, True, False, True]
    for c in data["commands"]:
        assert {"t_s", "applied_t_s", "coef", "refused"} <= set(c)
    assert math.isclose(data["rate_hz_achieved"], 125.0, rel_tol=0.01)
    assert main(["live", str(model_path), "--robot", "op3", "--mock", "--clock",
                 "emulated", "--no-stdin"]) == 2
    assert "needs --duration" in capsys.readouterr().err
