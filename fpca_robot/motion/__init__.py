"""Human motion.

The Motion value type, skeletons and their roles, rotations, kinematics, BVH reading and
writing, gait cycles, foot contacts and the root path from contacts. Nothing here needs
MuJoCo: the human side of the pipeline stands on this package alone.
"""

from fpca_robot.motion.motion import Motion, Skeleton

__all__ = ["Motion", "Skeleton"]
