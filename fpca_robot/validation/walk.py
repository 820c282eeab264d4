"""Physics validation over many steps: the whole motion, repeated cycles, a hold, footfalls.

:func:`playback_samples` lays out what physics plays: the whole trajectory; a periodic
one (its last pose runs back into its first while it is still moving) repeated to at
least ``min_cycles`` cycles; then ``hold_s`` seconds holding the last pose.
:func:`walk_figures` measures the playback: how long it stayed up, the footfalls it made
(each foot's floor load rising past a share of the body weight, with hysteresis), and how
far the pelvis travelled along the planned heading against how far the plan goes.
:func:`perturbed_model` makes a model with its masses, friction, servo gains and foot
contact stiffness varied, for :func:`perturbation_run`.

Units: positions [m], times [s], forces [N].
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["PlaybackSamples", "count_footfalls", "perturbed_model", "playback_samples",
           "walk_figures"]

FloatArray = NDArray[np.float64]

HOLD_S = 2.0
"""Seconds of holding the last pose after the motion."""

MIN_CYCLES = 3
"""Cycles a periodic trajectory is repeated to, at least."""

LOAD_ON = 0.3
"""Share of the body weight on a foot that counts as a footfall."""

LOAD_OFF = 0.01
"""Share below which the foot counts as lifted again."""

MIN_AIR_S = 0.15
"""Shortest lift before a landing counts [s]."""


@dataclass(frozen=True, eq=False)
class PlaybackSamples:
    """What physics plays.

    Attributes:
        t: sample times [s], shape (N,).
        q: joint angles [rad], shape (N, J).
        periodic: the trajectory was taken as one cycle and repeated.
        cycles: how many times it is played.
        motion_s: duration of the motion part (without the hold) [s].
        hold_s: the hold after it [s].
        planned_distance_m: root travel of the motion part along ``heading`` [m].
        heading: the planned walking direction in the floor plane, shape (2,).
    """

    t: FloatArray
    q: FloatArray
    periodic: bool
    cycles: int
    motion_s: float
    hold_s: float
    planned_distance_m: float
    heading: FloatArray


def _period(t: FloatArray) -> float:
    return float(np.median(np.diff(t))) if t.shape[0] > 1 else 1.0


def _is_periodic(t: FloatArray, q: FloatArray, tol_rad: float = 0.05) -> bool:
    """Whether a trajectory is one cycle: ends where it starts, and is moving there.

    Moving means at least 0.05 rad/s and a third of the trajectory's median speed (its
    fastest joint's, frame by frame): a walk that starts from a still stance, whose CoM
    only begins to drift in the first frames, is no cycle.
    """
    if q.shape[0] < 4:
        return False
    closes = float(np.abs(q[-1] - q[0]).max()) < tol_rad
    speed = np.abs(np.diff(q, axis=0)).max(axis=1) / np.diff(t)
    moving = float(speed[0]) > max(0.05, float(np.median(speed)) / 3.0)
    spans = float(np.ptp(q, axis=0).max()) > 0.1
    return closes and moving and spans


def playback_samples(t: FloatArray, q: FloatArray, root_pos: FloatArray,
                     root_quat: FloatArray, *, hold_s: float = HOLD_S,
                     min_cycles: int = MIN_CYCLES) -> PlaybackSamples:
    """The samples physics plays (see the module docstring).

    Args:
        t: sample times [s], shape (T,).
        q: joint angles [rad], shape (T, J).
        root_pos: the planned root path [m], shape (T, 3).
        root_quat: its orientation ``wxyz``, shape (T, 4).
        hold_s: seconds to hold the last pose.
        min_cycles: cycles a periodic trajectory is repeated to.
    """
    ta = np.asarray(t, dtype=np.float64)
    qa = np.asarray(q, dtype=np.float64)
    periodic = _is_periodic(ta, qa)
    n = ta.shape[0]
    dt = float(np.median(np.diff(ta))) if n > 1 else 0.01
    travel = root_pos[-1, :2] - root_pos[0, :2]
    if periodic:
        # the sample after the last is the first: a cycle lasts n samples
        travel = travel * n / max(n - 1, 1)
    cycles = max(min_cycles, 1) if periodic else 1
    if periodic:
        qs = np.tile(qa, (cycles, 1))
        ts = ta[0] + dt * np.arange(qs.shape[0])
    else:
        qs, ts = qa, ta
    norm = float(np.linalg.norm(travel))
    if norm > 1e-3:
        heading = travel / norm
    else:
        w, x, y, z = (float(v) for v in root_quat[0])
        fwd = np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z)])
        heading = fwd / max(float(np.linalg.norm(fwd)), 1e-12)
    planned = float(norm * cycles)
    motion_s = float(ts[-1] - ts[0])
    n_hold = int(round(hold_s / dt)) if hold_s > 0 else 0
    if n_hold:
        ts = np.concatenate([ts, ts[-1] + dt * np.arange(1, n_hold + 1)])
        qs = np.concatenate([qs, np.repeat(qs[-1:], n_hold, axis=0)])
    return PlaybackSamples(ts, qs, periodic, cycles, motion_s, dt * n_hold, planned,
                           heading)


def count_footfalls(foot_load: FloatArray, weight_n: float, dt: float,
                    min_air_s: float = MIN_AIR_S) -> int:
    """Landings after the start, counted from the feet's floor loads.

    A landing is a foot's load rising past ``LOAD_ON`` of the weight after it had stayed
    below ``LOAD_OFF`` for at least ``min_air_s`` (a lift, not a load shifting between
    the feet); the feet standing at the start are not landings.

    Args:
        foot_load: normal floor force per foot [N], shape (N, F).
        weight_n: the robot's weight [N].
        dt: sample period [s].
        min_air_s: shortest lift [s].
    """
    loads = np.asarray(foot_load, dtype=np.float64)
    need = max(int(np.ceil(min_air_s / dt - 1e-9)), 1)
    count = 0
    for f in range(loads.shape[1]):
        air = 0
        armed = False
        for x in loads[1:, f]:
            if x < LOAD_OFF * weight_n:
                air += 1
                armed = armed or air >= need
            else:
                air = 0
                if armed and x > LOAD_ON * weight_n:
                    count += 1
                    armed = False
    return count


def walk_figures(result: Any, samples: PlaybackSamples, *, weight_n: float,
                 stabilizer: bool) -> dict[str, Any]:
    """The ``physics`` figures of a playback over many steps.

    Args:
        result: the :class:`sim.playback.PlaybackResult`.
        samples: what was played.
        weight_n: the robot's weight [N].
        stabilizer: whether the stabilizer ran.

    Returns:
        ``upright_s`` (until the fall, or the whole duration), ``duration_s`` (motion and
        hold), ``motion_s``, ``hold_s``, ``steps`` (footfalls in physics), ``distance_m``
        (pelvis travel along the planned heading), ``planned_distance_m``,
        ``distance_ratio``, ``speed_m_per_s`` (the distance over the motion's duration),
        ``periodic``, ``cycles``, ``stabilizer``.
    """
    duration = float(samples.t[-1] - samples.t[0])
    upright = duration if result.fell_at_s is None else \
        float(result.fell_at_s - samples.t[0])
    qpos = result.qpos
    travel = qpos[-1, :2] - qpos[0, :2] if qpos.shape[0] else np.zeros(2)
    distance = float(travel @ samples.heading)
    planned = samples.planned_distance_m
    return {
        "upright_s": upright,
        "duration_s": duration,
        "motion_s": samples.motion_s,
        "hold_s": samples.hold_s,
        "steps": count_footfalls(result.foot_load, weight_n, _period(samples.t)),
        "distance_m": distance,
        "planned_distance_m": planned,
        "distance_ratio": distance / planned if planned > 1e-6 else None,
        "speed_m_per_s": distance / samples.motion_s if samples.motion_s > 0 else 0.0,
        "periodic": samples.periodic,
        "cycles": samples.cycles,
        "stabilizer": stabilizer,
    }


def perturbed_model(model: Any, rng: np.random.Generator, *, mass: float = 0.2,
                    friction: float = 0.3, gain: float = 0.2,
                    contact: float = 1.0) -> tuple[Any, dict[str, float]]:
    """A copy of the model with its physical parameters varied.

    Each body's mass and inertia are scaled by a factor in ``1 +- mass``; every geom's
    sliding friction by one common factor in ``1 +- friction``; each actuator's position
    gain by a factor in ``1 +- gain``; the contact time constant of every geom by one
    factor in ``[1, 1 + contact]`` (softer feet: the model's contacts are already at the
    stiffest MuJoCo recommends, two timesteps).

    Returns:
        ``(model, {"mass_total": factor on the total mass, "friction": ..., "gain_min",
        "gain_max", "contact": ...})``.
    """
    import mujoco

    m = copy.copy(model)
    total0 = float(model.body_mass.sum())
    body = 1.0 + mass * rng.uniform(-1.0, 1.0, model.nbody)
    m.body_mass[:] = model.body_mass * body
    m.body_inertia[:] = model.body_inertia * body[:, None]
    f = 1.0 + friction * float(rng.uniform(-1.0, 1.0))
    m.geom_friction[:, 0] = model.geom_friction[:, 0] * f
    g = 1.0 + gain * rng.uniform(-1.0, 1.0, model.nu)
    m.actuator_gainprm[:, 0] = model.actuator_gainprm[:, 0] * g
    m.actuator_biasprm[:, 1] = model.actuator_biasprm[:, 1] * g
    c = 1.0 + contact * float(rng.uniform(0.0, 1.0))
    m.geom_solref[:, 0] = model.geom_solref[:, 0] * c
    mujoco.mj_setConst(m, mujoco.MjData(m))
    return m, {"mass_total": float(m.body_mass.sum()) / total0, "friction": f,
               "gain_min": float(g.min()), "gain_max": float(g.max()), "contact": c}
