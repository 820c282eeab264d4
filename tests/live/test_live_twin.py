"""The free robot in the servo twin walks 60 s upright while its coefficients change.

The model is the demo's (:func:`fpca_robot.demo.robot_model.fit_live_model`: balanced,
closed cycles of built-in walks); the session runs on the emulated clock (lockstep
physics), through the real ``dynamixel_sdk`` path, as ``fpca-robot live --twin`` does; with
the stabilizer it reads the twin's IMU over the bus each cycle and corrects the stance leg
(``live --twin --stabilizer``).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from fpca_robot.demo.robot_model import fit_live_model  # noqa: E402
from fpca_robot.demo.stream import FALL_TILT_DEG, _twin_figures  # noqa: E402
from fpca_robot.live.commands import parse_command  # noqa: E402
from fpca_robot.live.session import prepare_commands, run_live  # noqa: E402
from fpca_robot.live.stabilize import LiveStabilizer  # noqa: E402
from fpca_robot.live.support import PhaseSupport  # noqa: E402
from fpca_robot.live.synth import LiveSynth  # noqa: E402
from fpca_robot.robot import load_robot  # noqa: E402
from hw.bus import DynamixelBus  # noqa: E402
from hw.imu import ImuReader  # noqa: E402
from hw.ports import EmulatedPortHandler  # noqa: E402
from hw.streamer import StreamConfig, Streamer  # noqa: E402
from hw.units import ServoGroup  # noqa: E402


@pytest.mark.parametrize("stabilizer", [False, True], ids=["open_loop", "stabilizer"])
def test_twin_walks_60s_upright_while_the_coefficients_change(stabilizer: bool) -> None:
    from fpca_robot.twin.imu import attach_imu
    from fpca_robot.twin.servo_twin import ServoTwin

    robot = load_robot("op3")
    model, summary = fit_live_model(robot)
    assert all(c["closure_rad"] < 0.01 for c in summary["clips"].values())
    walk = [n for n in model.clip_names if n.startswith("walk")][0]
    slow = [n for n in model.clip_names if n.startswith("shuffle")][0]
    # walk, brisker (a walk's coefficients, then a quicker pace), slower, back
    script = (f"12 clip={walk}\n18 cadence=1.1\n27 clip={slow}\n33 cadence=0.8\n"
              "42 coef=0,0\n50 cadence=1\n")
    idx = [robot.index(n) for n in model.joint_names]
    lo, hi = robot.position_limits()
    synth = LiveSynth(model, lo[idx], hi[idx], robot.velocity_limits()[idx],
                      support=PhaseSupport(robot, model.joint_names) if stabilizer else None)
    prepare_commands(synth, [c for c in (parse_command(x) for x in script.splitlines())
                             if c is not None])
    specs = robot.servo_specs()
    twin = ServoTwin(robot.joint_names, [s.servo_id for s in specs],
                     offset_rad=[s.offset_rad for s in specs],
                     direction=[s.direction for s in specs],
                     servo_model=[s.model for s in specs], scene=robot.scene_path,
                     initial_q=robot.standing_q(), realtime=False,
                     baud=int(robot.bus.baudrate), wire_model=True)
    if stabilizer:
        attach_imu(twin)
    by_name = {s.name: s for s in specs}
    group = ServoGroup(by_name[n] for n in model.joint_names)
    with twin:
        with DynamixelBus(EmulatedPortHandler(twin.bus, "twin"),
                          baud=int(robot.bus.baudrate), torque_off_on_close=False) as bus:
            stab = LiveStabilizer(robot, synth) if stabilizer else None
            streamer = Streamer(bus, group, config=StreamConfig(rate_hz=125.0),
                                clock=twin.bus.now, sleep=twin.bus.advance,
                                handle_signals=False, imu=ImuReader(bus) if stab else None,
                                correct=stab, imu_required=stab is not None)
            report = run_live(streamer, synth, 60.0)
    assert report["stopped_reason"] == "duration"
    assert report["limit_violations_sent"] == 0 and report["goals_outside_limits"] == 0
    applied = [c for c in report["commands"] if not c["refused"]]
    assert len(applied) == 6
    assert all(c["reached_t_s"] - c["t_s"] <= synth.cycle_s for c in applied)
    assert not np.allclose(applied[0]["coef_applied"], applied[2]["coef_applied"])
    assert [c["cadence"] for c in applied] == [1.0, 1.1, 1.1, 0.8, 0.8, 1.0]
    fig = _twin_figures(twin)
    assert not fig["fell"], f"fell at {fig['fell_at_s']} s"
    assert fig["upright_s"] >= 60.0
    assert fig["max_tilt_deg"] < FALL_TILT_DEG / 3
    if stab is not None:  # the stabilizer read the simulated IMU and corrected the goals
        summary = stab.summary()
        assert report["imu_failures"] == 0 and summary["fresh_imu_cycles"] >= 60 * 125
        assert summary["max_correction_rad"] > 1e-3
        assert summary["foot_load"].startswith("phase support")
