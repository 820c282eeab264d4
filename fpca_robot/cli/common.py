"""Helpers shared by the subcommand modules: input files, argument types, JSON values.

Imports stay light (standard library only), so building the command line does not load
the numerical modules.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from fpca_robot.robot.config import RobotConfig

__all__ = ["BASIS_KINDS", "add_calibration_option", "baud_rate", "check_robot_model",
           "exit_status", "expand_folders", "float_in", "int_at_least", "parse_floats",
           "stop_error", "warnings_as_lines"]

BASIS_KINDS = ("fourier", "bspline")
"""The basis choices of the fit commands (those of :class:`fpca_robot.fda.basis.Basis`, named
here so that building the command line does not import the numerical modules)."""


def expand_folders(items: list[str], suffix: str,
                   empty: Callable[[Path], Exception]) -> list[Path]:
    """The files named on the command line, a folder standing for its ``*suffix`` files.

    Args:
        items: file or folder names, in command-line order.
        suffix: file ending a folder is searched for, with the dot (``".bvh"``).
        empty: the exception to raise for a folder holding no such file (given the folder).

    Returns:
        The paths: files as given, each folder's matching files sorted by name in its
        place. Files are not checked here (their readers report a missing one).
    """
    out: list[Path] = []
    for item in items:
        p = Path(item)
        if p.is_dir():
            found = sorted(p.glob(f"*{suffix}"))
            if not found:
                raise empty(p)
            out.extend(found)
        else:
            out.append(p)
    return out


def int_at_least(minimum: int, what: str) -> Callable[[str], int]:
    """An argparse ``type`` reading an integer of at least ``minimum``.

    Args:
        minimum: the smallest value accepted.
        what: the end of the error message, e.g. ``"number of loops (1 or more)"``: a bad
            value is refused as ``'<text>' is not a <what>``.
    """

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a {what}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{text!r} is not a {what}")
        return value

    return parse


def parse_floats(text: str, what: str) -> list[float]:
    """The numbers of a comma-separated list such as ``"1.5,-0.5"`` (empty items skipped).

    Args:
        text: the list as given.
        what: what it is, starting the error message (``"--coef"``).

    Raises:
        SynthesisError: an item is not a number, or there is none.
    """
    from fpca_robot.errors import SynthesisError

    try:
        values = [float(v) for v in text.split(",") if v.strip() != ""]
    except ValueError:
        raise SynthesisError(f"{what} {text!r}: expected comma-separated numbers") from None
    if not values:
        raise SynthesisError(f"{what} {text!r}: no numbers")
    return values


@contextmanager
def warnings_as_lines(command: str) -> Iterator[None]:
    """Show warnings (USB latency timer, read-mode fallback) as one line each on stderr."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield
        finally:
            for w in caught:
                print(f"fpca-robot {command}: warning: {w.message}", file=sys.stderr)


def check_robot_model(robot: RobotConfig, command: str) -> None:
    """Check a robot config against its MJCF where there is one, else say so in one line.

    For the commands that drive the servos without simulating them (``play``,
    ``mock-bus``, ``calibrate``); see :func:`fpca_robot.robot.scene.check_where_modelled`.

    Raises:
        sim.errors.ModelMismatchError: the config disagrees with its MJCF.
    """
    from fpca_robot.robot.scene import check_where_modelled

    note = check_where_modelled(robot)
    if note is not None:
        print(f"fpca-robot {command}: note: {note}", file=sys.stderr)


def baud_rate(text: str) -> int:
    """A baud rate argument [bit/s] (``2000000`` or ``2_000_000``)."""
    try:
        return int(text.replace("_", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a baud rate in bit/s") from None


def add_calibration_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--calibration FILE`` (joint offsets from ``fpca-robot calibrate``)."""
    parser.add_argument("--calibration", type=Path, default=None, metavar="FILE",
                        help="joint offsets measured by 'fpca-robot calibrate' (default: "
                        "calibration.toml beside the robot config, if it is for that robot)")


def float_in(low: float, high: float, what: str) -> Callable[[str], float]:
    """An argparse ``type`` reading a finite number in ``(low, high]``.

    Args:
        low: exclusive lower bound.
        high: inclusive upper bound (a cap that keeps memory and time bounded).
        what: what the number is, with its unit, for the message.
    """

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number ({what})") from None
        if not (value == value and low < value <= high):
            raise argparse.ArgumentTypeError(f"{text!r} is outside ({low:g}, {high:g}] ({what})")
        return value

    return parse


_FINISHED = ("completed", "duration", "stop_command")
_INTERRUPTED = ("interrupted", "terminated")


def exit_status(stopped_reason: object) -> int:
    """The exit status of a stream that stopped for ``stopped_reason`` (a stop reason).

    0 when it ran its course (completed, its duration up, a ``stop`` command), 130 when a
    signal stopped it, 2 after a fault (including a lost IMU, a fall, ``fallen``, and a
    servo's hardware error: ``overheating``, ``overload``, ``input_voltage``,
    ``electrical_shock``, ``motor_encoder``, ``hardware_error``).
    """
    reason = str(stopped_reason)
    return 0 if reason in _FINISHED else 130 if reason in _INTERRUPTED else 2


def stop_error(stopped_reason: object, detail: str) -> str:
    """The error line's text of a stream stopped by a fault (after ``error: ``).

    A hardware error's detail names the servo, its joint and the fault itself (``stopped:
    servo 13 (r_knee) overheating, 81 C > limit 80 C ...``); other faults name the reason
    first (``stopped (tracking_error): ...``).
    """
    from hw.stream_types import StopReason

    if StopReason(str(stopped_reason)).hardware:
        return f"stopped: {detail}"
    return f"stopped ({stopped_reason}): {detail}"
