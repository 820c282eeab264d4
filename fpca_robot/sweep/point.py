"""One point of a sweep: synthesize, (retarget,) validate.

A human-motion model is synthesized as a :class:`~fpca_robot.motion.motion.Motion` and retargeted
(:func:`fpca_robot.retarget.retarget`); a robot model's trajectory is synthesized directly,
optionally at the nearest coefficients inside the limits
(:func:`fpca_robot.model.limits_qp.respect_limits`). Either way the trajectory is judged by
:func:`fpca_robot.validation.validate.validate_trajectory`.

With ``balance`` every point's walk is re-planned so the robot can walk it
(``retarget --balance``; a robot model's trajectory through
:func:`fpca_robot.balance.robot_walk.balance_robot_walk`), with torque scaling when asked:
a periodic model synthesizes one cycle, which the plan repeats ``cycles`` times between a
still start and stop. A point the planner refuses (a jog's flight phases) is an error
point with the planner's message.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fpca_robot.errors import InfeasibleMotionError, RetargetError
from fpca_robot.sweep.grid import SweepError

__all__ = ["PointResult", "SweepOptions", "SweepSetup", "evaluate_point", "load_setup"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SweepOptions:
    """How each point is synthesized and judged.

    Attributes:
        method: retargeting method of human models (``"map"`` or ``"ik"``).
        solver: IK solver (``"batch"`` or ``"mink"``).
        time_scale: slow retargeted motions so the velocity limits hold.
        respect_limits: robot models: nearest coefficients inside the limits.
        metric: distance of ``respect_limits`` (``"l2"`` or ``"mahalanobis"``).
        physics: run physics playback.
        cycles: cycles synthesized (periodic models; else 1).
        fps: frame rate [1/s].
        duration: seconds per cycle, or ``None`` for the model's default.
        balance: re-plan each point's walk for balance; the plan repeats a periodic
            model's cycle ``cycles`` times.
        torque_scale: slow the motion until the joint torques fit (human models, or
            the balance plan of either kind).
        stabilizer: physics playback with the closed-loop stabilizer.
    """

    method: str = "ik"
    solver: str = "batch"
    time_scale: bool = False
    respect_limits: bool = False
    metric: str = "l2"
    physics: bool = True
    cycles: int = 2
    fps: float = 30.0
    duration: float | None = None
    balance: bool = False
    torque_scale: bool = False
    stabilizer: bool = False


@dataclass(frozen=True)
class SweepSetup:
    """A loaded model and robot, ready to evaluate points.

    Attributes:
        kind: ``"human"`` (a motion model) or ``"robot"`` (a robot model).
        model: the :class:`~fpca_robot.model.motion_model.MotionModel` or
            :class:`~fpca_robot.model.robot_model.RobotMotionModel`.
        robot: the :class:`~fpca_robot.robot.config.RobotConfig`.
        stddevs: ``sqrt(lambda_i)`` of the kept components, shape (m,).
        synthesizer: the human model's :class:`~fpca_robot.model.synthesis.Synthesizer`.
        limits: a robot model's position limits [rad] (lower, upper) and velocity limits
            [rad/s], each shape (J,) in the model's joint order.
    """

    kind: str
    model: Any
    robot: Any
    stddevs: FloatArray
    synthesizer: Any = None
    limits: tuple[FloatArray, FloatArray, FloatArray] | None = None


@dataclass(frozen=True)
class PointResult:
    """What one grid point gave.

    Attributes:
        index: the point's number.
        sd: its coordinates in standard deviations, shape (k,).
        alpha: the requested coefficients, shape (m,).
        alpha_used: the synthesized coefficients (moved by ``respect_limits``), (m,).
        passed: every hard check passed (False on an error).
        checks: the validation checks (``name, value, threshold, unit, passed, hard, op``).
        hard_failures: names of failed hard checks.
        warnings: names of failed soft checks.
        frames: trajectory frames; duration_s: its duration [s].
        time_scale: retarget slow-down factor (1.0 = not slowed).
        limited_samples: samples the retarget limits changed (all joints).
        fell_at_s: time of a fall in physics playback [s], or ``None``.
        error: why the point could not be synthesized (infeasible limits) or balanced,
            or ``None``.
        zmp_margin_mm: with ``balance``, the plan's least ZMP margin inside the support
            polygon [mm]; stride_scale: its stride factor; speed_m_per_s: its planned
            speed [m/s] (``None`` without balance).
    """

    index: int
    sd: tuple[float, ...]
    alpha: tuple[float, ...]
    alpha_used: tuple[float, ...]
    passed: bool
    checks: tuple[dict[str, Any], ...]
    hard_failures: tuple[str, ...]
    warnings: tuple[str, ...]
    frames: int = 0
    duration_s: float = 0.0
    time_scale: float = 1.0
    limited_samples: int = 0
    fell_at_s: float | None = None
    error: str | None = None
    zmp_margin_mm: float | None = None
    stride_scale: float | None = None
    speed_m_per_s: float | None = None


def _model_format(path: str) -> str | None:
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile):
        return None
    if not isinstance(data, np.lib.npyio.NpzFile):
        return None
    with data:
        if "format" not in data.files:
            return None
        fmt = np.asarray(data["format"])
    return str(fmt) if fmt.ndim == 0 and fmt.dtype.kind == "U" else None


def load_setup(model_path: str, robot: Any, options: SweepOptions) -> SweepSetup:
    """Load a human or robot model (told apart by the file's ``format``) and the robot.

    ``robot`` is a ``.toml`` file or name, or a loaded
    :class:`~fpca_robot.robot.config.RobotConfig`.

    Raises:
        ModelFileError: the model file is missing, corrupt or foreign.
        ConfigError: the robot description is invalid.
        SweepError: a robot model whose joints are not the robot's, or bad options.
    """
    from fpca_robot.model.robot_file import FORMAT as ROBOT_FORMAT
    from fpca_robot.robot import load_robot
    from fpca_robot.robot.config import RobotConfig

    if options.method not in ("map", "ik"):
        raise SweepError(f"method {options.method!r}: expected map or ik")
    if options.cycles < 1 or not np.isfinite(options.fps) or options.fps <= 0:
        raise SweepError(f"cycles {options.cycles} and fps {options.fps}: expected >= 1 "
                         "and > 0")
    config = robot if isinstance(robot, RobotConfig) else load_robot(robot)
    if _model_format(model_path) == ROBOT_FORMAT:
        from fpca_robot.model.robot_file import load_robot_model

        rmodel = load_robot_model(model_path)
        if options.torque_scale and not options.balance:
            raise SweepError(f"{model_path}: --torque-scale of a robot model needs --balance "
                             "(it re-plans the balanced walk at slower paces)")
        if set(rmodel.joint_names) != set(config.joint_names):
            raise SweepError(f"{model_path}: the model's joints {list(rmodel.joint_names)} "
                             f"are not the joints of robot {config.name!r} "
                             f"({', '.join(config.joint_names)})")
        idx = np.asarray([config.index(n) for n in rmodel.joint_names])
        lo, hi = config.position_limits()
        limits = (lo[idx], hi[idx], config.velocity_limits()[idx])
        return SweepSetup("robot", rmodel, config, np.asarray(rmodel.stddevs), limits=limits)
    if options.respect_limits:
        raise SweepError(f"{model_path}: --respect-limits needs a robot model (from "
                         "'fpca-robot robot-fit'); a human model is retargeted instead")
    from fpca_robot.model.motion_file import load_model
    from fpca_robot.model.synthesis import Synthesizer

    model = load_model(model_path)
    std = np.sqrt(np.clip(model.eigenvalues[:model.n_components], 0.0, None))
    return SweepSetup("human", model, config, std, synthesizer=Synthesizer(model))


def _cycles(setup: SweepSetup, options: SweepOptions) -> int:
    return options.cycles if setup.model.periodic and not options.balance else 1


def _balanced(setup: SweepSetup, options: SweepOptions, name: str, traj: Any = None,
              motion: Any = None) -> Any:
    """The point's walk (a robot ``traj`` or a human ``motion``) re-planned for balance.

    Returns:
        The :class:`~fpca_robot.retarget.result.RetargetResult` of the balanced walk.

    Raises:
        RetargetError: the planner refuses the walk.
    """
    import dataclasses

    from fpca_robot.balance import balance_config
    from fpca_robot.balance.retarget import balanced_retarget
    from fpca_robot.balance.robot_walk import balance_robot_walk
    from fpca_robot.retarget import retarget
    from fpca_robot.robot.trajectory import Trajectory

    robot, periodic = setup.robot, bool(setup.model.periodic)
    cfg = dataclasses.replace(balance_config(robot), cycles=options.cycles)
    if motion is None:
        order = [traj.joint_names.index(n) for n in robot.joint_names]
        traj = Trajectory(traj.t, traj.q[:, order], robot.joint_names, traj.fps)
        return balance_robot_walk(traj, robot, periodic=periodic,
                                  torque_scale=options.torque_scale,
                                  config=cfg, where=name)
    source = retarget(motion, robot, "ik", solver=options.solver, periodic=periodic)
    return balanced_retarget(motion, robot, source, solver=options.solver, periodic=periodic,
                             torque_scale=options.torque_scale, config=cfg)


def evaluate_point(setup: SweepSetup, options: SweepOptions, index: int,
                   sd: FloatArray) -> PointResult:
    """Synthesize, (retarget,) and validate the point ``sd`` (k,) [standard deviations]."""
    from fpca_robot.validation.validate import validate_trajectory

    k = sd.shape[0]
    alpha = np.zeros(setup.stddevs.shape[0])
    alpha[:k] = sd * setup.stddevs[:k]
    used = alpha
    time_scale, limited = 1.0, 0
    cycles = _cycles(setup, options)
    name = f"sweep point {index}"
    sd_t = tuple(float(v) for v in sd)
    alpha_t = tuple(float(v) for v in alpha)
    if setup.kind == "robot":
        from fpca_robot.model.limits_qp import respect_limits

        model = setup.model
        duration = model.mean_duration if options.duration is None else options.duration
        if options.respect_limits and setup.limits is not None:
            try:
                used, _ = respect_limits(model, alpha, duration, *setup.limits,
                                         fps=options.fps, cycles=cycles,
                                         metric=options.metric)
            except InfeasibleMotionError as exc:
                return PointResult(index, sd_t, alpha_t, alpha_t, passed=False, checks=(),
                                   hard_failures=(), warnings=(), error=str(exc))
        traj = model.synthesize(used, duration=duration, fps=options.fps, cycles=cycles)
        motion = None
    else:
        from fpca_robot.retarget import retarget

        motion = setup.synthesizer.motion(alpha, duration=options.duration, fps=options.fps,
                                          cycles=cycles, name=name)
        if not options.balance:
            result = retarget(motion, setup.robot, options.method,
                              time_scale=options.time_scale, solver=options.solver,
                              torque_scale=options.torque_scale)
            traj = result.trajectory
            time_scale, limited = float(result.report.time_scale), result.report.total_limited
    balance: dict[str, Any] = {}
    if options.balance:
        try:
            result = _balanced(setup, options, name, traj=traj if motion is None else None,
                               motion=motion)
        except RetargetError as exc:
            return PointResult(index, sd_t, alpha_t, tuple(float(v) for v in used),
                               passed=False, checks=(), hard_failures=(), warnings=(),
                               error=f"not balanced: {exc}")
        traj = result.trajectory
        time_scale = float(result.report.time_scale)  # the plan's pace, torques included
        limited = result.report.total_limited
        balance = {k: float(result.corrections[k])
                   for k in ("zmp_margin_mm", "stride_scale", "speed_m_per_s")}
    report = validate_trajectory(setup.robot, traj, physics=options.physics, where=name,
                                 stabilizer=options.stabilizer and options.physics)
    keys = ("name", "value", "threshold", "unit", "passed", "hard", "op")
    checks = tuple({k: c.as_dict()[k] for k in keys} for c in report.checks)
    return PointResult(index, sd_t, alpha_t, tuple(float(v) for v in used),
                       passed=report.passed, checks=checks,
                       hard_failures=tuple(report.hard_failures),
                       warnings=tuple(report.warnings), frames=report.frames,
                       duration_s=report.duration_s, time_scale=time_scale,
                       limited_samples=int(limited), fell_at_s=report.fell_at_s,
                       **balance)


# -- worker processes ------------------------------------------------------------------
