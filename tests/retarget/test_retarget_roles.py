"""Any naming of a skeleton retargets to the same joint angles: the roles carry the map."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from skeleton_names import CONVENTIONS, MEANINGLESS, renamed

from fpca_robot.demo.family import generate_clip
from fpca_robot.errors import ConfigError
from fpca_robot.motion.bvh import read_bvh
from fpca_robot.motion.motion import Motion
from fpca_robot.retarget import retarget
from fpca_robot.retarget.calibration import calibrate
from fpca_robot.retarget.role_map import map_in_roles, skeleton_joint_map
from fpca_robot.robot import load_robot
from fpca_robot.robot.config import RobotConfig

NAMINGS = CONVENTIONS + (MEANINGLESS,)


@pytest.fixture(scope="module")
def robot() -> RobotConfig:
    return load_robot("op3")


@pytest.fixture(scope="module")
def walk() -> Motion:
    return generate_clip("walk", seed=1, n_cycles=1)


@pytest.fixture(scope="module")
def shared(mocap_dir: Path) -> dict[str, Motion]:
    """Short pieces of a real clip of each skeleton family."""
    return {"bandai": read_bvh(mocap_dir / "bandai_dataset2" /
                               "dataset-2_walk_normal_004.bvh").slice(30, 70),
            "cmu": read_bvh(mocap_dir / "cmu_131" / "131_01.bvh").slice(300, 380)}


@pytest.fixture(scope="module")
def shared_q(robot: RobotConfig, shared: dict[str, Motion]) -> dict[str, np.ndarray]:
    """The originals' joint angles (ik, the default method)."""
    return {source: retarget(motion, robot).trajectory.q for source, motion in shared.items()}


@pytest.fixture(scope="module")
def originals(robot: RobotConfig, walk: Motion) -> dict[tuple[str, str], np.ndarray]:
    return {("builtin", m): retarget(walk, robot, m).trajectory.q for m in ("map", "ik")}


def test_every_robot_map_says_the_same_in_roles(robot: RobotConfig) -> None:
    tables = {conv: map_in_roles(robot, conv) for conv in robot.conventions}
    assert all(t is not None for t in tables.values())
    first = tables["builtin"]
    for conv, table in tables.items():
        assert table == first, conv


@pytest.mark.parametrize("naming", NAMINGS)
@pytest.mark.parametrize("method", ["map", "ik"])
def test_builtin_clip_in_any_naming_gives_the_same_angles(
        robot: RobotConfig, walk: Motion, originals: dict[tuple[str, str], np.ndarray],
        naming: str, method: str) -> None:
    q = retarget(renamed(walk, "builtin", naming), robot, method).trajectory.q
    assert np.abs(q - originals[("builtin", method)]).max() <= 1e-9


@pytest.mark.parametrize("naming", NAMINGS)
def test_shared_clips_in_any_naming_give_the_same_angles(
        robot: RobotConfig, shared: dict[str, Motion], shared_q: dict[str, np.ndarray],
        naming: str) -> None:
    for source, motion in shared.items():
        got = retarget(renamed(motion, source, naming), robot)
        assert np.abs(got.trajectory.q - shared_q[source]).max() <= 1e-9, source
        assert got.summary()["convention"] in {"pattern", "shape", "bandai", "cmu"}


def test_robot_with_one_map_drives_any_skeleton(robot: RobotConfig, walk: Motion) -> None:
    only_bandai = RobotConfig(robot.name, robot.joints, robot.bus, robot.mjcf, robot.scene,
                              robot.standing_pose, {"bandai": robot.joint_map("bandai")})
    clip = renamed(walk, "builtin", "mixamo")
    table = skeleton_joint_map(only_bandai, calibrate(clip))
    assert table["l_hip_pitch"].source == "mixamorig:LeftUpLeg"
    assert table["head_pan"].relative_to == "mixamorig:Spine2"
    q = retarget(clip, only_bandai, "map").trajectory.q
    np.testing.assert_allclose(q, retarget(walk, robot, "map").trajectory.q, atol=1e-9)


def test_robot_without_a_role_map_says_what_to_add(robot: RobotConfig, walk: Motion) -> None:
    entries = dict(robot.joint_map("builtin"))
    entries["l_knee"] = type(entries["l_knee"])(source="LeftKneeHelper")
    odd = RobotConfig(robot.name, robot.joints, robot.bus, robot.mjcf, robot.scene,
                      robot.standing_pose, {"builtin": entries})
    clip = renamed(walk, "builtin", "xsens_mvn")
    with pytest.raises(ConfigError, match=r"no joint map for this skeleton \(roles found by "
                                          r"pattern\).*add a \[map.pattern\] table"):
        skeleton_joint_map(odd, calibrate(clip))


def test_feet_ending_in_end_sites_retarget_as_with_toe_joints(
        robot: RobotConfig, walk: Motion) -> None:
    """The made toe joint stands where the toe was: the same angles as the clip whose toes
    never bend and have no tip (what an End Site foot can tell)."""
    import dataclasses

    from motion.test_roles import without_toes

    from fpca_robot.motion.roles_ends import with_toe_joints

    clip = with_toe_joints(renamed(without_toes(walk), "builtin", "perception_neuron"))
    sk = walk.skeleton
    toes = [sk.index("LeftToe"), sk.index("RightToe")]
    rot = walk.rotations.copy()
    rot[:, toes] = np.eye(3)
    flat_sk = dataclasses.replace(sk, end_sites={j: (np.zeros(3) if j in toes else e)
                                                 for j, e in sk.end_sites.items()})
    flat = Motion(flat_sk, rot, walk.translations, walk.fps, "flat")
    q = retarget(clip, robot).trajectory.q
    assert np.abs(q - retarget(flat, robot).trajectory.q).max() <= 1e-9
