"""``sweep --balance``: every point's walk re-planned for balance, validated closed loop."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from robot_walk_model import ik_walk_model

from fpca_robot.cli import main
from fpca_robot.robot import load_robot
from fpca_robot.robot.config import RobotConfig
from fpca_robot.sweep.run import SweepOptions, evaluate_point, load_setup


@pytest.fixture(scope="module")
def robot() -> RobotConfig:
    return load_robot("op3")


@pytest.fixture(scope="module")
def walk_model(tmp_path_factory: pytest.TempPathFactory, robot: RobotConfig) -> Path:
    """A robot model of four built-in walk cycles retargeted by foot IK (not balanced)."""
    return ik_walk_model(tmp_path_factory.mktemp("robot_walk_model"), robot)


def test_sweep_balance_reports_the_plan_per_point(walk_model: Path, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sweep"
    code = main(["sweep", str(walk_model), "--grid", "0:0:1", "--axes", "1", "--balance",
                 "--cycles", "2", "--jobs", "1", "-o", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "balanced at 1/1 points (stabilizer on)" in captured.out
    rep = json.loads((out / "sweep.json").read_text())
    assert rep["options"]["balance"] and rep["options"]["stabilizer"]
    assert rep["options"]["cycles"] == 2
    (point,) = rep["points"]
    assert point["error"] is None, point["error"]
    assert set(point["hard_failures"]) <= {"joint_torque"}  # no --torque-scale
    assert point["checks"]["physics_upright"]["passed"]
    assert 10.0 <= point["zmp_margin_mm"] <= 13.0 and 0.0 < point["stride_scale"] <= 0.5
    assert point["speed_m_per_s"] > 0.01 and point["time_scale"] > 1.0
    with open(out / "sweep.csv", newline="", encoding="utf-8") as fh:
        (row,) = list(csv.DictReader(fh))
    assert float(row["zmp_margin_mm"]) == pytest.approx(point["zmp_margin_mm"])
    assert float(row["speed_m_per_s"]) == pytest.approx(point["speed_m_per_s"])


def test_a_jog_point_is_an_error_point_naming_the_flight(tmp_path: Path,
                                                         robot: RobotConfig) -> None:
    from fpca_robot.demo.family import generate_family
    from fpca_robot.model.motion_file import save_model
    from fpca_robot.model.motion_model import MotionModel

    path = tmp_path / "jog.npz"
    save_model(MotionModel.fit(generate_family(families=("jog",), clips_per_family=3, seed=1),
                               n_components=2), path)
    options = SweepOptions(balance=True, stabilizer=True, cycles=2)
    point = evaluate_point(load_setup(str(path), robot, options), options, 0, np.zeros(2))
    assert not point.passed and point.checks == ()
    assert point.error is not None and point.error.startswith("not balanced: ")
    assert "double support" in point.error or "flight" in point.error
    assert point.zmp_margin_mm is None


def test_torque_scale_of_a_robot_model_needs_balance(walk_model: Path,
                                                     robot: RobotConfig) -> None:
    from fpca_robot.sweep.run import SweepError

    with pytest.raises(SweepError, match="--torque-scale of a robot model needs --balance"):
        load_setup(str(walk_model), robot, SweepOptions(torque_scale=True))
