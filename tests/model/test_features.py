from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fpca_robot.errors import FitError, ModelFileError
from fpca_robot.model.features import FeatureSpec
from fpca_robot.model.pelvis import pelvis_world
from fpca_robot.motion.bvh import read_bvh
from fpca_robot.motion.motion import Motion, Skeleton
from fpca_robot.motion.quaternions import quat_exp, quat_log
from fpca_robot.motion.rotations import axis_rotation, euler_to_matrix, matrix_to_euler


@pytest.fixture(scope="module")
def walks(bandai_dir: Path) -> list[Motion]:
    return [read_bvh(bandai_dir / f"dataset-2_walk_normal_{i:03d}.bvh") for i in (1, 2, 3)]


def _chain_skeleton() -> Skeleton:
    names = ("Root", "Thigh", "Shin")
    return Skeleton(names=names, parents=np.array([-1, 0, 1]),
                    offsets=np.array([[0, 1.0, 0], [0.1, -0.1, 0], [0, -0.45, 0]]),
                    rotation_orders=("ZXY",) * 3, position_channels=("XYZ", "", ""),
                    channel_layout=(("Xposition", "Yposition", "Zposition", "Zrotation",
                                     "Xrotation", "Yrotation"),
                                    ("Zrotation", "Xrotation", "Yrotation"),
                                    ("Zrotation", "Xrotation", "Yrotation")),
                    up_axis="Y", unit_m=1.0)


def _near_180_motion(n: int = 120) -> Motion:
    """The thigh's Z channel swings around 180 deg and wraps in the file's Euler angles."""
    sk = _chain_skeleton()
    t = np.arange(n) / 30.0
    z = 180.0 + 12.0 * np.sin(2 * np.pi * t)
    wrapped = (z + 180.0) % 360.0 - 180.0
    thigh = np.stack([wrapped, 5 * np.sin(2 * np.pi * t), 178 + 3 * np.cos(2 * np.pi * t)], 1)
    rot = np.empty((n, 3, 3, 3))
    rot[:, 0] = axis_rotation(0.1 * np.sin(2 * np.pi * t), 1)
    rot[:, 1] = euler_to_matrix(thigh, "ZXY")
    rot[:, 2] = euler_to_matrix(np.stack([np.zeros(n), 30 + 20 * np.sin(2 * np.pi * t),
                                          np.zeros(n)], 1), "ZXY")
    tr = np.tile(sk.offsets, (n, 1, 1))
    tr[:, 0, 2] = 1.2 * t
    return Motion(sk, rot, tr, 30.0, "near180")


def test_quat_log_exp_round_trip() -> None:
    rng = np.random.default_rng(0)
    v = rng.normal(size=(500, 3))
    v *= (rng.uniform(0, np.pi - 1e-3, size=500) / np.linalg.norm(v, axis=1))[:, None]
    v[:3] = [[0, 0, 0], [1e-14, 0, 0], [0, 0, 1e-9]]
    assert np.allclose(quat_log(quat_exp(v)), v, atol=1e-12)


def test_round_trip_motion_features_motion(walks: list[Motion]) -> None:
    spec, clips = FeatureSpec.fit_transform(walks)
    for motion, clip in zip(walks, clips, strict=True):
        rot, tr = spec.to_frames(clip.features, clip.root, clip.heading)
        back = Motion(motion.skeleton, rot, tr, motion.fps)
        below = [j for j in range(motion.skeleton.n_joints) if j not in (0, spec.pelvis)]
        assert np.abs(rot[:, below] - motion.rotations[:, below]).max() < 1e-9
        # joint_Root never rotates: the pelvis's local rotation comes back too.
        assert np.abs(rot[:, :2] - motion.rotations[:, :2]).max() < 1e-9
        r0, p0 = pelvis_world(motion, spec.pelvis)
        r1, p1 = pelvis_world(back, spec.pelvis)
        assert np.abs(r0 - r1).max() < 1e-9
        assert np.abs((p0 - p0[0]) - (p1 - p1[0])).max() < 1e-9
        assert np.abs(p0[:, 1] - p1[:, 1]).max() < 1e-9


def test_constant_joints_are_dropped_and_restored(walks: list[Motion]) -> None:
    spec = FeatureSpec.fit(walks)
    names = [spec.skeleton.names[j] for j in spec.joints]
    assert "joint_Root" not in names and names[0] == "Hips"
    assert spec.n_features == 3 * len(names) == len(spec.feature_names)


def test_heading_is_removed(walks: list[Motion]) -> None:
    spec = FeatureSpec.fit(walks)
    m = walks[0]
    turn = axis_rotation(np.radians(37.0), 1)
    rot = m.rotations.copy()
    tr = m.translations.copy()
    rot[:, 0] = turn @ rot[:, 0]
    tr[:, 0] = tr[:, 0] @ turn.T
    turned = m.with_frames(rot, tr)
    a, b = spec.transform(m), spec.transform(turned)
    assert np.abs(a.features - b.features).max() < 1e-9
    assert np.abs(a.root - b.root).max() < 1e-8
    assert b.heading - a.heading == pytest.approx(np.radians(37.0), abs=1e-9)


def test_synthetic_channel_near_180_gives_continuous_features() -> None:
    m = _near_180_motion()
    euler = matrix_to_euler(m.rotations[:, 1], "ZXY")
    assert np.abs(np.diff(euler[:, 0])).max() > 300  # the file's channel wraps
    spec, (clip,) = FeatureSpec.fit_transform([m])
    jumps = np.degrees(np.abs(np.diff(clip.features, axis=0))).max()
    assert jumps < 5.0
    rot, _ = spec.to_frames(clip.features, clip.root, clip.heading)
    assert np.abs(rot[:, 1:] - m.rotations[:, 1:]).max() < 1e-9


def test_bandai_channels_near_180_give_continuous_features(walks: list[Motion]) -> None:
    spec, clips = FeatureSpec.fit_transform(walks)
    m, clip = walks[0], clips[0]
    thigh = m.skeleton.index("UpperLeg_L")
    euler = matrix_to_euler(m.rotations[:, thigh], "ZXY")
    assert np.abs(euler[:, 0]).max() > 150  # the Bandai channel sits near +-180
    k = int(np.flatnonzero(spec.joints == thigh)[0])
    cols = clip.features[:, 3 * k:3 * k + 3]
    assert np.degrees(np.abs(np.diff(cols, axis=0))).max() < 15.0
    assert np.degrees(np.abs(cols)).max() < 90.0


def test_features_of_rotations_match_transform(walks: list[Motion]) -> None:
    spec, clips = FeatureSpec.fit_transform(walks)
    rot, _ = spec.to_frames(clips[1].features, clips[1].root)
    assert np.abs(spec.features_of_rotations(rot) - clips[1].features).max() < 1e-9
    assert spec.features_of_rotations(rot[5]).shape == (spec.n_features,)


def test_spec_saves_to_plain_arrays(walks: list[Motion], tmp_path: Path) -> None:
    spec, clips = FeatureSpec.fit_transform(walks)
    np.savez(tmp_path / "spec.npz", **spec.to_arrays())
    with np.load(tmp_path / "spec.npz", allow_pickle=False) as data:
        back = FeatureSpec.from_arrays(data)
    assert back.skeleton.names == spec.skeleton.names
    assert back.skeleton.channel_layout == spec.skeleton.channel_layout
    assert np.array_equal(back.transform(walks[0]).features, clips[0].features)
    with pytest.raises(ModelFileError, match="lacks field"):
        FeatureSpec.from_arrays({k: v for k, v in spec.to_arrays().items()
                                 if k != "feat_references"})


def test_other_skeleton_is_refused(walks: list[Motion]) -> None:
    spec = FeatureSpec.fit(walks)
    with pytest.raises(FitError, match="near180"):
        spec.transform(_near_180_motion())
    with pytest.raises(FitError, match="near180"):
        FeatureSpec.fit([walks[0], _near_180_motion()])
    with pytest.raises(FitError, match="no motions"):
        FeatureSpec.fit([])
