"""Balance-aware walk planning: feet, ZMP reference, CoM path and legs for a given pace.

From a :class:`~fpca_robot.balance.footsteps.SupportSchedule`:

1. **Feet.** A stance foot is flat on the floor at its footstep, still; a swing foot
   leaves flat, moves to the next footstep by a minimum-jerk profile over the whole swing
   (its start and end are slower than the lift's, so it neither scuffs nor slides; over
   the whole swing rather than part of it, the joints' peak speed is lower),
   lifted by ``lift`` at mid-swing (``sin^1.25`` profile, :data:`LIFT_POWER`), and lands
   flat. Feet face the heading.
2. **ZMP reference.** In single support, fore and aft where the CoM stands with the
   pelvis over the stance ankle (so the legs reach as far forward as back), and
   ``zmp_margin`` inside the sole's inner edge, moving ``zmp_travel`` from heel to toe
   through the single support (:func:`zmp_progression`: the CoM keeps moving over the
   stance foot, so the swing foot travels less relative to the pelvis and the swing
   joints move less per step); in double support it moves between the two by a
   smoothstep (from and to the feet's midpoint at the start and the end).
3. **CoM.** ZMP preview control on the cart-table model
   (:mod:`~fpca_robot.balance.preview`) at the crouched CoM height.
4. **Pelvis and legs.** The torso is upright, facing the heading, at the crouched height;
   its horizontal position is iterated so that the *full-body* CoM of the MuJoCo model
   (arms and swing leg included) lies on the planned CoM: each pass solves both legs by
   the batched IK (:func:`~fpca_robot.retarget.legs.solve_legs`), computes the model's
   CoM and moves the pelvis by the difference.

Arms and head keep the source trajectory's angles (its style), resampled to the pace.

On stairs (footsteps with tread heights, :mod:`~fpca_robot.balance.stairs`) the stance
feet stand on their treads, the swing foot goes over the step edges
(:func:`~fpca_robot.balance.stairs.stair_swing`) and the pelvis height follows the legs'
reach over the treads (:func:`~fpca_robot.balance.stairs.stair_pelvis_heights`); the ZMP
plan stays 2-D.

Units: positions [m], angles [rad], times [s].
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from fpca_robot.balance.compliance import compliance_offsets, lag_offsets
from fpca_robot.balance.footsteps import SIDES, Footstep, SupportSchedule
from fpca_robot.balance.preview import preview_com, preview_gains
from fpca_robot.balance.stairs import stair_pelvis_heights, stair_swing, support_ground
from fpca_robot.retarget.ground import SoleBoxes
from fpca_robot.retarget.ik import RobotLegs
from fpca_robot.retarget.legs import legs_fk, solve_legs

__all__ = ["FootPlan", "Plan", "feet_plan", "plan_walk", "zmp_reference"]

REACH_MARGIN = 0.03
"""Share of the leg length kept below ``max_reach`` when the stairs' pelvis height is
set (the CoM iteration still moves the pelvis a little)."""

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

LIFT_POWER = 1.25
"""The swing lift's profile, ``lift * sin(pi tau) ** LIFT_POWER`` over the swing's
``tau`` in [0, 1]: blunter than ``sin^2``, so the sole is clear of the floor sooner after
lift-off and later before landing, when a loaded stance leg sags (``sin^2`` lands the
swing foot short, step after step), still starting and ending at zero speed."""


@dataclass(frozen=True, eq=False)
class FootPlan:
    """Both feet over the plan's samples.

    Attributes:
        t: sample times [s], shape (N,).
        u: ankle point along the heading [m], ``{"l"|"r": (N,)}``.
        v: across it [m], ``{"l"|"r": (N,)}``.
        lift: sole height [m], ``{"l"|"r": (N,)}``: above the floor at 0, the tread's
            height included on stairs.
        stance: stance flags (left, right), shape (N, 2).
        tread: the height of each foot's tread [m], ``{"l"|"r": (N,)}``: the one it
            stands on, or in swing the one it lands on (0 everywhere on level ground).
    """

    t: FloatArray
    u: dict[str, FloatArray]
    v: dict[str, FloatArray]
    lift: dict[str, FloatArray]
    stance: BoolArray
    tread: dict[str, FloatArray] | None = None


def _min_jerk(s: FloatArray) -> FloatArray:
    s = np.clip(s, 0.0, 1.0)
    return np.asarray(s ** 3 * (10.0 - 15.0 * s + 6.0 * s * s), dtype=np.float64)


def _other_stance(steps: list[Footstep], t_off: float, t_on: float) -> Footstep | None:
    """The other foot's footstep that carries the robot through a swing."""
    for o in steps:
        if o.t_on <= t_off + 1e-9 and o.t_off >= t_on - 1e-9:
            return o
    return None


def feet_plan(schedule: SupportSchedule, fps: float, lift: float,
              sole: tuple[float, float] = (-0.05, 0.08)) -> FootPlan:
    """Foot positions and stance flags at ``fps`` over the schedule.

    ``sole`` is the sole's ``(back, front)`` from the ankle [m], for the swing over stair
    edges.
    """
    n = int(np.floor(schedule.duration * fps + 1e-9)) + 1
    t = np.arange(n) / fps
    u, v, z, tread = {}, {}, {}, {}
    stance = np.zeros((n, 2), dtype=bool)
    for i, side in enumerate(SIDES):
        steps = schedule.steps[side]
        us, vs, zs, ts = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
        for k, step in enumerate(steps):
            on = (t >= step.t_on - 1e-9) & (t <= step.t_off + 1e-9)
            us[on], vs[on], zs[on], ts[on] = step.u, step.v, step.z, step.z
            stance[on, i] = True
            if k + 1 < len(steps):
                nxt = steps[k + 1]
                sw = (t > step.t_off + 1e-9) & (t < nxt.t_on - 1e-9)
                tau = (t[sw] - step.t_off) / max(nxt.t_on - step.t_off, 1e-9)
                other = _other_stance(schedule.steps[SIDES[1 - i]], step.t_off, nxt.t_on)
                if other is not None and max(abs(nxt.z - step.z),
                                             abs(other.z - step.z)) > 1e-6:
                    s, zs[sw] = stair_swing(tau, (step.u, other.u, nxt.u),
                                            (step.z, other.z, nxt.z), sole, lift)
                else:
                    # over the whole swing: a minimum-jerk start is slower than the lift
                    # (0.2 mm forward by the time the sole is 1.6 mm up, at a 20th)
                    s = _min_jerk(tau)
                    zs[sw] = step.z + lift * np.sin(np.pi * tau) ** LIFT_POWER
                us[sw] = step.u + s * (nxt.u - step.u)
                vs[sw] = step.v + s * (nxt.v - step.v)
                ts[sw] = nxt.z
        u[side], v[side], z[side], tread[side] = us, vs, zs, ts
    return FootPlan(t, u, v, z, stance, tread)


def sole_span(soles: SoleBoxes) -> tuple[float, float]:
    """The soles' ``(back, front)`` from the ankle point along the foot [m]."""
    back = min(float((soles.centre[s][:, 0] - soles.half[s][:, 0]).min()) for s in SIDES)
    front = max(float((soles.centre[s][:, 0] + soles.half[s][:, 0]).max()) for s in SIDES)
    return back, front


def _smoothstep(s: FloatArray) -> FloatArray:
    s = np.clip(s, 0.0, 1.0)
    return np.asarray(s * s * (3.0 - 2.0 * s), dtype=np.float64)


def sole_extent(soles: SoleBoxes) -> dict[str, tuple[float, float]]:
    """Per foot ``(sole centre fore-aft, inner edge lateral)`` from the ankle point [m]."""
    out = {}
    for side in SIDES:
        c, h = soles.centre[side], soles.half[side]
        x = float(np.mean(c[:, 0]))
        inner = float((c[:, 1] - h[:, 1]).min()) if side == "l" else \
            float((c[:, 1] + h[:, 1]).max())
        out[side] = (x, inner)
    return out


def left_share(stance: BoolArray) -> FloatArray:
    """The left foot's share of the support per sample, shape (N,), in [0, 1].

    1 in left single support, 0 in right; in double support it moves between its values
    before and after by a smoothstep (from and to 0.5 at the start and the end).
    """
    st = stance
    w = np.full(st.shape[0], 0.5)
    single_l = st[:, 0] & ~st[:, 1]
    single_r = st[:, 1] & ~st[:, 0]
    w[single_l], w[single_r] = 1.0, 0.0
    both = st[:, 0] & st[:, 1]
    padded = np.concatenate([[False], both, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        before = w[a - 1] if a > 0 else 0.5
        after = w[b] if b < st.shape[0] else 0.5
        s = _smoothstep((np.arange(a, b) - a + 0.5) / max(b - a, 1))
        w[a:b] = before + (after - before) * s
    return w


def zmp_points(soles: SoleBoxes, margin: float,
               forward: float | None = None) -> dict[str, FloatArray]:
    """Each foot's single-support ZMP point from its ankle, ``(fore-aft, lateral)`` [m]."""
    ext = sole_extent(soles)
    out = {}
    for side in SIDES:
        x, inner = ext[side]
        if forward is not None:
            c, h = soles.centre[side], soles.half[side]
            heel = float((c[:, 0] - h[:, 0]).min()) + margin
            toe = float((c[:, 0] + h[:, 0]).max()) - margin
            x = min(max(forward, heel), toe)
        out[side] = np.array([x, inner + (margin if side == "l" else -margin)])
    return out


def _runs(flags: BoolArray) -> list[tuple[int, int]]:
    padded = np.concatenate([[False], flags, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def zmp_progression(stance: BoolArray, travel: float) -> dict[str, FloatArray]:
    """Fore-aft shift [m] of each foot's ZMP point over its stances, ``{"l"|"r": (N,)}``.

    Through each single support on a foot the point moves at an even pace from
    ``travel / 2`` behind to ``travel / 2`` ahead of its single-support point (heel to
    toe); before it (the foot landed in front) it rests behind, after it (the foot is the
    trailing one) ahead, so in double support the reference passes from the trailing
    foot's front to the leading foot's back. The first and the last stance start and end
    at the point itself (the robot starts and stops standing square).
    """
    out = {}
    for i, side in enumerate(SIDES):
        x = np.zeros(stance.shape[0])
        runs = _runs(stance[:, i])
        single = stance[:, i] & ~stance[:, 1 - i]
        for k, (a, b) in enumerate(runs):
            lo = -0.5 * travel if k > 0 else 0.0
            hi = 0.5 * travel if k + 1 < len(runs) else 0.0
            ss = np.flatnonzero(single[a:b])
            if not ss.size:
                x[a:b] = lo if k + 1 < len(runs) else 0.0
                continue
            s0, s1 = a + int(ss[0]), a + int(ss[-1]) + 1
            tau = (np.arange(a, b) - s0 + 0.5) / max(s1 - s0, 1)
            x[a:b] = lo + (hi - lo) * np.clip(tau, 0.0, 1.0)
        out[side] = x
    return out


def zmp_reference(feet: FootPlan, soles: SoleBoxes, margin: float,
                  forward: float | None = None, travel: float = 0.0) -> FloatArray:
    """ZMP reference in heading coordinates ``(u, v)`` [m], shape (N, 2).

    Args:
        feet: the feet.
        soles: the sole boxes.
        margin: lateral margin inside the sole's inner edge [m].
        forward: fore-aft point of the single-support reference from the ankle [m],
            kept ``margin`` inside the sole's heel and toe; default the sole's centre.
        travel: heel-to-toe travel of the reference through each single support [m]
            (:func:`zmp_progression`), kept ``margin`` inside the heel and the toe.
    """
    local = zmp_points(soles, margin, forward)
    shift = zmp_progression(feet.stance, travel)
    pts = {}
    for s in SIDES:
        c, h = soles.centre[s], soles.half[s]
        heel = float((c[:, 0] - h[:, 0]).min()) + margin
        toe = float((c[:, 0] + h[:, 0]).max()) - margin
        x = np.clip(local[s][0] + shift[s], heel, toe)
        pts[s] = np.stack([feet.u[s] + x, feet.v[s] + local[s][1]], axis=1)
    w = left_share(feet.stance)
    # in double support the midpoint is between the feet's own points
    return np.asarray(w[:, None] * pts["l"] + (1.0 - w[:, None]) * pts["r"], dtype=np.float64)


@dataclass(frozen=True, eq=False)
class Plan:
    """A planned walk at one pace.

    Attributes:
        t: sample times [s], shape (N,).
        q: joint angles [rad], shape (N, J) in config order.
        root_pos: pelvis position [m], shape (N, 3).
        root_quat: torso orientation ``wxyz`` (upright, facing the heading), shape (N, 4).
        com: the model's full-body CoM [m], shape (N, 3).
        com_plan: the preview controller's CoM [m], shape (N, 2).
        zmp_ref: ZMP reference in the world [m], shape (N, 2).
        stance: stance flags (left, right), shape (N, 2).
        foot_error_m: largest ankle-point error of the leg IK [m].
        com_error_m: largest horizontal distance between the model's and the planned CoM
            after the last pass [m].
        ankle_world: ankle points in the world [m], ``{"l"|"r": (N, 3)}``.
        reach: largest hip-to-ankle distance over the leg's length at the zero pose.
        q_goal: the servo goals [rad], shape (N, J): ``q`` plus the compliance offsets
            (:mod:`~fpca_robot.balance.compliance`), or ``q`` without them.
        ground: the support's height under the pelvis [m], shape (N,) (0 on level
            ground; on stairs the stance treads', :func:`~fpca_robot.balance.stairs.
            support_ground`).
    """

    t: FloatArray
    q: FloatArray
    root_pos: FloatArray
    root_quat: FloatArray
    com: FloatArray
    com_plan: FloatArray
    zmp_ref: FloatArray
    stance: BoolArray
    foot_error_m: float
    com_error_m: float
    ankle_world: dict[str, FloatArray]
    reach: float = 0.0
    q_goal: FloatArray | None = None
    ground: FloatArray | None = None


def _torso_com(model: mujoco.MjModel, data: mujoco.MjData, q: FloatArray,
               adr: NDArray[np.int64], torso: int) -> FloatArray:
    """Full-body CoM in the torso frame per frame [m], shape (N, 3)."""
    out = np.zeros((q.shape[0], 3))
    for k in range(q.shape[0]):
        data.qpos[adr] = q[k]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        rot = data.xmat[torso].reshape(3, 3)
        out[k] = rot.T @ (data.subtree_com[torso] - data.xpos[torso])
    return out


def plan_walk(schedule: SupportSchedule, legs: RobotLegs, soles: SoleBoxes,
              q_style: FloatArray, q_start: FloatArray, *, fps: float, lift: float,
              margin: float, pelvis_z: float, ankle_z: float, preview_s: float,
              iterations: int, compliance: bool = True, zmp_travel: float = 0.0,
              lag: bool = False, max_reach: float = 0.95,
              zmp_shift: float = 0.0) -> Plan:
    """Plan the walk: feet, ZMP reference, preview-controlled CoM, pelvis and legs.

    Args:
        schedule: the footsteps.
        legs: the robot's legs (fixed-base model).
        soles: the sole boxes.
        q_style: the source angles on the plan's samples [rad], shape (N, J); arms and
            head are kept, the legs' start the IK where ``q_start`` is not used.
        q_start: a crouched pose to start the leg IK from [rad], shape (J,).
        fps: plan sample rate [1/s].
        lift: swing lift [m].
        margin: ZMP reference margin inside the sole's inner edge [m].
        pelvis_z: pelvis height above the support [m].
        ankle_z: ankle point height above the floor with the foot flat [m].
        preview_s: preview horizon [s].
        iterations: CoM passes.
        compliance: add the servo compliance offsets to the goals.
        zmp_travel: heel-to-toe travel of the single-support ZMP reference [m].
        lag: with ``compliance``, also lead the goals by the servos' lag
            (:func:`~fpca_robot.balance.compliance.lag_offsets`).
        max_reach: on stairs, the pelvis is as high as the stance legs reach within this
            share of their length (less :data:`REACH_MARGIN`).
        zmp_shift: the single-support ZMP point this much further ahead of the stance
            ankle [m] (up stairs: onto the tread, away from the edge the heel overhangs).
    """
    feet = feet_plan(schedule, fps, lift, sole_span(soles))
    n = feet.t.shape[0]
    h = schedule.heading
    yaw = float(np.arctan2(h[1], h[0]))
    rot = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0],
                    [0.0, 0.0, 1.0]])
    quat = np.tile([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)], (n, 1))
    ankle_w = {}
    for side in SIDES:
        xy = schedule.to_world(feet.u[side], feet.v[side])
        ankle_w[side] = np.column_stack([xy, ankle_z + feet.lift[side]])
    model = legs.model
    data = mujoco.MjData(model)
    adr = np.array([int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT,
                                                              j)]) for j in legs.joint_names])
    torso = int(model.body_parentid[model.jnt_bodyid[mujoco.mj_name2id(
        model, mujoco.mjtObj.mjOBJ_JOINT, legs.joint_names[legs.legs["l"].columns[0]])]])
    q = np.array(q_style, dtype=np.float64)
    leg_cols = {s: list(legs.legs[s].columns) for s in SIDES}
    for s in SIDES:
        q[:, leg_cols[s]] = q_start[leg_cols[s]]
    com_rel = _torso_com(model, data, q[:1], adr, torso)[0]
    # in single support the pelvis stands over the stance ankle: the legs reach as far
    # forward as back
    forward = float(com_rel[0]) + zmp_shift
    zmp_uv = zmp_reference(feet, soles, margin, forward=forward, travel=zmp_travel)
    zmp = schedule.to_world(zmp_uv[:, 0], zmp_uv[:, 1])
    z_c = pelvis_z + float(com_rel[2])
    gains = preview_gains(1.0 / fps, z_c, preview_s)
    com_plan, _ = preview_com(gains, zmp)
    assert feet.tread is not None
    ground = support_ground(feet.tread, feet.stance)
    pelvis = np.column_stack([com_plan - (rot @ com_rel)[:2], pelvis_z + ground])
    stairs = any(st.z for side in SIDES for st in schedule.steps[side])
    cap = pelvis[:, 2].copy()
    reach_m = {s: (max_reach - REACH_MARGIN) * legs.legs[s].length for s in SIDES}
    hips = {s: np.asarray(legs.legs[s].hip_point, dtype=np.float64) for s in SIDES}

    def stair_heights() -> None:
        # on stairs the pelvis stands as high as the legs reach, at most over the support
        if stairs:
            pelvis[:, 2] = stair_pelvis_heights(ankle_w, feet.stance, pelvis[:, :2], rot,
                                                hips, reach_m, cap, schedule.rise, fps)

    stair_heights()
    eye = np.tile(np.eye(3), (n, 1, 1))
    for _ in range(max(iterations, 1)):
        for s in SIDES:
            leg = legs.legs[s]
            target = (ankle_w[s] - pelvis) @ rot
            q[:, leg_cols[s]] = solve_legs(leg, q[:, leg_cols[s]], target, eye)
        rel = _torso_com(model, data, q, adr, torso)
        com_w = pelvis + rel @ rot.T
        pelvis[:, :2] += com_plan - com_w[:, :2]
        stair_heights()
    # final legs for the last pelvis correction
    foot_err = 0.0
    reach = 0.0
    for s in SIDES:
        leg = legs.legs[s]
        target = (ankle_w[s] - pelvis) @ rot
        q[:, leg_cols[s]] = solve_legs(leg, q[:, leg_cols[s]], target, eye)
        reached, _ = legs_fk(leg, q[:, leg_cols[s]])
        foot_err = max(foot_err, float(np.linalg.norm(reached - target, axis=1).max()))
        reach = max(reach, float(np.linalg.norm(target - leg.hip_point, axis=1).max())
                    / leg.length)
    rel = _torso_com(model, data, q, adr, torso)
    com_w = pelvis + rel @ rot.T
    com_err = float(np.linalg.norm(com_w[:, :2] - com_plan, axis=1).max())
    goal = q
    if compliance:
        share = left_share(feet.stance)
        points = {s: np.array([*p, -ankle_z]) for s, p in zmp_points(soles, margin,
                                                                      forward).items()}
        weight = float(mujoco.mj_getTotalmass(model)) * float(-model.opt.gravity[2])
        goal = q + compliance_offsets(legs, q, {"l": share, "r": 1.0 - share}, points,
                                      weight)
        if lag:
            goal = goal + lag_offsets(model, list(legs.joint_names), q, fps)
    return Plan(feet.t, q, pelvis, quat, com_w, com_plan, zmp, feet.stance, foot_err,
                com_err, ankle_w, reach, goal, ground)
