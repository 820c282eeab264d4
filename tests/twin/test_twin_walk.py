"""A balanced walk streamed at 125 Hz through the real SDK into the free-standing twin,
the stabilizer reading the emulated IMU (OpenCR, ID 200) over the bus, in lockstep."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fpca_robot.balance import balance_config
from fpca_robot.balance.retarget import balanced_retarget
from fpca_robot.balance.stabilizer import tilt_from_quat
from fpca_robot.balance.streaming import (
    BusStabilizer,
    planned_support,
    quat_from_rpy,
    rpy_from_quat,
)
from fpca_robot.demo.family import generate_clip
from fpca_robot.retarget import retarget
from fpca_robot.robot import load_robot
from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.trajectory import Trajectory
from fpca_robot.twin.imu import attach_imu, detach_imu
from fpca_robot.twin.walk import Push, make_twin, stream_walk
from hw.bus import DynamixelBus
from hw.errors import BusTimeoutError
from hw.imu import ImuReader
from hw.ports import EmulatedPortHandler
from hw.safety import SafetyGuard
from hw.units import ServoGroup

PUSH = Push(at_s=3.0, force_n=(6.0, 0.0, 0.0), duration_s=0.2)
"""A forward shove mid-walk. Measured on the built-in walk: with the stabilizer the torso
tilts at most 8.5 deg, open loop 15 deg (both stay up; at 8 N both fall)."""


@pytest.fixture(scope="module")
def robot() -> RobotConfig:
    return load_robot("op3")


@pytest.fixture(scope="module")
def walk(robot: RobotConfig) -> Trajectory:
    """The built-in walk cycle, balanced over three cycles (4.3 s, 5 footfalls planned)."""
    cfg = dataclasses.replace(balance_config(robot), cycles=3)
    motion = generate_clip("walk", seed=0, clip_index=0, n_cycles=1, fps=30.0)
    return balanced_retarget(motion, robot, retarget(motion, robot, "ik", periodic=True),
                             periodic=True, config=cfg).trajectory


def test_rpy_and_quaternion_agree_with_the_stabilizer_tilt() -> None:
    rpy = (0.1, -0.2, 0.7)
    q = quat_from_rpy(rpy)
    assert np.linalg.norm(q) == pytest.approx(1.0)
    assert rpy_from_quat(q) == pytest.approx(rpy)
    pitch, roll = tilt_from_quat(quat_from_rpy((0.0, 0.15, 1.0)))
    assert pitch == pytest.approx(0.15) and roll == pytest.approx(0.0, abs=1e-12)
    pitch, roll = tilt_from_quat(quat_from_rpy((0.1, 0.0, -2.0)))
    assert roll == pytest.approx(0.1) and pitch == pytest.approx(0.0, abs=1e-12)


def test_twin_imu_reads_the_torso_over_the_bus(robot: RobotConfig) -> None:
    twin = make_twin(robot)
    hook = attach_imu(twin)
    bus = DynamixelBus(EmulatedPortHandler(twin.bus, "twin"), baud=int(robot.bus.baudrate))
    try:
        group = ServoGroup(robot.servo_specs())
        guard = SafetyGuard(group, robot.bus.period_s)
        bus.configure(group, guard)  # then hold the standing pose, as the streamer starts
        bus.write_goal_positions(guard.reset(bus.read_present_positions().ticks))
        bus.set_torque(True)
        reader = ImuReader(bus)  # pings ID 200 and checks the model number
        twin.bus.advance(0.5)
        standing = reader.read()
        # at rest the accelerometer reads g along the world's up axis, in the torso frame
        w, x, y, z = quat_from_rpy(standing.rpy_rad)
        up = np.array([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])
        assert standing.accel_m_s2 == pytest.approx(9.80665 * up, abs=0.05)
        assert rpy_from_quat(twin.data.xquat[twin.torso_body])[:2] == pytest.approx(
            standing.rpy_rad[:2], abs=math.radians(0.02))  # 0.01 deg registers
        gyro, _, _ = hook.reading()  # the torso's rate now, through the registers' units
        assert standing.gyro_rad_s == pytest.approx(gyro, abs=2e-3)
        assert np.abs(standing.gyro_rad_s).max() < 0.1
        assert hook.updates == twin.steps + 1  # every physics step, and once on attaching
        # tip the robot forward: the bus reads a forward pitch rate and more pitch
        twin.data.qvel[3:6] = 0.0
        twin.data.qvel[4] = 1.0
        twin.bus.advance(0.004)
        tipped = reader.read()
        assert tipped.gyro_rad_s[1] > 0.2 and tipped.rpy_rad[1] > standing.rpy_rad[1]
        detach_imu(twin, hook)
        with pytest.raises(BusTimeoutError):
            reader.read()
    finally:
        bus.close()


def test_planned_support_follows_the_footsteps(robot: RobotConfig, walk: Trajectory) -> None:
    sup = planned_support(robot, walk)
    assert sup.weight.shape == (walk.n_frames, 2)
    assert np.allclose(sup.weight.sum(axis=1), 1.0)
    single = sup.stance[:, 0] ^ sup.stance[:, 1]
    assert single.any() and (sup.stance.all(axis=1)).any()
    left_only = sup.stance[:, 0] & ~sup.stance[:, 1]
    assert np.all(sup.weight[left_only, 0] == 1.0)
    # within double support the load moves across smoothly, with the planned CoM (a
    # third of the way in a tenth of a second: the CoM keeps moving through the swings)
    double = sup.stance.all(axis=1)
    inside = double[1:] & double[:-1]
    assert np.abs(np.diff(sup.weight[:, 0])[inside]).max() < 0.1
    assert np.ptp(sup.weight[double, 0]) > 0.25


def test_bus_stabilizer_holds_its_correction_without_a_reading(robot: RobotConfig) -> None:
    from fpca_robot.balance import Stabilizer, stabilizer_gains
    from hw.imu import ImuSample

    corr = BusStabilizer(robot, Stabilizer(robot, stabilizer_gains(robot)), robot.joint_names)
    goal = robot.standing_q()
    leaning = ImuSample(np.zeros(3), np.array([0.0, 0.0, 9.81]), np.array([0.0, 0.1, 0.0]),
                       12.0)
    first = corr(1.0, goal, leaning)
    assert np.abs(first - goal).max() > 0.01
    assert np.allclose(corr(1.008, goal, None), first)  # a lost reading: the last correction
    assert corr.summary()["fresh_imu_cycles"] == 1


def test_stabilized_walk_survives_a_push_through_the_twin(robot: RobotConfig,
                                                          walk: Trajectory) -> None:
    r = stream_walk(robot, walk, stabilizer=True, push=PUSH)
    tw = r["twin"]
    assert r["stopped_reason"] == "completed", r["stop_detail"]
    assert not r["harness"] and not tw["fell"], tw
    assert tw["upright_s"] >= walk.t[-1]
    assert tw["steps"] >= 4
    assert tw["distance_m"] > 0.2
    assert r["imu_failures"] == 0 and r["imu_reads"] == r["cycles"]
    assert r["limit_violations_sent"] == 0
    assert r["stabilizer"]["fresh_imu_cycles"] >= r["cycles"] - 1
    assert r["stabilizer"]["max_correction_rad"] > 0.01


def test_open_loop_walk_tilts_further_under_the_same_push(robot: RobotConfig,
                                                        walk: Trajectory) -> None:
    closed = stream_walk(robot, walk, stabilizer=True, push=PUSH)["twin"]
    r = stream_walk(robot, walk, stabilizer=False, imu=True, push=PUSH)
    assert r["stabilizer"] is None and r["imu_failures"] == 0
    assert r["twin"]["max_tilt_deg"] > 1.5 * closed["max_tilt_deg"], (r["twin"], closed)


def test_unplugged_imu_stops_the_stabilized_walk_safely(robot: RobotConfig,
                                                        walk: Trajectory) -> None:
    r = stream_walk(robot, walk, stabilizer=True, unplug_imu_at_s=2.0)
    assert r["stopped_reason"] == "imu_lost"
    assert "IMU reads in a row failed (ID 200)" in r["stop_detail"]
    assert r["final_torque"] == "on (holding)"
    assert r["limit_violations_sent"] == 0
    assert not r["twin"]["fell"]
    assert r["twin"]["sim_time_s"] < 3.0


def test_thirty_seconds_free_standing_through_the_twin(robot: RobotConfig,
                                                        walk: Trajectory) -> None:
    """The issue's Done-when: 30 s of a repeated walk at 125 Hz, IMU over the bus (the one
    long test here, 20-45 s of wall time on two cores; benchmarks/bench_twin_walk.py measures
    the built-in and a synthesized walk over 36-43 s)."""
    loops = math.ceil(31.0 / float(walk.t[-1]))
    r = stream_walk(robot, walk, stabilizer=True, loops=loops)
    tw = r["twin"]
    assert r["stopped_reason"] == "completed", r["stop_detail"]
    assert not tw["fell"] and tw["upright_s"] >= 30.0, tw
    assert tw["steps"] >= 16
    assert tw["distance_m"] >= 0.8 * r["planned_distance_m"]
    assert r["imu_failures"] == 0 and r["imu_reads"] == r["cycles"] >= 30 * 125
    assert r["limit_violations_sent"] == 0


def test_served_twin_has_the_imu_on_its_pty(robot: RobotConfig) -> None:
    import threading

    import dynamixel_sdk as sdk

    from fpca_robot.twin.servo_twin import ServoTwin, serve_twin
    from hw.opencr import MODEL_NUMBER

    ready, stop = threading.Event(), threading.Event()
    info: dict[str, object] = {}

    def on_ready(path: str, twin: ServoTwin) -> None:
        info["path"] = path
        ready.set()

    server = threading.Thread(target=serve_twin, args=(robot.joint_names,
                                                       [j.id for j in robot.joints]),
                              kwargs={"initial_q": robot.standing_q(), "on_ready": on_ready,
                                      "stop": stop, "poll_s": 0.05, "setup": attach_imu},
                              daemon=True)
    server.start()
    try:
        assert ready.wait(10.0)
        port = sdk.PortHandler(str(info["path"]))
        assert port.openPort() and port.setBaudRate(2_000_000)
        packet = sdk.PacketHandler(2.0)
        model, result, _ = packet.ping(port, 200)
        assert result == sdk.COMM_SUCCESS and model == MODEL_NUMBER
        # servo and IMU reads while the physics thread runs (the IMU is set inside the
        # physics step: no lock-order deadlock between the bus and the twin)
        # (a loaded machine may miss the SDK's packet timeout now and then: count them)
        sid = robot.joints[0].id
        ok = 0
        for _ in range(200):
            ok += packet.read4ByteTxRx(port, sid, 132)[1] == sdk.COMM_SUCCESS
            ok += packet.readTxRx(port, 200, 32, 18)[1] == sdk.COMM_SUCCESS
        port.closePort()
        assert ok >= 360
    finally:
        stop.set()
        server.join(10.0)
