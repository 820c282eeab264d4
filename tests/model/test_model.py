from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from fpca_robot.errors import FitError, ModelFileError
from fpca_robot.model.motion_file import load_model, model_arrays, save_model
from fpca_robot.model.motion_model import MotionModel
from fpca_robot.motion.bvh import read_bvh
from fpca_robot.motion.motion import Motion


@pytest.fixture(scope="module")
def walks(bandai_dir: Path) -> list[Motion]:
    return [read_bvh(bandai_dir / f"dataset-2_walk_normal_{i:03d}.bvh") for i in range(1, 5)]


@pytest.fixture(scope="module")
def model(walks: list[Motion]) -> MotionModel:
    return MotionModel.fit(walks, cycles=True)


def test_fit_on_walk_cycles(model: MotionModel, walks: list[Motion]) -> None:
    info = model.info()
    assert info["n_clips"] >= 4 * 5  # 6-7 cycles per walk
    assert info["pose_dims"] == 15 and 0.95 < info["pose_energy"] <= 1.0
    assert info["n_frames_total"] == int(model.clip_frames.sum())
    assert np.all(np.diff(info["eigenvalues"]) <= 0)
    assert info["cumulative_energy"][info["n_components"] - 1] > 0.95
    assert info["cumulative_energy"][info["n_components"] - 2] <= 0.95
    assert np.isclose(sum(info["energy"]), 1.0)
    assert model.scores.shape == (info["n_clips"], model.n_components)
    assert all("walk_normal" in n for n in model.clip_names)
    # Cycles of about 1.1 s at about 1.1 m/s.
    assert 0.9 < model.durations.mean() < 1.4
    assert 0.9 < info["mean_speed_m_per_s"] < 1.4


def test_projection_of_a_training_clip_gives_its_scores(model: MotionModel) -> None:
    # The aligned training features are not stored; reconstructing from the scores and
    # projecting back must give the scores again (projection is exact on the span).
    rec = model.reconstruct(model.scores[3])
    assert np.allclose(model.project_aligned(rec), model.scores[3], atol=1e-8)


def test_no_dtw_and_bspline_and_energy_options(walks: list[Motion]) -> None:
    lin = MotionModel.fit(walks[:3], dtw=False, basis="bspline", n_basis=12,
                          pose_dims=None, pose_energy=0.9, n_components=2)
    assert not lin.periodic and lin.n_components == 2 and lin.basis.kind == "bspline"
    assert lin.pose.energy_ >= 0.9 and lin.info()["dtw"] is False


def test_save_load_round_trip_is_exact(model: MotionModel, tmp_path: Path) -> None:
    path = tmp_path / "m.npz"
    save_model(model, path)
    back = load_model(path)
    a, b = model_arrays(model), model_arrays(back)
    assert sorted(a) == sorted(b)
    for key in a:
        assert np.array_equal(a[key], b[key], equal_nan=a[key].dtype.kind == "f"), key
    assert back.info() == model.info()
    with np.load(path, allow_pickle=False) as data:
        assert str(data["format"]) == "fpca-robot-model"
        assert all(data[k].dtype != object for k in data.files)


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
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, t=np.zeros(3), q=np.zeros((3, 2)))
    with pytest.raises(ModelFileError, match="not an fpca-robot model"):
        load_model(foreign)
    single = tmp_path / "single.npy"
    np.save(single, np.zeros(3))
    with pytest.raises(ModelFileError, match="single .npy array"):
        load_model(single)
    with pytest.raises(ModelFileError, match="folder"):
        load_model(tmp_path)
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, format=np.array([{"a": 1}], dtype=object))
    with pytest.raises(ModelFileError, match="pickled.npz"):
        load_model(pickled)
    arrays = model_arrays(model)
    for key, value, match in (("fpca_scores", arrays["fpca_scores"][:, :1], "shape"),
                              ("version", np.asarray(99), "version 99"),
                              ("fpca_mean_coef", None, "lacks field")):
        bad = dict(arrays)
        if value is None:
            del bad[key]
        else:
            bad[key] = value
        path = tmp_path / f"bad_{key}.npz"
        np.savez(path, **bad)
        with pytest.raises(ModelFileError, match=match):
            load_model(path)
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


def test_bad_input_names_the_clip(walks: list[Motion], cmu_dir: Path) -> None:
    with pytest.raises(FitError, match="empty"):
        MotionModel.fit([])
    other = read_bvh(cmu_dir / "131_01.bvh")
    with pytest.raises(FitError, match="131_01.bvh: another skeleton"):
        MotionModel.fit([walks[0], other])
    nan = walks[1].with_frames(walks[1].rotations.copy(), walks[1].translations.copy(),
                               name="nan_clip.bvh")
    nan.rotations[7, 3, 0, 0] = np.nan
    with pytest.raises(FitError, match="nan_clip.bvh: rotations contain NaN .* frame 7"):
        MotionModel.fit([walks[0], nan])
    short = walks[2].slice(0, 15)
    with pytest.raises(FitError, match=r"\[0:15\]: 15 frames, fewer than the 21 basis"):
        MotionModel.fit([walks[0], short])
    with pytest.raises(FitError, match="at least 2"):
        MotionModel.fit([walks[0]])
    with pytest.raises(FitError, match="basis 'wavelet'"):
        MotionModel.fit(walks[:2], basis="wavelet")
    with pytest.raises(FitError, match="samples 10"):
        MotionModel.fit(walks[:2], n_samples=10)
    with pytest.raises(FitError, match="even"):
        MotionModel.fit(walks[:2], n_basis=20)


def test_project_refuses_another_skeleton(model: MotionModel, cmu_dir: Path) -> None:
    with pytest.raises(FitError, match="131_01"):
        model.project(read_bvh(cmu_dir / "131_01.bvh"))
