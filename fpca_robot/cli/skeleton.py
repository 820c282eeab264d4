"""``fpca-robot skeleton``: which joint of a clip plays which role, and how it was found."""

from __future__ import annotations

import argparse
import json
from typing import Any

from fpca_robot.cli.clips import add_clip_options

__all__ = ["register", "run", "skeleton_report"]

_EPILOG = """\
examples:
  fpca-robot skeleton walk.bvh                          roles, units, frame rate
  fpca-robot skeleton odd.bvh --skeleton-map odd.toml   with the roles a map file gives
  fpca-robot skeleton walk.bvh --json                   the same for scripts

Roles come from a known naming table ("table"), from the joint names by synonyms and side
markers ("pattern": Mixamo, CMU, Xsens, Rokoko, Perception Neuron, 3ds Max Biped, SMPL,
...), from the skeleton's shape when the names say nothing ("shape"), or from a map file
("map"). A map file is TOML:

  [roles]
  l_hip = "Bone_012"    # joint at the left hip, whose rotation moves the thigh
  r_hip = "Bone_017"    # ... any of the roles listed by this command

JSON keys: file, joints, frames, fps, duration_s, unit, unit_m, up_axis, convention,
skeleton_map, roles {ROLE: {joint, how}}.
"""


def register(subparsers: Any) -> None:
    """Add the ``skeleton`` subcommand."""
    parser = subparsers.add_parser(
        "skeleton", help="show which joint of a clip plays each role, and how it was found",
        description="Read a BVH clip and report, for every role the project uses (pelvis, "
        "spine, chest, neck, head; per side hip, knee, ankle, toe, shoulder, elbow, wrist), "
        "the joint found for it and how (name table, name pattern, shape or map file), "
        "with the guessed length unit and up axis, the frame rate and the length.",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("clip", metavar="CLIP.bvh", help="the BVH clip")
    add_clip_options(parser, many=False)
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.set_defaults(func=run)


def skeleton_report(path: str, skeleton_map: str | None = None) -> dict[str, Any]:
    """The JSON-ready report of one clip (see the epilog's keys).

    Raises:
        MotionFormatError: the file cannot be read.
        RetargetError: the roles cannot be found (or the map file is wrong).
    """
    from fpca_robot.cli.clips import read_clip
    from fpca_robot.motion.bvh_guess import UNIT_CANDIDATES
    from fpca_robot.motion.roles import detect_roles

    motion = read_clip(path, skeleton_map)
    sk = motion.skeleton
    roles = detect_roles(sk, str(path), motion)
    unit = next((name for name, m in UNIT_CANDIDATES.items() if abs(m - sk.unit_m) < 1e-12),
                None)
    return {
        "file": str(path),
        "joints": sk.n_joints,
        "frames": motion.n_frames,
        "fps": motion.fps,
        "duration_s": motion.duration,
        "unit": unit,
        "unit_m": sk.unit_m,
        "up_axis": sk.up_axis,
        "convention": roles.convention,
        "skeleton_map": skeleton_map,
        "roles": {r: {"joint": roles.name(r), "how": roles.how[r]} for r in roles.joints},
    }


def _text(rep: dict[str, Any]) -> str:
    unit = rep["unit"] or f"{rep['unit_m']:g} m"
    lines = [f"{rep['file']}: {rep['joints']} joints, {rep['frames']} frames at "
             f"{rep['fps']:g} fps ({rep['duration_s']:.2f} s); unit {unit} "
             f"({rep['unit_m']:g} m), up {rep['up_axis']} (guessed from the skeleton)",
             f"roles ({rep['convention']}"
             + (f", map {rep['skeleton_map']}" if rep["skeleton_map"] else "") + "):"]
    width = max(len(r["joint"]) for r in rep["roles"].values())
    for role, found in rep["roles"].items():
        lines.append(f"  {role:11s} {found['joint']:{width}s}  {found['how']}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Print the report."""
    rep = skeleton_report(args.clip, args.skeleton_map)
    print(json.dumps(rep, indent=2) if args.json else _text(rep))
    return 0
