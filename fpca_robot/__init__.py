"""fpca-robot: functional-PCA motion synthesis for servo humanoids.

The motion side: :class:`~fpca_robot.motion.motion.Motion` and BVH input/output, pre-processing,
bases, functional PCA, synthesis, retargeting, the built-in demo gait family and the
``fpca-robot`` command line. The MuJoCo side is the :mod:`sim` package, the Dynamixel
side the :mod:`hw` package.
"""

from fpca_robot.errors import FpcaRobotError
from fpca_robot.motion.motion import Motion, Skeleton

__all__ = ["FpcaRobotError", "Motion", "Skeleton", "__version__"]

__version__ = "0.1.0"
