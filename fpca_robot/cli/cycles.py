"""``fpca-robot cycles``: find the complete gait cycles of walk and run clips."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from fpca_robot.cli.clips import add_clip_options, screen_clips, skipped_lines
from fpca_robot.cli.common import expand_folders

__all__ = ["register", "run_cycles"]

_EPILOG = """\
examples:
  fpca-robot cycles walk.bvh                     cycles of the left foot, as a table
  fpca-robot cycles clips/ --foot right --json   every .bvh in the folder, for scripts
  fpca-robot cycles long_walk.bvh -o cycles/     also write each cycle as a BVH file

A cycle runs from one foot's touch-down up to (not including) its next touch-down; it is
complete when the other foot touches down in between and its length is within
--max-deviation of the clip's median cycle. Contacts come from the heel and toe paths
(slow and near the local ground). Written cycles are named <clip>_cycle<NN>.bvh and suit
'fpca-robot fit' directly (or use 'fpca-robot fit --cycles' on the long clips).

A clip that cannot be used (unreadable, skeleton roles not found, no complete cycle of
the chosen foot) is reported with the reason and skipped; the exit status is 2 only when
no clip is usable, or at the first such clip with --strict.

JSON: a list, one object per clip, with keys name, fps, frames, convention,
flight_fraction and feet.{left,right}.{footfalls, stance_fraction, cycles,
cycle_durations_s, median_cycle_s}; with -o, also written (the files of the chosen foot).
A skipped clip's object has only name and skipped (the reason).
"""


def register(subparsers: Any) -> None:
    """Add the ``cycles`` subcommand."""
    parser = subparsers.add_parser(
        "cycles", help="find the complete gait cycles of walk and run clips",
        description="Detect each foot's stance phases in BVH clips (walks, runs, shuffles, "
        "stairs) and list the complete gait cycles, one foot's touch-down to its next; "
        "optionally write every cycle as its own BVH file.",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("clips", nargs="+", metavar="CLIP",
                        help="BVH files, or folders standing for the .bvh files in them")
    parser.add_argument("--foot", choices=("left", "right"), default="left",
                        help="foot whose touch-downs bound the cycles (default left)")
    parser.add_argument("--max-deviation", type=float, default=0.5, metavar="F",
                        help="drop cycles whose length differs from the clip median by "
                        "more than this fraction (default 0.5; 0 or less keeps all)")
    parser.add_argument("-o", "--output", metavar="DIR",
                        help="folder to write each cycle into as a BVH file")
    add_clip_options(parser)
    parser.add_argument("--json", action="store_true", help="print a JSON report")
    parser.set_defaults(func=run_cycles)


def _paths(items: list[str]) -> list[Path]:
    from fpca_robot.errors import MotionFormatError

    return expand_folders(items, ".bvh",
                          lambda p: MotionFormatError("folder holds no .bvh files", str(p)))


def run_cycles(args: argparse.Namespace) -> int:
    """Read the clips, find their cycles, print them, optionally write them."""
    from fpca_robot.errors import FitError
    from fpca_robot.fileset import atomic_folder
    from fpca_robot.motion.bvh import write_bvh
    from fpca_robot.motion.cycles import cycles_summary

    deviation = args.max_deviation if args.max_deviation > 0 else None
    paths = _paths(args.clips)

    def summary(motion: Any) -> dict[str, Any]:
        report = cycles_summary(motion, max_deviation=deviation)
        if not report["feet"][args.foot]["cycles"]:
            raise FitError(f"no complete gait cycle of the {args.foot} foot")
        return report

    screened = screen_clips(paths, skeleton_map=args.skeleton_map, check=summary,
                            strict=args.strict, error=FitError, progress="finding cycles")
    reports: list[dict[str, Any]] = [extra for _, _, extra in screened.usable]
    motions = [(path, motion) for path, motion, _ in screened.usable]
    if args.output:
        with atomic_folder(args.output) as files:  # all the cycle files, or none
            for (path, motion), report in zip(motions, reports, strict=True):
                written = []
                for k, (a, b) in enumerate(report["feet"][args.foot]["cycles"]):
                    name = f"{path.stem}_cycle{k:02d}.bvh"
                    write_bvh(motion.slice(a, b), files.path(name))
                    written.append(str(files.final(name)))
                report["written"] = written
    if args.json:
        order = {str(p): k for k, p in enumerate(paths)}
        every = reports + [{"name": s["clip"], "skipped": s["reason"]}
                           for s in screened.skipped]
        every.sort(key=lambda r: order.get(str(r["name"]), len(order)))
        print(json.dumps(every, indent=2))
        return 0
    print(f"{'clip':40s} {'frames':>6s} {'fps':>5s} {'cycles':>6s} {'median s':>8s} "
          f"{'stance %':>8s} {'flight %':>8s}")
    for report in reports:
        foot = report["feet"][args.foot]
        median = foot["median_cycle_s"]
        print(f"{Path(report['name']).name[:40]:40s} {report['frames']:6d} "
              f"{report['fps']:5.0f} {len(foot['cycles']):6d} "
              f"{'-' if median is None else f'{median:.3f}':>8s} "
              f"{100 * foot['stance_fraction']:8.1f} {100 * report['flight_fraction']:8.1f}")
    for line in skipped_lines(screened.skipped):
        print(line)
    if args.output:
        n = sum(len(r["written"]) for r in reports)
        print(f"wrote {n} cycle files to {args.output}")
    return 0
