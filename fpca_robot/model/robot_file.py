"""The robot model file: one ``.npz`` of plain arrays (numbers and unicode strings).

Keys: ``format`` (``"fpca-robot-robot-model"``) and ``version``, ``joint_names``, the basis
(``basis_*``), the pose map (``pose_mean``, ``pose_components``, ``pose_eigenvalues``), the
FPCA (``fpca_*``), the training clips (``clip_*``) and the fit settings (``set_*``).
Readers open it with ``allow_pickle=False`` and check every field they use; a human-motion
model file (format ``"fpca-robot-model"``) is recognised and refused by name.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fpca_robot.errors import ModelFileError
from fpca_robot.fda.basis import Basis
from fpca_robot.fileio import save_npz_atomic
from fpca_robot.model.motion_file import (
    check_shapes,
    clip_arrays,
    clip_fields,
    float_fields,
    fpca_arrays,
    fpca_fields,
    model_fields,
    read_npz,
    shared_shapes,
)
from fpca_robot.model.options import RobotFitOptions, options_arrays, read_options
from fpca_robot.model.robot_model import RobotMotionModel

__all__ = ["FORMAT", "VERSION", "load_robot_model", "read_format", "save_robot_model"]

FORMAT = "fpca-robot-robot-model"
VERSION = 1
HUMAN_FORMAT = "fpca-robot-model"
_POSE_FIELDS = ("pose_mean", "pose_components", "pose_eigenvalues")
_FLOAT_FIELDS = (*_POSE_FIELDS, "fpca_mean_coef",
                 "fpca_components_coef", "fpca_eigenvalues", "fpca_scores", "fpca_reference",
                 "clip_durations")


def save_robot_model(model: RobotMotionModel, path: str | os.PathLike[str]) -> None:
    """Write ``model`` to ``path`` atomically (no partial file on failure)."""
    arrays: dict[str, NDArray[Any]] = {
        "format": np.asarray(FORMAT), "version": np.asarray(VERSION, dtype=np.int64),
        "joint_names": np.asarray(model.joint_names, dtype=np.str_),
        "pose_mean": model.pose_mean, "pose_components": model.pose_components,
        "pose_eigenvalues": model.pose_eigenvalues, **fpca_arrays(model),
        **clip_arrays(model),
    }
    arrays.update({f"basis_{k}": v for k, v in model.basis.to_dict().items()})
    arrays.update(options_arrays(model.options))
    save_npz_atomic(path, **arrays)


def read_format(data: dict[str, NDArray[Any]]) -> str | None:
    """The ``format`` field of loaded model arrays, or ``None`` if absent or malformed."""
    fmt = data.get("format")
    if fmt is None or fmt.ndim != 0 or fmt.dtype.kind != "U":
        return None
    return str(fmt)


def _check_format(name: str, data: dict[str, NDArray[Any]]) -> None:
    fmt = read_format(data)
    if fmt == HUMAN_FORMAT:
        raise ModelFileError(f"{name}: a human-motion model (format {HUMAN_FORMAT!r}), not a "
                             "robot model; fit one on robot trajectories with 'fpca-robot "
                             "robot-fit TRAJ.npz... -o robot_model.npz'")
    if fmt != FORMAT:
        keys = ", ".join(sorted(data)[:5])
        raise ModelFileError(f"{name}: not an fpca-robot robot model (format {fmt!r}, expected "
                             f"{FORMAT!r}; keys: {keys})")
    version = data.get("version")
    if version is None or version.ndim != 0 or version.dtype.kind not in "iu":
        raise ModelFileError(f"{name}: model file has no valid 'version' field")
    if int(version) != VERSION:
        raise ModelFileError(f"{name}: robot model file version {int(version)}; this "
                             f"fpca-robot reads version {VERSION}")


def load_robot_model(path: str | os.PathLike[str]) -> RobotMotionModel:
    """Read a robot model file.

    Raises:
        ModelFileError: missing, corrupt, truncated, foreign (no or another ``format``,
            including a human-motion model), another version, or arrays that disagree
            (the message names the file and the field).
    """
    name = os.fspath(path)
    data = read_npz(name, "robot model")
    _check_format(name, data)
    with model_fields(name, "robot model"):
        for key in _FLOAT_FIELDS:
            if data[key].dtype.kind not in "fiu":
                raise ModelFileError(f"field {key} has dtype {data[key].dtype}, expected "
                                     "numbers")
            if not np.all(np.isfinite(data[key])):
                raise ModelFileError(f"field {key} contains NaN or infinity")
        for key in ("joint_names", "clip_names"):
            if data[key].dtype.kind != "U" or data[key].ndim != 1:
                raise ModelFileError(f"field {key} has dtype {data[key].dtype} and shape "
                                     f"{data[key].shape}, expected a 1-D array of strings")
        basis = Basis.from_dict({k[6:]: v for k, v in data.items() if k.startswith("basis_")})
        clips = clip_fields(data)
        model = RobotMotionModel(
            joint_names=tuple(str(s) for s in data["joint_names"]), basis=basis,
            **float_fields(data, {k: k for k in _POSE_FIELDS}), **fpca_fields(data),
            clip_names=tuple(clips.pop("clip_names")), **clips,
            options=read_options(RobotFitOptions, data))
    _check_shapes(model, name)
    return model


def _check_shapes(model: RobotMotionModel, name: str) -> None:
    j = model.n_joints
    d = model.pose_components.shape[1] if model.pose_components.ndim == 2 else -1
    m, n = model.n_components, len(model.clip_names)
    expected = {
        "pose_mean": (model.pose_mean.shape, (j,)),
        "pose_components": (model.pose_components.shape, (j, d)),
        **shared_shapes(model, d, j),
    }
    check_shapes(name, expected)
    if m < 1 or d < 1 or model.eigenvalues.shape[0] < m or n < 1:
        raise ModelFileError(f"{name}: {m} components, {d} pose dims and "
                             f"{model.eigenvalues.shape[0]} eigenvalues for {n} clips are "
                             "inconsistent")
    if not np.all(model.durations > 0) or not np.all(model.eigenvalues >= 0):
        raise ModelFileError(f"{name}: field clip_durations or fpca_eigenvalues has values "
                             "that are not positive")
    if len(set(model.joint_names)) != j:
        raise ModelFileError(f"{name}: field joint_names repeats a name")
