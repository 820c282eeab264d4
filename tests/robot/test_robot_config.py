"""The robot description: loading configs/op3.toml, validation errors, the template."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fpca_robot.errors import ConfigError
from fpca_robot.robot import load_robot
from fpca_robot.robot.config import SERVO_MODELS, BusSpec, JointSpec, MapEntry, RobotConfig
from fpca_robot.robot.config_toml import CONFIG_DIR, resolve_resource

OP3_TOML = CONFIG_DIR / "op3.toml"
TEMPLATE_TOML = CONFIG_DIR / "template.toml"

# facts.md joint table: name -> (id, axis, min, max)
FACTS = {
    "r_sho_pitch": (1, (0, -1, 0), -1.571, 1.571), "l_sho_pitch": (2, (0, 1, 0), -1.571, 1.571),
    "r_sho_roll": (3, (-1, 0, 0), -1.571, 0.942), "l_sho_roll": (4, (-1, 0, 0), -0.942, 1.571),
    "r_el": (5, (1, 0, 0), -1.571, 1.571), "l_el": (6, (1, 0, 0), -1.571, 1.571),
    "r_hip_yaw": (7, (0, 0, -1), -1.414, 1.414), "l_hip_yaw": (8, (0, 0, -1), -1.414, 1.414),
    "r_hip_roll": (9, (-1, 0, 0), -0.942, 0.942), "l_hip_roll": (10, (-1, 0, 0), -0.942, 0.942),
    "r_hip_pitch": (11, (0, -1, 0), -1.257, 1.257),
    "l_hip_pitch": (12, (0, 1, 0), -1.257, 1.257),
    "r_knee": (13, (0, -1, 0), -2.199, 0.314), "l_knee": (14, (0, 1, 0), -0.314, 2.199),
    "r_ank_pitch": (15, (0, 1, 0), -1.414, 1.414),
    "l_ank_pitch": (16, (0, -1, 0), -1.414, 1.414),
    "r_ank_roll": (17, (1, 0, 0), -1.414, 1.414), "l_ank_roll": (18, (1, 0, 0), -1.414, 1.414),
    "head_pan": (19, (0, 0, 1), -1.571, 1.571), "head_tilt": (20, (0, -1, 0), -1.571, 1.571),
}
BUILTIN_JOINTS = ("Hips Spine Chest Neck Head LeftShoulder LeftArm LeftForeArm LeftHand "
                  "RightShoulder RightArm RightForeArm RightHand LeftUpLeg LeftLeg LeftFoot "
                  "LeftToe RightUpLeg RightLeg RightFoot RightToe").split()


@pytest.fixture(scope="module")
def op3() -> RobotConfig:
    return load_robot("op3")


def _variant(tmp_path: Path, old: str, new: str, source: Path = OP3_TOML) -> Path:
    text = source.read_text()
    assert text.count(old) >= 1, f"{old!r} not in {source}"
    path = tmp_path / "robot.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def _error(path: Path) -> str:
    with pytest.raises(ConfigError) as info:
        load_robot(path)
    message = str(info.value)
    assert "\n" not in message
    assert str(path) in message
    return message


# --- the default robot -------------------------------------------------------------------

def test_op3_joints_match_the_facts(op3: RobotConfig) -> None:
    assert op3.name == "op3"
    assert op3.joint_names == tuple(FACTS)
    for joint in op3.joints:
        servo_id, axis, lo, hi = FACTS[joint.name]
        assert (joint.id, joint.axis, joint.min_rad, joint.max_rad) == (servo_id, axis, lo, hi)
        assert joint.model == "XM430-W350" and joint.direction == 1 and joint.offset_rad == 0
    lower, upper = op3.position_limits()
    assert lower.shape == upper.shape == (20,)
    np.testing.assert_array_equal(lower, [FACTS[n][2] for n in FACTS])
    np.testing.assert_array_equal(upper, [FACTS[n][3] for n in FACTS])


def test_op3_velocity_and_torque_limits_come_from_the_servo_with_a_margin(
        op3: RobotConfig) -> None:
    no_load = 46.0 * 2 * math.pi / 60.0
    np.testing.assert_allclose(op3.velocity_limits(), np.full(20, 0.8 * no_load))
    np.testing.assert_allclose(op3.torque_limits(), np.full(20, 0.8 * 4.1))
    assert op3.velocity_margin == op3.torque_margin == 0.8
    assert SERVO_MODELS["XM430-W350"].model_number == 1020


def test_op3_bus_and_files(op3: RobotConfig) -> None:
    assert op3.bus == BusSpec(port="/dev/ttyUSB0", baudrate=2_000_000, protocol=2.0,
                              return_delay_us=0, rate_hz=125.0)
    assert op3.bus.period_s == pytest.approx(0.008)
    assert op3.mjcf_path.name == "robot.xml" and op3.mjcf_path.is_file()
    assert op3.scene_path is not None and op3.scene_path.name == "scene.xml"
    assert op3.mjcf_path.parent.name == "sim"
    assert op3.source == OP3_TOML


def test_op3_standing_pose_bends_the_knees_within_limits(op3: RobotConfig) -> None:
    q = op3.standing_q()
    lower, upper = op3.position_limits()
    assert q.shape == (20,) and np.all(q >= lower) and np.all(q <= upper)
    stand = op3.standing_dict()
    assert stand["r_knee"] < -0.1 and stand["l_knee"] > 0.1      # flexion, mirrored signs
    assert stand["r_hip_pitch"] == -stand["l_hip_pitch"]


def test_values_are_frozen(op3: RobotConfig) -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        op3.joints[0].min_rad = 0.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        op3.joint_maps["bandai"]["r_knee"] = MapEntry("x")  # type: ignore[index]


def test_index_and_unknown_joint(op3: RobotConfig) -> None:
    assert op3.index("r_knee") == 12
    assert op3.joint("l_knee").id == 14
    with pytest.raises(ConfigError, match="no joint 'knee'.*r_sho_pitch"):
        op3.index("knee")


def test_servo_specs_are_hw_servo_specs(op3: RobotConfig) -> None:
    from hw.units import ServoSpec

    specs = op3.servo_specs()
    assert [s.name for s in specs] == list(op3.joint_names)
    assert all(isinstance(s, ServoSpec) for s in specs)
    knee = specs[op3.index("r_knee")]
    assert (knee.servo_id, knee.min_rad, knee.max_rad) == (13, -2.199, 0.314)
    assert knee.max_velocity_rad_s == pytest.approx(op3.velocity_limits()[12])
    assert knee.ticks_to_rad(knee.rad_to_ticks_float(-0.7)) == pytest.approx(-0.7)


# --- the joint maps ----------------------------------------------------------------------

def test_every_convention_maps_every_joint(op3: RobotConfig) -> None:
    assert set(op3.conventions) == {"builtin", "bandai", "cmu"}
    for convention in op3.conventions:
        assert set(op3.joint_map(convention)) == set(op3.joint_names)


def test_map_signs_follow_the_joint_axes(op3: RobotConfig) -> None:
    """sign = the joint axis' component along the human axis (robot X=human Z, Y=X, Z=Y)."""
    human_to_robot = {"x": 1, "y": 2, "z": 0}
    for convention in op3.conventions:
        for name, entry in op3.joint_map(convention).items():
            if name.endswith("_el"):
                continue     # driven by elbow flexion about x, see the config
            axis = op3.joint(name).axis
            assert abs(axis[human_to_robot[entry.axis]]) == 1.0, (convention, name)
            assert entry.sign == axis[human_to_robot[entry.axis]], (convention, name)


def test_map_mirrors_left_and_right(op3: RobotConfig) -> None:
    for convention in op3.conventions:
        entries = op3.joint_map(convention)
        for name in op3.joint_names:
            if not name.startswith("r_"):
                continue
            right, left = entries[name], entries["l_" + name[2:]]
            assert right.axis == left.axis and right.source != left.source
            assert right.neutral == -left.neutral
            same_axis = op3.joint(name).axis == op3.joint("l_" + name[2:]).axis
            # Same axis both sides (roll, yaw): the same human motion mirrored about the
            # sagittal plane flips the angle, so the raw signs agree; mirrored axes
            # (pitch, knee) flip the raw sign.
            assert (right.sign == left.sign) == same_axis or name == "r_el", name


def test_shoulder_rolls_put_the_arms_down_at_the_human_neutral(op3: RobotConfig) -> None:
    entries = op3.joint_map("bandai")
    assert entries["r_sho_roll"].neutral == pytest.approx(-math.pi / 2, abs=1e-3)
    assert entries["l_sho_roll"].neutral == pytest.approx(math.pi / 2, abs=1e-3)


def _bvh_hierarchy(path: Path) -> dict[str, str | None]:
    """{joint: parent} from a BVH file's HIERARCHY section."""
    parents: dict[str, str | None] = {}
    stack: list[str | None] = []
    pending: str | None = None
    for line in path.read_text().splitlines():
        words = line.split()
        if not words:
            continue
        if words[0] == "MOTION":
            break
        if words[0] in ("ROOT", "JOINT"):
            pending = words[1]
            parents[pending] = stack[-1] if stack else None
        elif words[0] == "End":
            pending = None
        elif words[0] == "{":
            stack.append(pending)
        elif words[0] == "}":
            stack.pop()
    return parents


def _ancestors(parents: dict[str, str | None], joint: str) -> list[str]:
    out = []
    parent = parents[joint]
    while parent is not None:
        out.append(parent)
        parent = parents[parent]
    return out


@pytest.mark.parametrize("convention, folder, pattern",
                         [("bandai", "bandai_dataset2", "*walk_normal_001.bvh"),
                          ("cmu", "cmu_131", "131_01.bvh")])
def test_map_joints_exist_in_the_real_files(op3: RobotConfig, mocap_dir: Path,
                                            convention: str, folder: str,
                                            pattern: str) -> None:
    files = sorted((mocap_dir / folder).glob(pattern))
    if not files:
        pytest.skip(f"no {pattern} in {mocap_dir / folder}")
    parents = _bvh_hierarchy(files[0])
    for name, entry in op3.joint_map(convention).items():
        assert entry.source in parents, (name, entry.source)
        if entry.relative_to is not None:
            assert entry.relative_to in _ancestors(parents, entry.source), name


def test_builtin_map_uses_the_builtin_skeleton_names(op3: RobotConfig) -> None:
    for entry in op3.joint_map("builtin").values():
        assert entry.source in BUILTIN_JOINTS
        assert entry.relative_to in (None, *BUILTIN_JOINTS)


def test_missing_convention_lists_the_maps(op3: RobotConfig) -> None:
    with pytest.raises(ConfigError, match=r"no joint map for convention 'mixamo'.*bandai.*"
                                          r"\[map\.mixamo\]"):
        op3.joint_map("mixamo")


# --- bad input: each names the file, the table and the key -------------------------------

@pytest.mark.parametrize("old, new, table, key, detail", [
    ("[joints.r_knee]\nid = 13\n", "[joints.r_knee]\nid = 13\nspeed = 3\n", "joints.r_knee",
     "speed", "unknown key"),
    ("[joints.l_knee]\nid = 14\nmodel = \"XM430-W350\"\naxis = [0, 1, 0]\ndirection = 1\n"
     "offset_rad = 0.0\nmin_rad = -0.314\n",
     "[joints.l_knee]\nid = 14\nmodel = \"XM430-W350\"\naxis = [0, 1, 0]\ndirection = 1\n"
     "offset_rad = 0.0\n", "joints.l_knee", "min_rad", "missing key"),
    ("min_rad = -2.199\nmax_rad = 0.314", "min_rad = 0.314\nmax_rad = -2.199", "joints.r_knee",
     "min_rad", "not below max_rad"),
    ("id = 14\n", "id = 13\n", "joints.l_knee", "id", "already the id of joint r_knee"),
    ("r_knee = -0.70", "r_knee = 0.70", "standing_pose", "r_knee", "outside"),
    ("[joints.head_tilt]\nid = 20\nmodel = \"XM430-W350\"",
     "[joints.head_tilt]\nid = 20\nmodel = \"XM999\"", "joints.head_tilt", "model",
     "unknown servo model 'XM999'"),
    ("r_knee = -0.70", "r_kne = -0.70", "standing_pose", "r_kne", "unknown key"),
    ("baudrate = 2_000_000", "baudrate = 1_234_567", "bus", "baudrate", "is not one of"),
    ("protocol = 2.0", "protocol = 1.0", "bus", "protocol", "only 2.0"),
    ("velocity_margin = 0.8", "velocity_margin = 1.5", "limits", "velocity_margin",
     "fraction"),
    ("[joints.r_el]\nid = 5\n", "[joints.r_el]\nid = 5\nmax_velocity_rad_s = 9.0\n",
     "joints.r_el", "max_velocity_rad_s", "exceeds the XM430-W350 no-load speed"),
    ("id = 7\n", "id = 300\n", "joints.r_hip_yaw", "id", "not a Dynamixel ID"),
    ("axis = [0, 0, 1]", "axis = [0, 0]", "joints.head_pan", "axis", "3 numbers"),
    ("direction = 1\noffset_rad = 0.0\nmin_rad = -1.571\nmax_rad = 0.942",
     "direction = 2\noffset_rad = 0.0\nmin_rad = -1.571\nmax_rad = 0.942",
     "joints.r_sho_roll", "direction", "+1 or -1"),
    ('mjcf = "package://sim/robot.xml"', 'mjcf = "package://sim/nothere.xml"', "robot",
     "mjcf", "not found"),
    ('mjcf = "package://sim/robot.xml"', 'mjcf = "package://no_such_pkg/robot.xml"', "robot",
     "mjcf", "no installed package"),
    ('[map.cmu]\nr_sho_pitch = { source = "RightShoulder", relative_to = "Chest2", axis = "x"',
     '[map.cmu]\nr_sho_pitch = { source = "RightShoulder", relative_to = "Chest2", axis = "w"',
     "map.cmu.r_sho_pitch", "axis", "\"x\", \"y\" or \"z\""),
    ('r_knee = { source = "RightKnee", axis = "x", sign = -1 }',
     'r_kneee = { source = "RightKnee", axis = "x", sign = -1 }', "map.cmu", "r_kneee",
     "unknown key"),
    ('l_sho_roll = { source = "LeftShoulder", relative_to = "Chest2", axis = "z", sign = -1, '
     'neutral = 1.5708 }',
     'l_sho_roll = { source = "LeftShoulder", relative_to = "Chest2", axis = "z", sign = -1, '
     'neutral = -1.5708 }', "map.cmu.l_sho_roll", "neutral", "outside"),
    ('head_tilt = { source = "Head", relative_to = "Chest2", axis = "x", sign = -1 }',
     'head_tilt = { relative_to = "Chest2", axis = "x", sign = -1 }', "map.cmu.head_tilt",
     "source", "missing key"),
    ('head_pan = { source = "Head", relative_to = "Chest2", axis = "y", sign = 1 }',
     'head_pan = { source = "Head", relative_to = "Chest2", axis = "y", sign = 1, scale = 0 }',
     "map.cmu.head_pan", "scale", "must be positive"),
    ("[robot]\n", "[robots]\nname = 1\n[robot]\n", "top level", "robots", "unknown key"),
])
def test_bad_config_names_file_table_and_key(tmp_path: Path, old: str, new: str, table: str,
                                             key: str, detail: str) -> None:
    message = _error(_variant(tmp_path, old, new))
    assert f"[{table}] {key}:" in message
    assert detail in message


def test_missing_required_table(tmp_path: Path) -> None:
    path = tmp_path / "robot.toml"
    path.write_text('[joints.a]\nid = 1\nmodel = "XM430-W350"\naxis = [0, 1, 0]\n'
                    "min_rad = -1\nmax_rad = 1\n")
    assert "[top level] robot: missing key" in _error(path)


def test_duplicate_joint_name_is_a_toml_error_naming_the_file(tmp_path: Path) -> None:
    text = OP3_TOML.read_text()
    head_tilt = text[text.index("[joints.head_tilt]"):text.index("# ----", text.index(
        "[joints.head_tilt]"))]
    path = tmp_path / "robot.toml"
    path.write_text(text + "\n" + head_tilt.replace("id = 20", "id = 21"))
    message = _error(path)
    assert "invalid TOML" in message and "head_tilt" in message


def test_invalid_toml_names_the_file_and_line(tmp_path: Path) -> None:
    message = _error(_variant(tmp_path, "id = 13\n", "id = = 13\n"))
    assert "invalid TOML" in message and re.search(r"line \d+", message)


def test_unknown_robot_name_lists_the_known_ones() -> None:
    with pytest.raises(ConfigError, match=r"robot config 'op4' not found.*op3"):
        load_robot("op4")


def test_relative_mjcf_path_resolves_against_the_config(tmp_path: Path) -> None:
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "r.xml").write_text("<mujoco/>")
    path = _variant(tmp_path, 'mjcf = "package://sim/robot.xml"', 'mjcf = "models/r.xml"')
    assert load_robot(path).mjcf_path == (tmp_path / "models" / "r.xml").resolve()
    assert resolve_resource("package://sim/scene.xml", tmp_path).name == "scene.xml"


# --- value objects validate on construction ----------------------------------------------

def _joint(**kw: Any) -> JointSpec:
    base: dict[str, Any] = dict(name="j", id=1, model="XM430-W350", axis=(0, 2, 0),
                                   direction=1, offset_rad=0.0, min_rad=-1.0, max_rad=1.0,
                                   max_velocity_rad_s=3.0, max_torque_nm=3.0)
    base.update(kw)
    return JointSpec(**base)


def test_jointspec_normalises_the_axis_and_rejects_bad_fields() -> None:
    assert _joint().axis == (0.0, 1.0, 0.0)
    cases: list[tuple[dict[str, Any], str]] = [
        ({"min_rad": 2.0}, "below max_rad"), ({"id": 253}, "id 253"),
        ({"direction": 0}, "+1 or -1"), ({"axis": (0, 0, 0)}, "non-zero"),
        ({"max_velocity_rad_s": 0.0}, "positive"), ({"offset_rad": math.nan}, "finite")]
    for kw, text in cases:
        with pytest.raises(ConfigError, match=re.escape(text)):
            _joint(**kw)


def test_robotconfig_rejects_duplicates_and_bad_poses(op3: RobotConfig) -> None:
    a, b = _joint(name="a", id=1), _joint(name="b", id=2)
    with pytest.raises(ConfigError, match="duplicate joint name 'a'"):
        RobotConfig("r", (a, _joint(name="a", id=2)), BusSpec(), op3.mjcf_path)
    with pytest.raises(ConfigError, match="duplicate joint id 1"):
        RobotConfig("r", (a, _joint(name="b", id=1)), BusSpec(), op3.mjcf_path)
    with pytest.raises(ConfigError, match="standing angle 1.5 rad is outside"):
        RobotConfig("r", (a, b), BusSpec(), op3.mjcf_path, standing_pose=(0.0, 1.5))
    with pytest.raises(ConfigError, match="unknown servo model 'Z'"):
        RobotConfig("r", (a, _joint(name="b", id=2, model="Z")), BusSpec(), op3.mjcf_path)
    with pytest.raises(ConfigError, match="'c' is not a joint"):
        RobotConfig("r", (a, b), BusSpec(), op3.mjcf_path,
                    joint_maps={"cmu": {"c": MapEntry("LeftKnee")}})
    with pytest.raises(ConfigError, match="baudrate 5"):
        BusSpec(baudrate=5)
    with pytest.raises(ConfigError, match="axis 'q'"):
        MapEntry("LeftKnee", axis="q")


# --- the template ------------------------------------------------------------------------

def test_template_parses_and_documents_a_second_servo_model() -> None:
    robot = load_robot(TEMPLATE_TOML, require_mjcf=False)
    assert robot.joint_names == ("shoulder", "elbow")
    assert robot.joint("elbow").model == "XM430-W350-14V8"
    assert robot.velocity_limits()[1] == 5.0
    assert robot.torque_limits()[1] == pytest.approx(0.8 * 4.8)
    assert robot.standing_dict() == {"shoulder": 0.0, "elbow": 0.3}
    assert robot.joint_map("builtin")["elbow"].source == "RightForeArm"


def test_template_needs_its_mjcf() -> None:
    with pytest.raises(ConfigError, match=r"template.toml: \[robot\] mjcf: file .* not found"):
        load_robot("template")


# --- one source of servo facts --------------------------------------------------------------

def test_config_servo_figures_are_hw_tables() -> None:
    """Every built-in servo model's figures are those of hw's control tables."""
    from hw.control_table import MODELS, model_spec

    robot = load_robot("op3")
    assert set(robot.servo_models) >= set(MODELS)
    for joint in robot.joints:
        spec = model_spec(robot.servo_models[joint.model].model_number)
        figures = robot.servo_models[joint.model]
        assert spec.name == joint.model
        assert figures.stall_torque_nm == spec.stall_torque_nm
        assert figures.no_load_speed_rad_s == spec.no_load_speed_rad_s
        assert joint.max_velocity_rad_s <= spec.no_load_speed_rad_s
        assert joint.max_torque_nm <= spec.stall_torque_nm


def test_a_servo_without_a_control_table_is_refused(tmp_path: Path) -> None:
    text = TEMPLATE_TOML.read_text().replace("model_number = 1020", "model_number = 350")
    path = tmp_path / "xl320.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"servo_models\.XM430-W350-14V8\]: servo model "
                       r"XM430-W350-14V8 has model number 350, which has no control table"):
        load_robot(path, require_mjcf=False)
    for name in ("XL-320", "XL330-M288"):
        text = TEMPLATE_TOML.read_text()
        assert 'model = "XM430-W350" ' in text
        path.write_text(text.replace('model = "XM430-W350" ', f'model = "{name}" ', 1))
        with pytest.raises(ConfigError, match=f"'{name}'|{name}"):
            load_robot(path, require_mjcf=False)
