"""Torque-aware time scaling of retargeted motions."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fpca_robot.demo.family import generate_clip
from fpca_robot.errors import RetargetError
from fpca_robot.motion.bvh import write_bvh
from fpca_robot.motion.motion import Motion
from fpca_robot.retarget import RetargetResult, retarget
from fpca_robot.retarget.limits import retime_trajectory, velocity_ratio
from fpca_robot.retarget.torque_scale import peak_torque, torque_time_scale
from fpca_robot.robot import load_robot
from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.trajectory import Trajectory
from fpca_robot.validation.validate import validate_trajectory


@pytest.fixture(scope="module")
def robot() -> RobotConfig:
    return load_robot("op3")


@pytest.fixture(scope="module")
def walk() -> Motion:
    return generate_clip("walk", seed=0, n_cycles=2)


@pytest.fixture(scope="module")
def plain(walk: Motion, robot: RobotConfig) -> RetargetResult:
    return retarget(walk, robot, "ik", time_scale=True, smooth=True)


@pytest.fixture(scope="module")
def scaled(walk: Motion, robot: RobotConfig) -> RetargetResult:
    return retarget(walk, robot, "ik", time_scale=True, smooth=True, torque_scale=True)


def _torque_check(robot: RobotConfig, traj: Trajectory) -> dict[str, object]:
    return validate_trajectory(robot, traj, physics=False).check("joint_torque").as_dict()


def test_torque_scale_makes_the_validation_torque_check_pass(
        robot: RobotConfig, plain: RetargetResult, scaled: RetargetResult) -> None:
    assert not _torque_check(robot, plain.trajectory)["passed"]
    check = _torque_check(robot, scaled.trajectory)
    assert check["passed"]
    summary = scaled.summary()
    factor = summary["torque_time_scale"]
    assert factor > 1.0
    info = summary["torque_scaling"]
    assert info["within_limit"] and info["factor"] == factor
    assert info["peak_ratio_before"] > 1.0 >= info["peak_ratio_after"]
    assert info["peak_torque_after_nm"] == pytest.approx(check["value"])
    assert summary["time_scale"] == plain.summary()["time_scale"]
    assert scaled.trajectory.n_frames == int(np.floor((plain.trajectory.n_frames - 1)
                                                      * factor + 1e-9)) + 1
    assert scaled.trajectory.fps == plain.trajectory.fps
    assert scaled.foot_errors_m.shape == (scaled.trajectory.n_frames, 2)
    assert np.median(scaled.foot_errors_m) < 2.0 * np.median(plain.foot_errors_m) + 1e-3


def test_torque_scale_is_near_the_smallest_factor(robot: RobotConfig,
                                                  plain: RetargetResult,
                                                  scaled: RetargetResult) -> None:
    factor = scaled.summary()["torque_time_scale"]
    less, _ = retime_trajectory(plain.trajectory, factor / 1.05)
    assert peak_torque(robot, less).ratio > 1.0


def test_without_torque_scale_nothing_changes(walk: Motion, robot: RobotConfig,
                                              plain: RetargetResult) -> None:
    again = retarget(walk, robot, "ik", time_scale=True, smooth=True, torque_scale=False)
    np.testing.assert_array_equal(again.trajectory.q, plain.trajectory.q)
    assert again.trajectory.root_pos is not None and plain.trajectory.root_pos is not None
    np.testing.assert_array_equal(again.trajectory.root_pos, plain.trajectory.root_pos)
    summary = plain.summary()
    assert summary["torque_time_scale"] == 1.0
    assert "torque_scaling" not in summary


def test_periodic_torque_scale_keeps_one_cycle(robot: RobotConfig) -> None:
    cycle = generate_clip("walk", seed=0, n_cycles=1)
    plain = retarget(cycle, robot, "ik", time_scale=True, smooth=True, periodic=True)
    result = retarget(cycle, robot, "ik", smooth=True, periodic=True, torque_scale=True)
    factor = result.summary()["torque_time_scale"]
    n = result.trajectory.n_frames
    assert factor == pytest.approx(n / plain.trajectory.n_frames)
    assert velocity_ratio(result.trajectory.q, result.trajectory.fps,
                          robot.velocity_limits(), periodic=True).max() <= 1.0
    assert result.summary()["torque_scaling"]["within_limit"] == \
        (peak_torque(robot, result.trajectory).ratio <= 1.0)


def test_unreachable_limit_is_reported(robot: RobotConfig, plain: RetargetResult) -> None:
    def build(factor: float) -> tuple[Trajectory, float]:
        return retime_trajectory(plain.trajectory, factor)

    traj, info = torque_time_scale(build, robot, max_factor=1.05)
    assert not info.within_limit
    assert "cannot be met by slowing" in info.message
    assert info.factor in (1.0, 1.05)
    assert info.after.ratio > 1.0
    assert info.after.ratio == pytest.approx(peak_torque(robot, traj).ratio)
    with pytest.raises(RetargetError, match="maximum slow-down"):
        torque_time_scale(build, robot, max_factor=1.0)
    with pytest.raises(RetargetError, match="not a slow-down"):
        retime_trajectory(plain.trajectory, 0.5)


def test_cli_torque_scale_json(tmp_path: Path, walk: Motion) -> None:
    bvh = tmp_path / "walk.bvh"
    write_bvh(walk, bvh)
    out = tmp_path / "walk.npz"
    proc = subprocess.run([sys.executable, "-m", "fpca_robot", "retarget", str(bvh), "-o",
                           str(out), "--smooth", "--torque-scale", "--json"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report["torque_time_scale"] > 1.0
    assert report["time_scale"] > 1.0
    assert report["torque_scaling"]["within_limit"]
    assert out.exists()
    text = subprocess.run([sys.executable, "-m", "fpca_robot", "retarget", str(bvh), "-o",
                           str(out), "--smooth", "--torque-scale"],
                          capture_output=True, text=True, check=False)
    assert text.returncode == 0, text.stderr
    assert "torque scaling: x" in text.stdout
