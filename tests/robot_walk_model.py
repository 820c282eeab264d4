"""A robot model of four built-in walk cycles retargeted by foot IK (not balanced), for tests."""

from __future__ import annotations

from pathlib import Path

from fpca_robot.robot.config import RobotConfig


def ik_walk_model(folder: Path, robot: RobotConfig) -> Path:
    """Fit and save the model in ``folder``; return its path."""
    from fpca_robot.demo.family import generate_clip
    from fpca_robot.model.robot_file import save_robot_model
    from fpca_robot.model.robot_model import RobotMotionModel
    from fpca_robot.retarget import retarget

    trajs = [retarget(generate_clip("walk", seed=0, clip_index=i, n_cycles=1, fps=30.0),
                      robot, "ik", periodic=True).trajectory for i in range(4)]
    path = folder / "walk_robot.npz"
    save_robot_model(RobotMotionModel.fit_trajectories(
        trajs, names=[f"walk_{i:03d}" for i in range(4)], n_components=2), path)
    return path
