"""The human motion model: fitting and projection.

Built from the built-in gait family (no ``../shared/mocap`` needed); the tests at the end
check what only real mocap can show (gait cycles of real walks, a foreign skeleton).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from fpca_robot.demo.family import generate_clip, generate_family
from fpca_robot.errors import FitError, SynthesisError
from fpca_robot.model.motion_model import MotionModel
from fpca_robot.model.options import MotionFitOptions
from fpca_robot.motion.bvh import read_bvh
from fpca_robot.motion.motion import Motion


@pytest.fixture(scope="module")
def family() -> list[Motion]:
    return generate_family(clips_per_family=2, seed=3)


@pytest.fixture(scope="module")
def model(family: list[Motion]) -> MotionModel:
    return MotionModel.fit(family)


def test_fit_on_the_built_in_family(model: MotionModel, family: list[Motion]) -> None:
    info = model.info()
    assert info["n_clips"] == len(family) == 10
    assert info["n_frames_total"] == sum(m.n_frames for m in family)
    assert info["pose_dims"] == 15 and 0.95 < info["pose_energy"] <= 1.0
    assert np.all(np.diff(info["eigenvalues"]) <= 0)
    m = info["n_components"]
    assert info["cumulative_energy"][m - 1] > 0.95 >= info["cumulative_energy"][m - 2]
    assert np.isclose(sum(info["energy"]), 1.0)
    assert model.scores.shape == (10, m) and model.clip_names == [c.name for c in family]
    # One cycle per clip: the duration is frames / fps (the period).
    np.testing.assert_allclose(model.durations, [c.n_frames / c.fps for c in family])
    assert info["reference_clip"] in model.clip_names
    assert model.options == MotionFitOptions() and info["dtw"] is True
    # Forward speeds [m/s]: jogs outrun walks, which outrun shuffles.
    speed = {f: model.speeds[[n.startswith(f) for n in model.clip_names]].mean()
             for f in ("shuffle", "walk", "jog")}
    assert 0.2 < speed["shuffle"] < speed["walk"] < speed["jog"] < 3.0
    assert np.all((0.2 < model.speeds) & (model.speeds < 3.0))


def test_scores_are_the_projections_of_the_training_clips(model: MotionModel,
                                                          family: list[Motion]) -> None:
    # Projecting a training clip repeats its alignment, pose reduction and basis fit.
    for i in (0, 4, 9):
        scores, aligned = model.project(family[i])
        assert aligned.shape == (model.n_samples, model.spec.n_features)
        np.testing.assert_allclose(scores, model.scores[i], atol=1e-9)


def test_reconstruction_projects_back_to_its_scores(model: MotionModel) -> None:
    # Projection is exact on the span of the eigen-motions.
    rec = model.reconstruct(model.scores[3])
    np.testing.assert_allclose(model.project_aligned(rec), model.scores[3], atol=1e-9)
    short = model.reconstruct(model.scores[3][:1])
    padded = np.r_[model.scores[3][:1], np.zeros(model.n_components - 1)]
    np.testing.assert_allclose(model.project_aligned(short), padded, atol=1e-9)


def test_a_new_clip_projects_near_its_family(model: MotionModel) -> None:
    # A walk the model never saw lands nearer the training walks than the other families.
    scores, _ = model.project(generate_clip("walk", seed=11, clip_index=0))
    dist = np.linalg.norm(model.scores - scores, axis=1)
    nearest = model.clip_names[int(np.argmin(dist))]
    assert nearest.startswith("walk"), nearest


def test_no_dtw_bspline_and_energy_options(family: list[Motion]) -> None:
    lin = MotionModel.fit(family[:6], dtw=False, basis="bspline", n_basis=12,
                          pose_dims=None, pose_energy=0.9, n_components=2)
    assert not lin.periodic and lin.n_components == 2 and lin.basis.kind == "bspline"
    assert lin.pose.energy_ >= 0.9 and lin.info()["dtw"] is False
    assert lin.options == MotionFitOptions(dtw=False)
    # Without DTW every clip is resampled linearly: the projection repeats that.
    np.testing.assert_allclose(lin.project(family[2])[0], lin.scores[2], atol=1e-9)
    np.testing.assert_allclose(lin.durations, [(c.n_frames - 1) / c.fps for c in family[:6]])


def test_options_are_kept_typed(family: list[Motion]) -> None:
    model = MotionModel.fit(family[:6], dtw_window=0.2, smoothing=1e-6, beta=0.9)
    assert model.options == MotionFitOptions(dtw=True, dtw_window=0.2, smoothing=1e-6,
                                             beta=0.9, cycles=False)
    with pytest.raises(dataclasses.FrozenInstanceError):
        model.options.dtw = False  # type: ignore[misc]
    # A band as narrow as 1 % of s changes the alignment, and the projection uses it.
    narrow = MotionModel.fit(family[:6], dtw_window=0.01)
    np.testing.assert_allclose(narrow.project(family[1])[0], narrow.scores[1], atol=1e-9)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"beta": 1.5}, r"option beta 1.5: expected an energy fraction in \(0, 1\]"),
    ({"beta": "high"}, "option beta 'high'"),
    ({"dtw_window": 0.0}, r"option dtw_window 0.0: expected None or a fraction in \(0, 1\]"),
    ({"dtw_window": float("nan")}, "option dtw_window nan"),
    ({"smoothing": -1.0}, "option smoothing -1.0: expected a finite number >= 0"),
    ({"dtw": "yes"}, "option dtw 'yes': expected True or False"),
    ({"cycles": 1}, "option cycles 1: expected True or False"),
    ({"n_samples": 10}, r"samples 10: expected an integer >= n_basis \(21\)"),
    ({"basis": "wavelet"}, "basis 'wavelet'"),
    ({"n_basis": 20}, "even"),
])
def test_bad_options_name_the_value(family: list[Motion], kwargs: dict[str, object],
                                    match: str) -> None:
    with pytest.raises(FitError, match=match):
        MotionModel.fit(family[:4], **kwargs)  # type: ignore[arg-type]


def test_bad_clips_are_named(family: list[Motion]) -> None:
    with pytest.raises(FitError, match="empty"):
        MotionModel.fit([])
    with pytest.raises(FitError, match="motions 3: expected a sequence of Motion clips"):
        MotionModel.fit(3)  # type: ignore[arg-type]
    with pytest.raises(FitError, match="clip 1: a str, expected a Motion"):
        MotionModel.fit([family[0], "walk.bvh"])  # type: ignore[list-item]
    skel = family[0].skeleton
    renamed = dataclasses.replace(skel, names=("Pelvis",) + skel.names[1:])
    other = Motion(renamed, family[1].rotations, family[1].translations, family[1].fps,
                   name="renamed.bvh")
    with pytest.raises(FitError, match=r"renamed.bvh: another skeleton .*'Pelvis'"):
        MotionModel.fit([family[0], other])
    nan = family[1].with_frames(family[1].rotations.copy(), family[1].translations.copy(),
                                name="nan_clip.bvh")
    nan.rotations[7, 3, 0, 0] = np.nan
    with pytest.raises(FitError, match="nan_clip.bvh: rotations contain NaN .* frame 7"):
        MotionModel.fit([family[0], nan])
    short = family[2].slice(0, 15)
    with pytest.raises(FitError, match=r"\[0:15\]: 15 frames, fewer than the 21 basis"):
        MotionModel.fit([family[0], short])
    with pytest.raises(FitError, match="at least 2"):
        MotionModel.fit([family[0]])


def test_bad_projection_input_is_named(model: MotionModel) -> None:
    d = model.spec.n_features
    with pytest.raises(FitError, match=rf"aligned curve has shape \(100, 3\); expected "
                                       rf"\(100, {d}\)"):
        model.project_aligned(np.zeros((100, 3)))
    with pytest.raises(FitError, match="aligned curve .*: expected numbers"):
        model.project_aligned([["a"] * d] * 100)
    with pytest.raises(SynthesisError, match=f"the model has {model.n_components}"):
        model.reconstruct(np.zeros(model.n_components + 1))
    with pytest.raises(SynthesisError, match="coefficients .*'x'.*expected a vector"):
        model.reconstruct(["x"])


def test_cycles_of_a_long_built_in_clip() -> None:
    clips = [generate_clip(f, seed=2, clip_index=i, n_cycles=3)
             for f in ("walk", "jog") for i in range(2)]
    model = MotionModel.fit(clips, cycles=True)
    assert model.options.cycles is True
    # Each clip gives its complete cycles (touch-down to the same foot's next one), each
    # a third of the three-cycle clip long.
    period = {c.name: c.n_frames // 3 for c in clips}
    assert len(model.clip_names) >= len(clips)
    for name, frames in zip(model.clip_names, model.clip_frames, strict=True):
        source = name.split("[")[0]
        assert abs(int(frames) - period[source]) <= 2, (name, frames)


# -- real mocap ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def walks(bandai_dir: Path) -> list[Motion]:
    return [read_bvh(bandai_dir / f"dataset-2_walk_normal_{i:03d}.bvh") for i in range(1, 5)]


def test_fit_on_real_walk_cycles(walks: list[Motion]) -> None:
    model = MotionModel.fit(walks, cycles=True)
    info = model.info()
    assert info["n_clips"] >= 4 * 5  # 6-7 cycles per walk
    assert all("walk_normal" in n for n in model.clip_names)
    # Cycles of about 1.1 s at about 1.1 m/s.
    assert 0.9 < model.durations.mean() < 1.4
    assert 0.9 < info["mean_speed_m_per_s"] < 1.4
    rec = model.reconstruct(model.scores[3])
    np.testing.assert_allclose(model.project_aligned(rec), model.scores[3], atol=1e-8)


def test_a_real_foreign_skeleton_is_refused(walks: list[Motion], cmu_dir: Path) -> None:
    other = read_bvh(cmu_dir / "131_01.bvh")
    with pytest.raises(FitError, match="131_01.bvh: another skeleton"):
        MotionModel.fit([walks[0], other])
    model = MotionModel.fit(walks[:3], n_components=2)
    with pytest.raises(FitError, match="131_01"):
        model.project(other)
