"""The robot trajectory value type and its ``.npz`` file format.

A trajectory is what the robot executes: joint angles sampled at a fixed rate, with the
joint names that say which column is which, and optionally the path of the floating base
(the torso) for simulation and display.

File format (``.npz``, no pickles):

- ``t`` (T,) seconds, strictly increasing;
- ``q`` (T, J) joint angles [rad];
- ``joint_names`` (J,) strings, unique;
- ``fps`` () frames per second;
- optional ``root_pos`` (T, 3) metres and ``root_quat`` (T, 4) unit quaternions ``wxyz``.

Readers check every shape, finiteness and the names, and raise
:class:`~fpca_robot.errors.TrajectoryFileError` naming the file and the field.
"""

from __future__ import annotations

import contextlib
import math
import os
import zipfile
import zlib
from collections.abc import Iterator
from contextvars import ContextVar
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fpca_robot.errors import TrajectoryFileError
from fpca_robot.fileio import check_npz_sizes, npz_read_problem, save_npz_atomic

MAX_DURATION_S = 3600.0
"""Longest trajectory accepted [s] (an hour; longer ones are refused before any work)."""
MAX_ANGLE_RAD = 8 * math.pi
"""Largest joint angle a trajectory may hold [rad] (four turns; joint limits are far less)."""
MIN_FPS, MAX_FPS = 0.1, 10_000.0
"""Frame rates accepted [Hz]."""

__all__ = ["Trajectory", "load_trajectory", "save_trajectory", "trajectory_source"]

FloatArray = NDArray[np.float64]

_QUAT_NORM_TOL = 1e-3
_SOURCE: ContextVar[str] = ContextVar("trajectory_source", default="<trajectory>")


@contextlib.contextmanager
def trajectory_source(name: str) -> Iterator[None]:
    """Within the block, a trajectory built in memory names ``name`` in its errors.

    A trajectory made from an input (a retargeted BVH, a root estimate) that fails its
    checks then says where it came from (e.g. ``"trajectory made from walk.bvh"``) rather
    than ``<trajectory>``. The command line sets it to the command's input file.
    """
    token = _SOURCE.set(name)
    try:
        yield
    finally:
        _SOURCE.reset(token)


def _first_bad_row(arr: FloatArray) -> int:
    """Index of the first row with a NaN or infinity."""
    bad = ~np.isfinite(arr.reshape(arr.shape[0], -1)).all(axis=1)
    return int(np.argmax(bad))


def _check_per_sample(where: str, key: str, arr: FloatArray, shape: tuple[int, int],
                      layout: str = "") -> None:
    """Refuse a per-sample field ``key`` of another ``shape`` or with NaN or infinity.

    ``layout`` follows the expected shape in the message (e.g. ``" wxyz"``).
    """
    if arr.shape != shape:
        raise TrajectoryFileError(f"{where}: field '{key}' has shape {arr.shape}, expected "
                                  f"{shape}{layout}")
    if not np.all(np.isfinite(arr)):
        raise TrajectoryFileError(f"{where}: field '{key}' has NaN or infinity at sample "
                                  f"{_first_bad_row(arr)}")


def _check(where: str, t: FloatArray, q: FloatArray, names: tuple[str, ...], fps: float,
           root_pos: FloatArray | None, root_quat: FloatArray | None) -> None:
    """Raise :class:`TrajectoryFileError` (prefixed ``where``) if the fields disagree."""
    if t.ndim != 1 or t.shape[0] < 1:
        raise TrajectoryFileError(f"{where}: field 't' has shape {t.shape}, expected (T,) "
                                  "with T >= 1")
    n = t.shape[0]
    if q.ndim != 2 or q.shape[0] != n:
        raise TrajectoryFileError(f"{where}: field 'q' has shape {q.shape}, expected "
                                  f"({n}, J) to match 't'")
    if len(names) != q.shape[1]:
        raise TrajectoryFileError(f"{where}: field 'joint_names' has {len(names)} names but "
                                  f"'q' has {q.shape[1]} columns")
    if len(names) == 0:
        raise TrajectoryFileError(f"{where}: field 'joint_names' is empty")
    if any(not name for name in names):
        raise TrajectoryFileError(f"{where}: field 'joint_names' contains an empty name")
    if len(set(names)) != len(names):
        dup = sorted({x for x in names if names.count(x) > 1})
        raise TrajectoryFileError(f"{where}: field 'joint_names' repeats {dup}")
    if not (np.isfinite(fps) and MIN_FPS <= fps <= MAX_FPS):
        raise TrajectoryFileError(f"{where}: field 'fps' is {fps!r}, expected a frame rate "
                                  f"in [{MIN_FPS:g}, {MAX_FPS:g}] Hz")
    if not np.all(np.isfinite(t)):
        raise TrajectoryFileError(f"{where}: field 't' has NaN or infinity at sample "
                                  f"{int(np.argmax(~np.isfinite(t)))}")
    if n > 1 and float(t[-1] - t[0]) > MAX_DURATION_S:
        raise TrajectoryFileError(f"{where}: field 't' spans {float(t[-1] - t[0]):.6g} s, "
                                  f"more than the {MAX_DURATION_S:g} s a trajectory may last")
    if n > 1 and np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0))
        raise TrajectoryFileError(f"{where}: field 't' is not strictly increasing at sample "
                                  f"{k + 1} ({float(t[k])!r} then {float(t[k + 1])!r})")
    if not np.all(np.isfinite(q)):
        row = _first_bad_row(q)
        col = int(np.argmax(~np.isfinite(q[row])))
        raise TrajectoryFileError(f"{where}: field 'q' has {float(q[row, col])} at sample {row} "
                                  f"(t = {t[row]:.4f} s), joint {names[col]!r}; expected "
                                  "finite radians")
    if q.size and float(np.abs(q).max()) > MAX_ANGLE_RAD:
        row, col = (int(v) for v in np.unravel_index(int(np.argmax(np.abs(q))), q.shape))
        raise TrajectoryFileError(f"{where}: field 'q' has {float(q[row, col]):.6g} rad at "
                                  f"sample {row}, joint {names[col]!r}; expected angles within "
                                  f"+-{MAX_ANGLE_RAD:g} rad")
    if root_pos is not None:
        _check_per_sample(where, "root_pos", root_pos, (n, 3))
    if root_quat is not None:
        _check_per_sample(where, "root_quat", root_quat, (n, 4), " wxyz")
        norm = np.linalg.norm(root_quat, axis=1)
        if np.any(np.abs(norm - 1.0) > _QUAT_NORM_TOL):
            k = int(np.argmax(np.abs(norm - 1.0)))
            raise TrajectoryFileError(f"{where}: field 'root_quat' at sample {k} has norm "
                                      f"{norm[k]:.6f}, expected unit quaternions")


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Robot joint angles over time.

    Attributes:
        t: sample times [s], shape (T,), strictly increasing.
        q: joint angles [rad], shape (T, J).
        joint_names: robot joint name of each column, shape (J,).
        fps: sample rate [1/s].
        root_pos: torso position [m] in a Z-up world, shape (T, 3), or ``None``.
        root_quat: torso orientation, unit quaternions ``wxyz``, shape (T, 4), or ``None``.
        goal_offset: what to add to ``q`` for the servo goals [rad], shape (T, J), or
            ``None``: a feed-forward for the servos' compliance under load (``q`` is the
            pose the robot should take, ``q + goal_offset`` what loaded position servos
            must be asked for to take it; see :mod:`fpca_robot.balance.compliance`).
    """

    t: FloatArray
    q: FloatArray
    joint_names: tuple[str, ...]
    fps: float
    root_pos: FloatArray | None = None
    root_quat: FloatArray | None = None
    goal_offset: FloatArray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "t", np.asarray(self.t, dtype=np.float64))
        object.__setattr__(self, "q", np.asarray(self.q, dtype=np.float64))
        object.__setattr__(self, "joint_names", tuple(str(x) for x in self.joint_names))
        object.__setattr__(self, "fps", float(self.fps))
        for name in ("root_pos", "root_quat", "goal_offset"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, np.asarray(value, dtype=np.float64))
        where = _SOURCE.get()
        _check(where, self.t, self.q, self.joint_names, self.fps, self.root_pos,
               self.root_quat)
        _check_offset(where, self.goal_offset, self.q.shape)

    @property
    def goals(self) -> FloatArray:
        """The servo goals [rad], shape (T, J): ``q`` plus ``goal_offset`` if any."""
        return self.q if self.goal_offset is None else self.q + self.goal_offset

    @classmethod
    def from_samples(cls, q: FloatArray, joint_names: tuple[str, ...] | list[str], fps: float,
                     root_pos: FloatArray | None = None,
                     root_quat: FloatArray | None = None) -> Trajectory:
        """A trajectory sampled uniformly from ``t = 0`` at ``fps``.

        Args:
            q: joint angles [rad], shape (T, J).
            joint_names: names of the J joints.
            fps: sample rate [1/s].
            root_pos: torso position [m], shape (T, 3), optional.
            root_quat: torso orientation wxyz, shape (T, 4), optional.
        """
        q = np.asarray(q, dtype=np.float64)
        n = q.shape[0] if q.ndim else 0
        t = np.arange(n, dtype=np.float64) / float(fps)
        return cls(t, q, tuple(joint_names), fps, root_pos, root_quat)

    @property
    def n_frames(self) -> int:
        """Number of samples T."""
        return int(self.q.shape[0])

    @property
    def duration(self) -> float:
        """Time span [s] from the first to the last sample."""
        return float(self.t[-1] - self.t[0])

    def column(self, joint: str) -> FloatArray:
        """The angles [rad] of one joint, shape (T,); raises KeyError listing the joints."""
        try:
            return self.q[:, self.joint_names.index(joint)]
        except ValueError:
            raise KeyError(f"joint {joint!r} not in trajectory; available: "
                           f"{', '.join(self.joint_names)}") from None

    def check_joint_names(self, expected: tuple[str, ...] | list[str],
                          where: str | None = None) -> None:
        """Raise :class:`TrajectoryFileError` unless the joints are ``expected``, in order.

        ``where`` names the trajectory in the message (default: see
        :func:`trajectory_source`).
        """
        expected = tuple(expected)
        where = _SOURCE.get() if where is None else where
        if self.joint_names == expected:
            return
        missing = [n for n in expected if n not in self.joint_names]
        extra = [n for n in self.joint_names if n not in expected]
        if missing or extra:
            raise TrajectoryFileError(f"{where}: field 'joint_names' does not match the robot: "
                                      f"missing {missing}, unknown {extra}")
        raise TrajectoryFileError(f"{where}: field 'joint_names' has the robot's joints in "
                                  f"another order: {list(self.joint_names)}, expected "
                                  f"{list(expected)}")


def _check_offset(where: str, offset: FloatArray | None, shape: tuple[int, ...]) -> None:
    if offset is None:
        return
    if offset.shape != shape:
        raise TrajectoryFileError(f"{where}: field 'goal_offset' has shape {offset.shape}, "
                                  f"expected {shape} like 'q'")
    if not np.all(np.isfinite(offset)):
        raise TrajectoryFileError(f"{where}: field 'goal_offset' has NaN or infinity at "
                                  f"sample {_first_bad_row(offset)}")


def save_trajectory(path: str | os.PathLike[str], traj: Trajectory) -> None:
    """Write ``traj`` to ``path`` (``.npz``) atomically: no partial file on failure."""
    arrays: dict[str, Any] = {
        "t": traj.t,
        "q": traj.q,
        "joint_names": np.asarray(traj.joint_names, dtype=np.str_),
        "fps": np.float64(traj.fps),
    }
    if traj.root_pos is not None:
        arrays["root_pos"] = traj.root_pos
    if traj.root_quat is not None:
        arrays["root_quat"] = traj.root_quat
    if traj.goal_offset is not None:
        arrays["goal_offset"] = traj.goal_offset
    save_npz_atomic(path, **arrays)


def _float_field(where: str, data: Any, key: str) -> FloatArray:
    """Field ``key`` as a float array; raises if it is not numeric."""
    arr = data[key]
    if arr.dtype.kind not in "fiu":
        raise TrajectoryFileError(f"{where}: field {key!r} has dtype {arr.dtype}, expected "
                                  "numbers")
    return np.asarray(arr, dtype=np.float64)


def load_trajectory(path: str | os.PathLike[str]) -> Trajectory:
    """Read and check a trajectory file.

    Raises:
        TrajectoryFileError: the file is missing, not an ``.npz`` archive, lacks a field,
            or a field has the wrong shape, type or non-finite values (the message names
            the file and the field).
    """
    where = str(path)
    if not Path(path).is_file():
        raise TrajectoryFileError(f"{where}: no such trajectory file")
    try:
        check_npz_sizes(path)
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, zlib.error) as exc:
        raise TrajectoryFileError(npz_read_problem(where, exc, "trajectory")) from None
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise TrajectoryFileError(f"{where}: not an .npz archive of named arrays")
    with data:
        try:
            missing = [k for k in ("t", "q", "joint_names", "fps") if k not in data.files]
            if missing:
                raise TrajectoryFileError(f"{where}: missing field(s) {missing}; a trajectory "
                                          "has t, q, joint_names, fps")
            t = _float_field(where, data, "t")
            q = _float_field(where, data, "q")
            raw_names = data["joint_names"]
            if raw_names.dtype.kind != "U" or raw_names.ndim != 1:
                raise TrajectoryFileError(f"{where}: field 'joint_names' has dtype "
                                          f"{raw_names.dtype} shape {raw_names.shape}, "
                                          "expected a 1-D array of strings")
            names = tuple(str(x) for x in raw_names)
            fps_arr = _float_field(where, data, "fps")
            if fps_arr.size != 1:
                raise TrajectoryFileError(f"{where}: field 'fps' has shape {fps_arr.shape}, "
                                          "expected a single number")
            fps = float(fps_arr.reshape(-1)[0])
            root_pos = _float_field(where, data, "root_pos") if "root_pos" in data.files \
                else None
            root_quat = _float_field(where, data, "root_quat") if "root_quat" in data.files \
                else None
            offset = _float_field(where, data, "goal_offset") \
                if "goal_offset" in data.files else None
        except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
            if isinstance(exc, TrajectoryFileError):
                raise
            problem = npz_read_problem(where, exc, "trajectory")
            raise TrajectoryFileError(problem if "pickle" in problem else
                                      f"{where}: unreadable field ({exc})") from None
    _check(where, t, q, names, fps, root_pos, root_quat)
    _check_offset(where, offset, q.shape)
    return Trajectory(t, q, names, fps, root_pos, root_quat, offset)
