"""``fpca-robot calibrate`` over a pty with scripted input, and the calibration files.

The servos are emulated in this process behind a pseudo-terminal (:class:`hw.ports.PtyBridge`,
real time); the command runs as a separate process on that ``/dev/pts/N`` with its
standard input scripted, as a user at the keyboard would answer.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fpca_robot.errors import ConfigError
from fpca_robot.robot import load_robot
from fpca_robot.robot.calibration_file import read_calibration, write_calibration
from hw.emulator import VirtualBus
from hw.ports import PtyBridge
from hw.units import ServoGroup

REPO = Path(__file__).resolve().parents[2]
OP3 = str(REPO / "configs" / "op3.toml")
RAD_PER_TICK = 2 * math.pi / 4096


def _bridge(errors_ticks: dict[str, int]) -> tuple[PtyBridge, VirtualBus]:
    """The OP3's servos held in the reference pose, each off by its assembly error."""
    robot = load_robot(OP3, require_mjcf=False)
    group = ServoGroup(robot.servo_specs())
    ticks = group.rad_to_ticks(np.zeros(len(group)))
    vbus = VirtualBus(clock=time.monotonic)
    for spec, t in zip(group.specs, ticks.tolist(), strict=True):
        vbus.add_servo(spec.servo_id, spec.model, return_delay_time=0,
                       present_position=int(t) + errors_ticks.get(spec.name, 0))
    return PtyBridge(vbus), vbus


def _calibrate(path: str, out: Path, answer: str, *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "fpca_robot", "calibrate", "--robot", OP3,
                           "--port", path, "-o", str(out), *extra],
                          input=answer, capture_output=True, text=True, timeout=120)


def _one_line(proc: subprocess.CompletedProcess[str], fragment: str) -> None:
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    errors = [line for line in proc.stderr.splitlines() if ": error: " in line]
    assert len(errors) == 1 and fragment in errors[0], proc.stderr


def test_calibrate_over_a_pty_measures_the_offsets_and_verifies(tmp_path: Path) -> None:
    errors = {"r_sho_pitch": 37, "l_knee": -52, "head_tilt": 11, "r_ank_roll": -8}
    out = tmp_path / "op3_calibration.toml"
    bridge, vbus = _bridge(errors)
    with bridge:
        assert bridge.path is not None
        proc = _calibrate(bridge.path, out, "\n")
        assert proc.returncode == 0, proc.stderr
        assert "Hold the robot in the reference pose" in proc.stderr
        assert f"wrote {out}" in proc.stdout
        # the verification moved every joint and switched torque off again
        for servo in vbus.servos.values():
            goals = [g for _, g in servo.goal_history]
            assert goals and max(goals) - min(goals) >= 0.045 / RAD_PER_TICK
            assert not servo.torque
    cal = read_calibration(out)
    assert cal.robot == "op3" and cal.reference == "zero" and len(cal.offsets) == 20
    robot = load_robot(OP3, require_mjcf=False)
    for joint in robot.joints:
        want = joint.offset_rad + errors.get(joint.name, 0) * RAD_PER_TICK
        assert cal.offsets[joint.name] == pytest.approx(want, abs=1e-12), joint.name
    calibrated = load_robot(OP3, require_mjcf=False, calibration=out)
    assert calibrated.joints[calibrated.index("l_knee")].offset_rad == \
        pytest.approx(-52 * RAD_PER_TICK)


def test_an_offset_outside_the_servo_range_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "cal.toml"
    bridge, vbus = _bridge({"r_el": 1900})  # the elbow's range would leave 0-4095 ticks
    with bridge:
        assert bridge.path is not None
        proc = _calibrate(bridge.path, out, "\n")
        assert not any(s.torque for s in vbus.servos.values())
    _one_line(proc, "calibration refused")
    assert "r_el" in proc.stderr and not out.exists()
    assert not list(tmp_path.iterdir())  # no temporary file left


def test_a_joint_that_cannot_move_fails_the_verification(tmp_path: Path) -> None:
    out = tmp_path / "cal.toml"
    bridge, vbus = _bridge({})
    vbus.servo(15).stall()  # r_ank_pitch held: it cannot make its verification move
    with bridge:
        assert bridge.path is not None
        proc = _calibrate(bridge.path, out, "\n")
        assert not any(s.torque for s in vbus.servos.values())
    _one_line(proc, "calibration check failed")
    assert "servo id 15" in proc.stderr or "r_ank_pitch" in proc.stderr
    assert not out.exists()


def test_abort_and_end_of_input_write_nothing(tmp_path: Path) -> None:
    out = tmp_path / "cal.toml"
    bridge, _ = _bridge({})
    with bridge:
        assert bridge.path is not None
        proc = _calibrate(bridge.path, out, "q\n")
        assert proc.returncode == 130 and "aborted; nothing written" in proc.stderr
        _one_line(_calibrate(bridge.path, out, ""), "no answer on standard input")
    assert not out.exists()


def test_calibration_files_are_checked(tmp_path: Path) -> None:
    good = tmp_path / "good.toml"
    write_calibration(good, "op3", {"r_knee": 0.01})
    assert read_calibration(good).offsets == {"r_knee": 0.01}
    cases = {
        "other robot": ('[calibration]\nrobot = "nao"\n[offsets]\nr_knee = 0.0\n',
                        "is not the config's robot 'op3'"),
        "unknown joint": ('[calibration]\nrobot = "op3"\n[offsets]\ntail = 0.0\n',
                          "tail: no such joint"),
        "huge": ('[calibration]\nrobot = "op3"\n[offsets]\nr_knee = 100.0\n',
                 "r_knee: 100.0 is not an offset in [-pi, pi] rad"),
        "nan": ('[calibration]\nrobot = "op3"\n[offsets]\nr_knee = nan\n', "r_knee: nan"),
        "text": ('[calibration]\nrobot = "op3"\n[offsets]\nr_knee = "a"\n', "r_knee: 'a'"),
        "no tables": ('robot = "op3"\n', "unknown table 'robot'"),
        "range": ('[calibration]\nrobot = "op3"\n[offsets]\nr_el = 2.9\n', "r_el"),
    }
    for what, (text, fragment) in cases.items():
        bad = tmp_path / f"{what}.toml"
        bad.write_text(text)
        with pytest.raises(ConfigError) as exc:
            load_robot(OP3, require_mjcf=False, calibration=bad)
        assert fragment in str(exc.value) and str(bad) in str(exc.value), (what, exc.value)
    latin = tmp_path / "latin.toml"
    latin.write_bytes(b'[calibration]\nrobot = "op\xe9"\n')
    with pytest.raises(ConfigError, match="not UTF-8"):
        read_calibration(latin)


def test_a_calibration_beside_the_config_is_taken_by_the_commands(tmp_path: Path) -> None:
    config = tmp_path / "op3.toml"
    shutil.copy(OP3, config)
    assert load_robot(config, require_mjcf=False, beside=True).joints[0].offset_rad == 0.0
    write_calibration(tmp_path / "calibration.toml", "op3", {"r_sho_pitch": 0.02})
    robot = load_robot(config, require_mjcf=False, beside=True)
    assert robot.joints[robot.index("r_sho_pitch")].offset_rad == 0.02
    assert load_robot(config, require_mjcf=False).joints[0].offset_rad == 0.0  # not asked
    write_calibration(tmp_path / "calibration.toml", "nao", {"r_sho_pitch": 0.02})
    assert load_robot(config, require_mjcf=False, beside=True).joints[0].offset_rad == 0.0


@pytest.mark.parametrize("command", [["play", "x.npz", "--mock"], ["validate", "x.npz"],
                                     ["mock-bus"]])
def test_commands_take_a_calibration_file(command: list[str], tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    from fpca_robot.cli import build_parser, main

    bad = tmp_path / "cal.toml"
    bad.write_text('[calibration]\nrobot = "op3"\n[offsets]\nr_knee = 9.0\n')
    robot = load_robot(OP3, require_mjcf=False)
    t = np.arange(0.0, 0.2, 0.01)
    traj = tmp_path / "x.npz"
    np.savez(traj, t=t, q=np.tile(robot.standing_q(), (t.size, 1)),
             joint_names=np.array(robot.joint_names), fps=np.float64(100))
    command = [str(traj) if c == "x.npz" else c for c in command]
    argv = [*command, "--robot", OP3, "--calibration", str(bad)]
    assert build_parser().parse_args(argv).calibration == bad
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "r_knee: 9.0 is not an offset" in err[0], err
    assert build_parser().parse_args(["retarget", "a.bvh", "-o", "b.npz", "--calibration",
                                      str(bad)]).calibration == bad
