"""The fit options a model keeps, as frozen dataclasses, and their ``set_*`` file fields.

Both model files store each option as a float scalar ``set_<name>`` (yes/no as 1/0,
``None`` as NaN), the layout written since the first version, so files written before
these classes existed load unchanged and files written now load in older readers.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from fpca_robot.errors import ModelFileError
from fpca_robot.fda.pipeline import CurveOptions

__all__ = ["MotionFitOptions", "RobotFitOptions", "options_arrays", "read_options"]

OptionsT = TypeVar("OptionsT", bound=CurveOptions)


@dataclass(frozen=True)
class MotionFitOptions(CurveOptions):
    """Fit options of a human :class:`~fpca_robot.model.motion_model.MotionModel`.

    Attributes:
        cycles: the clips were cut into gait cycles before fitting.
    """

    cycles: bool = False


@dataclass(frozen=True)
class RobotFitOptions(CurveOptions):
    """Fit options of a :class:`~fpca_robot.model.robot_model.RobotMotionModel`.

    Attributes:
        dtw: align by DTW (off by default for robot trajectories).
        pose_pca: the joint angles were reduced by pose PCA.
    """

    dtw: bool = False
    pose_pca: bool = False


# The order of the set_* fields in the files (as the first version wrote them).
_FILE_ORDER: dict[type, tuple[str, ...]] = {
    MotionFitOptions: ("dtw", "smoothing", "beta", "cycles", "dtw_window"),
    RobotFitOptions: ("dtw", "dtw_window", "smoothing", "beta", "pose_pca"),
}


def options_arrays(options: CurveOptions) -> dict[str, NDArray[Any]]:
    """The ``set_*`` scalars of a model file (yes/no as 1.0/0.0, ``None`` as NaN)."""
    out: dict[str, NDArray[Any]] = {}
    for name in _FILE_ORDER[type(options)]:
        value = getattr(options, name)
        out[f"set_{name}"] = np.asarray(np.nan if value is None else float(value))
    return out


def read_options(cls: type[OptionsT], data: dict[str, NDArray[Any]]) -> OptionsT:
    """The options stored in a model file's ``set_*`` fields.

    A NaN field takes the option's default (``None`` for the DTW band; a model saved
    without the option in older versions wrote NaN too).

    Raises:
        KeyError: a field is missing.
        ModelFileError: a field that is not a number, or a yes/no field that is not 0
            or 1 (the message names the field).
    """
    kinds = {f.name: f.type for f in fields(cls)}
    values: dict[str, Any] = {}
    for name in _FILE_ORDER[cls]:
        raw = data[f"set_{name}"]
        if raw.ndim != 0 or raw.dtype.kind not in "fiub":
            raise ModelFileError(f"field set_{name} has dtype {raw.dtype} and shape "
                                 f"{raw.shape}; expected a number")
        value = float(raw)
        if np.isnan(value):
            continue  # None, or a model saved without this option: the default
        if kinds[name] == "bool" and value not in (0.0, 1.0):
            raise ModelFileError(f"field set_{name} is {value!r}; expected 0 or 1")
        values[name] = value == 1.0 if kinds[name] == "bool" else value
    return cls(**values)
