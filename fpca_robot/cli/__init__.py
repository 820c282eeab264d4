"""The ``fpca-robot`` command line.

Each subcommand lives in its own module of this package and exposes
``register(subparsers) -> None``, which adds an :mod:`argparse` parser whose ``func``
default is the function to run (it takes the parsed namespace and returns an exit status).
Modules are imported only when the command line is built, so ``import fpca_robot`` stays
light.

Exit status: 0 success, 1 a check failed (``validate``), 2 bad input or a diagnosed fault
(the message is one line on standard error, no traceback), 130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence
from pathlib import Path

__all__ = ["build_parser", "main"]

# Subcommand modules, in the order ``--help`` lists them.
COMMAND_MODULES: tuple[str, ...] = (
    "demo",
    "demo_data",
    "skeleton",
    "cycles",
    "fit",
    "plot",
    "robot",
    "retarget",
    "robot_synth",
    "root",
    "validate",
    "sweep",
    "batch",
    "report",
    "mock_bus",
    "scan",
    "play",
    "live",
    "calibrate",
)

_EPILOG = """\
typical use:
  fpca-robot demo                          whole pipeline on built-in data, files in out/
  fpca-robot fit clips/*.bvh -o model.npz  analyse a family of motions
  fpca-robot info model.npz                eigen-motions and their energies
  fpca-robot synth model.npz --coef 1.5,-0.5 -o new.bvh

Run 'fpca-robot COMMAND --help' for each command's options and examples.
"""


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="fpca-robot",
        description="Analyse human motion capture with functional PCA, synthesize new "
        "motions, retarget them to a servo humanoid, validate them in MuJoCo and stream "
        "them to Dynamixel servos.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        module = importlib.import_module(f"fpca_robot.cli.{name}")
        module.register(sub)
    return parser


def _diagnosed_errors() -> tuple[type[BaseException], ...]:
    """Exception types whose message is shown as a one-line error (exit status 2)."""
    from fpca_robot.errors import FpcaRobotError

    types: list[type[BaseException]] = [FpcaRobotError]
    for module_name, attr in (("hw.errors", "BusError"), ("sim.errors", "SimError")):
        try:
            types.append(getattr(importlib.import_module(module_name), attr))
        except ImportError:  # pragma: no cover - both ship with the distribution
            pass
    return tuple(types)


_OUTPUT_DESTS = ("output", "stats_json", "json")


def _guard_outputs(args: argparse.Namespace) -> None:
    """Protect a command's input files from its outputs and check its output paths first.

    Every output path given is checked before the command runs (not an input, not a device
    or FIFO), so that a stream or a long computation does not find out at the end.

    Raises:
        OutputError: naming the output path refused.
    """
    from fpca_robot.fileio import check_destination, clear_protected_inputs, protect_inputs

    clear_protected_inputs()
    inputs: list[str | os.PathLike[str]] = []
    for key, value in vars(args).items():
        if key in _OUTPUT_DESTS:
            continue
        for item in value if isinstance(value, (list, tuple)) else (value,):
            if isinstance(item, (str, os.PathLike)) and str(item) not in ("", "-"):
                inputs.append(item)
    protect_inputs(inputs)
    for key in _OUTPUT_DESTS:
        value = getattr(args, key, None)
        if isinstance(value, (str, os.PathLike)) and str(value) not in ("", "-"):
            check_destination(value, allow_directory=True)


def _source_name(args: argparse.Namespace) -> str:
    """How a trajectory built from the command's input is named in errors."""
    found = []
    for key, value in vars(args).items():
        if key in _OUTPUT_DESTS:
            continue
        for item in value if isinstance(value, (list, tuple)) else (value,):
            if isinstance(item, (str, os.PathLike)) and \
                    Path(item).suffix.lower() in (".bvh", ".npz") and Path(item).is_file():
                found.append(str(item))
    return f"trajectory made from {found[0]}" if len(found) == 1 else "<trajectory>"


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    from fpca_robot.robot.trajectory import trajectory_source

    try:
        _guard_outputs(args)
        with trajectory_source(_source_name(args)):
            return int(args.func(args))
    except _diagnosed_errors() as exc:
        print(f"fpca-robot {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except FileNotFoundError as exc:
        print(f"fpca-robot {args.command}: error: {exc.filename or exc}: no such file",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"fpca-robot {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of our standard output went away (e.g. `| head`): stop quietly.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
    finally:
        from fpca_robot.fileio import clear_protected_inputs

        clear_protected_inputs()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
