"""``fpca-robot root``: rebuild a motion's root path from its foot contacts."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

__all__ = ["register", "run"]

_EPILOG = """\
examples:
  fpca-robot root clip.bvh                     errors against the clip's own root
  fpca-robot root clip.bvh -o fixed.bvh        the clip with the estimated root path
  fpca-robot root walk.npz --robot op3 --json  a robot trajectory, as JSON for scripts

Stance feet roll without sliding (the foot joints advance as the foot turns over heel
and ball), flight phases follow a ballistic arc, and each footfall sets the local ground
height (stairs). By default the contacts are found from the feet's motion relative to
the pelvis (contacts_from: "pelvis-relative"), so the input's own root path is used only
as the ground truth of the errors: root_error_m_per_m is the mean horizontal distance
between the estimated and the true root (both starting at the true first position) per
metre of true horizontal path. --contacts "input root" detects the contacts on the world
foot paths of the input's root instead (better on runs where that root is trusted);
--contacts baseline on the lowest-foot-point path.
Contact thresholds scale with the leg length, the travel speed and the frame rate
(walks to 10 m/s sprints at 30 fps); where the contacts stay ambiguous the report says
how much (contact_ambiguity) and how sure each stance phase is (feet.*.confidence).
JSON keys: input, kind, frames, fps, contacts_from, root_error_m_per_m, max_root_error_m,
path_length_m, stance_fraction {left, right}, flight_frames, flights, footfalls {left,
right}, feet {left, right: stance_phases, flights, touchdowns, liftoffs, confidence,
ambiguous_frames}, contact_ambiguity {frames, fraction, root_m, spike_steps}, output.
"""


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``root`` subcommand."""
    p = sub.add_parser(
        "root", help="rebuild the root path from foot contacts (BVH or trajectory)",
        description="Estimate the root (pelvis) translation of a human motion (.bvh) or a "
        "robot trajectory (.npz) from its foot contacts, and measure it against the "
        "input's own root path where it has one.",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("motion", metavar="MOTION", help="a .bvh motion or a .npz trajectory")
    p.add_argument("--robot", default="op3", metavar="CONFIG",
                   help="robot config (name or .toml) for a trajectory (default: op3)")
    p.add_argument("-o", "--output", metavar="OUT", default=None,
                   help="write the input with the estimated root: .bvh for a BVH input, "
                   ".npz for a trajectory")
    p.add_argument("--contacts", default="pelvis-relative",
                   choices=("pelvis-relative", "input root", "baseline"),
                   help="where the foot contacts are detected (default: %(default)s)")
    from fpca_robot.cli.clips import add_clip_options

    add_clip_options(p, many=False)
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=run)


def _check_output(path: str | None, suffix: str) -> None:
    from fpca_robot.errors import MotionFormatError

    if path is not None and Path(path).suffix.lower() != suffix:
        raise MotionFormatError(f"output {path!r}: expected a {suffix} file for a {suffix} "
                                "input")


def _bvh(args: argparse.Namespace) -> dict[str, Any]:
    from fpca_robot.cli.clips import read_clip
    from fpca_robot.motion.bvh import write_bvh
    from fpca_robot.motion.root_estimate import estimate_motion_root, motion_with_root

    _check_output(args.output, ".bvh")
    motion = read_clip(args.motion, args.skeleton_map)
    result = estimate_motion_root(motion, contacts=args.contacts)
    report: dict[str, Any] = {"input": args.motion, "kind": "bvh", **result.metrics()}
    if args.output is not None:
        write_bvh(motion_with_root(motion, result.root), args.output)
    return report


def _trajectory(args: argparse.Namespace) -> dict[str, Any]:
    from tqdm import tqdm

    from fpca_robot.robot import load_robot
    from fpca_robot.robot.root_estimate import estimate_trajectory_root, trajectory_with_root
    from fpca_robot.robot.scene import compiled
    from fpca_robot.robot.trajectory import load_trajectory, save_trajectory

    _check_output(args.output, ".npz")
    traj = load_trajectory(args.motion)
    model = compiled(load_robot(args.robot).mjcf_path)
    with tqdm(total=traj.n_frames, desc="foot sites", unit="frame", file=sys.stderr,
              disable=traj.n_frames < 2000, leave=False) as bar:
        result = estimate_trajectory_root(traj, model, progress=bar.update,
                                          contacts=args.contacts)
    report: dict[str, Any] = {"input": args.motion, "kind": "trajectory", **result.metrics()}
    if args.output is not None:
        save_trajectory(args.output, trajectory_with_root(traj, result.root))
    return report


def _fmt(value: float | None, unit: str, scale: float = 1.0) -> str:
    return "-" if value is None else f"{value * scale:.3f} {unit}"


def run(args: argparse.Namespace) -> int:
    """Estimate the root, print the report, write the output if asked."""
    from fpca_robot.errors import MotionFormatError

    suffix = Path(args.motion).suffix.lower()
    if suffix == ".bvh":
        report = _bvh(args)
    elif suffix == ".npz":
        report = _trajectory(args)
    else:
        raise MotionFormatError(f"unknown input type {suffix or '(none)'!r}: expected a .bvh "
                                "motion or a .npz trajectory", args.motion)
    report["output"] = args.output
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    sf = report["stance_fraction"]
    print(f"{args.motion}: {report['frames']} frames at {report['fps']:g} fps")
    print(f"  root error      {_fmt(report['root_error_m_per_m'], 'cm/m', 100.0)} "
          f"(max {_fmt(report['max_root_error_m'], 'm')}, true path "
          f"{_fmt(report['path_length_m'], 'm')})")
    print(f"  stance fraction left {sf['left']:.2f}, right {sf['right']:.2f}")
    print(f"  flight          {report['flight_frames']} frames in {report['flights']} "
          "phase(s)")
    print(f"  contacts        detected along the {report['contacts_from']} path")
    amb = report["contact_ambiguity"]
    phases = ", ".join(f"{k} {v['stance_phases']} stance / {v['flights']} flight"
                       for k, v in report["feet"].items())
    print(f"  phases          {phases}")
    print(f"  ambiguity       {amb['frames']} frame(s) ({100 * amb['fraction']:.1f} %), "
          f"up to {amb['root_m']:.3f} m of root, {amb['spike_steps']} stance step(s) "
          "replaced")
    if args.output is not None:
        print(f"  wrote {args.output}")
    return 0
