"""The servo twin over the real dynamixel_sdk: emulated servos that move the MuJoCo robot.

Every test talks to the twin through ``dynamixel_sdk`` (``PacketHandler``,
``GroupSyncWrite``, ``GroupSyncRead`` with ``txRxPacket`` and ``fastSyncRead``) over the
in-process :class:`~hw.ports.EmulatedPortHandler`, on the bus's emulated clock (lockstep),
except the real-time and pseudo-terminal tests at the end.
"""

from __future__ import annotations

import math
import os
import select
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass

import dynamixel_sdk as sdk
import numpy as np
import pytest

from fpca_robot.robot import load_robot
from fpca_robot.robot.config import RobotConfig
from fpca_robot.twin.servo_twin import ServoTwin, serve_twin
from hw.errors import BusError
from hw.ports import EmulatedPortHandler
from hw.servo_emulator import OVERLOAD

GOAL, PRESENT_POS, PRESENT_CUR, TORQUE, HW_ERROR = 116, 132, 126, 64, 70
TICKS_PER_RAD = 4096 / (2 * math.pi)


@pytest.fixture(scope="module")
def robot() -> RobotConfig:
    return load_robot("op3")


@dataclass
class Link:
    """A twin and the SDK objects that talk to it."""

    twin: ServoTwin
    port: EmulatedPortHandler
    packet: sdk.PacketHandler
    ids: tuple[int, ...]

    def ticks(self, q: np.ndarray) -> list[int]:
        tw = self.twin
        return [int(round(2048 + (d * v + o) * TICKS_PER_RAD))
                for v, d, o in zip(q, tw.direction, tw.offset_rad, strict=True)]

    def torque(self, on: bool, ids: tuple[int, ...] | None = None) -> None:
        for i in ids or self.ids:
            result, error = self.packet.write1ByteTxRx(self.port, i, TORQUE, int(on))
            assert result == sdk.COMM_SUCCESS and error == 0, (i, result, error)

    def sync_write_goals(self, ticks: list[int]) -> None:
        group = sdk.GroupSyncWrite(self.port, self.packet, GOAL, 4)
        for i, t in zip(self.ids, ticks, strict=True):
            assert group.addParam(i, list(int(t).to_bytes(4, "little", signed=True)))
        assert group.txPacket() == sdk.COMM_SUCCESS

    def read_positions(self, fast: bool = True) -> np.ndarray:
        group = sdk.GroupSyncRead(self.port, self.packet, PRESENT_POS, 4)
        for i in self.ids:
            assert group.addParam(i)
        result = group.fastSyncRead() if fast else group.txRxPacket()
        assert result == sdk.COMM_SUCCESS, self.packet.getTxRxResult(result)
        raw = [group.getData(i, PRESENT_POS, 4) for i in self.ids]
        return np.array([v - (1 << 32) if v & 0x80000000 else v for v in raw])

    def wait(self, seconds: float, rate_hz: float = 125.0) -> None:
        """Keep polling at ``rate_hz`` (as a control loop would) for ``seconds`` of bus time."""
        end = self.twin.bus.now() + seconds
        while self.twin.bus.now() < end:
            self.read_positions()
            self.twin.bus.advance(1.0 / rate_hz)


@pytest.fixture
def link(robot: RobotConfig) -> Iterator[Link]:
    twin = ServoTwin(robot.joint_names, [j.id for j in robot.joints],
                     offset_rad=[j.offset_rad for j in robot.joints],
                     direction=[j.direction for j in robot.joints],
                     initial_q=robot.standing_q(), scene=robot.scene_path)
    port = EmulatedPortHandler(twin.bus)
    assert port.openPort()
    yield Link(twin, port, sdk.PacketHandler(2.0), twin.servo_ids)
    port.closePort()


def test_present_positions_start_at_the_simulated_pose(link: Link, robot: RobotConfig) -> None:
    want = np.array(link.ticks(robot.standing_q()))
    for fast in (True, False):
        assert np.abs(link.read_positions(fast) - want).max() <= 1
    assert link.twin.pelvis_height() == pytest.approx(link.twin.standing_height, abs=1e-3)


def test_sync_written_goals_move_the_simulated_joints(link: Link, robot: RobotConfig) -> None:
    q_goal = robot.standing_q().copy()
    moved = [robot.index(n) for n in ("r_sho_pitch", "l_sho_pitch", "head_pan", "r_el")]
    q_goal[moved] += np.array([0.6, -0.6, 0.5, 0.4])
    link.torque(True)
    link.sync_write_goals(link.ticks(q_goal))
    link.wait(1.5)
    q_sim = link.twin.joint_positions()
    assert np.all(np.abs(q_sim[moved] - robot.standing_q()[moved]) > 0.35)
    # after settling: the servos' stiffness (21 N m/rad) against gravity leaves < 2 deg
    err = np.abs(q_sim - q_goal)
    assert err.max() < math.radians(2.0), dict(zip(robot.joint_names, np.degrees(err), strict=True))
    # present positions read over the bus are the simulated angles, both read forms
    sim_ticks = np.array(link.ticks(q_sim))
    for fast in (True, False):
        assert np.abs(link.read_positions(fast) - sim_ticks).max() <= 1
    assert link.twin.torso_tilt_deg() < 10.0


def test_present_velocity_is_the_joint_speed(link: Link, robot: RobotConfig) -> None:
    j = robot.index("head_pan")
    q_goal = robot.standing_q().copy()
    q_goal[j] += 0.8
    link.torque(True)
    link.sync_write_goals(link.ticks(q_goal))
    link.wait(0.06)
    value, result, error = link.packet.read4ByteTxRx(link.port, link.ids[j], 128)
    assert result == sdk.COMM_SUCCESS and error == 0
    qd = float(link.twin.data.qvel[link.twin.dof_indices[j]])
    unit = 0.229 * 2 * math.pi / 60  # rad/s per Present Velocity unit
    assert qd > 1.0  # moving toward the goal
    assert value * unit == pytest.approx(qd, abs=unit)


def test_transactions_advance_the_physics_by_their_wire_time(robot: RobotConfig) -> None:
    twin = ServoTwin(robot.joint_names, [j.id for j in robot.joints], wire_model=True,
                     initial_q=robot.standing_q())
    port = EmulatedPortHandler(twin.bus)
    assert port.openPort()
    link = Link(twin, port, sdk.PacketHandler(2.0), twin.servo_ids)
    for i in twin.servo_ids:  # factory Return Delay Time (500 us) makes reads slow
        assert link.packet.write1ByteTxRx(port, i, 9, 0)[0] == sdk.COMM_SUCCESS
    t0, s0 = twin.bus.now(), twin.steps
    for _ in range(40):
        link.read_positions(fast=False)
    elapsed = twin.bus.now() - t0
    # 20 sync-read replies of 15 B plus the 34 B request at 2 Mbps: 1.67 ms of wire each
    assert elapsed == pytest.approx(40 * (34 + 20 * 15) * 10 / 2e6, rel=0.05)
    twin.bus.sync()
    assert twin.steps - s0 == pytest.approx(elapsed / twin.dt, abs=1.0)
    port.closePort()


def test_present_current_is_the_actuator_force(link: Link, robot: RobotConfig) -> None:
    link.torque(True)
    link.wait(0.5)
    j = robot.index("r_knee")
    value, result, error = link.packet.read2ByteTxRx(link.port, link.ids[j], PRESENT_CUR)
    assert result == sdk.COMM_SUCCESS and error == 0
    current = (value - 65536 if value & 0x8000 else value) * 2.69e-3  # A
    force = float(link.twin.data.actuator_force[link.twin.actuator_ids[j]])
    assert abs(force) > 0.2  # the knee carries the robot's weight
    assert current == pytest.approx(force / link.twin.torque_constant_nm_a[j], abs=3e-3)


def test_torque_off_makes_the_robot_limp(link: Link, robot: RobotConfig) -> None:
    link.torque(True)
    link.wait(0.5)
    assert link.twin.pelvis_height() > 0.9 * link.twin.standing_height
    link.torque(False)
    link.wait(1.5)
    assert link.twin.pelvis_height() < 0.6 * link.twin.standing_height
    for i in link.ids:
        value, result, _ = link.packet.read2ByteTxRx(link.port, i, PRESENT_CUR)
        assert result == sdk.COMM_SUCCESS and value == 0


def test_saturated_actuator_raises_overload_shutdown(link: Link, robot: RobotConfig) -> None:
    """An elbow sent 0.9 rad past its mechanical stop pushes at full force until it trips."""
    j = robot.index("r_el")
    sid = link.ids[j]
    q_goal = robot.standing_q().copy()
    q_goal[j] = robot.joints[j].max_rad + 0.9
    link.torque(True)
    link.sync_write_goals(link.ticks(q_goal))
    link.wait(1.5)
    value, result, error = link.packet.read1ByteTxRx(link.port, sid, HW_ERROR)
    assert result == sdk.COMM_SUCCESS and error == 0 and value == 0
    link.wait(1.0)
    value, result, error = link.packet.read1ByteTxRx(link.port, sid, HW_ERROR)
    assert result == sdk.COMM_SUCCESS and error & 0x80 and value == OVERLOAD
    assert link.packet.read1ByteTxRx(link.port, sid, TORQUE)[0] == 0
    assert [s for _, s in link.twin.overloads] == [sid]
    # the other servos carry on; the tripped one stays limp until a reboot
    assert all(link.packet.read1ByteTxRx(link.port, i, HW_ERROR)[0] == 0
               for i in link.ids if i != sid)
    link.packet.write1ByteTxRx(link.port, sid, TORQUE, 1)
    assert link.packet.read1ByteTxRx(link.port, sid, TORQUE)[0] == 0
    assert link.packet.reboot(link.port, sid)[0] == sdk.COMM_SUCCESS
    value, result, error = link.packet.read1ByteTxRx(link.port, sid, HW_ERROR)
    assert result == sdk.COMM_SUCCESS and error == 0 and value == 0


def _sine_run(robot: RobotConfig) -> np.ndarray:
    twin = ServoTwin(robot.joint_names, [j.id for j in robot.joints],
                     initial_q=robot.standing_q(), record_every_s=None)
    port = EmulatedPortHandler(twin.bus)
    assert port.openPort()
    link = Link(twin, port, sdk.PacketHandler(2.0), twin.servo_ids)
    link.torque(True)
    q0 = robot.standing_q()
    reads = []
    for k in range(100):
        q = q0 + 0.15 * math.sin(2 * math.pi * 1.5 * k / 125.0)
        link.sync_write_goals(link.ticks(q))
        reads.append(link.read_positions(fast=k % 2 == 0))
        twin.bus.advance(0.004)
    port.closePort()
    return np.array(reads)


def test_lockstep_runs_are_deterministic(robot: RobotConfig) -> None:
    a, b = _sine_run(robot), _sine_run(robot)
    assert np.array_equal(a, b)
    assert np.ptp(a, axis=0).max() > 100  # the joints did move


def test_bad_arguments_raise(robot: RobotConfig) -> None:
    with pytest.raises(BusError, match="one distinct servo ID"):
        ServoTwin(["r_knee", "l_knee"], [13])
    with pytest.raises(BusError, match="direction"):
        ServoTwin(["r_knee"], [13], direction=[2])
    with pytest.raises(BusError, match="joints not in the model.*no_such"):
        ServoTwin(["no_such"], [1])
    with pytest.raises(BusError, match="start\\(\\) needs realtime"):
        ServoTwin(["r_knee"], [13]).start()


def test_harness_holds_the_torso(robot: RobotConfig) -> None:
    twin = ServoTwin(robot.joint_names, [j.id for j in robot.joints], harness=True,
                     harness_lift_m=0.05, initial_q=robot.standing_q())
    twin.bus.advance(1.0)
    twin.bus.sync()  # torque off: limp legs, the torso hangs on the stand
    assert twin.pelvis_height() == pytest.approx(twin.standing_height + 0.05, abs=5e-3)
    assert twin.torso_tilt_deg() < 1.0


def test_realtime_mode_follows_the_wall_clock(robot: RobotConfig) -> None:
    with ServoTwin(robot.joint_names, [j.id for j in robot.joints], realtime=True,
                   initial_q=robot.standing_q()) as twin:
        start = time.monotonic()
        time.sleep(0.3)
        sim, wall = twin.sim_time, time.monotonic() - start
    assert 0.0 < sim <= wall + 0.01
    assert not twin.running


def test_serve_twin_on_a_pty(robot: RobotConfig) -> None:
    ready = threading.Event()
    stop = threading.Event()
    info: dict[str, object] = {}

    def on_ready(path: str, twin: ServoTwin) -> None:
        info["path"], info["twin"] = path, twin
        ready.set()

    server = threading.Thread(target=serve_twin, args=(robot.joint_names,
                                                       [j.id for j in robot.joints]),
                              kwargs={"initial_q": robot.standing_q(), "on_ready": on_ready,
                                      "stop": stop, "poll_s": 0.05}, daemon=True)
    server.start()
    try:
        assert ready.wait(10.0)
        port = sdk.PortHandler(str(info["path"]))
        assert port.openPort() and port.setBaudRate(2_000_000)
        packet = sdk.PacketHandler(2.0)
        j = robot.index("head_pan")
        sid = robot.joints[j].id
        assert packet.write1ByteTxRx(port, sid, TORQUE, 1)[0] == sdk.COMM_SUCCESS
        goal = 2048 + int(0.5 * TICKS_PER_RAD)
        assert packet.write4ByteTxRx(port, sid, GOAL, goal)[0] == sdk.COMM_SUCCESS
        time.sleep(0.8)
        value, result, _ = packet.read4ByteTxRx(port, sid, PRESENT_POS)
        port.closePort()
        assert result == sdk.COMM_SUCCESS
        assert abs(value - goal) < 0.05 * TICKS_PER_RAD
    finally:
        stop.set()
        server.join(10.0)
    assert not server.is_alive()


def _read_line(proc: subprocess.Popen[str], timeout: float) -> str:
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], timeout)
    line = proc.stdout.readline().strip() if ready else ""
    if not line:
        proc.kill()
        _, err = proc.communicate(timeout=15)
        pytest.fail(f"mock-bus --twin printed no device path; stderr: {err.strip()}")
    return line


def test_mock_bus_twin_command(robot: RobotConfig) -> None:
    """``fpca-robot mock-bus --robot configs/op3.toml --twin`` serves the twin on a pty."""
    proc = subprocess.Popen([sys.executable, "-m", "fpca_robot", "mock-bus", "--robot",
                             str(robot.source), "--twin"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "MUJOCO_GL": "egl"})
    try:
        path = _read_line(proc, 30.0)
        assert path.startswith("/dev/"), path
        port = sdk.PortHandler(path)
        assert port.openPort() and port.setBaudRate(2_000_000)
        packet = sdk.PacketHandler(2.0)
        sid = robot.joints[robot.index("r_knee")].id
        value, result, _ = packet.read4ByteTxRx(port, sid, PRESENT_POS)
        assert result == sdk.COMM_SUCCESS
        q = robot.standing_q()[robot.index("r_knee")]
        assert abs(value - (2048 + q * TICKS_PER_RAD)) < 0.1 * TICKS_PER_RAD  # standing
        port.closePort()
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=15)
    assert proc.returncode == 0, err
