"""``fpca-robot validate`` and ``view``: table, JSON, exit status, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import validation_cases as cases

from fpca_robot.cli import main
from fpca_robot.demo.family import generate_clip
from fpca_robot.retarget import retarget
from fpca_robot.robot import load_robot
from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.trajectory import save_trajectory


@pytest.fixture(scope="module")
def op3() -> RobotConfig:
    return load_robot("op3")


@pytest.fixture(scope="module")
def files(op3: RobotConfig, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("trajectories")
    return {name: cases.save_case(folder / f"{name}.npz", build(op3))
            for name, build in cases.BUILDERS.items()}


def test_standing_passes_with_a_table_and_a_json_file(files: dict[str, Path], tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    out = tmp_path / "report.json"
    assert main(["validate", str(files["standing"]), "--robot", "configs/op3.toml",
                 "--json", str(out)]) == 0
    table = capsys.readouterr().out
    assert "result: PASSED" in table and "physics_upright" in table and "x real time" in table
    report = json.loads(out.read_text())
    assert report["passed"] is True and report["fell_at_s"] is None
    names = [c["name"] for c in report["checks"]]
    assert names == ["position_limit", "velocity_limit", "acceleration_limit",
                     "self_collision", "floor_penetration", "foot_skating", "zmp_support",
                     "zmp_outside", "joint_torque", "physics_upright",
                     "physics_tracking_rmse", "physics_max_tilt"]
    for check in report["checks"]:
        assert {"name", "value", "threshold", "unit", "passed", "hard"} <= set(check)
        assert check["passed"] is True
    assert set(report["peak_torque_nm"]) == set(report["stall_torque_nm"]) == \
        set(load_robot("op3").joint_names)


@pytest.mark.parametrize("name", ["sinking", "jump", "outside_limits"])
def test_a_failed_hard_check_exits_1_and_names_it(files: dict[str, Path], name: str,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", str(files[name]), "--json", "-", "--no-physics"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert set(report["hard_failures"]) == cases.HARD_FAILURES[name]
    assert report["passed"] is False and report["physics"] is None
    assert not any(c["name"].startswith("physics") for c in report["checks"])


def test_a_fall_exits_1_with_the_time_in_the_table(files: dict[str, Path],
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", str(files["leaning"])]) == 1
    table = capsys.readouterr().out
    assert "FAILED (physics_upright)" in table and "fell at t = " in table
    assert "zmp_support" in table.split("warnings:")[1]


def test_joints_in_another_order_are_matched_by_name(op3: RobotConfig, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]
                                                     ) -> None:
    case = cases.standing(op3, seconds=0.5)
    order = np.arange(op3.n_joints)[::-1]
    case["q"] = case["q"][:, order]
    case["joint_names"] = case["joint_names"][order]
    path = cases.save_case(tmp_path / "reversed.npz", case)
    assert main(["validate", str(path), "--json", "-"]) == 0
    assert json.loads(capsys.readouterr().out)["passed"] is True


def _bad_input(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and len(captured.err.strip().splitlines()) == 1
    return captured.err


def test_bad_input_is_one_line_and_exit_2(op3: RobotConfig, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    report = tmp_path / "report.json"
    err = _bad_input(["validate", str(tmp_path / "missing.npz"), "--json", str(report)], capsys)
    assert "missing.npz" in err
    case = cases.standing(op3, seconds=0.5)
    case["joint_names"] = np.array([*case["joint_names"][:-1], "tail"])
    wrong = cases.save_case(tmp_path / "wrong.npz", case)
    err = _bad_input(["validate", str(wrong), "--json", str(report)], capsys)
    assert "joint_names" in err and "tail" in err and "head_tilt" in err
    junk = tmp_path / "junk.npz"
    junk.write_text("not a zip")
    err = _bad_input(["validate", str(junk)], capsys)
    assert "junk.npz" in err
    err = _bad_input(["validate", str(wrong), "--robot", str(tmp_path / "nobot.toml")], capsys)
    assert "nobot.toml" in err
    assert not report.exists() and not list(tmp_path.glob(".report.json*"))


def test_view_without_a_display_says_so(files: dict[str, Path],
                                        monkeypatch: pytest.MonkeyPatch,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    err = _bad_input(["view", str(files["standing"])], capsys)
    assert "no display" in err and "render" in err


def test_help_teaches(capsys: pytest.CaptureFixture[str]) -> None:
    for command in ("validate", "render", "view"):
        with pytest.raises(SystemExit) as stop:
            main([command, "--help"])
        assert stop.value.code == 0
        text = capsys.readouterr().out
        assert "examples:" in text and f"fpca-robot {command} walk.npz" in text


def test_a_retargeted_walk_end_to_end(op3: RobotConfig, tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    """Built-in walk -> retarget (foot IK) -> validate: the report is complete and the
    limits the retargeter guarantees hold."""
    walk = retarget(generate_clip("walk", seed=0, n_cycles=3, fps=30.0), op3, "ik")
    traj = tmp_path / "walk.npz"
    save_trajectory(traj, walk.trajectory)
    out = tmp_path / "walk.json"
    status = main(["validate", str(traj), "--json", str(out)])
    report = json.loads(out.read_text())
    assert status == (0 if report["passed"] else 1)
    assert report["root_source"] == "trajectory" and report["frames"] == 90
    checks = {c["name"]: c for c in report["checks"]}
    assert checks["position_limit"]["passed"] and checks["velocity_limit"]["passed"]
    stance = checks["foot_skating"]["detail"]
    assert "stance phase(s)" in stance and int(stance.split(";")[1].split()[0]) >= 5
    assert report["physics"]["sim_time_s"] > 0.5
    assert (report["fell_at_s"] is None) == checks["physics_upright"]["passed"]
    assert "result:" in capsys.readouterr().out
