"""Outputs never destroy data: inputs, devices, FIFOs, symlinks, modes, full disks."""

from __future__ import annotations

import errno
import io
import os
import stat
import zipfile
from contextlib import redirect_stderr
from pathlib import Path

import numpy as np
import pytest

from fpca_robot.cli import main
from fpca_robot.errors import OutputError, TrajectoryFileError
from fpca_robot.fileio import atomic_write, check_npz_sizes, protect_inputs
from fpca_robot.robot import load_robot
from fpca_robot.robot.trajectory import load_trajectory

REPO = Path(__file__).resolve().parents[1]
OP3 = str(REPO / "configs" / "op3.toml")


def _run(argv: list[str]) -> tuple[int, list[str]]:
    err = io.StringIO()
    with redirect_stderr(err):
        code = main(argv)
    lines = err.getvalue().strip().splitlines()
    assert not any("Traceback" in line for line in lines)
    return code, [line for line in lines if ": error: " in line]


@pytest.fixture()
def traj(tmp_path: Path) -> Path:
    robot = load_robot(OP3, require_mjcf=False)
    t = np.arange(0.0, 0.3, 0.01)
    path = tmp_path / "t.npz"
    np.savez(path, t=t, q=np.tile(robot.standing_q(), (t.size, 1)),
             joint_names=np.array(robot.joint_names), fps=np.float64(100))
    return path


@pytest.mark.parametrize("argv", [
    ["validate", "{t}", "--json", "{t}"],
    ["play", "{t}", "--robot", OP3, "--mock", "--stats-json", "{t}"],
    ["fit", "{t}", "{t}", "-o", "{t}"],
    ["retarget", "{t}", "-o", "{t}"],
])
def test_an_output_equal_to_an_input_is_refused(argv: list[str], traj: Path) -> None:
    before = traj.read_bytes()
    code, errors = _run([a.format(t=traj) for a in argv])
    assert code == 2 and len(errors) == 1 and "is also an input" in errors[0], errors
    assert traj.read_bytes() == before
    assert sorted(p.name for p in traj.parent.iterdir()) == ["t.npz"]


def test_a_link_to_an_input_is_refused_too(traj: Path) -> None:
    link = traj.parent / "alias.npz"
    link.symlink_to(traj)
    code, errors = _run(["validate", str(traj), "--json", str(link)])
    assert code == 2 and "is also an input" in errors[0]


def test_a_fifo_and_a_device_are_not_replaced(tmp_path: Path, traj: Path) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    code, errors = _run(["validate", str(traj), "--json", str(fifo)])
    assert code == 2 and "not a regular file" in errors[0]
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    with pytest.raises(OutputError, match="not a regular file"), atomic_write("/dev/null"):
        pass
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_a_symlink_destination_keeps_the_link_and_the_mode(tmp_path: Path) -> None:
    real = tmp_path / "real.json"
    real.write_text("old")
    os.chmod(real, 0o640)
    link = tmp_path / "link.json"
    link.symlink_to(real)
    with atomic_write(link) as fh:
        fh.write("new")
    assert link.is_symlink() and real.read_text() == "new"
    assert stat.S_IMODE(real.stat().st_mode) == 0o640
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.json", "real.json"]


def test_a_directory_destination_and_a_full_disk_are_one_line(tmp_path: Path) -> None:
    with pytest.raises(OutputError, match="is a directory"), atomic_write(tmp_path):
        pass
    target = tmp_path / "out.json"
    with pytest.raises(OutputError, match="No space left on device"), \
            atomic_write(target) as fh:
        fh.write("x")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    assert list(tmp_path.iterdir()) == []


def test_protected_inputs_are_refused_by_every_writer(tmp_path: Path) -> None:
    src = tmp_path / "in.txt"
    src.write_text("keep")
    protect_inputs([src])
    try:
        with pytest.raises(OutputError, match="is also an input"), atomic_write(src) as fh:
            fh.write("lost")
    finally:
        from fpca_robot.fileio import clear_protected_inputs

        clear_protected_inputs()
    assert src.read_text() == "keep"


def test_huge_npz_headers_are_refused_before_reading(tmp_path: Path, traj: Path) -> None:
    bomb = tmp_path / "bomb.npz"
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as archive:
        header = io.BytesIO()
        np.lib.format.write_array_header_1_0(
            header, {"descr": "<f8", "fortran_order": False, "shape": (1 << 40, 10)})
        archive.writestr("t.npy", header.getvalue())
    with pytest.raises(ValueError, match="declares shape"):
        check_npz_sizes(bomb)
    with pytest.raises(TrajectoryFileError, match="declares shape"):
        load_trajectory(bomb)
    zeros = tmp_path / "zeros.npz"
    with zipfile.ZipFile(zeros, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("t.npy", b"\0" * (9 << 20))  # inflates to 9 MB
    with pytest.raises(ValueError, match="inflates to"):
        check_npz_sizes(zeros, max_bytes=1 << 20)


def test_stretched_durations_and_absurd_rates_are_refused(tmp_path: Path, traj: Path) -> None:
    with np.load(traj) as data:
        fields = {k: data[k] for k in data.files}
    long = tmp_path / "long.npz"
    np.savez(long, **{**fields, "t": fields["t"] * 1e6})
    with pytest.raises(TrajectoryFileError, match="more than the 3600 s"):
        load_trajectory(long)
    slow = tmp_path / "slow.npz"
    np.savez(slow, **{**fields, "fps": np.float64(1e-300)})
    with pytest.raises(TrajectoryFileError, match="expected a frame rate"):
        load_trajectory(slow)
