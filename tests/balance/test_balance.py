"""Balance: config tables, ZMP preview control, the balanced walk plan, the stabilizer, physics."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from fpca_robot.balance import Stabilizer, StabilizerGains, balance_config, stabilizer_gains
from fpca_robot.balance.preview import preview_com, preview_gains
from fpca_robot.balance.retarget import balanced_retarget
from fpca_robot.balance.stabilizer import tilt_from_quat
from fpca_robot.demo.family import generate_clip
from fpca_robot.errors import ConfigError, RetargetError
from fpca_robot.retarget import retarget
from fpca_robot.robot import load_robot
from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.scene import prepare
from fpca_robot.validation.report import Thresholds
from fpca_robot.validation.validate import _physics
from fpca_robot.validation.walk import count_footfalls, playback_samples
from sim import model as sim_model
from sim import playback
from sim.errors import SimError

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def robot() -> RobotConfig:
    return load_robot("op3")


@pytest.fixture(scope="module")
def walk(robot: RobotConfig) -> object:
    """A built-in walk cycle, balanced over three cycles (no torque scaling: fast)."""
    cfg = dataclasses.replace(balance_config(robot), cycles=3)
    motion = generate_clip("walk", seed=0, clip_index=0, n_cycles=1, fps=30.0)
    return balanced_retarget(motion, robot, retarget(motion, robot, "ik", periodic=True),
                             periodic=True, config=cfg)


# --------------------------------------------------------------------------- config

def _config_with(tmp_path: Path, extra: str) -> Path:
    text = (REPO / "configs" / "op3.toml").read_text()
    start = text.index("[balance]")
    end = text.index("# ----", start)
    path = tmp_path / "robot.toml"
    path.write_text(text[:start] + extra + "\n" + text[end:])
    return path


def test_config_tables_load_with_defaults(robot: RobotConfig, tmp_path: Path) -> None:
    cfg, gains = balance_config(robot), stabilizer_gains(robot)
    assert cfg.lift_m == pytest.approx(0.025) and cfg.zmp_margin_m == pytest.approx(0.012)
    assert cfg.zmp_travel_m == pytest.approx(0.07) and cfg.lag_compensation
    assert gains.control_hz == pytest.approx(125.0)
    bare = load_robot(_config_with(tmp_path, ""))
    assert balance_config(bare) == type(cfg)()


@pytest.mark.parametrize("extra, message", [
    ("[balance]\nlift = 0.03", "[balance] lift: unknown key"),
    ("[balance]\nlift_m = -0.01", "[balance] lift_m: -0.01 must be >= 0"),
    ("[balance]\nzmp_travel_m = -0.01", "[balance] zmp_travel_m: -0.01 must be >= 0"),
    ("[balance]\nlag_compensation = 1", "[balance] lag_compensation: 1 is not true or false"),
    ("[balance]\nstride_scale = 1.5", "[balance] stride_scale: 1.5 must be a fraction"),
    ("[balance]\ncycles = 2.5", "[balance] cycles: 2.5 is not a whole number"),
    ("[balance]\npreview_s = \"long\"", "[balance] preview_s: 'long' is not a number"),
    ("[stabilizer]\ncontrol_hz = 0", "[stabilizer] control_hz: 0.0 must be > 0"),
])
def test_config_errors_name_file_table_and_key(tmp_path: Path, extra: str,
                                               message: str) -> None:
    path = _config_with(tmp_path, extra)
    with pytest.raises(ConfigError) as err:
        load_robot(path)
    assert str(path) in str(err.value) and message in str(err.value)


# --------------------------------------------------------------------------- preview

def test_preview_control_tracks_a_zmp_reference_ahead_of_it() -> None:
    dt, z_c = 0.02, 0.25
    gains = preview_gains(dt, z_c, 1.6)
    t = np.arange(0, 8, dt)
    ref = 0.03 * np.sign(np.sin(2 * np.pi * t / 2.0))   # feet 6 cm apart, 1 s steps
    ref[t < 1] = 0.0
    com, zmp = preview_com(gains, ref[:, None])
    # the cart-table ZMP of the CoM path is what the controller reports ...
    acc = np.gradient(np.gradient(com[:, 0], dt), dt)
    np.testing.assert_allclose(com[2:-2, 0] - z_c / 9.81 * acc[2:-2], zmp[2:-2, 0],
                               atol=2e-3)
    # ... it follows the steps closely away from their edges, and the CoM sways less
    settled = np.abs(np.diff(np.sign(ref), prepend=0)).cumsum() > 0
    away = np.ones_like(t, dtype=bool)
    for k in np.flatnonzero(np.diff(ref) != 0):
        away[max(k - 12, 0):k + 12] = False
    assert np.abs(zmp[away & settled, 0] - ref[away & settled]).max() < 0.004
    assert np.abs(com[t > 2, 0]).max() < 0.03
    # preview: the CoM starts moving before the reference does
    assert abs(com[int(0.9 / dt), 0]) > 1e-4
    with pytest.raises(RetargetError, match="dt, z_c and preview_s"):
        preview_gains(0.0, z_c, 1.0)


# --------------------------------------------------------------------------- the plan

def test_balanced_walk_plan(walk: object, robot: RobotConfig) -> None:
    res = walk
    bal = res.corrections["balance"]  # type: ignore[attr-defined]
    cfg = balance_config(robot)
    # the ZMP stays inside the support polygon with (nearly) the planned margin
    assert bal["zmp_margin_mm"] > 0.8 * 1000 * cfg.zmp_margin_m
    assert res.corrections["zmp_margin_mm"] == bal["zmp_margin_mm"]  # type: ignore[attr-defined]
    assert 0 < bal["stride_scale"] <= cfg.stride_scale
    assert bal["speed_m_per_s"] > 0 and bal["footfalls"] >= 4
    assert bal["foot_error_mm"] < 1.0
    traj = res.trajectory  # type: ignore[attr-defined]
    # inside every position and velocity limit
    lower, upper = robot.position_limits()
    assert np.all(traj.q >= lower - 1e-9) and np.all(traj.q <= upper + 1e-9)
    vel = np.abs(np.diff(traj.q, axis=0)) * traj.fps
    assert np.all(vel <= robot.velocity_limits() * (1 + 1e-6))
    # torso upright, pelvis crouched below its straight-leg height
    assert np.abs(traj.root_quat[:, 1:3]).max() < 1e-9
    assert traj.root_pos[:, 2].max() < 0.279 - 0.8 * cfg.crouch_m


def test_the_pace_is_chosen_phase_by_phase(walk: object, robot: RobotConfig) -> None:
    bal = walk.corrections["balance"]  # type: ignore[attr-defined]
    pacing = walk.corrections["pacing"]  # type: ignore[attr-defined]
    lo, hi = bal["phase_pace"]
    # the swings are slowed more than the double supports
    assert 1.0 <= lo < 0.8 * hi
    assert pacing["passes"] >= 2 and pacing["peak_velocity_ratio"] <= 1.0
    traj = walk.trajectory  # type: ignore[attr-defined]
    goals = traj.q + traj.goal_offset
    ratio = np.abs(np.diff(goals, axis=0)) * traj.fps / robot.velocity_limits()
    # the servo goals keep the velocity limits too, and some joint comes near its limit:
    # no phase is slower than its joints need
    assert ratio.max() <= 1.0 + 1e-6 and ratio.max() > 0.85


def test_stance_feet_flat_and_still_swing_feet_lifted(walk: object,
                                                      robot: RobotConfig) -> None:
    scene = sim_model.load_scene(robot.scene_path)
    traj = walk.trajectory  # type: ignore[attr-defined]
    from sim import kinematics

    qpos = kinematics.trajectory_qpos(scene, traj.q, traj.joint_names, traj.root_pos,
                                      traj.root_quat)
    rep = kinematics.replay(scene, qpos)
    lift = balance_config(robot).lift_m
    for foot in kinematics.FEET:
        corners = rep.sole_corners[foot.geom]
        z = corners[:, :, 2]
        low = z.min(axis=1)
        flat = np.ptp(z, axis=1)
        down = low < 1e-3
        # flat: the four sole corners within 1 mm of each other in every frame
        assert flat.max() < 1e-3
        # still: a foot on the floor does not slide
        xy = corners[:, 0, :2]
        speed = np.linalg.norm(np.diff(xy, axis=0), axis=1) * traj.fps
        assert speed[down[1:] & down[:-1]].max() < 0.02
        # the swing foot clears the floor by about the configured lift
        assert low.max() == pytest.approx(lift, rel=0.05)


def test_balancing_a_jog_says_it_cannot(robot: RobotConfig) -> None:
    jog = generate_clip("jog", seed=0, clip_index=0, n_cycles=1, fps=30.0)
    with pytest.raises(RetargetError, match="double support|flight"):
        balanced_retarget(jog, robot, retarget(jog, robot, "ik", periodic=True), periodic=True)


# --------------------------------------------------------------------------- stabilizer

def _quat_about(axis: int, angle: float) -> np.ndarray:
    q = np.zeros(4)
    q[0] = math.cos(angle / 2)
    q[1 + axis] = math.sin(angle / 2)
    return q


class _Imu:
    def __init__(self, quat: np.ndarray, gyro: np.ndarray | None = None) -> None:
        self.quat = quat
        self.gyro = np.zeros(3) if gyro is None else gyro


def test_tilt_signs() -> None:
    pitch, roll = tilt_from_quat(_quat_about(1, 0.2))   # about +Y: top forward
    assert pitch == pytest.approx(0.2) and roll == pytest.approx(0.0, abs=1e-12)
    pitch, roll = tilt_from_quat(_quat_about(0, 0.1))   # about +X: top to the right
    assert roll == pytest.approx(0.1) and pitch == pytest.approx(0.0, abs=1e-12)


def test_stabilizer_acts_on_the_loaded_leg_only(robot: RobotConfig) -> None:
    gains = stabilizer_gains(robot)
    stab = Stabilizer(robot, gains)
    corr = stab.correction(_Imu(_quat_about(1, 0.1)), np.array([30.0, 0.0]))
    j = robot.index
    # left leg (loaded) only; pitch joints signed by their axes' Y component
    for name in ("l_hip_pitch", "l_ank_pitch"):
        sign = np.sign(robot.joint(name).axis[1])
        assert corr[j(name)] == pytest.approx(sign * 0.5 * gains.pitch_kp * 0.1)
    assert np.all(corr[[j(n) for n in robot.joint_names if n.startswith("r_")]] == 0)
    assert corr[j("l_hip_roll")] == 0 and corr[j("l_sho_pitch")] == 0
    # the rate term adds with the tilt's sign, the load splits the correction
    damped = stab.correction(_Imu(_quat_about(1, 0.1), np.array([0, 1.0, 0])),
                             np.array([15.0, 15.0]))
    assert abs(damped[j("r_ank_pitch")]) == pytest.approx(
        0.5 * 0.5 * (gains.pitch_kp * 0.1 + gains.pitch_kd))
    # corrections are clipped, goals stay inside the limits
    big = stab(0.0, _Imu(_quat_about(0, 1.2)), np.array([30.0, 0.0]),
               robot.standing_q())
    assert np.abs(big - robot.standing_q()).max() <= gains.max_correction_rad + 1e-12


def _lean_recovery(robot: RobotConfig, gains: StabilizerGains | None) -> float:
    """Mean torso tilt [deg] over the last 0.5 s of 1.5 s standing, started leaning
    forward by 0.12 rad on the toes' edge."""
    scene = sim_model.load_scene(robot.scene_path)
    t = np.arange(0, 1.5, 0.01)
    q = np.tile(robot.standing_q(), (t.shape[0], 1))
    ctrl = None if gains is None else Stabilizer(robot, gains)
    res = playback.play(scene, t, q, robot.joint_names, controller=ctrl,
                        root_quat0=_quat_about(1, 0.12), stop_on_fall=False)
    return float(res.tilt_deg[t > 1.0].mean())


def test_stabilizer_signs_recover_a_lean(robot: RobotConfig) -> None:
    gains = stabilizer_gains(robot)
    free = _lean_recovery(robot, None)
    stabilized = _lean_recovery(robot, gains)
    flipped = dataclasses.replace(gains, pitch_kp=-gains.pitch_kp, pitch_kd=-gains.pitch_kd)
    wrong = _lean_recovery(robot, flipped)
    assert stabilized < free < wrong


def test_controller_hook_rate_and_shape(robot: RobotConfig) -> None:
    scene = sim_model.load_scene(robot.scene_path)
    t = np.arange(0, 0.4, 0.01)
    q = np.tile(robot.standing_q(), (t.shape[0], 1))
    calls: list[float] = []

    def ctrl(tt: float, imu: playback.ImuSample, load: np.ndarray,
             goal: np.ndarray) -> np.ndarray:
        calls.append(tt)
        assert imu.quat.shape == (4,) and imu.gyro.shape == (3,) and load.shape == (2,)
        return goal

    res = playback.play(scene, t, q, robot.joint_names, controller=ctrl,
                        control_period=0.008)
    assert res.controlled and len(calls) == pytest.approx(0.39 / 0.008, abs=2)
    # standing: the feet carry the weight, the accelerometer reads about +g
    weight = mujoco.mj_getTotalmass(scene) * 9.81
    assert res.foot_load[-1].sum() == pytest.approx(weight, rel=0.05)
    with pytest.raises(SimError, match="controller returned shape"):
        playback.play(scene, t, q, robot.joint_names,
                      controller=lambda *a: np.zeros(3))


# --------------------------------------------------------------------------- physics

def test_footfalls_and_playback_samples() -> None:
    dt = 0.01
    load = np.zeros((300, 2))
    load[:, 0] = 30.0
    load[:, 1] = 30.0
    load[50:120, 1] = 0.0      # right foot lifted 0.7 s, then lands
    load[150:160, 0] = 0.0     # a 0.1 s dip is not a step
    assert count_footfalls(load, 30.0, dt) == 1
    t = np.arange(0, 1.0, dt)
    q = np.sin(2 * np.pi * t)[:, None] * np.ones((1, 3)) * 0.3
    root = np.column_stack([0.1 * t, np.zeros_like(t), np.full_like(t, 0.25)])
    quat = np.tile([1.0, 0, 0, 0], (t.shape[0], 1))
    s = playback_samples(t, q, root, quat, hold_s=2.0, min_cycles=3)
    assert s.periodic and s.cycles == 3
    assert s.motion_s == pytest.approx(3.0 - dt) and s.hold_s == pytest.approx(2.0)
    assert s.planned_distance_m == pytest.approx(0.3, rel=1e-6)
    still = np.concatenate([np.zeros((20, 3)), q, np.zeros((20, 3))])
    ts = np.arange(still.shape[0]) * dt
    s2 = playback_samples(ts, still, np.tile(root[:1], (ts.shape[0], 1)),
                          np.tile(quat[:1], (ts.shape[0], 1)), hold_s=0.0)
    assert not s2.periodic and s2.cycles == 1


def test_balanced_walk_stays_up_in_physics_with_the_stabilizer(walk: object,
                                                               robot: RobotConfig) -> None:
    prep = prepare(robot, walk.trajectory)  # type: ignore[attr-defined]
    phys, checks = _physics(robot, prep, Thresholds(), stabilizer=True, hold_s=2.0,
                            min_cycles=3)
    upright = next(c for c in checks if c.name == "physics_upright")
    assert upright.passed and phys["upright_s"] == pytest.approx(phys["duration_s"])
    assert phys["stabilizer"] and phys["steps"] >= 4
    assert phys["distance_m"] >= 0.8 * phys["planned_distance_m"] > 0.1
    assert phys["speed_m_per_s"] >= 0.08


def test_validate_cli_reports_physics_over_many_steps(walk: object, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    import json

    from fpca_robot.cli import main
    from fpca_robot.robot.trajectory import load_trajectory, save_trajectory

    path = tmp_path / "walk.npz"
    save_trajectory(path, walk.trajectory)  # type: ignore[attr-defined]
    assert load_trajectory(path).goal_offset is not None
    status = main(["validate", str(path), "--stabilizer", "--json", "-"])
    report = json.loads(capsys.readouterr().out)
    phys = report["physics"]
    assert status == (0 if report["passed"] else 1)
    for key in ("upright_s", "duration_s", "steps", "distance_m", "planned_distance_m",
                "stabilizer"):
        assert key in phys
    assert phys["stabilizer"] is True and phys["hold_s"] == pytest.approx(2.0)
    upright = next(c for c in report["checks"] if c["name"] == "physics_upright")
    assert upright["threshold"] == pytest.approx(phys["duration_s"])


def test_perturbed_models_are_reproducible(walk: object, robot: RobotConfig) -> None:
    from fpca_robot.validation.validate import perturbation_report

    short = walk.trajectory  # type: ignore[attr-defined]
    a = perturbation_report(robot, short, 2, seed=3, stabilizer=True, hold_s=0.0)
    b = perturbation_report(robot, short, 2, seed=3, stabilizer=True, hold_s=0.0)
    assert a == b and a["n"] == 2 and 0.0 <= a["upright_fraction"] <= 1.0
    for run in a["runs"]:
        assert 0.8 <= run["mass_total"] <= 1.2 and 0.7 <= run["friction"] <= 1.3
        assert 0.8 <= run["gain_min"] <= run["gain_max"] <= 1.2
        assert 1.0 <= run["contact"] <= 2.0
    with pytest.raises(ConfigError, match="at least 1"):
        perturbation_report(robot, short, 0)
