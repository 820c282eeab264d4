from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fpca_robot.errors import RetargetError
from fpca_robot.motion.bvh import read_bvh
from fpca_robot.motion.kinematics import joint_positions, to_y_up_metres
from fpca_robot.motion.motion import Skeleton
from fpca_robot.motion.skeletons import (
    CONVENTIONS,
    ROLES,
    detect_convention,
    role_index,
    role_indices,
    role_name,
)


def skeleton_of(names: list[str]) -> Skeleton:
    n = len(names)
    return Skeleton(names=tuple(names), parents=np.array([-1] + [0] * (n - 1)),
                    offsets=np.zeros((n, 3)), rotation_orders=("ZXY",) * n,
                    position_channels=("XYZ",) + ("",) * (n - 1),
                    channel_layout=(("Xposition", "Yposition", "Zposition", "Zrotation",
                                     "Xrotation", "Yrotation"),)
                    + (("Zrotation", "Xrotation", "Yrotation"),) * (n - 1))


def test_roles_are_complete_in_every_convention() -> None:
    assert len(ROLES) == 5 + 2 * 7
    for name, table in CONVENTIONS.items():
        assert set(table) == set(ROLES), name
        assert len(set(table.values())) == len(ROLES), f"{name}: a joint plays two roles"


@pytest.mark.parametrize("conv", list(CONVENTIONS))
def test_detects_each_convention(conv: str) -> None:
    names = ["Root"] + list(CONVENTIONS[conv].values()) + ["Extra"]
    sk = skeleton_of(names)
    assert detect_convention(sk) == conv
    assert role_index(sk, "l_knee") == names.index(CONVENTIONS[conv]["l_knee"])
    assert role_name(sk, "head") == CONVENTIONS[conv]["head"]
    idx = role_indices(sk)
    assert sorted(idx) == sorted(ROLES) and len(set(idx.values())) == len(ROLES)


def test_builtin_generator_skeleton_is_builtin() -> None:
    from fpca_robot.demo.family import builtin_skeleton

    assert detect_convention(builtin_skeleton()) == "builtin"


def test_unknown_skeleton_lists_missing_roles_and_conventions() -> None:
    names = ["joint_Root"] + [v for k, v in CONVENTIONS["bandai"].items()
                              if k not in ("l_toe", "r_wrist")]
    sk = skeleton_of(names)
    with pytest.raises(RetargetError) as info:
        detect_convention(sk, "odd.bvh")
    msg = str(info.value)
    assert msg.startswith("odd.bvh: unknown skeleton naming")
    for conv in CONVENTIONS:
        assert f"{conv}: missing" in msg
    assert "l_toe (Toes_L)" in msg and "r_wrist (Hand_R)" in msg
    assert "detect_roles" in msg and "--skeleton-map" in msg


def test_unknown_role_is_an_error() -> None:
    sk = skeleton_of(["Root"] + list(CONVENTIONS["cmu"].values()))
    with pytest.raises(RetargetError, match="unknown role 'l_tail'"):
        role_index(sk, "l_tail")


def _left_is_left(path: Path) -> None:
    m = read_bvh(path)
    sk = m.skeleton
    pos = to_y_up_metres(joint_positions(m), sk)
    pelvis = pos[:, role_index(sk, "pelvis")]
    travel = pelvis[-1] - pelvis[0]
    forward = np.array([travel[0], 0.0, travel[2]])
    forward /= np.linalg.norm(forward)
    left = np.cross([0.0, 1.0, 0.0], forward)
    for a, b in (("l_hip", "r_hip"), ("l_shoulder", "r_shoulder"), ("l_ankle", "r_ankle")):
        lateral = pos[:, role_index(sk, a)] - pos[:, role_index(sk, b)]
        assert np.median(lateral @ left) > 0.02, f"{path.name}: {a} is not on the left"


def test_bandai_and_cmu_files_detect_and_left_is_left(bandai_dir: Path, cmu_dir: Path) -> None:
    for path in sorted(bandai_dir.glob("*.bvh")):
        assert detect_convention(read_bvh(path).skeleton) == "bandai"
    _left_is_left(bandai_dir / "dataset-2_walk_normal_001.bvh")
    _left_is_left(bandai_dir / "dataset-2_run_normal_001.bvh")
    for path in sorted(cmu_dir.glob("*.bvh")):
        assert detect_convention(read_bvh(path).skeleton) == "cmu"
    _left_is_left(cmu_dir / "131_02.bvh")
