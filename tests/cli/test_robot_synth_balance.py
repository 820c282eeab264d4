"""``robot-synth --balance``: a robot model's synthesized walk re-planned for balance."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from robot_walk_model import ik_walk_model

from fpca_robot.cli import main
from fpca_robot.robot import load_robot
from fpca_robot.robot.config import RobotConfig


@pytest.fixture(scope="module")
def robot() -> RobotConfig:
    return load_robot("op3")


@pytest.fixture(scope="module")
def walk_model(tmp_path_factory: pytest.TempPathFactory, robot: RobotConfig) -> Path:
    """A robot model of four built-in walk cycles retargeted by foot IK (not balanced)."""
    return ik_walk_model(tmp_path_factory.mktemp("robot_walk_model"), robot)


def test_robot_synth_balance_writes_a_walk_the_robot_walks(
        walk_model: Path, robot: RobotConfig, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    from fpca_robot.robot.trajectory import load_trajectory
    from fpca_robot.validation.validate import validate_trajectory

    out = tmp_path / "balanced.npz"
    code = main(["robot-synth", str(walk_model), "--balance", "--cycles", "3", "-o", str(out),
                 "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    rep = json.loads(captured.out)
    assert rep["mode"] == "mean" and rep["cycles"] == 3
    assert 10.0 <= rep["zmp_margin_mm"] <= 13.0  # the [balance] table's 12 mm margin
    assert 0.1 < rep["stride_scale"] <= 0.5
    assert rep["speed_m_per_s"] > 0.01
    bal = rep["balance"]
    assert bal["footfalls"] >= 4 and bal["planned_distance_m"] > 0.12
    # --balance implies the torque pacing: each phase paced for its peak torque
    assert rep["pacing"]["peak_torque_ratio"] <= 1.0 + 1e-6
    assert rep["within_limits"] and rep["max_velocity_ratio"] <= 1.0
    assert rep["synthesized"]["fps"] == 30.0 and rep["fps"] == 50.0
    traj = load_trajectory(out)
    assert traj.joint_names == robot.joint_names and traj.fps == 50.0
    assert traj.root_pos is not None and traj.goal_offset is not None
    assert rep["frames"] == traj.n_frames and rep["duration_s"] == pytest.approx(traj.duration)
    # it walks in physics, closed loop, the whole way along its plan, every hard check kept
    report = validate_trajectory(robot, traj, stabilizer=True).to_json()
    assert report["hard_failures"] == [], report["hard_failures"]
    phys = report["physics"]
    assert phys["upright_s"] >= phys["duration_s"] - 1e-6 and phys["stabilizer"]
    assert phys["steps"] >= 3
    assert phys["distance_m"] >= 0.8 * phys["planned_distance_m"]


def test_robot_synth_balance_text_summary_and_refusals(
        walk_model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from fpca_robot.balance.robot_walk import robot_source
    from fpca_robot.errors import RetargetError
    from fpca_robot.robot.trajectory import Trajectory

    robot = load_robot("op3")
    q = np.tile(robot.standing_q(), (10, 1))
    shuffled = tuple(reversed(robot.joint_names))
    with pytest.raises(RetargetError, match="in its order"):
        robot_source(Trajectory.from_samples(q, shuffled, 30.0), robot)
    with pytest.raises(RetargetError, match="3 frame"):
        robot_source(Trajectory.from_samples(q[:3], robot.joint_names, 30.0), robot)
    # a model of two joints cannot be balanced: one line, exit 2, nothing written
    from fpca_robot.model.robot_file import save_robot_model
    from fpca_robot.model.robot_model import RobotMotionModel

    tau = np.arange(20) / 20
    clips = [np.stack([a * np.sin(2 * np.pi * tau), a * np.cos(2 * np.pi * tau)], axis=1)
             for a in (0.1, 0.2, 0.3)]
    small = tmp_path / "two_joints.npz"
    save_robot_model(RobotMotionModel.fit(clips, ["l_knee", "r_knee"], [1.0] * 3, n_basis=5,
                                          n_components=1), small)
    out = tmp_path / "no.npz"
    assert main(["robot-synth", str(small), "--balance", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--balance needs a model of every joint" in err[0], err
    assert main(["robot-synth", str(walk_model), "--torque-scale", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--torque-scale needs --balance" in err[0], err
    assert not out.exists()


def test_a_model_of_balanced_cycles_is_balanced_again_with_its_stride_scaled_again(
        robot: RobotConfig, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The demo's live model (closed cycles of balanced walks, servo goals) synthesizes a walk
    that is already quasi-static; --balance re-plans it from its own contacts, the stride
    scaled by the [balance] table's factor once more, and it still walks."""
    from fpca_robot.demo.robot_model import fit_live_model
    from fpca_robot.model.robot_file import save_robot_model
    from fpca_robot.robot.trajectory import load_trajectory
    from fpca_robot.validation.validate import validate_trajectory

    model, _ = fit_live_model(robot)
    path, out = tmp_path / "live.npz", tmp_path / "again.npz"
    save_robot_model(model, path)
    code = main(["robot-synth", str(path), "--balance", "--cycles", "3", "-o", str(out),
                 "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    rep = json.loads(captured.out)
    assert rep["stride_scale"] == pytest.approx(0.5)  # the configured factor, applied again
    assert rep["balance"]["footfalls"] >= 4
    phys = validate_trajectory(robot, load_trajectory(out), stabilizer=True).to_json()["physics"]
    assert phys["upright_s"] >= phys["duration_s"] - 1e-6
    assert phys["steps"] >= rep["balance"]["footfalls"]
    print("twice balanced:", {k: phys[k] for k in ("duration_s", "steps", "distance_m",
                                                   "planned_distance_m")})
    # its steps are a quarter of the source's (2-3 cm), so the servos' lag costs a larger
    # share of each: less of the planned distance is covered than the 95 % of full steps
    assert phys["distance_m"] >= 0.75 * phys["planned_distance_m"]
