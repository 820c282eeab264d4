"""Physics playback: the free-floating robot, driven by its position servos, follows q(t).

The robot starts at rest in the trajectory's first pose, its soles on the floor (heading and
horizontal position from the trajectory's root path when it has one). Each model timestep
the position actuators get the trajectory's angles interpolated linearly to that instant;
MuJoCo integrates everything else (contacts, friction, the servos' limited torque). The
robot has *fallen* once its torso tilts more than a limit from upright or its pelvis drops
below a fraction of the standing height.

A *controller* (any callable of the :class:`StepController` form) may correct the goals:
every ``control_period`` it gets the time, an IMU-like reading of the torso
(:class:`ImuSample`: orientation, angular rate and specific force in the torso frame), the
load on each foot and the trajectory's goal, and returns the goal the servos get, held
until the next call (as a servo bus would). This module knows nothing of the controller
beyond that form.

Units: angles [rad], tilt [deg], heights [m], times [s].
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from sim.checks import CheckResult
from sim.errors import SimError
from sim.model import joint_addresses, pelvis_height_on_floor, root_joint, warning_counts

__all__ = ["FOOT_GEOM_SETS", "ImuSample", "PlaybackResult", "StepController", "physics_checks",
           "play"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Progress = Callable[[int], None]

FOOT_GEOM_SETS: tuple[tuple[str, ...], ...] = (("l_foot", "l_foot_wide"),
                                                ("r_foot", "r_foot_wide"))
"""Sole geoms of each foot (left, right) of the packaged model, for the foot loads."""


@dataclass(frozen=True)
class ImuSample:
    """What an IMU on the torso reads.

    Attributes:
        quat: torso orientation in the world, ``wxyz``, shape (4,).
        gyro: angular velocity in the torso frame [rad/s], shape (3,).
        accel: specific force (acceleration minus gravity) in the torso frame [m/s^2],
            shape (3,); about ``(0, 0, 9.81)`` at rest upright.
    """

    quat: FloatArray
    gyro: FloatArray
    accel: FloatArray


class StepController(Protocol):
    """A per-cycle controller: sensor readings and the goal in, the corrected goal out."""

    def __call__(self, t: float, imu: ImuSample, foot_load: FloatArray,
                 goal: FloatArray) -> FloatArray:
        """The goal to send.

        Args:
            t: trajectory time [s].
            imu: the torso IMU reading.
            foot_load: normal force on each foot [N], shape (F,) (left, right).
            goal: the trajectory's joint goal [rad], shape (J,).

        Returns:
            The joint goal to send [rad], shape (J,).
        """
        ...


@dataclass(frozen=True)
class PlaybackResult:
    """What happened in a physics playback.

    Attributes:
        t: the trajectory's sample times covered (up to the fall), shape (N,) [s].
        qpos: simulated coordinates at those times, shape (N, nq).
        q: simulated joint angles [rad], shape (N, J).
        q_ref: commanded joint angles [rad], shape (N, J).
        tilt_deg: torso tilt from upright at those times [deg], shape (N,).
        pelvis_z: pelvis height [m], shape (N,).
        fell: whether the robot fell.
        fell_at_s: time of the fall [s] (trajectory clock), or ``None``.
        fall_reason: what made it a fall (tilt or pelvis height), or ``""``.
        max_tilt_deg: largest torso tilt before the fall (or over the run) [deg].
        tracking_rmse_rad: RMS joint tracking error over joints and samples [rad].
        per_joint_rmse_rad: RMS tracking error per joint [rad].
        standing_height: pelvis height the fall test is relative to [m].
        sim_time_s: simulated time [s].
        wall_time_s: wall-clock time the simulation took [s].
        warnings: MuJoCo warnings raised, ``{name: count}``.
        foot_load: normal floor force on each foot at those times [N], shape (N, F).
        controlled: whether a controller corrected the goals.
    """

    t: FloatArray
    qpos: FloatArray
    q: FloatArray
    q_ref: FloatArray
    tilt_deg: FloatArray
    pelvis_z: FloatArray
    fell: bool
    fell_at_s: float | None
    fall_reason: str
    max_tilt_deg: float
    tracking_rmse_rad: float
    per_joint_rmse_rad: dict[str, float]
    standing_height: float
    sim_time_s: float
    wall_time_s: float
    warnings: dict[str, int] = field(default_factory=dict)
    foot_load: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    controlled: bool = False

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else math.inf


def _tilt_deg(xmat: FloatArray) -> float:
    """Angle [deg] between a body's Z axis and the world's Z axis."""
    return math.degrees(math.acos(float(np.clip(xmat[8], -1.0, 1.0))))


def _foot_geom_ids(model: mujoco.MjModel, feet: Sequence[Sequence[str]]) -> IntArray:
    """Foot index of every geom (-1: not a sole), shape (ngeom,)."""
    out = np.full(model.ngeom, -1, dtype=np.int64)
    for i, names in enumerate(feet):
        for name in names:
            g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
            if g < 0:
                raise SimError(f"foot geom {name!r} not in the model")
            out[g] = i
    return out


def foot_loads(model: mujoco.MjModel, data: mujoco.MjData, foot_of_geom: IntArray,
               n_feet: int) -> FloatArray:
    """Normal contact force on each foot [N], shape (n_feet,)."""
    out = np.zeros(n_feet)
    force = np.zeros(6)
    for i in range(int(data.ncon)):
        c = data.contact[i]
        f1, f2 = int(foot_of_geom[c.geom1]), int(foot_of_geom[c.geom2])
        foot = f1 if f1 >= 0 else f2
        if foot < 0 or (f1 >= 0 and f2 >= 0):
            continue
        mujoco.mj_contactForce(model, data, i, force)
        out[foot] += abs(float(force[0]))
    return out


def imu_sample(model: mujoco.MjModel, data: mujoco.MjData, body: int) -> ImuSample:
    """The IMU reading of a body (its orientation, local angular rate, specific force)."""
    vel = np.zeros(6)
    mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, body, vel, 1)
    mujoco.mj_rnePostConstraint(model, data)
    acc = np.zeros(6)
    mujoco.mj_objectAcceleration(model, data, mujoco.mjtObj.mjOBJ_BODY, body, acc, 1)
    return ImuSample(np.array(data.xquat[body], dtype=np.float64), vel[:3].copy(),
                     acc[3:].copy())


def play(model: mujoco.MjModel, t: ArrayLike, q: ArrayLike, joint_names: Sequence[str], *,
         root_pos0: ArrayLike | None = None, root_quat0: ArrayLike | None = None,
         standing_height: float | None = None, tilt_limit_deg: float = 45.0,
         height_fraction: float = 0.5, torso: str = "torso", floor_z: float = 0.0,
         stop_on_fall: bool = True, progress: Progress | None = None,
         controller: StepController | None = None, control_period: float = 0.008,
         foot_geoms: Sequence[Sequence[str]] = FOOT_GEOM_SETS,
         ground: Callable[[FloatArray], float] | None = None,
         start_z: float | None = None, q0: ArrayLike | None = None) -> PlaybackResult:
    """Simulate the position-servoed robot following a joint trajectory.

    Args:
        model: the scene (robot with a free root joint, floor); not modified.
        t: sample times [s], shape (T,), increasing.
        q: joint angles [rad], shape (T, J).
        joint_names: names of the J joints; each needs an actuator.
        root_pos0: first root position [m], shape (3,); only x and y are used.
        root_quat0: first root orientation ``wxyz``, shape (4,); default upright.
        standing_height: pelvis height of normal standing [m]; default: the first pose's.
        tilt_limit_deg: torso tilt that counts as a fall [deg].
        height_fraction: pelvis height below ``height_fraction * standing_height`` counts
            as a fall.
        torso: the root body (the tilt is its Z axis).
        floor_z: floor height [m].
        stop_on_fall: end the simulation at the fall.
        progress: called with the number of trajectory samples done since the last call.
        controller: corrects the goals every ``control_period`` (see
            :class:`StepController`); ``None``: the trajectory drives the servos directly,
            interpolated to every timestep.
        control_period: the controller's period [s] (a whole number of timesteps, at
            least one).
        foot_geoms: per foot (left, right), its sole geoms, for the foot loads.
        ground: the terrain height [m] under a floor point (x, y), shape (2,): the fall
            test measures the pelvis height from it (uneven terrain, stairs); default
            ``floor_z`` everywhere.
        start_z: the pelvis height to start at [m] (a trajectory whose feet start on
            terrain of different heights); default the first pose's soles on
            ``floor_z``.
        q0: the joint angles to start at [rad], shape (J,) (the pose the goals sag to
            under load, where the trajectory's feet stand); default the first goal.

    Returns:
        The :class:`PlaybackResult`.

    Raises:
        SimError: shapes disagree, no free joint, a joint without an actuator, no torso,
            an unknown foot geom, or a controller returning the wrong shape.
    """
    ta = np.asarray(t, dtype=np.float64)
    qa = np.asarray(q, dtype=np.float64)
    names = list(joint_names)
    if qa.ndim != 2 or qa.shape != (ta.shape[0], len(names)) or ta.shape[0] < 1:
        raise SimError(f"q has shape {qa.shape} and t {ta.shape}; expected (T, {len(names)}) "
                       "and (T,) with T >= 1")
    root = root_joint(model)
    if root is None:
        raise SimError("physics playback needs a floating root (free joint)")
    addr = joint_addresses(model, names)
    missing = [n for n in names if addr[n].actuator_id is None]
    if missing:
        raise SimError(f"joint(s) without an actuator: {', '.join(missing)}")
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, torso)
    if body < 0:
        raise SimError(f"torso body {torso!r} not in the model")
    act = np.array([addr[n].actuator_id for n in names])
    qcols = np.array([addr[n].qpos_adr for n in names])
    quat0 = np.array([1.0, 0.0, 0.0, 0.0]) if root_quat0 is None else \
        np.asarray(root_quat0, dtype=np.float64).reshape(4)
    quat0 = quat0 / np.linalg.norm(quat0)
    start_q = qa[0] if q0 is None else np.asarray(q0, dtype=np.float64).reshape(len(names))
    first = dict(zip(names, start_q.tolist(), strict=True))
    xy0 = np.zeros(2) if root_pos0 is None else np.asarray(root_pos0, dtype=np.float64)[:2]
    z0 = pelvis_height_on_floor(model, first, root_quat=quat0, floor_z=floor_z) \
        if start_z is None else float(start_z)
    floor0 = floor_z if ground is None else float(ground(xy0))
    height_ref = z0 - floor0 if standing_height is None else float(standing_height)

    foot_of_geom = _foot_geom_ids(model, foot_geoms)
    n_feet = len(foot_geoms)
    data = mujoco.MjData(model)
    a = root.qpos_adr
    data.qpos[a:a + 3] = (xy0[0], xy0[1], z0 + 1e-4)
    data.qpos[a + 3:a + 7] = quat0
    data.qpos[qcols] = start_q
    data.ctrl[act] = qa[0]
    mujoco.mj_forward(model, data)

    dt = float(model.opt.timestep)
    t0 = float(ta[0])
    n_steps = max(int(math.ceil((ta[-1] - t0) / dt - 1e-9)), 0)
    step_t = t0 + dt * np.arange(1, n_steps + 1)
    ctrl = np.stack([np.interp(step_t, ta, qa[:, j]) for j in range(len(names))], axis=1) \
        if n_steps else np.zeros((0, len(names)))
    sample_step = np.rint((ta - t0) / dt).astype(np.int64)
    every = max(int(round(control_period / dt)), 1)
    held = qa[0].copy()

    n = ta.shape[0]
    qpos_rec = np.zeros((n, model.nq))
    tilt = np.zeros(n)
    pz = np.zeros(n)
    loads = np.zeros((n, n_feet))
    fell_at: float | None = None
    reason = ""
    max_tilt = 0.0
    k = 0
    done = 0
    start = time.perf_counter()
    for s in range(n_steps + 1):
        if s > 0:
            if controller is None:
                data.ctrl[act] = ctrl[s - 1]
            else:
                if (s - 1) % every == 0:
                    imu = imu_sample(model, data, body)
                    load = foot_loads(model, data, foot_of_geom, n_feet)
                    out = np.asarray(controller(t0 + (s - 1) * dt, imu, load, ctrl[s - 1]),
                                     dtype=np.float64)
                    if out.shape != (len(names),):
                        raise SimError(f"the controller returned shape {out.shape}, "
                                       f"expected ({len(names)},)")
                    held = out
                data.ctrl[act] = held
            mujoco.mj_step(model, data)
        tilt_now = _tilt_deg(data.xmat[body])
        z_now = float(data.qpos[a + 2]) - (floor_z if ground is None else
                                           float(ground(data.qpos[a:a + 2])))
        if fell_at is None:
            max_tilt = max(max_tilt, tilt_now)
            if tilt_now > tilt_limit_deg:
                fell_at = t0 + s * dt
                reason = f"torso tilt {tilt_now:.1f} deg > {tilt_limit_deg:g} deg"
            elif z_now < height_fraction * height_ref:
                fell_at = t0 + s * dt
                reason = (f"pelvis height {z_now:.3f} m < {height_fraction:g} x "
                          f"{height_ref:.3f} m")
        while k < n and sample_step[k] <= s:
            qpos_rec[k] = data.qpos
            loads[k] = foot_loads(model, data, foot_of_geom, n_feet)
            tilt[k] = tilt_now
            pz[k] = z_now
            k += 1
        if progress is not None and k - done >= 25:
            progress(k - done)
            done = k
        if fell_at is not None and stop_on_fall:
            break
    wall = time.perf_counter() - start
    if progress is not None and k > done:
        progress(k - done)
    sim_time = float(data.time)
    qpos_rec = qpos_rec[:k]
    q_sim = qpos_rec[:, qcols]
    err = q_sim - qa[:k]
    per_joint = np.sqrt((err ** 2).mean(axis=0)) if k else np.zeros(len(names))
    rmse = float(np.sqrt((err ** 2).mean())) if k else 0.0
    return PlaybackResult(t=ta[:k].copy(), qpos=qpos_rec, q=q_sim, q_ref=qa[:k].copy(),
                          tilt_deg=tilt[:k], pelvis_z=pz[:k], fell=fell_at is not None,
                          fell_at_s=fell_at, fall_reason=reason,
                          max_tilt_deg=max_tilt, tracking_rmse_rad=rmse,
                          per_joint_rmse_rad=dict(zip(names, per_joint.tolist(), strict=True)),
                          standing_height=height_ref, sim_time_s=sim_time, wall_time_s=wall,
                          warnings=warning_counts(data), foot_load=loads[:k],
                          controlled=controller is not None)


def physics_checks(result: PlaybackResult, duration: float, *,
                   rmse_threshold_rad: float = 0.1,
                   tilt_threshold_deg: float = 20.0) -> list[CheckResult]:
    """Checks from a playback: stays upright (hard), tracking error and tilt (warnings).

    Args:
        result: the playback.
        duration: the trajectory's duration [s].
        rmse_threshold_rad: tracking RMSE tolerated [rad].
        tilt_threshold_deg: torso tilt tolerated before a warning [deg].
    """
    upright = duration if result.fell_at_s is None else result.fell_at_s - float(result.t[0])
    fall = (f"fell at t = {result.fell_at_s:.3f} s: {result.fall_reason}" if result.fell
            else f"upright for the whole {duration:.2f} s")
    if result.warnings:
        fall += "; MuJoCo warnings: " + ", ".join(f"{k} x{v}" for k, v in
                                                  result.warnings.items())
    j = max(result.per_joint_rmse_rad, key=lambda name: result.per_joint_rmse_rad[name]) \
        if result.per_joint_rmse_rad else "-"
    worst = result.per_joint_rmse_rad.get(j, 0.0)
    return [
        CheckResult("physics_upright", float(upright), float(duration), "s",
                    not result.fell, True, fall, op=">="),
        CheckResult("physics_tracking_rmse", result.tracking_rmse_rad, rmse_threshold_rad,
                    "rad", result.tracking_rmse_rad <= rmse_threshold_rad, False,
                    f"worst joint {j}: {worst:.3g} rad RMS"),
        CheckResult("physics_max_tilt", result.max_tilt_deg, tilt_threshold_deg, "deg",
                    result.max_tilt_deg <= tilt_threshold_deg, False,
                    "torso tilt from upright before any fall"),
    ]
