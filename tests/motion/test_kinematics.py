from __future__ import annotations

from pathlib import Path

import numpy as np

from fpca_robot.motion.bvh import read_bvh
from fpca_robot.motion.kinematics import (
    end_site_positions,
    global_transforms,
    joint_positions,
    rest_pose_positions,
    to_y_up_metres,
    up_index,
)
from fpca_robot.motion.motion import Motion, Skeleton
from fpca_robot.motion.rotations import axis_rotation


def chain_skeleton(up_axis: str = "Y", unit_m: float = 1.0) -> Skeleton:
    """root -> a (1 up) -> b (2 along X); End Site 0.5 along X after b."""
    return Skeleton(
        names=("root", "a", "b"),
        parents=np.array([-1, 0, 1]),
        offsets=np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [2.0, 0.0, 0.0]]),
        rotation_orders=("ZXY",) * 3,
        position_channels=("XYZ", "", ""),
        channel_layout=(("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation",
                         "Yrotation"),) + (("Zrotation", "Xrotation", "Yrotation"),) * 2,
        end_sites={2: np.array([0.5, 0.0, 0.0])},
        up_axis=up_axis,
        unit_m=unit_m,
    )


def test_hand_computed_three_joint_chain() -> None:
    sk = chain_skeleton()
    # frame 0: root at (1, 0, 0) turned 90 deg about Y; a bends 90 deg about Z.
    # frame 1: everything identity, root at the origin.
    rot = np.tile(np.eye(3), (2, 3, 1, 1))
    rot[0, 0] = axis_rotation(np.pi / 2, 1)
    rot[0, 1] = axis_rotation(np.pi / 2, 2)
    tr = np.tile(sk.offsets, (2, 1, 1))
    tr[0, 0] = [1.0, 0.0, 0.0]
    m = Motion(sk, rot, tr, fps=10.0)
    R, p = global_transforms(m)
    # a: root + Ry(90) @ (0, 1, 0) = (1, 1, 0)
    np.testing.assert_allclose(p[0, 1], [1.0, 1.0, 0.0], atol=1e-12)
    # b: a + Ry(90) Rz(90) @ (2, 0, 0). Rz(90) (2,0,0) = (0,2,0); Ry(90) keeps Y.
    np.testing.assert_allclose(p[0, 2], [1.0, 3.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(R[0, 2], axis_rotation(np.pi / 2, 1) @ axis_rotation(np.pi / 2, 2),
                               atol=1e-12)
    ends = end_site_positions(m)
    np.testing.assert_allclose(ends[2][0], [1.0, 3.5, 0.0], atol=1e-12)
    # identity frame: plain sums of offsets
    np.testing.assert_allclose(p[1], [[0, 0, 0], [0, 1, 0], [2, 1, 0]], atol=1e-12)
    np.testing.assert_allclose(ends[2][1], [2.5, 1.0, 0.0], atol=1e-12)


def test_rotation_about_y_moves_child_as_expected() -> None:
    sk = chain_skeleton()
    rot = np.tile(np.eye(3), (1, 3, 1, 1))
    rot[0, 1] = axis_rotation(np.pi / 2, 1)  # a turns 90 deg about Y: X -> -Z
    m = Motion(sk, rot, np.tile(sk.offsets, (1, 1, 1)), fps=1.0)
    np.testing.assert_allclose(joint_positions(m)[0, 2], [0.0, 1.0, -2.0], atol=1e-12)


def test_rest_pose_is_cumulative_offsets() -> None:
    sk = chain_skeleton()
    pos, ends = rest_pose_positions(sk)
    np.testing.assert_allclose(pos, np.cumsum(sk.offsets, axis=0))
    np.testing.assert_allclose(ends[2], [2.5, 1.0, 0.0])


def test_bandai_first_frame_matches_rest_where_rotations_are_zero(bandai_dir: Path) -> None:
    m = read_bvh(bandai_dir / "dataset-2_walk_normal_001.bvh")
    zero = Motion(m.skeleton, np.tile(np.eye(3), (1, m.skeleton.n_joints, 1, 1)),
                  m.skeleton.offsets[None], m.fps)
    rest, _ = rest_pose_positions(m.skeleton)
    np.testing.assert_allclose(joint_positions(zero)[0], rest, atol=1e-12)
    # bone lengths are preserved by any pose
    pos = joint_positions(m)
    parents = m.skeleton.parents
    lengths = np.linalg.norm(pos[:, 1:] - pos[:, parents[1:]], axis=2)
    rest_len = np.linalg.norm(m.translations[:, 1:], axis=2)
    np.testing.assert_allclose(lengths, rest_len, atol=1e-9)


def test_y_up_metres_conversion() -> None:
    pts = np.array([[100.0, 200.0, 300.0]])
    np.testing.assert_allclose(to_y_up_metres(pts, chain_skeleton("Y", 0.01)), [[1, 2, 3]])
    # Z up: (x, y, z) -> (x, z, -y), a proper rotation
    np.testing.assert_allclose(to_y_up_metres(pts, chain_skeleton("Z", 0.01)), [[1, 3, -2]])
    assert up_index(chain_skeleton("Y")) == 1 and up_index(chain_skeleton("Z")) == 2


def test_bandai_walker_stands_up_in_metres(bandai_dir: Path) -> None:
    m = read_bvh(bandai_dir / "dataset-2_walk_normal_001.bvh")
    pos = to_y_up_metres(joint_positions(m), m.skeleton)
    head = pos[:, m.skeleton.index("Head"), 1]
    toes = pos[:, m.skeleton.index("Toes_L"), 1]
    assert 1.3 < np.median(head - toes) < 1.8
    assert np.all(pos[:, :, 1].min(axis=1) > -0.05)
