"""The demo pipeline end to end: every file it lists is there and valid; Ctrl-C is safe.

Streaming runs on the emulated clock (bus and physics in lockstep) so the tests are quick
and deterministic; the wall-clock path is exercised by the CLI's SIGINT test.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fpca_robot.demo.pipeline import (
    STEPS,
    DemoError,
    DemoHooks,
    DemoInterrupted,
    DemoOptions,
    run_demo,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
REPORT_KEYS = {"robot", "passed", "trajectories"}
VALIDATE_KEYS = {"robot", "trajectory", "frames", "fps", "duration_s", "root_source",
                 "checks", "passed", "hard_failures", "warnings", "fell_at_s", "physics"}
STATS_KEYS = {"target", "clock", "rate_hz", "robot", "interrupted", "trajectories"}
STREAM_KEYS = {"rate_hz_target", "cycles", "rate_hz_achieved", "stopped_reason",
               "final_torque", "servos_after", "trajectory"}


def _no_video() -> tuple[Any, ...]:
    return tuple(s for s in STEPS if s.name != "video")


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    out = tmp_path_factory.mktemp("demo") / "out"
    started: list[str] = []
    summary = run_demo(DemoOptions(out_dir=out, video=False, stream_clock="emulated"),
                       DemoHooks(step_started=lambda s: started.append(s.name)))
    assert started == [s.name for s in _no_video()]
    return out, summary


def assert_no_partial_files(out: Path) -> None:
    leftovers = [p.name for p in out.iterdir() if ".part" in p.name or p.name.startswith(".")]
    assert leftovers == []


def check_file(out: Path, rel: str) -> None:
    """Open a demo file with the project's reader for its kind."""
    from fpca_robot.model.motion_model import MotionModel
    from fpca_robot.motion.bvh import read_bvh
    from fpca_robot.robot.trajectory import load_trajectory

    path = out / rel
    assert path.is_file(), rel
    if rel == "model.npz":
        assert MotionModel.load(str(path)).n_components >= 2
    elif rel.endswith(".npz"):
        traj = load_trajectory(path)
        assert traj.n_frames > 10 and traj.root_pos is not None
    elif rel.endswith(".bvh"):
        assert read_bvh(path).n_frames > 10
    elif rel.endswith(".png"):
        assert path.read_bytes()[:8] == PNG_MAGIC
    elif rel.endswith(".json"):
        json.loads(path.read_text())
    elif rel.endswith(".mp4"):
        assert path.stat().st_size > 1000
    else:  # pragma: no cover - a new kind of file must get a check here
        raise AssertionError(f"no check for {rel}")


def test_every_listed_file_exists_and_is_valid(demo: tuple[Path, dict[str, Any]]) -> None:
    out, summary = demo
    files = summary["files"]
    expected = {"model", "spectrum", "eigenfunctions", "coefficient_plane", "walk_to_jog_bvh",
                "stair_step_bvh", "walk_bvh", "walk_to_jog_trajectory", "stair_step_trajectory",
                "walk_trajectory", "report", "stats", "summary"}
    assert set(files) == expected
    for rel in files.values():
        check_file(out, rel)
    assert sorted(p.name for p in out.iterdir()) == sorted(files.values())
    assert_no_partial_files(out)
    assert json.loads((out / "summary.json").read_text()) == summary
    assert summary["skipped"] == {"video": "--no-video given"}


def test_report_json_holds_a_validation_per_trajectory(demo: tuple[Path, dict[str, Any]]
                                                       ) -> None:
    out, summary = demo
    report = json.loads((out / "report.json").read_text())
    assert set(report) == REPORT_KEYS
    assert set(report["trajectories"]) == {"walk_to_jog", "stair_step", "walk"}
    for name, rep in report["trajectories"].items():
        assert VALIDATE_KEYS <= set(rep)
        names = {c["name"] for c in rep["checks"]}
        assert {"position_limit", "velocity_limit", "physics_upright"} <= names
        assert rep["passed"] == (not rep["hard_failures"])
        assert summary["validation"][name]["passed"] == rep["passed"]
        # retargeting with time scaling keeps every sample inside the position and
        # velocity limits
        by_name = {c["name"]: c for c in rep["checks"]}
        assert by_name["position_limit"]["passed"] and by_name["velocity_limit"]["passed"]
    assert report["passed"] == all(r["passed"] for r in report["trajectories"].values())


def test_stats_json_says_how_each_stream_ended(demo: tuple[Path, dict[str, Any]]) -> None:
    out, _ = demo
    stats = json.loads((out / "stats.json").read_text())
    assert set(stats) == STATS_KEYS
    assert stats["target"] == "twin" and stats["rate_hz"] == 125.0
    assert stats["interrupted"] is False
    for rep in stats["trajectories"].values():
        assert STREAM_KEYS <= set(rep)
        assert rep["cycles"] > 100
        assert rep["rate_hz_achieved"] == pytest.approx(125.0, rel=1e-6)
        after = rep["servos_after"]
        assert after["unreadable"] == 0
        if rep["final_torque"] == "off":
            assert after["torque_on"] == 0
        else:
            assert rep["final_torque"] == "on (holding)" and after["torque_on"] == 20
        twin = rep["twin"]
        assert twin["tracking_rmse_rad"] is not None and twin["tracking_rmse_rad"] < 0.5
        assert twin["sim_time_s"] > 1.0


def test_balanced_walk_walks_free_standing_with_the_stabilizer_on_the_bus(
        demo: tuple[Path, dict[str, Any]]) -> None:
    out, summary = demo
    retarget = summary["retarget"]
    assert retarget["walk"]["balanced"] and retarget["walk"]["balance"]["footfalls"] >= 6
    # what cannot be balanced is said plainly
    assert not retarget["walk_to_jog"]["balanced"]
    assert retarget["walk_to_jog"]["balance"].startswith("not balanced: the jog has flight")
    assert retarget["walk_to_jog"]["flight_s"] > 0.0
    report = json.loads((out / "report.json").read_text())["trajectories"]["walk"]
    assert report["passed"] and report["physics"]["stabilizer"] is True
    rep = json.loads((out / "stats.json").read_text())["trajectories"]["walk"]
    assert rep["stopped_reason"] == "completed"
    assert rep["twin"]["harness"] is False and rep["twin"]["fell"] is False
    assert rep["twin"]["steps"] >= 6 and rep["twin"]["distance_m"] > 0.3
    assert rep["imu_failures"] == 0 and rep["imu_reads"] == rep["cycles"]
    assert rep["stabilizer"]["fresh_imu_cycles"] >= rep["cycles"] - 1
    assert rep["limit_violations_sent"] == 0
    assert summary["stream"]["walk"]["stabilizer"] is True


def test_transition_runs_from_the_walk_to_the_jog(demo: tuple[Path, dict[str, Any]]) -> None:
    from fpca_robot.model.motion_model import MotionModel

    out, summary = demo
    model = MotionModel.load(str(out / "model.npz"))
    syn = summary["synthesis"]["walk_to_jog"]
    names = list(model.clip_names)
    np.testing.assert_allclose(syn["alpha_from"], model.scores[names.index("walk_000")])
    np.testing.assert_allclose(syn["alpha_to"], model.scores[names.index("jog_000")])
    assert syn["cycles"] == 4


def test_stair_step_alpha_is_pinv_delta_p(demo: tuple[Path, dict[str, Any]]) -> None:
    """The stair step's coefficients solve eq. 13 for the upstairs clip's key pose."""
    from fpca_robot.demo.family import generate_clip
    from fpca_robot.model.motion_model import MotionModel

    out, summary = demo
    model = MotionModel.load(str(out / "model.npz"))
    key = summary["synthesis"]["stair_step"]
    clip = generate_clip("upstairs", seed=0, clip_index=0, fps=60.0)
    p = model.pose.transform(model.spec.transform(clip).features[key["key_frame"]])
    phi = model.basis.evaluate(np.array([key["key_time"]]))[0]
    delta = np.einsum("k,mdk->dm", phi, model.components_coef)
    expected = np.linalg.pinv(delta) @ (p - model.mean_coef @ phi)
    np.testing.assert_allclose(key["alpha"], expected, atol=1e-9)
    assert 0.0 < key["key_time"] < 1.0
    assert key["key_pose_max_miss_deg"] < 15.0


def test_interrupt_during_streaming_is_safe(tmp_path: Path) -> None:
    out = tmp_path / "out"

    def interrupt(name: str, cycle: int) -> None:
        if name == "walk_to_jog" and cycle == 150:
            raise KeyboardInterrupt

    with pytest.raises(DemoInterrupted) as caught:
        run_demo(DemoOptions(out_dir=out, video=False, stream_clock="emulated"),
                 DemoHooks(stream_cycle=interrupt), steps=_no_video())
    summary = caught.value.summary
    assert summary["interrupted_in"] == "stream"
    assert "summary" not in summary["files"] and not (out / "summary.json").exists()
    assert_no_partial_files(out)
    for rel in summary["files"].values():
        check_file(out, rel)
    stats = json.loads((out / "stats.json").read_text())
    assert stats["interrupted"] is True
    assert list(stats["trajectories"]) == ["walk_to_jog"]  # the stair step never started
    rep = stats["trajectories"]["walk_to_jog"]
    assert rep["stopped_reason"] == "interrupted"
    assert 150 <= rep["cycles"] <= 151
    # the stop policy is hold: every servo keeps torque on at the stop pose
    assert rep["final_torque"] == "on (holding)"
    assert rep["servos_after"]["torque_on"] == 20
    assert all(v == 0 for v in rep["servos_after"]["hardware_error"].values())


def test_interrupt_in_an_earlier_step_leaves_only_complete_files(tmp_path: Path) -> None:
    out = tmp_path / "out"

    def stop_at_retarget(step: Any) -> None:
        if step.name == "retarget":
            raise KeyboardInterrupt

    with pytest.raises(DemoInterrupted) as caught:
        run_demo(DemoOptions(out_dir=out, video=False, stream=False),
                 DemoHooks(step_started=stop_at_retarget))
    files = caught.value.summary["files"]
    assert "model" in files and "walk_to_jog_bvh" in files and "report" not in files
    assert sorted(p.name for p in out.iterdir()) == sorted(files.values())
    for rel in files.values():
        check_file(out, rel)


def test_bad_options_are_refused_before_any_work(tmp_path: Path) -> None:
    not_a_dir = tmp_path / "file"
    not_a_dir.write_text("x")
    with pytest.raises(DemoError, match="not a folder"):
        run_demo(DemoOptions(out_dir=not_a_dir))
    with pytest.raises(DemoError, match="stream clock"):
        run_demo(DemoOptions(out_dir=tmp_path / "o", stream_clock="fast"))
    assert not (tmp_path / "o").exists()
