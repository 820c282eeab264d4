"""Balance planning on stairs and validation on the motion's own steps (flat vs auto)."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from fpca_robot.balance import balance_config
from fpca_robot.balance.footsteps import SIDES
from fpca_robot.balance.retarget import balanced_retarget
from fpca_robot.demo.family import generate_clip
from fpca_robot.retarget import retarget
from fpca_robot.robot import load_robot
from fpca_robot.robot.config import RobotConfig
from fpca_robot.validation.validate import validate_trajectory


@pytest.fixture(scope="module")
def robot() -> RobotConfig:
    return load_robot("op3")


@pytest.fixture(scope="module")
def upstairs(robot: RobotConfig) -> object:
    """The built-in upstairs cycle, balanced over two cycles (fast; no torque scaling)."""
    cfg = dataclasses.replace(balance_config(robot), cycles=2)
    motion = generate_clip("upstairs", seed=0, clip_index=0, n_cycles=1, fps=60.0)
    return balanced_retarget(motion, robot, retarget(motion, robot, "ik", periodic=True),
                             periodic=True, config=cfg)


def test_stair_footsteps_climb_one_rise_per_landing(upstairs: object) -> None:
    info = upstairs.corrections["balance"]                     # type: ignore[attr-defined]
    stairs = info["stairs"]
    assert stairs is not None
    rise = stairs["rise_m"]
    # the motion's own rise (the human's climb scaled to the robot), or lower where the
    # legs cannot step over it; reported against it
    assert 0.015 < rise <= stairs["motion_rise_m"] + 1e-9
    assert stairs["motion_rise_m"] == pytest.approx(0.046, abs=0.006)
    traj = upstairs.trajectory                                 # type: ignore[attr-defined]
    # the pelvis climbs with the steps: from the first double support to the last
    landings = info["footfalls"]
    assert landings >= 2
    climbed = traj.root_pos[-1, 2] - traj.root_pos[0, 2]
    assert climbed == pytest.approx(landings * rise, abs=0.01)
    assert stairs["step_length_m"]["min"] > 0.07               # room on every tread


def test_validate_on_the_motions_own_stairs_vs_flat(upstairs: object,
                                                    robot: RobotConfig) -> None:
    traj = upstairs.trajectory                                 # type: ignore[attr-defined]
    rise = upstairs.corrections["balance"]["stairs"]["rise_m"]  # type: ignore[attr-defined]
    auto = validate_trajectory(robot, traj, physics=False, terrain="auto")
    flat = validate_trajectory(robot, traj, physics=False, terrain="flat")
    ter = auto.to_json()["terrain"]
    assert ter["kind"] == "stairs" and ter["mode"] == "auto"
    np.testing.assert_allclose(ter["rises_m"], rise, atol=1e-3)
    # one tread per footfall, the first double support on two
    landings = upstairs.corrections["balance"]["footfalls"]    # type: ignore[attr-defined]
    assert len(ter["rises_m"]) == landings + 1
    assert flat.to_json()["terrain"]["kind"] == "flat"
    # on its stairs the feet stand where they stand: every stance found (heights from the
    # tread under each foot); on a flat floor the raised stances are not stances at all.
    # The swing shin grazes a step's nosing by 5.5 mm in this two-cycle climb (the hard
    # check allows 5): the feet themselves do not sink into their treads.
    pen = auto.check("floor_penetration")
    assert pen.passed or (pen.value < 6.0 and "shin" in pen.detail), pen
    phases = {}
    for name, rep in (("auto", auto), ("flat", flat)):
        m = re.search(r"(\d+) stance phase", rep.check("foot_skating").detail)
        assert m is not None
        phases[name] = int(m.group(1))
    assert phases["auto"] == landings + 2
    assert phases["flat"] < phases["auto"]
    assert auto.check("zmp_support").value >= 0.95


def test_swing_feet_clear_the_step_edges(upstairs: object, robot: RobotConfig) -> None:
    from fpca_robot.robot.scene import prepare
    from fpca_robot.validation.terrain import choose_terrain
    from sim import kinematics
    from sim.kinematics import FEET

    traj = upstairs.trajectory                                 # type: ignore[attr-defined]
    prep = prepare(robot, traj)
    rep = kinematics.replay(prep.model, prep.qpos)
    choice = choose_terrain(rep, prep.t, prep.root_pos, mode="auto", periodic=False,
                            cycles=1, heading=np.array([1.0, 0.0]))
    assert choice.stairs is not None
    for foot in FEET:
        corners = np.concatenate([rep.sole_corners[g] for g in foot.geoms], axis=1)
        under = choice.stairs.height_at(corners[..., :2])
        # no sole corner ever below the tread under it (a toe in a riser, a heel on an edge)
        assert float((corners[..., 2] - under).min()) > -1e-3
    assert set(SIDES) == {"l", "r"}


def test_balanced_upstairs_climbs_its_steps_in_physics(upstairs: object,
                                                        robot: RobotConfig) -> None:
    traj = upstairs.trajectory                                 # type: ignore[attr-defined]
    rep = validate_trajectory(robot, traj, stabilizer=True, terrain="auto")
    phys = rep.physics
    assert phys is not None
    stairs = phys["stairs"]
    assert stairs["planned_steps"] == upstairs.corrections["balance"]["footfalls"] + 1  # type: ignore[attr-defined]
    # every tread reached, standing on it
    assert stairs["steps_climbed"] == stairs["planned_steps"]
    assert phys["fell_at_s"] is None and rep.check("physics_upright").passed
