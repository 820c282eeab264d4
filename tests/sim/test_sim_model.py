"""The MuJoCo model: it compiles, matches the config, stands, and reports mismatches."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from fpca_robot.robot import load_robot
from fpca_robot.robot.config import RobotConfig
from sim import model as sm
from sim.errors import ModelMismatchError, SimError


@pytest.fixture(scope="module")
def op3() -> RobotConfig:
    return load_robot("op3")


@pytest.fixture(scope="module")
def scene() -> mujoco.MjModel:
    return sm.load_scene()


def _stand(model: mujoco.MjModel, robot: RobotConfig) -> mujoco.MjData:
    data = mujoco.MjData(model)
    pose = robot.standing_dict()
    sm.set_pose(model, data, pose, root_pos=(0, 0, sm.pelvis_height_on_floor(model, pose)),
                root_quat=(1, 0, 0, 0))
    sm.set_controls(model, data, pose)
    return data


def _contact_pairs(model: mujoco.MjModel, data: mujoco.MjData) -> set[tuple[str, str]]:
    pairs = set()
    for c in data.contact[:data.ncon]:
        a, b = sorted((model.geom(c.geom1).name, model.geom(c.geom2).name))
        pairs.add((a, b))
    return pairs


def test_scene_and_robot_compile_with_the_config_joints(op3: RobotConfig,
                                                        scene: mujoco.MjModel) -> None:
    robot_only = sm.load_model(op3.mjcf_path)
    for model in (robot_only, scene):
        names = sm.hinge_joint_names(model)      # tree order; everything goes by name
        assert len(names) == 20 and set(names) == set(op3.joint_names)
        assert model.nu == 20
    root = sm.root_joint(scene)
    assert root is not None and root.name == "root" and root.qpos_adr == 0


def test_joint_ranges_and_axes_equal_the_config(op3: RobotConfig,
                                                scene: mujoco.MjModel) -> None:
    lower, upper = op3.position_limits()
    mlo, mhi = sm.joint_ranges(scene, op3.joint_names)
    np.testing.assert_array_equal(mlo, lower)
    np.testing.assert_array_equal(mhi, upper)
    sm.check_model_against_limits(scene, op3.joint_names, lower, upper,
                                  axes=[j.axis for j in op3.joints])
    sm.check_actuators(scene, op3.joint_names)


def test_actuators_are_servo_like(op3: RobotConfig, scene: mujoco.MjModel) -> None:
    lower, upper = op3.position_limits()
    for i, name in enumerate(op3.joint_names):
        act = scene.actuator(name)
        assert act.gainprm[0] == pytest.approx(21.1)
        np.testing.assert_allclose(act.forcerange, [-4.1, 4.1])
        np.testing.assert_allclose(act.ctrlrange, [lower[i], upper[i]])
        joint = scene.joint(name)
        assert joint.damping[0] == pytest.approx(1.084)
        assert joint.armature[0] == pytest.approx(0.045)
        assert joint.frictionloss[0] == pytest.approx(0.03)


def test_total_mass_is_op3_like(scene: mujoco.MjModel) -> None:
    assert 3.0 <= mujoco.mj_getTotalmass(scene) <= 3.5
    assert scene.body("torso").mass[0] == pytest.approx(1.349)


def test_zero_pose_geometry(scene: mujoco.MjModel) -> None:
    """Legs straight, pelvis 0.279 m above the soles, arms pointing sideways."""
    height = sm.pelvis_height_on_floor(scene, {})
    assert height == pytest.approx(0.2792, abs=1e-3)
    data = mujoco.MjData(scene)
    sm.set_pose(scene, data, {}, root_pos=(0, 0, height))
    for side, sign in (("l", 1), ("r", -1)):
        hand = data.site(f"{side}_hand").xpos
        shoulder = data.body(f"{side}_sho_roll_link").xpos
        assert sign * hand[1] > 0.3 and abs(hand[2] - shoulder[2]) < 0.01
        heel, toe = data.site(f"{side}_heel").xpos, data.site(f"{side}_toe").xpos
        assert toe[0] - heel[0] == pytest.approx(0.127)
        assert heel[2] == pytest.approx(0.0, abs=1e-6) and toe[2] == pytest.approx(0, abs=1e-6)
        assert sign * data.site(f"{side}_sole").xpos[1] > 0.03
    top = max(data.geom_xpos[g][2] + scene.geom_size[g][2] for g in range(scene.ngeom)
              if scene.geom(g).name == "head")
    assert top == pytest.approx(0.51, abs=0.02)


def test_soles_and_contacts_are_the_menagerie_op3s(scene: mujoco.MjModel) -> None:
    """Two sole boxes per foot, 127 x 56 and 114 x 78 mm, contact solref 0.004."""
    for side in "lr":
        long_box, wide_box = scene.geom(f"{side}_foot"), scene.geom(f"{side}_foot_wide")
        assert 2000 * long_box.size[:2] == pytest.approx([127.0, 56.0])
        assert 2000 * wide_box.size[:2] == pytest.approx([114.0, 78.0])
        for g in (long_box, wide_box):
            assert g.solref[0] == pytest.approx(0.004)
            assert g.priority[0] > scene.geom("floor").priority[0]
        bottoms = {long_box.pos[2] - long_box.size[2], wide_box.pos[2] - wide_box.size[2]}
        assert max(bottoms) - min(bottoms) < 1e-9


@pytest.mark.parametrize("joint, angle, site, axis, direction", [
    ("r_hip_pitch", 0.3, "r_sole", 0, +1),    # positive = flexion: foot forward
    ("l_hip_pitch", -0.3, "l_sole", 0, +1),   # mirrored raw sign
    ("r_hip_roll", 0.3, "r_sole", 1, -1),     # right leg out to the right
    ("l_hip_roll", -0.3, "l_sole", 1, +1),
    ("r_sho_roll", -1.2, "r_hand", 2, -1),    # right arm down
    ("l_sho_roll", 1.2, "l_hand", 2, -1),     # left arm down
    ("head_pan", 0.5, "head", 1, +1),         # look left
])
def test_raw_joint_directions(scene: mujoco.MjModel, joint: str, angle: float, site: str,
                              axis: int, direction: int) -> None:
    data = mujoco.MjData(scene)
    sm.set_pose(scene, data, {}, root_pos=(0, 0, 0.3))
    before = (data.site(site).xpos if site != "head" else data.geom("eyes").xpos).copy()
    sm.set_pose(scene, data, {joint: angle})
    after = data.site(site).xpos if site != "head" else data.geom("eyes").xpos
    assert direction * (after[axis] - before[axis]) > 0.01


def test_knee_flexion_signs_match_the_limits(scene: mujoco.MjModel) -> None:
    """Flexion (foot moving back) is the side of the range that reaches -/+2.199 rad."""
    for joint, q in (("r_knee", -1.0), ("l_knee", 1.0)):
        data = mujoco.MjData(scene)
        sm.set_pose(scene, data, {}, root_pos=(0, 0, 0.3))
        sole = data.site(joint[0] + "_sole").xpos.copy()
        sm.set_pose(scene, data, {joint: q})
        assert data.site(joint[0] + "_sole").xpos[0] < sole[0] - 0.05


def test_feet_touch_the_floor_in_the_standing_pose(op3: RobotConfig,
                                                   scene: mujoco.MjModel) -> None:
    data = _stand(scene, op3)
    assert _contact_pairs(scene, data) == {("floor", g) for g in sm.SOLE_GEOMS}
    for geom in sm.SOLE_GEOMS:
        assert sm.geom_bottom_z(scene, data, geom) == pytest.approx(0.0, abs=1e-9)
    dist = [c.dist for c in data.contact[:data.ncon]]
    assert max(abs(d) for d in dist) < 1e-6
    assert 0.24 < data.qpos[2] < 0.279


def test_robot_stands_for_5_s_without_warnings(op3: RobotConfig,
                                               scene: mujoco.MjModel) -> None:
    data = _stand(scene, op3)
    z0 = float(data.qpos[2])
    heights, tilts = [], []
    for _ in range(int(5.0 / scene.opt.timestep)):
        mujoco.mj_step(scene, data)
        heights.append(float(data.qpos[2]))
        tilts.append(float(np.degrees(np.arccos(data.body("torso").xmat[8]))))
    assert sm.warning_counts(data) == {}
    assert min(heights) > z0 - 0.01, "pelvis sank"
    assert max(tilts) < 8.0, "torso tipped"
    assert np.linalg.norm(data.qpos[:2]) < 0.02, "robot slid or walked away"
    q = data.qpos[sm.qpos_indices(scene, op3.joint_names)]
    assert np.max(np.abs(q - op3.standing_q())) < 0.06
    assert {("floor", "l_foot"), ("floor", "r_foot")} <= _contact_pairs(scene, data)


@pytest.mark.parametrize("dof", [0, 1])
def test_standing_robot_recovers_from_a_push(op3: RobotConfig, scene: mujoco.MjModel,
                                             dof: int) -> None:
    data = _stand(scene, op3)
    z0 = float(data.qpos[2])
    for _ in range(250):
        mujoco.mj_step(scene, data)
    data.qvel[dof] = 0.2          # a 0.2 m/s shove of the torso, forward or sideways
    lowest = z0
    for _ in range(1500):
        mujoco.mj_step(scene, data)
        lowest = min(lowest, float(data.qpos[2]))
    assert lowest > z0 - 0.01
    assert np.degrees(np.arccos(data.body("torso").xmat[8])) < 8.0
    assert sm.warning_counts(data) == {}


def test_dropped_robot_steps_without_warnings(scene: mujoco.MjModel) -> None:
    data = mujoco.MjData(scene)
    for _ in range(500):
        mujoco.mj_step(scene, data)
    assert sm.warning_counts(data) == {}
    assert np.all(np.isfinite(data.qpos))


def test_warning_counts_report_a_bad_state(scene: mujoco.MjModel) -> None:
    data = mujoco.MjData(scene)
    data.qvel[0] = np.nan
    mujoco.mj_step(scene, data)
    assert "mjWARN_BADQVEL" in sm.warning_counts(data)


def _mismatching_mjcf(tmp_path: Path) -> Path:
    text = sm.ROBOT_XML.read_text()
    text = text.replace('name="r_knee" axis="0 -1 0"', 'name="r_knee2" axis="0 -1 0"')
    text = text.replace('joint="r_knee"', 'joint="r_knee2"')
    text = text.replace('name="l_hip_roll" axis="-1 0 0" range="-0.942 0.942"',
                        'name="l_hip_roll" axis="-1 0 0" range="-0.9 0.942"')
    path = tmp_path / "robot.xml"
    path.write_text(text)
    return path


def test_mismatching_mjcf_is_reported_by_name(op3: RobotConfig, tmp_path: Path) -> None:
    model = sm.load_model(_mismatching_mjcf(tmp_path))
    lower, upper = op3.position_limits()
    with pytest.raises(ModelMismatchError) as info:
        sm.check_model_against_limits(model, op3.joint_names, lower, upper, label="test.xml")
    message = str(info.value)
    assert "\n" not in message and message.startswith("test.xml")
    assert "joints missing from the model: r_knee;" in message
    assert "extra joints in the model: r_knee2" in message
    assert "joint l_hip_roll range [-0.9, 0.942] in the model, expected [-0.942, 0.942]" \
        in message


def test_axis_and_unlimited_mismatches(op3: RobotConfig, scene: mujoco.MjModel) -> None:
    lower, upper = op3.position_limits()
    axes = np.array([j.axis for j in op3.joints])
    axes[0] = -axes[0]
    with pytest.raises(ModelMismatchError, match=r"joint r_sho_pitch axis \[0.0, -1.0, 0.0\]"):
        sm.check_model_against_limits(scene, op3.joint_names, lower, upper, axes=axes)
    spec = mujoco.MjSpec.from_file(str(sm.ROBOT_XML))
    spec.joint("head_pan").limited = mujoco.mjtLimited.mjLIMITED_FALSE
    with pytest.raises(ModelMismatchError, match="joint head_pan has no range"):
        sm.check_model_against_limits(spec.compile(), op3.joint_names, lower, upper)
    with pytest.raises(ValueError, match="one bound per joint"):
        sm.check_model_against_limits(scene, op3.joint_names, lower[:3], upper)


def test_unknown_names_and_bad_values(scene: mujoco.MjModel) -> None:
    data = mujoco.MjData(scene)
    with pytest.raises(ModelMismatchError, match="joints not in the model: knee"):
        sm.set_pose(scene, data, {"knee": 0.1})
    with pytest.raises(ModelMismatchError, match="knee"):
        sm.qpos_indices(scene, ["r_knee", "knee"])
    with pytest.raises(SimError, match="not finite"):
        sm.set_pose(scene, data, {"r_knee": float("nan")})
    with pytest.raises(SimError, match="not a rotation"):
        sm.set_pose(scene, data, root_quat=(0, 0, 0, 0))
    with pytest.raises(ModelMismatchError, match="geom 'nope'"):
        sm.geom_bottom_z(scene, data, "nope")


def test_set_pose_by_name_and_root(scene: mujoco.MjModel) -> None:
    data = mujoco.MjData(scene)
    sm.set_pose(scene, data, {"l_knee": 0.4, "head_pan": -0.2}, root_pos=(0.1, 0.2, 0.3),
                root_quat=(2, 0, 0, 0))
    addr = sm.joint_addresses(scene, ["l_knee", "head_pan"])
    assert data.qpos[addr["l_knee"].qpos_adr] == 0.4
    assert data.qpos[addr["head_pan"].qpos_adr] == -0.2
    np.testing.assert_allclose(data.qpos[:7], [0.1, 0.2, 0.3, 1, 0, 0, 0])
    np.testing.assert_allclose(data.body("torso").xpos, [0.1, 0.2, 0.3])
    assert scene.actuator(addr["l_knee"].actuator_id).name == "l_knee"


def test_load_errors_are_one_line(tmp_path: Path) -> None:
    with pytest.raises(SimError, match="not found"):
        sm.load_model(tmp_path / "none.xml")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body><joint type='hinge' range='1'/></body>"
                   "</worldbody></mujoco>")
    with pytest.raises(SimError) as info:
        sm.load_model(bad)
    assert str(bad) in str(info.value) and "\n" not in str(info.value)
