"""What a retargeting returns: the trajectory, its limit report and the corrections."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fpca_robot.retarget.calibration import Calibration
from fpca_robot.retarget.limits import JointLimits, LimitReport
from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.trajectory import Trajectory

__all__ = ["RetargetResult", "joint_limits"]

FloatArray = NDArray[np.float64]


def joint_limits(robot: RobotConfig) -> JointLimits:
    """The robot's position and velocity limits as a :class:`JointLimits`."""
    lower, upper = robot.position_limits()
    return JointLimits(robot.joint_names, lower, upper, robot.velocity_limits())


@dataclass(frozen=True, eq=False)
class RetargetResult:
    """A retargeted motion and how it was obtained.

    Attributes:
        trajectory: the robot trajectory, inside the limits.
        report: what the limits changed.
        method: ``"map"`` or ``"ik"``.
        foot_errors_m: per output sample, left and right ankle distance from the scaled
            human ankle path [m], shape (T', 2).
        scale: robot leg length over human leg length.
        calibration: the human skeleton's calibration.
        source: the human motion's name.
        solver: the IK solver (``"batch"``, ``"mink"``), or ``None`` for the map method.
        corrections: what the corrections did (JSON-ready): ``periodic``, ``ground``,
            ``foot_separation_m``, ``arm_clearance``, ``smoothing``,
            ``torque_time_scale`` (the slow-down for the torque limits on top of
            ``time_scale``; 1.0 without torque scaling) and ``torque_scaling``.
    """

    trajectory: Trajectory
    report: LimitReport
    method: str
    foot_errors_m: FloatArray
    scale: float
    calibration: Calibration
    source: str
    solver: str | None = None
    corrections: dict[str, Any] = field(default_factory=dict)

    def foot_error_mm(self) -> dict[str, float]:
        """Median and max foot-path error [mm]."""
        e = self.foot_errors_m * 1000.0
        return {"median": float(np.median(e)), "max": float(e.max())}

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (the ``retarget --json`` report)."""
        traj = self.trajectory
        return {
            "source": self.source,
            "method": self.method,
            "solver": self.solver,
            "frames": traj.n_frames,
            "fps": traj.fps,
            "duration_s": traj.duration,
            "joint_names": list(traj.joint_names),
            "convention": self.calibration.convention,
            "rest_pose": self.calibration.rest_mode,
            "scale": self.scale,
            "foot_error_mm": self.foot_error_mm(),
            **self.report.to_json(),
            **self.corrections,
        }
