"""Validate a robot trajectory in MuJoCo against a robot description.

:func:`validate_trajectory` ties a :class:`~fpca_robot.robot.config.RobotConfig` and a
:class:`~fpca_robot.robot.trajectory.Trajectory` to the checks of :mod:`sim`: limit arrays come
from the config, the model from the config's scene. Every check is a value against a
threshold; *hard* checks decide ``passed`` (a failure means the trajectory must not be run
on the robot), soft checks warn.

Hard: joint position and velocity limits, self-collision, floor penetration, joint torque
(inverse dynamics with smoothed derivatives and floor forces at the stance soles' corners,
vs the config's torque limit), physics playback staying upright. Soft:
acceleration (torque limit over rotor inertia), foot skating, ZMP inside the support
polygon, physics tracking error and torso tilt.

A trajectory without a root path is replayed upright above the origin with its lowest sole
on the floor (``root_source: "floor-fit"``), a treadmill view: skating and ZMP then describe
that view, not a walk through space.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fpca_robot.errors import ConfigError
from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.scene import Prepared, prepare
from fpca_robot.robot.terrain import Staircase, terrain_scene
from fpca_robot.robot.trajectory import Trajectory
from fpca_robot.validation.report import Thresholds, ValidationReport
from fpca_robot.validation.terrain import TERRAIN_MODES, TerrainChoice, choose_terrain
from fpca_robot.validation.walk import HOLD_S, MIN_CYCLES

__all__ = ["perturbation_report", "terrain_model", "validate_trajectory"]

FloatArray = NDArray[np.float64]
Progress = Callable[[int], None]


def _acceleration_limits(config: RobotConfig, model: Any) -> FloatArray:
    """Acceleration limits [rad/s^2]: torque limit over the joint's rotor inertia (armature).

    The most a servo could accelerate with no load at all; a joint without armature has none.
    """
    from sim.model import joint_addresses

    addr = joint_addresses(model, list(config.joint_names))
    armature = np.array([model.dof_armature[addr[n].dof_adr] for n in config.joint_names])
    with np.errstate(divide="ignore"):
        return np.where(armature > 0, config.torque_limits() / np.maximum(armature, 1e-300),
                        np.inf)


def validate_trajectory(config: RobotConfig, traj: Trajectory, *, physics: bool = True,
                        thresholds: Thresholds | None = None, where: str = "<trajectory>",
                        progress: Progress | None = None, stabilizer: bool = False,
                        hold_s: float = HOLD_S, min_cycles: int = MIN_CYCLES,
                        terrain: str = "flat") -> ValidationReport:
    """Run every check of a trajectory on the robot.

    Args:
        config: the robot.
        traj: the trajectory (any joint order; the robot's joints exactly).
        physics: also run physics playback.
        thresholds: thresholds not given by the config.
        where: how messages name the trajectory (its file).
        progress: called with frames done (kinematics, then physics).
        stabilizer: run the closed-loop torso stabilizer
            (:class:`~fpca_robot.balance.stabilizer.Stabilizer`, the config's
            ``[stabilizer]`` gains) in the physics playback.
        hold_s: seconds of holding the last pose after the motion in physics.
        min_cycles: a periodic trajectory (one cycle) is played this many times.
        terrain: ``"flat"`` (the scene's floor) or ``"auto"``: stairs built from the
            trajectory's own footfall heights where they differ
            (:func:`~fpca_robot.validation.terrain.choose_terrain`); the kinematic checks
            measure heights from the tread under each foot and physics plays on the
            treads.

    Returns:
        The report (:class:`~fpca_robot.validation.report.ValidationReport`; its
        :meth:`~fpca_robot.validation.report.ValidationReport.to_json` is what
        ``validate --json`` writes).
    """
    from fpca_robot.validation.stance import foot_stance
    from sim import checks, kinematics, support, torques
    from sim.terrain import terrain_geom_names

    th = thresholds or Thresholds()
    prep = prepare(config, traj, where=where)
    model, names, t, q = prep.model, prep.joint_names, prep.t, prep.q
    rep = kinematics.replay(model, prep.qpos, contacts=True, progress=progress)
    choice = _terrain(config, prep, rep, terrain, min_cycles)
    stairs = choice.stairs
    if stairs is not None:
        assert config.scene_path is not None       # prepare checked it
        model = terrain_scene(config.scene_path, stairs)
        prep = replace(prep, model=model)
        rep = kinematics.replay(model, prep.qpos, contacts=True)
    stance = foot_stance(rep, t, terrain=stairs)
    support_z = 0.0 if stairs is None else _support_height(rep, stance, stairs)
    stall = np.array([config.servo_models[j.model].stall_torque_nm for j in config.joints])
    terms = torques.joint_torque_terms(model, prep.qpos, t, names, stance=stance)
    tau = terms.torque
    results = [
        checks.check_position_limits(q, t, names, *config.position_limits()),
        checks.check_velocity_limits(q, t, names, config.velocity_limits()),
        checks.check_acceleration_limits(q, t, names, _acceleration_limits(config, model)),
        checks.check_self_collision(model, rep, t, tolerance_mm=th.self_collision_mm),
        checks.check_floor_penetration(model, rep, t, threshold_mm=th.penetration_mm,
                                       terrain_geoms=terrain_geom_names(model)),
        support.check_foot_skating(rep, t, stance, threshold_mm=th.skating_mm),
        *support.check_zmp(rep, t, stance, min_fraction=th.zmp_fraction,
                           max_outside_mm=th.zmp_outside_mm, floor_z=support_z),
        torques.check_joint_torques(tau, t, names, config.torque_limits(), stall_torque=stall,
                                    damping_torque=terms.damping),
    ]
    phys: dict[str, Any] | None = None
    if physics:
        phys, physics_results = _physics(config, prep, th, stabilizer=stabilizer,
                                         hold_s=hold_s, min_cycles=min_cycles,
                                         progress=progress, stairs=stairs)
        results += physics_results
    return ValidationReport(
        robot=config.name, trajectory=where, frames=int(t.shape[0]), fps=prep.fps,
        duration_s=float(t[-1] - t[0]), root_source=prep.root_source, checks=tuple(results),
        thresholds=th, physics=phys,
        peak_torque_nm=dict(zip(names, np.abs(tau).max(axis=0).tolist(), strict=True)),
        stall_torque_nm=dict(zip(names, stall.tolist(), strict=True)),
        unsupported_force_n=float(terms.residual_force.max(initial=0.0)),
        unsupported_moment_nm=float(terms.residual_moment.max(initial=0.0)),
        terrain=choice.to_json())


def terrain_model(config: RobotConfig, prep: Prepared, mode: str, *,
                  min_cycles: int = MIN_CYCLES) -> tuple[Any, TerrainChoice]:
    """The scene a prepared trajectory is shown and played on, and the terrain chosen.

    ``mode`` as in :func:`validate_trajectory`: ``"flat"`` or ``"auto"``.
    """
    from sim import kinematics

    choice = _terrain(config, prep, kinematics.replay(prep.model, prep.qpos), mode,
                      min_cycles)
    if choice.stairs is None or config.scene_path is None:
        return prep.model, choice
    return terrain_scene(config.scene_path, choice.stairs), choice


def _terrain(config: RobotConfig, prep: Prepared, rep: Any, mode: str,
             min_cycles: int) -> TerrainChoice:
    """The terrain to validate on, from the replayed trajectory's footfalls."""
    from fpca_robot.validation.walk import playback_samples

    if mode not in TERRAIN_MODES:
        raise ConfigError(f"terrain {mode!r}: expected one of {', '.join(TERRAIN_MODES)}")
    if mode == "flat":
        return TerrainChoice(mode, None, 0)
    if prep.root_source != "trajectory":
        return TerrainChoice(mode, None, 0, "no root path: flat floor")
    samples = playback_samples(prep.t, prep.q, prep.root_pos, prep.root_quat, hold_s=0.0,
                               min_cycles=min_cycles)
    return choose_terrain(rep, prep.t, prep.root_pos, mode=mode, periodic=samples.periodic,
                          cycles=samples.cycles, heading=samples.heading)


def _support_height(rep: Any, stance: Any, stairs: Staircase) -> FloatArray:
    """Per frame, the mean tread height under the stance feet [m], shape (T,)."""
    from sim.kinematics import FEET

    under = np.stack([stairs.height_at(rep.sites[f.sole][:, :2]) for f in FEET], axis=1)
    st = np.asarray(stance, dtype=bool)
    count = st.sum(axis=1)
    mean = np.where(count > 0, (under * st).sum(axis=1) / np.maximum(count, 1),
                    under.mean(axis=1))
    return np.asarray(mean, dtype=np.float64)


def _physics(config: RobotConfig, prep: Prepared, th: Thresholds, *, stabilizer: bool,
             hold_s: float, min_cycles: int, progress: Progress | None = None,
             model: Any = None, stairs: Staircase | None = None
             ) -> tuple[dict[str, Any], list[Any]]:
    """Physics playback of the whole motion (cycles repeated, then a hold)."""
    import mujoco

    from fpca_robot.validation.walk import playback_samples, walk_figures
    from sim import model as sim_model
    from sim import playback

    model = prep.model if model is None else model
    goals = prep.q if prep.goals is None else prep.goals
    samples = playback_samples(prep.t, goals, prep.root_pos, prep.root_quat,
                               hold_s=hold_s, min_cycles=min_cycles)
    standing = sim_model.pelvis_height_on_floor(model, config.standing_dict())
    controller = None
    period = config.bus.period_s
    if stabilizer:
        from fpca_robot.balance import Stabilizer, stabilizer_gains

        gains = stabilizer_gains(config)
        controller = Stabilizer(config, gains)
        period = 1.0 / gains.control_hz
    terrain: dict[str, Any] = {}
    if stairs is not None:
        # the trajectory's first pose where it stands, its feet on their treads (the goals
        # add the servos' sag, which the loaded servos give back)
        terrain = {"ground": lambda xy: float(stairs.height_at(xy)),
                   "start_z": float(prep.root_pos[0, 2]) + 1e-4, "q0": prep.q[0]}
    result = playback.play(model, samples.t, samples.q, prep.joint_names,
                           root_pos0=prep.root_pos[0], root_quat0=prep.root_quat[0],
                           standing_height=standing, tilt_limit_deg=th.fall_tilt_deg,
                           height_fraction=th.fall_height_fraction, progress=progress,
                           controller=controller, control_period=period, **terrain)
    duration = float(samples.t[-1] - samples.t[0])
    checks = playback.physics_checks(result, duration,
                                     rmse_threshold_rad=th.tracking_rmse_rad,
                                     tilt_threshold_deg=th.tilt_warn_deg)
    weight = float(mujoco.mj_getTotalmass(model)) * float(-model.opt.gravity[2])
    phys = {"fell": result.fell, "fell_at_s": result.fell_at_s,
            "fall_reason": result.fall_reason, "max_tilt_deg": result.max_tilt_deg,
            "tracking_rmse_rad": result.tracking_rmse_rad,
            "per_joint_rmse_rad": result.per_joint_rmse_rad,
            "standing_height_m": result.standing_height,
            "sim_time_s": result.sim_time_s, "wall_time_s": result.wall_time_s,
            "realtime_factor": result.realtime_factor, "mujoco_warnings": result.warnings,
            **walk_figures(result, samples, weight_n=weight, stabilizer=stabilizer)}
    if stairs is not None:
        from fpca_robot.validation.terrain import treads_reached
        from sim import kinematics

        phys["stairs"] = treads_reached(stairs, kinematics.replay(model, result.qpos),
                                        result.foot_load, weight)
    return phys, checks


def perturbation_report(config: RobotConfig, traj: Trajectory, n: int, *, seed: int = 0,
                        stabilizer: bool = False, hold_s: float = HOLD_S,
                        min_cycles: int = MIN_CYCLES, thresholds: Thresholds | None = None,
                        where: str = "<trajectory>", terrain: str = "flat") -> dict[str, Any]:
    """Physics playback on ``n`` perturbed models; the fraction that stays up.

    Each model has its masses (+-20 % per body), friction (+-30 %), servo gains (+-20 %
    per actuator) and foot contact stiffness (time constant up to x2) varied
    (:func:`~fpca_robot.validation.walk.perturbed_model`), drawn from ``seed``; on the
    terrain ``terrain`` chooses (:func:`validate_trajectory`).

    Returns:
        ``{"n", "seed", "stabilizer", "upright_fraction", "runs": [{perturbation...,
        "upright_s", "duration_s", "steps", "distance_m", "fell_at_s"}, ...]}``.
    """
    from fpca_robot.validation.walk import perturbed_model

    if n < 1:
        raise ConfigError(f"--perturb: {n} models; expected at least 1")
    th = thresholds or Thresholds()
    prep = prepare(config, traj, where=where)
    base, choice = terrain_model(config, prep, terrain, min_cycles=min_cycles)
    rng = np.random.default_rng(seed)
    runs = []
    for _ in range(n):
        model, params = perturbed_model(base, rng)
        phys, _ = _physics(config, prep, th, stabilizer=stabilizer, hold_s=hold_s,
                           min_cycles=min_cycles, model=model, stairs=choice.stairs)
        runs.append({**params, **{k: phys[k] for k in ("upright_s", "duration_s", "steps",
                                                        "distance_m", "fell_at_s")}})
    up = sum(1 for r in runs if r["fell_at_s"] is None)
    return {"n": n, "seed": seed, "stabilizer": stabilizer, "upright_fraction": up / n,
            "runs": runs}
