"""The robot trajectory type and its .npz file format."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fpca_robot.errors import TrajectoryFileError
from fpca_robot.robot.trajectory import Trajectory, load_trajectory, save_trajectory

NAMES = ("a", "b", "c")


def _traj(n: int = 10, with_root: bool = True) -> Trajectory:
    rng = np.random.default_rng(0)
    q = rng.normal(size=(n, len(NAMES)))
    root_pos = rng.normal(size=(n, 3)) if with_root else None
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    return Trajectory.from_samples(q, NAMES, 50.0, root_pos, quat if with_root else None)


def _write(path: Path, **arrays: object) -> Path:
    np.savez(path, **arrays)  # type: ignore[arg-type]
    return path


def _good_fields(n: int = 5) -> dict[str, object]:
    return {"t": np.arange(n) / 10.0, "q": np.zeros((n, 3)),
            "joint_names": np.array(NAMES), "fps": np.float64(10.0)}


@pytest.mark.parametrize("with_root", [True, False])
def test_round_trip(tmp_path: Path, with_root: bool) -> None:
    traj = _traj(with_root=with_root)
    path = tmp_path / "traj.npz"
    save_trajectory(path, traj)
    back = load_trajectory(path)
    np.testing.assert_array_equal(back.t, traj.t)
    np.testing.assert_array_equal(back.q, traj.q)
    assert back.joint_names == NAMES
    assert back.fps == 50.0
    if with_root:
        assert back.root_pos is not None and back.root_quat is not None
        assert traj.root_pos is not None and traj.root_quat is not None
        np.testing.assert_array_equal(back.root_pos, traj.root_pos)
        np.testing.assert_array_equal(back.root_quat, traj.root_quat)
    else:
        assert back.root_pos is None and back.root_quat is None
    with np.load(path, allow_pickle=False) as data:
        assert data["joint_names"].dtype.kind == "U"


def test_from_samples_times_and_accessors() -> None:
    traj = _traj(n=11)
    np.testing.assert_allclose(traj.t, np.arange(11) / 50.0)
    assert traj.n_frames == 11
    assert traj.duration == pytest.approx(0.2)
    np.testing.assert_array_equal(traj.column("b"), traj.q[:, 1])
    with pytest.raises(KeyError, match="available: a, b, c"):
        traj.column("zz")


def test_failed_write_leaves_no_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "traj.npz"

    def boom(*args: object, **kwargs: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", boom)
    with pytest.raises(OSError, match="disk full"):
        save_trajectory(path, _traj())
    assert list(tmp_path.iterdir()) == []


def test_nan_in_q_names_file_field_sample_and_joint(tmp_path: Path) -> None:
    fields = _good_fields()
    q = np.zeros((5, 3))
    q[3, 1] = np.nan
    fields["q"] = q
    path = _write(tmp_path / "bad.npz", **fields)
    with pytest.raises(TrajectoryFileError) as err:
        load_trajectory(path)
    msg = str(err.value)
    assert str(path) in msg and "'q'" in msg and "sample 3" in msg and "'b'" in msg


@pytest.mark.parametrize("field, value, needle", [
    ("q", np.zeros((4, 3)), "field 'q' has shape (4, 3)"),
    ("q", np.zeros((5, 2)), "'joint_names' has 3 names but 'q' has 2 columns"),
    ("t", np.array([0.0, 0.1, 0.1, 0.3, 0.4]), "not strictly increasing at sample 2"),
    ("t", np.array([0.0, 0.1, np.inf, 0.3, 0.4]), "field 't' has NaN or infinity"),
    ("fps", np.float64(-1.0), "field 'fps' is -1.0"),
    ("fps", np.array([1.0, 2.0]), "field 'fps' has shape (2,)"),
    ("joint_names", np.array(["a", "a", "c"]), "repeats ['a']"),
    ("joint_names", np.array([1, 2, 3]), "expected a 1-D array of strings"),
    ("root_pos", np.zeros((5, 2)), "field 'root_pos' has shape (5, 2)"),
    ("root_quat", np.zeros((5, 4)), "has norm 0.000000"),
    ("q", np.array(["x"] * 15).reshape(5, 3), "field 'q' has dtype"),
])
def test_bad_field_is_named(tmp_path: Path, field: str, value: object, needle: str) -> None:
    fields = _good_fields()
    fields[field] = value
    path = _write(tmp_path / "bad.npz", **fields)
    with pytest.raises(TrajectoryFileError) as err:
        load_trajectory(path)
    assert str(path) in str(err.value)
    assert needle in str(err.value)


def test_missing_field(tmp_path: Path) -> None:
    fields = _good_fields()
    del fields["joint_names"]
    path = _write(tmp_path / "bad.npz", **fields)
    with pytest.raises(TrajectoryFileError, match=r"missing field\(s\) \['joint_names'\]"):
        load_trajectory(path)


def test_pickled_object_array_refused(tmp_path: Path) -> None:
    fields = _good_fields()
    fields["q"] = np.array([None] * 15, dtype=object).reshape(5, 3)
    path = tmp_path / "obj.npz"
    np.savez(path, **fields)  # type: ignore[arg-type]
    with pytest.raises(TrajectoryFileError, match="obj.npz"):
        load_trajectory(path)


def test_not_an_npz_and_missing_file(tmp_path: Path) -> None:
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip at all")
    with pytest.raises(TrajectoryFileError, match="junk.npz: not a trajectory .npz file "
                       r"\(neither a zip archive nor a .npy array\)"):
        load_trajectory(junk)
    with pytest.raises(TrajectoryFileError, match="no such trajectory file"):
        load_trajectory(tmp_path / "absent.npz")


def test_in_memory_checks() -> None:
    with pytest.raises(TrajectoryFileError, match="<trajectory>: field 'q' has nan"):
        Trajectory.from_samples(np.array([[0.0, np.nan, 0.0]]), NAMES, 10.0)
    with pytest.raises(TrajectoryFileError, match="empty name"):
        Trajectory.from_samples(np.zeros((2, 3)), ("a", "", "c"), 10.0)


def test_check_joint_names() -> None:
    traj = _traj()
    traj.check_joint_names(NAMES)
    with pytest.raises(TrajectoryFileError, match=r"missing \['d'\], unknown \['c'\]"):
        traj.check_joint_names(("a", "b", "d"))
    with pytest.raises(TrajectoryFileError, match="another order"):
        traj.check_joint_names(("c", "b", "a"))
