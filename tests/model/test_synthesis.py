"""Synthesis from a model of the built-in gait family (no real mocap needed).

The last test runs on real walk cycles where ``../shared/mocap`` is present.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fpca_robot.demo.family import generate_family
from fpca_robot.errors import SynthesisError
from fpca_robot.model.features import up_forward_axes
from fpca_robot.model.motion_model import MotionModel
from fpca_robot.model.synthesis import KeyPose, Synthesizer
from fpca_robot.motion.bvh import read_bvh, write_bvh
from fpca_robot.motion.motion import Motion


@pytest.fixture(scope="module")
def model() -> MotionModel:
    return MotionModel.fit(generate_family(clips_per_family=2, seed=3), n_components=6)


def _forward(m: Motion) -> np.ndarray:
    """The pelvis (root joint) position along the forward axis [m], shape (T,)."""
    _, fwd, _ = up_forward_axes(m.skeleton.up_axis)
    out: np.ndarray = m.translations[:, 0, fwd] * m.skeleton.unit_m
    return out


@pytest.fixture(scope="module")
def syn(model: MotionModel) -> Synthesizer:
    return Synthesizer(model)


def _reduced_at(syn: Synthesizer, alpha: np.ndarray, t: float) -> np.ndarray:
    mod = syn.model
    phi = mod.basis.evaluate(np.array([t]))[0]
    coef = mod.mean_coef + np.tensordot(alpha, mod.components_coef, axes=1)
    out: np.ndarray = coef @ phi
    return out


def test_fast_paths_agree_with_the_model(syn: Synthesizer, model: MotionModel) -> None:
    a = model.scores[2]
    feats = syn.features(a, 100)
    assert feats.shape == (100, model.spec.n_features)
    assert np.allclose(feats, model.reconstruct(a), atol=1e-12)
    assert np.allclose(syn.reduced(a, 100), model.pose.transform(feats), atol=1e-10)
    assert syn.plan(100) is syn.plan(100)
    assert np.allclose(syn.features(a[:2], 50), syn.features(np.r_[a[:2], np.zeros(
        model.n_components - 2)], 50))
    assert np.allclose(syn.features_at(a, syn.plan(37).t), syn.features(a, 37), atol=1e-12)


def test_key_pose_is_met_in_reduced_space(syn: Synthesizer) -> None:
    # A full pose (all d dims) is reachable when it comes from some coefficients.
    rng = np.random.default_rng(0)
    truth = rng.normal(size=syn.n_components) * np.sqrt(syn.model.eigenvalues[
        :syn.n_components])
    p = _reduced_at(syn, truth, 0.3)
    alpha, resid = syn.alpha_from_key_poses([KeyPose(0.3, p)])
    assert resid < 1e-9
    assert np.abs(_reduced_at(syn, alpha, 0.3) - p).max() < 1e-9


def test_several_key_poses_on_a_few_dims_are_met_exactly(syn: Synthesizer) -> None:
    m = syn.n_components
    assert m >= 6
    keys = [KeyPose(0.1, np.array([0.05, -0.02])), KeyPose(0.6, np.array([-0.03, 0.04]))]
    alpha, resid = syn.alpha_from_key_poses(keys)
    assert resid < 1e-9
    for k in keys:
        assert np.abs(_reduced_at(syn, alpha, k.time)[:2] - k.pose).max() < 1e-9
    # Other dims can be chosen: dims (3, 5) at t = 0.9.
    key = KeyPose(0.9, np.array([0.01, 0.02]), dims=(3, 5))
    alpha, resid = syn.alpha_from_key_poses([key])
    assert resid < 1e-9
    assert np.abs(_reduced_at(syn, alpha, 0.9)[[3, 5]] - key.pose).max() < 1e-9


def test_over_determined_key_poses_are_least_squares(syn: Synthesizer) -> None:
    rng = np.random.default_rng(1)
    d = syn.model.pose_dims
    keys = [KeyPose(t, rng.normal(scale=0.1, size=d)) for t in (0.0, 0.3, 0.5, 0.8)]
    assert 4 * d > syn.n_components
    alpha, resid = syn.alpha_from_key_poses(keys)
    mod = syn.model
    rows, rhs = [], []
    for k in keys:
        phi = mod.basis.evaluate(np.array([k.time]))[0]
        rows.append(np.einsum("k,mdk->dm", phi, mod.components_coef))
        rhs.append(k.pose - mod.mean_coef @ phi)
    ref, *_ = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)
    assert np.allclose(alpha, ref, atol=1e-9)
    assert resid > 1e-3
    # Any other coefficients miss the poses by more.
    other = alpha + 1e-3 * rng.normal(size=alpha.shape)
    miss = np.concatenate([_reduced_at(syn, other, k.time) - k.pose for k in keys])
    assert np.sqrt(np.mean(miss ** 2)) > resid


def test_key_pose_from_a_feature_vector_and_rotations(syn: Synthesizer) -> None:
    a = syn.model.scores[0]
    feats = syn.features(a, 100)
    key = syn.key_pose_from_features(0.5, feats[50])
    alpha, resid = syn.alpha_from_key_poses([key])
    assert resid < 1e-9
    rot, _ = syn.model.spec.to_frames(feats[50:51])
    key_r = syn.key_pose_from_rotations(0.5, rot[0])
    assert np.allclose(key_r.pose, key.pose, atol=1e-9)


def test_transition_is_continuous_at_the_joins(syn: Synthesizer, model: MotionModel) -> None:
    iw, ij = model.clip_names.index("walk_000"), model.clip_names.index("jog_000")
    a0, a1 = model.scores[iw], model.scores[ij]
    tau, alpha = syn.transition(a0, a1, 4, 30.0, model.durations[iw], model.durations[ij])
    assert np.allclose(alpha[0], a0) and np.all(np.diff(tau) > 0) and tau[-1] < 4
    assert np.allclose(alpha[-1], a1, atol=0.01 * np.abs(a1 - a0).max())
    eps = 1e-7
    for k in (1, 2, 3):
        w = np.array([k - eps, k + eps])
        ramp = 3 * (w / 4) ** 2 - 2 * (w / 4) ** 3
        al = (1 - ramp)[:, None] * a0 + ramp[:, None] * a1
        f = syn.features_at(al, w)
        assert np.abs(f[1] - f[0]).max() < 1e-5
    m = syn.motion_from_frames(tau, alpha, 30.0)
    steps = np.abs(np.diff(syn.features_at(alpha, tau), axis=0)).max(axis=1)
    joins = np.flatnonzero(np.diff(np.floor(tau)) > 0)
    assert steps[joins].max() < 3 * np.median(steps)
    assert m.n_frames == tau.shape[0]
    assert np.all(np.diff(_forward(m)) > 0)


def test_synthesized_motion_writes_and_reads_back(syn: Synthesizer, tmp_path: Path) -> None:
    motion = syn.motion(syn.model.scores[1][:3], duration=1.2, fps=60.0, cycles=2)
    assert motion.n_frames == 144 and motion.fps == 60.0
    path = tmp_path / "synth.bvh"
    write_bvh(motion, path)
    back = read_bvh(path)
    assert back.n_frames == motion.n_frames
    assert np.abs(back.rotations - motion.rotations).max() < 1e-6
    assert np.abs(back.translations - motion.translations).max() < 1e-4


def test_a_training_walk_resynthesized_travels_at_its_speed(syn: Synthesizer) -> None:
    model = syn.model
    i = model.clip_names.index("walk_000")
    motion = syn.motion(model.scores[i], fps=60.0, cycles=3)
    # The walk's measured speed (from its pelvis path) and the resynthesis agree within
    # the regression's error; the pelvis stays at walking height.
    speed = (_forward(motion)[-1] - _forward(motion)[0]) / (motion.n_frames - 1) * 60.0
    assert speed == pytest.approx(model.speeds[i] * model.spec.skeleton.unit_m, rel=0.15)
    assert 0.8 < speed < 2.0
    up, _, _ = up_forward_axes(model.spec.skeleton.up_axis)
    assert 0.7 < np.mean(motion.translations[:, 0, up]) < 1.1


def test_bad_requests_raise(syn: Synthesizer) -> None:
    m = syn.n_components
    with pytest.raises(SynthesisError, match=f"the model has {m}"):
        syn.features(np.zeros(m + 1))
    with pytest.raises(SynthesisError, match="NaN"):
        syn.features([np.nan])
    with pytest.raises(SynthesisError, match="outside"):
        syn.alpha_from_key_poses([KeyPose(1.5, np.zeros(2))])
    with pytest.raises(SynthesisError, match="reduced dims"):
        syn.alpha_from_key_poses([KeyPose(0.5, np.zeros(syn.model.pose_dims + 1))])
    with pytest.raises(SynthesisError, match="no key poses"):
        syn.alpha_from_key_poses([])
    with pytest.raises(SynthesisError, match="feature values"):
        syn.key_pose_from_features(0.5, np.zeros(4))
    with pytest.raises(SynthesisError, match="duration"):
        syn.motion([0.0], duration=-1.0)
    with pytest.raises(SynthesisError, match="cycles"):
        syn.transition([0.0], [1.0], 0, 30.0, 1.0, 1.0)


def test_root_path_keeps_the_stride_when_the_duration_changes(syn: Synthesizer) -> None:
    a = syn.model.scores[4]
    base = syn.motion(a, fps=30.0, cycles=3)
    slow = syn.motion(a, duration=2.0 * base.n_frames / 90.0, fps=30.0, cycles=3)
    assert slow.n_frames == pytest.approx(2 * base.n_frames, abs=3)

    def travel(m: Motion) -> float:
        return float(_forward(m)[-1] - _forward(m)[0])

    per_frame_base = travel(base) / (base.n_frames - 1)
    per_frame_slow = travel(slow) / (slow.n_frames - 1)
    assert per_frame_slow == pytest.approx(per_frame_base / 2, rel=0.05)
    speed_mps = syn.speed(a) * syn.model.spec.skeleton.unit_m
    assert travel(base) == pytest.approx(speed_mps * base.duration, rel=0.1)


def test_real_walk_cycles_synthesize_at_walking_speed(bandai_dir: Path) -> None:
    clips = [read_bvh(bandai_dir / f"dataset-2_walk_normal_{i:03d}.bvh") for i in (1, 2, 3)]
    syn = Synthesizer(MotionModel.fit(clips, cycles=True))
    motion = syn.motion(syn.model.scores[1][:3], duration=1.2, fps=60.0, cycles=2)
    # Forward travel at about 1 m/s for 2.4 s; pelvis (joint 1 of this skeleton) at
    # walking height [cm].
    travel = (motion.translations[-1, 1, 2] - motion.translations[0, 1, 2]) * 0.01
    assert 0.8 * 2.4 < travel < 1.5 * 2.4
    assert 0.7 < np.mean(motion.translations[:, 1, 1]) * 0.01 < 1.1


def test_malformed_inputs_raise_synthesis_errors_that_name_them(syn: Synthesizer) -> None:
    m = syn.n_components
    with pytest.raises(SynthesisError, match="coefficients .*'x'.*expected a vector of numbers"):
        syn.features(["x"])
    with pytest.raises(SynthesisError, match=rf"shape \(2, 2, 2\); expected \(m,\) or \(2, {m}\)"):
        syn.features_at(np.zeros((2, 2, 2)), [0.1, 0.2])
    with pytest.raises(SynthesisError, match="key pose time 'a' is outside"):
        syn.alpha_from_key_poses([KeyPose("a", np.zeros(2))])  # type: ignore[arg-type]
    with pytest.raises(SynthesisError, match=r"phases \(5,\) and speeds \(3,\)"):
        syn.root_path(np.zeros(5), np.zeros(3), 30.0)
    with pytest.raises(SynthesisError, match="speeds 'fast'"):
        syn.root_path(np.zeros(5), "fast", 30.0)  # type: ignore[arg-type]
