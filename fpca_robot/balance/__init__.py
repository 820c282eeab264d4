"""Balance: walks the robot can stand on its own feet, and a stabilizer that keeps it up.

- :mod:`~fpca_robot.balance.config`: the robot config's ``[balance]`` and ``[stabilizer]``
  tables;
- :mod:`~fpca_robot.balance.footsteps`: footsteps and support phases from the contacts;
- :mod:`~fpca_robot.balance.preview`: ZMP preview control (Kajita et al. 2003);
- :mod:`~fpca_robot.balance.plan`: feet, ZMP reference, CoM, pelvis and leg IK;
- :mod:`~fpca_robot.balance.walk`: balance-aware retargeting of a walk at a feasible pace;
- :mod:`~fpca_robot.balance.stabilizer`: the closed-loop torso stabilizer (numpy only).
"""

from fpca_robot.balance.config import (
    BalanceConfig,
    StabilizerGains,
    balance_config,
    fall_tilt_deg,
    stabilizer_gains,
)
from fpca_robot.balance.stabilizer import Stabilizer

__all__ = ["BalanceConfig", "Stabilizer", "StabilizerGains", "balance_config",
           "fall_tilt_deg", "stabilizer_gains"]
