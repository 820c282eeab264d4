"""``fpca-robot demo-data``: write the built-in gait family as BVH files."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

import numpy as np

from fpca_robot.demo.family import ALL_FAMILIES, DemoDataError
from fpca_robot.demo.gait_norms import FAMILIES
from fpca_robot.motion.motion import Motion

__all__ = ["register", "run_demo_data"]

_EPILOG = f"""\
families: {', '.join(ALL_FAMILIES)}

examples:
  fpca-robot demo-data -o clips/                 4 one-cycle clips of each family (60 fps)
  fpca-robot demo-data -o clips/ --families walk,jog --clips-per-family 10 --seed 7
  fpca-robot demo-data -o long/ --families walk --cycles 8 --fps 120
  fpca-robot demo-data -o clips/ --json          the list of files for scripts

Files are named <family>_<index>.bvh (walk_000.bvh, ...). The same options always write
the same bytes. Then: fpca-robot fit clips/*.bvh -o model.npz
"""


def register(subparsers: Any) -> None:
    """Add the ``demo-data`` subcommand."""
    parser = subparsers.add_parser(
        "demo-data", help="write the built-in gait family as BVH files",
        description="Write the built-in demo data: deterministic human gait cycles "
        "(shuffle, walk, jog, upstairs, downstairs) made from published normative gait "
        "kinematics, on a 21-joint BVH skeleton (metres, Y up). Each clip varies in speed, "
        "stride, cadence and style; the root travels as the stance foot dictates.",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-o", "--output", required=True, metavar="DIR",
                        help="folder to write the BVH files into (created if needed)")
    parser.add_argument("--seed", type=int, default=0, metavar="N",
                        help="random seed of the per-clip variation (default 0)")
    parser.add_argument("--families", default=",".join(ALL_FAMILIES), metavar="LIST",
                        help="comma-separated families (default all five)")
    parser.add_argument("--clips-per-family", type=int, default=4, metavar="N",
                        help="clips of each family (default 4)")
    parser.add_argument("--cycles", type=int, default=1, metavar="N",
                        help="gait cycles per clip (default 1)")
    parser.add_argument("--fps", type=float, default=60.0, metavar="F",
                        help="frame rate [frames/s] (default 60)")
    parser.add_argument("--variation", type=float, default=1.0, metavar="V",
                        help="scale of the per-clip variation, 0 to 2 (0: all clips "
                        "nominal; default 1)")
    parser.add_argument("--json", action="store_true",
                        help="print a JSON report (keys: directory, n_files, "
                        "n_frames_total, files)")
    parser.set_defaults(func=run_demo_data)


def _families(text: str) -> list[str]:
    names = [f.strip() for f in text.split(",") if f.strip()]
    if not names:
        raise DemoDataError(f"--families {text!r}: expected a comma-separated list of "
                            f"{', '.join(ALL_FAMILIES)}")
    return names


def _summary(motion: Motion, path: str) -> dict[str, Any]:
    """What one written clip is: frames, duration, average speed and rise."""
    root = motion.translations[:, 0]
    span = (motion.n_frames - 1) / motion.fps
    travel = root[-1] - root[0]
    return {
        "path": path,
        "name": motion.name,
        "family": motion.name.rsplit("_", 1)[0],
        "frames": motion.n_frames,
        "fps": motion.fps,
        "duration_s": round(motion.duration, 6),
        "speed_m_s": round(float(np.hypot(travel[0], travel[2]) / span), 4),
        "rise_m": round(float(travel[1]), 4),
    }


def run_demo_data(args: argparse.Namespace) -> int:
    """Generate the clips, write them, print what was written."""
    from tqdm import tqdm

    from fpca_robot.demo.family import generate_family, write_motions

    motions = generate_family(families=_families(args.families),
                              clips_per_family=args.clips_per_family, seed=args.seed,
                              n_cycles=args.cycles, fps=args.fps, variation=args.variation)
    bar = tqdm(motions, desc="writing clips", unit="clip", file=sys.stderr, disable=None)
    paths = write_motions(args.output, bar)
    rows = [_summary(m, str(p)) for m, p in zip(motions, paths, strict=True)]
    total = sum(r["frames"] for r in rows)
    if args.json:
        print(json.dumps({"directory": str(args.output), "n_files": len(rows),
                          "n_frames_total": total, "files": rows}, indent=2))
        return 0
    for r in rows:
        stairs = FAMILIES[r["family"]].step_rise != 0
        rise = f"  rise {r['rise_m']:+.2f} m" if stairs else ""
        print(f"{r['path']}  {r['frames']} frames  {r['duration_s']:.2f} s  "
              f"{r['speed_m_s']:.2f} m/s{rise}")
    print(f"wrote {len(rows)} clips, {total} frames at {args.fps:g} fps, to {args.output}")
    return 0
