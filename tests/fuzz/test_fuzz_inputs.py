"""Fuzzing every command's file inputs: mutated bytes and hostile headers.

Each case runs the command in this process (``fpca_robot.cli.main``) on a mutated copy of a
valid input and asserts what the README promises for bad input: exit status 2 (or 0 where
the mutation left a valid file), exactly one error line, no traceback (an undiagnosed
exception fails the test), the output destination untouched and no temporary file left.
Inputs: trajectories (``.npz``, read by ``play``, ``validate``...), robot configs and
calibration files (TOML, read by every robot command), BVH clips (``cycles``, ``fit``...).
The byte mutations are drawn by hypothesis (bounded: ``max_examples`` per input kind,
about 250 cases in all, a few seconds each batch); the hostile headers are fixed cases.
"""

from __future__ import annotations

import io
import tempfile
import zipfile
from collections.abc import Callable
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fpca_robot.cli import main
from fpca_robot.demo.family import generate_clip
from fpca_robot.motion.bvh import format_bvh
from fpca_robot.robot import load_robot

REPO = Path(__file__).resolve().parents[2]
OP3 = REPO / "configs" / "op3.toml"
NO_PORT = "/dev/ttyFPCA_fuzz_none"
DEST_TEXT = "destination before the run\n"
FUZZ = settings(max_examples=50, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _trajectory_bytes() -> bytes:
    robot = load_robot(OP3, require_mjcf=False)
    t = np.arange(0.0, 0.2, 0.01)
    buf = io.BytesIO()
    np.savez_compressed(buf, t=t, q=np.tile(robot.standing_q(), (t.size, 1)),
                        joint_names=np.array(robot.joint_names), fps=np.float64(100))
    return buf.getvalue()


SEEDS = {
    "trajectory": _trajectory_bytes(),
    "robot": OP3.read_bytes(),
    "calibration": b'[calibration]\nrobot = "op3"\nreference = "zero"\n\n[offsets]\n'
                   b"r_sho_pitch = 0.01\nl_knee = -0.02\n",
    "bvh": format_bvh(generate_clip("walk", seed=0, fps=30.0)).encode(),
}


def _argv(kind: str, path: Path, dest: Path, traj: Path) -> list[str]:
    if kind == "trajectory":
        return ["play", str(path), "--robot", str(OP3), "--port", NO_PORT,
                "--stats-json", str(dest)]
    if kind == "robot":
        return ["play", str(traj), "--robot", str(path), "--port", NO_PORT,
                "--stats-json", str(dest)]
    if kind == "calibration":
        return ["play", str(traj), "--robot", str(OP3), "--calibration", str(path),
                "--port", NO_PORT, "--stats-json", str(dest)]
    return ["cycles", str(path), "-o", str(dest.parent / "cycles")]


def check_case(kind: str, data: bytes, *, must_fail: bool) -> tuple[int, str]:
    """Run one case in a fresh folder; assert the bad-input promises; return (code, error)."""
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        path = folder / {"trajectory": "in.npz", "robot": "robot.toml",
                         "calibration": "cal.toml", "bvh": "clip.bvh"}[kind]
        path.write_bytes(data)
        traj = folder / "t.npz"
        traj.write_bytes(SEEDS["trajectory"])
        dest = folder / "stats.json"
        dest.write_text(DEST_TEXT)
        before = sorted(p.name for p in folder.iterdir())
        out, err = io.StringIO(), io.StringIO()
        with redirect_stdout(out), redirect_stderr(err):
            code = main(_argv(kind, path, dest, traj))
        errors = [line for line in err.getvalue().splitlines() if ": error: " in line]
        assert "Traceback" not in err.getvalue()
        assert code in ((2,) if must_fail else (0, 2)), (code, err.getvalue()[-500:])
        if code == 2:
            assert len(errors) == 1, err.getvalue()
        assert dest.read_text() == DEST_TEXT
        after = sorted(p.name for p in folder.iterdir() if p.name != "cycles")
        assert after == before, after
        leftovers = [p.name for p in folder.rglob("*.part*")]
        assert leftovers == []
        return code, errors[0] if errors else ""


def _mutate(seed: bytes) -> st.SearchStrategy[bytes]:
    n = len(seed)
    edits = st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, 255)),
                     min_size=1, max_size=12)
    cut = st.one_of(st.none(), st.integers(0, n))

    def apply(args: tuple[list[tuple[int, int]], int | None]) -> bytes:
        buf = bytearray(seed)
        for pos, value in args[0]:
            buf[pos] = value
        return bytes(buf if args[1] is None else buf[:args[1]])

    return st.tuples(edits, cut).map(apply)


@pytest.mark.parametrize("kind", ["trajectory", "robot", "calibration"])
def test_the_seeds_are_valid(kind: str) -> None:
    code, error = check_case(kind, SEEDS[kind], must_fail=True)
    assert f"port {NO_PORT} cannot be opened" in error  # got as far as the port


@FUZZ
@given(data=_mutate(SEEDS["trajectory"]))
def test_mutated_trajectories(data: bytes) -> None:
    check_case("trajectory", data, must_fail=True)


@FUZZ
@given(data=_mutate(SEEDS["robot"]))
def test_mutated_robot_configs(data: bytes) -> None:
    check_case("robot", data, must_fail=True)


@FUZZ
@given(data=_mutate(SEEDS["calibration"]))
def test_mutated_calibration_files(data: bytes) -> None:
    check_case("calibration", data, must_fail=True)


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(data=_mutate(SEEDS["bvh"]))
def test_mutated_bvh_clips(data: bytes) -> None:
    check_case("bvh", data, must_fail=False)


def _npz(**arrays: object) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    return buf.getvalue()


def _raw_npz(members: dict[str, bytes], method: int = zipfile.ZIP_STORED) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", method) as archive:
        for name, payload in members.items():
            archive.writestr(name, payload)
    return buf.getvalue()


def _header(shape: tuple[int, ...], descr: str = "<f8") -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": descr, "fortran_order": False,
                                               "shape": shape})
    return buf.getvalue()


def _fields() -> dict[str, np.ndarray]:
    with np.load(io.BytesIO(SEEDS["trajectory"])) as data:
        return {k: data[k] for k in data.files}


def _deflate_corrupt() -> bytes:
    good = bytearray(_raw_npz({"t.npy": _header((1000,)) + bytes(8000)}, zipfile.ZIP_DEFLATED))
    at = good.find(b"t.npy") + 5 + 20  # inside the first member's compressed data
    good[at:at + 8] = b"\xff" * 8
    return bytes(good)


HOSTILE: dict[str, Callable[[], bytes]] = {
    "72 TiB header": lambda: _raw_npz({"t.npy": _header((1 << 40, 9))}),
    "object array (pickle)": lambda: _npz(**{**_fields(),
                                             "q": np.array([{"a": 1}], dtype=object)}),
    "stretched x1e6": lambda: _npz(**{**_fields(), "t": _fields()["t"] * 1e6}),
    "fps 1e-300": lambda: _npz(**{**_fields(), "fps": np.float64(1e-300)}),
    "q of 1e308": lambda: _npz(**{**_fields(), "q": _fields()["q"] * 0 + 1e308}),
    "negative shape": lambda: _raw_npz({"t.npy": _header((-5,))}),
    "corrupt deflate": _deflate_corrupt,
    "zip bomb": lambda: _raw_npz({"t.npy": _header((300_000_000,)) + bytes(1 << 16)},
                                 zipfile.ZIP_DEFLATED),
    "not a zip": lambda: b"\x93NUMPY" + bytes(100),
    "empty": lambda: b"",
}


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_hostile_trajectory_files(case: str) -> None:
    code, error = check_case("trajectory", HOSTILE[case](), must_fail=True)
    assert "in.npz" in error, error


HOSTILE_BVH = {
    "CHANNELS superscript": lambda s: s.replace("CHANNELS 6", "CHANNELS \u00b2", 1),
    "Frame Time 1e-300": lambda s: _frame_time(s, "1e-300"),
    "Frame Time 1e300": lambda s: _frame_time(s, "1e300"),
    "offsets of 1e308": lambda s: s.replace("OFFSET", "OFFSET 1e308 1e308 1e308 ", 1),
    "1000-deep hierarchy": lambda s: _deep(1000),
    "latin-1": lambda s: s.replace("Hips", "H\u00e9ps"),
}


def _frame_time(text: str, value: str) -> str:
    lines = text.splitlines()
    return "\n".join(f"Frame Time: {value}" if line.startswith("Frame Time") else line
                     for line in lines) + "\n"


def _deep(n: int) -> str:
    lines = ["HIERARCHY", "ROOT j0", "{", "OFFSET 0 0 0",
             "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"]
    for i in range(1, n):
        lines += [f"JOINT j{i}", "{", "OFFSET 0 1 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    lines += ["}"] * n + ["MOTION", "Frames: 1", "Frame Time: 0.033",
                          " ".join(["0"] * (6 + 3 * (n - 1)))]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("case", sorted(HOSTILE_BVH))
def test_hostile_bvh_clips(case: str) -> None:
    text = HOSTILE_BVH[case](SEEDS["bvh"].decode())
    data = text.encode("latin-1") if case == "latin-1" else text.encode()
    check_case("bvh", data, must_fail=False)
