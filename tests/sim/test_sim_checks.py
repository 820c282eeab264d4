"""The validation checks: each against an exact or analytic figure, and the fault cases."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest
import validation_cases as cases

from fpca_robot.robot import load_robot
from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.scene import prepare
from fpca_robot.robot.trajectory import Trajectory
from fpca_robot.validation.stance import foot_stance
from fpca_robot.validation.validate import validate_trajectory
from sim import checks, kinematics, playback, support, torques
from sim import model as sm
from sim.errors import SimError


@pytest.fixture(scope="module")
def op3() -> RobotConfig:
    return load_robot("op3")


@pytest.fixture(scope="module")
def scene() -> mujoco.MjModel:
    return sm.load_scene()


def _traj(case: dict[str, Any]) -> Trajectory:
    return Trajectory(case["t"], case["q"], tuple(case["joint_names"]), float(case["fps"]),
                      case.get("root_pos"), case.get("root_quat"))


@pytest.fixture(scope="module")
def reports(op3: RobotConfig) -> dict[str, dict[str, Any]]:
    return {name: validate_trajectory(op3, _traj(build(op3)), where=name).to_json()
            for name, build in cases.BUILDERS.items()}


def _check(report: dict[str, Any], name: str) -> dict[str, Any]:
    return next(c for c in report["checks"] if c["name"] == name)


# --- the fault cases: each fails exactly the hard checks it should -------------------------

@pytest.mark.parametrize("name", list(cases.BUILDERS))
def test_each_case_fails_exactly_its_hard_checks(reports: dict[str, dict[str, Any]],
                                                 name: str) -> None:
    report = reports[name]
    failed = {c["name"] for c in report["checks"] if c["hard"] and not c["passed"]}
    assert failed == cases.HARD_FAILURES[name], report["checks"]
    assert report["passed"] is (not cases.HARD_FAILURES[name])


def test_standing_passes_every_check_soft_ones_too(reports: dict[str, dict[str, Any]]) -> None:
    report = reports["standing"]
    assert all(c["passed"] for c in report["checks"]), report["checks"]
    assert report["warnings"] == [] and report["fell_at_s"] is None
    assert report["root_source"] == "floor-fit"
    assert _check(report, "floor_penetration")["value"] == 0.0
    assert _check(report, "zmp_support")["value"] == 1.0
    assert report["physics"]["tracking_rmse_rad"] < 0.03
    assert report["physics"]["max_tilt_deg"] < 10.0


def test_fault_values_are_the_constructed_ones(reports: dict[str, dict[str, Any]]) -> None:
    assert _check(reports["outside_limits"], "position_limit")["value"] == \
        pytest.approx(1.8 - 1.571)
    assert "head_pan" in _check(reports["outside_limits"], "position_limit")["detail"]
    assert _check(reports["jump"], "velocity_limit")["value"] == pytest.approx(0.5 * 30.0)
    assert _check(reports["jump"], "acceleration_limit")["passed"] is False
    assert _check(reports["sinking"], "floor_penetration")["value"] == pytest.approx(30.0,
                                                                                      abs=0.01)
    assert "ankle" in _check(reports["crossed_legs"], "self_collision")["detail"] or \
        "shin" in _check(reports["crossed_legs"], "self_collision")["detail"]


def test_leaning_falls_and_its_zmp_leaves_the_support(reports: dict[str, dict[str, Any]]
                                                      ) -> None:
    report = reports["leaning"]
    assert report["fell_at_s"] is not None and 0.3 < report["fell_at_s"] < 2.5
    assert report["physics"]["fell"] and "tilt" in report["physics"]["fall_reason"]
    assert _check(report, "zmp_support")["passed"] is False
    assert _check(report, "zmp_outside")["value"] > 20.0
    assert {"zmp_support", "zmp_outside"} <= set(report["warnings"])


# --- the pieces ----------------------------------------------------------------------------

def test_finite_differences_are_exact_on_a_parabola() -> None:
    t = np.linspace(0.0, 1.0, 11)
    q = np.stack([3.0 * t ** 2, -t], axis=1)
    v, tv, a, ta = checks.finite_differences(q, t)
    np.testing.assert_allclose(v[:, 0], 6.0 * tv)
    np.testing.assert_allclose(v[:, 1], -1.0)
    np.testing.assert_allclose(a, np.tile([6.0, 0.0], (9, 1)), atol=1e-9)
    np.testing.assert_allclose(ta, t[1:-1])


def test_limit_checks_name_the_joint_and_accept_the_inside() -> None:
    t = np.arange(5) / 10.0
    q = np.zeros((5, 2))
    q[3, 1] = -1.5
    bad = checks.check_position_limits(q, t, ["a", "b"], [-1.0, -1.0], [1.0, 1.0])
    assert not bad.passed and bad.value == pytest.approx(0.5) and "joint b" in bad.detail
    ok = checks.check_position_limits(q, t, ["a", "b"], [-1.0, -2.0], [1.0, 1.0])
    assert ok.passed and ok.value == 0.0
    vel = checks.check_velocity_limits(q, t, ["a", "b"], [1.0, 20.0])
    assert vel.passed and vel.value == pytest.approx(15.0) and vel.threshold == 20.0
    with pytest.raises(SimError, match="expected"):
        checks.check_velocity_limits(q[:, :1], t, ["a", "b"], 1.0)


def test_support_polygon_distance() -> None:
    square = support.convex_hull([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]])
    assert square.shape == (4, 2)
    assert support.polygon_signed_distance([0.5, 0.5], square) == pytest.approx(-0.5)
    assert support.polygon_signed_distance([0.5, 0.9], square) == pytest.approx(-0.1)
    assert support.polygon_signed_distance([2.0, 0.5], square) == pytest.approx(1.0)
    assert support.polygon_signed_distance([2.0, 2.0], square) == pytest.approx(np.sqrt(2))


def test_zmp_of_a_swaying_com_matches_the_cart_table_formula() -> None:
    t = np.linspace(0.0, 2.0, 401)
    w, amp, height = 2 * np.pi, 0.02, 0.25
    com = np.stack([amp * np.sin(w * t), np.zeros_like(t), np.full_like(t, height)], axis=1)
    zmp = support.zmp_cart_table(com, t)
    expected = amp * np.sin(w * t) * (1 + height * w ** 2 / support.GRAVITY)
    np.testing.assert_allclose(zmp[5:-5, 0], expected[5:-5], atol=2e-4)


def test_self_collision_filter_skips_parent_and_child(scene: mujoco.MjModel) -> None:
    allowed = checks.self_collision_filter(scene)
    g = {name: mujoco.mj_name2id(scene, mujoco.mjtObj.mjOBJ_GEOM, name)
         for name in ("floor", "r_thigh", "r_shin", "l_shin", "r_hip_block", "torso")}
    assert not allowed[g["r_thigh"], g["r_shin"]]            # parent and child
    assert not allowed[g["floor"], g["r_shin"]]              # the world is not the robot
    assert allowed[g["r_shin"], g["l_shin"]] and allowed[g["r_hip_block"], g["r_shin"]]
    assert allowed[g["torso"], g["l_shin"]]


def test_stance_ignores_a_still_foot_held_in_the_air(op3: RobotConfig,
                                                     scene: mujoco.MjModel) -> None:
    q = np.tile(op3.standing_q(), (61, 1))
    q[:, op3.index("l_hip_pitch")] -= 0.5          # left thigh forward
    q[:, op3.index("l_knee")] += 0.8               # left foot lifted, held still
    t = np.arange(61) / 30.0
    root_pos, root_quat = kinematics.floor_fit_root(scene, q, op3.joint_names)
    rep = kinematics.replay(scene, kinematics.trajectory_qpos(scene, q, op3.joint_names,
                                                               root_pos, root_quat))
    lift = rep.sites["l_heel"][:, 2].min() - rep.sites["r_heel"][:, 2].max()
    assert lift > 0.02
    stance = foot_stance(rep, t)
    assert not stance[:, 0].any() and stance[:, 1].all()


def test_skating_measures_how_far_the_stance_feet_slide(op3: RobotConfig) -> None:
    prep = prepare(op3, _traj(cases.sliding(op3)))
    rep = kinematics.replay(prep.model, prep.qpos)
    stance = foot_stance(rep, prep.t)
    assert stance.all()
    result = support.check_foot_skating(rep, prep.t, stance)
    assert result.value == pytest.approx(50.0, abs=0.5) and not result.passed


def test_inverse_dynamics_of_a_head_turn_is_inertia_times_acceleration(
        op3: RobotConfig) -> None:
    prep = prepare(op3, _traj(cases.jump(op3)))
    tau = torques.joint_torques(prep.model, prep.qpos, prep.t, prep.joint_names,
                                stance=np.ones((prep.t.size, 2), dtype=bool), smoothing_s=0.0)
    j = op3.index("head_pan")
    data = mujoco.MjData(prep.model)
    data.qpos[:] = prep.qpos[30]
    mujoco.mj_forward(prep.model, data)
    full = np.zeros((prep.model.nv, prep.model.nv))
    mujoco.mj_fullM(prep.model, data, full)
    dof = sm.joint_addresses(prep.model, ["head_pan"])["head_pan"].dof_adr
    accel = 0.5 * 30.0 * 30.0                       # one 0.5 rad step at 30 fps
    damping = prep.model.dof_damping[dof] * 0.5 * 0.5 * 30.0
    assert abs(tau[29, j]) == pytest.approx(full[dof, dof] * accel + damping, rel=0.05)
    assert np.abs(tau[:20, j]).max() < 1e-6


@pytest.mark.parametrize("depth", [1.0, 1.8])
def test_still_pose_torques_agree_with_the_simulated_servos(op3: RobotConfig,
                                                            depth: float) -> None:
    """Inverse dynamics of a still pose (standing, a deeper squat) vs the actuator torques
    after physics settles, both feet on the floor."""
    case = cases.standing(op3)
    for name in ("hip_pitch", "knee", "ank_pitch"):
        for side in "rl":
            case["q"][:, op3.index(f"{side}_{name}")] *= depth
    prep = prepare(op3, _traj(case))
    rep = kinematics.replay(prep.model, prep.qpos)
    stance = foot_stance(rep, prep.t)
    assert stance.all()
    tau = torques.joint_torques(prep.model, prep.qpos, prep.t, prep.joint_names, stance=stance)
    model = prep.model
    data = mujoco.MjData(model)
    pose = dict(zip(op3.joint_names, case["q"][0].tolist(), strict=True))
    z = sm.pelvis_height_on_floor(model, pose)
    sm.set_pose(model, data, pose, root_pos=(0, 0, z))
    sm.set_controls(model, data, pose)
    for _ in range(1000):
        mujoco.mj_step(model, data)
    addr = sm.joint_addresses(model, ["r_knee", "l_knee"])
    for name in ("r_knee", "l_knee"):
        sim_tau = data.actuator_force[addr[name].actuator_id]
        assert abs(sim_tau) == pytest.approx(abs(tau[0, op3.index(name)]), rel=0.25)
    knee = abs(tau[0, op3.index("r_knee")])
    assert knee > (0.5 if depth > 1 else 0.2)


def test_playback_of_standing_stays_up_and_tracks(op3: RobotConfig,
                                                  scene: mujoco.MjModel) -> None:
    case = cases.standing(op3, seconds=1.0)
    result = playback.play(scene, case["t"], case["q"], op3.joint_names)
    assert not result.fell and result.fell_at_s is None and result.warnings == {}
    assert result.qpos.shape == (31, scene.nq) and result.sim_time_s == pytest.approx(1.0)
    assert result.tracking_rmse_rad < 0.03 and result.max_tilt_deg < 10.0
    checks_ = playback.physics_checks(result, 1.0)
    assert [c.passed for c in checks_] == [True, True, True]


def test_playback_refuses_joints_it_cannot_drive(op3: RobotConfig,
                                                 scene: mujoco.MjModel) -> None:
    with pytest.raises(SimError, match="nope"):
        playback.play(scene, [0.0, 0.1], np.zeros((2, 1)), ["nope"])
    with pytest.raises(SimError, match="expected"):
        playback.play(scene, [0.0, 0.1], np.zeros((3, 20)), op3.joint_names)


def _inverse_dynamics_cop(model: mujoco.MjModel, qpos: np.ndarray, t: np.ndarray
                          ) -> np.ndarray:
    """Centre of pressure on z = 0 of the floor wrench the motion needs (mj_inverse)."""
    inv = copy.copy(model)
    inv.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    qvel, qacc = torques.coordinate_derivatives(inv, qpos, t)
    data = mujoco.MjData(inv)
    cop = np.zeros((t.size, 2))
    for k in range(t.size):
        data.qpos[:], data.qvel[:], data.qacc[:] = qpos[k], qvel[k], qacc[k]
        mujoco.mj_inverse(inv, data)
        force = data.qfrc_inverse[:3]                       # world frame, at the root
        rot = data.xmat[1].reshape(3, 3)
        moment = rot @ data.qfrc_inverse[3:6]               # root body frame -> world
        origin = data.qpos[:3]
        cop[k, 0] = origin[0] - (moment[1] + origin[2] * force[0]) / force[2]
        cop[k, 1] = origin[1] + (moment[0] - origin[2] * force[1]) / force[2]
    return cop


def test_cart_table_zmp_agrees_with_the_inverse_dynamics_cop(op3: RobotConfig) -> None:
    """A rigid sway (pose fixed, root swinging 1.5 cm at 1.2 Hz): both ZMPs coincide."""
    case = cases.standing(op3, seconds=2.0)
    n = case["t"].size
    z = sm.pelvis_height_on_floor(sm.load_scene(), op3.standing_dict())
    w = 2 * np.pi * 1.2
    root = np.tile([0.0, 0.0, z], (n, 1))
    root[:, 0] = 0.015 * np.sin(w * case["t"])
    root[:, 1] = 0.010 * np.sin(2 * w * case["t"])
    case["root_pos"] = root
    prep = prepare(op3, _traj(case))
    rep = kinematics.replay(prep.model, prep.qpos)
    zmp = support.zmp_cart_table(rep.com, prep.t)
    cop = _inverse_dynamics_cop(prep.model, prep.qpos, prep.t)
    swing = np.abs(zmp[2:-2, 0] - rep.com[2:-2, 0]).max()
    assert swing > 0.01                                     # the dynamics matter here
    np.testing.assert_allclose(zmp[2:-2], cop[2:-2], atol=1.5e-3)


def test_smooth_head_swing_torque_is_inertia_and_damping_and_fails_when_too_fast(
        op3: RobotConfig) -> None:
    """A 1 Hz head swing: smoothed inverse dynamics = I a + b v; 0.8 rad needs > 3.28 N m."""
    for amp, passes in ((0.2, True), (0.8, False)):
        case = cases.standing(op3, seconds=2.0)
        w = 2 * np.pi * 1.0
        case["q"][:, op3.index("head_pan")] = amp * np.sin(w * case["t"])
        prep = prepare(op3, _traj(case))
        rep = kinematics.replay(prep.model, prep.qpos)
        tau = torques.joint_torques(prep.model, prep.qpos, prep.t, prep.joint_names,
                                    stance=foot_stance(rep, prep.t))
        j = op3.index("head_pan")
        dof = sm.joint_addresses(prep.model, ["head_pan"])["head_pan"].dof_adr
        data = mujoco.MjData(prep.model)
        data.qpos[:] = prep.qpos[0]
        mujoco.mj_forward(prep.model, data)
        full = np.zeros((prep.model.nv, prep.model.nv))
        mujoco.mj_fullM(prep.model, data, full)
        t = prep.t
        expected = (-full[dof, dof] * amp * w * w * np.sin(w * t)
                    + prep.model.dof_damping[dof] * amp * w * np.cos(w * t))
        inner = slice(10, -10)
        np.testing.assert_allclose(tau[inner, j], expected[inner],
                                   atol=0.03 * np.abs(expected).max())
        result = torques.check_joint_torques(tau, t, prep.joint_names, op3.torque_limits())
        assert result.passed is passes and "head_pan" in result.detail


def test_floor_forces_stay_inside_the_feet(op3: RobotConfig) -> None:
    """Standing: the feet carry the whole weight; leaning past the toes: they cannot."""
    for name, supported in (("standing", True), ("leaning", False)):
        prep = prepare(op3, _traj(cases.BUILDERS[name](op3)))
        both = np.ones((prep.t.size, 2), dtype=bool)
        terms = torques.joint_torque_terms(prep.model, prep.qpos, prep.t, prep.joint_names,
                                           stance=both)
        weight = float(sum(prep.model.body_mass)) * support.GRAVITY
        if supported:
            assert terms.residual_force.max() < 0.01 * weight
            assert terms.residual_moment.max() < 0.01
        else:
            assert terms.residual_moment[-10:].min() > 0.5     # CoM ~5 cm past the toes


def _stepping_replay(t: np.ndarray, slip: float) -> kinematics.Replay:
    """Feet alternating 0.6 s stances (sliding ``slip`` m) and 0.4 s low swings (8 mm)."""
    sites: dict[str, np.ndarray] = {}
    phase_t = t / t[-1] * 4.0                   # four 1-unit cycles whatever the duration
    for side, shift, y in (("l", 0.0, 0.05), ("r", 0.5, -0.05)):
        u = (phase_t + shift) % 1.0
        cycle = np.floor(phase_t + shift)
        swing = u >= 0.6
        s = np.clip((u - 0.6) / 0.4, 0.0, 1.0)
        x = (0.2 + slip) * cycle + 0.2 * s * s * (3 - 2 * s) + slip * np.minimum(u / 0.6, 1.0)
        z = np.where(swing, 0.008 * np.sin(np.pi * s), 0.0)
        for name, dx in (("heel", -0.06), ("toe", 0.06)):
            sites[f"{side}_{name}"] = np.stack([x + dx, np.full_like(x, y), z], axis=1)
    n = t.size
    return kinematics.Replay(np.zeros((n, 1)), sites, np.zeros((n, 3)), {})


def test_time_scaling_leaves_the_skating_unchanged() -> None:
    values: dict[bool, list[float]] = {True: [], False: []}
    for relative in (True, False):
        for duration in (4.0, 10.0):            # the same steps, then 2.5 x slower
            t = np.arange(int(duration * 60) + 1) / 60.0
            rep = _stepping_replay(t, slip=0.004)
            stance = foot_stance(rep, t, relative_speed=relative)
            values[relative].append(support.check_foot_skating(rep, t, stance).value)
    # 4 mm of slip plus the first, slow millimetres of each swing before lift-off
    assert 4.0 <= values[True][0] < 12.0
    assert values[True][1] == pytest.approx(values[True][0], rel=0.1)
    assert values[False][1] > 10 * values[False][0]     # absolute speeds: swing as stance


def test_the_report_is_typed_and_its_json_is_what_validate_writes(op3: RobotConfig,
                                                                  tmp_path: Path) -> None:
    import dataclasses
    import json

    from fpca_robot.cli import main
    from fpca_robot.errors import FpcaRobotError
    from fpca_robot.robot.trajectory import save_trajectory

    traj = _traj(cases.BUILDERS["outside_limits"](op3))
    report = validate_trajectory(op3, traj, physics=False, where="outside_limits")
    assert not report.passed and "position_limit" in report.hard_failures
    assert report.check("position_limit").passed is False
    with pytest.raises(FpcaRobotError, match="no check 'nope'.*position_limit"):
        report.check("nope")
    with pytest.raises(dataclasses.FrozenInstanceError):
        report.frames = 1  # type: ignore[misc]
    with pytest.raises(TypeError):
        report.peak_torque_nm["l_knee"] = 0.0  # type: ignore[index]
    path = tmp_path / "t.npz"
    save_trajectory(path, traj)
    out = tmp_path / "r.json"
    assert main(["validate", str(path), "--robot", "op3", "--no-physics",
                 "--json", str(out)]) == 1
    written = json.loads(out.read_text())
    expected = report.to_json()
    assert written["passed"] is False and written["hard_failures"] == expected["hard_failures"]
    assert [c["name"] for c in written["checks"]] == [c.name for c in report.checks]
    assert written["checks"][0]["value"] == pytest.approx(expected["checks"][0]["value"])
