"""``fpca-robot play --stabilizer`` on a robot whose IMU says it has fallen: stop, torque off."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest

from fpca_robot.cli import main
from fpca_robot.cli.common import exit_status
from fpca_robot.robot import load_robot
from hw.emulator import VirtualBus
from hw.opencr import OpenCrEmulator
from hw.ports import PtyBridge
from hw.streamer import StopReason

REPO = Path(__file__).resolve().parents[2]
OP3 = str(REPO / "configs" / "op3.toml")
pytestmark = pytest.mark.usefixtures("no_bus_left_open")


def test_every_stop_reason_has_its_exit_status() -> None:
    expected = {"completed": 0, "duration": 0, "stop_command": 0, "interrupted": 130,
                "terminated": 130, "imu_lost": 2, "hardware_error": 2, "read_failures": 2,
                "port_lost": 2, "tracking_error": 2, "safety": 2, "fallen": 2,
                "overheating": 2, "electrical_shock": 2, "motor_encoder": 2, "overload": 2,
                "input_voltage": 2}
    assert {str(r): exit_status(r) for r in StopReason} == expected


def test_play_stops_a_fallen_robot_with_torque_off_and_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    robot = load_robot(OP3, require_mjcf=False)
    t = np.arange(0.0, 1.0, 0.01)
    path = tmp_path / "stand.npz"
    np.savez(path, t=t, q=np.tile(robot.standing_q(), (t.size, 1)),
             joint_names=np.array(robot.joint_names), fps=np.float64(100))
    vbus = VirtualBus(clock=time.monotonic)
    for j in robot.joints:
        vbus.add_servo(j.id, return_delay_time=0)
    board = OpenCrEmulator()
    vbus.add_device(board)
    board.set_imu((0.0, 0.0, 0.0), (0.0, 0.0, 9.80665), (math.radians(70.0), 0.0, 0.0))
    with PtyBridge(vbus) as bridge:
        code = main(["play", str(path), "--robot", OP3, "--port", bridge.path,
                     "--stabilizer", "--json"])
    captured = capsys.readouterr()
    assert code == 2
    stats = json.loads(captured.out)
    assert stats["stopped_reason"] == "fallen" and stats["final_torque"] == "off"
    assert stats["max_tilt_deg"] == pytest.approx(70.0, abs=0.05)
    errors = [line for line in captured.err.splitlines() if ": error: " in line]
    assert len(errors) == 1, captured.err
    assert "stopped (fallen)" in errors[0] and "torso tilt 70.0 deg" in errors[0]
    assert "45 deg limit" in errors[0]
    assert not any(s.torque for s in vbus.servos.values())
