"""Servo twin: a synthesized walk streamed at 125 Hz over the emulated bus into the physics.

Pipeline: built-in walk clips -> FPCA model fit -> walk synthesized at the mean
coefficients (4 cycles) -> retargeted to the OP3 (IK, time-scaled into the velocity limits)
-> ``hw.streamer.Streamer`` through ``hw.bus.DynamixelBus`` over ``EmulatedPortHandler``
on the bus's emulated clock (lockstep) -> ``ServoTwin``. Variants:

- ``free``: the free-floating robot on the floor, full walk;
- ``stand``: the torso welded to a stand 5 cm up (feet off the floor), full walk;
- ``in_place_A``: free-floating, the walk's joint motion about the standing pose scaled by A.

Printed per variant: joint tracking RMSE [deg] (simulated angle vs the goal last written),
the time the robot stays upright (tilt < 30 deg, pelvis > 70 % of standing), and the
simulation speed: streamed (bus) seconds per wall-clock second, against real time (ratio)
and against the peer, the same physics without the bus (``sim.playback.play``).

Run: ``python benchmarks/bench_twin.py [--amplitudes 0.1,0.15,0.2]``.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from fpca_robot.demo.family import generate_family
from fpca_robot.model.motion_model import MotionModel
from fpca_robot.model.synthesis import Synthesizer
from fpca_robot.retarget import retarget
from fpca_robot.robot import load_robot
from fpca_robot.robot.config import RobotConfig
from fpca_robot.twin.servo_twin import ServoTwin
from hw.bus import DynamixelBus
from hw.ports import EmulatedPortHandler
from hw.streamer import StreamConfig, Streamer
from hw.units import ServoGroup


def synthesized_walk(robot: RobotConfig) -> tuple[np.ndarray, np.ndarray]:
    """Times [s] (T,) and joint angles [rad] (T, J) of the retargeted synthesized walk."""
    clips = generate_family(families=("walk",), clips_per_family=6, seed=0, fps=60.0)
    model = MotionModel.fit(clips, n_components=3)
    motion = Synthesizer(model).motion(model.scores.mean(axis=0), cycles=4, fps=60.0)
    traj = retarget(motion, robot, method="ik", time_scale=True).trajectory
    return traj.t, traj.q


def stream(robot: RobotConfig, t: np.ndarray, q: np.ndarray, *, harness: bool) -> dict[str, float]:
    """Stream ``q`` into a lockstep twin; tracking, upright time and speed."""
    twin = ServoTwin(robot.joint_names, [j.id for j in robot.joints],
                     offset_rad=[j.offset_rad for j in robot.joints],
                     direction=[j.direction for j in robot.joints],
                     initial_q=robot.standing_q(), harness=harness, harness_lift_m=0.05)
    group = ServoGroup(robot.servo_specs())
    start = time.perf_counter()
    with DynamixelBus(EmulatedPortHandler(twin.bus), torque_off_on_close=False) as bus:
        streamer = Streamer(bus, group, config=StreamConfig(max_tracking_error_rad=1.0),
                            clock=twin.bus.now, sleep=twin.bus.advance, handle_signals=False)
        stats = streamer.run(t, q)
    wall = time.perf_counter() - start
    rt, tilt, height = twin.upright_series()
    up = (tilt < 30.0) & (height > 0.7 * twin.standing_height)
    upright_s = float(rt[np.argmin(up)]) if not up.all() else float(rt[-1])
    et, e = twin.tracking_errors()
    e = e[et <= upright_s]
    return {"rmse_deg": math.degrees(float(np.sqrt(np.nanmean(e ** 2)))),
            "upright_s": upright_s, "streamed_s": twin.bus.now(), "wall_s": wall,
            "x_realtime": twin.bus.now() / wall, "cycles": stats.cycles,
            "stopped": stats.stopped_reason, "overloads": len(twin.overloads)}  # type: ignore[dict-item]


def main() -> None:
    """Run the variants and print one line each."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--amplitudes", default="0.1,0.15,0.2,0.3")
    args = parser.parse_args()
    robot = load_robot("op3")
    t, q = synthesized_walk(robot)
    print(f"walk: {t[-1] - t[0]:.2f} s, {len(t)} frames")
    from sim.model import load_scene
    from sim.playback import play

    peer = play(load_scene(), t, q, robot.joint_names, stop_on_fall=False)
    print(f"peer (physics alone, sim.playback.play): {peer.realtime_factor:.1f} x real time")
    variants: list[tuple[str, np.ndarray, bool]] = [("free", q, False), ("stand", q, True)]
    for a in (float(x) for x in args.amplitudes.split(",")):
        variants.append((f"in_place_{a:g}", robot.standing_q() + a * (q - q.mean(axis=0)),
                         False))
    for name, qq, harness in variants:
        r = stream(robot, t, qq, harness=harness)
        print(f"{name:>14}: tracking RMSE {r['rmse_deg']:.2f} deg, upright "
              f"{r['upright_s']:.2f} of {r['streamed_s']:.2f} s, lockstep "
              f"{r['x_realtime']:.1f} x real time ({r['wall_s']:.2f} s wall, "
              f"{r['x_realtime'] / peer.realtime_factor:.2f} x the peer), {r['cycles']} "
              f"cycles, {r['stopped']}, {r['overloads']} overloads")


if __name__ == "__main__":
    main()
