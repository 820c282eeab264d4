"""``fpca-robot retarget``: a human BVH clip to a robot trajectory inside its limits."""

from __future__ import annotations

import argparse
import json
from typing import Any

from fpca_robot.cli.common import add_calibration_option

__all__ = ["register", "run"]

_EPILOG = """\
methods:
  map   each human joint's rotation read in the robot's joint axes (fast, exact angles)
  ik    the feet follow the human's foot paths scaled to the robot's legs (default)

The output is always inside the robot's position and velocity limits; what had to be
limited is reported per joint. --time-scale slows the motion instead, so the velocity
limits hold without changing the path. The root height puts the lower sole on the floor;
the ik feet keep the ankles apart and the shoulders abduct where an arm would touch the
body. --smooth also limits accelerations (torque limit / rotor inertia, the bound
'validate' checks) by smoothing. --torque-scale (implies --time-scale) then slows the
motion further, by the smallest factor that brings the inverse-dynamics joint torques
(the joint_torque check of 'validate') inside the torque limits, at most x4; if slowing
cannot meet them the report says so. --periodic is for one-cycle clips (from 'cycles' or
'demo-data'): the output closes where the cycle wraps, so it repeats without a jump.
--balance re-plans a walk so the robot can walk it on its own feet (ik implied): footsteps
from the contacts (stride scaled to what the legs reach, the robot config's [balance]
table), the centre of mass by ZMP preview control, the pelvis crouched and the torso
upright, the legs re-solved by IK, at a pace inside the velocity limits; a periodic clip
is repeated ('cycles' in [balance]) between a still start and stop. A motion without
double support (a jog) is refused with a message.

examples:
  fpca-robot retarget walk.bvh --robot configs/op3.toml -o walk.npz
  fpca-robot retarget walk.bvh --robot op3 -o walk.npz --method map --json
  fpca-robot retarget run.bvh -o run.npz --time-scale
  fpca-robot retarget walk_000.bvh -o walk.npz --time-scale --smooth --periodic
  fpca-robot retarget walk.bvh -o walk.npz --smooth --torque-scale
  fpca-robot retarget walk.bvh -o walk.npz --balance --torque-scale

JSON keys: source, method, solver, frames, fps, duration_s, joint_names, convention,
rest_pose, scale, foot_error_mm {median, max}, limited_samples {joint: n},
position_limited, velocity_limited, max_velocity_ratio (of the request, before limiting),
max_velocity_joint, output_max_velocity_ratio, time_scale, max_acceleration_ratio,
periodic, ground, foot_separation_m {min, max} (ik), arm_clearance {margin_m, frames,
max_abduction_rad, min_distance_m}, smoothing (with --smooth) {within_bound, bound_rad_s2,
sigma_s, peak_before_rad_s2, peak_after_rad_s2}, torque_time_scale (1.0 without
--torque-scale), torque_scaling (with --torque-scale) {factor, within_limit,
peak_ratio_before, joint_before, peak_torque_before_nm, peak_ratio_after, joint_after,
peak_torque_after_nm, limit_nm, max_factor, evaluations, message}, output; with
--balance also zmp_margin_mm (least planned ZMP margin inside the support polygon),
stride_scale, speed_m_per_s, balance {zmp_margin_mm, stride_scale, speed_m_per_s,
planned_distance_m, footfalls, pace_factor (mean time scale), phase_pace (least and largest
support-phase time scale), duration_s, settle_s, heading, foot_error_mm, com_error_mm,
crouch_m, stairs (null on level ground; on stairs {rise_m, motion_rise_m, rise_share, steps,
step_length_m {min, max}})} and pacing {passes, peak_velocity_ratio, peak_torque_ratio,
duration_s}.
"""


def run(args: argparse.Namespace) -> int:
    """Retarget, write the trajectory, print the report."""
    from tqdm import tqdm

    from fpca_robot.cli.clips import read_clip
    from fpca_robot.retarget import retarget
    from fpca_robot.robot import load_robot
    from fpca_robot.robot.trajectory import save_trajectory

    with tqdm(total=3, desc="retarget", unit="step", disable=None, leave=False) as bar:
        motion = read_clip(args.motion, args.skeleton_map)
        robot = load_robot(args.robot, calibration=args.calibration, beside=True)
        bar.update(1)
        result = retarget(motion, robot, args.method, time_scale=args.time_scale,
                          solver=args.solver, periodic=args.periodic, smooth=args.smooth,
                          torque_scale=args.torque_scale or args.balance,
                          balance=args.balance)
        bar.update(1)
        save_trajectory(args.output, result.trajectory)
        bar.update(1)
    summary: dict[str, Any] = {**result.summary(), "output": str(args.output)}
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(_text(summary))
    return 0


def _text(s: dict[str, Any]) -> str:
    """A short human-readable report."""
    lines = [
        f"{s['source']} -> {s['output']}",
        f"  method {s['method']}{' (' + s['solver'] + ')' if s['solver'] else ''}, "
        f"skeleton {s['convention']} ({s['rest_pose']} rest), scale {s['scale']:.3f}",
        f"  {s['frames']} frames at {s['fps']:g} fps ({s['duration_s']:.2f} s)"
        + (f", slowed x{s['time_scale']:.3f}" if s["time_scale"] > 1.0 else "")
        + (f", x{s['torque_time_scale']:.3f} more for the torques"
           if s.get("torque_time_scale", 1.0) > 1.0 else ""),
        f"  foot path error: median {s['foot_error_mm']['median']:.2f} mm, "
        f"max {s['foot_error_mm']['max']:.2f} mm",
        f"  max velocity ratio {s['max_velocity_ratio']:.2f} ({s['max_velocity_joint']}) "
        f"requested, {s['output_max_velocity_ratio']:.2f} output",
    ]
    bal = s.get("balance")
    if bal:
        lines.append(f"  balance: {bal['footfalls']} steps, stride x{bal['stride_scale']:.2f}, "
                     f"{bal['speed_m_per_s']:.3f} m/s over {bal['planned_distance_m']:.2f} m, "
                     f"ZMP margin {bal['zmp_margin_mm']:.1f} mm")
    smoothing = s.get("smoothing")
    if smoothing:
        lines.append(f"  smoothing: peak acceleration {smoothing['peak_before_rad_s2']:.1f} -> "
                     f"{smoothing['peak_after_rad_s2']:.1f} rad/s^2 "
                     f"({'within' if smoothing['within_bound'] else 'NOT within'} the bound)")
    torque = s.get("torque_scaling")
    if torque:
        lines.append(f"  torque scaling: x{torque['factor']:.3f}, peak torque "
                     f"{torque['peak_torque_before_nm']:.2f} -> "
                     f"{torque['peak_torque_after_nm']:.2f} N m (limit "
                     f"{torque['limit_nm']:.2f} N m)")
        if not torque["within_limit"]:
            lines.append(f"  WARNING: {torque['message']}")
    limited = {k: v for k, v in s["limited_samples"].items() if v}
    if limited:
        lines.append("  limited samples: " + ", ".join(f"{k} {v}" for k, v in limited.items()))
    else:
        lines.append("  limited samples: none")
    return "\n".join(lines)


def register(subparsers: Any) -> None:
    """Add the ``retarget`` subcommand."""
    parser = subparsers.add_parser(
        "retarget",
        help="retarget a human BVH clip onto the robot (joint map or foot IK)",
        description="Turn a human motion (BVH of any skeleton whose roles its names, its "
        "shape or a --skeleton-map file give; see 'fpca-robot skeleton') into a robot "
        "trajectory (.npz: t, q, joint_names, fps, root_pos, "
        "root_quat), calibrated against the human's neutral pose, inside the robot's "
        "position and velocity limits, with a report of what was limited.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("motion", metavar="MOTION.bvh", help="the human motion")
    parser.add_argument("--robot", default="op3",
                        help="robot .toml file, or a name in configs/ (default: op3)")
    add_calibration_option(parser)
    parser.add_argument("-o", "--output", required=True, metavar="TRAJ.npz",
                        help="trajectory file to write")
    parser.add_argument("--method", choices=("map", "ik"), default="ik",
                        help="retargeting method (default: ik)")
    parser.add_argument("--solver", choices=("batch", "mink"), default="batch",
                        help="IK solver: batched Levenberg-Marquardt over all frames "
                        "(default), or mink's QP frame by frame (slower, the reference)")
    parser.add_argument("--time-scale", action="store_true",
                        help="slow the motion so the velocity limits hold (more frames)")
    parser.add_argument("--smooth", action="store_true",
                        help="limit accelerations to torque limit / rotor inertia by "
                        "smoothing the joints over it")
    parser.add_argument("--torque-scale", action="store_true",
                        help="after --time-scale (implied), slow the motion further until "
                        "the inverse-dynamics joint torques fit the torque limits (at most "
                        "x4 more)")
    parser.add_argument("--periodic", action="store_true",
                        help="the clip is one gait cycle: close it where it wraps and "
                        "limit and smooth around the wrap")
    parser.add_argument("--balance", action="store_true",
                        help="re-plan a walk for balance: footsteps, ZMP preview CoM, "
                        "crouched pelvis, upright torso, legs by IK (implies --method ik and "
                        "--torque-scale: a walk paced for the torque limits)")
    from fpca_robot.cli.clips import add_clip_options

    add_clip_options(parser, many=False)
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.set_defaults(func=run)
