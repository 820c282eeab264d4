"""``fpca-robot play --stabilizer``: the IMU read over the bus each cycle, goals corrected."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from fpca_robot.cli import main
from fpca_robot.robot import load_robot
from hw.emulator import VirtualBus
from hw.ports import PtyBridge

REPO = Path(__file__).resolve().parents[2]
OP3 = str(REPO / "configs" / "op3.toml")
pytestmark = pytest.mark.usefixtures("no_bus_left_open")


@pytest.fixture(scope="module")
def traj(tmp_path_factory: pytest.TempPathFactory) -> Path:
    robot = load_robot(OP3, require_mjcf=False)
    t = np.arange(0.0, 0.6, 0.01)
    q = np.tile(robot.standing_q(), (t.size, 1))
    q[:, robot.index("r_sho_pitch")] += 0.3 * np.sin(2 * np.pi * t)
    path = tmp_path_factory.mktemp("traj") / "wave.npz"
    np.savez(path, t=t, q=q, joint_names=np.array(robot.joint_names), fps=np.float64(100))
    return path


def test_play_mock_with_the_stabilizer_reads_the_imu_every_cycle(
        traj: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["play", str(traj), "--robot", OP3, "--mock", "--stabilizer", "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "stabilizer on (IMU at ID 200)" in captured.err
    stats = json.loads(captured.out)
    assert stats["stopped_reason"] == "completed"
    assert stats["imu_failures"] == 0 and stats["imu_reads"] == stats["cycles"] > 50
    assert stats["limit_violations_sent"] == 0
    stab = stats["stabilizer"]
    assert stab["foot_load"] == "planned support"
    assert stab["fresh_imu_cycles"] >= stats["cycles"] - 1
    # the emulated IMU reads upright and still: nothing to correct
    assert stab["max_correction_rad"] < 1e-3


def test_play_with_the_stabilizer_and_no_imu_on_the_bus_is_one_line_exit_2(
        traj: Path, capsys: pytest.CaptureFixture[str]) -> None:
    robot = load_robot(OP3, require_mjcf=False)
    vbus = VirtualBus(clock=time.monotonic)
    for j in robot.joints:
        vbus.add_servo(j.id, return_delay_time=0)
    with PtyBridge(vbus) as bridge:
        code = main(["play", str(traj), "--robot", OP3, "--port", bridge.path,
                     "--stabilizer"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    errors = [line for line in err if ": error: " in line]
    assert len(errors) == 1 and "200" in errors[0], err
    assert not any("Traceback" in line for line in err)
    assert not any(s.torque for s in vbus.servos.values())
