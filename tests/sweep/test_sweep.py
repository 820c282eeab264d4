"""Sweeps over the coefficient plane: grid parsing, parallel runs, output files, interrupts."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fpca_robot.cli import main
from fpca_robot.sweep import run as sweep
from fpca_robot.sweep.run import SweepError, SweepOptions, evaluate_point, load_setup, parse_grid

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def human_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from fpca_robot.demo.family import generate_family
    from fpca_robot.model.motion_file import save_model
    from fpca_robot.model.motion_model import MotionModel

    path = tmp_path_factory.mktemp("sweep_model") / "model.npz"
    clips = generate_family(families=("walk", "jog"), clips_per_family=3, seed=2)
    save_model(MotionModel.fit(clips, n_components=2), path)
    return path


@pytest.fixture(scope="module")
def robot_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from fpca_robot.demo.family import generate_family
    from fpca_robot.model.robot_file import save_robot_model
    from fpca_robot.model.robot_model import RobotMotionModel
    from fpca_robot.retarget import retarget
    from fpca_robot.robot import load_robot

    robot = load_robot("op3")
    clips = generate_family(families=("walk",), clips_per_family=4, seed=5, fps=30.0)
    trajs = [retarget(c, robot, "map").trajectory for c in clips]
    path = tmp_path_factory.mktemp("sweep_robot_model") / "robot_model.npz"
    save_robot_model(RobotMotionModel.fit_trajectories(trajs, names=[c.name for c in clips],
                                                       n_components=2), path)
    return path


def _read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


# -- grid specifications -------------------------------------------------------------------


def test_paper_grid_is_twelve_points_over_two_sd_first_coefficient_fastest() -> None:
    grid = parse_grid("4x3")
    assert grid.shape == (4, 3)
    np.testing.assert_allclose(grid.axes[0], [-2, -2 / 3, 2 / 3, 2])
    np.testing.assert_allclose(grid.axes[1], [-2, 0, 2])
    pts = grid.points()
    assert pts.shape == (12, 2)
    np.testing.assert_allclose(pts[:4, 1], -2.0)
    np.testing.assert_allclose(pts[:4, 0], grid.axes[0])
    np.testing.assert_allclose(pts[4], [-2.0, 0.0])


@pytest.mark.parametrize(("spec", "kwargs", "shape", "corner"), [
    ("-2:2:5", {}, (5, 5), (-2.0, -2.0)),
    ("-1:3:3", {"n_axes": 3}, (3, 3, 3), (-1.0, -1.0, -1.0)),
    ("-2:2:5,-1:1:3", {}, (5, 3), (-2.0, -1.0)),
    ("3", {"extent": 1.5}, (3, 3), (-1.5, -1.5)),
    ("2x1x3", {}, (2, 1, 3), (-2.0, 0.0, -2.0)),
    ("1:1:1,4", {}, (1, 4), (1.0, -2.0)),
])
def test_grid_forms(spec: str, kwargs: dict[str, float], shape: tuple[int, ...],
                    corner: tuple[float, ...]) -> None:
    grid = parse_grid(spec, **kwargs)  # type: ignore[arg-type]
    assert grid.shape == shape
    pts = grid.points()
    assert pts.shape == (int(np.prod(shape)), len(shape))
    np.testing.assert_allclose(pts[0], corner)
    assert len({tuple(p) for p in pts}) == pts.shape[0]


@pytest.mark.parametrize("spec", ["", "4x", "x3", "a:b:3", "2:-2:3", "-2:2:0", "0x3",
                                  "-2:2", "1:2:3:4", "inf:2:3", "4x3,2"])
def test_bad_grid_specs_are_refused_with_the_spec_named(spec: str) -> None:
    with pytest.raises(SweepError, match="grid"):
        parse_grid(spec)


def test_cli_grid_error_is_one_line_exit_2_and_writes_nothing(
        human_model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    rc = main(["sweep", str(human_model), "--grid", "4x", "-o", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and "grid '4x'" in err and "Traceback" not in err
    assert not out.exists()


def test_more_axes_than_eigen_motions_is_an_error(human_model: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["sweep", str(human_model), "--grid", "2x2x2", "--no-physics", "-o",
               str(tmp_path / "o")])
    assert rc == 2
    assert "3 coefficients" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


# -- a sweep end to end --------------------------------------------------------------------


@pytest.fixture(scope="module")
def swept(human_model: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[int, Path]:
    outs = {}
    for jobs in (1, 2):
        out = tmp_path_factory.mktemp(f"sweep_jobs{jobs}")
        rc = main(["sweep", str(human_model), "--robot", "configs/op3.toml", "--grid", "2x2",
                   "--no-physics", "--jobs", str(jobs), "--cycles", "1", "-o", str(out)])
        assert rc == 0
        outs[jobs] = out
    return outs


def test_jobs_1_and_2_give_identical_tables(swept: dict[int, Path]) -> None:
    one, two = (swept[j] / "sweep.csv" for j in (1, 2))
    assert one.read_bytes() == two.read_bytes()
    a, b = (json.loads((swept[j] / "sweep.json").read_text()) for j in (1, 2))
    assert a["points"] == b["points"]
    assert (a["jobs"], b["jobs"]) == (1, 2)


def test_files_parse_and_agree(swept: dict[int, Path], human_model: Path) -> None:
    out = swept[2]
    assert sorted(p.name for p in out.iterdir()) == ["sweep.csv", "sweep.json", "sweep.png"]
    assert (out / "sweep.png").read_bytes()[:8] == PNG_MAGIC
    report = json.loads((out / "sweep.json").read_text())
    rows = _read_csv(out / "sweep.csv")
    assert len(rows) == len(report["points"]) == 4
    assert report["kind"] == "human" and report["robot"] == "op3"
    assert report["grid"]["shape"] == [2, 2]
    names = [c["name"] for c in report["checks"]]
    assert "position_limit" in names and "physics_upright" not in names
    std = np.asarray(report["stddevs"])
    for row, point in zip(rows, report["points"], strict=True):
        sd = [float(row["sd_1"]), float(row["sd_2"])]
        assert sd == point["sd"] and all(abs(v) == 2.0 for v in sd)
        np.testing.assert_allclose([float(row["alpha_1"]), float(row["alpha_2"])],
                                   np.asarray(sd) * std[:2])
        failed_hard = [n for n in names if row[f"{n}_pass"] == "False"
                       and next(c for c in report["checks"] if c["name"] == n)["hard"]]
        assert failed_hard == point["hard_failures"]
        assert row["passed"] == str(not failed_hard) == str(point["passed"])
        assert int(row["n_hard_failed"]) == len(failed_hard)
    assert report["summary"]["n_passed"] == sum(p["passed"] for p in report["points"])


def test_a_point_matches_synthesize_retarget_validate_by_hand(swept: dict[int, Path],
                                                            human_model: Path) -> None:
    from fpca_robot.model.motion_file import load_model
    from fpca_robot.model.synthesis import Synthesizer
    from fpca_robot.retarget import retarget
    from fpca_robot.robot import load_robot
    from fpca_robot.validation.validate import validate_trajectory

    report = json.loads((swept[1] / "sweep.json").read_text())
    point = report["points"][3]
    model = load_model(human_model)
    robot = load_robot("op3")
    alpha = np.asarray(point["sd"]) * np.sqrt(model.eigenvalues[:2])
    motion = Synthesizer(model).motion(alpha, cycles=1, fps=30.0)
    traj = retarget(motion, robot, "ik").trajectory
    direct = validate_trajectory(robot, traj, physics=False).to_json()
    assert point["frames"] == direct["frames"]
    assert point["hard_failures"] == direct["hard_failures"]
    for c in direct["checks"]:
        got = point["checks"][c["name"]]
        assert got["passed"] == c["passed"]
        assert got["value"] == pytest.approx(c["value"], rel=1e-9, abs=1e-12)


def test_robot_model_sweep_respects_limits(robot_model: Path, tmp_path: Path) -> None:
    from fpca_robot.robot import load_robot

    rc = main(["sweep", str(robot_model), "--grid", "-8:8:2,0:0:1", "--no-physics",
               "--respect-limits", "--duration", "1.6", "--jobs", "1", "--cycles", "1",
               "-o", str(tmp_path)])
    assert rc == 0
    report = json.loads((tmp_path / "sweep.json").read_text())
    assert report["kind"] == "robot"
    rows = _read_csv(tmp_path / "sweep.csv")
    assert "alpha_used_1" in rows[0] and len(rows) == 2
    setup = load_setup(str(robot_model), "op3", SweepOptions(respect_limits=True))
    lo, hi = load_robot("op3").position_limits()
    assert [p["error"] for p in report["points"]] == [None, None]
    moved = [p["alpha_used"] != p["alpha"] for p in report["points"]]
    assert moved[1], "+8 sd is outside the limits: the QP must move it"
    assert float(rows[1]["alpha_used_1"]) < float(rows[1]["alpha_1"])
    for point in report["points"]:
        assert point["checks"]["position_limit"]["passed"]
        assert point["checks"]["velocity_limit"]["passed"]
        traj = setup.model.synthesize(point["alpha_used"], duration=1.6, fps=30.0)
        q = traj.q[:, [traj.joint_names.index(n) for n in load_robot("op3").joint_names]]
        assert np.all((q >= lo - 1e-6) & (q <= hi + 1e-6))


def test_respect_limits_with_a_human_model_is_refused(human_model: Path, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]
                                                       ) -> None:
    rc = main(["sweep", str(human_model), "--grid", "2x2", "--respect-limits", "-o",
               str(tmp_path / "o")])
    assert rc == 2 and "robot model" in capsys.readouterr().err


def test_evaluate_point_is_deterministic(human_model: Path) -> None:
    opts = SweepOptions(physics=False, cycles=1, method="map")
    setup = load_setup(str(human_model), "op3", opts)
    a = evaluate_point(setup, opts, 0, np.array([1.0, -1.0]))
    b = evaluate_point(setup, opts, 0, np.array([1.0, -1.0]))
    assert a == b


# -- interrupts ----------------------------------------------------------------------------


def test_interrupt_between_points_leaves_no_files(human_model: Path, tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []
    real = sweep.evaluate_point

    def interrupted(*args: object, **kwargs: object) -> object:
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(sweep, "evaluate_point", interrupted)
    out = tmp_path / "out"
    rc = main(["sweep", str(human_model), "--grid", "2x2", "--no-physics", "--jobs", "1",
               "-o", str(out)])
    assert rc == 130 and len(calls) == 2
    assert not out.exists() or list(out.iterdir()) == []


def test_interrupt_while_writing_leaves_none_of_the_files(
        human_model: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from fpca_robot.sweep import plot as sweep_plot

    def stop(*args: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(sweep_plot, "plot_sweep", stop)
    rc = main(["sweep", str(human_model), "--grid", "1x2", "--no-physics", "--jobs", "1",
               "--method", "map", "--cycles", "1", "-o", str(tmp_path)])
    assert rc == 130
    assert list(tmp_path.iterdir()) == []


def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(entry.name))
    return out


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_ctrl_c_with_workers_exits_130_and_leaves_no_files(human_model: Path,
                                                          tmp_path: Path) -> None:
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "fpca_robot", "sweep", str(human_model),
                             "--grid", "12x12", "--jobs", "2", "-o", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    try:
        deadline = time.monotonic() + 60
        while len(_children(proc.pid)) < 2 and proc.poll() is None:
            assert time.monotonic() < deadline, "workers never started"
            time.sleep(0.05)
        time.sleep(0.3)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    text = err.decode()
    assert proc.returncode == 130, text
    assert "interrupted" in text and "Traceback" not in text
    assert not out.exists() or list(out.iterdir()) == []


def test_an_error_in_a_worker_is_one_line_exit_2_and_writes_nothing(
        human_model: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    from fpca_robot.errors import RetargetError

    real = sweep.evaluate_point

    def failing(setup: object, options: object, index: int, sd: object) -> object:
        if index == 1:
            raise RetargetError("point 1 cannot be retargeted")
        return real(setup, options, index, sd)  # type: ignore[arg-type]

    monkeypatch.setattr(sweep, "evaluate_point", failing)
    rc = main(["sweep", str(human_model), "--grid", "2x1", "--no-physics", "--jobs", "2",
               "--method", "map", "--cycles", "1", "-o", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2
    assert err == "fpca-robot sweep: error: point 1 cannot be retargeted\n"
    assert not (tmp_path / "o").exists()


def test_json_on_standard_output(human_model: Path, tmp_path: Path,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["sweep", str(human_model), "--grid", "1x1", "--no-physics", "--jobs", "1",
               "--method", "map", "--cycles", "1", "-o", str(tmp_path), "--json"])
    assert rc == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == json.loads((tmp_path / "sweep.json").read_text())
    assert printed["points"][0]["sd"] == [0.0, 0.0]
