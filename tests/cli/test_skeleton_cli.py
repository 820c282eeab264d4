"""``skeleton``, ``--skeleton-map`` and folders with a few bad clips (``fit``, ``cycles``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from skeleton_names import MEANINGLESS, renamed

from fpca_robot.cli import main
from fpca_robot.demo.family import generate_clip
from fpca_robot.model.motion_file import load_model
from fpca_robot.motion.bvh import write_bvh
from fpca_robot.motion.cycles import extract_cycles
from fpca_robot.motion.motion import Motion, Skeleton
from fpca_robot.motion.skeletons import ROLES

SKELETON_KEYS = {"file", "joints", "frames", "fps", "duration_s", "unit", "unit_m", "up_axis",
                 "convention", "skeleton_map", "roles"}


@pytest.fixture(scope="module")
def walk() -> Motion:
    return generate_clip("walk", seed=5, n_cycles=3)


def _json(capsys: pytest.CaptureFixture[str]) -> object:
    return json.loads(capsys.readouterr().out)


def test_skeleton_json_keys_and_how(walk: Motion, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "mixamo.bvh"
    write_bvh(renamed(walk, "builtin", "mixamo"), path)
    assert main(["skeleton", str(path), "--json"]) == 0
    rep = _json(capsys)
    assert isinstance(rep, dict) and set(rep) == SKELETON_KEYS
    assert rep["convention"] == "pattern" and list(rep["roles"]) == list(ROLES)
    assert rep["roles"]["l_hip"] == {"joint": "mixamorig:LeftUpLeg", "how": "pattern"}
    assert (rep["unit"], rep["up_axis"], rep["fps"], rep["frames"]) == (
        "m", "Y", walk.fps, walk.n_frames)
    assert rep["duration_s"] == pytest.approx(walk.duration)
    assert main(["skeleton", str(path)]) == 0
    text = capsys.readouterr().out
    assert "l_hip" in text and "mixamorig:LeftUpLeg" in text and "unit m" in text


def _skeleton_error(path: Path, capsys: pytest.CaptureFixture[str], *extra: str) -> str:
    assert main(["skeleton", str(path), *extra]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    err = captured.err.strip()
    assert "\n" not in err and err.startswith("fpca-robot skeleton: error: ")
    return err


def test_skeleton_with_three_legs_or_none_is_one_line_exit_2(
        walk: Motion, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from motion.test_roles import _with_third_leg

    three = tmp_path / "three_legs.bvh"
    write_bvh(_with_third_leg(walk), three)
    err = _skeleton_error(three, capsys)
    assert "cannot tell the legs (l_hip, r_hip) apart" in err and "--skeleton-map" in err
    sk = walk.skeleton
    keep = [j for j, n in enumerate(sk.names) if not any(w in n for w in ("Leg", "Foot", "Toe"))]
    upper = Skeleton(tuple(f"j{i:02d}" for i in range(len(keep))), sk.parents[keep],
                     sk.offsets[keep], tuple(sk.rotation_orders[j] for j in keep),
                     tuple(sk.position_channels[j] for j in keep),
                     tuple(sk.channel_layout[j] for j in keep), {}, "Y", 1.0)
    legless = tmp_path / "legless.bvh"
    write_bvh(Motion(upper, walk.rotations[:, keep], walk.translations[:, keep], walk.fps),
              legless)
    assert "no legs" in _skeleton_error(legless, capsys)


def test_skeleton_map_on_the_command_line(walk: Motion, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "odd.bvh"
    write_bvh(renamed(walk, "builtin", MEANINGLESS), path)
    roles = tmp_path / "odd.toml"
    roles.write_text('[roles]\nhead = "j03"\n')
    assert main(["skeleton", str(path), "--skeleton-map", str(roles), "--json"]) == 0
    rep = _json(capsys)
    assert isinstance(rep, dict)
    assert rep["roles"]["head"] == {"joint": "j03", "how": "map"}
    assert rep["roles"]["l_knee"]["how"] == "shape" and rep["skeleton_map"] == str(roles)
    roles.write_text('[roles]\nhead = "Skull"\n')
    err = _skeleton_error(path, capsys, "--skeleton-map", str(roles))
    assert f"{roles}: [roles] head = 'Skull'" in err and "its joints: j00, j01" in err


def test_retarget_with_a_skeleton_map(walk: Motion, tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    plain, odd = tmp_path / "plain.bvh", tmp_path / "odd.bvh"
    write_bvh(walk.slice(0, 30), plain)
    write_bvh(renamed(walk.slice(0, 30), "builtin", MEANINGLESS), odd)
    roles = tmp_path / "odd.toml"
    names = walk.skeleton.names
    roles.write_text("[roles]\n" + "".join(
        f'{r} = "j{names.index(j):02d}"\n' for r, j in
        (("l_hip", "LeftUpLeg"), ("r_hip", "RightUpLeg"), ("chest", "Chest"))))
    outs = []
    for clip, extra in ((plain, []), (odd, ["--skeleton-map", str(roles)])):
        out = tmp_path / f"{clip.stem}.npz"
        assert main(["retarget", str(clip), "-o", str(out), "--method", "map", "--json",
                     *extra]) == 0
        rep = _json(capsys)
        assert isinstance(rep, dict)
        outs.append((rep["convention"], np.load(out)["q"]))
    assert [c for c, _ in outs] == ["builtin", "map"]
    assert np.abs(outs[0][1] - outs[1][1]).max() <= 1e-9


@pytest.fixture(scope="module")
def walks_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """30 built-in walks of three cycles; walk_17 keeps a third of its frames only."""
    folder = tmp_path_factory.mktemp("walks")
    for k in range(30):
        motion = generate_clip("walk", seed=k, clip_index=k, n_cycles=3)
        if k == 17:
            motion = motion.slice(0, motion.n_frames // 3)
        write_bvh(motion, folder / f"walk_{k:02d}.bvh")
    return folder


def test_fit_cycles_on_30_walks_skips_the_short_one(walks_folder: Path, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "walk.npz"
    assert main(["fit", str(walks_folder), "--cycles", "-o", str(out), "--json"]) == 0
    captured = capsys.readouterr()
    info = json.loads(captured.out)
    short = str(walks_folder / "walk_17.bvh")
    assert info["files_used"] == 29
    assert info["skipped"] == [{"clip": short, "reason": "no complete gait cycle found (a cycle "
                                "needs two touch-downs of the left foot with one of the right "
                                "between them)"}]
    assert "skipped 1 clip(s):" in captured.err and "walk_17.bvh: no complete gait" in captured.err
    model = load_model(out)
    assert not any("walk_17" in n for n in model.clip_names)
    from fpca_robot.motion.bvh import read_bvh

    n_cycles = sum(len(extract_cycles(read_bvh(p))) for p in sorted(walks_folder.glob("*.bvh"))
                   if p.name != "walk_17.bvh")
    assert info["n_clips"] == len(model.clip_names) == n_cycles
    assert main(["fit", str(walks_folder), "--cycles", "-o", str(out), "--strict"]) == 2
    err = capsys.readouterr().err
    assert "walk_17.bvh: no complete gait cycle found" in err and "--strict" in err


def test_cycles_folder_with_bad_clips(walk: Motion, tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "clips"
    folder.mkdir()
    write_bvh(walk, folder / "a_walk.bvh")
    (folder / "b_broken.bvh").write_text("HIERARCHY\nROOT Hips\n{\n")
    write_bvh(walk.slice(0, 20), folder / "c_short.bvh")
    assert main(["cycles", str(folder), "--json"]) == 0
    reports = _json(capsys)
    assert isinstance(reports, list)
    assert [Path(r["name"]).name for r in reports] == ["a_walk.bvh", "b_broken.bvh",
                                                       "c_short.bvh"]
    assert reports[0]["feet"]["left"]["cycles"] and "skipped" not in reports[0]
    assert "truncated" in reports[1]["skipped"] and set(reports[1]) == {"name", "skipped"}
    assert reports[2]["skipped"] == "no complete gait cycle of the left foot"
    assert main(["cycles", str(folder)]) == 0
    text = capsys.readouterr().out
    assert "skipped 2 clip(s):" in text and "c_short.bvh: no complete gait cycle" in text
    (folder / "a_walk.bvh").unlink()
    assert main(["cycles", str(folder)]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]  # after the progress bar
    assert err.startswith("fpca-robot cycles: error: no usable clip among 2: b_broken.bvh: "
                          "line 3: the file ends inside the HIERARCHY")


def test_fit_skips_a_clip_of_another_skeleton(walk: Motion, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "clips"
    folder.mkdir()
    for k in range(3):
        write_bvh(generate_clip("walk", seed=k, clip_index=k), folder / f"walk_{k}.bvh")
    write_bvh(renamed(walk, "builtin", "rokoko"), folder / "walk_rokoko.bvh")
    out = tmp_path / "m.npz"
    assert main(["fit", str(folder), "-o", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["n_clips"] == info["files_used"] == 3
    [skip] = info["skipped"]
    assert skip["clip"].endswith("walk_rokoko.bvh")
    assert skip["reason"] == ("another skeleton than walk_0.bvh's (21 joints vs 21; "
                            "not in both: Chest, LeftLeg, LeftShin, LeftThigh)")


def test_root_of_a_renamed_clip_is_the_original_root(mocap_dir: Path, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    from fpca_robot.motion.bvh import read_bvh

    src = mocap_dir / "bandai_dataset2" / "dataset-2_walk_normal_005.bvh"
    odd = tmp_path / "odd.bvh"
    write_bvh(renamed(read_bvh(src), "bandai", MEANINGLESS), odd)
    reports = []
    for clip in (src, odd):
        assert main(["root", str(clip), "--json"]) == 0
        rep = _json(capsys)
        assert isinstance(rep, dict)
        reports.append({k: v for k, v in rep.items() if k not in ("input",)})
    flat = [{k: v for k, v in r.items() if isinstance(v, float)} for r in reports]
    assert flat[0] == pytest.approx(flat[1], rel=1e-6) and len(flat[0]) >= 4
    for key in ("footfalls", "stance_fraction"):
        assert reports[0][key] == reports[1][key]


def test_skeleton_of_a_file_whose_feet_end_in_end_sites(walk: Motion, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    from motion.test_roles import without_toes

    path = tmp_path / "neuron.bvh"
    write_bvh(renamed(without_toes(walk), "builtin", "perception_neuron"), path)
    assert main(["skeleton", str(path), "--json"]) == 0
    rep = _json(capsys)
    assert isinstance(rep, dict) and rep["joints"] == walk.skeleton.n_joints
    assert rep["roles"]["l_toe"] == {"joint": "LeftFoot_Toe", "how": "pattern"}
