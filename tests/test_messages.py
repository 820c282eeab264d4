"""Error messages name the real file and read plainly (numbers as plain floats)."""

from __future__ import annotations

import io
import pickle
from contextlib import redirect_stderr
from pathlib import Path

import numpy as np
import pytest
import validation_cases as cases

from fpca_robot.cli import main
from fpca_robot.errors import ModelFileError, TrajectoryFileError
from fpca_robot.model.motion_file import read_npz
from fpca_robot.robot import load_robot
from fpca_robot.robot.trajectory import Trajectory, load_trajectory, trajectory_source

REPO = Path(__file__).resolve().parents[1]
OP3 = REPO / "configs" / "op3.toml"
HIERARCHY = "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n}\n"


def _error(argv: list[str]) -> str:
    err = io.StringIO()
    with redirect_stderr(err):
        code = main(argv)
    lines = [line for line in err.getvalue().splitlines() if ": error: " in line]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err.getvalue()
    return lines[0]


def test_a_trajectory_made_from_an_input_names_it() -> None:
    with trajectory_source("trajectory made from walk.bvh"), \
            pytest.raises(TrajectoryFileError) as exc:
        Trajectory(np.arange(3.0), np.zeros((3, 1)), ("a",), 1.0,
                   root_pos=np.full((3, 3), np.nan))
    assert str(exc.value).startswith("trajectory made from walk.bvh: field 'root_pos' has "
                                     "NaN or infinity at sample 0")
    with pytest.raises(TrajectoryFileError, match="^<trajectory>: field 'root_pos'"):
        Trajectory(np.arange(3.0), np.zeros((3, 1)), ("a",), 1.0, root_pos=np.zeros((3, 2)))


def test_the_command_line_names_its_input_in_built_trajectories(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import fpca_robot.robot.root_estimate as root_estimate

    path = cases.save_case(tmp_path / "t.npz",
                           cases.standing(load_robot(OP3, require_mjcf=False), seconds=0.5))
    real = root_estimate.trajectory_with_root

    def broken(traj: Trajectory, root: np.ndarray) -> Trajectory:
        return real(traj, np.full_like(root, np.inf))  # an estimate gone wrong

    monkeypatch.setattr(root_estimate, "trajectory_with_root", broken)
    line = _error(["root", str(path), "-o", str(tmp_path / "out.npz")])
    assert f"error: trajectory made from {path}: field 'root_pos' has NaN or infinity" in line


def test_numbers_in_messages_are_plain_floats(tmp_path: Path) -> None:
    path = tmp_path / "t.npz"
    np.savez(path, t=np.array([0.0, 0.15, 0.15]), q=np.zeros((3, 1)),
             joint_names=np.array(["a"]), fps=np.float64(10))
    with pytest.raises(TrajectoryFileError) as exc:
        load_trajectory(path)
    assert "at sample 2 (0.15 then 0.15)" in str(exc.value)
    assert "np.float64" not in str(exc.value)


@pytest.mark.parametrize(("text", "expected"), [
    (HIERARCHY + "motion\nFrames: 1\n", "found 'motion'; expected the keyword MOTION, in "
     "capitals"),
    (HIERARCHY + "MOTION Frames: 1\nMOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0\n",
     "MOTION shares its line with other text; expected the MOTION keyword alone on its line"),
    (HIERARCHY + "}\nMOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0\n",
     "found '}'; expected the MOTION line"),
])
def test_what_follows_the_hierarchy_is_said_plainly(text: str, expected: str,
                                                    tmp_path: Path) -> None:
    clip = tmp_path / "c.bvh"
    clip.write_text(text)
    line = _error(["skeleton", str(clip)])
    assert f"{clip}:7: after the root joint's closing '}}': {expected}" in line
    assert "expected MOTION" not in line


@pytest.mark.parametrize("value", ['""', "42"])
def test_a_bad_mjcf_key_is_named_once(value: str, tmp_path: Path) -> None:
    config = tmp_path / "robot.toml"
    config.write_text(OP3.read_text().replace('mjcf = "package://sim/robot.xml"',
                                              f"mjcf = {value}"))
    line = _error(["robot", str(config)])
    assert line.count("[robot] mjcf:") == 1 and line.count(str(config)) == 1, line
    assert "is not a non-empty string" in line


def test_pickles_are_refused_as_pickles_and_junk_as_junk(tmp_path: Path) -> None:
    pickled = tmp_path / "p.npz"
    pickled.write_bytes(pickle.dumps({"t": [0.0]}))
    objects = tmp_path / "o.npz"
    np.savez(objects, t=np.array([0.0, None], dtype=object), q=np.zeros((2, 1)),
             joint_names=np.array(["a"]), fps=np.float64(10))
    junk = tmp_path / "j.npz"
    junk.write_text("junk")
    for read, what, error in ((load_trajectory, "trajectory", TrajectoryFileError),
                              (read_npz, "model", ModelFileError)):
        with pytest.raises(error) as exc:
            read(str(pickled))
        assert str(exc.value) == (f"{pickled}: holds pickled Python objects, which are not "
                                  f"loaded for safety; expected a {what} .npz file")
        with pytest.raises(error, match="an array in it holds pickled Python objects, which "
                           "are not loaded for safety"):
            read(str(objects))
        with pytest.raises(error, match=r"not a \w+ .npz file \(neither a zip archive"):
            read(str(junk))
    line = _error(["info", str(pickled)])
    assert "pickled Python objects, which are not loaded for safety" in line
    assert "corrupt or truncated" not in line
