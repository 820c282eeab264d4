"""Stance feet of a replayed robot trajectory.

Stance comes from :mod:`fpca_robot.motion.contacts` (heel and toe points, height and speed
thresholds with hysteresis) on the replayed foot sites, heights measured from the known
floor, with thresholds scaled to a child-sized robot and speeds to the motion's own foot
speed.

Positions [m] in the world frame (Z up); times [s].
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.motion.contacts import ContactParams, clean_phases, point_contact
from fpca_robot.robot.terrain import Staircase
from sim.kinematics import FEET, FootNames, Replay, replay

__all__ = [
    "MIN_SPEED_FACTOR",
    "REFERENCE_FOOT_SPEED",
    "ROBOT_CONTACT_PARAMS",
    "foot_stance",
    "frames_stance",
    "speed_scaled_params",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

ROBOT_CONTACT_PARAMS = ContactParams(height_on=0.012, height_off=0.02, speed_on=0.3,
                                     speed_off=0.5, min_stance_s=0.1, min_swing_s=0.05,
                                     air_margin=0.03)
"""Contact thresholds for a ~0.5 m humanoid: heights about a third of a human's (leg
length), speeds about half (its square root: equal Froude number). The speeds are those of
a motion whose feet reach :data:`REFERENCE_FOOT_SPEED`; :func:`foot_stance` scales them to
each motion's own foot speed."""

REFERENCE_FOOT_SPEED = 1.5
"""95th percentile of the foot points' speed [m/s] that the speed thresholds of
:data:`ROBOT_CONTACT_PARAMS` belong to."""

MIN_SPEED_FACTOR = 0.2
"""Smallest factor applied to the speed thresholds (0.06 m/s to touch down): below it a
near-still motion's thresholds would call a sliding foot a swing."""


def speed_scaled_params(points: Sequence[ArrayLike], t: ArrayLike, *,
                        params: ContactParams = ROBOT_CONTACT_PARAMS,
                        reference_speed: float = REFERENCE_FOOT_SPEED,
                        min_factor: float = MIN_SPEED_FACTOR) -> ContactParams:
    """Contact thresholds with the speeds scaled to the motion's own foot speed.

    The factor is the 95th percentile of the points' frame-to-frame speed over
    ``reference_speed`` (at least ``min_factor``), so that slowing a motion down by a time
    scale lowers the speed thresholds with it and its swing phases stay swing.

    Args:
        points: foot point trajectories [m], each shape (T, 3).
        t: sample times [s], shape (T,).
        params: thresholds at the reference speed.
        reference_speed: foot speed [m/s] that ``params`` belong to.
        min_factor: smallest factor applied.

    Returns:
        ``params`` with ``speed_on`` and ``speed_off`` scaled.
    """
    ta = np.asarray(t, dtype=np.float64)
    if ta.size < 2 or not points:
        return params
    dt = np.diff(ta)[:, None]
    speeds = np.concatenate([np.linalg.norm(np.diff(np.asarray(p, dtype=np.float64), axis=0),
                                            axis=1) / dt[:, 0] for p in points])
    factor = max(float(np.percentile(speeds, 95)) / reference_speed, min_factor)
    return replace(params, speed_on=params.speed_on * factor,
                   speed_off=params.speed_off * factor)


def _rate(t: FloatArray) -> float:
    if t.size < 2:
        return 1.0
    return float(1.0 / np.median(np.diff(t)))


def foot_stance(replay: Replay, t: ArrayLike, *, feet: Sequence[FootNames] = FEET,
                params: ContactParams = ROBOT_CONTACT_PARAMS,
                floor_z: float | None = 0.0, relative_speed: bool = True,
                terrain: Staircase | None = None) -> BoolArray:
    """Stance (True) or swing per frame and foot.

    A foot is in stance while its heel or its toe is in contact
    (:func:`fpca_robot.motion.contacts.point_contact`: slow and near the floor, with hysteresis;
    heights are measured from the known floor, so a trajectory that dips into it does not shift
    the reference); swing gaps and stances shorter than the parameters' minimum durations
    are merged into their neighbours. With ``relative_speed`` the speed thresholds follow
    the motion's own foot speed (:func:`speed_scaled_params`): a motion slowed down by a
    time scale keeps its stance and swing phases.

    Args:
        replay: kinematics recording each foot's heel and toe sites.
        t: sample times [s], shape (T,).
        feet: the feet, in output column order.
        params: contact thresholds (speeds at :data:`REFERENCE_FOOT_SPEED`).
        floor_z: floor height [m]; ``None``: each still run of a point rests at its own
            level (no known floor: stairs whose heights are not known yet).
        relative_speed: scale the speed thresholds to the motion's foot speed.
        terrain: heights are measured from the tread under each point instead of from
            ``floor_z``.

    Returns:
        Stance flags, shape (T, F).
    """
    ta = np.asarray(t, dtype=np.float64)
    fps = _rate(ta)
    n = ta.shape[0]
    min_stance = int(np.ceil(params.min_stance_s * fps - 1e-9))
    min_swing = int(np.ceil(params.min_swing_s * fps - 1e-9))
    if relative_speed:
        params = speed_scaled_params([replay.sites[s] for f in feet for s in (f.heel, f.toe)],
                                     ta, params=params)
    stance = np.zeros((n, len(feet)), dtype=bool)
    for i, f in enumerate(feet):
        on = np.zeros(n, dtype=bool)
        for site in (f.heel, f.toe):
            p = replay.sites[site]
            ground = floor_z if terrain is None else terrain.height_at(p[:, :2])
            on |= point_contact(p, fps, up=2, params=params, ground=ground)
        stance[:, i] = clean_phases(on, min_stance, min_swing)
    return stance


def frames_stance(model: object, qpos: ArrayLike, t: ArrayLike) -> BoolArray | None:
    """Stance flags of model coordinates replayed (:func:`foot_stance`), for video marks.

    Args:
        model: the compiled scene (``mujoco.MjModel``).
        qpos: model coordinates per sample, shape (T, nq).
        t: sample times [s], shape (T,).

    Returns:
        Stance flags, shape (T, F), or ``None`` for a single frame.
    """
    ta = np.asarray(t, dtype=np.float64)
    if ta.size < 2:
        return None
    return foot_stance(replay(model, np.asarray(qpos, dtype=np.float64)), ta)
