"""Balance: planning time per second of motion, the stabilizer's cost per control cycle.

Rows:

- *plan, per second of motion*: :func:`fpca_robot.balance.walk.balance_walk` on the
  built-in walk (one cycle, repeated by ``[balance] cycles``) and, where the shared mocap
  is present, the first Bandai normal walk; the time of one plan (pace search included,
  no torque scaling) divided by the planned motion's duration, against real time (a
  budget of 1 s per s: above 1 the planner is faster than the motion it plans);
- *stabilizer, per control cycle*: one :class:`fpca_robot.balance.Stabilizer` call (IMU
  tilt and rate to the corrected goal of 20 joints), against the OP3's 8 ms cycle at
  125 Hz; and the playback's IMU and foot-load readout per cycle, which the simulator
  adds.

Run: ``python benchmarks/bench_balance.py [--repeat 15] [--json]``
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from _timing import Row, Timing, budget_row, measure, run

from fpca_robot.balance import Stabilizer, balance_config, stabilizer_gains
from fpca_robot.balance.walk import balance_walk
from fpca_robot.demo.family import generate_clip
from fpca_robot.motion.bvh import read_bvh
from fpca_robot.motion.motion import Motion
from fpca_robot.retarget import retarget
from fpca_robot.retarget.ik import robot_legs
from fpca_robot.robot import load_robot
from sim import model as sim_model
from sim import playback

MOCAP = Path(__file__).resolve().parents[1].parent / "shared" / "mocap"


def _plan_rows(repeat: int) -> list[Row]:
    robot = load_robot("op3")
    cfg = balance_config(robot)
    clips: list[tuple[str, Motion, bool]] = [
        ("built-in walk_000", generate_clip("walk", seed=0, clip_index=0, n_cycles=1,
                                            fps=30.0), True)]
    bandai = MOCAP / "bandai_dataset2" / "dataset-2_walk_normal_001.bvh"
    if bandai.is_file():
        clips.append(("Bandai walk_normal_001", read_bvh(bandai), False))
    rows = []
    for name, motion, periodic in clips:
        src = retarget(motion, robot, "ik", periodic=periodic)
        legs = robot_legs(robot, src.calibration)
        res = balance_walk(src.trajectory, robot, legs, cfg, periodic=periodic)
        seconds = res.schedule.duration
        def once(src: Any = src, legs: Any = legs, periodic: bool = periodic) -> None:
            balance_walk(src.trajectory, robot, legs, cfg, periodic=periodic)

        timing = measure(once, max(1, min(repeat, 3)), min_batch_s=0.0)
        per = Timing(timing.wall_s / seconds, timing.cpu_s / seconds)
        rows.append(budget_row(f"plan {name} ({seconds:.1f} s), per s of motion", per, 1.0))
    return rows


def _stabilizer_rows(repeat: int) -> list[Row]:
    robot = load_robot("op3")
    stab = Stabilizer(robot, stabilizer_gains(robot))
    goal = robot.standing_q()
    imu = playback.ImuSample(np.array([0.999, 0.01, 0.03, 0.0]), np.array([0.1, -0.2, 0.0]),
                             np.array([0.0, 0.0, 9.81]))
    load = np.array([20.0, 10.0])
    cycle = robot.bus.period_s
    rows = [budget_row("stabilizer, per control cycle",
                       measure(lambda: stab(0.0, imu, load, goal), repeat), cycle)]
    scene = sim_model.load_scene(robot.scene_path)
    data = mujoco.MjData(scene)
    sim_model.set_pose(scene, data, robot.standing_dict(), root_pos=(0, 0, 0.27))
    mujoco.mj_forward(scene, data)
    body = mujoco.mj_name2id(scene, mujoco.mjtObj.mjOBJ_BODY, "torso")
    feet = playback._foot_geom_ids(scene, playback.FOOT_GEOM_SETS)

    def readout() -> None:
        playback.imu_sample(scene, data, body)
        playback.foot_loads(scene, data, feet, 2)

    rows.append(budget_row("simulated IMU and foot loads, per control cycle",
                           measure(readout, repeat), cycle))
    return rows


if __name__ == "__main__":
    sys.exit(run([_stabilizer_rows, _plan_rows], __doc__.splitlines()[0]))
