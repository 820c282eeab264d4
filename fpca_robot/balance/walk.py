"""Balance-aware retargeting of a walk: from a retargeted source to a walk the robot can stand.

:func:`balance_walk` takes the ordinary retargeted trajectory (IK feet, root path, soles
on the floor) at the human's pace and:

1. finds each foot's stance in it (:func:`sim.support.foot_stance` on the replayed model)
   and the ankle points on the floor, hence the footsteps
   (:func:`~fpca_robot.balance.footsteps.support_schedule`);
2. plans the walk (:func:`~fpca_robot.balance.plan.plan_walk`) at a pace (time scale)
   and stride scale: the stride is lowered (x 0.85 a time) until the legs reach every
   footstep within a millimetre without stretching beyond ``max_reach`` of their length
   (a straight knee is a singularity: the swing would start with a jerk), the pace
   slowed until every joint keeps its velocity limit (uniformly, or with per-phase time
   scales only the support phases where a joint is too fast; the ZMP plan is made at
   that pace, so the slowed walk stays balanced);
3. reports the plan's ZMP margin: the least distance of the planned motion's cart-table
   ZMP (from the model's full-body CoM) inside the support polygon of the stance soles.

Units: positions [m], angles [rad], times [s], margins [mm] where named so.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fpca_robot.balance.config import BalanceConfig
from fpca_robot.balance.footsteps import SIDES, SupportSchedule, _runs, support_schedule
from fpca_robot.balance.plan import Plan, plan_walk
from fpca_robot.errors import RetargetError
from fpca_robot.motion.rotations import quat_to_matrix
from fpca_robot.retarget.ground import SoleBoxes, sole_boxes
from fpca_robot.retarget.ik import RobotLegs
from fpca_robot.retarget.legs import legs_fk
from fpca_robot.retarget.limits import velocity_ratio
from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.trajectory import Trajectory

__all__ = ["BalanceResult", "balance_walk", "zmp_margin_mm"]

FloatArray = NDArray[np.float64]

STRIDE_SHRINK = 0.85
FOOT_TOLERANCE_M = 1e-3
MAX_ATTEMPTS = 16
STYLE_WARP_S = 0.3
"""Width (standard deviation) [s] of the smoothing of the arms' and head's time warp."""

RISE_SHRINK = 0.9
"""Factor on the stair rise per attempt when the legs cannot step over the motion's."""

MIN_RISE_SHARE = 0.4
"""Lowest share of the motion's own rise tried before stairs are refused."""

STAIR_DOUBLE_S = 0.4
"""Shortest double support on stairs [s]: the CoM moves a rise as well as a step."""


@dataclass(frozen=True, eq=False)
class BalanceResult:
    """A balanced walk and how it was made.

    Attributes:
        trajectory: the planned walk (root path included) at the plan's rate.
        plan: the plan.
        schedule: its footsteps.
        zmp_margin_mm: least margin of the planned ZMP inside the support polygon [mm]
            (negative: outside somewhere).
        crouch_m: the pelvis crouch cap used [m] (on stairs the legs' reach sets the
            height).
        motion_rise_m: on stairs, the motion's own rise per step [m] (the plan's
            ``schedule.rise`` is lower where the legs cannot step over it).
    """

    trajectory: Trajectory
    plan: Plan
    schedule: SupportSchedule
    zmp_margin_mm: float
    crouch_m: float = 0.0
    motion_rise_m: float = 0.0

    def to_json(self) -> dict[str, Any]:
        """JSON-ready figures (the retarget report's ``balance``)."""
        s = self.schedule
        walking = max(s.duration - 2 * s.settle, 1e-9)
        return {"zmp_margin_mm": self.zmp_margin_mm, "stride_scale": s.stride_scale,
                "speed_m_per_s": s.planned_distance_m / walking,
                "planned_distance_m": s.planned_distance_m,
                "footfalls": s.n_footfalls, "pace_factor": s.mean_factor,
                "phase_pace": ([float(s.phase_factors.min()), float(s.phase_factors.max())]
                               if s.phase_factors.size else [s.factor, s.factor]),
                "duration_s": s.duration, "settle_s": s.settle,
                "heading": s.heading.tolist(),
                "foot_error_mm": 1000.0 * self.plan.foot_error_m,
                "com_error_mm": 1000.0 * self.plan.com_error_m,
                "crouch_m": self.crouch_m,
                "stairs": self._stairs()}

    def _stairs(self) -> dict[str, Any] | None:
        """The stairs figures, ``None`` on level ground.

        Keys: ``rise_m``, ``motion_rise_m``, ``rise_share``, ``steps``,
        ``step_length_m`` {``min``, ``max``}.
        """
        from fpca_robot.balance.stairs import stair_step_lengths

        s = self.schedule
        if not s.rise:
            return None
        lengths = stair_step_lengths(s)
        return {"rise_m": s.rise, "motion_rise_m": self.motion_rise_m,
                "rise_share": s.rise / self.motion_rise_m if self.motion_rise_m else 1.0,
                "steps": s.n_footfalls + 1,
                "step_length_m": {"min": float(lengths.min()), "max": float(lengths.max())}}


def _soles(legs: RobotLegs) -> SoleBoxes:
    return sole_boxes(legs.model, legs.foot_bodies,
                      {s: leg.ankle_local for s, leg in legs.legs.items()})


def _ankle_world(traj: Trajectory, legs: RobotLegs) -> FloatArray:
    """Ankle points in the world [m], shape (T, 2, 3)."""
    assert traj.root_pos is not None and traj.root_quat is not None
    rot = quat_to_matrix(traj.root_quat)
    out = []
    for side in SIDES:
        leg = legs.legs[side]
        ankle, _ = legs_fk(leg, traj.q[:, list(leg.columns)])
        out.append(traj.root_pos + np.einsum("tab,tb->ta", rot, ankle))
    return np.stack(out, axis=1)


def _source_stance(robot: RobotConfig, traj: Trajectory,
                   stairs: bool = False) -> NDArray[np.bool_]:
    """Stance of the source's feet: on the floor at 0, or (stairs) from the root estimate.

    On stairs the source's world feet do not rest at known heights, so the stance comes
    from the feet's motion relative to the pelvis
    (:func:`~fpca_robot.robot.root_estimate.estimate_trajectory_root`).
    """
    from fpca_robot.robot.scene import robot_scene
    from fpca_robot.validation.stance import foot_stance
    from sim import kinematics

    if robot.scene_path is None:
        raise RetargetError(f"robot {robot.name}: balancing needs a scene (robot on a floor)")
    assert traj.root_pos is not None and traj.root_quat is not None
    model = robot_scene(robot).scene
    if stairs:
        from fpca_robot.robot.root_estimate import estimate_trajectory_root

        return np.asarray(estimate_trajectory_root(traj, model).stance, dtype=bool)
    qpos = kinematics.trajectory_qpos(model, traj.q, traj.joint_names, traj.root_pos,
                                      traj.root_quat)
    rep = kinematics.replay(model, qpos)
    return foot_stance(rep, traj.t)


def _worst_limits(plan: Plan, legs: RobotLegs, robot: RobotConfig) -> str:
    """The leg joints at their limits where the plan's legs miss their footsteps most."""
    lower, upper = robot.position_limits()
    names = robot.joint_names
    at: set[str] = set()
    for s in SIDES:
        cols = list(legs.legs[s].columns)
        q = plan.q[:, cols]
        hit = (q <= lower[cols] + 1e-3) | (q >= upper[cols] - 1e-3)
        at.update(names[cols[j]] for j in np.flatnonzero(hit.any(axis=0)))
    return "joint limits of " + ", ".join(sorted(at)) if at else "no joint limit"


def _standing_com_x(legs: RobotLegs, q: FloatArray) -> float:
    """Fore-aft offset of the full-body CoM from the pelvis in a pose [m] (torso frame).

    The plan's single-support ZMP point lies this far ahead of the stance ankle.
    """
    import mujoco

    model = legs.model
    data = mujoco.MjData(model)
    for k, name in enumerate(legs.joint_names):
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        data.qpos[int(model.jnt_qposadr[j])] = q[k]
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    root = int(model.body_parentid[model.jnt_bodyid[mujoco.mj_name2id(
        model, mujoco.mjtObj.mjOBJ_JOINT, legs.joint_names[legs.legs["l"].columns[0]])]])
    rot = data.xmat[root].reshape(3, 3)
    return float((rot.T @ (data.subtree_com[root] - data.xpos[root]))[0])


def zmp_margin_mm(plan: Plan, soles: SoleBoxes, heading: FloatArray) -> float:
    """Least margin [mm] of the plan's cart-table ZMP inside the stance soles' hull."""
    from sim.support import convex_hull, polygon_signed_distance, zmp_cart_table

    zmp = zmp_cart_table(plan.com, plan.t, floor_z=0.0 if plan.ground is None else plan.ground)
    yaw = float(np.arctan2(heading[1], heading[0]))
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    signs = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]], dtype=np.float64)
    local = {s: np.concatenate([soles.centre[s][b, :2] + signs * soles.half[s][b, :2]
                                for b in range(soles.centre[s].shape[0])]) for s in SIDES}
    worst = -np.inf
    for k in range(plan.t.shape[0]):
        pts = [plan.ankle_world[s][k, :2] + local[s] @ rot.T
               for i, s in enumerate(SIDES) if plan.stance[k, i]]
        if not pts:
            continue
        d = polygon_signed_distance(zmp[k], convex_hull(np.concatenate(pts)))
        worst = max(worst, d)
    return float(-1000.0 * worst)


def _style(q_src: FloatArray, schedule: SupportSchedule, t: FloatArray,
           periodic: bool) -> FloatArray:
    """Source angles resampled onto the plan's times (arms and head keep their style).

    The source time follows the plan's time warp smoothed over ``STYLE_WARP_S`` (a
    Gaussian, monotonic still): the pace changes from one support phase to the next
    (:mod:`~fpca_robot.balance.pace`), and an arm swing squeezed into a short double
    support and stretched through the swings would move the arms in jerks for the sake
    of a few hundredths of a second of phase with the legs.
    """
    n = q_src.shape[0]
    kept = schedule.source_start + np.arange(schedule.frame_times.shape[0], dtype=np.float64)
    frame = np.interp(t, schedule.frame_times, kept)
    if t.shape[0] > 2:
        dt = float(t[1] - t[0])
        reach = int(np.ceil(3 * STYLE_WARP_S / dt))
        kernel = np.exp(-0.5 * (np.arange(-reach, reach + 1) * dt / STYLE_WARP_S) ** 2)
        padded = np.concatenate([np.full(reach, frame[0]), frame, np.full(reach, frame[-1])])
        frame = np.convolve(padded, kernel / kernel.sum(), mode="valid")
    if periodic:
        frame = np.mod(frame, n)
        lo = np.floor(frame).astype(int) % n
        hi = (lo + 1) % n
    else:
        frame = np.clip(frame, 0, n - 1)
        lo = np.floor(frame).astype(int)
        hi = np.minimum(lo + 1, n - 1)
    w = (frame - np.floor(frame))[:, None]
    return np.asarray((1 - w) * q_src[lo] + w * q_src[hi], dtype=np.float64)


def balance_walk(source: Trajectory, robot: RobotConfig, legs: RobotLegs,
                 cfg: BalanceConfig, *, periodic: bool = False,
                 min_factor: float = 1.0, phase_factors: FloatArray | None = None,
                 climb_m: float = 0.0) -> BalanceResult:
    """Re-plan a retargeted walk so the robot can walk it on its own feet.

    Args:
        source: the retargeted walk at the human's pace, with its root path and soles
            on the floor (``retarget(..., method="ik", ground=True)``).
        robot: the robot config (its joint order is the source's).
        legs: the robot's legs.
        cfg: the ``[balance]`` settings.
        periodic: the source is one cycle; it is repeated ``cfg.cycles`` times.
        min_factor: the slowest start pace (time scale) to try.
        phase_factors: a further time scale per support phase, multiplying the pace
            (:func:`~fpca_robot.balance.footsteps.support_schedule`); default none. Given,
            a phase where a joint is over its velocity limit is slowed alone. Not used on
            stairs (one pace for the whole climb).
        climb_m: the source's height change at robot scale [m] (per cycle when
            ``periodic``): stairs (:mod:`~fpca_robot.balance.stairs`) when the rise per
            footfall it gives exceeds
            :data:`~fpca_robot.robot.terrain.FLAT_THRESHOLD_M`.

    Raises:
        RetargetError: no root path, no double support or a flight phase, or no stride
            and pace found that the legs can reach within the velocity limits.
    """
    if source.root_pos is None or source.root_quat is None:
        raise RetargetError("balancing needs the walk's root path (root_pos, root_quat)")
    from fpca_robot.balance.plan import sole_span
    from fpca_robot.balance.stairs import (
        STAIR_CROUCH_M,
        STAIR_ZMP_SHIFT_M,
        rise_per_step,
        stair_step_lengths,
        stair_step_needed,
    )
    from fpca_robot.robot.terrain import FLAT_THRESHOLD_M

    soles = _soles(legs)
    stance = _source_stance(robot, source)
    landings = sum(max(len(_runs(stance[:, i])) - 1, 0) for i in range(2))
    rise = rise_per_step(climb_m, periodic=periodic, footfalls=landings)
    stairs = abs(rise) > FLAT_THRESHOLD_M
    if not stairs:
        rise = 0.0
    else:
        stance = _source_stance(robot, source, stairs=True)
    motion_rise = rise
    if stairs:
        # one pace for the whole climb: a single support paced faster than its neighbours
        # swings the CoM further from the stance ankle, and a leg stepping up a rise has no
        # reach to spare (measured: the built-in upstairs plans at 81 % of its rise with
        # one pace; with a pace per phase no rise down to 40 % of it could be reached)
        phase_factors = None
    ankles = _ankle_world(source, legs)
    facing = quat_to_matrix(source.root_quat[:1])[0][:2, 0]
    q_stand = robot.standing_q()
    ankle_z = -float(min((soles.centre[s][:, 2] - soles.half[s][:, 2]).min() for s in SIDES))
    stand_ankles = {s: legs_fk(legs.legs[s], q_stand[None, list(legs.legs[s].columns)])[0][0]
                    for s in SIDES}
    width = cfg.step_width_m or float(stand_ankles["l"][1] - stand_ankles["r"][1])
    zero = {s: legs_fk(legs.legs[s], np.zeros((1, len(legs.legs[s].columns))))[0][0]
            for s in SIDES}
    straight_z = ankle_z - float(min(zero[s][2] for s in SIDES))
    crouch = STAIR_CROUCH_M if stairs else cfg.crouch_m
    v_max = robot.velocity_limits()
    factor, stride = max(min_factor, 1e-3), cfg.stride_scale
    need, shift = 0.0, 0.0
    if stairs:
        com_x = _standing_com_x(legs, q_stand)
        shift = STAIR_ZMP_SHIFT_M if rise > 0 else 0.0
        need = stair_step_needed(sole_span(soles), com_x + shift, cfg.zmp_margin_m, rise)
    last = ""
    for _ in range(MAX_ATTEMPTS):
        pelvis_z = straight_z - crouch
        schedule = support_schedule(stance, ankles[:, :, :2], source.root_pos[:, :2], facing,
                                    source.fps, factor=factor, stride_scale=stride,
                                    step_width=width, settle=cfg.settle_s,
                                    periodic=periodic, cycles=cfg.cycles,
                                    min_double_s=max(cfg.min_double_support_s, STAIR_DOUBLE_S)
                                    if stairs else cfg.min_double_support_s,
                                    phase_factors=phase_factors, rise=rise)
        if stairs:
            # one pace, so the pacing has no phases to re-plan (it stops after one pass)
            schedule = replace(schedule, phase_factors=np.zeros(0))
        if stairs:
            shortest = float(stair_step_lengths(schedule).min())
            if shortest < need - 1e-4:
                # the whole sole must stand on its tread: a longer stride, not a shorter
                stride *= need / max(shortest, 1e-3)
                last = (f"a step of {1000 * shortest:.0f} mm is shorter than the "
                        f"{1000 * need:.0f} mm the treads need")
                continue
        n = int(np.floor(schedule.duration * cfg.plan_fps + 1e-9)) + 1
        t = np.arange(n) / cfg.plan_fps
        style = _style(source.q, schedule, t, periodic)
        plan = plan_walk(schedule, legs, soles, style, q_stand, fps=cfg.plan_fps,
                         lift=cfg.lift_m, margin=cfg.zmp_margin_m, pelvis_z=pelvis_z,
                         ankle_z=ankle_z, preview_s=cfg.preview_s,
                         iterations=cfg.com_iterations, compliance=cfg.compliance,
                         zmp_travel=0.0 if stairs else cfg.zmp_travel_m,
                         lag=cfg.lag_compensation, max_reach=cfg.max_reach, zmp_shift=shift)
        goal = plan.q if plan.q_goal is None else plan.q_goal
        if stairs and (plan.foot_error_m > FOOT_TOLERANCE_M or plan.reach > cfg.max_reach):
            last = (f"with {1000 * rise:+.0f} mm rises and {1000 * need:.0f} mm steps the legs "
                    f"miss a footstep by {1000 * plan.foot_error_m:.1f} mm (at "
                    f"{_worst_limits(plan, legs, robot)}) or stretch to "
                    f"{100 * plan.reach:.0f} % of their length")
            if abs(rise) * RISE_SHRINK < MIN_RISE_SHARE * abs(motion_rise):
                raise RetargetError(f"the stairs cannot be climbed: {last}")
            # lower steps: the rise the legs can step over, reported against the motion's
            rise *= RISE_SHRINK
            continue
        if plan.foot_error_m > FOOT_TOLERANCE_M or plan.reach > cfg.max_reach:
            stride *= STRIDE_SHRINK
            last = (f"the legs miss a footstep by {1000 * plan.foot_error_m:.1f} mm or "
                    f"stretch to {100 * plan.reach:.0f} % of their length at stride "
                    f"x{stride / STRIDE_SHRINK:.2f}")
            continue
        step_ratio = velocity_ratio(goal, cfg.plan_fps, v_max).max(axis=1) if n > 1 \
            else np.zeros(0)
        ratio = float(step_ratio.max()) if step_ratio.size else 0.0
        if ratio > 1.0:
            last = f"a joint is {ratio:.2f}x its velocity limit"
            if phase_factors is not None and schedule.n_phases == len(phase_factors):
                # slow only the phases where a joint is too fast
                over = np.zeros(schedule.n_phases)
                np.maximum.at(over, schedule.phase_at(t[:-1]), step_ratio)
                phase_factors = np.asarray(phase_factors, dtype=np.float64) * np.where(
                    over > 1.0, over * 1.03, 1.0)
            else:
                factor *= ratio * 1.03
            continue
        lower, upper = robot.position_limits()
        offset = np.clip(goal, lower, upper) - plan.q if cfg.compliance else None
        traj = Trajectory(np.arange(n) / cfg.plan_fps, plan.q, robot.joint_names,
                          cfg.plan_fps, plan.root_pos, plan.root_quat, offset)
        return BalanceResult(traj, plan, schedule, zmp_margin_mm(plan, soles,
                                                                 schedule.heading),
                             crouch, motion_rise)
    raise RetargetError(f"no balanced walk found in {MAX_ATTEMPTS} attempts: {last}")
