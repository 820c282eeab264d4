"""``fpca-robot play``: a robot trajectory streamed to the servos.

``play`` streams a robot trajectory (``.npz``: ``t``, ``q``, ``joint_names``) to
the robot's servos at a fixed rate, on a real port or on the emulator (``--mock``), with a
safe start and stop, and reports timing statistics.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from fpca_robot.cli.common import (
    add_calibration_option,
    baud_rate,
    check_robot_model,
    exit_status,
    int_at_least,
    stop_error,
    warnings_as_lines,
)
from fpca_robot.cli.mock_faults import add_fault_options
from fpca_robot.errors import ConfigError, TrajectoryFileError

__all__ = ["register", "run_play"]

_PLAY_EPILOG = """\
examples:
  fpca-robot play walk.npz --robot configs/op3.toml --mock
  fpca-robot play walk.npz --robot configs/op3.toml --port /dev/ttyUSB0 --loop 3
  fpca-robot play walk.npz --robot op3 --mock --rate 125 --stats-json stats.json
  fpca-robot play walk.npz --robot op3 --port /dev/ttyUSB0 --stabilizer

--stabilizer reads the IMU of the sub-controller (OpenCR, ID 200) over the bus every
cycle and corrects the stance leg's goals (the robot config's [stabilizer] gains), each
foot's load weight taken from the trajectory's planned support (the OP3 has no foot
sensors); the corrected goals go through the same guard. After 5 failed IMU reads in a
row the stream stops (imu_lost): it ramps to a hold and keeps torque on. When the IMU's
torso tilt passes the [stabilizer] table's fall_tilt_deg (45 on the OP3) the robot has
fallen: the stream stops (fallen) and torque goes off at once, without the stop ramp.

The robot starts with a minimum-jerk move from its present pose to the first frame, at
half of each joint's speed limit; every goal is clamped to the joint limits and to the
speed limit per cycle, and a final guard refuses anything else. Ctrl-C or SIGTERM ramps
to a hold (--on-stop hold, the default) or switches torque off (--on-stop torque_off);
after a fault (hardware error, lost servo, tracking error) torque goes off. Exit status:
0 completed, 2 bad input or a fault (imu_lost and fallen included), 130 interrupted.

fault injection on the emulator (--mock only):
  fpca-robot play hold.npz --robot op3 --mock --mock-stall 13 --mock-thermal-tau 0.5
    servo 13 is stalled where it stands; pressing toward its goals it heats until its
    Overheating shutdown, and the stream stops with torque off (stopped_reason
    overheating, stopped_servo 13, stopped_joint r_knee).
"""

def _stream_inputs(args: argparse.Namespace) -> tuple[Any, Any, Any, np.ndarray]:
    """The robot, the servo group, the trajectory, and its servo goals in group order."""
    from fpca_robot.robot import load_robot
    from fpca_robot.robot.trajectory import load_trajectory
    from hw.units import ServoGroup

    traj = load_trajectory(args.trajectory)
    robot = load_robot(args.robot, require_mjcf=False, calibration=args.calibration,
                       beside=True)
    check_robot_model(robot, "play")
    specs = {s.name: s for s in robot.servo_specs()}
    unknown = [n for n in traj.joint_names if n not in specs]
    if unknown:
        raise TrajectoryFileError(
            f"{args.trajectory}: field 'joint_names': joints {', '.join(unknown)} are not in "
            f"robot config {robot.source or args.robot} (its joints: "
            f"{', '.join(robot.joint_names)})")
    group = ServoGroup(specs[n] for n in robot.joint_names if n in traj.joint_names)
    columns = group.index_of(traj.joint_names)
    return robot, group, traj, traj.goals[:, columns]


def _stabilizer(robot: Any, group: Any, traj: Any, where: str) -> Any:
    """The bus stabilizer, its foot loads from the trajectory's planned support."""
    from fpca_robot.balance import Stabilizer, stabilizer_gains
    from fpca_robot.balance.streaming import BusStabilizer, planned_support

    return BusStabilizer(robot, Stabilizer(robot, stabilizer_gains(robot)), group.names,
                         planned_support(robot, traj, where=where))



def _mock_port(robot: Any, baud: int, args: argparse.Namespace, imu: bool = False) -> Any:
    """An in-process emulator of the robot's servos, standing, on the real clock.

    The fault options (``--mock-stall``, ``--mock-thermal-tau``) are applied to it. With
    ``imu`` the sub-controller (OpenCR, ID 200) joins the bus, its IMU at rest upright.
    """
    from fpca_robot.cli.mock_faults import apply_faults
    from hw.emulator import VirtualBus
    from hw.ports import EmulatedPortHandler
    from hw.units import ServoGroup

    everyone = ServoGroup(robot.servo_specs())
    standing = everyone.rad_to_ticks(np.clip(robot.standing_q(), everyone.min_rad,
                                             everyone.max_rad))
    vbus = VirtualBus(baud=baud, wire_model=True, clock=time.monotonic)
    for spec, ticks in zip(everyone.specs, standing.tolist(), strict=True):
        vbus.add_servo(spec.servo_id, spec.model, present_position=int(ticks),
                       return_delay_time=0)
    apply_faults(vbus, args, "--mock-stall")
    if imu:
        from hw.opencr import OpenCrEmulator

        opencr = OpenCrEmulator()
        vbus.add_device(opencr)
        opencr.set_imu((0.0, 0.0, 0.0), (0.0, 0.0, 9.80665))
    return EmulatedPortHandler(vbus, "mock")


def _progress(rate: float) -> tuple[Callable[[int], None], Callable[[], None]]:
    from tqdm import tqdm

    bar = tqdm(unit="cycle", file=sys.stderr, disable=None, mininterval=0.5,
               desc=f"streaming at {rate:g} Hz")

    def on_cycle(k: int) -> None:
        bar.update(1)

    return on_cycle, bar.close


def run_play(args: argparse.Namespace) -> int:
    """Stream a trajectory to the robot's servos."""
    from fpca_robot.balance import fall_tilt_deg
    from fpca_robot.fileio import atomic_write, check_destination
    from hw.bus import DynamixelBus
    from hw.imu import ImuReader
    from hw.streamer import StreamConfig, Streamer

    robot, group, traj, q = _stream_inputs(args)
    if args.stats_json is not None:  # found out now, not after the stream
        check_destination(args.stats_json)
    rate = float(args.rate if args.rate is not None else robot.bus.rate_hz)
    baud = int(args.baud if args.baud is not None else robot.bus.baudrate)
    config = StreamConfig(rate_hz=rate, loops=args.loop, on_stop=args.on_stop,
                          return_delay_us=int(robot.bus.return_delay_us),
                          max_tilt_deg=fall_tilt_deg(robot) if args.stabilizer else None)
    if not args.mock and (args.stall or args.thermal_tau is not None):
        raise ConfigError("--mock-stall and --mock-thermal-tau need --mock")
    correct = _stabilizer(robot, group, traj, str(args.trajectory)) if args.stabilizer \
        else None
    port = _mock_port(robot, baud, args, imu=args.stabilizer) if args.mock else args.port
    on_cycle, close_bar = _progress(rate)
    with warnings_as_lines("play"):
        bus = DynamixelBus(port, baud=baud, torque_off_on_close=True)
        print(f"fpca-robot play: streaming {len(group)} joints at {rate:g} Hz on "
              f"{'the emulator' if args.mock else args.port}"
              f"{', stabilizer on (IMU at ID 200)' if correct else ''}; Ctrl-C stops safely",
              file=sys.stderr, flush=True)
        try:
            reader = ImuReader(bus) if correct is not None else None
            stats = Streamer(bus, group, config=config, on_cycle=on_cycle, imu=reader,
                             correct=correct, imu_required=correct is not None
                             ).run(traj.t, q)
            if stats.final_torque is not None and stats.final_torque.on:
                bus.torque_off_on_close = False
        finally:
            close_bar()
            bus.close()
    report = stats.to_dict()
    report.update(trajectory=str(args.trajectory), port="mock" if args.mock else args.port,
                  baud=baud, joints=list(group.names),
                  stabilizer=correct.summary() if correct is not None else None)
    if args.stats_json:
        with atomic_write(args.stats_json) as fh:
            json.dump(report, fh, indent=2)
            fh.write("\n")
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"{stats.stopped_reason}: {stats.cycles} cycles at {stats.rate_hz_achieved:.2f} Hz "
              f"(target {rate:g}), jitter p50/p99/max {stats.period_jitter_us_p50:.0f}/"
              f"{stats.period_jitter_us_p99:.0f}/{stats.period_jitter_us_max:.0f} us, "
              f"{stats.overruns} overruns, {stats.read_failures} read failures, "
              f"{stats.limit_violations_sent} limit violations sent; torque "
              f"{stats.final_torque}")
    code = exit_status(stats.stopped_reason)
    if code == 2:
        print(f"fpca-robot play: error: {stop_error(stats.stopped_reason, stats.stop_detail)}",
              file=sys.stderr)
    elif code == 130:
        print(f"fpca-robot play: {stats.stopped_reason}; torque {stats.final_torque}",
              file=sys.stderr)
    return code


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``play`` subcommand."""
    play = subparsers.add_parser(
        "play", help="stream a robot trajectory to the servos",
        description="Stream a robot trajectory (.npz with t [s], q [rad], joint_names) to "
        "the servos of a robot config at a fixed rate: sync write of goal positions and "
        "fast sync read of present positions each cycle, on a real port or on the servo "
        "emulator (--mock). Joints of the config that the trajectory lacks are left alone.",
        epilog=_PLAY_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    play.add_argument("trajectory", type=Path, help="robot trajectory file (.npz)")
    play.add_argument("--robot", required=True, metavar="CONFIG",
                      help="robot TOML (e.g. configs/op3.toml) or a name such as op3")
    where = play.add_mutually_exclusive_group(required=True)
    where.add_argument("--port", help="serial device, e.g. /dev/ttyUSB0")
    where.add_argument("--mock", action="store_true",
                       help="stream to emulated servos in this process (real time)")
    play.add_argument("--rate", type=float, default=None, metavar="HZ",
                      help="control rate [Hz] (default: the config's, 125 for the OP3)")
    play.add_argument("--baud", type=baud_rate, default=None,
                      help="line rate [bit/s] (default: the config's)")
    play.add_argument("--loop", type=int_at_least(1, "number of loops (1 or more)"), default=1,
                      metavar="N",
                      help="play the trajectory N times (default: 1)")
    play.add_argument("--on-stop", choices=("hold", "torque_off"), default="hold",
                      help="after the end or Ctrl-C: hold the last pose or switch torque off "
                      "(default: %(default)s)")
    play.add_argument("--stats-json", type=Path, metavar="FILE",
                      help="write the timing statistics as JSON")
    play.add_argument("--json", action="store_true",
                      help="print the statistics as JSON instead of a summary line")
    add_calibration_option(play)
    add_fault_options(play, "mock-")
    play.add_argument("--stabilizer", action="store_true",
                      help="closed loop: read the IMU (sub-controller, ID 200) over the bus "
                      "each cycle and correct the stance leg's goals (see below)")
    play.set_defaults(func=run_play)
