"""``fpca-robot live``: steer a robot motion model's coefficients while the robot walks.

Each control cycle's goal is the model's synthesis at the gait phase from the current
coefficients (:mod:`fpca_robot.live`); commands from ``--commands FILE`` and from standard
input (``T_S coef=a1,a2,...``, ``T_S clip=NAME``, ``T_S stop``) set new targets, each
made feasible by the limit QP and reached by a quintic blend within one gait cycle;
``T_S cadence=F`` changes the pace. ``--stabilizer`` runs the balance stabilizer as
``play --stabilizer`` does; ``--web`` serves the control page.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from fpca_robot.cli.common import (
    baud_rate,
    exit_status,
    parse_floats,
    stop_error,
    warnings_as_lines,
)

__all__ = ["register", "run_live_command"]

_EPILOG = """\
examples:
  fpca-robot live out/robot_model.npz --robot op3 --mock --duration 20
  fpca-robot live robot_walk.npz --robot op3 --mock --commands steer.txt --stats-json s.json
  fpca-robot live robot_walk.npz --robot op3 --twin --duration 60 --clock emulated
  fpca-robot live robot_walk.npz --robot op3 --port /dev/ttyUSB0
  fpca-robot live robot_walk.npz --robot op3 --twin --stabilizer --duration 60

Commands, one a line (from --commands FILE, and typed on standard input):
  2.5 coef=0.1,-0.05     at walk time 2.5 s, blend to these coefficients
  6 clip=walk_001        blend to a training clip's coefficients
  9 cadence=1.2          walk 1.2 x faster (0.7 to 1.4; blended, inside the limits)
  20 stop                ramp to a hold and stop
On standard input the time may be left out (the command applies at once). Walk time
starts when the safe start (a minimum-jerk move from the present pose) ends. A bad
command is refused with a line on standard error and the robot goes on.

--web serves the control page and waits for its start button (--autostart: at once);
its stop button ramps to a hold and ends the session. The page shows the robot: the
twin's MuJoCo render with --twin, else the commanded pose, drawn in a child process
(--view-hz frames a second while the page is open).

--stabilizer reads the IMU of the sub-controller (OpenCR, ID 200) over the bus every
cycle and corrects the stance leg's goals, as play --stabilizer does; each foot's load
weight comes from the streamed motion's support per gait phase (the feet's heights and
the centre of mass in the synthesized cycle; the OP3 has no foot sensors). After 5 failed
IMU reads in a row the stream stops (imu_lost): it ramps to a hold, torque on.

Exit status: 0 after --duration or a stop command, 2 bad input or a fault (imu_lost
included), 130 interrupted.
"""

def _say(text: str) -> None:
    print(f"fpca-robot live: {text}", file=sys.stderr, flush=True)


def _servos(robot: Any, emulated: bool, twin: bool, imu: bool = False) -> tuple[Any, Any]:
    """The emulated bus (plain servos or the twin), standing; and the twin or ``None``.

    With ``imu`` the sub-controller (OpenCR, ID 200) joins the bus: the twin's follows the
    simulated torso, the plain emulator's is at rest upright.
    """
    import numpy as np

    from hw.emulator import VirtualBus
    from hw.units import ServoGroup

    specs = robot.servo_specs()
    if twin:
        from fpca_robot.twin.walk import make_twin

        t = make_twin(robot, realtime=not emulated)
        if imu:
            from fpca_robot.twin.imu import attach_imu

            attach_imu(t)
        return t.bus, t
    group = ServoGroup(specs)
    standing = group.rad_to_ticks(np.clip(robot.standing_q(), group.min_rad, group.max_rad))
    vbus = VirtualBus(baud=int(robot.bus.baudrate), wire_model=True,
                      clock=None if emulated else time.monotonic)
    for spec, ticks in zip(specs, standing.tolist(), strict=True):
        vbus.add_servo(spec.servo_id, spec.model, present_position=int(ticks),
                       return_delay_time=0)
    if imu:
        from hw.opencr import OpenCrEmulator

        opencr = OpenCrEmulator()
        vbus.add_device(opencr)
        opencr.set_imu((0.0, 0.0, 0.0), (0.0, 0.0, 9.80665))
    return vbus, None


def _synth(args: argparse.Namespace, robot: Any, model: Any) -> Any:
    from fpca_robot.errors import ConfigError
    from fpca_robot.live.support import PhaseSupport
    from fpca_robot.live.synth import LiveSynth

    unknown = [n for n in model.joint_names if n not in robot.joint_names]
    if unknown:
        raise ConfigError(f"{args.model}: joints {', '.join(unknown)} are not in robot config "
                          f"{robot.source or args.robot}")
    idx = [robot.index(n) for n in model.joint_names]
    lo, hi = robot.position_limits()
    return LiveSynth(model, lo[idx], hi[idx], robot.velocity_limits()[idx],
                     cycle_s=args.cycle_s, blend_cycles=args.blend_cycles,
                     initial=None if args.coef is None else parse_floats(args.coef, "--coef"),
                     support=PhaseSupport(robot, model.joint_names) if args.stabilizer
                     else None)


def _page(args: argparse.Namespace, robot: Any, synth: Any, twins: list[Any]) -> Any:
    """The control page, with the view of the robot where the robot has a scene.

    The view shows the commanded pose until a twin is put in ``twins`` (the twin is made
    after the start: its physics runs from then on), then the twin.
    """
    from fpca_robot.live.view import Pose, RobotView, commanded_pose, twin_pose
    from fpca_robot.live.web import ControlPage

    view = None
    if args.view_hz > 0 and robot.scene_path is not None:
        commanded = commanded_pose(synth, robot)

        def pose() -> Pose | None:
            return twin_pose(twins[0])() if twins else commanded()

        view = RobotView(robot.scene_path, robot.joint_names, pose, hz=args.view_hz).start()
    elif args.view_hz > 0:
        _say(f"no view of the robot: robot config {robot.source or args.robot} names no scene")
    page = ControlPage(synth, args.host, args.web_port, view=view).start()
    _say(f"control page at {page.url} (view: "
         f"{'the twin' if args.twin else 'the commanded pose'} at {args.view_hz:g} Hz)"
         if view is not None else f"control page at {page.url}")
    return page


def run_live_command(args: argparse.Namespace) -> int:
    """Run a live session."""
    from fpca_robot.balance import fall_tilt_deg
    from fpca_robot.errors import ConfigError
    from fpca_robot.fileio import atomic_write
    from fpca_robot.live.commands import read_commands
    from fpca_robot.live.session import prepare_commands, read_stream, run_live
    from fpca_robot.live.stabilize import LiveStabilizer
    from fpca_robot.model.robot_file import load_robot_model
    from fpca_robot.robot import load_robot
    from hw.bus import DynamixelBus
    from hw.imu import ImuReader
    from hw.ports import EmulatedPortHandler
    from hw.streamer import StreamConfig, Streamer, TorqueState
    from hw.units import ServoGroup

    emulated = args.clock == "emulated"
    if emulated and args.port:
        raise ConfigError("--clock emulated needs the emulated servos (--mock or --twin)")
    if emulated and args.duration is None:
        raise ConfigError("--clock emulated needs --duration (nothing else ends the session)")
    robot = load_robot(args.robot, require_mjcf=bool(args.twin or args.stabilizer))
    if args.autostart and not args.web:
        raise ConfigError("--autostart needs --web (without it the walk starts at once)")
    model = load_robot_model(args.model)
    synth = _synth(args, robot, model)
    bad: list[tuple[str, str]] = []
    commands = read_commands(args.commands, bad) if args.commands else []
    for text, message in bad:
        synth.refuse(None, text, message, "file")
        _say(f"refused: {message}; the robot goes on")
    prepare_commands(synth, commands, "file", _say)
    specs = {s.name: s for s in robot.servo_specs()}
    group = ServoGroup(specs[n] for n in model.joint_names)
    rate = float(args.rate if args.rate is not None else robot.bus.rate_hz)
    baud = int(args.baud if args.baud is not None else robot.bus.baudrate)
    config = StreamConfig(rate_hz=rate, on_stop="hold",
                          return_delay_us=int(robot.bus.return_delay_us),
                          max_tilt_deg=fall_tilt_deg(robot) if args.stabilizer else None)
    stab = LiveStabilizer(robot, synth) if args.stabilizer else None
    page = None
    twins: list[Any] = []
    if args.web:
        page = _page(args, robot, synth, twins)
        if not args.autostart:
            _say(f"waiting for start on the control page ({page.url}); Ctrl-C quits")
            try:
                page.wait_start()
            except KeyboardInterrupt:
                page.close()
                _say("interrupted before start; the servos were not touched")
                return 130
    twin = None
    if args.port:
        port: Any = args.port
        timing: dict[str, Any] = {}
    else:
        try:
            vbus, twin = _servos(robot, emulated, bool(args.twin), imu=bool(args.stabilizer))
        except BaseException:
            if page is not None:
                page.close()
            raise
        port = EmulatedPortHandler(vbus, "twin" if twin else "mock")
        timing = {"clock": vbus.now, "sleep": vbus.advance} if emulated else {}
        twins.extend([twin] if twin is not None else [])
    if not args.no_stdin:
        read_stream(synth, sys.stdin, "stdin", _say)
    where = args.port or ("the servo twin" if twin else "the emulator")
    with warnings_as_lines("live"):
        if twin is not None:
            twin.__enter__()
        try:
            bus = DynamixelBus(port, baud=baud, torque_off_on_close=True)
            _say(f"{len(group)} joints at {rate:g} Hz on {where}, cycle {synth.cycle_s:.3g} s, "
                 f"blend {synth.blend_s:.3g} s"
                 f"{', stabilizer on (IMU at ID 200)' if args.stabilizer else ''}; "
                 f"{'' if args.no_stdin else 'commands on standard input; '}Ctrl-C stops "
                 "safely")
            try:
                reader = ImuReader(bus) if args.stabilizer else None
                streamer = Streamer(bus, group, config=config, imu=reader, correct=stab,
                                    imu_required=stab is not None, **timing)
                report = run_live(streamer, synth, args.duration)
                if TorqueState(report["final_torque"]).on:
                    bus.torque_off_on_close = False
            finally:
                bus.close()
        finally:
            if twin is not None:
                twin.__exit__(None, None, None)
            if page is not None:
                page.close()
    report.update(model=str(args.model), port=args.port or ("twin" if twin else "mock"),
                  clock=args.clock, baud=baud, joints=list(group.names),
                  stabilizer=stab.summary() if stab is not None else None)
    if twin is not None:
        from fpca_robot.demo.stream import _twin_figures

        report["twin"] = _twin_figures(twin)
    if args.stats_json:
        with atomic_write(args.stats_json) as fh:
            json.dump(report, fh, indent=2, allow_nan=False, default=str)
            fh.write("\n")
    if args.json:
        print(json.dumps(report, indent=2, default=str))
    else:
        applied = sum(1 for c in report["commands"] if not c["refused"])
        print(f"{report['stopped_reason']}: {report['cycles']} cycles at "
              f"{report['rate_hz_achieved']:.2f} Hz (target {rate:g}), jitter p99 "
              f"{report['period_jitter_us_p99']:.0f} us, {report['overruns']} overruns, "
              f"compute p50/p99 {report['compute_us_p50']:.0f}/{report['compute_us_p99']:.0f} "
              f"us, {applied} commands applied, {len(report['commands']) - applied} refused, "
              f"{report['limit_violations_sent']} limit violations sent; torque "
              f"{report['final_torque']}")
    code = exit_status(report["stopped_reason"])
    if code == 2:
        _say(f"error: {stop_error(report['stopped_reason'], report['stop_detail'])}")
    return code


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``live`` subcommand."""
    p = subparsers.add_parser(
        "live", help="steer the eigen-motions while the robot walks",
        description="Stream a robot motion model (robot-fit on balanced, periodic gait "
        "cycles) live: each control cycle's goal is synthesized at the gait phase from "
        "the current coefficients; commands change them while the robot walks, blended "
        "within one gait cycle, inside the limits.",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("model", type=Path, help="robot motion model (.npz from robot-fit)")
    p.add_argument("--robot", required=True, metavar="CONFIG",
                   help="robot TOML (e.g. configs/op3.toml) or a name such as op3")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--port", help="serial device, e.g. /dev/ttyUSB0")
    where.add_argument("--mock", action="store_true", help="emulated servos in this process")
    where.add_argument("--twin", action="store_true",
                       help="the servo twin: emulated servos moving the MuJoCo robot")
    p.add_argument("--commands", type=Path, metavar="FILE", help="a command script")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="walk for S seconds after the safe start (default: until a stop)")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="control rate [Hz] (default: the config's, 125 for the OP3)")
    p.add_argument("--baud", type=baud_rate, default=None, help="line rate [bit/s]")
    p.add_argument("--coef", default=None, metavar="A1,A2,...",
                   help="starting coefficients (default: the mean motion)")
    p.add_argument("--cycle-s", type=float, default=None, metavar="S",
                   help="gait cycle [s] (default: the model's mean clip duration)")
    p.add_argument("--blend-cycles", type=float, default=0.75, metavar="F",
                   help="blend time as a fraction of the gait cycle, in (0, 1] "
                   "(default: %(default)s)")
    p.add_argument("--clock", choices=("wall", "emulated"), default="wall",
                   help="emulated servos on the emulator's own clock run as fast as the "
                   "machine can (needs --duration) (default: %(default)s)")
    p.add_argument("--stabilizer", action="store_true",
                   help="closed loop: read the IMU (sub-controller, ID 200) over the bus each "
                   "cycle and correct the stance leg's goals, foot loads from the motion's "
                   "support per gait phase (see below)")
    p.add_argument("--web", action="store_true",
                   help="serve a control page (start/stop, sliders per coefficient, clips, "
                   "rate and limit margin, a view of the robot); the walk waits for its "
                   "start button")
    p.add_argument("--autostart", action="store_true",
                   help="with --web: start at once instead of waiting for the start button")
    p.add_argument("--view-hz", type=float, default=2.0, metavar="HZ",
                   help="with --web: frames per second of the robot's view, rendered in "
                   "another process while the page is open (0: no view) "
                   "(default: %(default)s)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address of the control page (default: %(default)s, the loopback)")
    p.add_argument("--web-port", type=int, default=8765, metavar="N",
                   help="port of the control page (0: any free one) (default: %(default)s)")
    p.add_argument("--no-stdin", action="store_true",
                   help="do not read commands from standard input")
    p.add_argument("--stats-json", type=Path, metavar="FILE", help="write the statistics")
    p.add_argument("--json", action="store_true", help="print the statistics as JSON")
    p.set_defaults(func=run_live_command)
