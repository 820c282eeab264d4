"""``fpca-robot cycles``: find the complete gait cycles of walk and run clips."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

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

JSON: a list, one object per clip, with keys name, fps, frames, convention,
flight_fraction and feet.{left,right}.{footfalls, stance_fraction, cycles,
cycle_durations_s, median_cycle_s}; with -o, also written (the files of the chosen foot).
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
    parser.add_argument("--json", action="store_true", help="print a JSON report")
    parser.set_defaults(func=run_cycles)


def _paths(items: list[str]) -> list[Path]:
    from fpca_robot.errors import MotionFormatError

    return expand_folders(items, ".bvh",
                          lambda p: MotionFormatError("folder holds no .bvh files", str(p)))


def run_cycles(args: argparse.Namespace) -> int:
    """Read the clips, find their cycles, print them, optionally write them."""
    from tqdm import tqdm

    from fpca_robot.motion.bvh import read_bvh, write_bvh
    from fpca_robot.motion.cycles import cycles_summary

    deviation = args.max_deviation if args.max_deviation > 0 else None
    paths = _paths(args.clips)
    reports: list[dict[str, Any]] = []
    motions = []
    with tqdm(paths, desc="finding cycles", unit="clip", file=sys.stderr,
              disable=len(paths) < 2) as bar:
        for path in bar:
            motion = read_bvh(path)
            reports.append(cycles_summary(motion, max_deviation=deviation))
            motions.append((path, motion))
    if args.output:
        out_dir = Path(args.output)
        for (path, motion), report in zip(motions, reports, strict=True):
            written = []
            for k, (a, b) in enumerate(report["feet"][args.foot]["cycles"]):
                target = out_dir / f"{path.stem}_cycle{k:02d}.bvh"
                write_bvh(motion.slice(a, b), target)
                written.append(str(target))
            report["written"] = written
    if args.json:
        print(json.dumps(reports, indent=2))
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
    if args.output:
        n = sum(len(r["written"]) for r in reports)
        print(f"wrote {n} cycle files to {args.output}")
    return 0
