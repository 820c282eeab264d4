"""Retargeting quality: soles on the floor, limbs apart, bounded accelerations, closed cycles.

Each property is measured on the MuJoCo scene by the validation's own kinematics (not by
the retargeting code that produced it), and each test that a correction fixes something
also shows the failure without the correction.
"""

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

from fpca_robot.demo.family import generate_clip
from fpca_robot.fda.resample import resample, sample_times
from fpca_robot.model.robot_model import RobotMotionModel
from fpca_robot.motion.bvh import read_bvh
from fpca_robot.motion.kinematics import global_transforms, up_index
from fpca_robot.motion.motion import Motion
from fpca_robot.retarget import RetargetResult, joint_limits, retarget
from fpca_robot.retarget.clearance import separate_feet
from fpca_robot.retarget.ik import FootTargets
from fpca_robot.retarget.limits import apply_limits, retime_periodic, velocity_ratio
from fpca_robot.retarget.smoothing import close_cycle, limit_acceleration, second_difference
from fpca_robot.robot import load_robot
from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.trajectory import Trajectory, load_trajectory
from sim import checks, kinematics
from sim import model as sim_model

ACC_BOUND = 3.28 / 0.045  # torque limit over armature, the validation's bound [rad/s^2]


@pytest.fixture(scope="module")
def robot() -> RobotConfig:
    return load_robot("op3")


@pytest.fixture(scope="module")
def scene() -> mujoco.MjModel:
    return sim_model.load_scene()


def _clip(family: str, cycles: int = 2, fps: float = 30.0, index: int = 0) -> Motion:
    return generate_clip(family, seed=0, clip_index=index, n_cycles=cycles, fps=fps)


def _replay(scene: mujoco.MjModel, traj: Trajectory) -> kinematics.Replay:
    assert traj.root_pos is not None and traj.root_quat is not None
    qpos = kinematics.trajectory_qpos(scene, traj.q, traj.joint_names, traj.root_pos,
                                      traj.root_quat)
    return kinematics.replay(scene, qpos, contacts=True)


def _lowest_sole(scene: mujoco.MjModel, traj: Trajectory) -> np.ndarray:
    """Height [m] of the lowest point of either sole box, per frame (MuJoCo's geometry)."""
    assert traj.root_pos is not None and traj.root_quat is not None
    qpos = kinematics.trajectory_qpos(scene, traj.q, traj.joint_names, traj.root_pos,
                                      traj.root_quat)
    data = mujoco.MjData(scene)
    out = []
    for row in qpos:
        data.qpos[:] = row
        mujoco.mj_kinematics(scene, data)
        out.append(min(sim_model.geom_bottom_z(scene, data, g) for g in sim_model.SOLE_GEOMS))
    return np.array(out)


# --------------------------------------------------------------------------- root height

@pytest.mark.parametrize("family", ["walk", "shuffle"])
def test_lower_sole_touches_the_floor_in_walks(scene: mujoco.MjModel, robot: RobotConfig,
                                               family: str) -> None:
    traj = retarget(_clip(family), robot, "ik", time_scale=True).trajectory
    low = _lowest_sole(scene, traj)
    # a walk always has a foot down: the lower sole is on the floor in every frame
    np.testing.assert_allclose(low, 0.0, atol=1e-6)
    pen = checks.check_floor_penetration(scene, _replay(scene, traj), traj.t)
    assert pen.passed and pen.value < 0.1
    # continuous: doubling the frame rate halves the largest frame-to-frame height change
    # (a jump would stay as large)
    fine = retarget(_clip(family, fps=60.0), robot, "ik", time_scale=True).trajectory
    assert traj.root_pos is not None and fine.root_pos is not None
    coarse_step = np.abs(np.diff(traj.root_pos[:, 2])).max()
    assert np.abs(np.diff(fine.root_pos[:, 2])).max() < 0.65 * coarse_step
    assert coarse_step < 0.006


def test_human_pelvis_height_sinks_the_feet(scene: mujoco.MjModel, robot: RobotConfig) -> None:
    traj = retarget(_clip("walk"), robot, "ik", time_scale=True, ground=False).trajectory
    assert _lowest_sole(scene, traj).min() < -0.010


def test_jog_flies_and_never_sinks(scene: mujoco.MjModel, robot: RobotConfig) -> None:
    traj = retarget(_clip("jog", fps=60.0), robot, "ik", time_scale=True).trajectory
    low = _lowest_sole(scene, traj)
    assert low.min() > -1e-6
    assert np.mean(low < 1e-4) > 0.3          # stance: a sole on the floor
    assert low.max() > 0.003                  # flight: both feet up


def test_upstairs_climbs_above_the_flat_floor(scene: mujoco.MjModel, robot: RobotConfig) -> None:
    traj = retarget(_clip("upstairs"), robot, "ik", time_scale=True).trajectory
    low = _lowest_sole(scene, traj)
    assert low.min() > -1e-6
    assert low[-5:].mean() - low[:5].mean() > 0.03   # two steps of scaled rise


def _sole_tilt_when_flat(motion: Motion, result: RetargetResult,
                         scene: mujoco.MjModel) -> np.ndarray:
    """Robot sole tilt [deg] in the frames where the human foot is flat on its ground."""
    _, pos = global_transforms(motion)
    axis = up_index(motion.skeleton)
    unit = motion.skeleton.unit_m
    traj = result.trajectory
    assert traj.root_pos is not None and traj.root_quat is not None
    qpos = kinematics.trajectory_qpos(scene, traj.q, traj.joint_names, traj.root_pos,
                                      traj.root_quat)
    data = mujoco.MjData(scene)
    tilts = []
    for side, geom in zip("lr", sim_model.FOOT_GEOMS, strict=True):
        roles = result.calibration.roles
        a = pos[:, roles[f"{side}_ankle"], axis] * unit
        t = pos[:, roles[f"{side}_toe"], axis] * unit
        flat = np.nonzero((a - a.min() < 0.01) & (t - t.min() < 0.01))[0]
        g = mujoco.mj_name2id(scene, mujoco.mjtObj.mjOBJ_GEOM, geom)
        for k in flat:
            data.qpos[:] = qpos[k]
            mujoco.mj_kinematics(scene, data)
            tilts.append(np.degrees(np.arccos(np.clip(data.geom_xmat[g][8], -1.0, 1.0))))
    return np.array(tilts)


def test_stance_feet_are_flat_when_the_human_foot_is(scene: mujoco.MjModel,
                                                     robot: RobotConfig) -> None:
    motion = _clip("walk")
    tilt = _sole_tilt_when_flat(motion, retarget(motion, robot, "ik"), scene)
    assert tilt.size > 10
    assert np.median(tilt) < 2.5 and np.percentile(tilt, 90) < 4.0


# --------------------------------------------------------------------------- clearance

def _self_collision(scene: mujoco.MjModel, traj: Trajectory) -> checks.CheckResult:
    return checks.check_self_collision(scene, _replay(scene, traj), traj.t)


@pytest.mark.parametrize("family", ["shuffle", "jog"])
def test_arms_clear_the_body(scene: mujoco.MjModel, robot: RobotConfig, family: str) -> None:
    motion = _clip(family)
    clear = retarget(motion, robot, "ik", time_scale=True)
    assert _self_collision(scene, clear.trajectory).value == 0.0
    arms = clear.corrections["arm_clearance"]
    assert max(arms["max_abduction_rad"].values()) > 0.0
    assert min(arms["min_distance_m"].values()) >= arms["margin_m"] - 1e-3
    raw = retarget(motion, robot, "ik", time_scale=True, clearance=False)
    col = _self_collision(scene, raw.trajectory)
    assert col.value > 5.0 and "forearm" in col.detail


def test_ankles_apart_on_a_bandai_walk(scene: mujoco.MjModel, robot: RobotConfig,
                                       bandai_dir: Path) -> None:
    walk = read_bvh(bandai_dir / "dataset-2_walk_normal_001.bvh")
    clear = retarget(walk, robot, "ik", time_scale=True)
    assert _self_collision(scene, clear.trajectory).value == 0.0
    assert clear.foot_error_mm()["median"] < 8.0  # feet spread apart for the OP3's 78 mm wide soles
    raw = retarget(walk, robot, "ik", time_scale=True, clearance=False)
    col = _self_collision(scene, raw.trajectory)
    assert col.value > 1.0 and ("ankle" in col.detail or "foot" in col.detail)


def test_separate_feet_keeps_the_minimum_and_leaves_wide_feet() -> None:
    n = 50
    sep = np.linspace(0.0, 0.12, n)
    pos = {"l": np.zeros((n, 3)), "r": np.zeros((n, 3))}
    pos["l"][:, 1], pos["r"][:, 1] = 0.5 * sep, -0.5 * sep
    rot = {s: np.broadcast_to(np.eye(3), (n, 3, 3)).copy() for s in "lr"}
    out = separate_feet(FootTargets(pos, rot, 1.0), 0.05, softness=0.004)
    new = out.pos["l"][:, 1] - out.pos["r"][:, 1]
    assert np.all(new >= 0.05) and np.all(np.diff(new) > 0)
    np.testing.assert_allclose(new[sep > 0.08], sep[sep > 0.08], atol=1e-4)
    np.testing.assert_allclose(out.pos["l"][:, 1] + out.pos["r"][:, 1], 0.0, atol=1e-12)


# --------------------------------------------------------------------------- smoothing

def test_smoothing_bounds_the_accelerations(robot: RobotConfig) -> None:
    motion = _clip("walk", fps=60.0)
    result = retarget(motion, robot, "ik", smooth=True)
    traj = result.trajectory
    acc = np.abs(second_difference(traj.q)) * traj.fps ** 2
    assert acc.max() <= ACC_BOUND * (1 + 1e-9)
    info = result.corrections["smoothing"]
    assert info["within_bound"] and info["peak_before_rad_s2"] > 2 * ACC_BOUND
    lo, hi = robot.position_limits()
    assert np.all(traj.q >= lo - 1e-12) and np.all(traj.q <= hi + 1e-12)
    assert velocity_ratio(traj.q, traj.fps, robot.velocity_limits()).max() <= 1.0 + 1e-9


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(12, 120), periodic=st.booleans())
def test_limit_acceleration_keeps_positions_and_velocities(seed: int, n: int,
                                                           periodic: bool) -> None:
    rng = np.random.default_rng(seed)
    lo, hi, v = np.array([-1.0, -0.5]), np.array([1.0, 0.5]), np.array([3.0, 2.0])
    fps = 30.0
    raw = np.cumsum(rng.uniform(-1, 1, (n, 2)) * v / fps, axis=0)
    traj = Trajectory.from_samples(np.clip(raw, lo, hi), ("a", "b"), fps)
    from fpca_robot.retarget.limits import JointLimits
    limited, _ = apply_limits(traj, JointLimits(("a", "b"), lo, hi, v), periodic=periodic)
    q, info = limit_acceleration(limited.q, fps, np.array([20.0, 20.0]), lo, hi, periodic)
    assert np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12)
    assert velocity_ratio(q, fps, v, periodic).max() <= 1.0 + 1e-9
    acc_in = np.abs(second_difference(limited.q, periodic)).max(axis=0)
    acc_out = np.abs(second_difference(q, periodic)).max(axis=0)
    assert np.all(acc_out <= acc_in + 1e-12)
    assert len(info.sigma_s) == 2


# --------------------------------------------------------------------------- periodic

def _wrap_ratio(q: np.ndarray) -> float:
    steps = np.abs(np.diff(q, axis=0)).max(axis=0)
    return float((np.abs(q[0] - q[-1]) / np.maximum(steps, 1e-9)).max())


@pytest.mark.parametrize("family", ["walk", "jog"])
def test_periodic_output_closes_at_the_wrap(robot: RobotConfig, family: str) -> None:
    motion = _clip(family, cycles=1, fps=60.0)
    open_ = retarget(motion, robot, "ik", smooth=True).trajectory
    closed = retarget(motion, robot, "ik", smooth=True, periodic=True).trajectory
    assert closed.n_frames == motion.n_frames
    assert _wrap_ratio(open_.q) > 1.5           # the jump the open output has
    assert _wrap_ratio(closed.q) <= 1.0         # the wrap is a step like any other
    v = robot.velocity_limits()
    assert velocity_ratio(closed.q, closed.fps, v, periodic=True).max() <= 1.0 + 1e-9
    acc = np.abs(second_difference(closed.q, periodic=True)) * closed.fps ** 2
    assert acc.max() <= ACC_BOUND * (1 + 1e-9)


def test_periodic_time_scaling_keeps_one_cycle(robot: RobotConfig) -> None:
    motion = _clip("jog", cycles=1, fps=60.0)
    result = retarget(motion, robot, "ik", time_scale=True, periodic=True)
    traj = result.trajectory
    assert result.report.time_scale > 1.0
    assert traj.n_frames == round(motion.n_frames * result.report.time_scale)
    assert velocity_ratio(traj.q, traj.fps, robot.velocity_limits(), periodic=True).max() \
        <= 1.0 + 1e-9
    assert sum(result.report.velocity_limited.values()) == 0


def test_fpca_on_periodic_robot_cycles_fits_the_wrap(robot: RobotConfig) -> None:
    clips = [_clip("jog", cycles=1, fps=60.0, index=i) for i in range(4)]
    near_wrap = {}
    for periodic in (False, True):
        trajs = [retarget(c, robot, "ik", periodic=periodic, smooth=True).trajectory
                 for c in clips]
        model = RobotMotionModel.fit_trajectories(trajs)
        errs = []
        for tr in trajs:
            s = model.n_samples
            rec = model.joint_curves(model.project(tr.q), sample_times(s, True))
            err = np.sqrt(((rec - resample(tr.q, s, periodic=True)) ** 2).mean(axis=1))
            errs.append(max(err[:3].max(), err[-3:].max()))
        near_wrap[periodic] = float(np.mean(errs))
    assert near_wrap[True] < 0.5 * near_wrap[False]


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(3, 80), scale=st.booleans())
def test_periodic_limits_hold_around_the_cycle(robot: RobotConfig, seed: int, n: int,
                                               scale: bool) -> None:
    rng = np.random.default_rng(seed)
    lim = joint_limits(robot)
    q = rng.uniform(lim.lower, lim.upper, (n, len(lim.names)))
    traj = Trajectory.from_samples(q, lim.names, 30.0)
    out, report = apply_limits(traj, lim, time_scale=scale, periodic=True)
    assert np.all(out.q >= lim.lower - 1e-12) and np.all(out.q <= lim.upper + 1e-12)
    assert velocity_ratio(out.q, 30.0, lim.velocity, periodic=True).max() <= 1.0 + 1e-9
    assert report.output_max_velocity_ratio <= 1.0 + 1e-9
    if scale:
        assert out.n_frames == int(np.ceil(n * report.time_scale - 1e-9))


def test_retime_periodic_and_close_cycle() -> None:
    t = np.arange(20) / 20.0
    x = np.sin(2 * np.pi * t)
    y = retime_periodic(x, 50)
    np.testing.assert_allclose(y, np.sin(2 * np.pi * np.arange(50) / 50.0), atol=0.02)
    ramp = np.arange(20, dtype=float)          # a cycle that ends far from where it starts
    closed = close_cycle(ramp[:, None] * 0.1 + np.sin(2 * np.pi * t)[:, None])
    steps = np.diff(closed[:, 0])
    assert abs((closed[0, 0] - closed[-1, 0]) - 0.5 * (steps[0] + steps[-1])) < 1e-12
    np.testing.assert_allclose(close_cycle(np.sin(2 * np.pi * t)), np.sin(2 * np.pi * t),
                               atol=0.01)


# --------------------------------------------------------------------------- command line

def test_cli_periodic_smooth(tmp_path: Path) -> None:
    bvh = tmp_path / "walk.bvh"
    from fpca_robot.motion.bvh import write_bvh
    write_bvh(_clip("walk", cycles=1, fps=60.0), bvh)
    out = tmp_path / "walk.npz"
    proc = subprocess.run([sys.executable, "-m", "fpca_robot", "retarget", str(bvh), "-o",
                           str(out), "--method", "ik", "--periodic", "--smooth", "--json"],
                          capture_output=True, text=True, check=True)
    report = json.loads(proc.stdout)
    assert report["periodic"] is True and report["smoothing"]["within_bound"] is True
    assert set(report["arm_clearance"]) >= {"margin_m", "frames", "max_abduction_rad"}
    traj = load_trajectory(out)
    assert _wrap_ratio(traj.q) <= 1.0
