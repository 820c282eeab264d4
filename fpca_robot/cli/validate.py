"""``fpca-robot validate``, ``render`` and ``view``: judge a trajectory in MuJoCo, film it."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from fpca_robot.cli.common import add_calibration_option, float_in
from fpca_robot.fileio import json_ready

__all__ = ["register", "run_render", "run_validate", "run_view"]

_VALIDATE_EPILOG = """\
checks (hard ones decide the exit status, soft ones warn):
  position_limit, velocity_limit    hard  config limits; finite differences at the
                                          trajectory's own sample times
  acceleration_limit                soft  torque limit / rotor inertia (armature)
  self_collision, floor_penetration hard  robot geoms, with the root path applied
  foot_skating                      soft  horizontal slip of stance feet per step
  zmp_support, zmp_outside          soft  cart-table ZMP vs the stance feet's soles
  joint_torque                      hard  inverse dynamics vs the config's torque limit
  physics_upright                   hard  position servos track q(t) on a free robot
                                          for the whole motion (a one-cycle trajectory
                                          repeated to 3 cycles) and a 2 s hold; a fall
                                          is torso tilt > 45 deg or the pelvis below
                                          half the standing height
  physics_tracking_rmse, physics_max_tilt  soft

A trajectory without root_pos is replayed above the origin with its lowest sole on the
floor ("root path: floor-fit").

terrain (--terrain auto): the stance phases of the trajectory's feet along its root path
give footfall heights; where they differ by more than 15 mm the scene gets stairs (one
tread per level, each riser halfway between the feet on either side of it; a one-cycle
trajectory's footfalls repeated for every cycle played), stance, floor penetration and
ZMP are measured from the tread under each foot, and physics plays on the treads.

exit status: 0 every hard check passed, 1 one failed, 2 bad input.

examples:
  fpca-robot validate walk.npz --robot configs/op3.toml
  fpca-robot validate walk.npz --json report.json      table on screen, JSON to a file
  fpca-robot validate walk.npz --json - --no-physics   JSON on standard output
  fpca-robot validate walk.npz --stabilizer            closed-loop torso stabilizer
  fpca-robot validate walk.npz --stabilizer --perturb 20 --seed 1
  fpca-robot validate upstairs.npz --stabilizer --terrain auto   on its own stairs

JSON keys: robot, trajectory, frames, fps, duration_s, root_source, checks [{name, value,
threshold, unit, passed, hard, op, detail, per_joint?}], passed, hard_failures, warnings,
fell_at_s, physics {fell, fell_at_s, fall_reason, max_tilt_deg, tracking_rmse_rad,
per_joint_rmse_rad, standing_height_m, sim_time_s, wall_time_s, realtime_factor,
mujoco_warnings, upright_s, duration_s (motion and hold), motion_s, hold_s, steps
(footfalls made in physics), distance_m (pelvis travel along the planned heading),
planned_distance_m, distance_ratio, speed_m_per_s, periodic, cycles, stabilizer, stairs
(on stairs: {start_tread, last_tread, steps_climbed, planned_steps, last_tread_per_foot})}
or null, terrain {mode, kind (flat or stairs), footfalls, note, treads, heights_m,
rises_m, runs_m, edges_m, heading?},
peak_torque_nm, stall_torque_nm, thresholds; with --perturb also perturbation {n, seed,
stabilizer, upright_fraction, runs [{mass_total, friction, gain_min, gain_max, contact,
upright_s, duration_s, steps, distance_m, fell_at_s}]}.
"""

_RENDER_EPILOG = """\
The camera follows the robot; stance feet get a green outline on the floor. Without
--physics the video replays the trajectory kinematically along its root path (or with the
lowest sole on the floor when it has none); with --physics it shows the simulated robot
driven by its position servos, until it falls.

examples:
  fpca-robot render walk.npz -o walk.mp4
  fpca-robot render walk.npz -o walk.gif --width 320 --height 240 --fps 15
  fpca-robot render walk.npz -o walk_physics.mp4 --physics

Offscreen rendering uses EGL where there is no display (MUJOCO_GL=egl is set when unset).
"""

_VIEW_EPILOG = """\
Needs a display; on a machine without one it says so and exits with status 2: use
'fpca-robot render' instead.

examples:
  fpca-robot view walk.npz
  fpca-robot view walk.npz --physics
"""


def _load(args: argparse.Namespace) -> tuple[Any, Any]:
    from fpca_robot.robot import load_robot
    from fpca_robot.robot.trajectory import load_trajectory

    robot = load_robot(args.robot, calibration=args.calibration, beside=True)
    return robot, load_trajectory(args.trajectory)


def run_validate(args: argparse.Namespace) -> int:
    """Run every check, print the table (and/or JSON); 0 passed, 1 failed."""
    from tqdm import tqdm

    from fpca_robot.fileio import atomic_write
    from fpca_robot.validation.report import format_report
    from fpca_robot.validation.validate import validate_trajectory

    config, traj = _load(args)
    total = traj.n_frames * (1 if args.no_physics else 2)
    with tqdm(total=total, desc="validate", unit="frame", disable=None, leave=False,
              file=sys.stderr) as bar:
        report = validate_trajectory(config, traj, physics=not args.no_physics,
                                     where=str(args.trajectory), progress=bar.update,
                                     stabilizer=args.stabilizer, hold_s=args.hold,
                                     terrain=args.terrain)
        if args.perturb:
            from fpca_robot.validation.validate import perturbation_report

            report = report.with_perturbation(perturbation_report(
                config, traj, args.perturb, seed=args.seed, stabilizer=args.stabilizer,
                hold_s=args.hold, where=str(args.trajectory), terrain=args.terrain))
    text = json.dumps(json_ready(report.to_json()), indent=2, allow_nan=False)
    if args.json == "-":
        print(text)
    else:
        if args.json:
            with atomic_write(args.json) as fh:
                fh.write(text + "\n")
        print(format_report(report))
    return 0 if report.passed else 1


def _frames(args: argparse.Namespace) -> tuple[Any, Any, Any]:
    """(model, qpos (N, nq), t (N,)) to show: the kinematic replay or the physics."""
    from fpca_robot.robot.scene import prepare
    from fpca_robot.validation.validate import terrain_model
    from sim import playback
    from sim.model import pelvis_height_on_floor

    config, traj = _load(args)
    prep = prepare(config, traj, where=str(args.trajectory))
    model, choice = terrain_model(config, prep, args.terrain)
    if choice.stairs is not None:
        print(f"terrain: stairs, {choice.stairs.heights.size} treads", file=sys.stderr)
    if getattr(args, "physics", False):
        stairs = choice.stairs
        extra: dict[str, Any] = {} if stairs is None else {
            "ground": lambda xy: float(stairs.height_at(xy)),
            "start_z": float(prep.root_pos[0, 2]) + 1e-4, "q0": prep.q[0]}
        standing = pelvis_height_on_floor(model, config.standing_dict())
        result = playback.play(model, prep.t, prep.q,
                               prep.joint_names, root_pos0=prep.root_pos[0],
                               root_quat0=prep.root_quat[0], standing_height=standing,
                               stop_on_fall=False, **extra)
        qpos, t = result.qpos, result.t
        if result.fell:
            print(f"physics: fell at t = {result.fell_at_s:.3f} s ({result.fall_reason})",
                  file=sys.stderr)
    else:
        qpos, t = prep.qpos, prep.t
    return model, qpos, t


def run_render(args: argparse.Namespace) -> int:
    """Render the trajectory to a video file."""
    from tqdm import tqdm

    from fpca_robot.fileio import atomic_path
    from fpca_robot.validation.stance import frames_stance
    from sim.render import frame_indices, render_video

    model, qpos, t = _frames(args)
    fps = args.fps
    n = int(frame_indices(t, fps).size) if fps is not None else None
    with tqdm(total=n, desc="render", unit="frame", disable=None, leave=False,
              file=sys.stderr) as bar:
        with atomic_path(args.output) as tmp:
            stats = render_video(model, qpos, t, tmp, fps=fps,
                                 stance=frames_stance(model, qpos, t), width=args.width,
                                 height=args.height, progress=bar.update)
    print(f"{args.output}: {stats.frames} frames at {stats.fps:g} fps, {stats.width}x"
          f"{stats.height}, {stats.seconds_per_frame * 1000:.0f} ms per frame")
    return 0


def _usage_error(command: str, message: str) -> int:
    print(f"fpca-robot {command}: error: {message}", file=sys.stderr)
    return 2


def run_view(args: argparse.Namespace) -> int:
    """Open the interactive viewer (exit 2 when there is no display)."""
    from sim.render import has_display, view

    if not has_display():
        return _usage_error("view", "no display (DISPLAY is unset): the interactive viewer "
                            "needs one; use 'fpca-robot render TRAJ.npz -o out.mp4' instead")
    model, qpos, t = _frames(args)
    view(model, qpos, t)
    return 0


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("trajectory", metavar="TRAJ.npz",
                        help="robot trajectory (t, q, joint_names, fps[, root_pos, root_quat])")
    parser.add_argument("--robot", default="op3",
                        help="robot .toml file, or a name in configs/ (default: op3)")
    parser.add_argument("--terrain", choices=("auto", "flat"), default="auto",
                        help="auto (default): stairs built from the trajectory's own "
                        "footfall heights where they differ by more than 15 mm, else the "
                        "flat floor; flat: always the flat floor")
    add_calibration_option(parser)


def register(subparsers: Any) -> None:
    """Add the ``validate``, ``render`` and ``view`` subcommands."""
    p = subparsers.add_parser(
        "validate", help="check a robot trajectory in MuJoCo (limits, collisions, "
        "torques, balance, physics)",
        description="Check a robot trajectory against the robot's limits and in MuJoCo: "
        "joint limits, self-collision, floor penetration, foot skating, ZMP, joint torques "
        "from inverse dynamics, and physics playback with the position servos. Prints a "
        "table; exit status 0 when every hard check passes, 1 when one fails.",
        epilog=_VALIDATE_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    _common(p)
    p.add_argument("--json", metavar="REPORT.json", default=None,
                   help="also write the report as JSON to this file ('-': print only the "
                   "JSON, on standard output)")
    p.add_argument("--no-physics", action="store_true",
                   help="skip physics playback (kinematic and dynamic checks only)")
    p.add_argument("--stabilizer", action="store_true",
                   help="run the closed-loop torso stabilizer (IMU tilt and rate to the "
                   "stance leg; gains from the robot config's [stabilizer]) in physics")
    p.add_argument("--hold", type=float, default=2.0, metavar="S",
                   help="seconds of holding the last pose after the motion (default 2)")
    p.add_argument("--perturb", type=int, default=0, metavar="N",
                   help="also play on N perturbed models (mass +-20 %%, friction +-30 %%, "
                   "servo gain +-20 %%, softer foot contact) and report the fraction that "
                   "stays up")
    p.add_argument("--seed", type=int, default=0, help="seed of the perturbations (0)")
    p.set_defaults(func=run_validate)

    r = subparsers.add_parser(
        "render", help="render a trajectory to .mp4 or .gif (offscreen)",
        description="Film a robot trajectory offscreen with a camera that follows the "
        "robot, stance feet marked, to an .mp4 (H.264) or .gif file.",
        epilog=_RENDER_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    _common(r)
    r.add_argument("-o", "--output", required=True, metavar="OUT.mp4|OUT.gif",
                   help="video file to write (format from the suffix)")
    r.add_argument("--physics", action="store_true",
                   help="film the physics playback instead of the kinematic replay")
    r.add_argument("--fps", type=float_in(0.0, 240.0, "video frames per second"), default=None,
                   help="video frame rate (default: the trajectory's, at most 60)")
    r.add_argument("--width", type=int, default=640, help="frame width in pixels (640)")
    r.add_argument("--height", type=int, default=480, help="frame height in pixels (480)")
    r.set_defaults(func=run_render)

    v = subparsers.add_parser(
        "view", help="replay a trajectory in MuJoCo's interactive viewer",
        description="Open MuJoCo's interactive viewer and replay the trajectory at real "
        "time, in a loop, until the window is closed.",
        epilog=_VIEW_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    _common(v)
    v.add_argument("--physics", action="store_true",
                   help="show the physics playback instead of the kinematic replay")
    v.set_defaults(func=run_view)
