"""``play --mock`` with a stalled servo: it overheats and the stream stops safely.

The stalled servo (a mechanical stop where it stands) presses toward a goal 0.3 rad away
(inside the 0.5 rad tracking limit) at its full stall current; with the thermal time
constant shortened to 0.5 s (``--mock-thermal-tau``; the XM430-W350's own is 100 s, 78 s
from 35 C to its 80 C limit) it reaches the Temperature Limit in about 0.4 s of stall, the
firmware's Overheating shutdown drops its torque and sets the Alert bit, and ``play``
stops: ``stopped_reason`` overheating, ``stopped_servo`` and ``stopped_joint`` the servo,
the detail naming it, its temperature and limit, torque off, exit 2 with one line.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from fpca_robot.cli import main
from fpca_robot.robot import load_robot

REPO = Path(__file__).resolve().parents[2]
OP3 = str(REPO / "configs" / "op3.toml")
STALLED = "r_knee"
pytestmark = pytest.mark.usefixtures("no_bus_left_open")


@pytest.fixture(scope="module")
def hold(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    """A standing pose held for 4 s, the stalled joint's goal 0.3 rad from where it stands."""
    robot = load_robot(OP3, require_mjcf=False)
    t = np.arange(0.0, 4.0, 0.01)
    q = np.tile(robot.standing_q(), (t.size, 1))
    j = robot.index(STALLED)
    q[:, j] += 0.3 if robot.standing_q()[j] + 0.3 <= robot.joints[j].max_rad else -0.3
    path = tmp_path_factory.mktemp("traj") / "hold.npz"
    np.savez(path, t=t, q=q, joint_names=np.array(robot.joint_names), fps=np.float64(100))
    return path, robot.joints[j].id


def _errors(text: str) -> list[str]:
    lines = text.strip().splitlines()
    assert not any("Traceback" in line for line in lines), text
    return [line for line in lines if ": error: " in line]


def test_a_stalled_servo_overheats_and_play_stops_safely(
        hold: tuple[Path, int], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path, servo_id = hold
    stats_path = tmp_path / "stats.json"
    code = main(["play", str(path), "--robot", OP3, "--mock", "--mock-stall", str(servo_id),
                 "--mock-thermal-tau", "0.5", "--stats-json", str(stats_path)])
    captured = capsys.readouterr()
    assert code == 2
    stats = json.loads(stats_path.read_text())
    assert stats["stopped_reason"] == "overheating", stats["stop_detail"]
    assert (stats["stopped_servo"], stats["stopped_joint"]) == (servo_id, STALLED)
    assert re.match(rf"servo {servo_id} \({STALLED}\) overheating, .*limit 80 C.* \(Hardware "
                    r"Error Status 0x04, on mock at \d+ bps\); torque off until it is rebooted$",
                    stats["stop_detail"]), stats["stop_detail"]
    assert stats["final_torque"] == "off" and stats["limit_violations_sent"] == 0
    assert stats["cycles"] < 4.0 * 125  # stopped well before the end
    errors = _errors(captured.err)
    assert errors == [f"fpca-robot play: error: stopped: {stats['stop_detail']}"]
    assert captured.out.startswith("overheating: ") and captured.out.rstrip().endswith(
        "torque off")


def test_stall_options_are_checked(hold: tuple[Path, int],
                                   capsys: pytest.CaptureFixture[str]) -> None:
    path, _ = hold
    code = main(["play", str(path), "--robot", OP3, "--mock", "--mock-stall", "99"])
    errors = _errors(capsys.readouterr().err)
    assert code == 2 and len(errors) == 1 and "--mock-stall 99" in errors[0]
    code = main(["play", str(path), "--robot", OP3, "--port", "/dev/null", "--mock-stall", "1"])
    errors = _errors(capsys.readouterr().err)
    assert code == 2 and len(errors) == 1 and "need --mock" in errors[0]
    with pytest.raises(SystemExit) as exc:
        main(["play", str(path), "--robot", OP3, "--mock", "--mock-thermal-tau", "0"])
    assert exc.value.code == 2 and "must be a time" in capsys.readouterr().err
