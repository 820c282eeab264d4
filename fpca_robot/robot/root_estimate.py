"""Root translation of a robot trajectory, rebuilt from its foot contacts.

The ``l_heel``, ``l_toe``, ``r_heel`` and ``r_toe`` sites of the MuJoCo model, posed with
``q`` and ``root_quat`` (upright when absent), taken relative to the pelvis, go through the
same estimate as a human motion's feet (:func:`fpca_robot.motion.root_estimate.
estimate_from_points`); metres, Z up. The sites are on the flat sole, so the contact point
is pinned, and no stance step is replaced as a capture's jerk (the kinematics are exact).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fpca_robot.errors import TrajectoryFileError
from fpca_robot.motion.contacts import ContactParams
from fpca_robot.motion.root import RootParams
from fpca_robot.motion.root_estimate import ContactSource, RootResult, estimate_from_points
from fpca_robot.robot.trajectory import Trajectory

__all__ = ["FOOT_SITES", "estimate_trajectory_root", "robot_foot_points",
           "trajectory_with_root"]

FloatArray = NDArray[np.float64]

FOOT_SITES: tuple[tuple[str, str], tuple[str, str]] = (("l_heel", "l_toe"), ("r_heel", "r_toe"))
"""MuJoCo sites of the heel and toe of the left and right foot."""


def robot_foot_points(traj: Trajectory, model: Any,
                      progress: Callable[[int], None] | None = None) -> FloatArray:
    """Heel and toe site positions relative to the pelvis, world-oriented [m], Z up.

    Args:
        traj: the trajectory (``q`` and, if present, ``root_quat``).
        model: the compiled MuJoCo model (``mujoco.MjModel``) with the :data:`FOOT_SITES`.
        progress: called with the number of frames done since the last call.

    Returns:
        Points, shape (T, 2, 2, 3) (feet left, right; points heel, toe).

    Raises:
        ModelMismatchError: a joint or a site is missing from the model.
    """
    import mujoco

    from sim.errors import ModelMismatchError
    from sim.model import joint_addresses, set_pose

    sites = []
    for name in (s for foot in FOOT_SITES for s in foot):
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
        if sid < 0:
            raise ModelMismatchError(f"site {name!r} not in the model; root estimation needs "
                                     f"{', '.join(s for f in FOOT_SITES for s in f)}")
        sites.append(sid)
    adr = np.array([a.qpos_adr for a in joint_addresses(model, traj.joint_names).values()])
    data = mujoco.MjData(model)
    quat = traj.root_quat if traj.root_quat is not None else np.tile([1.0, 0, 0, 0],
                                                                     (traj.n_frames, 1))
    out = np.empty((traj.n_frames, 4, 3))
    for t in range(traj.n_frames):
        set_pose(model, data, root_pos=(0.0, 0.0, 0.0), root_quat=quat[t], forward=False)
        data.qpos[adr] = traj.q[t]
        mujoco.mj_kinematics(model, data)
        out[t] = data.site_xpos[sites]
        if progress is not None and (t + 1) % 100 == 0:
            progress(100)
    if progress is not None:
        progress(traj.n_frames % 100)
    return out.reshape(-1, 2, 2, 3)


def estimate_trajectory_root(traj: Trajectory, model: Any, *,
                             params: RootParams | None = None,
                             contact_params: ContactParams | None = None,
                             progress: Callable[[int], None] | None = None,
                             contacts: ContactSource = "pelvis-relative") -> RootResult:
    """Rebuild a robot trajectory's root path from its foot contacts.

    By default contacts are detected from the sites' motion relative to the pelvis, so
    ``root_pos``, where present, is only the ground truth of the metrics and the start
    position; without it the estimate starts horizontally at the origin with the lowest
    site on the floor.

    Args:
        traj: the trajectory.
        model: the compiled MuJoCo model of the robot.
        params: estimator parameters; defaults when ``None``.
        contact_params: fixed contact thresholds; when ``None`` they are scaled to the
            clip's leg length, speed and frame rate (:mod:`fpca_robot.motion.contact_scales`).
        progress: progress callback (frames done), for a progress bar.
        contacts: where stance is detected (:data:`ContactSource`); ``"input root"``
            needs ``root_pos``.

    Returns:
        The estimate, in metres, Z up.

    Raises:
        TrajectoryFileError: fewer than 2 frames; ModelMismatchError for joints or sites
            the model lacks.
    """
    if traj.n_frames < 2:
        raise TrajectoryFileError(f"trajectory has {traj.n_frames} frame(s); the root needs "
                                  "at least 2")
    rel = robot_foot_points(traj, model, progress)
    truth = None if traj.root_pos is None else np.asarray(traj.root_pos, dtype=np.float64)
    start = truth[0] if truth is not None else np.array([0.0, 0.0, -rel[0, ..., 2].min()])
    # a robot trajectory is exact kinematics, no capture: no stance step is a capture's jerk
    return estimate_from_points(rel, start, traj.fps, 2, truth, params, contact_params, contacts,
                                spikes=False)


def trajectory_with_root(traj: Trajectory, root: FloatArray) -> Trajectory:
    """The trajectory with ``root_pos`` replaced by ``root`` [m], shape (T, 3)."""
    return Trajectory(traj.t, traj.q, traj.joint_names, traj.fps, np.asarray(root),
                      traj.root_quat)

