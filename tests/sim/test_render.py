"""``fpca-robot render``: offscreen video that shows the robot, written atomically.

Rendering runs in a fresh interpreter, as a user's command does, with ``MUJOCO_GL`` and
the display unset: the command must pick an offscreen back end by itself.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest
import validation_cases as cases
from PIL import Image

from fpca_robot.demo.family import generate_clip
from fpca_robot.retarget import retarget
from fpca_robot.robot import load_robot
from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.trajectory import save_trajectory
from sim.model import load_scene
from sim.render import RenderError, frame_indices, render_video


@pytest.fixture(scope="module")
def op3() -> RobotConfig:
    return load_robot("op3")


def _render(*argv: str) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY", "PYOPENGL_PLATFORM")}
    return subprocess.run([sys.executable, "-m", "fpca_robot", "render", *argv],
                          capture_output=True, text=True, env=env, timeout=240)


def _robot_pixels(frame: np.ndarray) -> tuple[int, int]:
    """(light-grey shell pixels, green stance-mark pixels) in the central half."""
    h, w = frame.shape[:2]
    centre = frame[h // 4:3 * h // 4, w // 4:3 * w // 4].astype(int)
    r, g, b = centre[..., 0], centre[..., 1], centre[..., 2]
    shell = (r > 150) & (g > 150) & (b > 150) & (np.abs(r - b) < 40)
    green = (g > 120) & (g > r + 60) & (g > b + 40)
    return int(shell.sum()), int(green.sum())


def test_gif_of_standing_shows_the_robot_and_its_stance_feet(op3: RobotConfig,
                                                             tmp_path: Path) -> None:
    traj = cases.save_case(tmp_path / "stand.npz", cases.standing(op3, seconds=1.0))
    out = tmp_path / "stand.gif"
    done = _render(str(traj), "-o", str(out), "--width", "240", "--height", "180",
                   "--fps", "10")
    assert done.returncode == 0, done.stderr
    assert "11 frames at 10 fps, 240x180" in done.stdout
    with Image.open(out) as gif:        # Pillow merges identical frames, adding durations
        durations = []
        for k in range(gif.n_frames):
            gif.seek(k)
            durations.append(gif.info["duration"])
    assert sum(durations) == pytest.approx(1100, abs=20)
    frame = np.asarray(imageio.mimread(out)[0])[..., :3]
    assert frame.shape == (180, 240, 3) and frame.std() > 20
    shell, green = _robot_pixels(frame)
    assert shell > 300 and green > 20
    assert not list(tmp_path.glob(".stand.gif*"))


def test_mp4_of_a_retargeted_walk_follows_the_robot(op3: RobotConfig, tmp_path: Path) -> None:
    walk = retarget(generate_clip("walk", seed=0, n_cycles=3, fps=30.0), op3, "ik")
    traj = tmp_path / "walk.npz"
    save_trajectory(traj, walk.trajectory)
    out = tmp_path / "walk.mp4"
    done = _render(str(traj), "-o", str(out), "--width", "320", "--height", "240",
                   "--fps", "10")
    assert done.returncode == 0, done.stderr
    frames = [np.asarray(f) for f in imageio.mimread(out, format="FFMPEG")]
    assert len(frames) == 30 and frames[0].shape == (240, 320, 3)
    travel = np.linalg.norm(walk.trajectory.root_pos[-1, :2] - walk.trajectory.root_pos[0, :2])
    assert travel > 0.3                                   # it walks out of a fixed view...
    for frame in (frames[0], frames[15], frames[-1]):     # ...but the camera follows
        assert frame.std() > 20 and _robot_pixels(frame)[0] > 150
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean() > 2.0


def test_physics_render_shows_the_fall(op3: RobotConfig, tmp_path: Path) -> None:
    traj = cases.save_case(tmp_path / "lean.npz", cases.leaning(op3))
    out = tmp_path / "lean.mp4"
    done = _render(str(traj), "-o", str(out), "--physics", "--width", "160", "--height",
                   "120", "--fps", "4")
    assert done.returncode == 0, done.stderr
    assert "fell at t =" in done.stderr
    frames = [np.asarray(f) for f in imageio.mimread(out, format="FFMPEG")]
    assert len(frames) == 11
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean() > 2.0


def test_bad_outputs_are_refused_and_leave_nothing(op3: RobotConfig, tmp_path: Path) -> None:
    traj = cases.save_case(tmp_path / "stand.npz", cases.standing(op3, seconds=0.2))
    keep = tmp_path / "keep.mp4"
    keep.write_bytes(b"old")
    for extra in (["-o", str(tmp_path / "walk.avi")],
                  ["-o", str(keep), "--width", "321"]):
        done = _render(str(traj), *extra)
        assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
        assert len(done.stderr.strip().splitlines()) == 1
    assert keep.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.mp4", "stand.npz"]


def test_frame_indices_pick_the_nearest_sample() -> None:
    t = np.arange(31) / 30.0
    np.testing.assert_array_equal(frame_indices(t, 10.0), np.arange(0, 31, 3))
    np.testing.assert_array_equal(frame_indices(t, 30.0), np.arange(31))
    assert frame_indices([0.0], 25.0).tolist() == [0]
    with pytest.raises(RenderError, match="positive"):
        frame_indices(t, 0.0)


def test_render_video_checks_its_arguments_before_rendering(tmp_path: Path) -> None:
    model = load_scene()
    qpos = np.tile(model.qpos0, (3, 1))
    with pytest.raises(RenderError, match="unknown video format"):
        render_video(model, qpos, [0.0, 0.1, 0.2], tmp_path / "x.webm")
    with pytest.raises(RenderError, match="expected"):
        render_video(model, qpos[:, :5], [0.0, 0.1, 0.2], tmp_path / "x.gif")
    assert list(tmp_path.iterdir()) == []
