"""30 s of a balanced walk, free-standing, through the servo twin with the IMU on the bus.

Walks: the built-in ``walk_000`` cycle (``--cycles`` cycles, periodic) and a synthesized
walk (an FPCA model of six built-in walk cycles, six cycles at the mean coefficients),
each retargeted with ``--balance`` and streamed ``--loops`` times in a row (walk,
stand, walk again) at 125 Hz through the real ``dynamixel_sdk`` into the free-standing
``ServoTwin`` in lockstep (emulated clock: deterministic), the stabilizer reading the
emulated OpenCR's IMU over the bus each cycle (:func:`fpca_robot.twin.walk.stream_walk`).
Each walk with the stabilizer and open loop; ``--push N`` adds a forward shove of N
newtons for 0.2 s at 3 s.

Printed per run: how the stream ended, the simulated time, how long the robot stayed up
(target: all of it, at least 30 s), the footfalls made in physics, the pelvis travel
along the heading, the IMU reads, and the speed of the whole loop: simulated seconds per
wall second (ratio against real time, 1.0).

Run: ``python benchmarks/bench_twin_walk.py [--loops 5] [--cycles 5] [--push 6] [--json F]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from typing import Any

from fpca_robot.balance import balance_config
from fpca_robot.balance.retarget import balanced_retarget
from fpca_robot.demo.family import generate_clip, generate_family
from fpca_robot.model.motion_model import MotionModel
from fpca_robot.model.synthesis import Synthesizer
from fpca_robot.retarget import retarget
from fpca_robot.robot import load_robot
from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.trajectory import Trajectory
from fpca_robot.twin.walk import Push, stream_walk


def walks(robot: RobotConfig, cycles: int) -> dict[str, Trajectory]:
    """The balanced built-in and synthesized walks."""
    cfg = dataclasses.replace(balance_config(robot), cycles=cycles)
    builtin = generate_clip("walk", seed=0, clip_index=0, n_cycles=1, fps=30.0)
    clips = generate_family(families=("walk",), clips_per_family=6, seed=0, fps=30.0)
    model = MotionModel.fit(clips, n_components=3)
    # six synthesized cycles, not one repeated: the one-cycle synthesized walk at the mean
    # coefficients is refused by the balance planner (a joint 1.40x its velocity limit)
    synth = Synthesizer(model).motion(model.scores.mean(axis=0), cycles=6, fps=30.0,
                                      name="synthesized_walk")
    return {"walk_000": balanced_retarget(builtin, robot,
                                          retarget(builtin, robot, "ik", periodic=True),
                                          periodic=True,
                                          config=cfg).trajectory,
            "synthesized_walk": balanced_retarget(synth, robot, retarget(synth, robot, "ik"),
                                                  config=cfg).trajectory}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loops", type=int, default=5)
    ap.add_argument("--cycles", type=int, default=5)
    ap.add_argument("--push", type=float, default=0.0, help="forward shove [N] at 3 s")
    ap.add_argument("--only", choices=("walk_000", "synthesized_walk"), default=None)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    robot = load_robot("op3")
    push = Push(3.0, (args.push, 0.0, 0.0)) if args.push else None
    rows: list[dict[str, Any]] = []
    for name, traj in walks(robot, args.cycles).items():
        if args.only and name != args.only:
            continue
        for stab in (True, False):
            t0 = time.perf_counter()
            r = stream_walk(robot, traj, stabilizer=stab, loops=args.loops, push=push)
            wall = time.perf_counter() - t0
            tw = r["twin"]
            row = {"walk": name, "stabilizer": stab, "stopped_reason": r["stopped_reason"],
                   "sim_s": tw["sim_time_s"], "upright_s": tw["upright_s"],
                   "fell_at_s": tw["fell_at_s"], "max_tilt_deg": tw["max_tilt_deg"],
                   "steps": tw["steps"], "distance_m": tw["distance_m"],
                   "planned_distance_m": r["planned_distance_m"],
                   "imu_reads": r["imu_reads"], "imu_failures": r["imu_failures"],
                   "cycles": r["cycles"], "limit_violations_sent": r["limit_violations_sent"],
                   "wall_s": wall, "sim_per_wall": tw["sim_time_s"] / wall}
            rows.append(row)
            print(f"{name:17s} {'stabilizer' if stab else 'open loop ':10s} "
                  f"{row['stopped_reason']:15s} sim {row['sim_s']:6.2f} s  upright "
                  f"{row['upright_s']:6.2f} s  tilt max {row['max_tilt_deg']:5.1f} deg  "
                  f"steps {row['steps']:3d}  distance {row['distance_m']:.3f} m "
                  f"(plan {row['planned_distance_m']:.3f})  imu {row['imu_reads']}/"
                  f"{row['cycles']}  wall {wall:6.1f} s  x{row['sim_per_wall']:.2f} "
                  "of real time", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)


if __name__ == "__main__":
    main()
