"""``play``, ``mock-bus`` and ``calibrate`` check a config against its MJCF where it has one.

They need no model to drive servos, so a config whose MJCF is absent (hardware users may
have none) is used with one note; but a config that disagrees with the MJCF it names is
refused as by every other command, before any servo moves.
"""

from __future__ import annotations

import io
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest
import validation_cases as cases

from fpca_robot.cli import main
from fpca_robot.robot import load_robot

REPO = Path(__file__).resolve().parents[2]
OP3 = REPO / "configs" / "op3.toml"
SIM = REPO / "sim"
pytestmark = pytest.mark.usefixtures("no_bus_left_open")


def _config(tmp_path: Path, *, axis: str | None = None, mjcf: str | None = None) -> Path:
    text = OP3.read_text().replace('"package://sim/', f'"{SIM}/')
    if axis is not None:
        start = text.index("[joints.r_knee]")
        at = text.index("axis", start)
        text = text[:at] + f"axis = {axis}" + text[text.index("\n", at):]
    if mjcf is not None:
        text = text.replace(f'mjcf = "{SIM}/robot.xml"', f'mjcf = "{mjcf}"')
    path = tmp_path / "robot.toml"
    path.write_text(text)
    return path


@pytest.fixture()
def traj(tmp_path: Path) -> Path:
    return cases.save_case(tmp_path / "t.npz",
                           cases.standing(load_robot(OP3, require_mjcf=False), seconds=0.2))


def _run(argv: list[str]) -> tuple[int, list[str]]:
    err = io.StringIO()
    with redirect_stderr(err), redirect_stdout(io.StringIO()):
        code = main(argv)
    assert "Traceback" not in err.getvalue()
    return code, err.getvalue().strip().splitlines()


def test_an_axis_the_mjcf_disagrees_with_is_refused_before_streaming(
        tmp_path: Path, traj: Path) -> None:
    config = _config(tmp_path, axis="[1, 0, 0]")
    for argv in (["play", str(traj), "--robot", str(config), "--mock"],
                 ["mock-bus", "--robot", str(config)],
                 ["calibrate", "--robot", str(config), "--mock", "-o",
                  str(tmp_path / "cal.toml")]):
        code, lines = _run(argv)
        assert code == 2 and len(lines) == 1, (argv, lines)
        assert ": error: " in lines[0] and "r_knee" in lines[0] and "axis" in lines[0]
    assert not (tmp_path / "cal.toml").exists()


def test_a_missing_mjcf_is_one_note_and_the_stream_runs(tmp_path: Path, traj: Path) -> None:
    config = _config(tmp_path, mjcf=str(tmp_path / "absent.xml"))
    code, lines = _run(["play", str(traj), "--robot", str(config), "--mock"])
    assert code == 0, lines
    notes = [line for line in lines if ": note: " in line]
    assert notes == [f"fpca-robot play: note: {tmp_path / 'absent.xml'}: MJCF model not "
                     "found, so the config's joints, ranges and axes are not checked "
                     "against it"]


def test_a_matching_config_streams_without_a_note(tmp_path: Path, traj: Path) -> None:
    code, lines = _run(["play", str(traj), "--robot", str(_config(tmp_path)), "--mock"])
    assert code == 0 and not [line for line in lines if "note" in line], lines
