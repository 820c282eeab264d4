"""Limit-aware synthesis: the nearest coefficients whose motion is inside the robot's limits.

The model is fitted on the built-in demo walks retargeted onto the OP3 (map method, time
scaled); the limits are the OP3's. The oracle constraints are rebuilt here from the model's
affine map and the playback frames, and quadprog (another dual active-set QP solver)
checks optimality and infeasibility.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import quadprog
from hypothesis import event, given, settings
from hypothesis import strategies as st

from fpca_robot.cli import main, robot_synth
from fpca_robot.cli.robot_synth import add_robot_options, run_robot_synth, wants_robot
from fpca_robot.demo.family import generate_family
from fpca_robot.errors import InfeasibleMotionError, SynthesisError
from fpca_robot.model import limits_qp
from fpca_robot.model.limit_constraints import build_constraints
from fpca_robot.model.limits_qp import respect_limits
from fpca_robot.model.robot_file import save_robot_model
from fpca_robot.model.robot_model import RobotMotionModel
from fpca_robot.retarget import retarget
from fpca_robot.robot import load_robot
from fpca_robot.robot.trajectory import Trajectory, load_trajectory

ROBOT = load_robot("op3")
LO, HI = ROBOT.position_limits()
VEL = ROBOT.velocity_limits()
TOL = 1e-9
N_CHECK = 200


@pytest.fixture(scope="module")
def walks() -> list[Trajectory]:
    clips = generate_family(families=("walk",), clips_per_family=6)
    return [retarget(m, ROBOT, "map", time_scale=True).trajectory for m in clips]


@pytest.fixture(scope="module")
def model(walks: list[Trajectory]) -> RobotMotionModel:
    return RobotMotionModel.fit_trajectories(walks, n_components=4)


def oracle_rows(model: RobotMotionModel, duration: float, fps: float, cycles: int,
                lo: np.ndarray = LO) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``A alpha >= b`` for every limit at the dense grid, the frames and frame steps."""
    n = round(cycles * duration * fps)
    tau_f = np.mod(np.arange(n) / fps / duration, 1.0)
    tau = np.concatenate([np.arange(N_CHECK) / N_CHECK, tau_f])
    off, comps = model.linear_map(tau)
    d_off, d_comps = model.linear_map(tau, derivative=1)
    d_off, d_comps = d_off / duration, d_comps / duration
    f_off, f_comps = model.linear_map(tau_f)
    s_off, s_comps = np.diff(f_off, axis=0) * fps, np.diff(f_comps, axis=1) * fps
    m = model.n_components
    rows, rhs = [], []
    for o, c, low, high in ((off, comps, lo, HI), (d_off, d_comps, -VEL, VEL),
                            (s_off, s_comps, -VEL, VEL)):
        a = c.reshape(m, -1).T
        rows += [a, -a]
        rhs += [(low - o).ravel(), (o - high).ravel()]
    return np.vstack(rows), np.concatenate(rhs), tau_f


def inside(model: RobotMotionModel, alpha: np.ndarray, duration: float, fps: float,
           cycles: int, tol: float) -> bool:
    a, b, _ = oracle_rows(model, duration, fps, cycles)
    return bool(np.all(a @ alpha - b >= -tol))


def quadprog_solve(a: np.ndarray, b: np.ndarray, target: np.ndarray,
                   weight: np.ndarray) -> np.ndarray:
    """min sum weight_i (x_i - target_i)^2 s.t. a x >= b (raises ValueError if infeasible)."""
    g = np.diag(weight)
    return np.asarray(quadprog.solve_qp(g, g @ target, a.T.copy(), b, 0)[0])


@settings(max_examples=40, deadline=None)
@given(u=st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4),
       duration=st.floats(1.0, 2.5), fps=st.sampled_from([30.0, 60.0, 125.0]),
       cycles=st.integers(1, 2))
def test_output_within_limits_for_any_coefficients(model: RobotMotionModel, u: list[float],
                                                   duration: float, fps: float,
                                                   cycles: int) -> None:
    request = 5.0 * model.stddevs * np.asarray(u)
    a, b, _ = oracle_rows(model, duration, fps, cycles)
    feasible_request = bool(np.all(a @ request - b >= 0.0))
    try:
        alpha, report = respect_limits(model, request, duration, LO, HI, VEL,
                                       n_check=N_CHECK, fps=fps, cycles=cycles)
    except InfeasibleMotionError as exc:
        event("infeasible")
        assert exc.joint in model.joint_names and exc.joint in str(exc)
        assert exc.time is not None and 0.0 <= exc.time < duration
        with pytest.raises(ValueError, match="inconsistent"):
            quadprog_solve(a, b, request, np.ones(4))
        return
    traj = model.synthesize(alpha, duration=duration, fps=fps, cycles=cycles)
    q = traj.q
    assert np.all(q >= LO - TOL) and np.all(q <= HI + TOL)
    assert np.all(np.abs(np.diff(q, axis=0)) * fps <= VEL + TOL)
    _, tau = model.frame_times(duration, fps, cycles)
    assert np.all(np.abs(model.joint_curves(alpha, tau, 1)) / duration <= VEL + TOL)
    assert inside(model, alpha, duration, fps, cycles, TOL)
    event("request feasible" if feasible_request else "request moved")
    if feasible_request:
        assert not report.changed
        assert alpha.tobytes() == request.tobytes()
        unconstrained = model.synthesize(request, duration=duration, fps=fps, cycles=cycles)
        assert q.tobytes() == unconstrained.q.tobytes()
    else:
        assert report.changed and report.active
        best = quadprog_solve(a, b, request, np.ones(4))
        assert np.linalg.norm(alpha - request) == pytest.approx(
            np.linalg.norm(best - request), rel=1e-6, abs=1e-9)
        np.testing.assert_allclose(alpha, best, atol=1e-6 * max(1.0, np.abs(best).max()))


def test_feasible_request_is_returned_exactly(model: RobotMotionModel) -> None:
    request = np.array([0.01, -0.02, 0.003, 0.0])
    alpha, report = respect_limits(model, request, 1.8, LO, HI, VEL, fps=60.0)
    assert alpha.tobytes() == request.tobytes() and alpha is not request
    assert not report.changed and report.distance == 0.0 and report.active == {}
    assert report.requested_excess["position"] < 0 and report.max_velocity_ratio < 1


def test_pose_pca_dtw_model(walks: list[Trajectory]) -> None:
    pose_model = RobotMotionModel.fit_trajectories(walks, n_components=3, pose_dims=6,
                                                   dtw=True)
    request = 5.0 * pose_model.stddevs * np.array([1.0, -1.0, 1.0])
    duration, fps = 1.7, 60.0
    alpha, report = respect_limits(pose_model, request, duration, LO, HI, VEL, fps=fps)
    assert report.changed
    assert inside(pose_model, alpha, duration, fps, 1, TOL)
    a, b, _ = oracle_rows(pose_model, duration, fps, 1)
    np.testing.assert_allclose(alpha, quadprog_solve(a, b, request, np.ones(3)), atol=1e-7)


def test_mahalanobis_metric_is_weighted_nearest(model: RobotMotionModel) -> None:
    request = 5.0 * model.stddevs * np.array([1.0, -1.0, 1.0, -1.0])
    duration, fps = 1.7, 60.0
    a, b, _ = oracle_rows(model, duration, fps, 1)
    alpha, report = respect_limits(model, request, duration, LO, HI, VEL, fps=fps,
                                   metric="mahalanobis")
    assert report.changed and report.metric == "mahalanobis"
    best = quadprog_solve(a, b, request, 1.0 / model.stddevs ** 2)
    np.testing.assert_allclose(alpha, best, atol=1e-7)
    euclid, _ = respect_limits(model, request, duration, LO, HI, VEL, fps=fps)
    assert np.linalg.norm(euclid - request) <= np.linalg.norm(alpha - request) + 1e-12


def test_mean_violating_an_unfixable_limit_names_joint(model: RobotMotionModel) -> None:
    # No training walk turns the hip yaw: no eigen-motion can move it off 0.
    j = model.joint_names.index("l_hip_yaw")
    lo = LO.copy()
    lo[j] = 0.05
    with pytest.raises(InfeasibleMotionError, match=r"joint l_hip_yaw .* t = ") as info:
        respect_limits(model, np.zeros(4), 1.8, lo, HI, VEL, fps=60.0)
    assert info.value.joint == "l_hip_yaw"
    assert info.value.time is not None and 0.0 <= info.value.time < 1.8
    assert "position 0 rad stays outside [0.05, 1.414]" in str(info.value)
    a, b, _ = oracle_rows(model, 1.8, 60.0, 1, lo=lo)
    with pytest.raises(ValueError, match="inconsistent"):
        quadprog_solve(a, b, np.zeros(4), np.ones(4))


def test_too_fast_cycle_names_the_joint_that_cannot_keep_up(model: RobotMotionModel) -> None:
    with pytest.raises(InfeasibleMotionError, match="longer than 0.6 s") as info:
        respect_limits(model, np.zeros(4), 0.6, LO, HI, VEL, fps=60.0)
    err = info.value
    assert err.joint in ("l_knee", "r_knee", "l_ank_pitch", "r_ank_pitch", "l_hip_pitch",
                         "r_hip_pitch")
    assert f"joint {err.joint} " in str(err) and "rad/s" in str(err)
    assert err.time is not None and 0.0 <= err.time < 0.6
    # The named joint at the named time really is too fast at the least-violating
    # coefficients: at the mean its speed there exceeds the limit.
    speed = np.abs(model.joint_curves(np.zeros(4), [err.time / 0.6], 1) / 0.6)
    assert speed[0, model.joint_names.index(err.joint)] > VEL[0]


def test_bad_inputs(model: RobotMotionModel) -> None:
    lo = LO.copy()
    lo[3] = HI[3]
    with pytest.raises(SynthesisError, match="l_sho_roll: q_min"):
        respect_limits(model, [0.0], 1.5, lo, HI, VEL)
    with pytest.raises(SynthesisError, match="q_max has shape"):
        respect_limits(model, [0.0], 1.5, LO, HI[:3], VEL)
    with pytest.raises(SynthesisError, match="qdot_max .* not positive"):
        respect_limits(model, [0.0], 1.5, LO, HI, -VEL)
    with pytest.raises(SynthesisError, match="metric"):
        respect_limits(model, [0.0], 1.5, LO, HI, VEL, metric="l1")
    with pytest.raises(SynthesisError, match="duration"):
        respect_limits(model, [0.0], 0.0, LO, HI, VEL)
    with pytest.raises(SynthesisError, match="n_check"):
        respect_limits(model, [0.0], 1.5, LO, HI, VEL, n_check=1)
    with pytest.raises(SynthesisError, match="5 coefficients"):
        respect_limits(model, np.zeros(5), 1.5, LO, HI, VEL)


def test_constraint_rows_match_the_synthesized_motion(model: RobotMotionModel) -> None:
    alpha = model.stddevs * np.array([2.0, -1.0, 0.5, 1.0])
    cons = build_constraints(model, 1.4, LO, HI, VEL, fps=50.0, cycles=2)
    q = model.synthesize(alpha, duration=1.4, fps=50.0, cycles=2).q
    values = cons.values(alpha)
    steps = values[cons.kind == 2].reshape(-1, model.n_joints)
    # 70 frames per cycle: 70 distinct steps, the last one into the second cycle.
    np.testing.assert_allclose(steps / 50.0, np.diff(q[:71], axis=0), rtol=0, atol=1e-12)
    assert cons.n_check == len(np.unique(np.round(np.r_[np.arange(200) / 200,
                                                        np.arange(70) / 70], 12)))


# -- command line -----------------------------------------------------------------------


@pytest.fixture()
def model_file(model: RobotMotionModel, tmp_path: Path) -> Path:
    path = tmp_path / "walk_robot.npz"
    save_robot_model(model, path)
    return path


def test_robot_synth_respect_limits(model: RobotMotionModel, model_file: Path, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "traj.npz"
    coef = ",".join(str(v) for v in 5 * model.stddevs * np.array([1, -1, 1, -1]))
    assert main(["robot-synth", str(model_file), "--robot", "configs/op3.toml", f"--coef={coef}",
                 "--respect-limits", "--fps", "100", "--cycles", "2", "-o", str(out),
                 "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["respect_limits"] and rep["limits"]["changed"] and rep["within_limits"]
    assert rep["max_velocity_ratio"] <= 1.0 and rep["out_of_limit_samples"] == {}
    traj = load_trajectory(out)
    assert traj.n_frames == rep["frames"] == round(2 * rep["duration_s"] * 100)
    assert np.all(traj.q >= LO - TOL) and np.all(traj.q <= HI + TOL)
    # Without --respect-limits the same request leaves the limits, reported, not clipped.
    raw = tmp_path / "raw.npz"
    assert main(["robot-synth", str(model_file), f"--coef={coef}", "--fps", "100", "-o",
                 str(raw)]) == 0
    captured = capsys.readouterr()
    assert "warning" in captured.err and "--respect-limits" in captured.err
    assert np.abs(np.diff(load_trajectory(raw).q, axis=0)).max() * 100 > VEL.max()


def test_robot_synth_infeasible_is_one_line_exit_2(model_file: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "never.npz"
    assert main(["robot-synth", str(model_file), "--respect-limits", "--duration", "0.5",
                 "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("fpca-robot robot-synth: error: no coefficients keep joint ")
    assert "\n" not in err and "t = " in err
    assert not out.exists()


def test_robot_synth_refuses_human_model_and_bvh_output(tmp_path: Path, model_file: Path,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    human = tmp_path / "human.npz"
    np.savez(human, format=np.asarray("fpca-robot-model"), version=np.asarray(1))
    assert main(["robot-synth", str(human), "-o", str(tmp_path / "t.npz")]) == 2
    assert "robot-fit" in capsys.readouterr().err
    assert main(["robot-synth", str(model_file), "-o", str(tmp_path / "t.bvh")]) == 2
    assert ".npz" in capsys.readouterr().err


def test_synth_wiring_contract(model_file: Path, tmp_path: Path,
                               capsys: pytest.CaptureFixture[str]) -> None:
    """How ``synth --robot ... --respect-limits`` hands over to this module."""
    from fpca_robot.cli.fit import add_synth_arguments

    parser = argparse.ArgumentParser(prog="synth")
    add_synth_arguments(parser)
    add_robot_options(parser)
    out = tmp_path / "traj.npz"
    args = parser.parse_args([str(model_file), "--coef", "0.1,-0.05", "--robot", "op3",
                              "--respect-limits", "-o", str(out)])
    assert wants_robot(args)
    assert run_robot_synth(args) == 0
    assert load_trajectory(out).joint_names == ROBOT.joint_names
    assert "robot-synth (coefficients)" in capsys.readouterr().out
    plain = parser.parse_args([str(model_file), "--coef", "0.1", "-o", "x.bvh"])
    assert not wants_robot(plain)
    keyed = parser.parse_args([str(model_file), "--key-pose", "0.5:1", "--robot", "op3",
                               "-o", str(out)])
    with pytest.raises(SynthesisError, match="--key-pose is not available with --robot"):
        run_robot_synth(keyed)
    assert robot_synth.METRICS == limits_qp.METRICS


def test_model_joint_order_differs_from_robot(model: RobotMotionModel, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    flipped = dataclasses.replace(model, joint_names=model.joint_names[::-1],
                                  pose_mean=model.pose_mean[::-1],
                                  pose_components=model.pose_components[::-1],
                                  reference=model.reference[:, ::-1])
    path = tmp_path / "flipped.npz"
    save_robot_model(flipped, path)
    coef = ",".join(str(v) for v in 5 * model.stddevs * np.array([1, -1, 1, -1]))
    outs = []
    for k, src in enumerate((path, tmp_path / "orig.npz")):
        if k == 1:
            save_robot_model(model, src)
        out = tmp_path / f"t{k}.npz"
        assert main(["robot-synth", str(src), f"--coef={coef}", "--respect-limits", "-o",
                     str(out), "--json"]) == 0
        outs.append((json.loads(capsys.readouterr().out), load_trajectory(out)))
    (rep_f, traj_f), (rep_o, traj_o) = outs
    assert traj_f.joint_names == traj_o.joint_names == ROBOT.joint_names
    np.testing.assert_allclose(rep_f["alpha"], rep_o["alpha"], atol=1e-9)
    np.testing.assert_allclose(traj_f.q, traj_o.q, atol=1e-9)
