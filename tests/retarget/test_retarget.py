"""Retargeting: calibration, the map and ik methods, limits, the retarget command."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fpca_robot.demo.skeleton import builtin_skeleton
from fpca_robot.errors import RetargetError
from fpca_robot.motion.bvh import read_bvh, write_bvh
from fpca_robot.motion.motion import Motion, Skeleton
from fpca_robot.motion.rotations import axis_rotation, quat_to_matrix
from fpca_robot.retarget import joint_limits, retarget
from fpca_robot.retarget.calibration import calibrate
from fpca_robot.retarget.ik import foot_errors, foot_targets, load_fixed_base, robot_legs, solve_ik
from fpca_robot.retarget.limits import JointLimits, apply_limits, velocity_ratio
from fpca_robot.retarget.mapping import map_angles
from fpca_robot.robot import load_robot
from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.trajectory import Trajectory, load_trajectory
from sim.errors import ModelMismatchError

TOL = 1e-9


@pytest.fixture(scope="module")
def robot() -> RobotConfig:
    return load_robot("op3")


@pytest.fixture(scope="module")
def walk(bandai_dir: Path) -> Motion:
    return read_bvh(bandai_dir / "dataset-2_walk_normal_001.bvh")


def _within_limits(traj: Trajectory, robot: RobotConfig) -> None:
    lo, hi = robot.position_limits()
    assert np.all(np.isfinite(traj.q))
    assert np.all(traj.q >= lo - TOL) and np.all(traj.q <= hi + TOL)
    if traj.n_frames > 1:
        assert velocity_ratio(traj.q, traj.fps, robot.velocity_limits()).max() <= 1.0 + 1e-9


# --------------------------------------------------------------------------- real clips

def test_every_clip_retargets_with_both_methods(mocap_dir: Path, robot: RobotConfig) -> None:
    clips = sorted(mocap_dir.glob("*/*.bvh"))
    assert len(clips) >= 49
    for path in clips:
        motion = read_bvh(path)
        result = retarget(motion, robot, "map")
        assert result.trajectory.n_frames == motion.n_frames
        _within_limits(result.trajectory, robot)
        short = motion.slice(0, min(40, motion.n_frames))
        ik = retarget(short, robot, "ik", calib=result.calibration)
        _within_limits(ik.trajectory, robot)
        assert ik.trajectory.root_pos is not None and ik.trajectory.root_quat is not None
        assert np.all(np.isfinite(ik.foot_errors_m))


@pytest.mark.parametrize("clip", ["bandai_dataset2/dataset-2_walk_normal_002.bvh",
                                  "cmu_131/131_02.bvh"])
def test_full_clip_ik(mocap_dir: Path, robot: RobotConfig, clip: str) -> None:
    motion = read_bvh(mocap_dir / clip)
    result = retarget(motion, robot, "ik")
    _within_limits(result.trajectory, robot)
    assert result.trajectory.n_frames == motion.n_frames
    summary = result.summary()
    assert summary["frames"] == motion.n_frames
    assert set(summary["limited_samples"]) == set(robot.joint_names)


def test_ik_follows_the_feet_on_a_bandai_walk(walk: Motion, robot: RobotConfig) -> None:
    slow = retarget(walk, robot, "ik", time_scale=True)
    err = slow.foot_error_mm()
    assert err["median"] < 8.0  # feet spread apart for the OP3's 78 mm wide soles
    assert slow.report.time_scale > 1.0
    assert sum(slow.report.velocity_limited.values()) == 0
    # the clearance moves the feet apart on purpose; unmoved, IK follows them closer than
    # the joint map does
    free = retarget(walk, robot, "ik", time_scale=True, clearance=False)
    mapped = retarget(walk, robot, "map", time_scale=True)
    assert free.foot_error_mm()["median"] < mapped.foot_error_mm()["median"]


def test_batch_and_mink_solvers_agree(walk: Motion, robot: RobotConfig) -> None:
    q_map, calib = map_angles(walk, robot)
    legs = robot_legs(robot, calib)
    short = walk.slice(100, 115)
    targets = foot_targets(short, calib, legs)
    start = q_map[100:115]
    q_batch = solve_ik(start, legs, targets, "batch")
    q_mink = solve_ik(start, legs, targets, "mink")
    assert foot_errors(q_batch, legs, targets).max() < 1e-4
    assert foot_errors(q_mink, legs, targets).max() < 1e-4
    # mink carries a weak posture task toward the map solution (it keeps the knee branch),
    # which trades a few mrad between hip and ankle at the same foot pose.
    np.testing.assert_allclose(q_batch, q_mink, atol=1e-2)


def test_root_path_faces_the_travel_and_is_scaled(walk: Motion, robot: RobotConfig) -> None:
    traj = retarget(walk, robot, "map").trajectory
    assert traj.root_pos is not None and traj.root_quat is not None
    rot = quat_to_matrix(traj.root_quat)
    assert rot[:, 2, 2].min() > 0.95
    vel = np.diff(traj.root_pos[:, :2], axis=0) * traj.fps
    speed = np.linalg.norm(vel, axis=1)
    facing = np.sum(rot[1:, :2, 0] * vel, axis=1) / speed
    assert facing.mean() > 0.9
    # Bandai normal walks move at about 1.1 m/s; the robot's legs are 0.275 of the human's
    assert 0.2 < speed.mean() < 0.4
    assert 0.24 < traj.root_pos[:, 2].mean() < 0.30


def test_map_walk_is_plausible(walk: Motion, robot: RobotConfig) -> None:
    q, calib = map_angles(walk, robot)
    assert calib.convention == "bandai" and calib.rest_mode == "mean-pose"
    deg = {n: np.degrees(q[:, robot.index(n)]) for n in robot.joint_names}
    assert 50 < deg["l_knee"].max() < 90 and deg["l_knee"].min() > -5
    assert -90 < deg["r_knee"].min() < -50 and deg["r_knee"].max() < 5
    assert 20 < -deg["l_hip_pitch"].min() < 45 and 20 < deg["r_hip_pitch"].max() < 45
    assert abs(deg["l_ank_pitch"].mean()) < 15 and abs(deg["l_hip_roll"].mean()) < 10


# --------------------------------------------------------------------------- known poses

def _pose(skel: Skeleton, mods: dict[str, tuple[int, float]]) -> Motion:
    rot = np.broadcast_to(np.eye(3), (1, skel.n_joints, 3, 3)).copy()
    for name, (axis, deg) in mods.items():
        rot[0, skel.index(name)] = axis_rotation(np.radians(deg), axis)
    return Motion(skel, rot, skel.offsets[None].copy(), 30.0, "pose")


def _robot_pose(robot: RobotConfig, q: np.ndarray) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = load_fixed_base(robot)
    data = mujoco.MjData(model)
    for name, value in zip(robot.joint_names, q, strict=True):
        data.qpos[model.jnt_qposadr[model.joint(name).id]] = value
    mujoco.mj_kinematics(model, data)
    return model, data


def _direction(data: mujoco.MjData, a: str, b: str) -> np.ndarray:
    d = np.array(data.body(b).xpos - data.body(a).xpos)
    return d / np.linalg.norm(d)


# (human local rotations: joint -> (axis, deg) in the body frame X left, Y up, Z forward),
# expected raw robot angles [deg], and a geometric check on the robot per side:
# (parent body, child body, expected unit direction in the robot frame X fwd, Y left, Z up)
S30, C30, S60, C60 = np.sin(np.pi / 6), np.cos(np.pi / 6), np.sin(np.pi / 3), np.cos(np.pi / 3)
KNOWN_POSES = {
    "hip flexion +30": (
        {"LeftUpLeg": (0, -30.0), "RightUpLeg": (0, -30.0)},
        {"l_hip_pitch": -30.0, "r_hip_pitch": 30.0},
        [("{s}_hip_pitch_link", "{s}_knee_link", lambda s: (S30, 0.0, -C30))]),
    "knee flexion +45": (
        {"LeftLeg": (0, 45.0), "RightLeg": (0, 45.0)},
        {"l_knee": 45.0, "r_knee": -45.0},
        [("{s}_knee_link", "{s}_ank_pitch_link",
          lambda s: (-np.sin(np.pi / 4), 0.0, -np.cos(np.pi / 4)))]),
    "shoulder raise forward +60": (
        {"LeftArm": (0, -60.0), "RightArm": (0, -60.0)},
        {"l_sho_pitch": -60.0, "r_sho_pitch": 60.0},
        [("{s}_sho_roll_link", "{s}_el_link", lambda s: (S60, 0.0, -C60))]),
    "shoulder raise sideways +60": (
        {"LeftArm": (2, 60.0), "RightArm": (2, -60.0)},
        {"l_sho_roll": 30.0, "r_sho_roll": -30.0},
        [("{s}_sho_roll_link", "{s}_el_link",
          lambda s: (0.0, S60 if s == "l" else -S60, -C60))]),
    "elbow bend +60": (
        {"LeftForeArm": (0, -60.0), "RightForeArm": (0, -60.0)},
        {"l_el": -60.0, "r_el": 60.0},
        []),
    "head turn left +30": ({"Head": (1, 30.0)}, {"head_pan": 30.0}, []),
    "head nod down +20": ({"Head": (0, 20.0)}, {"head_tilt": -20.0}, []),
}


@pytest.mark.parametrize("label", list(KNOWN_POSES))
def test_known_pose(robot: RobotConfig, label: str) -> None:
    mods, expected, geometry = KNOWN_POSES[label]
    skel = builtin_skeleton()
    q, calib = map_angles(_pose(skel, mods), robot)
    assert calib.rest_mode == "offsets"
    table = robot.joint_map("builtin")
    for j, name in enumerate(robot.joint_names):
        want = expected.get(name, np.degrees(table[name].neutral))
        if name.endswith("sho_roll") and name in expected:
            want = np.degrees(table[name].neutral) + expected[name] - np.sign(
                table[name].neutral) * 90.0
        assert np.degrees(q[0, j]) == pytest.approx(want, abs=1e-6), name
    if len(expected) == 2:
        values = list(expected.values())
        assert values[0] == -values[1]
    _, data = _robot_pose(robot, q[0])
    for side in "lr":
        for parent, child, want in geometry:
            got = _direction(data, parent.format(s=side), child.format(s=side))
            np.testing.assert_allclose(got, want(side), atol=5e-3)


def test_known_pose_geometry_of_elbow_and_head(robot: RobotConfig) -> None:
    skel = builtin_skeleton()
    q, _ = map_angles(_pose(skel, {"LeftForeArm": (0, -60.0), "RightForeArm": (0, -60.0),
                                   "Head": (1, 30.0)}), robot)
    _, data = _robot_pose(robot, q[0])
    for side, outward in (("l", 1.0), ("r", -1.0)):
        upper = data.body(f"{side}_el_link").xpos
        hand = data.site(f"{side}_hand").xpos
        forearm = (hand - upper) / np.linalg.norm(hand - upper)
        assert outward * forearm[1] == pytest.approx(-S60, abs=0.05)
    forward = data.body("head_tilt_link").xmat.reshape(3, 3)[:, 0]
    np.testing.assert_allclose(forward, (C30, S30, 0.0), atol=1e-6)


def test_rest_pose_maps_to_the_neutral_angles(robot: RobotConfig) -> None:
    q, _ = map_angles(_pose(builtin_skeleton(), {}), robot)
    want = np.array([robot.joint_map("builtin")[n].neutral for n in robot.joint_names])
    np.testing.assert_allclose(q[0], want, atol=1e-12)


# --------------------------------------------------------------------------- limits

def _limits(n: int = 3) -> JointLimits:
    names = tuple(f"j{i}" for i in range(n))
    return JointLimits(names, np.full(n, -1.0), np.full(n, 1.0), np.full(n, 2.0))


@settings(max_examples=60, deadline=None)
@given(amp=st.floats(0.1, 4.0), freq=st.floats(0.1, 5.0), n=st.integers(2, 120),
       fps=st.floats(10.0, 200.0), seed=st.integers(0, 10_000), scale=st.booleans())
def test_limits_always_hold(amp: float, freq: float, n: int, fps: float, seed: int,
                            scale: bool) -> None:
    lim = _limits()
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fps
    q = amp * np.sin(2 * np.pi * freq * t[:, None] + rng.uniform(0, 6, 3)) \
        + rng.normal(0, 0.05 * amp, (n, 3))
    traj = Trajectory.from_samples(q, lim.names, fps)
    out, report = apply_limits(traj, lim, time_scale=scale)
    assert np.all(out.q >= lim.lower) and np.all(out.q <= lim.upper)
    if out.n_frames > 1:
        assert velocity_ratio(out.q, fps, lim.velocity).max() <= 1.0
    assert report.output_max_velocity_ratio <= 1.0
    outside = int(((q < lim.lower) | (q > lim.upper)).sum())
    assert sum(report.position_limited.values()) == outside
    if outside or report.max_velocity_ratio > 1.0:
        assert report.total_limited > 0 or report.time_scale > 1.0


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 60))
def test_feasible_motion_is_untouched(seed: int, n: int) -> None:
    lim = _limits()
    rng = np.random.default_rng(seed)
    q = np.clip(np.cumsum(rng.uniform(-0.03, 0.03, (n, 3)), axis=0), -0.9, 0.9)
    traj = Trajectory.from_samples(q, lim.names, 30.0)
    out, report = apply_limits(traj, lim, time_scale=True)
    np.testing.assert_array_equal(out.q, q)
    assert report.total_limited == 0 and report.time_scale == 1.0


def test_report_counts_limited_samples() -> None:
    lim = _limits()
    q = np.zeros((50, 3))
    q[10:15, 0] = 1.5
    q[30, 2] = 0.9
    traj = Trajectory.from_samples(q, lim.names, 10.0)
    out, report = apply_limits(traj, lim)
    assert report.position_limited == {"j0": 5, "j1": 0, "j2": 0}
    assert report.limited_samples["j1"] == 0
    assert report.limited_samples["j0"] >= 5 and report.limited_samples["j2"] >= 1
    assert report.max_velocity_ratio == pytest.approx(1.5 * 10 / 2.0)
    assert report.max_velocity_joint == "j0"
    changed = np.abs(out.q - q) > 1e-9
    counts = changed.sum(axis=0)
    assert report.limited_samples == {n: int(c) for n, c in zip(lim.names, counts, strict=True)}


def test_time_scaling_makes_velocity_limits_hold() -> None:
    lim = _limits(1)
    fps = 50.0
    t = np.arange(101) / fps
    q = 0.8 * np.sin(2 * np.pi * 1.0 * t)[:, None]
    ratio = velocity_ratio(q, fps, lim.velocity).max()
    assert ratio > 1.4
    out, report = apply_limits(Trajectory.from_samples(q, lim.names, fps), lim,
                               time_scale=True)
    assert report.time_scale == pytest.approx(ratio, rel=1e-6)
    assert report.velocity_limited == {"j0": 0} and report.limited_samples == {"j0": 0}
    assert report.output_max_velocity_ratio <= 1.0
    assert out.n_frames == int(np.floor(100 * report.time_scale)) + 1
    np.testing.assert_allclose(out.q[:, 0], np.interp(out.t / report.time_scale, t, q[:, 0]),
                               atol=1e-12)
    limited, plain = apply_limits(Trajectory.from_samples(q, lim.names, fps), lim)
    assert plain.velocity_limited["j0"] > 0 and limited.n_frames == 101


def test_joint_limits_validation() -> None:
    with pytest.raises(RetargetError, match="min >= max"):
        JointLimits(("a",), np.array([1.0]), np.array([0.0]), np.array([1.0]))
    with pytest.raises(RetargetError, match="not positive"):
        JointLimits(("a",), np.array([0.0]), np.array([1.0]), np.array([0.0]))
    traj = Trajectory.from_samples(np.zeros((3, 1)), ("b",), 10.0)
    with pytest.raises(RetargetError, match="joint limits are for"):
        apply_limits(traj, JointLimits(("a",), np.array([0.0]), np.array([1.0]),
                                       np.array([1.0])))


def test_robot_joint_limits(robot: RobotConfig) -> None:
    lim = joint_limits(robot)
    assert lim.names == robot.joint_names
    assert np.all(lim.velocity > 0)


# --------------------------------------------------------------------------- bad input

def _renamed_motion() -> Motion:
    skel = builtin_skeleton()
    names = tuple(f"Bone{i:02d}" for i in range(skel.n_joints))
    odd = Skeleton(names, skel.parents, skel.offsets, skel.rotation_orders,
                   skel.position_channels, skel.channel_layout, skel.end_sites,
                   skel.up_axis, skel.unit_m)
    rot = np.broadcast_to(np.eye(3), (4, skel.n_joints, 3, 3)).copy()
    return Motion(odd, rot, np.repeat(skel.offsets[None], 4, axis=0), 30.0, "odd.bvh")


def _legless_motion() -> Motion:
    """The built-in upper body alone (no legs), with meaningless joint names."""
    skel = builtin_skeleton()
    keep = [j for j, n in enumerate(skel.names) if "Leg" not in n and "Foot" not in n
            and "Toe" not in n]
    n = len(keep)
    odd = Skeleton(tuple(f"Bone{i:02d}" for i in range(n)), skel.parents[keep],
                   skel.offsets[keep], tuple(skel.rotation_orders[j] for j in keep),
                   tuple(skel.position_channels[j] for j in keep),
                   tuple(skel.channel_layout[j] for j in keep), {}, skel.up_axis, skel.unit_m)
    rot = np.broadcast_to(np.eye(3), (4, n, 3, 3)).copy()
    return Motion(odd, rot, np.repeat(skel.offsets[keep][None], 4, axis=0), 30.0, "odd.bvh")


def test_meaningless_names_retarget_by_shape(robot: RobotConfig) -> None:
    odd = _renamed_motion()
    plain = Motion(builtin_skeleton(), odd.rotations, odd.translations, odd.fps, "plain")
    assert retarget(odd, robot, "map").summary()["convention"] == "shape"
    np.testing.assert_allclose(retarget(odd, robot, "map").trajectory.q,
                               retarget(plain, robot, "map").trajectory.q, atol=1e-12)


def test_unknown_skeleton_lists_joints_and_how_to_add_a_map(robot: RobotConfig) -> None:
    with pytest.raises(RetargetError) as err:
        retarget(_legless_motion(), robot)
    msg = str(err.value)
    assert "odd.bvh" in msg and "Bone00" in msg and "no legs" in msg
    assert "--skeleton-map" in msg and "[roles] l_hip" in msg


def test_map_naming_absent_joints_is_listed(robot: RobotConfig) -> None:
    skel = builtin_skeleton()
    motion = _pose(skel, {})
    calib = calibrate(motion)
    bad = RobotConfig(robot.name, robot.joints, robot.bus, robot.mjcf, robot.scene,
                      robot.standing_pose, {"builtin": {
                          **robot.joint_map("builtin"),
                          "l_knee": type(robot.joint_map("builtin")["l_knee"])(
                              source="LeftKneeX")}})
    with pytest.raises(RetargetError, match=r"names joints the skeleton does not have: "
                                            r"LeftKneeX.*\[map.NAME\]"):
        map_angles(motion, bad, calib)


def test_unknown_method(walk: Motion, robot: RobotConfig) -> None:
    with pytest.raises(RetargetError, match="unknown retarget method 'fk'"):
        retarget(walk, robot, "fk")


def test_mjcf_whose_joints_do_not_match(tmp_path: Path, robot: RobotConfig) -> None:
    text = robot.mjcf_path.read_text().replace('"l_knee"', '"l_knee_x"')
    mjcf = tmp_path / "robot.xml"
    mjcf.write_text(text)
    bad = RobotConfig(robot.name, robot.joints, robot.bus, mjcf, None, robot.standing_pose,
                      dict(robot.joint_maps))
    with pytest.raises(ModelMismatchError, match="joints missing from the model: l_knee; "
                       "extra joints in the model: l_knee_x"):
        load_fixed_base(bad)


# --------------------------------------------------------------------------- command line

def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "fpca_robot", "retarget", *args],
                          capture_output=True, text=True, timeout=120)


def test_cli_json_and_file(tmp_path: Path, bandai_dir: Path) -> None:
    out = tmp_path / "walk.npz"
    res = _cli(str(bandai_dir / "dataset-2_walk_normal_003.bvh"), "--robot", "op3",
               "-o", str(out), "--method", "ik", "--json")
    assert res.returncode == 0, res.stderr
    report = json.loads(res.stdout)
    for key in ("frames", "fps", "joint_names", "limited_samples", "max_velocity_ratio",
                "foot_error_mm"):
        assert key in report
    assert set(report["foot_error_mm"]) == {"median", "max"}
    traj = load_trajectory(out)
    assert traj.n_frames == report["frames"] and list(traj.joint_names) == report["joint_names"]


def test_cli_unknown_skeleton_exit_2_no_file(tmp_path: Path) -> None:
    bvh = tmp_path / "odd.bvh"
    write_bvh(_legless_motion(), bvh)
    out = tmp_path / "odd.npz"
    res = _cli(str(bvh), "-o", str(out))
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and "Traceback" not in res.stderr
    assert "cannot tell the skeleton's roles" in res.stderr and "no legs" in res.stderr
    assert not out.exists() and [p.name for p in tmp_path.iterdir()] == ["odd.bvh"]


def test_cli_help_teaches() -> None:
    res = _cli("--help")
    assert res.returncode == 0
    assert "examples:" in res.stdout and "--time-scale" in res.stdout
