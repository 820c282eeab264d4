"""The robot.

Its typed configuration (TOML), the servo figures taken from :mod:`hw`'s tables, and robot
joint trajectories and their files.
"""

from fpca_robot.robot.config import JointSpec, RobotConfig
from fpca_robot.robot.config_toml import load_robot

__all__ = ["JointSpec", "RobotConfig", "load_robot"]
