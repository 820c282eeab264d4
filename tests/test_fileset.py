"""Multi-file outputs are all or nothing; temporaries of killed runs are removed later."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from fpca_robot.cli import main
from fpca_robot.errors import OutputError
from fpca_robot.fileio import STALE_UNKNOWN_S, atomic_write, remove_stale_parts
from fpca_robot.fileset import atomic_folder


def _enospc() -> OSError:
    return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


@pytest.fixture()
def walk(tmp_path: Path) -> Path:
    from fpca_robot.demo.family import generate_clip
    from fpca_robot.motion.bvh import write_bvh

    path = tmp_path / "in" / "walk.bvh"
    write_bvh(generate_clip("walk", seed=1, n_cycles=8), path)
    return path


def _full_disk_on_call(monkeypatch: pytest.MonkeyPatch, n: int) -> list[Path]:
    """Make the n-th BVH write fill the disk after writing part of its file."""
    import fpca_robot.motion.bvh as bvh

    real = bvh.write_bvh
    calls: list[Path] = []

    def writer(motion: Any, path: Any, *args: Any, **kwargs: Any) -> None:
        calls.append(Path(path))
        if len(calls) == n:
            Path(path).write_text("HIERARCHY\nROOT Hi")  # what reached the disk
            raise _enospc()
        real(motion, path, *args, **kwargs)

    monkeypatch.setattr(bvh, "write_bvh", writer)
    return calls


def _tree(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): p.read_bytes().decode("latin-1") if p.is_file()
            else "<dir>" for p in sorted(root.rglob("*"))}


def test_cycles_on_a_full_disk_writes_no_file(walk: Path, tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cycles"
    assert main(["cycles", str(walk), "-o", str(out)]) == 0  # the real run: 6+ files
    written = sorted(p.name for p in out.iterdir())
    assert len(written) >= 6
    capsys.readouterr()
    # a second run into a fresh folder and into the filled one, on a disk full at file 4
    for dest in (tmp_path / "fresh", out):
        (out / written[0]).write_text("kept")
        (out / "notes.txt").write_text("mine")
        before = _tree(tmp_path)
        calls = _full_disk_on_call(monkeypatch, 4)
        assert main(["cycles", str(walk), "-o", str(dest)]) == 2
        assert len(calls) == 4
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and "No space left on device" in err
        assert f"error: {dest}" in err and ".part" not in err, err
        assert _tree(tmp_path) == before  # nothing partial, nothing hidden left beside
        monkeypatch.undo()


def test_a_failed_move_restores_the_files_already_replaced(tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    import fpca_robot.fileset as fileset

    out = tmp_path / "out"
    out.mkdir()
    for name in ("a.txt", "b.txt"):
        (out / name).write_text(f"old {name}")
    os.chmod(out / "a.txt", 0o600)
    real = fileset._move
    moves: list[Path] = []

    def move(staged: Path, target: Path) -> None:
        moves.append(target)
        if len(moves) == 3:
            raise _enospc()
        real(staged, target)

    monkeypatch.setattr(fileset, "_move", move)
    with pytest.raises(OutputError, match=f"{out}: cannot write: No space left"), \
            atomic_folder(out) as files:
        for name in ("a.txt", "b.txt", "c.txt"):
            files.path(name).write_text(f"new {name}")
    assert len(moves) == 3
    assert _tree(tmp_path) == {"out": "<dir>", "out/a.txt": "old a.txt",
                               "out/b.txt": "old b.txt"}
    monkeypatch.undo()
    with atomic_folder(out) as files:
        for name in ("a.txt", "c.txt"):
            files.path(name).write_text(f"new {name}")
    assert _tree(tmp_path) == {"out": "<dir>", "out/a.txt": "new a.txt",
                               "out/b.txt": "old b.txt", "out/c.txt": "new c.txt"}
    assert (out / "a.txt").stat().st_mode & 0o777 == 0o600  # the replaced file's mode


def test_a_new_folder_appears_whole_and_bad_names_are_refused(tmp_path: Path) -> None:
    out = tmp_path / "deep" / "out"
    with atomic_folder(out) as files:
        files.path("x.txt").write_text("x")
        assert not out.exists()
        for bad in ("", ".hidden", "sub/x.txt"):
            with pytest.raises(OutputError, match="plain file name"):
                files.path(bad)
    assert _tree(tmp_path / "deep") == {"out": "<dir>", "out/x.txt": "x"}
    (tmp_path / "file").write_text("f")
    with pytest.raises(OutputError, match="not a folder"), atomic_folder(tmp_path / "file"):
        pass


def test_demo_data_folder_is_all_or_nothing(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "clips"
    _full_disk_on_call(monkeypatch, 3)
    code = main(["demo-data", "-o", str(out), "--clips-per-family", "1"])
    assert code == 2 and not out.exists()
    assert list(tmp_path.iterdir()) == []


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_stale_temporaries_of_dead_processes_are_removed(tmp_path: Path) -> None:
    target = tmp_path / "video.mp4"
    dead, live = _dead_pid(), os.getppid()
    stale = tmp_path / f".video.mp4.{dead}.abc_1234.part.mp4"
    alive = tmp_path / f".video.mp4.{live}.xyz98765.part.mp4"
    other = tmp_path / f".other.mp4.{dead}.abc_1234.part.mp4"
    old_style = tmp_path / ".video.mp4.q1w2e3r4.part.mp4"  # no PID: kept while recent
    abandoned = tmp_path / ".video.mp4.a1s2d3f4.part.mp4"  # no PID, untouched for a day
    huge_pid = tmp_path / f".video.mp4.{2**40}.abc_1234.part.mp4"  # not a PID: kept
    for p in (stale, alive, other, old_style, abandoned, huge_pid):
        p.write_bytes(b"\0" * 1000)
    day_ago = time.time() - STALE_UNKNOWN_S - 60
    os.utime(abandoned, (day_ago, day_ago))
    stale_dir = tmp_path / f".out.{dead}.k3j4h5g6.part"
    (stale_dir / "sub").mkdir(parents=True)
    with atomic_write(target) as fh:
        fh.write("ok")
    assert not stale.exists() and alive.exists() and other.exists() and old_style.exists()
    assert not abandoned.exists() and huge_pid.exists()
    assert stale_dir.exists()  # another destination's
    with atomic_folder(tmp_path / "out") as files:
        files.path("a").write_text("a")
    assert not stale_dir.exists()
    assert remove_stale_parts(target, ".mp4") == []


def test_plot_figures_are_all_or_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    import fpca_robot.model.plots as plots

    model = Path(__file__).resolve().parent / "model" / "data" / "motion_model_v1.npz"
    out = tmp_path / "figures"
    assert main(["plot", str(model), "-o", str(out)]) == 0
    before = _tree(tmp_path)
    assert len(before) >= 3
    real = plots._save
    calls: list[Path] = []

    def save(fig: Any, path: Any) -> Path:
        calls.append(Path(path))
        if len(calls) == 2:
            Path(path).write_bytes(b"\x89PNG partial")
            raise _enospc()
        return real(fig, path)

    monkeypatch.setattr(plots, "_save", save)
    assert main(["plot", str(model), "-o", str(out)]) == 2
    assert "No space left on device" in capsys.readouterr().err
    assert len(calls) == 2 and _tree(tmp_path) == before
