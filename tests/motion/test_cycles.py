from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fpca_robot.errors import FitError, RetargetError
from fpca_robot.motion.bvh import read_bvh
from fpca_robot.motion.cycles import cycles_summary, extract_cycles, find_gait_cycles
from fpca_robot.motion.motion import Motion, Skeleton


@pytest.fixture(scope="module")
def bandai(bandai_dir: Path) -> dict[str, Motion]:
    return {p.stem.replace("dataset-2_", ""): read_bvh(p) for p in sorted(bandai_dir.glob("*.bvh"))}


def test_every_bandai_clip_gives_regular_complete_cycles(bandai: dict[str, Motion]) -> None:
    assert len(bandai) == 46
    for name, m in bandai.items():
        for foot in ("left", "right"):
            cycles = find_gait_cycles(m, foot, max_deviation=None)
            lengths = np.array([b - a for a, b in cycles]) / m.fps
            assert len(cycles) >= 2, (name, foot, cycles)
            median = float(np.median(lengths))
            if name.startswith("run"):
                assert 0.6 < median < 0.9, (name, median)
            else:
                assert 0.9 < median < 1.3, (name, median)
            # within 20 % of the clip median, with no filtering applied
            assert np.all(np.abs(lengths / median - 1) <= 0.2), (name, foot, lengths)
            # complete cycles fill most of the clip: at most one cycle lost at each end
            assert len(cycles) >= m.duration / median - 3, (name, foot, len(cycles))
            assert all(b <= m.n_frames - 1 and a >= 1 for a, b in cycles)
            assert all(c1[1] == c2[0] for c1, c2 in zip(cycles, cycles[1:], strict=False))


def test_a_273_frame_walk_has_six_or_seven_cycles(bandai: dict[str, Motion]) -> None:
    m = bandai["walk_normal_001"]
    assert m.n_frames == 273
    assert len(find_gait_cycles(m, "left")) in (6, 7)
    assert len(find_gait_cycles(m, "right")) in (6, 7)


def test_left_and_right_touch_downs_alternate(bandai: dict[str, Motion]) -> None:
    summary = cycles_summary(bandai["walk_normal_002"])
    left = summary["feet"]["left"]["footfalls"]
    right = summary["feet"]["right"]["footfalls"]
    events = sorted([(f, "L") for f in left] + [(f, "R") for f in right])
    sides = [s for _, s in events]
    assert all(a != b for a, b in zip(sides, sides[1:], strict=False))


def test_runs_have_flight_and_walks_do_not(bandai: dict[str, Motion]) -> None:
    run = cycles_summary(bandai["run_normal_001"])
    walk = cycles_summary(bandai["walk_normal_001"])
    assert run["flight_fraction"] > 0.2 and walk["flight_fraction"] == 0.0
    assert run["feet"]["left"]["stance_fraction"] < 0.4
    assert 0.5 < walk["feet"]["left"]["stance_fraction"] < 0.7


def test_extract_cycles_slices_touch_down_to_next_touch_down(bandai: dict[str, Motion]) -> None:
    m = bandai["walk_elderly_001"]
    cycles = find_gait_cycles(m, "left")
    motions = extract_cycles(m, "left")
    assert len(motions) == len(cycles) >= 10
    for (a, b), c in zip(cycles, motions, strict=True):
        # periodic convention: the frame after the last (the next touch-down) is not kept
        assert c.n_frames == b - a
        np.testing.assert_array_equal(c.rotations[0], m.rotations[a])
        np.testing.assert_array_equal(c.rotations[-1], m.rotations[b - 1])
        assert c.name == f"{m.name}[{a}:{b}]"
        assert c.skeleton is m.skeleton


def test_summary_is_json(bandai: dict[str, Motion]) -> None:
    s = cycles_summary(bandai["run_normal_003"])
    text = json.dumps(s)
    back = json.loads(text)
    assert back["convention"] == "bandai" and back["fps"] == 30.0
    assert set(back["feet"]) == {"left", "right"}
    for foot in back["feet"].values():
        assert len(foot["cycles"]) == len(foot["cycle_durations_s"]) >= 2
        assert foot["median_cycle_s"] == pytest.approx(np.median(foot["cycle_durations_s"]))


@pytest.mark.parametrize("family", ["walk", "jog", "shuffle", "upstairs", "downstairs"])
def test_builtin_demo_family_cycles(family: str) -> None:
    from fpca_robot.demo.family import generate_clip

    m = generate_clip(family, seed=1, n_cycles=5)
    cycles = find_gait_cycles(m, "left", max_deviation=None)
    assert len(cycles) >= 3
    lengths = np.array([b - a for a, b in cycles])
    period = m.n_frames / 5
    assert np.all(np.abs(lengths / period - 1) < 0.05), (family, lengths, period)


def test_bad_foot_and_unknown_skeleton() -> None:
    sk = Skeleton(names=("a", "b"), parents=np.array([-1, 0]), offsets=np.zeros((2, 3)),
                  rotation_orders=("ZXY", "ZXY"), position_channels=("XYZ", ""),
                  channel_layout=(("Xposition", "Yposition", "Zposition", "Zrotation",
                                   "Xrotation", "Yrotation"),
                                  ("Zrotation", "Xrotation", "Yrotation")))
    m = Motion(sk, np.tile(np.eye(3), (5, 2, 1, 1)), np.zeros((5, 2, 3)), 30.0, "odd.bvh")
    with pytest.raises(RetargetError, match="odd.bvh: cannot tell the skeleton.s roles"):
        find_gait_cycles(m)
    with pytest.raises(FitError, match="'middle'"):
        find_gait_cycles(m, "middle")


def test_cycles_command_json_and_output(bandai_dir: Path, tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    from fpca_robot.cli import main

    clip = bandai_dir / "dataset-2_walk_normal_001.bvh"
    out = tmp_path / "cycles"
    assert main(["cycles", str(clip), "--json", "-o", str(out)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert len(report) == 1 and report[0]["name"] == str(clip)
    cycles = report[0]["feet"]["left"]["cycles"]
    files = sorted(out.glob("*.bvh"))
    assert [str(f) for f in files] == report[0]["written"] and len(files) == len(cycles)
    for f, (a, b) in zip(files, cycles, strict=True):
        assert read_bvh(f).n_frames == b - a


def test_cycles_command_bad_clip_is_one_line_exit_2(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    from fpca_robot.cli import main

    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n")
    assert main(["cycles", str(bad), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and f"{bad}:3:" in err and "truncated" in err
    assert not (tmp_path / "out").exists()
