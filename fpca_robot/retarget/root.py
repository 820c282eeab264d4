"""The robot's root (torso) path from the human pelvis, scaled.

Retargeting holds the pelvis at the origin for the joints; this module carries the path
separately: the torso's orientation is the human body frame's, and its position puts the
midpoint of the robot's hip points on the human's mid-hip point scaled by the leg-length
ratio, in a Z-up world (robot frame: X forward, Y left, Z up).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fpca_robot.motion.kinematics import global_transforms, to_y_up_metres
from fpca_robot.motion.motion import Motion
from fpca_robot.motion.rotations import matrix_to_quat, quat_continuity
from fpca_robot.retarget.calibration import BODY_TO_ROBOT, Calibration

__all__ = ["root_path"]

FloatArray = NDArray[np.float64]


def root_path(motion: Motion, calib: Calibration, scale: float,
              hip_mid: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Torso position and orientation over time.

    Args:
        motion: the human motion.
        calib: its calibration.
        scale: robot leg length over human leg length.
        hip_mid: midpoint of the robot's hip points in the torso frame [m], shape (3,).

    Returns:
        ``(root_pos, root_quat)``: positions [m], shape (T, 3), and unit quaternions
        ``wxyz``, shape (T, 4), continuous in sign.
    """
    skel = motion.skeleton
    glob_r, glob_p = global_transforms(motion)
    file_to_project = to_y_up_metres(np.eye(3), skel).T / skel.unit_m
    pelvis = calib.roles["pelvis"]
    frame = file_to_project @ glob_r[:, pelvis] @ calib.segment_frames[pelvis]
    rot = BODY_TO_ROBOT @ frame @ BODY_TO_ROBOT.T
    mid = 0.5 * (glob_p[:, calib.roles["l_hip"]] + glob_p[:, calib.roles["r_hip"]])
    mid_world = to_y_up_metres(mid, skel) @ BODY_TO_ROBOT.T
    pos = scale * mid_world - rot @ np.asarray(hip_mid, dtype=np.float64)
    return pos, quat_continuity(matrix_to_quat(rot))
