"""The model file: one ``.npz`` of plain arrays (numbers and unicode strings, no pickles).

Keys: ``format`` (``"fpca-robot-model"``) and ``version`` first, then the feature spec and
skeleton (``skel_*``, ``feat_*``), the basis (``basis_*``), the pose PCA (``pose_*``), the
FPCA (``fpca_*``), the training clips (``clip_*``) and the fit settings (``set_*``).
Readers open it with ``allow_pickle=False`` and check every field they use.
"""

from __future__ import annotations

import os
import zipfile
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fpca_robot.errors import FpcaRobotError, ModelFileError
from fpca_robot.fda.basis import Basis
from fpca_robot.fda.posepca import PosePCA
from fpca_robot.fileio import check_npz_sizes, npz_read_problem, save_npz_atomic
from fpca_robot.model.features import FeatureSpec
from fpca_robot.model.motion_model import MotionModel
from fpca_robot.model.options import MotionFitOptions, options_arrays, read_options

__all__ = ["FORMAT", "MAX_MODEL_VALUE", "VERSION", "check_shapes", "clip_arrays", "clip_fields",
           "fpca_arrays", "fpca_fields", "float_fields", "load_model", "model_fields",
           "read_npz", "save_model", "shared_shapes"]

FORMAT = "fpca-robot-model"
VERSION = 1


def fpca_arrays(model: Any) -> dict[str, NDArray[Any]]:
    """The ``fpca_*`` arrays of a model file (the same in human and robot model files).

    Args:
        model: a :class:`~fpca_robot.model.motion_model.MotionModel` or a
            :class:`~fpca_robot.model.robot_model.RobotMotionModel`.
    """
    return {
        "fpca_periodic": np.asarray(model.periodic),
        "fpca_n_samples": np.asarray(model.n_samples, dtype=np.int64),
        "fpca_mean_coef": model.mean_coef,
        "fpca_components_coef": model.components_coef,
        "fpca_eigenvalues": model.eigenvalues,
        "fpca_scores": model.scores,
        "fpca_reference": model.reference,
    }


def fpca_fields(data: dict[str, NDArray[Any]]) -> dict[str, Any]:
    """The model constructor's arguments read from the ``fpca_*`` arrays.

    Keys: ``periodic``, ``n_samples``, ``mean_coef``, ``components_coef``,
    ``eigenvalues``, ``scores``, ``reference`` (float arrays as float64).

    Raises:
        KeyError: a field is missing.
    """
    return {
        "periodic": bool(data["fpca_periodic"]),
        "n_samples": int(data["fpca_n_samples"]),
        "mean_coef": np.asarray(data["fpca_mean_coef"], dtype=np.float64),
        "components_coef": np.asarray(data["fpca_components_coef"], dtype=np.float64),
        "eigenvalues": np.asarray(data["fpca_eigenvalues"], dtype=np.float64),
        "scores": np.asarray(data["fpca_scores"], dtype=np.float64),
        "reference": np.asarray(data["fpca_reference"], dtype=np.float64),
    }


def float_fields(data: dict[str, NDArray[Any]], keys: dict[str, str]) -> dict[str, Any]:
    """Constructor arguments read as float64 arrays: ``{argument: file key}``.

    Raises:
        KeyError: a field is missing.
    """
    return {arg: np.asarray(data[key], dtype=np.float64) for arg, key in keys.items()}


def clip_arrays(model: Any) -> dict[str, NDArray[Any]]:
    """The ``clip_names``, ``clip_frames`` and ``clip_durations`` arrays (both model kinds)."""
    return {"clip_names": np.asarray(model.clip_names, dtype=np.str_),
            "clip_frames": model.clip_frames, "clip_durations": model.durations}


def clip_fields(data: dict[str, NDArray[Any]]) -> dict[str, Any]:
    """The model constructor's ``clip_names``, ``clip_frames`` and ``durations``.

    Raises:
        KeyError: a field is missing.
    """
    return {"clip_names": [str(s) for s in data["clip_names"]],
            "clip_frames": np.asarray(data["clip_frames"], dtype=np.int64),
            "durations": np.asarray(data["clip_durations"], dtype=np.float64)}


def model_arrays(model: MotionModel) -> dict[str, NDArray[Any]]:
    """Every array of the model file, by key."""
    out: dict[str, NDArray[Any]] = {"format": np.asarray(FORMAT),
                                    "version": np.asarray(VERSION, dtype=np.int64)}
    out.update(model.spec.to_arrays())
    out.update({f"basis_{k}": v for k, v in model.basis.to_dict().items()})
    out.update({f"pose_{k}": v for k, v in model.pose.to_dict().items()})
    out.update({
        **fpca_arrays(model),
        "fpca_reference_index": np.asarray(model.reference_index, dtype=np.int64),
        **clip_arrays(model),
        "clip_fps": model.fps,
        "clip_speeds": model.speeds,
        "clip_root_profiles": model.root_profiles,
    })
    out.update(options_arrays(model.options))
    return out


def save_model(model: MotionModel, path: str | os.PathLike[str]) -> None:
    """Write ``model`` to ``path`` atomically (no partial file on failure)."""
    save_npz_atomic(path, **model_arrays(model))


def read_npz(path: str, what: str = "model") -> dict[str, NDArray[Any]]:
    """Every array of a model ``.npz`` file, read without pickles.

    Args:
        path: the file.
        what: the kind of model named in the messages (``"model"``, ``"robot model"``).

    Raises:
        ModelFileError: missing, a folder, a single ``.npy`` array, corrupt or truncated.
    """
    if not os.path.exists(path):
        raise ModelFileError(f"{path}: no such model file")
    if os.path.isdir(path):
        raise ModelFileError(f"{path}: is a folder, expected a {what} .npz file")
    errors = (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError, zipfile.LargeZipFile,
              zlib.error)
    try:
        check_npz_sizes(path)
        npz = np.load(path, allow_pickle=False)
    except errors as exc:
        raise ModelFileError(npz_read_problem(path, exc, what)) from exc
    if not isinstance(npz, np.lib.npyio.NpzFile):
        raise ModelFileError(f"{path}: a single .npy array, not an fpca-robot {what} .npz")
    try:
        with npz:
            arrays = {k: np.asarray(npz[k]) for k in npz.files}
    except errors as exc:
        raise ModelFileError(npz_read_problem(path, exc, what)) from exc
    _check_magnitudes(path, arrays)
    return arrays


MAX_MODEL_VALUE = 1e6
"""Largest magnitude a model file's number may have (its angles, metres, seconds and rates
are far smaller; larger finite values are corruption and overflow the synthesis)."""


def _check_magnitudes(path: str, arrays: dict[str, NDArray[Any]]) -> None:
    """Refuse a finite float beyond :data:`MAX_MODEL_VALUE`, naming the field and index."""
    for key, arr in arrays.items():
        if arr.dtype.kind != "f" or not arr.size:
            continue
        with np.errstate(invalid="ignore"):
            bad = np.isfinite(arr) & (np.abs(arr) > MAX_MODEL_VALUE)
        if bad.any():
            index = tuple(int(i) for i in np.argwhere(bad)[0])
            where = f"[{', '.join(map(str, index))}]" if index else ""
            raise ModelFileError(f"{path}: field {key}{where} is {float(arr[index]):g}, beyond "
                                 f"+-{MAX_MODEL_VALUE:g}; a model's angles, lengths, times and "
                                 "rates are far smaller (a corrupt file?)")


@contextmanager
def model_fields(name: str, what: str = "model") -> Iterator[None]:
    """Turn a failure while building a model from file ``name``'s arrays into one error.

    A missing key, a bad value or another project error becomes a
    :class:`ModelFileError` naming the file (and the field, for a missing one).
    """
    try:
        yield
    except KeyError as exc:
        raise ModelFileError(f"{name}: {what} file lacks field {exc}") from exc
    except ModelFileError as exc:
        raise ModelFileError(f"{name}: {exc}") from exc
    except (FpcaRobotError, ValueError, TypeError) as exc:
        raise ModelFileError(f"{name}: {what} file is invalid: {exc}") from exc


def check_shapes(name: str, expected: dict[str, tuple[tuple[int, ...], tuple[int, ...]]]
                 ) -> None:
    """Refuse the first field whose shape is not the expected one.

    Args:
        name: the file, for the message.
        expected: by field key, (its shape, the shape it must have).
    """
    for key, (got, want) in expected.items():
        if got != want:
            raise ModelFileError(f"{name}: field {key} has shape {got}, expected {want}")


def shared_shapes(model: Any, d: int, dim: int) -> dict[str, tuple[tuple[int, ...],
                                                                     tuple[int, ...]]]:
    """The shape checks of the ``fpca_*`` and ``clip_*`` fields both model files have.

    Args:
        model: a human or robot model just built from a file.
        d: its reduced pose dimension.
        dim: its curve dimension (features or joints).

    Returns:
        by field key, (its shape, the shape it must have), for :func:`check_shapes`.
    """
    k, m, s, n = model.basis.n_basis, model.n_components, model.n_samples, len(
        model.clip_names)
    return {"fpca_mean_coef": (model.mean_coef.shape, (d, k)),
            "fpca_components_coef": (model.components_coef.shape, (m, d, k)),
            "fpca_scores": (model.scores.shape, (n, m)),
            "fpca_reference": (model.reference.shape, (s, dim)),
            "clip_frames": (model.clip_frames.shape, (n,)),
            "clip_durations": (model.durations.shape, (n,))}


def load_model(path: str | os.PathLike[str]) -> MotionModel:
    """Read a model file.

    Raises:
        ModelFileError: missing, corrupt, truncated, foreign (no or another ``format``),
            another version, or arrays that disagree.
    """
    name = os.fspath(path)
    data = read_npz(name)
    fmt = str(data["format"]) if "format" in data and data["format"].ndim == 0 else None
    if fmt != FORMAT:
        keys = ", ".join(sorted(data)[:5])
        raise ModelFileError(f"{name}: not an fpca-robot model (format {fmt!r}, expected "
                             f"{FORMAT!r}; keys: {keys})")
    try:
        version = int(data["version"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelFileError(f"{name}: model file has no valid 'version' field") from exc
    if version != VERSION:
        raise ModelFileError(f"{name}: model file version {version}; this fpca-robot reads "
                             f"version {VERSION}")
    with model_fields(name):
        spec = FeatureSpec.from_arrays(data)
        basis = Basis.from_dict({k[6:]: v for k, v in data.items() if k.startswith("basis_")})
        pose = PosePCA.from_arrays(data["pose_mean"], data["pose_components"],
                                   data["pose_eigenvalues"])
        model = MotionModel(
            spec=spec, basis=basis, pose=pose, **fpca_fields(data),
            reference_index=int(data["fpca_reference_index"]), **clip_fields(data),
            **float_fields(data, {k: f"clip_{k}" for k in ("fps", "speeds", "root_profiles")}),
            options=read_options(MotionFitOptions, data))
    _check_shapes(model, name)
    _check_values(model, name)
    return model


def _check_values(model: MotionModel, name: str) -> None:
    """Refuse values that would make a model synthesize nonsense.

    Eigenvalues must be finite and non-negative; clip rates and durations finite and
    positive.
    """
    pose_ev = np.asarray(model.pose.eigenvalues_, dtype=float)
    for key, values in (("fpca_eigenvalues", model.eigenvalues),
                        ("pose_eigenvalues", pose_ev)):
        values = np.asarray(values, dtype=float)
        scale = float(np.nanmax(np.abs(values))) if values.size else 0.0
        bad = ~np.isfinite(values) | (values < -1e-9 * max(scale, 1e-300))
        if bad.any():
            i = int(np.argmax(bad))
            raise ModelFileError(f"{name}: field {key}[{i}] is {float(values[i])!r}; eigenvalues "
                                 "must be finite and non-negative")
    for key, values in (("clip_fps", model.fps), ("clip_durations", model.durations)):
        bad = ~np.isfinite(values) | (values <= 0)
        if bad.any():
            i = int(np.argmax(bad))
            raise ModelFileError(f"{name}: field {key}[{i}] is {float(values[i])!r}; "
                                 "expected a positive number")


def _check_shapes(model: MotionModel, name: str) -> None:
    m, s, dim = model.n_components, model.n_samples, model.spec.n_features
    n = len(model.clip_names)
    expected = {
        "pose_mean": (model.pose.mean_.shape, (dim,)),
        **shared_shapes(model, model.pose_dims, dim),
        "clip_fps": (model.fps.shape, (n,)),
        "clip_speeds": (model.speeds.shape, (n,)),
        "clip_root_profiles": (model.root_profiles.shape, (n, s, 3)),
    }
    check_shapes(name, expected)
    if not 0 <= model.reference_index < n or m < 1:
        raise ModelFileError(f"{name}: reference index {model.reference_index} or component "
                             f"count {m} is out of range for {n} clips")
    for key in ("fpca_mean_coef", "fpca_components_coef", "fpca_scores"):
        arr = {"fpca_mean_coef": model.mean_coef, "fpca_components_coef":
               model.components_coef, "fpca_scores": model.scores}[key]
        if not np.all(np.isfinite(arr)):
            raise ModelFileError(f"{name}: field {key} contains NaN or infinity")
