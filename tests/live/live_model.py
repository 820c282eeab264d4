"""A small robot gait model for the live tests: cycles of the OP3's leg joints, fitted."""

from __future__ import annotations

import numpy as np

from fpca_robot.model.robot_model import RobotMotionModel
from fpca_robot.robot import load_robot
from fpca_robot.robot.config import RobotConfig


def gait_cycles(robot: RobotConfig, n_clips: int = 6, frames: int = 100,
                seed: int = 0) -> list[np.ndarray]:
    """Leg swings about the standing pose, amplitudes varying per clip [rad], (T, J) each."""
    rng = np.random.default_rng(seed)
    stand = robot.standing_q()
    names = robot.joint_names
    tau = np.arange(frames) / frames
    clips = []
    for _ in range(n_clips):
        amp, lift = rng.uniform(0.05, 0.25), rng.uniform(0.0, 0.2)
        q = np.tile(stand, (frames, 1))
        for side, shift in (("l", 0.0), ("r", 0.5)):
            ph = 2 * np.pi * (tau + shift)
            sign = 1.0 if side == "l" else -1.0
            q[:, names.index(f"{side}_hip_pitch")] += sign * amp * np.sin(ph)
            q[:, names.index(f"{side}_knee")] += sign * lift * (1 - np.cos(ph)) / 2
            q[:, names.index(f"{side}_ank_pitch")] += sign * 0.5 * amp * np.sin(ph)
        q[:, names.index("l_sho_pitch")] += amp * np.sin(2 * np.pi * tau)
        clips.append(q)
    return clips


def live_model(cycle_s: float = 1.2) -> tuple[RobotMotionModel, RobotConfig]:
    """The fitted model (Fourier, 2 components) and the OP3 config."""
    robot = load_robot("op3", require_mjcf=False)
    clips = gait_cycles(robot)
    model = RobotMotionModel.fit(clips, robot.joint_names, [cycle_s] * len(clips),
                                 n_basis=9, n_components=2)
    return model, robot


def stepping_model(cycle_s: float = 1.2) -> tuple[RobotMotionModel, RobotConfig]:
    """A model whose feet lift in turn (each leg bends in its half cycle, foot flat).

    Bending a leg by ``d`` at the knee and ``d / 2`` at the hip and ankle (the standing
    pose's proportions) shortens it, so its foot leaves the floor (a few cm at the peak).
    """
    robot = load_robot("op3", require_mjcf=False)
    rng = np.random.default_rng(1)
    stand, names = robot.standing_q(), robot.joint_names
    tau = np.arange(100) / 100
    clips = []
    for _ in range(5):
        lift, swing = rng.uniform(0.4, 0.7), rng.uniform(0.0, 0.3)
        q = np.tile(stand, (tau.size, 1))
        q[:, names.index("l_sho_pitch")] += swing * np.sin(2 * np.pi * tau)
        for side, shift, sign in (("l", 0.0, 1.0), ("r", 0.5, -1.0)):
            d = lift * np.clip(np.sin(2 * np.pi * (tau - shift)), 0.0, None) ** 2
            q[:, names.index(f"{side}_knee")] += sign * d
            q[:, names.index(f"{side}_hip_pitch")] -= sign * d / 2
            q[:, names.index(f"{side}_ank_pitch")] += sign * d / 2
        clips.append(q)
    model = RobotMotionModel.fit(clips, names, [cycle_s] * len(clips), n_basis=11,
                                 n_components=2)
    return model, robot
