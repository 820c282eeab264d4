"""Feasibility checks of a robot trajectory, each a value against a threshold.

Every check returns a :class:`CheckResult`. This module holds the result type and the
kinematic checks: joint position, velocity and acceleration limits (finite differences at
the trajectory's own sample times), self-collision and floor penetration. Foot skating and
the ZMP live in :mod:`sim.support`, joint torques in :mod:`sim.torques`, physics playback
in :mod:`sim.playback`.

Units: angles [rad], velocities [rad/s], accelerations [rad/s^2], lengths as each result's
``unit`` says.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from sim.errors import SimError
from sim.kinematics import Replay

__all__ = [
    "CheckResult",
    "check_acceleration_limits",
    "check_floor_penetration",
    "check_position_limits",
    "check_self_collision",
    "check_velocity_limits",
    "finite_differences",
    "self_collision_filter",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class CheckResult:
    """The outcome of one check.

    Attributes:
        name: short identifier, e.g. ``"velocity_limit"``.
        value: the measured figure (the worst case over the trajectory), in ``unit``.
        threshold: the figure ``value`` is compared with, in ``unit``.
        unit: unit of ``value`` and ``threshold``, e.g. ``"rad/s"``.
        passed: whether the check passed.
        hard: whether a failure makes the trajectory unfit to run (a soft check only warns).
        detail: one line saying where the worst case is (joint, time, geoms...).
        op: how ``value`` must compare with ``threshold`` to pass: ``"<="`` or ``">="``.
        per_joint: optional figure per joint (e.g. peak torque [N m]).
    """

    name: str
    value: float
    threshold: float
    unit: str
    passed: bool
    hard: bool
    detail: str = ""
    op: str = "<="
    per_joint: Mapping[str, float] | None = None

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (finite floats; ``per_joint`` only when present)."""
        out: dict[str, Any] = {"name": self.name, "value": float(self.value),
                               "threshold": float(self.threshold), "unit": self.unit,
                               "passed": bool(self.passed), "hard": bool(self.hard),
                               "op": self.op, "detail": self.detail}
        if self.per_joint is not None:
            out["per_joint"] = {k: float(v) for k, v in self.per_joint.items()}
        return out


def _limit_array(name: str, value: ArrayLike, n: int) -> FloatArray:
    arr = np.broadcast_to(np.asarray(value, dtype=np.float64), (n,)).copy()
    if np.any(np.isnan(arr)):
        raise SimError(f"{name} has NaN entries; expected one number per joint")
    return arr


def _check_q(q: ArrayLike, t: ArrayLike, joint_names: Sequence[str]) -> tuple[FloatArray,
                                                                              FloatArray]:
    qa = np.asarray(q, dtype=np.float64)
    ta = np.asarray(t, dtype=np.float64)
    if qa.ndim != 2 or qa.shape[1] != len(joint_names) or ta.shape != (qa.shape[0],):
        raise SimError(f"q has shape {qa.shape} and t {ta.shape}; expected (T, "
                       f"{len(joint_names)}) and (T,)")
    if qa.shape[0] > 1 and np.any(np.diff(ta) <= 0):
        raise SimError("t must be strictly increasing")
    return qa, ta


def finite_differences(q: ArrayLike, t: ArrayLike) -> tuple[FloatArray, FloatArray,
                                                            FloatArray, FloatArray]:
    """Velocities between samples and accelerations between those.

    ``v[k] = (q[k+1] - q[k]) / (t[k+1] - t[k])`` is the mean velocity over a sample
    interval, the least speed a servo needs to follow it; ``a[k]`` is the change of
    ``v`` over the interval between their midpoints.

    Args:
        q: joint angles [rad], shape (T, J).
        t: sample times [s], shape (T,).

    Returns:
        ``(v (T-1, J) [rad/s], t_v (T-1,) [s], a (T-2, J) [rad/s^2], t_a (T-2,) [s])``.
    """
    qa = np.asarray(q, dtype=np.float64)
    ta = np.asarray(t, dtype=np.float64)
    dt = np.diff(ta)
    v = np.diff(qa, axis=0) / dt[:, None]
    tv = 0.5 * (ta[1:] + ta[:-1])
    a = np.diff(v, axis=0) / np.diff(tv)[:, None] if v.shape[0] > 1 else np.zeros((0,
                                                                                  qa.shape[1]))
    return v, tv, a, ta[1:-1]


def _worst_ratio_check(name: str, unit: str, values: FloatArray, times: FloatArray,
                       limits: FloatArray, joint_names: Sequence[str], hard: bool,
                       what: str) -> CheckResult:
    """Peak |value| of the joint nearest its limit, against that limit."""
    if values.shape[0] == 0:
        return CheckResult(name, 0.0, float(np.min(limits)), unit, True, hard,
                           "too few samples to differentiate")
    peak = np.abs(values).max(axis=0)
    ratio = peak / limits
    j = int(np.argmax(ratio))
    k = int(np.argmax(np.abs(values[:, j])))
    passed = bool(np.all(peak <= limits))
    n_bad = int(np.sum(peak > limits))
    detail = (f"peak {what} {peak[j]:.3g} {unit} at joint {joint_names[j]}, t = {times[k]:.3f}"
              f" s (limit {limits[j]:.4g})")
    if n_bad:
        detail += f"; {n_bad} joint(s) over their limit"
    return CheckResult(name, float(peak[j]), float(limits[j]), unit, passed, hard, detail,
                       per_joint=dict(zip(joint_names, peak.tolist(), strict=True)))


def check_position_limits(q: ArrayLike, t: ArrayLike, joint_names: Sequence[str],
                          lower: ArrayLike, upper: ArrayLike, *, tol: float = 1e-6,
                          hard: bool = True) -> CheckResult:
    """Joint angles inside ``[lower, upper]``.

    The value is the worst excess beyond a limit [rad] (0 when every angle is inside).

    Args:
        q: joint angles [rad], shape (T, J).
        t: sample times [s], shape (T,).
        joint_names: names of the J joints.
        lower: lower limits [rad], shape (J,).
        upper: upper limits [rad], shape (J,).
        tol: excess tolerated [rad] (rounding).
        hard: whether a failure is fatal.
    """
    qa, ta = _check_q(q, t, joint_names)
    n = len(joint_names)
    lo = _limit_array("lower", lower, n)
    hi = _limit_array("upper", upper, n)
    excess = np.maximum(qa - hi, lo - qa)
    k, j = (int(i) for i in np.unravel_index(int(np.argmax(excess)), excess.shape))
    worst = float(max(excess[k, j], 0.0))
    passed = worst <= tol
    if passed:
        margin = -excess.max(axis=0)
        jm = int(np.argmin(margin))
        detail = f"closest: joint {joint_names[jm]} within {margin[jm]:.3g} rad of a limit"
    else:
        n_bad = int(np.sum(excess.max(axis=0) > tol))
        detail = (f"joint {joint_names[j]}: {qa[k, j]:.4g} rad at t = {ta[k]:.3f} s is outside "
                  f"[{lo[j]:.4g}, {hi[j]:.4g}]; {n_bad} joint(s) leave their range")
    return CheckResult("position_limit", worst, 0.0, "rad", passed, hard, detail)


def check_velocity_limits(q: ArrayLike, t: ArrayLike, joint_names: Sequence[str],
                          max_velocity: ArrayLike, *, hard: bool = True) -> CheckResult:
    """Peak joint speed (finite differences between samples) within the velocity limits.

    Args:
        q: joint angles [rad], shape (T, J).
        t: sample times [s], shape (T,).
        joint_names: names of the J joints.
        max_velocity: speed limits [rad/s], shape (J,) or scalar.
        hard: whether a failure is fatal.
    """
    qa, ta = _check_q(q, t, joint_names)
    v, tv, _, _ = finite_differences(qa, ta)
    limits = _limit_array("max_velocity", max_velocity, len(joint_names))
    return _worst_ratio_check("velocity_limit", "rad/s", v, tv, limits, joint_names, hard,
                              "speed")


def check_acceleration_limits(q: ArrayLike, t: ArrayLike, joint_names: Sequence[str],
                              max_acceleration: ArrayLike, *,
                              hard: bool = False) -> CheckResult:
    """Peak joint acceleration (second finite differences) within the given limits.

    Args:
        q: joint angles [rad], shape (T, J).
        t: sample times [s], shape (T,).
        joint_names: names of the J joints.
        max_acceleration: acceleration limits [rad/s^2], shape (J,) or scalar.
        hard: whether a failure is fatal (default: a warning).
    """
    qa, ta = _check_q(q, t, joint_names)
    _, _, a, ta_ = finite_differences(qa, ta)
    limits = _limit_array("max_acceleration", max_acceleration, len(joint_names))
    return _worst_ratio_check("acceleration_limit", "rad/s^2", a, ta_, limits, joint_names,
                              hard, "acceleration")


def _robot_geom_mask(model: mujoco.MjModel) -> BoolArray:
    return np.asarray(model.geom_bodyid != 0, dtype=bool)


def self_collision_filter(model: mujoco.MjModel) -> BoolArray:
    """Which geom pairs count as self-collision, shape (ngeom, ngeom).

    A pair counts when both geoms belong to robot bodies (not the world) that are neither
    the same body nor parent and child.
    """
    body = model.geom_bodyid
    parent = model.body_parentid
    a = body[:, None]
    b = body[None, :]
    robot = _robot_geom_mask(model)
    adjacent = (a == b) | (parent[a] == b) | (parent[b] == a)
    return np.asarray(robot[:, None] & robot[None, :] & ~adjacent, dtype=bool)


def _need_contacts(replay: Replay) -> None:
    if len(replay.contacts) != replay.n_frames:
        raise SimError("the replay has no contacts; run sim.kinematics.replay(..., "
                       "contacts=True)")


def check_self_collision(model: mujoco.MjModel, replay: Replay, t: ArrayLike, *,
                         tolerance_mm: float = 1.0, hard: bool = True) -> CheckResult:
    """Contacts between robot geoms of non-adjacent bodies, with the root path applied.

    The value is the deepest interpenetration [mm] of any such pair over all frames.

    Args:
        model: the compiled model.
        replay: kinematics with contacts (``replay(..., contacts=True)``).
        t: sample times [s], shape (T,).
        tolerance_mm: penetration tolerated [mm].
        hard: whether a failure is fatal.
    """
    _need_contacts(replay)
    ta = np.asarray(t, dtype=np.float64)
    allowed = self_collision_filter(model)
    worst = 0.0
    where = ""
    frames = 0
    for k, fc in enumerate(replay.contacts):
        if fc.dist.size == 0:
            continue
        sel = allowed[fc.geoms[:, 0], fc.geoms[:, 1]]
        if not np.any(sel):
            continue
        depth = -fc.dist[sel] * 1000.0
        i = int(np.argmax(depth))
        if depth[i] > tolerance_mm:
            frames += 1
        if depth[i] > worst:
            g1, g2 = fc.geoms[sel][i]
            worst = float(depth[i])
            where = (f"{model.geom(int(g1)).name or f'geom {g1}'} and "
                     f"{model.geom(int(g2)).name or f'geom {g2}'} at t = {ta[k]:.3f} s")
    passed = worst <= tolerance_mm
    detail = (f"deepest: {where}; {frames} frame(s) in collision" if where
              else "no contact between robot geoms")
    return CheckResult("self_collision", worst, tolerance_mm, "mm", passed, hard, detail)


def check_floor_penetration(model: mujoco.MjModel, replay: Replay, t: ArrayLike, *,
                            floor_geom: str = "floor", threshold_mm: float = 5.0,
                            hard: bool = True,
                            terrain_geoms: Sequence[str] = ()) -> CheckResult:
    """Depth [mm] to which any robot geom sinks into the floor (0 when none touches it).

    Args:
        model: the compiled model (a scene with a floor geom).
        replay: kinematics with contacts (``replay(..., contacts=True)``).
        t: sample times [s], shape (T,).
        floor_geom: name of the floor geom.
        threshold_mm: depth tolerated [mm].
        hard: whether a failure is fatal.
        terrain_geoms: geoms on the floor (stair treads) that count as floor too.

    Raises:
        SimError: if the model has no geom ``floor_geom`` (or a terrain geom).
    """
    _need_contacts(replay)
    ids = []
    for name in (floor_geom, *terrain_geoms):
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        if g < 0:
            raise SimError(f"floor geom {name!r} not in the model; load the scene, not the "
                           "robot alone")
        ids.append(g)
    ground = np.array(ids)
    ta = np.asarray(t, dtype=np.float64)
    worst = 0.0
    where = ""
    for k, fc in enumerate(replay.contacts):
        if fc.dist.size == 0:
            continue
        on0, on1 = np.isin(fc.geoms[:, 0], ground), np.isin(fc.geoms[:, 1], ground)
        sel = on0 ^ on1
        if not np.any(sel):
            continue
        depth = -fc.dist[sel] * 1000.0
        i = int(np.argmax(depth))
        if depth[i] > worst:
            other = [g for g in fc.geoms[sel][i] if g not in ids][0]
            worst = float(depth[i])
            where = f"{model.geom(int(other)).name or f'geom {other}'} at t = {ta[k]:.3f} s"
    if worst < 1e-6:
        worst, where = 0.0, ""
    detail = f"deepest: {where}" if where else "nothing below the floor"
    return CheckResult("floor_penetration", worst, threshold_mm, "mm", worst <= threshold_mm,
                       hard, detail)
