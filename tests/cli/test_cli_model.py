from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fpca_robot.cli import main
from fpca_robot.motion.bvh import read_bvh, write_bvh


@pytest.fixture(scope="module")
def clips(bandai_dir: Path) -> list[str]:
    return [str(bandai_dir / f"dataset-2_walk_normal_{i:03d}.bvh") for i in (1, 2, 3)]


@pytest.fixture(scope="module")
def model_path(clips: list[str], tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "walk.npz"
    assert main(["fit", *clips, "--cycles", "-o", str(out)]) == 0
    return out


def _fails(argv: list[str], capsys: pytest.CaptureFixture[str], output: Path,
           match: str) -> None:
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    err = [line for line in err if line.strip() and "loading clips" not in line]
    assert len(err) == 1, err
    assert "Traceback" not in err[0] and match in err[0], err[0]
    assert not output.exists()
    assert not list(output.parent.glob(f".{output.name}.*"))


def test_fit_info_synth_end_to_end(model_path: Path, clips: list[str], tmp_path: Path,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    assert main(["info", str(model_path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    for key in ("n_clips", "n_frames_total", "pose_dims", "pose_energy", "eigenvalues",
                "energy", "cumulative_energy", "n_components"):
        assert key in info
    assert info["n_clips"] >= 15 and info["pose_dims"] == 15
    assert main(["info", str(model_path)]) == 0
    table = capsys.readouterr().out
    assert "eigen-motions kept" in table and "cumulative %" in table
    out = tmp_path / "coef.bvh"
    assert main(["synth", str(model_path), "--coef=0.05,-0.02", "--cycles", "2", "--fps",
                 "60", "--duration", "1.1", "-o", str(out)]) == 0
    motion = read_bvh(out)
    assert motion.n_frames == 132 and motion.fps == pytest.approx(60.0)
    assert "wrote" in capsys.readouterr().out
    out2 = tmp_path / "trans.bvh"
    assert main(["synth", str(model_path), "--from", "walk_normal_001", "--to",
                 "walk_normal_003", "--cycles", "3", "-o", str(out2), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["mode"] == "transition" and read_bvh(out2).n_frames == report["frames"]
    assert main(["synth", str(model_path), "--from=0.05,0", "--to=-0.05,0.02", "-o",
                 str(out2)]) == 0
    assert "transition" in capsys.readouterr().out
    out3 = tmp_path / "key.bvh"
    assert main(["synth", str(model_path), "--key-pose", f"0.25:{clips[1]}@40",
                 "--key-pose", "0.75:0.1,-0.05", "-o", str(out3), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["mode"] == "key poses" and out3.exists()


def test_fit_options(clips: list[str], tmp_path: Path) -> None:
    out = tmp_path / "b.npz"
    assert main(["fit", *clips[:2], "--basis", "bspline", "--n-basis", "15", "--samples",
                 "60", "--pose-energy", "0.9", "--no-dtw", "-o", str(out)]) == 0
    with np.load(out, allow_pickle=False) as data:
        assert str(data["basis_kind"]) == "bspline" and int(data["fpca_n_samples"]) == 60


def test_fit_bad_input_exit_2(clips: list[str], tmp_path: Path, cmu_dir: Path,
                              capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "m.npz"
    _fails(["fit", clips[0], str(tmp_path / "absent.bvh"), "-o", str(out)], capsys, out,
           "absent.bvh")
    text = Path(clips[0]).read_text()
    trunc = tmp_path / "trunc.bvh"
    trunc.write_text(text[: len(text) // 2])
    _fails(["fit", clips[0], str(trunc), "-o", str(out)], capsys, out, "trunc.bvh")
    lines = text.splitlines()
    frame = next(i for i, line in enumerate(lines) if line.startswith("Frame Time")) + 5
    few = tmp_path / "few.bvh"
    few.write_text("\n".join(lines[:frame] + [" ".join(lines[frame].split()[:-3])]
                             + lines[frame + 1:]) + "\n")
    _fails(["fit", clips[0], str(few), "-o", str(out)], capsys, out, "few.bvh")
    nan = tmp_path / "nan.bvh"
    vals = lines[frame].split()
    vals[10] = "nan"
    nan.write_text("\n".join(lines[:frame] + [" ".join(vals)] + lines[frame + 1:]) + "\n")
    _fails(["fit", clips[0], str(nan), "-o", str(out)], capsys, out, "nan.bvh")
    _fails(["fit", clips[0], str(cmu_dir / "131_01.bvh"), "-o", str(out)], capsys, out,
           "131_01.bvh")
    short = tmp_path / "short.bvh"
    write_bvh(read_bvh(clips[1]).slice(0, 12), short)
    _fails(["fit", clips[0], str(short), "-o", str(out)], capsys, out, "12 frames")
    empty = tmp_path / "empty_dir"
    empty.mkdir()
    _fails(["fit", str(empty), "-o", str(out)], capsys, out, "no .bvh files")
    _fails(["fit", clips[0], clips[1], "--n-basis", "20", "-o", str(out)], capsys, out,
           "even")


def test_info_and_synth_bad_input_exit_2(model_path: Path, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.npz"
    bad.write_bytes(model_path.read_bytes()[:500])
    capsys.readouterr()
    assert main(["info", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.npz" in err[0]
    out = tmp_path / "o.bvh"
    m = str(model_path)
    _fails(["synth", m, "--coef", "1," * 60 + "1", "-o", str(out)], capsys, out,
           "coefficients given")
    _fails(["synth", m, "--coef", "a,b", "-o", str(out)], capsys, out, "comma-separated")
    _fails(["synth", m, "--key-pose", "0.5", "-o", str(out)], capsys, out, "T:POSE")
    _fails(["synth", m, "--key-pose", "1.5:0.1", "-o", str(out)], capsys, out, "outside")
    _fails(["synth", m, "--from", "walk_normal_001", "-o", str(out)], capsys, out,
           "--from needs --to")
    _fails(["synth", m, "--from", "nothing_like_it", "--to", "0", "-o", str(out)], capsys,
           out, "nothing_like_it")
    _fails(["synth", m, "--coef=0.1", "--duration", "-2", "-o", str(out)], capsys, out,
           "duration")
    _fails(["synth", str(bad), "--coef=0.1", "-o", str(out)], capsys, out, "bad.npz")
    _fails(["synth", m, "--coef=0.1", "-o", str(tmp_path / "o.txt")], capsys,
           tmp_path / "o.txt", ".bvh")
