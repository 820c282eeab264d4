"""``fpca-robot mock-bus``: emulated Dynamixel servos on a pseudo-terminal.

Prints the device path alone on the first line of standard output, then serves until
SIGINT or SIGTERM and exits with status 0.
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading
import time
from collections.abc import Iterator
from types import FrameType

from fpca_robot.cli.common import add_calibration_option, check_robot_model
from fpca_robot.cli.mock_faults import add_fault_options
from fpca_robot.errors import ConfigError

__all__ = ["parse_ids", "register", "run"]

_EPILOG = """\
examples:
  fpca-robot mock-bus --robot configs/op3.toml      20 XM430-W350 with the OP3's IDs
  fpca-robot mock-bus --ids 1-4,7 --model XL430-W250 --baud 1000000 --no-wire-model
  fpca-robot mock-bus --robot op3 --stall 13 --thermal-tau 0.5   servo 13 stalled, overheats
  fpca-robot mock-bus --robot configs/op3.toml --twin   servos that move the simulated robot

then, in another shell:
  fpca-robot scan --port /dev/pts/N                 (the path printed on the first line)
"""


def parse_ids(text: str) -> list[int]:
    """IDs from ``"1-20"`` or ``"1,3,5-7"``.

    Raises:
        ConfigError: a malformed list or an ID outside 0-252.
    """
    ids: list[int] = []
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                lo_text, hi_text = part.split("-", 1)
                lo, hi = int(lo_text), int(hi_text)
                if hi < lo:
                    raise ValueError
                ids.extend(range(lo, hi + 1))
            else:
                ids.append(int(part))
        except ValueError:
            raise ConfigError(f"--ids: {part!r} is not an ID or a range like 1-20") from None
    bad = [i for i in ids if not 0 <= i <= 252]
    if bad:
        raise ConfigError(f"--ids: ID {bad[0]} is outside 0-252")
    if len(set(ids)) != len(ids):
        raise ConfigError(f"--ids: {text!r} names an ID twice")
    return ids


def _servos_from_args(args: argparse.Namespace) -> tuple[list[tuple[int, str]], int]:
    baud = args.baud
    if args.robot is not None:
        try:
            from fpca_robot.robot import load_robot
        except ImportError as exc:  # pragma: no cover - ships with the package
            raise ConfigError(f"--robot needs fpca_robot.robot.config: {exc}") from exc
        robot = load_robot(args.robot, require_mjcf=False, calibration=args.calibration,
                           beside=True)
        check_robot_model(robot, "mock-bus")
        servos = [(joint.id, joint.model) for joint in robot.joints]
        if baud is None:
            baud = robot.bus.baudrate
    else:
        servos = [(i, args.model) for i in parse_ids(args.ids)]
    return servos, 2_000_000 if baud is None else baud


@contextlib.contextmanager
def _stop_on_signal() -> Iterator[threading.Event]:
    """An event set by SIGINT or SIGTERM while the block runs (handlers restored after)."""
    stop = threading.Event()

    def _on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {sig: signal.signal(sig, _on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def run(args: argparse.Namespace) -> int:
    """Serve the emulated bus (or, with ``--twin``, the servo twin) until SIGINT or SIGTERM."""
    if args.twin:
        return _run_twin(args)
    from fpca_robot.cli.mock_faults import apply_faults
    from hw.emulator import VirtualBus
    from hw.ports import PtyBridge

    servos, baud = _servos_from_args(args)
    bus = VirtualBus(baud=baud, wire_model=args.wire_model, clock=time.monotonic)
    for servo_id, model in servos:
        bus.add_servo(servo_id, model)
    apply_faults(bus, args)
    bridge = PtyBridge(bus)
    with _stop_on_signal() as stop:
        try:
            path = bridge.start()
            print(path, flush=True)
            print(f"mock-bus: {len(servos)} servos (IDs {', '.join(str(i) for i, _ in servos)}) "
                  f"at {baud} bit/s on {path}; Ctrl-C to stop", file=sys.stderr, flush=True)
            while not stop.wait(0.2):
                if bridge.error is not None:
                    raise bridge.error
        finally:
            bridge.stop()
    return 0


def _run_twin(args: argparse.Namespace) -> int:
    """Serve the servo twin (the servos bound to the simulated robot) until a signal."""
    if args.robot is None:
        raise ConfigError("--twin needs --robot CONFIG (the joints, servo IDs and MJCF to bind)")
    if args.stall:
        raise ConfigError("--stall is for plain emulated servos; the twin's joints are "
                          "stopped by the simulation")
    from fpca_robot.cli.mock_faults import apply_faults
    from fpca_robot.robot import load_robot
    from fpca_robot.twin.imu import attach_imu
    from fpca_robot.twin.servo_twin import ServoTwin, serve_twin

    robot = load_robot(args.robot, calibration=args.calibration, beside=True)
    baud = robot.bus.baudrate if args.baud is None else args.baud

    def _ready(path: str, twin: ServoTwin) -> None:
        apply_faults(twin.bus, args)
        print(path, flush=True)
        print(f"mock-bus: servo twin of {robot.name}, {robot.n_joints} servos and the IMU "
              f"(ID 200) at {baud} bit/s on {path}, physics in real time; Ctrl-C to stop",
              file=sys.stderr, flush=True)

    with _stop_on_signal() as stop:
        serve_twin(robot.joint_names, [j.id for j in robot.joints],
                   offset_rad=[j.offset_rad for j in robot.joints],
                   direction=[j.direction for j in robot.joints],
                   servo_model=[j.model for j in robot.joints], scene=robot.scene_path,
                   initial_q=robot.standing_q(), baud=baud, wire_model=args.wire_model,
                   on_ready=_ready, stop=stop, setup=attach_imu)
    return 0


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``mock-bus`` subcommand."""
    parser = subparsers.add_parser(
        "mock-bus",
        help="emulated Dynamixel servos on a pseudo-terminal",
        description="Start emulated Dynamixel X-series servos (Protocol 2.0) on a "
        "pseudo-terminal, so that the real SDK or pyserial can talk to them through "
        "--port /dev/pts/N. The device path is printed alone on the first line of standard "
        "output; the command serves until Ctrl-C or SIGTERM.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--robot", metavar="CONFIG",
                        help="robot TOML: one servo per joint, with its ID and model "
                        "(overrides --ids and --model; its bus baud rate is the default)")
    parser.add_argument("--ids", default="1-20", help="servo IDs, e.g. 1-20 or 1,3,5-7 "
                        "(default: %(default)s)")
    parser.add_argument("--model", default="XM430-W350",
                        help="servo model for --ids (default: %(default)s)")
    parser.add_argument("--baud", type=int, default=None,
                        help="line rate [bit/s] the servos listen at (default: the robot's, "
                        "else 2000000)")
    parser.add_argument("--wire-model", action=argparse.BooleanOptionalAction, default=True,
                        help="delay replies by their wire time at the baud rate and the "
                        "servos' Return Delay Time, as on a real bus (default: on; "
                        "--no-wire-model answers at once, for speed)")
    parser.add_argument("--twin", action="store_true",
                        help="bind the servos to the robot's simulated twin (MuJoCo, real "
                        "time): goals move the simulated joints; present position, velocity "
                        "and current come from the physics; needs --robot")
    add_calibration_option(parser)
    add_fault_options(parser)
    parser.set_defaults(func=run)
