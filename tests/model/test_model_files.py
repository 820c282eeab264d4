"""Model files: round trips, damaged and foreign files, the options' fields, old files.

Everything here is built from the built-in gait family or read from ``tests/model/data``
(files written by the previous version); no real mocap is needed.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fpca_robot.demo.family import generate_family
from fpca_robot.errors import ModelFileError
from fpca_robot.model.motion_file import load_model, model_arrays, save_model
from fpca_robot.model.motion_model import MotionModel
from fpca_robot.model.options import MotionFitOptions, RobotFitOptions
from fpca_robot.model.robot_file import load_robot_model, save_robot_model
from fpca_robot.model.synthesis import Synthesizer

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def model() -> MotionModel:
    return MotionModel.fit(generate_family(families=("walk", "jog", "upstairs"),
                                           clips_per_family=2, seed=1), dtw_window=0.3)


def test_save_load_round_trip_is_exact(model: MotionModel, tmp_path: Path) -> None:
    path = tmp_path / "m.npz"
    save_model(model, path)
    back = load_model(path)
    a, b = model_arrays(model), model_arrays(back)
    assert sorted(a) == sorted(b)
    for key in a:
        assert np.array_equal(a[key], b[key], equal_nan=a[key].dtype.kind == "f"), key
    assert back.info() == model.info() and back.options == model.options
    np.testing.assert_array_equal(Synthesizer(back).features(model.scores[2], 30),
                                  Synthesizer(model).features(model.scores[2], 30))
    with np.load(path, allow_pickle=False) as data:
        assert str(data["format"]) == "fpca-robot-model"
        assert all(data[k].dtype != object for k in data.files)
        # The options keep the first version's layout: float scalars, NaN for None.
        stored = {k: float(data[k]) for k in data.files if k.startswith("set_")}
    assert stored == {"set_dtw": 1.0, "set_smoothing": 0.0, "set_beta": 0.95,
                      "set_cycles": 0.0, "set_dtw_window": 0.3}


def _write(path: Path, arrays: dict[str, Any]) -> Path:
    np.savez(path, **arrays)
    return path


def test_options_fields_are_checked(model: MotionModel, tmp_path: Path) -> None:
    arrays = model_arrays(model)
    no_band = _write(tmp_path / "nan.npz", {**arrays, "set_dtw_window": np.asarray(np.nan)})
    assert load_model(no_band).options.dtw_window is None
    # A NaN yes/no field (a model saved without the option) takes the default.
    assert load_model(_write(tmp_path / "c.npz", {**arrays, "set_cycles": np.asarray(
        np.nan)})).options.cycles is False
    for key, value, match in (("set_dtw", 0.5, "set_dtw is 0.5; expected 0 or 1"),
                              ("set_beta", 3.0, "option beta 3.0"),
                              ("set_smoothing", "much", "set_smoothing has dtype"),
                              ("set_dtw_window", None, "lacks field 'set_dtw_window'")):
        bad = dict(arrays)
        if value is None:
            del bad[key]
        else:
            bad[key] = np.asarray(value)
        with pytest.raises(ModelFileError, match=match):
            load_model(_write(tmp_path / f"bad_{key}.npz", bad))


def test_missing_corrupt_truncated_foreign_files(model: MotionModel, tmp_path: Path) -> None:
    with pytest.raises(ModelFileError, match="no such model file"):
        load_model(tmp_path / "absent.npz")
    good = tmp_path / "good.npz"
    save_model(model, good)
    raw = good.read_bytes()
    trunc = tmp_path / "trunc.npz"
    trunc.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ModelFileError, match="trunc.npz"):
        load_model(trunc)
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"this is not a zip file at all" * 10)
    with pytest.raises(ModelFileError, match="garbage.npz"):
        load_model(garbage)
    with pytest.raises(ModelFileError, match="not an fpca-robot model"):
        load_model(_write(tmp_path / "foreign.npz", {"t": np.zeros(3), "q": np.zeros((3, 2))}))
    single = tmp_path / "single.npy"
    np.save(single, np.zeros(3))
    with pytest.raises(ModelFileError, match="single .npy array"):
        load_model(single)
    with pytest.raises(ModelFileError, match="folder"):
        load_model(tmp_path)
    with pytest.raises(ModelFileError, match="pickled.npz"):
        load_model(_write(tmp_path / "pickled.npz",
                          {"format": np.array([{"a": 1}], dtype=object)}))
    arrays = model_arrays(model)
    for key, value, match in (("fpca_scores", arrays["fpca_scores"][:, :1], "shape"),
                              ("version", np.asarray(99), "version 99"),
                              ("fpca_mean_coef", None, "lacks field")):
        bad = dict(arrays)
        if value is None:
            del bad[key]
        else:
            bad[key] = value
        with pytest.raises(ModelFileError, match=match):
            load_model(_write(tmp_path / f"bad_{key}.npz", bad))
    # A member whose bytes are damaged inside an intact zip directory.
    damaged = tmp_path / "damaged.npz"
    with zipfile.ZipFile(good) as zin, zipfile.ZipFile(damaged, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "fpca_scores.npy":
                data = data[:40]
            zout.writestr(item, data)
    with pytest.raises(ModelFileError, match="damaged.npz"):
        load_model(damaged)


def test_files_of_the_previous_version_load_with_the_same_numbers(tmp_path: Path) -> None:
    ref = json.loads((DATA / "models_v1.json").read_text())
    human = load_model(DATA / "motion_model_v1.npz")
    assert human.info() == ref["motion_info"]
    assert human.options == MotionFitOptions(dtw=True, dtw_window=0.25)
    np.testing.assert_allclose(Synthesizer(human).features(human.scores[1], 8),
                               ref["motion_features"], rtol=0, atol=1e-12)
    robot = load_robot_model(DATA / "robot_model_v1.npz")
    assert robot.info() == ref["robot_info"]
    assert robot.options == RobotFitOptions(dtw=True, pose_pca=False)
    np.testing.assert_allclose(robot.joint_curves(robot.scores[0], np.linspace(0, 1, 5)),
                               ref["robot_curves"], rtol=0, atol=1e-12)
    # Written again, they hold the same arrays.
    save_robot_model(robot, tmp_path / "r.npz")
    save_model(human, tmp_path / "h.npz")
    for old, new in (("robot_model_v1.npz", "r.npz"), ("motion_model_v1.npz", "h.npz")):
        with np.load(DATA / old) as a, np.load(tmp_path / new) as b:
            assert sorted(a.files) == sorted(b.files)
            for key in a.files:
                assert np.array_equal(a[key], b[key], equal_nan=a[key].dtype.kind == "f"), key
