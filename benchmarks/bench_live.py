"""Live synthesis against the control cycle: compute per cycle and command-to-motion latency.

(1) One frame at an arbitrary phase: :class:`fpca_robot.live.synth.FrameEvaluator` (what
the loop runs) against the model's own ``RobotMotionModel.joint_curves`` (the peer, same
numbers), and the whole per-cycle work of :meth:`LiveSynth.goal` (commands, blend,
frame), CPU and wall p50 / p99 over many cycles, as fractions of the 8 ms cycle at 125 Hz.
(2) Command-to-motion latency on the emulated servos in real time: commands written to
a pipe (as on standard input) while the robot walks; latency from a line's arrival to
the first goal the blend moves (parse, the limit QP, the foot-load table with the
stabilizer, the wait for the next cycle), against the 8 ms cycle. The session runs three
ways, each against the plain one (same seconds, back to back): plain; with the
stabilizer (the sub-controller on the bus, its IMU tilted 0.05 rad so every cycle makes
a correction: the IMU read, the foot loads at the phase, the stance leg's correction,
all counted in ``compute_us``); and with the control page's view of the robot rendering
the commanded pose in its child process at 2 Hz (``--view-hz``'s default) while a
viewer fetches it (the loop's rate, jitter and overruns say whether rendering slows the
loop).
(3) With ``--support``: the live foot loads (kinematics of the synthesized cycle,
:mod:`fpca_robot.live.support`) against the planned support of balanced walks
(``play --stabilizer``'s): mean and 90th percentile of the difference of the left share
over the walks' middle (slow: each walk is planned, tens of seconds).

The model is ``out/robot_model.npz`` (``fpca-robot demo``) when present, else a small
fitted one. Run: ``python benchmarks/bench_live.py [--model out/robot_model.npz]
[--seconds 8] [--support]``. On a shared machine the real-time figures move with the
load: the load average is printed.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np

from fpca_robot.live.session import read_stream, run_live
from fpca_robot.live.stabilize import LiveStabilizer
from fpca_robot.live.support import PhaseSupport
from fpca_robot.live.synth import FrameEvaluator, LiveSynth
from fpca_robot.live.view import RobotView, commanded_pose
from fpca_robot.model.robot_file import load_robot_model
from fpca_robot.model.robot_model import RobotMotionModel
from fpca_robot.robot import load_robot
from hw.bus import DynamixelBus
from hw.emulator import VirtualBus
from hw.imu import ImuReader
from hw.opencr import OpenCrEmulator
from hw.ports import EmulatedPortHandler
from hw.streamer import StreamConfig, Streamer
from hw.units import ServoGroup

CYCLE_US = 8000.0


def _model(path: Path) -> RobotMotionModel:
    if path.is_file():
        return load_robot_model(path)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "live"))
    from live_model import live_model  # type: ignore[import-not-found]

    print(f"({path} not found: a small fitted model instead)")
    return live_model()[0]


def _pct(x: list[float]) -> tuple[float, float]:
    a = np.asarray(x) * 1e6
    return float(np.percentile(a, 50)), float(np.percentile(a, 99))


def _frames(model: RobotMotionModel, n: int = 5000) -> None:
    ev = FrameEvaluator(model)
    rng = np.random.default_rng(0)
    alpha = rng.normal(size=model.n_components) * model.stddevs
    phases = rng.uniform(size=n)
    for name, f in (("FrameEvaluator.frame", lambda p: ev.frame(alpha, p)),
                    ("joint_curves (peer)", lambda p: model.joint_curves(alpha, (p,)))):
        cpu, wall = [], []
        for p in phases:
            c0, w0 = time.thread_time(), time.perf_counter()
            f(float(p))
            cpu.append(time.thread_time() - c0)
            wall.append(time.perf_counter() - w0)
        (c50, c99), (w50, w99) = _pct(cpu), _pct(wall)
        print(f"  {name:24s} CPU p50/p99 {c50:7.1f}/{c99:7.1f} us  wall p50/p99 "
              f"{w50:7.1f}/{w99:8.1f} us  (cycle / CPU p99 = {CYCLE_US / c99:6.1f}x)")
    c = [time.thread_time()]
    for p in phases[:1000]:
        ev.frame(alpha, float(p))
    ours = (time.thread_time() - c[0]) / 1000
    c = [time.thread_time()]
    for p in phases[:1000]:
        model.joint_curves(alpha, (float(p),))
    peer = (time.thread_time() - c[0]) / 1000
    print(f"  frame speed-up against the peer (CPU, mean): {peer / ours:.1f}x")


def _session(model: RobotMotionModel, seconds: float, how: str = "plain") -> dict:
    robot = load_robot("op3", require_mjcf=False)
    idx = [robot.index(n) for n in model.joint_names]
    lo, hi = robot.position_limits()
    stabilizer = how == "stabilizer"
    synth = LiveSynth(model, lo[idx], hi[idx], robot.velocity_limits()[idx],
                      support=PhaseSupport(robot, model.joint_names) if stabilizer else None)
    specs = {s.name: s for s in robot.servo_specs()}
    group = ServoGroup(specs[n] for n in model.joint_names)
    standing = group.rad_to_ticks(np.clip(robot.standing_q()[idx], group.min_rad,
                                          group.max_rad))
    vbus = VirtualBus(baud=2_000_000, wire_model=True, clock=time.monotonic)
    for spec, ticks in zip(group.specs, standing.tolist(), strict=True):
        vbus.add_servo(spec.servo_id, spec.model, present_position=int(ticks),
                       return_delay_time=0)
    if stabilizer:
        board = OpenCrEmulator()
        vbus.add_device(board)
        board.set_imu((0.0, 0.0, 0.0), (0.0, 0.0, 9.80665), (0.0, 0.05, 0.0))
    view = None
    if how == "view":
        view = RobotView(robot.scene_path, robot.joint_names, commanded_pose(synth, robot),
                         hz=2.0).start()  # live --view-hz's default
        t0 = time.monotonic()
        while view.frames == 0 and not view.error and time.monotonic() - t0 < 90:
            view.jpeg()  # a viewer: the page asks for the picture
            time.sleep(0.1)
        stop_viewer = threading.Event()

        def viewer() -> None:
            while not stop_viewer.wait(0.25):
                view.jpeg()

        threading.Thread(target=viewer, daemon=True).start()
    rfd, wfd = os.pipe()
    read_stream(synth, os.fdopen(rfd, "r"), "pipe")
    sd = model.stddevs
    lines = [f"coef={1.5 * sd[0]:.4f}", f"coef={-1.5 * sd[0]:.4f}", "coef=0",
             f"coef={sd[0]:.4f},{-sd[-1]:.4f}"]

    def writer() -> None:
        with os.fdopen(wfd, "w") as fh:
            time.sleep(1.5)
            for line in lines:
                fh.write(line + "\n")
                fh.flush()
                time.sleep(max(seconds - 2.0, 1.0) / len(lines))

    threading.Thread(target=writer, daemon=True).start()
    frames0 = view.frames if view is not None else 0
    with DynamixelBus(EmulatedPortHandler(vbus), torque_off_on_close=False) as bus:
        stab = LiveStabilizer(robot, synth) if stabilizer else None
        streamer = Streamer(bus, group, config=StreamConfig(rate_hz=125.0),
                            handle_signals=False, imu=ImuReader(bus) if stab else None,
                            correct=stab, imu_required=stab is not None)
        rep = run_live(streamer, synth, seconds)
    if view is not None:
        stop_viewer.set()
        rep["view_frames"] = view.frames - frames0
        rep["view_error"] = view.error
        view.close()
    if stab is not None:
        rep["stabilizer"] = stab.summary()
    print(f"  [{how}]")
    applied = [c for c in rep["commands"] if "latency_ms" in c]
    lat = [c["latency_ms"] for c in applied]
    solve = [c["solve_us"] / 1e3 for c in applied]
    print(f"  session: {rep['cycles']} cycles at {rep['rate_hz_achieved']:.2f} Hz (real time), "
          f"jitter p99 {rep['period_jitter_us_p99']:.0f} us, {rep['overruns']} overruns")
    print(f"  per-cycle work (LiveSynth.goal): CPU p50/p99 {rep['compute_us_p50']:.0f}/"
          f"{rep['compute_us_p99']:.0f} us, wall p50/p99 {rep['compute_wall_us_p50']:.0f}/"
          f"{rep['compute_wall_us_p99']:.0f} us; cycle / CPU p99 = "
          f"{CYCLE_US / max(rep['compute_us_p99'], 1e-9):.1f}x")
    if lat:
        print(f"  command-to-motion latency over {len(lat)} commands: median "
              f"{np.median(lat):.1f} ms, max {max(lat):.1f} ms (= {max(lat) / 8.0:.2f} cycles); "
              f"of which the limit QP median {np.median(solve):.1f} ms")
    print(f"  limit violations sent {rep['limit_violations_sent']}, goals outside the limits "
          f"{rep['goals_outside_limits']}")
    if stab is not None:
        print(f"  stabilizer: {rep['stabilizer']['fresh_imu_cycles']} fresh IMU cycles, "
              f"largest correction {rep['stabilizer']['max_correction_rad']:.4f} rad")
    if view is not None:
        err = f" ({rep['view_error']})" if rep["view_error"] else ""
        print(f"  view: {rep['view_frames']} frames rendered during the session "
              f"({rep['view_frames'] / seconds:.1f}/s){err}")
    return rep


def _support() -> None:
    from dataclasses import replace

    from fpca_robot.balance.config import balance_config
    from fpca_robot.balance.retarget import balanced_retarget
    from fpca_robot.balance.streaming import planned_support
    from fpca_robot.demo.family import generate_clip
    from fpca_robot.retarget import retarget

    robot = load_robot("op3")
    cfg = replace(balance_config(robot), cycles=4)
    ps = PhaseSupport(robot, robot.joint_names)
    for family, index in (("walk", 0), ("shuffle", 0), ("walk", 1)):
        motion = generate_clip(family, seed=0, clip_index=index, n_cycles=1, fps=30.0)
        source = retarget(motion, robot, "ik", periodic=True)
        traj = balanced_retarget(motion, robot, source, periodic=True, config=cfg).trajectory
        planned = planned_support(robot, traj)
        goals = traj.q if traj.goal_offset is None else traj.q + traj.goal_offset
        _, weight = ps.heights(goals)  # what the live support sees: the servo goals
        n = goals.shape[0]
        mid = slice(int(0.2 * n), int(0.8 * n))
        d = np.abs(weight[mid, 0] - planned.weight[mid, 0])
        print(f"  {family}_{index:03d}: left share against the planned support: mean "
              f"{d.mean():.3f}, p90 {np.percentile(d, 90):.3f}, max {d.max():.3f} "
              f"({n} frames)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--model", type=Path, default=Path("out/robot_model.npz"))
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--support", action="store_true",
                    help="also compare the live foot loads with the planned support (slow)")
    args = ap.parse_args()
    model = _model(args.model)
    print(f"model: {model.n_components} components, {model.n_joints} joints, "
          f"{model.basis.n_basis} basis functions; load average {os.getloadavg()[0]:.1f}")
    print("(1) one frame, against the 8 ms cycle")
    _frames(model)
    print("(2) live session on emulated servos, real time")
    for how in ("plain", "stabilizer", "plain", "view"):
        print(f"    load average {os.getloadavg()[0]:.1f}")
        _session(model, args.seconds, how)
    if args.support:
        print("(3) live foot loads against the planned support of balanced walks")
        _support()


if __name__ == "__main__":
    main()
