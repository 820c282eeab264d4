"""``fpca-robot scan`` and ``fpca-robot play``: bad input gives one line and exit 2."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fpca_robot.cli import main
from fpca_robot.robot import load_robot
from hw.bus import DynamixelBus
from hw.emulator import VirtualBus
from hw.ports import PtyBridge

REPO = Path(__file__).resolve().parents[2]
OP3 = str(REPO / "configs" / "op3.toml")
pytestmark = pytest.mark.usefixtures("no_bus_left_open")


@pytest.fixture(scope="module")
def traj(tmp_path_factory: pytest.TempPathFactory) -> Path:
    robot = load_robot(OP3, require_mjcf=False)
    t = np.arange(0.0, 0.8, 0.01)
    q = np.tile(robot.standing_q(), (t.size, 1))
    q[:, robot.index("r_sho_pitch")] += 0.4 * np.sin(2 * np.pi * t)
    q[:, robot.index("head_pan")] += 0.3 * np.sin(2 * np.pi * t)
    path = tmp_path_factory.mktemp("traj") / "wave.npz"
    np.savez(path, t=t, q=q, joint_names=np.array(robot.joint_names), fps=np.float64(100))
    return path


def _servo_bridge(ids: range) -> PtyBridge:
    vbus = VirtualBus(clock=time.monotonic)
    for servo_id in ids:
        vbus.add_servo(servo_id, return_delay_time=0)
    return PtyBridge(vbus)


def _eventually_torque_off(bridge: PtyBridge) -> None:
    """Every servo's torque is off once the bridge has delivered the last bytes."""
    deadline = time.monotonic() + 2.0
    while any(s.torque for s in bridge.bus.servos.values()):
        assert time.monotonic() < deadline, "torque left on"
        time.sleep(0.01)


def _one_line_error(capsys: pytest.CaptureFixture[str], code: int, fragment: str) -> None:
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    errors = [line for line in err if ": error: " in line]
    assert len(errors) == 1 and fragment in errors[0], err
    assert not any("Traceback" in line for line in err)


def test_play_mock_streams_and_writes_stats(traj: Path, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str],
                                            stream_issue_keys: tuple[str, ...]) -> None:
    stats_path = tmp_path / "stats.json"
    code = main(["play", str(traj), "--robot", OP3, "--mock", "--stats-json", str(stats_path)])
    out = capsys.readouterr().out
    assert code == 0, out
    assert out.startswith("completed:")
    stats = json.loads(stats_path.read_text())
    assert set(stream_issue_keys) <= set(stats)
    assert stats["stopped_reason"] == "completed" and stats["limit_violations_sent"] == 0
    assert stats["rate_hz_target"] == 125.0 and stats["cycles"] > 100
    assert stats["read_mode"] == "fast_sync_read" and len(stats["joints"]) == 20


def test_play_through_a_pty_and_scan_it(traj: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with _servo_bridge(range(1, 21)) as bridge:
        assert bridge.path is not None
        assert main(["scan", "--port", bridge.path, "--json"]) == 0
        listing = json.loads(capsys.readouterr().out)
        assert [s["id"] for s in listing["servos"]] == list(range(1, 21))
        assert listing["servos"][0]["model"] == "XM430-W350"
        code = main(["play", str(traj), "--robot", OP3, "--port", bridge.path, "--json",
                     "--on-stop", "torque_off"])
        report = json.loads(capsys.readouterr().out)
        assert code == 0 and report["stopped_reason"] == "completed"
        assert report["final_torque"] == "off"
        _eventually_torque_off(bridge)


def test_missing_port(traj: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["play", str(traj), "--robot", OP3, "--port", "/dev/ttyFPCA_missing"])
    _one_line_error(capsys, code, "port /dev/ttyFPCA_missing cannot be opened")


def test_busy_port(capsys: pytest.CaptureFixture[str]) -> None:
    with _servo_bridge(range(1, 3)) as bridge:
        assert bridge.path is not None
        with DynamixelBus(bridge.path):
            code = main(["scan", "--port", bridge.path])
    _one_line_error(capsys, code, "is busy")


def test_unsupported_baud(traj: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _one_line_error(capsys, main(["scan", "--port", "/dev/null", "--baud", "250000"]),
                    "baud rate 250000 is not supported")
    _one_line_error(capsys, main(["play", str(traj), "--robot", OP3, "--mock",
                                  "--baud", "4500000"]), "baud rate 4500000 is not supported")


def test_trajectory_joints_not_in_config(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "tail.npz"
    t = np.arange(0.0, 0.5, 0.01)
    np.savez(path, t=t, q=np.zeros((t.size, 2)), joint_names=np.array(["head_pan", "tail"]),
             fps=np.float64(100))
    code = main(["play", str(path), "--robot", OP3, "--mock"])
    _one_line_error(capsys, code, "joints tail are not in robot config")


def test_missing_trajectory_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["play", str(tmp_path / "none.npz"), "--robot", OP3, "--mock"])
    _one_line_error(capsys, code, "no such trajectory file")


def test_ids_that_do_not_answer_leave_torque_off(traj: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    with _servo_bridge(range(1, 18)) as bridge:
        assert bridge.path is not None
        code = main(["play", str(traj), "--robot", OP3, "--port", bridge.path])
        _one_line_error(capsys, code, "servo ids 18, 19, 20 do not answer")
        _eventually_torque_off(bridge)


def test_scan_of_an_empty_bus(capsys: pytest.CaptureFixture[str]) -> None:
    with _servo_bridge(range(0)) as bridge:
        assert bridge.path is not None
        code = main(["scan", "--port", bridge.path])
    _one_line_error(capsys, code, "no servo answers on")


def test_help_teaches(capsys: pytest.CaptureFixture[str]) -> None:
    for command in ("scan", "play"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        out = capsys.readouterr().out
        assert "examples:" in out and f"fpca-robot {command} " in out


def test_ctrl_c_during_play_stops_safely_with_status_130(tmp_path: Path) -> None:
    robot = load_robot(OP3, require_mjcf=False)
    t = np.arange(0.0, 30.0, 0.01)
    q = np.tile(robot.standing_q(), (t.size, 1))
    q[:, robot.index("head_pan")] += 0.3 * np.sin(2 * np.pi * 0.5 * t)
    path = tmp_path / "long.npz"
    np.savez(path, t=t, q=q, joint_names=np.array(robot.joint_names), fps=np.float64(100))
    stats_path = tmp_path / "stats.json"
    proc = subprocess.Popen([sys.executable, "-m", "fpca_robot", "play", str(path), "--robot",
                             OP3, "--mock", "--stats-json", str(stats_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONWARNINGS": "ignore"})
    try:
        assert proc.stderr is not None
        assert "streaming 20 joints at 125 Hz" in proc.stderr.readline()
        time.sleep(1.5)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted; torque on (holding)" in err and "Traceback" not in err
    stats = json.loads(stats_path.read_text())
    assert stats["stopped_reason"] == "interrupted" and stats["limit_violations_sent"] == 0
