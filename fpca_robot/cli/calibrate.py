"""``fpca-robot calibrate``: per-joint offsets from the robot held in its reference pose.

With torque off, the user holds the robot in the reference pose (every joint at 0 rad, the
OP3's, as in ROBOTIS's offset tuner) and presses Enter; every servo is read
(:func:`hw.calibration.read_pose`), the offsets that make that reading the reference pose
are computed and checked (an offset that puts a joint's range outside its servo's 0-4095
ticks is refused, :func:`hw.calibration.check_offsets`), and then verified: with the
offsets, every joint moves a little (0.05 rad, toward the inside of its range) and back,
and must reach the move within 2 degrees. Only then is the calibration file written
(atomically; :mod:`fpca_robot.robot.calibration_file`), which ``play``, ``validate``,
``retarget`` and ``mock-bus`` take with ``--calibration FILE`` or from beside the config.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fpca_robot.cli.common import baud_rate, check_robot_model, warnings_as_lines
from fpca_robot.errors import ConfigError

__all__ = ["register", "run_calibrate", "verify_by_moving"]

_EPILOG = """\
examples:
  fpca-robot calibrate --robot configs/op3.toml --port /dev/ttyUSB0 -o op3_calibration.toml
  fpca-robot calibrate --robot op3 --mock -o /tmp/calibration.toml    (emulated servos)
  fpca-robot play walk.npz --robot op3 --port /dev/ttyUSB0 --calibration op3_calibration.toml

Torque is switched off on every servo first: support the robot. Hold it in the reference
pose (every joint at 0 rad: arms down along the body, legs straight, head forward, as in
ROBOTIS's offset tuner) and press Enter; 'q' and Enter (or end of input) aborts with
nothing written. The verification moves each joint 0.05 rad and back with torque on.
Exit status: 0 written, 2 bad input, a refused offset or a failed verification (nothing
written), 130 aborted.
"""

VERIFY_STEP_RAD = 0.05
VERIFY_TOLERANCE_RAD = math.radians(2.0)
_MOVE_S = 0.4
_SETTLE_S = 0.3


def _reference(robot: Any) -> NDArray[np.float64]:
    """The reference pose [rad] (every joint at 0), checked against the joint limits."""
    ref = np.zeros(robot.n_joints)
    for joint, q in zip(robot.joints, ref, strict=True):
        if not joint.contains(q):
            raise ConfigError(f"joint {joint.name}: the reference pose (0 rad) is outside its "
                              f"limits [{joint.min_rad}, {joint.max_rad}]")
    return ref


def _mock_port(robot: Any, baud: int) -> Any:
    """Emulated servos held in the reference pose as the config's offsets say, real time."""
    from hw.emulator import VirtualBus
    from hw.ports import EmulatedPortHandler
    from hw.units import ServoGroup

    group = ServoGroup(robot.servo_specs())
    ticks = group.rad_to_ticks(np.zeros(len(group)))
    vbus = VirtualBus(baud=baud, clock=time.monotonic)
    for spec, t in zip(group.specs, ticks.tolist(), strict=True):
        vbus.add_servo(spec.servo_id, spec.model, present_position=int(t), return_delay_time=0)
    return EmulatedPortHandler(vbus, "mock")


def verify_by_moving(bus: Any, group: Any, reference: NDArray[np.float64], *,
                     rate_hz: float = 125.0, return_delay: int = 0,
                     clock: Callable[[], float] = time.monotonic,
                     sleep: Callable[[float], None] = time.sleep) -> NDArray[np.float64]:
    """Move every joint of the calibrated ``group`` a little from the reference and back.

    Each joint goes ``VERIFY_STEP_RAD`` toward the inside of its range along a minimum-jerk
    path through the bus's safety guard, is read there, and comes back; torque goes off
    at the end, whatever happens.

    Returns:
        How far each joint missed the move [rad], shape (J,).

    Raises:
        SafetyError: a joint missed it by more than ``VERIFY_TOLERANCE_RAD``, naming it.
        BusError: the bus failed.
    """
    from hw.errors import SafetyError
    from hw.safety import SafetyGuard
    from hw.streamer import minimum_jerk

    period = 1.0 / rate_hz
    guard = SafetyGuard(group, period)
    bus.configure(group, guard, return_delay=return_delay)
    first = bus.read_present_positions(retries=2)
    bus.raise_for_alerts(first)
    hold = guard.reset(first.ticks)
    bus.write_goal_positions(hold)
    room_up = group.max_rad - reference
    step = np.where(room_up >= 2 * VERIFY_STEP_RAD, VERIFY_STEP_RAD, -VERIFY_STEP_RAD)
    target = reference + step
    start = group.ticks_to_rad(hold)

    def move(a: NDArray[np.float64], b: NDArray[np.float64], seconds: float) -> None:
        n = max(1, math.ceil(seconds * rate_hz))
        due = clock()
        for i in range(1, n + 1):
            bus.write_goal_positions(guard.limit(a + (b - a) * minimum_jerk(i / n)))
            due += period
            now = clock()
            if now < due:
                sleep(due - now)

    bus.set_torque(True, group.ids)
    try:
        move(start, target, _MOVE_S)
        move(target, target, _SETTLE_S)
        reached = bus.read_present_positions(retries=2)
        bus.raise_for_alerts(reached)
        miss = np.abs(group.ticks_to_rad(reached.ticks) - target)
        move(target, reference, _MOVE_S)
    finally:
        bus.set_torque(False, group.ids)
    if (miss > VERIFY_TOLERANCE_RAD).any():
        j = int(np.argmax(miss))
        raise SafetyError(f"calibration check failed: {group.label(j)} missed its "
                          f"{step[j]:+.2f} rad move by {miss[j]:.3f} rad (more than "
                          f"{VERIFY_TOLERANCE_RAD:.3f}); nothing written")
    return np.asarray(miss, dtype=np.float64)


def _ask(robot: Any, n: int) -> bool:
    """Prompt on standard error; ``True`` when the user pressed Enter to go on."""
    print(f"fpca-robot calibrate: torque is off on the {n} servos of {robot.name}. Hold the "
          "robot in the reference pose (every joint at 0 rad) and press Enter; q and Enter "
          "aborts.", file=sys.stderr, flush=True)
    line = sys.stdin.readline()
    if not line:
        raise ConfigError("no answer on standard input (it ended); nothing written")
    return line.strip().lower() not in ("q", "quit", "abort", "n", "no")


def _destination(args: argparse.Namespace, robot: Any) -> Path:
    from fpca_robot.robot.calibration_file import BESIDE_CONFIG

    out = Path(args.output) if args.output is not None else (
        Path(robot.source).parent / BESIDE_CONFIG)
    if out.is_dir():
        raise ConfigError(f"-o {out}: is a directory; give a file name such as "
                          f"{out / BESIDE_CONFIG}")
    if not out.parent.is_dir():
        raise ConfigError(f"-o {out}: folder {out.parent} does not exist")
    return out


def run_calibrate(args: argparse.Namespace) -> int:
    """Measure the offsets, verify them and write the calibration file."""
    from fpca_robot.robot import load_robot
    from fpca_robot.robot.calibration_file import write_calibration
    from hw.bus import DynamixelBus
    from hw.calibration import calibrated_group, check_offsets, compute_offsets, read_pose
    from hw.units import ServoGroup

    robot = load_robot(args.robot, require_mjcf=False)
    check_robot_model(robot, "calibrate")
    out = _destination(args, robot)
    reference = _reference(robot)
    group = ServoGroup(robot.servo_specs())
    baud = int(args.baud if args.baud is not None else robot.bus.baudrate)
    port = _mock_port(robot, baud) if args.mock else args.port
    with warnings_as_lines("calibrate"):
        bus = DynamixelBus(port, baud=baud, torque_off_on_close=True)
        try:
            bus.ping_all(group.ids)
            bus.set_torque(False, group.ids)
            if not _ask(robot, len(group)):
                print("fpca-robot calibrate: aborted; nothing written", file=sys.stderr)
                return 130
            present, homing = read_pose(bus, group)
            calibration = compute_offsets(group, present, reference, homing)
            check_offsets(group, calibration)
            miss = np.zeros(len(group))
            if not args.no_verify:
                print("fpca-robot calibrate: verifying: every joint moves 0.05 rad and back "
                      "(torque on; keep supporting the robot)", file=sys.stderr, flush=True)
                miss = verify_by_moving(bus, calibrated_group(group, calibration), reference,
                                        rate_hz=float(robot.bus.rate_hz),
                                        return_delay=int(robot.bus.return_delay_us) // 2)
        finally:
            bus.close()
    offsets = calibration.as_dict()
    write_calibration(out, robot.name, offsets)
    report = {"robot": robot.name, "output": str(out), "reference": "zero",
              "verified": not args.no_verify, "offsets_rad": offsets,
              "present_ticks": dict(zip(group.names, calibration.present_ticks.tolist(),
                                        strict=True)),
              "verify_miss_rad": dict(zip(group.names, miss.tolist(), strict=True))}
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        largest = max(offsets, key=lambda n: abs(offsets[n]))
        print(f"calibrated {len(offsets)} joints of {robot.name}: largest offset "
              f"{largest} {offsets[largest]:+.4f} rad; "
              f"{'verified' if not args.no_verify else 'not verified'}; wrote {out}")
    return 0


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``calibrate`` subcommand."""
    p = subparsers.add_parser(
        "calibrate", help="measure joint offsets with the robot held in its reference pose",
        description="Switch torque off, ask you to hold the robot in its reference pose "
        "(every joint at 0 rad), read every servo, and write the per-joint offsets that "
        "make that reading the reference pose to a calibration file, after checking that "
        "no joint's range leaves its servo's and moving each joint a little to verify.",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robot", required=True, metavar="CONFIG",
                   help="robot TOML (e.g. configs/op3.toml) or a name such as op3")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--port", help="serial device, e.g. /dev/ttyUSB0")
    where.add_argument("--mock", action="store_true",
                       help="emulated servos in this process, standing in the reference pose")
    p.add_argument("-o", "--output", type=Path, default=None, metavar="FILE",
                   help="calibration file to write (default: calibration.toml beside the "
                   "config, which the commands then take by themselves)")
    p.add_argument("--baud", type=baud_rate, default=None,
                   help="line rate [bit/s] (default: the config's)")
    p.add_argument("--no-verify", action="store_true",
                   help="skip the verification moves (torque stays off throughout)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run_calibrate)
