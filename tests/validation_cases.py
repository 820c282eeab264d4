"""Robot trajectories with known faults, built as plain arrays (t, q, names, root path).

Each builder returns a dict with the trajectory file's fields: ``t`` (T,) s, ``q`` (T, J)
rad, ``joint_names`` (J,), ``fps``, and optionally ``root_pos`` (T, 3) m and ``root_quat``
(T, 4) wxyz.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from fpca_robot.robot.config import RobotConfig
from sim import model as sm

FPS = 30.0
Case = dict[str, Any]


def _case(q: np.ndarray, names: tuple[str, ...], **root: np.ndarray) -> Case:
    t = np.arange(q.shape[0]) / FPS
    return {"t": t, "q": q, "joint_names": np.asarray(names, dtype=np.str_),
            "fps": np.float64(FPS), **root}


def save_case(path: Path, case: Case) -> Path:
    np.savez(path, **case)
    return path


def _ramp(n: int, start: int, stop: int) -> np.ndarray:
    """0 before ``start``, 1 after ``stop``, a smoothstep between (shape (n,))."""
    s = np.clip((np.arange(n) - start) / (stop - start), 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def _quat_pitch(angle: float) -> np.ndarray:
    """Rotation about +Y (the top of the torso tips towards +X, forward), wxyz."""
    return np.array([np.cos(angle / 2), 0.0, np.sin(angle / 2), 0.0])


def standing(robot: RobotConfig, seconds: float = 2.0) -> Case:
    n = int(round(seconds * FPS)) + 1
    return _case(np.tile(robot.standing_q(), (n, 1)), robot.joint_names)


def outside_limits(robot: RobotConfig) -> Case:
    """Standing, with the head turned 0.229 rad past its 1.571 rad limit."""
    case = standing(robot)
    case["q"][:, robot.index("head_pan")] = 1.8
    return case


def jump(robot: RobotConfig) -> Case:
    """Standing; the head turns 0.5 rad between two samples at t = 1 s."""
    case = standing(robot)
    case["q"][30:, robot.index("head_pan")] += 0.5
    return case


def sinking(robot: RobotConfig, depth: float = 0.03) -> Case:
    """Standing, with a root path 3 cm too low: the soles are 3 cm inside the floor."""
    case = standing(robot)
    n = case["q"].shape[0]
    z = sm.pelvis_height_on_floor(sm.load_scene(robot.scene_path), robot.standing_dict())
    case["root_pos"] = np.tile([0.0, 0.0, z - depth], (n, 1))
    case["root_quat"] = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    return case


def crossed_legs(robot: RobotConfig) -> Case:
    """The hips adduct by 0.25 rad each over 1 s, driving the lower legs through each other."""
    case = standing(robot)
    s = _ramp(case["q"].shape[0], 0, 30)
    case["q"][:, robot.index("r_hip_roll")] = -0.25 * s
    case["q"][:, robot.index("l_hip_roll")] = 0.25 * s
    return case


def leaning(robot: RobotConfig, hips: float = 0.3, ankles: float = 0.4) -> Case:
    """Over 1 s the body leans forward (ankles) and bows (hips), soles flat and fixed.

    The root path pitches by ``hips + ankles``; the hips and ankles compensate so the feet
    stay flat where they stood; the centre of mass ends ~5 cm ahead of the toes.
    """
    names = robot.joint_names
    n = int(round(2.5 * FPS)) + 1
    s = _ramp(n, 0, 30)
    q = np.tile(robot.standing_q(), (n, 1))
    q[:, robot.index("r_hip_pitch")] += hips * s
    q[:, robot.index("l_hip_pitch")] -= hips * s
    q[:, robot.index("r_ank_pitch")] -= ankles * s
    q[:, robot.index("l_ank_pitch")] += ankles * s
    model = sm.load_scene(robot.scene_path)
    data = mujoco.MjData(model)
    z0 = sm.pelvis_height_on_floor(model, robot.standing_dict())
    sm.set_pose(model, data, robot.standing_dict(), root_pos=(0, 0, z0))
    sole0 = data.site("l_sole").xpos[:2].copy()
    root_pos = np.zeros((n, 3))
    root_quat = np.zeros((n, 4))
    for k in range(n):
        quat = _quat_pitch((hips + ankles) * s[k])
        pose = dict(zip(names, q[k], strict=True))
        z = sm.pelvis_height_on_floor(model, pose, root_quat=quat)
        sm.set_pose(model, data, pose, root_pos=(0, 0, z), root_quat=quat)
        root_pos[k] = (*(sole0 - data.site("l_sole").xpos[:2]), z)
        root_quat[k] = quat
    return _case(q, names, root_pos=root_pos, root_quat=root_quat)


def sliding(robot: RobotConfig, distance: float = 0.05) -> Case:
    """Standing while the root glides 5 cm forward: both stance feet slide with it."""
    case = standing(robot)
    n = case["q"].shape[0]
    z = sm.pelvis_height_on_floor(sm.load_scene(robot.scene_path), robot.standing_dict())
    root = np.tile([0.0, 0.0, z], (n, 1))
    root[:, 0] = distance * _ramp(n, 10, 50)
    case["root_pos"] = root
    return case


HARD_FAILURES = {
    "standing": set(),
    "outside_limits": {"position_limit"},
    "jump": {"velocity_limit", "joint_torque"},
    "sinking": {"floor_penetration"},
    "crossed_legs": {"self_collision"},
    "leaning": {"physics_upright"},
}
"""The hard checks each case must fail, and only those."""

BUILDERS = {"standing": standing, "outside_limits": outside_limits, "jump": jump,
            "sinking": sinking, "crossed_legs": crossed_legs, "leaning": leaning}
