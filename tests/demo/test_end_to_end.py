"""End to end: synthesized walk -> retarget -> 125 Hz stream over the emulated bus -> twin.

The whole chain a user runs, on built-in data and without hardware: the demo walk family
(:mod:`fpca_robot.demo.family`) -> FPCA model fit -> a walk synthesized at the mean
coefficients -> retargeted to the OP3 (IK, time-scaled so the velocity limits hold) ->
streamed at 125 Hz by :class:`hw.streamer.Streamer` through :class:`hw.bus.DynamixelBus`
and the real ``dynamixel_sdk`` over :class:`hw.ports.EmulatedPortHandler`, on the bus's
emulated clock (lockstep) -> :class:`fpca_robot.twin.servo_twin.ServoTwin`, whose servos drive the
MuJoCo robot.

What physics allows, stated plainly: the free-floating robot does not stay upright on the
full walk played open loop (no balance control): it tips backwards and to the side about
0.4 s into the gait (``benchmarks/bench_twin.py`` measures it). So the full walk is checked
with the torso on a stand (``harness=True``: a weld to a fixed stand, feet 5 cm off the
floor), and the free-floating robot is checked on the same gait *in place at reduced
amplitude* (the walk's joint motion about the standing pose, scaled by 0.15), which it
does keep its balance on for the whole stream.

Tracking threshold: a position servo of stiffness kp and damping b lags a goal moving at
speed v by about (b / kp + T / 2) v (first-order lag, plus half a control period T of
zero-order hold); with the MJCF's figures that predicts the RMS error from the
trajectory's RMS joint speed (2.65 deg for the walk on the stand, measured 2.8). Under
load the servos also sag (gravity torque / kp), measured as the RMS error of the same twin
holding the standing pose for 1 s (0 on the stand, about 0.5 deg standing on the floor,
most of it in the knees); gait loads raise it further. The test allows
1.5 x lag + 2 x sag + 0.5 deg: a sign or offset error, a lost goal or an extra cycle of
delay all exceed it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fpca_robot.demo.family import generate_family
from fpca_robot.model.motion_model import MotionModel
from fpca_robot.model.synthesis import Synthesizer
from fpca_robot.retarget import retarget
from fpca_robot.robot import load_robot
from fpca_robot.robot.config import RobotConfig
from fpca_robot.twin.servo_twin import ServoTwin
from hw.bus import DynamixelBus
from hw.ports import EmulatedPortHandler
from hw.streamer import StreamConfig, Streamer, StreamStats
from hw.units import ServoGroup

RATE_HZ = 125.0
IN_PLACE_AMPLITUDE = 0.15
MAX_TILT_DEG = 30.0
MIN_HEIGHT_FRACTION = 0.7


@pytest.fixture(scope="module")
def robot() -> RobotConfig:
    return load_robot("op3")


@pytest.fixture(scope="module")
def walk(robot: RobotConfig) -> tuple[np.ndarray, np.ndarray]:
    """The synthesized, retargeted walk: times [s] (T,), joint angles [rad] (T, J)."""
    clips = generate_family(families=("walk",), clips_per_family=6, seed=0, fps=60.0)
    model = MotionModel.fit(clips, n_components=3)
    motion = Synthesizer(model).motion(model.scores.mean(axis=0), cycles=4, fps=60.0,
                                       name="synthesized_walk")
    result = retarget(motion, robot, method="ik", time_scale=True)
    traj = result.trajectory
    lower, upper = robot.position_limits()
    assert np.all((traj.q >= lower - 1e-9) & (traj.q <= upper + 1e-9))
    speed = np.abs(np.diff(traj.q, axis=0) / np.diff(traj.t)[:, None])
    assert np.all(speed <= robot.velocity_limits() * (1 + 1e-6))
    assert traj.duration > 5.0
    return traj.t, traj.q


def _stream(robot: RobotConfig, t: np.ndarray, q: np.ndarray, *,
            harness: bool) -> tuple[ServoTwin, StreamStats]:
    twin = ServoTwin(robot.joint_names, [j.id for j in robot.joints],
                     offset_rad=[j.offset_rad for j in robot.joints],
                     direction=[j.direction for j in robot.joints],
                     servo_model=[j.model for j in robot.joints], scene=robot.scene_path,
                     initial_q=robot.standing_q(), harness=harness, harness_lift_m=0.05)
    group = ServoGroup(robot.servo_specs())
    with DynamixelBus(EmulatedPortHandler(twin.bus), baud=robot.bus.baudrate,
                      torque_off_on_close=False) as bus:
        streamer = Streamer(bus, group, config=StreamConfig(rate_hz=RATE_HZ),
                            clock=twin.bus.now, sleep=twin.bus.advance, handle_signals=False)
        stats = streamer.run(t, q)
    return twin, stats


def _lag_rmse(twin: ServoTwin, t: np.ndarray, q: np.ndarray) -> float:
    """Tracking RMSE [rad] a first-order servo lag predicts for this trajectory."""
    m = twin.model
    kp = m.actuator_gainprm[twin.actuator_ids, 0]
    damping = m.dof_damping[twin.dof_indices]
    lag = float(np.mean(damping / kp)) + 0.5 / RATE_HZ
    rms_speed = float(np.sqrt(np.mean((np.diff(q, axis=0) / np.diff(t)[:, None]) ** 2)))
    return lag * rms_speed


def _sag_rmse(robot: RobotConfig, harness: bool) -> float:
    """RMS error [rad] of the twin holding the standing pose for 1 s under its own weight."""
    twin = ServoTwin(robot.joint_names, [j.id for j in robot.joints],
                     initial_q=robot.standing_q(), harness=harness, harness_lift_m=0.05,
                     record_every_s=None)
    for servo in twin.servos:
        servo.set("goal_position", servo.get("present_position"))
        servo.set("torque_enable", 1)
    twin.bus.advance(1.0)
    twin.bus.sync()
    return float(np.sqrt(np.mean((twin.joint_positions() - robot.standing_q()) ** 2)))


def _check_goals_in_limits(twin: ServoTwin, robot: RobotConfig) -> None:
    """The emulator's record of every Goal Position written: inside limits, within the
    per-cycle step limit."""
    group = ServoGroup(robot.servo_specs())
    steps = group.max_step_ticks(1.0 / RATE_HZ)
    for j, sid in enumerate(group.ids):
        goals = np.array([g for _, g in twin.bus.goal_history(sid)])
        assert goals.size > 100, f"{group.label(j)}: only {goals.size} goals"
        assert goals.min() >= group.min_ticks[j] and goals.max() <= group.max_ticks[j], \
            f"{group.label(j)}: goals in [{goals.min()}, {goals.max()}], limits " \
            f"[{group.min_ticks[j]}, {group.max_ticks[j]}]"
        assert np.abs(np.diff(goals)).max() <= steps[j], group.label(j)


def _check_stream(twin: ServoTwin, stats: StreamStats, t: np.ndarray, q: np.ndarray,
                  robot: RobotConfig) -> float:
    """Every check of a stream; returns the tracking RMSE [rad]."""
    assert stats.stopped_reason == "completed", stats.stop_detail
    assert stats.cycles >= int((t[-1] - t[0]) * RATE_HZ)
    assert stats.limit_violations_sent == 0 and stats.read_failures == 0
    assert twin.overloads == []
    _check_goals_in_limits(twin, robot)
    _, err = twin.tracking_errors()
    rmse = float(np.sqrt(np.nanmean(err ** 2)))
    bound = 1.5 * _lag_rmse(twin, t, q) + 2.0 * _sag_rmse(robot, twin.harnessed) \
        + math.radians(0.5)
    assert rmse < bound, f"tracking RMSE {math.degrees(rmse):.2f} deg >= " \
                         f"{math.degrees(bound):.2f} deg"
    rt, tilt, height = twin.upright_series()
    assert rt[-1] >= t[-1] - t[0]
    assert tilt.max() < MAX_TILT_DEG, f"torso tilted {tilt.max():.1f} deg at " \
                                      f"t = {rt[np.argmax(tilt)]:.2f} s"
    assert height.min() > MIN_HEIGHT_FRACTION * twin.standing_height, \
        f"pelvis dropped to {height.min():.3f} m at t = {rt[np.argmin(height)]:.2f} s"
    return rmse


def test_end_to_end_walk_streamed_into_the_twin_on_a_stand(
        robot: RobotConfig, walk: tuple[np.ndarray, np.ndarray]) -> None:
    t, q = walk
    twin, stats = _stream(robot, t, q, harness=True)
    rmse = _check_stream(twin, stats, t, q, robot)
    assert math.degrees(rmse) > 0.5  # the joints really moved under the servos' lag


def test_end_to_end_gait_in_place_free_robot_stays_upright(
        robot: RobotConfig, walk: tuple[np.ndarray, np.ndarray]) -> None:
    t, q = walk
    q_in_place = robot.standing_q() + IN_PLACE_AMPLITUDE * (q - q.mean(axis=0))
    lower, upper = robot.position_limits()
    assert np.all((q_in_place >= lower) & (q_in_place <= upper))
    twin, stats = _stream(robot, t, q_in_place, harness=False)
    assert not twin.harnessed
    _check_stream(twin, stats, t, q_in_place, robot)
    # it stood on its own feet: the pelvis near the standing height, not hanging
    _, _, height = twin.upright_series()
    assert abs(float(np.median(height)) - twin.standing_height) < 0.02
