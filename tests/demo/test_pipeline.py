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
    from fpca_robot.model.motion_file import load_model
    from fpca_robot.motion.bvh import read_bvh
    from fpca_robot.robot.trajectory import load_trajectory

    path = out / rel
    assert path.is_file(), rel
    if rel == "model.npz":
        assert load_model(path).n_components >= 2
    elif rel == "robot_model.npz":
        from fpca_robot.model.robot_file import load_robot_model

        robot_model = load_robot_model(path)
        assert robot_model.periodic and robot_model.n_components >= 1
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
    expected = {"model", "robot_model", "spectrum", "eigenfunctions", "coefficient_plane",
                "walk_to_jog_bvh", "stair_step_bvh", "walk_bvh", "walk_to_jog_trajectory",
                "stair_step_trajectory", "walk_trajectory", "report", "stats", "summary"}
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


def _nearest_clip(model: Any, motion: Any) -> str:
    """The training clip whose scores are nearest those of ``motion`` projected."""
    scores, _ = model.project(motion)
    return str(model.clip_names[int(np.argmin(np.linalg.norm(model.scores - scores, axis=1)))])


def test_transition_bvh_starts_as_a_walk_and_ends_as_a_jog(
        demo: tuple[Path, dict[str, Any]]) -> None:
    """Recomputed from the written files: the model and the transition's BVH."""
    from fpca_robot.model.features import up_forward_axes
    from fpca_robot.model.motion_file import load_model
    from fpca_robot.motion.bvh import read_bvh

    out, _ = demo
    model = load_model(out / "model.npz")
    motion = read_bvh(out / "walk_to_jog.bvh")
    names = list(model.clip_names)
    walk = int(round(model.durations[names.index("walk_000")] * motion.fps))
    jog = int(round(model.durations[names.index("jog_000")] * motion.fps))
    first, last = motion.slice(0, walk), motion.slice(motion.n_frames - jog, motion.n_frames)
    assert _nearest_clip(model, first).startswith("walk")
    assert _nearest_clip(model, last).startswith("jog")
    # The pelvis speeds up from walking to jogging pace [m/s].
    _, fwd, _ = up_forward_axes(motion.skeleton.up_axis)

    def speed(m: Any) -> float:
        x = m.translations[:, 0, fwd] * m.skeleton.unit_m
        return float((x[-1] - x[0]) / (m.n_frames - 1) * m.fps)

    assert 0.8 < speed(first) < 1.8 and speed(last) > 1.4 * speed(first)


def test_stair_step_bvh_passes_through_the_upstairs_key_pose(
        demo: tuple[Path, dict[str, Any]]) -> None:
    """The stair step solves eq. 13 for the upstairs clip's key pose; checked on its BVH."""
    from fpca_robot.demo.family import generate_clip
    from fpca_robot.model.motion_file import load_model
    from fpca_robot.model.synthesis import Synthesizer
    from fpca_robot.motion.bvh import read_bvh

    out, summary = demo
    model = load_model(out / "model.npz")
    syn = Synthesizer(model)
    key = summary["synthesis"]["stair_step"]
    assert 0.0 < key["key_time"] < 1.0
    clip = generate_clip("upstairs", seed=0, clip_index=0, fps=60.0)
    target = model.spec.transform(clip).features[key["key_frame"]]
    p = model.pose.transform(target)
    ef = model.eigenfunctions
    at = np.array([key["key_time"]])
    delta = ef.components(at)[:, 0, :].T
    alpha = np.linalg.pinv(delta) @ (p - ef.mean(at)[0])
    stair = read_bvh(out / "stair_step.bvh")
    per = stair.n_frames // DemoOptions().stair_cycles
    frame = int(round(key["key_time"] * per))
    feats = model.spec.transform(stair).features
    # The written frame is the synthesis of the recomputed coefficients at its time...
    expected = syn.features_at(alpha, np.array([frame / per]))[0]
    assert np.degrees(np.abs(feats[frame] - expected).max()) < 1.0
    # ...and within 15 deg of the key pose of the upstairs clip.
    assert np.degrees(np.abs(feats[frame] - target).max()) < 15.0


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
