"""One compiled robot scene per robot description, shared by every user of the model.

Retargeting (the fixed-base robot), validation, video and the servo twin (the robot on the
floor, or welded to a stand) all ask :func:`compiled` for their MuJoCo model, which compiles
each MJCF variant once per process and file version (a changed file is compiled again);
:func:`robot_scene` checks the compiled scene against the config's joints and limits.
The models are shared: a caller that changes a model (its gains, masses, equality data)
works on ``copy.deepcopy(model)``, which costs about a tenth of a compile.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from fpca_robot.errors import ConfigError, TrajectoryFileError
from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.trajectory import Trajectory

__all__ = ["Prepared", "RobotScene", "Variant", "check_against_mjcf", "check_where_modelled",
           "compiled", "prepare", "robot_scene"]

FloatArray = NDArray[np.float64]

Variant = Literal["model", "fixed_base", "stand"]
"""How an MJCF file is compiled: as it is (``"model"``), with its free joints removed
(``"fixed_base"``, the torso fixed in the world) or with a mocap stand welded to the torso
(``"stand"``, a robot on a test stand)."""

STAND_BODY = "twin_stand"
"""Name of the stand (a mocap body) of the ``"stand"`` variant."""

_CACHE: dict[tuple[str, int, str, str], Any] = {}
_LOCK = threading.Lock()


def compiled(path: str | os.PathLike[str], variant: Variant = "model", *,
             torso: str = "torso") -> Any:
    """The MJCF file compiled (once per process, file version and variant).

    Args:
        path: the MJCF file.
        variant: see :data:`Variant`.
        torso: the root body the stand is welded to (``"stand"`` only).

    Returns:
        The shared ``mujoco.MjModel``; copy it before changing it.

    Raises:
        sim.errors.SimError: the file is missing or does not compile (the message names it).
    """
    from sim import model as sim_model

    target = Path(path).resolve()
    try:
        stamp = target.stat().st_mtime_ns
    except OSError:
        stamp = -1          # load_model names the missing file
    key = (str(target), stamp, variant, torso if variant == "stand" else "")
    with _LOCK:
        model = _CACHE.get(key)
        if model is None:
            if variant == "model":
                model = sim_model.load_model(target)
            elif variant == "fixed_base":
                model = sim_model.load_fixed_base(target)
            else:
                model = sim_model.load_with_stand(target, torso=torso, stand_body=STAND_BODY)
            _CACHE[key] = model
    return model


@dataclass(frozen=True)
class RobotScene:
    """The compiled models of one robot description.

    Attributes:
        config: the robot.
        scene: the robot on the floor (the config's scene file), checked against the
            config's joints and position limits (``mujoco.MjModel``, shared).
    """

    config: RobotConfig
    scene: Any

    @property
    def fixed_base(self) -> Any:
        """The robot's MJCF with the torso fixed (``mujoco.MjModel``, shared)."""
        return compiled(self.config.mjcf_path, "fixed_base")

    def on_stand(self, torso: str = "torso") -> Any:
        """The scene with a mocap stand welded to ``torso`` (``mujoco.MjModel``, shared)."""
        assert self.config.scene_path is not None      # checked by robot_scene
        return compiled(self.config.scene_path, "stand", torso=torso)

    def prepare(self, traj: Trajectory, *, where: str = "<trajectory>") -> Prepared:
        """Lay ``traj`` out on the scene (see :func:`prepare`)."""
        return prepare(self.config, traj, where=where)


def check_against_mjcf(config: RobotConfig) -> dict[str, Any]:
    """Check a robot description against its MJCF (and scene).

    The one check every command that simulates or retargets the robot makes: the same
    hinge joints, equal joint ranges and axes, and a position actuator named after every
    joint in the MJCF; the same joints and ranges in the scene.

    Returns:
        ``{"model_check": "ok", "total_mass_kg": float, "mjcf_joints": int}``.

    Raises:
        sim.errors.ModelMismatchError: joints, ranges, axes or actuators differ.
        sim.errors.SimError: the MJCF or the scene does not compile.
    """
    import mujoco

    from sim import model as sim_model

    model = compiled(config.mjcf_path)
    label = str(config.mjcf_path)
    lower, upper = config.position_limits()
    axes = np.array([j.axis for j in config.joints])
    sim_model.check_model_against_limits(model, config.joint_names, lower, upper, axes=axes,
                                         label=label)
    sim_model.check_actuators(model, config.joint_names, label=label)
    if config.scene_path is not None:
        sim_model.check_model_against_limits(compiled(config.scene_path), config.joint_names,
                                             lower, upper, label=str(config.scene_path))
    return {"model_check": "ok", "total_mass_kg": float(mujoco.mj_getTotalmass(model)),
            "mjcf_joints": len(sim_model.hinge_joint_names(model))}


def check_where_modelled(config: RobotConfig) -> str | None:
    """:func:`check_against_mjcf` for the commands that need no model (``play``...).

    A robot on the bus needs no MJCF, so a missing one is not an error; but where the
    config names an MJCF that exists and MuJoCo imports, the config gets the same check
    as for every other command (an axis or range that disagrees is refused).

    Returns:
        ``None`` when checked; else one line saying what was not checked and why (the
        MJCF or the scene is missing, or MuJoCo is not installed).

    Raises:
        sim.errors.ModelMismatchError / SimError: as :func:`check_against_mjcf`.
    """
    import dataclasses

    mjcf = config.mjcf_path
    if not mjcf.is_file():
        return (f"{mjcf}: MJCF model not found, so the config's joints, ranges and axes are "
                "not checked against it")
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return f"mujoco is not installed, so the config is not checked against {mjcf}"
    scene = config.scene_path
    if scene is not None and not scene.is_file():
        check_against_mjcf(dataclasses.replace(config, scene=None))
        return f"{scene}: scene not found; the config is checked against {mjcf} only"
    check_against_mjcf(config)
    return None


def robot_scene(config: RobotConfig) -> RobotScene:
    """The robot's compiled scene, the config checked against its MJCF and scene.

    Raises:
        ConfigError: the config names no scene (a model with a floor).
        sim.errors.SimError: the MJCF or the scene does not compile.
        sim.errors.ModelMismatchError: joints, ranges, axes or actuators differ from the
            config (:func:`check_against_mjcf`).
    """
    if config.scene_path is None:
        raise ConfigError(f"robot {config.name}: the simulation needs a scene (robot on a "
                          "floor); set 'scene' in the [robot] table")
    check_against_mjcf(config)
    return RobotScene(config, compiled(config.scene_path))


@dataclass(frozen=True)
class Prepared:
    """A trajectory in the config's joint order, on the config's model.

    Attributes:
        model: the compiled scene (``mujoco.MjModel``).
        joint_names: config joint order, shape (J,).
        t: sample times [s], shape (T,).
        q: joint angles [rad] in config order, shape (T, J).
        qpos: model coordinates with the root path, shape (T, nq).
        root_pos: root path [m], shape (T, 3).
        root_quat: root orientation wxyz, shape (T, 4).
        root_source: ``"trajectory"`` or ``"floor-fit"``.
        fps: the trajectory's sample rate [1/s].
        goals: the servo goals [rad] in config order, shape (T, J) (``q`` plus the
            trajectory's ``goal_offset``, if any): what physics playback drives.
    """

    model: Any
    joint_names: tuple[str, ...]
    t: FloatArray
    q: FloatArray
    qpos: FloatArray
    root_pos: FloatArray
    root_quat: FloatArray
    root_source: str
    fps: float
    goals: FloatArray | None = None


def _reorder(config: RobotConfig, traj: Trajectory, where: str) -> FloatArray:
    names = list(traj.joint_names)
    missing = [n for n in config.joint_names if n not in names]
    extra = [n for n in names if n not in config.joint_names]
    if missing or extra:
        raise TrajectoryFileError(f"{where}: field 'joint_names' does not match robot "
                                  f"{config.name}: missing {missing}, unknown {extra}")
    cols = [names.index(n) for n in config.joint_names]
    return np.asarray(traj.q[:, cols], dtype=np.float64)


def prepare(config: RobotConfig, traj: Trajectory, *,
            where: str = "<trajectory>") -> Prepared:
    """Lay a trajectory out on the config's compiled scene (:func:`robot_scene`).

    Raises:
        ConfigError: the config names no scene (a model with a floor).
        TrajectoryFileError: the trajectory's joints are not the robot's.
        sim.errors.ModelMismatchError: the scene's joints or ranges differ from the config.
    """
    from sim import kinematics

    model = robot_scene(config).scene
    q = _reorder(config, traj, where)
    names = config.joint_names
    if traj.root_pos is not None:
        root_pos = np.asarray(traj.root_pos, dtype=np.float64)
        root_quat = (np.tile([1.0, 0.0, 0.0, 0.0], (traj.n_frames, 1))
                     if traj.root_quat is None else np.asarray(traj.root_quat))
        source = "trajectory"
    else:
        root_pos, root_quat = kinematics.floor_fit_root(model, q, names,
                                                        root_quat=traj.root_quat)
        source = "floor-fit"
    qpos = kinematics.trajectory_qpos(model, q, names, root_pos, root_quat)
    goals = q if traj.goal_offset is None else q + _reorder(
        config, Trajectory(traj.t, traj.goal_offset, traj.joint_names, traj.fps), where)
    return Prepared(model, names, np.asarray(traj.t, dtype=np.float64), q, qpos, root_pos,
                    root_quat, source, float(traj.fps), goals)
