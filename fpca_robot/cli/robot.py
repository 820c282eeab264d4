"""``fpca-robot robot``: show a robot description and check it against its MJCF model."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

__all__ = ["register", "run"]

_EPILOG = """\
examples:
  fpca-robot robot                       the default robot (configs/op3.toml)
  fpca-robot robot configs/my_robot.toml a robot of your own (see configs/template.toml)
  fpca-robot robot op3 --json            the same as JSON, for scripts

The check compares the config with the MJCF it names: the same hinge joints, equal joint
ranges and axes, and a position actuator named after every joint. A mismatch is a one-line
error with exit status 2.
"""


def _table(summary: dict[str, Any]) -> str:
    bus = summary["bus"]
    lines = [
        f"robot {summary['robot']} ({summary['config']}): {len(summary['joints'])} joints, "
        f"total mass {summary['total_mass_kg']:.3f} kg",
        f"mjcf: {summary['mjcf']}",
        f"scene: {summary['scene'] or '-'}",
        f"bus: {bus['port']} at {bus['baudrate']} bit/s, protocol {bus['protocol']}, return "
        f"delay {bus['return_delay_us']} us, {bus['rate_hz']:g} Hz",
        f"limits: velocity {summary['velocity_margin']:.0%} of no-load speed, torque "
        f"{summary['torque_margin']:.0%} of stall torque (unless a joint overrides them)",
        "",
        f"{'joint':<13}{'id':>4}  {'model':<11}{'min rad':>9}{'max rad':>9}{'vel rad/s':>11}"
        f"{'torque Nm':>11}{'stand rad':>11}",
    ]
    for j in summary["joints"]:
        lines.append(f"{j['name']:<13}{j['id']:>4}  {j['model']:<11}{j['min_rad']:>9.3f}"
                     f"{j['max_rad']:>9.3f}{j['max_velocity_rad_s']:>11.3f}"
                     f"{j['max_torque_nm']:>11.2f}{j['standing_rad']:>11.3f}")
    lines += ["", f"joint maps: {', '.join(summary['maps']) or 'none'}",
              f"model check: {summary['model_check']} (joints, ranges, axes and actuators "
              "match the MJCF)"]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Load the config, check it against its MJCF, print the result."""
    from fpca_robot.robot import load_robot

    config = load_robot(args.config)
    summary = config.summary()
    from fpca_robot.robot.scene import check_against_mjcf

    summary.update(check_against_mjcf(config))
    if args.json:
        json.dump(summary, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(_table(summary))
    return 0


def register(subparsers: Any) -> None:
    """Add the ``robot`` subcommand."""
    parser = subparsers.add_parser(
        "robot",
        help="show a robot description and check it against its MJCF",
        description="Print a robot's joints, servo IDs, limits and bus settings, and check "
        "the config against the MJCF model it names (joint names, ranges, axes, actuators).",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("config", nargs="?", default="op3", metavar="CONFIG",
                        help="a robot .toml file, or a name in configs/ (default: op3)")
    parser.add_argument("--json", action="store_true",
                        help="print JSON (keys: robot, config, mjcf, scene, bus, joints, maps, "
                        "model_check, total_mass_kg)")
    parser.set_defaults(func=run)
