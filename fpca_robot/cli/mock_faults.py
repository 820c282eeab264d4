"""Fault injection on emulated servos from the command line (``play --mock``, ``mock-bus``).

``--stall ID`` puts a mechanical stop on a servo's shaft where it stands (a load it cannot
move): its position loop then presses against it with the current the goal asks for, and
the winding heats with that current (:class:`hw.servo_health.ThermalModel`) until the
firmware's Overheating shutdown. ``--thermal-tau S`` shortens every servo's thermal time
constant (the XM430-W350's is 100 s: from 35 C at stall current it reaches its 80 C limit
in about 78 s), so that a stall overheats in seconds.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from fpca_robot.errors import ConfigError

__all__ = ["add_fault_options", "apply_faults", "positive_seconds"]

_MAX_TAU_S = 1e5


def positive_seconds(text: str) -> float:
    """An argparse ``type``: a time constant in (0, 1e5] seconds."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not (math.isfinite(value) and 0.0 < value <= _MAX_TAU_S):
        raise argparse.ArgumentTypeError(f"{text!r} must be a time in (0, {_MAX_TAU_S:g}] s")
    return value


def add_fault_options(parser: argparse.ArgumentParser, prefix: str = "") -> None:
    """Add ``--{prefix}stall ID`` (repeatable) and ``--{prefix}thermal-tau S``."""
    parser.add_argument(f"--{prefix}stall", type=int, action="append", default=[],
                        metavar="ID", dest="stall",
                        help="fault injection: stall servo ID (a mechanical stop where it "
                        "stands; it heats with the current its goals ask for until its "
                        "Overheating shutdown); repeatable")
    parser.add_argument(f"--{prefix}thermal-tau", type=positive_seconds, default=None,
                        metavar="S", dest="thermal_tau",
                        help="fault injection: thermal time constant of every emulated servo "
                        "[s] (default: the model's, 100 s; e.g. 0.5 to overheat in seconds)")


def apply_faults(vbus: Any, args: argparse.Namespace, option: str = "--stall") -> None:
    """Apply the parsed fault options to the servos of ``vbus`` (a ``VirtualBus``).

    Raises:
        ConfigError: a stalled ID that is not on the bus.
    """
    servos = vbus.servos
    tau = getattr(args, "thermal_tau", None)
    if tau is not None:
        for servo in servos.values():
            servo.thermal.time_constant_s = float(tau)
    for servo_id in getattr(args, "stall", []) or []:
        if servo_id not in servos:
            raise ConfigError(f"{option} {servo_id}: no emulated servo has that ID; IDs: "
                              f"{', '.join(map(str, sorted(servos)))}")
        servos[servo_id].stall()
