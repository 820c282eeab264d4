"""A walk that falls through the servo twin stops as ``fallen``, torque off, at the fall."""

from __future__ import annotations

import pytest

from fpca_robot.balance import stabilizer_gains
from fpca_robot.demo.family import generate_clip
from fpca_robot.retarget import retarget
from fpca_robot.robot import load_robot
from fpca_robot.twin.walk import stream_walk


def test_an_unbalanced_walk_open_loop_ends_fallen_not_completed() -> None:
    """The built-in walk retargeted by foot IK alone (no ``--balance``) tips the free robot
    over about 1.5 s after the safe start; the IMU read over the bus sees it."""
    robot = load_robot("op3")
    limit = stabilizer_gains(robot).fall_tilt_deg
    assert limit == 45.0
    motion = generate_clip("walk", seed=0, clip_index=0, n_cycles=2, fps=30.0)
    traj = retarget(motion, robot, "ik", time_scale=True).trajectory
    r = stream_walk(robot, traj, stabilizer=False, imu=True)
    assert r["stopped_reason"] == "fallen", (r["stopped_reason"], r["stop_detail"])
    assert r["final_torque"] == "off"
    assert f"exceeds the {limit:g} deg limit" in r["stop_detail"]
    assert "torso tilt" in r["stop_detail"] and "ID 200" in r["stop_detail"]
    assert r["max_tilt_deg"] > limit
    tw = r["twin"]
    assert tw["fell"]
    # the stream stopped as the robot went over, not at the end of the walk
    assert tw["sim_time_s"] < traj.duration
    assert tw["fell_at_s"] == pytest.approx(tw["sim_time_s"], abs=0.05)
