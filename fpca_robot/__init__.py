"""fpca-robot: functional-PCA motion synthesis for servo humanoids.

The public API, imported on first use so that ``import fpca_robot`` stays light:

- motions: :class:`Motion`, :class:`Skeleton`, :func:`read_bvh`, :func:`write_bvh`;
- models: :class:`MotionModel` (the paper's FPCA model of a motion family),
  :class:`Synthesizer` (coefficients, key poses, transitions), :class:`RobotMotionModel`;
- the robot: :func:`load_robot`, :class:`RobotConfig`, :class:`Trajectory`,
  :func:`load_trajectory`, :func:`save_trajectory`;
- the pipeline: :func:`retarget`, :func:`validate_trajectory`, :func:`run_demo`.

The subpackages hold the rest (``motion``, ``fda``, ``model``, ``robot``, ``retarget``,
``validation``, ``twin``, ``demo``, ``sweep``, ``cli``); the MuJoCo side is the :mod:`sim`
package, the Dynamixel side the :mod:`hw` package.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from fpca_robot.errors import FpcaRobotError

if TYPE_CHECKING:
    from fpca_robot.demo.pipeline import run_demo
    from fpca_robot.model.motion_model import MotionModel
    from fpca_robot.model.robot_model import RobotMotionModel
    from fpca_robot.model.synthesis import Synthesizer
    from fpca_robot.motion.bvh import read_bvh, write_bvh
    from fpca_robot.motion.motion import Motion, Skeleton
    from fpca_robot.retarget import retarget
    from fpca_robot.robot.config import RobotConfig
    from fpca_robot.robot.config_toml import load_robot
    from fpca_robot.robot.trajectory import Trajectory, load_trajectory, save_trajectory
    from fpca_robot.validation.validate import validate_trajectory

__all__ = ["FpcaRobotError", "Motion", "MotionModel", "RobotConfig", "RobotMotionModel",
           "Skeleton", "Synthesizer", "Trajectory", "__version__", "load_robot",
           "load_trajectory", "read_bvh", "retarget", "run_demo", "save_trajectory",
           "validate_trajectory", "write_bvh"]

__version__ = "0.1.0"

_LAZY: dict[str, str] = {
    "Motion": "fpca_robot.motion.motion",
    "Skeleton": "fpca_robot.motion.motion",
    "read_bvh": "fpca_robot.motion.bvh",
    "write_bvh": "fpca_robot.motion.bvh",
    "MotionModel": "fpca_robot.model.motion_model",
    "RobotMotionModel": "fpca_robot.model.robot_model",
    "Synthesizer": "fpca_robot.model.synthesis",
    "RobotConfig": "fpca_robot.robot.config",
    "load_robot": "fpca_robot.robot.config_toml",
    "Trajectory": "fpca_robot.robot.trajectory",
    "load_trajectory": "fpca_robot.robot.trajectory",
    "save_trajectory": "fpca_robot.robot.trajectory",
    "retarget": "fpca_robot.retarget",
    "validate_trajectory": "fpca_robot.validation.validate",
    "run_demo": "fpca_robot.demo.pipeline",
}


def __getattr__(name: str) -> Any:
    """Import a public name's module on first use."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'fpca_robot' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
