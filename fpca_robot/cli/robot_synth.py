"""``fpca-robot robot-fit`` and ``robot-synth``: a model of robot trajectories, limit-aware.

``robot-fit`` fits a :class:`~fpca_robot.model.robot_model.RobotMotionModel` on robot trajectory
files (from ``fpca-robot retarget``, one gait cycle each for the Fourier basis).
``robot-synth`` synthesizes a robot trajectory from it; with ``--respect-limits`` the
coefficients are the nearest ones whose motion stays inside the robot's position and
velocity limits (:func:`~fpca_robot.model.limits_qp.respect_limits`); with ``--balance``
the synthesized walk is re-planned for balance
(:func:`~fpca_robot.balance.robot_walk.balance_robot_walk`).

The ``synth`` command reuses this module: :func:`add_robot_options` adds ``--robot``,
``--respect-limits``, ``--metric`` and ``--n-check`` to its parser, and when
:func:`wants_robot` is true it hands the parsed arguments to :func:`run_robot_synth`
(which reads ``model``, ``coef``, ``duration``, ``fps``, ``cycles``, ``output`` and
``json``, and refuses the ``synth`` options it cannot honour).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from fpca_robot.cli.common import BASIS_KINDS, expand_folders, parse_floats

__all__ = ["add_robot_options", "register", "run_robot_fit", "run_robot_synth", "wants_robot"]

METRICS = ("l2", "mahalanobis")
"""The metrics of :func:`fpca_robot.model.limits_qp.respect_limits` (kept here so that building
the command line does not import the numerical modules)."""

_FIT_EPILOG = """\
examples:
  fpca-robot retarget walk_000.bvh --method map --time-scale -o cycles/walk_000.npz
  fpca-robot robot-fit cycles/*.npz -o walk_robot.npz
  fpca-robot robot-fit cycles/ --robot configs/op3.toml --pose-dims 8 --json -o m.npz
  fpca-robot robot-fit kicks/*.npz --basis bspline -o kick_robot.npz

Every file is one clip: for the Fourier basis (default) a gait cycle cut so that the frame
after its last would be its first again; its duration is frames / fps. A folder stands
for the .npz files in it. All files must have the same joint names, in the same order.
"""

_SYNTH_EPILOG = """\
examples:
  fpca-robot robot-synth walk_robot.npz --coef 0.05,-0.02 -o traj.npz
  fpca-robot robot-synth walk_robot.npz --robot configs/op3.toml --coef=-0.3 \\
      --respect-limits --duration 1.6 --fps 100 --cycles 3 -o traj.npz --json
  fpca-robot synth walk_robot.npz --coef 0.1 --robot op3 --respect-limits -o traj.npz
  fpca-robot robot-synth walk_robot.npz --coef 0.05 --balance --torque-scale -o walk.npz

--coef: the first coefficients (the rest are 0; see 'robot-fit --json' for each one's
  standard deviation, 'stddevs'); without --coef or --clip the mean motion.
--respect-limits: the coefficients nearest the request (Euclidean: the nearest joint
  curves in L2; --metric mahalanobis weighs each by 1/eigenvalue) such that every joint
  stays inside its position limits and below its velocity limit at every frame, at
  --n-check uniform times per cycle and between consecutive frames. A request already
  inside the limits is kept exactly; an impossible one is an error naming the joint and
  the time. Without it, the output is reported (not clipped) when it leaves the limits.
--duration: seconds per cycle (default: the training clips' mean); velocities scale
  with 1 / duration, so a shorter cycle may be infeasible.

--balance: re-plan the synthesized walk so the robot can walk it on its own feet, as
  'retarget --balance' does: the root path from the robot's own foot contacts,
  footsteps (stride scaled, the robot config's [balance] table), the centre of mass by
  ZMP preview control, the pelvis crouched and the torso upright, the legs re-solved by
  IK, the arms and head keeping the synthesized angles, at a pace inside the velocity
  limits; --torque-scale (as for retarget) then re-plans at slower paces until the joint
  torques fit (several plans: seconds to minutes). A periodic model's cycle is repeated
  --cycles times (default: the [balance] table's cycles) between a still start and stop.
  A model fitted on cycles that were balanced already has its stride scaled once more.

JSON keys: model, robot, mode, alpha_requested, alpha, respect_limits, limits (the QP
report: changed, distance, active, solve_time_s, ...), duration_s, cycles, frames, fps,
within_limits, max_velocity_ratio, max_position_excess_rad, out_of_limit_samples, output;
with --balance also zmp_margin_mm, stride_scale, speed_m_per_s, balance (as 'retarget
--balance'), time_scale, torque_time_scale, torque_scaling and synthesized {frames, fps,
duration_s} (the walk before planning; the other keys describe the balanced output).
"""


def add_robot_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--robot``, ``--respect-limits``, ``--metric`` and ``--n-check`` to a parser."""
    parser.add_argument("--robot", default=None, metavar="ROBOT",
                        help="robot .toml file or a name in configs/ (robot-synth: default "
                        "op3); write a robot trajectory .npz from a robot model")
    parser.add_argument("--respect-limits", action="store_true",
                        help="nearest coefficients inside the robot's position and velocity "
                        "limits (a QP)")
    parser.add_argument("--metric", choices=METRICS, default="l2",
                        help="distance to the requested coefficients (default l2)")
    parser.add_argument("--n-check", type=int, default=200, metavar="N",
                        help="uniform check times per cycle besides the frames (default 200)")


def wants_robot(args: argparse.Namespace) -> bool:
    """Whether ``synth`` arguments ask for a robot trajectory (``--robot`` or limits)."""
    return getattr(args, "robot", None) is not None or bool(getattr(args, "respect_limits",
                                                                    False))


def _alpha(args: argparse.Namespace, model: Any) -> tuple[Any, str]:
    import numpy as np

    from fpca_robot.errors import SynthesisError

    for opt, attr in (("--from", "from_clip"), ("--to", "to_clip"), ("--key-pose", "key_pose")):
        if getattr(args, attr, None):
            raise SynthesisError(f"{opt} is not available with --robot; give --coef")
    coef, clip = getattr(args, "coef", None), getattr(args, "clip", None)
    if clip is not None:
        names = list(model.clip_names)
        idx = int(clip) if clip.isdigit() and int(clip) < len(names) else \
            next((i for i, n in enumerate(names) if n == clip or Path(n).stem == clip), None)
        if idx is None:
            shown = ", ".join(names[:4]) + (", ..." if len(names) > 4 else "")
            raise SynthesisError(f"clip {clip!r} is not a training clip of the model ({shown})")
        return model.scores[idx], f"clip {names[idx]}"
    if coef is None:
        return model.full_alpha([]), "mean"
    return model.full_alpha(np.asarray(parse_floats(coef, "--coef"))), "coefficients"


def _limits_in_model_order(robot: Any, model: Any, where: str) -> tuple[Any, Any, Any]:
    import numpy as np

    from fpca_robot.errors import SynthesisError

    missing = [n for n in model.joint_names if n not in robot.joint_names]
    if missing:
        raise SynthesisError(f"{where}: the model's joints {missing} are not joints of robot "
                             f"{robot.name!r} ({', '.join(robot.joint_names)})")
    idx = np.asarray([robot.index(n) for n in model.joint_names])
    lo, hi = robot.position_limits()
    return lo[idx], hi[idx], robot.velocity_limits()[idx]


def _output_check(q: Any, fps: float, lo: Any, hi: Any, vel: Any,
                  names: tuple[str, ...]) -> dict[str, Any]:
    import numpy as np

    outside = (q < lo) | (q > hi)
    ratio = np.abs(np.diff(q, axis=0)) * fps / vel if q.shape[0] > 1 else np.zeros((1, len(vel)))
    over = np.vstack([ratio > 1.0, np.zeros((1, len(vel)), dtype=bool)]) | outside
    return {"within_limits": not bool(over.any()),
            "max_velocity_ratio": float(ratio.max()),
            "max_position_excess_rad": float(max((q - hi).max(), (lo - q).max())),
            "out_of_limit_samples": {n: int(c) for n, c in zip(names, over.sum(axis=0),
                                                               strict=True) if c}}


def run_robot_synth(args: argparse.Namespace) -> int:
    """Synthesize a robot trajectory from a robot model (``robot-synth``, ``synth --robot``)."""
    from fpca_robot.errors import SynthesisError
    from fpca_robot.model.limits_qp import respect_limits
    from fpca_robot.model.robot_file import load_robot_model
    from fpca_robot.robot import load_robot
    from fpca_robot.robot.trajectory import Trajectory, save_trajectory

    if Path(args.output).suffix.lower() != ".npz":
        raise SynthesisError(f"output {args.output}: a robot trajectory is written as .npz")
    robot = load_robot(args.robot or "op3")
    model = load_robot_model(args.model)
    lo, hi, vel = _limits_in_model_order(robot, model, args.model)
    alpha, mode = _alpha(args, model)
    duration = model.mean_duration if args.duration is None else float(args.duration)
    cycles = 1 if args.cycles is None else int(args.cycles)
    report: dict[str, Any] = {"model": args.model, "robot": robot.name, "mode": mode,
                              "alpha_requested": [float(v) for v in alpha],
                              "respect_limits": bool(args.respect_limits)}
    if args.respect_limits:
        alpha, qp = respect_limits(model, alpha, duration, lo, hi, vel, n_check=args.n_check,
                                   fps=args.fps, cycles=cycles, metric=args.metric)
        report["limits"] = qp.to_json()
    balance = bool(getattr(args, "balance", False))
    if getattr(args, "torque_scale", False) and not balance:
        raise SynthesisError("--torque-scale needs --balance (it re-plans the balanced walk "
                             "at slower paces)")
    traj = model.synthesize(alpha, duration=duration, fps=args.fps,
                            cycles=1 if balance else cycles)
    report.update(alpha=[float(v) for v in alpha], duration_s=duration, cycles=cycles,
                  frames=traj.n_frames, fps=traj.fps)
    report.update(_output_check(traj.q, traj.fps, lo, hi, vel, model.joint_names))
    if set(model.joint_names) == set(robot.joint_names) and model.joint_names != \
            robot.joint_names:  # write the columns in the robot's order
        order = [model.joint_names.index(n) for n in robot.joint_names]
        traj = Trajectory(traj.t, traj.q[:, order], robot.joint_names, traj.fps)
    if balance:
        traj = _balanced(args, model, robot, traj, report)
    save_trajectory(args.output, traj)
    report["output"] = str(args.output)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    changed = report.get("limits", {}).get("changed", False)
    how = (" (coefficients moved to respect the limits)" if changed else
           " (already inside the limits)" if args.respect_limits else "")
    if balance:
        bal = report["balance"]
        print(f"robot-synth ({mode}){how}, balanced: wrote {args.output}, {traj.n_frames} "
              f"frames at {traj.fps:g} fps ({traj.duration:.2f} s); {bal['footfalls']} "
              f"steps, stride x{bal['stride_scale']:.2f}, {bal['speed_m_per_s']:.3f} m/s "
              f"over {bal['planned_distance_m']:.2f} m, ZMP margin "
              f"{bal['zmp_margin_mm']:.1f} mm; max velocity ratio "
              f"{report['max_velocity_ratio']:.2f}")
    else:
        print(f"robot-synth ({mode}){how}: wrote {args.output}, {traj.n_frames} frames at "
              f"{traj.fps:g} fps, {cycles} x {duration:.3f} s; max velocity ratio "
              f"{report['max_velocity_ratio']:.2f}")
    if not report["within_limits"]:
        worst = ", ".join(f"{k} {v}" for k, v in report["out_of_limit_samples"].items())
        print(f"fpca-robot: warning: the trajectory leaves the limits of {robot.name} "
              f"(samples per joint: {worst}); use --respect-limits", file=sys.stderr)
    return 0


def _balanced(args: argparse.Namespace, model: Any, robot: Any, traj: Any,
              report: dict[str, Any]) -> Any:
    """The synthesized walk re-planned for balance; the report gains the plan's figures.

    A periodic model's one synthesized cycle is repeated ``--cycles`` times (default the
    ``[balance]`` table's ``cycles``) between a still start and stop; with
    ``--torque-scale`` the pace is slowed until the joint torques fit.
    """
    import dataclasses

    from fpca_robot.balance import balance_config
    from fpca_robot.balance.robot_walk import balance_robot_walk

    if set(model.joint_names) != set(robot.joint_names):
        from fpca_robot.errors import SynthesisError

        raise SynthesisError(f"{args.model}: --balance needs a model of every joint of robot "
                             f"{robot.name!r}; it has {list(model.joint_names)}")
    cfg = balance_config(robot)
    if args.cycles is not None:
        cfg = dataclasses.replace(cfg, cycles=int(args.cycles))
    result = balance_robot_walk(traj, robot, periodic=bool(model.periodic),
                                torque_scale=True,
                                config=cfg, where=f"{args.model} ({report['mode']})")
    out = result.trajectory
    summary = result.summary()
    report["synthesized"] = {"frames": traj.n_frames, "fps": traj.fps,
                             "duration_s": traj.duration}
    report.update(cycles=cfg.cycles if model.periodic else 1, frames=out.n_frames,
                  fps=out.fps, duration_s=out.duration)
    for key in ("zmp_margin_mm", "stride_scale", "speed_m_per_s", "balance",
                "torque_time_scale", "torque_scaling", "pacing", "time_scale"):
        if key in summary:
            report[key] = summary[key]
    lo, hi = robot.position_limits()
    report.update(_output_check(out.q, out.fps, lo, hi, robot.velocity_limits(),
                                robot.joint_names))
    return out


def _traj_paths(items: list[str]) -> list[Path]:
    from fpca_robot.errors import TrajectoryFileError

    return expand_folders(items, ".npz", lambda p: TrajectoryFileError(
        f"{p}: folder contains no .npz trajectory files"))


def run_robot_fit(args: argparse.Namespace) -> int:
    """Load the trajectories, fit, save, report."""
    from tqdm import tqdm

    from fpca_robot.model.robot_file import save_robot_model
    from fpca_robot.model.robot_model import RobotMotionModel
    from fpca_robot.robot import load_robot
    from fpca_robot.robot.trajectory import load_trajectory

    paths = _traj_paths(args.trajectories)
    with tqdm(paths, desc="loading trajectories", unit="file", file=sys.stderr,
              disable=len(paths) < 2, leave=False) as bar:
        trajs = [load_trajectory(p) for p in bar]
    if args.robot is not None:
        robot = load_robot(args.robot)
        for p, tr in zip(paths, trajs, strict=True):
            tr.check_joint_names(robot.joint_names, where=str(p))
    model = RobotMotionModel.fit_trajectories(
        trajs, names=[p.stem for p in paths], basis=args.basis, n_basis=args.n_basis,
        n_samples=args.samples, pose_dims=args.pose_dims, pose_energy=args.pose_energy,
        beta=args.beta, n_components=args.components, dtw=args.dtw,
        dtw_window=args.dtw_window, smoothing=args.smoothing)
    save_robot_model(model, args.output)
    info = {**model.info(), "output": str(args.output)}
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        m = info["n_components"]
        print(f"robot-fit {info['n_clips']} trajectories ({info['n_frames_total']} frames, "
              f"{len(info['joint_names'])} joints): {m} eigen-motions "
              f"({100 * info['cumulative_energy'][m - 1]:.1f} %), std "
              + ", ".join(f"{v:.3g}" for v in info["stddevs"])
              + f"; mean cycle {info['mean_duration_s']:.3f} s; wrote {args.output}")
    return 0


def register(subparsers: Any) -> None:
    """Add the ``robot-fit`` and ``robot-synth`` subcommands."""
    fit = subparsers.add_parser(
        "robot-fit", help="fit a functional-PCA model on robot trajectories",
        description="Fit a functional-PCA model on robot joint trajectories (.npz from "
        "'fpca-robot retarget'): resampling, optional DTW and pose PCA, basis fit and "
        "functional PCA of the joint angles, with each clip's duration.",
        epilog=_FIT_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    fit.add_argument("trajectories", nargs="+", metavar="TRAJ.npz",
                     help="trajectory files or folders of them")
    fit.add_argument("-o", "--output", required=True, metavar="MODEL.npz",
                     help="robot model file to write")
    fit.add_argument("--robot", default=None, metavar="ROBOT",
                     help="check the joint names against this robot (.toml or name)")
    fit.add_argument("--basis", choices=BASIS_KINDS, default="fourier",
                     help="fourier for cycles (default), bspline otherwise")
    fit.add_argument("--n-basis", type=int, default=15, metavar="K",
                     help="basis functions (odd for fourier; default 15)")
    fit.add_argument("--samples", type=int, default=100, metavar="S",
                     help="samples per clip after resampling (default 100)")
    dims = fit.add_mutually_exclusive_group()
    dims.add_argument("--pose-dims", type=int, default=None, metavar="D",
                      help="pose PCA dimensions (default: no pose PCA)")
    dims.add_argument("--pose-energy", type=float, default=None, metavar="F",
                      help="pose PCA keeping this energy fraction")
    comps = fit.add_mutually_exclusive_group()
    comps.add_argument("--beta", type=float, default=0.95, metavar="B",
                       help="eigen-motion energy fraction to keep (default 0.95)")
    comps.add_argument("--components", type=int, default=None, metavar="M",
                       help="a fixed number of eigen-motions")
    fit.add_argument("--dtw", action="store_true", help="align the clips by DTW first")
    fit.add_argument("--dtw-window", type=float, default=None, metavar="W",
                     help="DTW band half-width as a fraction of the samples")
    fit.add_argument("--smoothing", type=float, default=0.0, metavar="L",
                     help="roughness penalty of the basis fits (default 0)")
    fit.add_argument("--json", action="store_true", help="print the model summary as JSON")
    fit.set_defaults(func=run_robot_fit)

    syn = subparsers.add_parser(
        "robot-synth", help="synthesize a robot trajectory, optionally inside the limits",
        description="Synthesize a robot trajectory (.npz) from a robot model; with "
        "--respect-limits the nearest coefficients whose motion stays inside the robot's "
        "position and velocity limits.",
        epilog=_SYNTH_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    syn.add_argument("model", metavar="MODEL.npz", help="a model from 'robot-fit'")
    src = syn.add_mutually_exclusive_group()
    src.add_argument("--coef", metavar="A,B,...", help="eigen-motion coefficients")
    src.add_argument("--clip", metavar="NAME", help="a training clip's coefficients "
                     "(its name or index)")
    syn.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                     help="seconds per cycle (default: the training mean)")
    syn.add_argument("--fps", type=float, default=30.0, help="frame rate (default 30)")
    syn.add_argument("--cycles", type=int, default=None, metavar="N",
                     help="cycles to play (periodic models; default 1, with --balance "
                     "the [balance] table's cycles)")
    syn.add_argument("-o", "--output", required=True, metavar="TRAJ.npz",
                     help="trajectory file to write")
    syn.add_argument("--json", action="store_true", help="print a JSON report")
    add_robot_options(syn)
    syn.add_argument("--balance", action="store_true",
                     help="re-plan the synthesized walk for balance, as 'retarget --balance' "
                     "does (root from the foot contacts, footsteps, ZMP preview CoM, legs "
                     "by IK), paced for the velocity and torque limits (implies "
                     "--torque-scale)")
    syn.add_argument("--torque-scale", action="store_true",
                     help="with --balance (which implies it): slow the plan's pace until the "
                     "inverse-dynamics joint torques fit the torque limits")
    syn.set_defaults(func=run_robot_synth)
