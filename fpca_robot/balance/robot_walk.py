"""Balance for a walk made in robot space (``robot-synth --balance``, robot-model sweeps).

A robot motion model (``robot-fit``) synthesizes joint trajectories only: no root path and
no human skeleton. :func:`balance_robot_walk` turns such a trajectory into the source the
balance planner takes from a human retargeting, then re-plans it exactly as
``retarget --balance`` does (:func:`~fpca_robot.balance.retarget.balanced_retarget`):

1. the root path comes from the robot's own foot contacts
   (:func:`~fpca_robot.robot.root_estimate.estimate_trajectory_root` on the heel and toe
   sites: stance feet pinned, the lowest sole on the floor), the torso upright;
2. the legs and arms are found through the robot config's joint map for the built-in
   skeleton (``[map.builtin]``, or a table written in roles: :func:`robot_calibration`),
   so the IK legs and the arm clearance are the ones a retargeted walk gets;
3. footsteps from those contacts, the stride scaled (at most ``[balance]``
   ``stride_scale``, lowered until the legs reach), ZMP preview CoM, crouched pelvis, legs
   re-solved by IK, the arms and head keeping the synthesized angles; then the limits,
   optional smoothing and torque time scaling. A periodic (one-cycle) trajectory is
   repeated ``[balance]`` ``cycles`` times between a still start and stop.

The stride is scaled from the synthesized one: for a model fitted on cycles that were
balanced already (``retarget --balance --periodic``), whose stride is already scaled,
pass a ``config`` with ``stride_scale = 1`` to keep it.

Units: positions [m], angles [rad], times [s].
"""

from __future__ import annotations

import functools

import numpy as np

from fpca_robot.balance.config import BalanceConfig
from fpca_robot.balance.retarget import balanced_retarget
from fpca_robot.errors import RetargetError
from fpca_robot.motion.motion import Motion
from fpca_robot.retarget.calibration import Calibration, calibrate
from fpca_robot.retarget.limits import apply_limits
from fpca_robot.retarget.result import RetargetResult, joint_limits
from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.trajectory import Trajectory

__all__ = ["balance_robot_walk", "robot_calibration", "robot_source"]

CONVENTION = "builtin"
"""The naming whose ``[map.*]`` table tells the robot's legs and arms."""


@functools.lru_cache(maxsize=4)
def _reference(name: str) -> tuple[Motion, Calibration]:
    from fpca_robot.demo.skeleton import builtin_skeleton

    skel = builtin_skeleton()
    rot = np.broadcast_to(np.eye(3), (1, skel.n_joints, 3, 3)).copy()
    motion = Motion(skel, rot, np.asarray(skel.offsets, dtype=np.float64)[None].copy(), 30.0,
                    name=name)
    return motion, calibrate(motion, CONVENTION)


def robot_calibration() -> Calibration:
    """The built-in skeleton's calibration: which robot joints are legs and arms."""
    return _reference("<robot trajectory>")[1]


def robot_source(traj: Trajectory, robot: RobotConfig, *,
                 where: str = "<robot trajectory>") -> RetargetResult:
    """A robot trajectory as the planner's source: root from foot contacts, torso upright.

    Args:
        traj: joint angles in the robot's joint order (a ``root_pos`` is replaced).
        robot: the robot config (its MJCF, with the heel and toe sites).
        where: the trajectory's name, for messages and the report's ``source``.

    Raises:
        RetargetError: joints not in the robot's order, or too few frames.
        ConfigError: no ``[map.*]`` table of the robot tells its legs and arms.
    """
    from fpca_robot.robot.root_estimate import estimate_trajectory_root
    from fpca_robot.robot.scene import compiled

    if traj.joint_names != robot.joint_names:
        raise RetargetError(f"{where}: joints {list(traj.joint_names)} are not robot "
                            f"{robot.name!r}'s, in its order ({', '.join(robot.joint_names)})")
    if traj.n_frames < 4:
        raise RetargetError(f"{where}: {traj.n_frames} frame(s); balancing needs a walk")
    upright = Trajectory(traj.t, traj.q, traj.joint_names, traj.fps)
    root = estimate_trajectory_root(upright, compiled(robot.mjcf_path)).root
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (traj.n_frames, 1))
    source = Trajectory(traj.t, traj.q, traj.joint_names, traj.fps, np.asarray(root), quat)
    _, report = apply_limits(source, joint_limits(robot))
    calib = _reference(where)[1]
    return RetargetResult(source, report, "ik", np.zeros((traj.n_frames, 2)), 1.0, calib,
                          where, "batch", {"ground": True})


def balance_robot_walk(traj: Trajectory, robot: RobotConfig, *, periodic: bool = False,
                       smooth: bool = False, torque_scale: bool = False,
                       config: BalanceConfig | None = None,
                       where: str = "<robot trajectory>") -> RetargetResult:
    """Re-plan a robot-space walk for balance (see the module docstring).

    Args:
        traj: the walk's joint angles, robot joint order (one cycle when ``periodic``).
        robot: the robot config.
        periodic: ``traj`` is one cycle; the plan repeats it ``cycles`` times.
        smooth: limit accelerations by smoothing.
        torque_scale: slow the pace until the joint torques fit.
        config: the balance settings; default the robot's ``[balance]`` table.
        where: the trajectory's name (the report's ``source``).

    Returns:
        The balanced walk and its report (``zmp_margin_mm``, ``stride_scale``,
        ``speed_m_per_s``, ``balance``, ... as ``retarget --balance``).

    Raises:
        RetargetError: as :func:`robot_source`, or the walk cannot be balanced (no double
            support, legs that cannot reach: :func:`~fpca_robot.balance.walk.balance_walk`).
    """
    source = robot_source(traj, robot, where=where)
    motion = _reference(where)[0]
    return balanced_retarget(motion, robot, source, periodic=periodic, smooth=smooth,
                             torque_scale=torque_scale, config=config)
