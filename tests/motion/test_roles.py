"""Skeleton roles from names, from shape and from a map file."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from skeleton_names import CONVENTIONS, MEANINGLESS, renamed

from fpca_robot.demo.family import generate_clip
from fpca_robot.errors import RetargetError
from fpca_robot.motion.bvh import read_bvh, write_bvh
from fpca_robot.motion.motion import Motion, Skeleton
from fpca_robot.motion.roles import classify_name, detect_roles, name_roles
from fpca_robot.motion.roles_map import apply_skeleton_map, read_skeleton_map
from fpca_robot.motion.skeletons import CONVENTIONS as TABLES
from fpca_robot.motion.skeletons import ROLES

NAMINGS = CONVENTIONS + (MEANINGLESS,)


@pytest.fixture(scope="module")
def walk() -> Motion:
    return generate_clip("walk", seed=3, n_cycles=2)


@pytest.mark.parametrize(("name", "want"), [
    ("mixamorig:LeftUpLeg", ("l", "hip", 3)), ("Bip01 R Calf", ("r", "knee", 3)),
    ("Character1_LeftToeBase", ("l", "toe", 3)), ("L_Hip", ("l", "hip", 1)),
    ("left_hip", ("l", "hip", 1)), ("UpperArm_R", ("r", "shoulder", 3)),
    ("hand.L", ("l", "wrist", 2)), ("lhand", ("l", "wrist", 2)),
    ("RIGHTFOOT", ("r", "ankle", 2)), ("LHipJoint", ("l", "hip", 0)),
    ("mixamorig:HeadTop_End", (None, None, 0)), ("LeftHandIndex1", ("l", None, 0)),
    ("L5", ("l", None, 0)), ("Neck1", (None, "neck", 3)), ("lowerback", (None, None, 0)),
])
def test_classify_name(name: str, want: tuple[str | None, str | None, int]) -> None:
    assert classify_name(name) == want


@pytest.mark.parametrize("table", list(TABLES))
def test_names_alone_give_every_known_table(table: str) -> None:
    """The pattern rules find exactly the joints the three exact tables name."""
    names = ["Root"] + list(dict.fromkeys(TABLES[table].values()))
    pattern, problems = name_roles(_chain_skeleton(names, TABLES[table]))
    assert problems == []
    assert {r: names[j] for r, j in pattern.items()} == dict(TABLES[table])


def _chain_skeleton(names: list[str], table: dict[str, str] | object) -> Skeleton:
    """A skeleton with the table's joints in a plausible human hierarchy (offsets 1)."""
    roles = {v: k for k, v in dict(table).items()}  # type: ignore[call-overload]
    parent_role = {"pelvis": None, "spine": "pelvis", "chest": "spine", "neck": "chest",
                   "head": "neck"}
    for s in "lr":
        parent_role.update({f"{s}_hip": "pelvis", f"{s}_knee": f"{s}_hip",
                            f"{s}_ankle": f"{s}_knee", f"{s}_toe": f"{s}_ankle",
                            f"{s}_shoulder": "chest", f"{s}_elbow": f"{s}_shoulder",
                            f"{s}_wrist": f"{s}_elbow"})
    by_role = {roles[n]: i for i, n in enumerate(names) if n in roles}
    parents = [-1] + [0 if parent_role[roles[n]] is None else by_role[parent_role[roles[n]]]
                      for n in names[1:]]
    n = len(names)
    return Skeleton(tuple(names), np.array(parents), np.ones((n, 3)), ("ZXY",) * n,
                    ("XYZ",) + ("",) * (n - 1), (("Xrotation",),) * n)


@pytest.mark.parametrize("naming", NAMINGS)
def test_builtin_clip_renamed_keeps_its_roles(walk: Motion, naming: str) -> None:
    want = detect_roles(walk.skeleton, motion=walk)
    clip = renamed(walk, "builtin", naming)
    got = detect_roles(clip.skeleton, clip.name, clip)
    assert dict(got.joints) == dict(want.joints)
    expected = {MEANINGLESS: "shape", "bandai": "bandai", "cmu_3dsmax": "cmu"}
    assert got.convention == expected.get(naming, "pattern")


@pytest.fixture(scope="module")
def shared(mocap_dir: Path) -> dict[str, Motion]:
    """A real clip of each skeleton family (Bandai, CMU 3ds Max)."""
    return {"bandai": read_bvh(mocap_dir / "bandai_dataset2" / "dataset-2_walk_normal_002.bvh"),
            "cmu": read_bvh(mocap_dir / "cmu_131" / "131_02.bvh")}


@pytest.mark.parametrize("naming", NAMINGS)
def test_shared_clips_renamed_keep_their_roles(shared: dict[str, Motion], naming: str) -> None:
    for source, motion in shared.items():
        clip = renamed(motion, source, naming)
        got = detect_roles(clip.skeleton, clip.name, clip)
        assert dict(got.joints) == dict(detect_roles(motion.skeleton, motion=motion).joints)
        assert set(got.how.values()) <= {"pattern", "shape", "table"}


def test_renamed_files_read_with_the_same_unit_and_up(shared: dict[str, Motion],
                                                      tmp_path: Path) -> None:
    """Through a file, the unit and up guesses see the same skeleton (shape included)."""
    for source, motion in shared.items():
        for naming in ("mixamo", "truebones", MEANINGLESS):
            path = tmp_path / f"{source}_{naming}.bvh"
            write_bvh(renamed(motion.slice(0, 40), source, naming), path)
            back = read_bvh(path)
            assert (back.skeleton.unit_m, back.skeleton.up_axis) == (
                motion.skeleton.unit_m, motion.skeleton.up_axis), (source, naming)


def _with_third_leg(motion: Motion) -> Motion:
    """The built-in clip with the left leg copied once more (joints j..), names meaningless."""
    sk = motion.skeleton
    leg = [sk.index(n) for n in ("LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToe")]
    n = sk.n_joints
    parents = list(sk.parents) + [int(sk.parents[leg[0]])] + [n, n + 1, n + 2]
    offsets = np.vstack([sk.offsets, sk.offsets[leg] * [0.0, 1.0, 1.0]])
    skel = Skeleton(tuple(f"j{i:02d}" for i in range(n + 4)), np.array(parents), offsets,
                    sk.rotation_orders + tuple(sk.rotation_orders[j] for j in leg),
                    sk.position_channels + ("",) * 4,
                    sk.channel_layout + tuple(sk.channel_layout[j] for j in leg),
                    {}, sk.up_axis, sk.unit_m)
    rot = np.concatenate([motion.rotations, motion.rotations[:, leg]], axis=1)
    tr = np.concatenate([motion.translations, np.repeat(offsets[None, n:], motion.n_frames,
                                                        axis=0)], axis=1)
    return Motion(skel, rot, tr, motion.fps, "three_legs.bvh")


def test_three_equal_legs_are_an_error_naming_the_roles(walk: Motion) -> None:
    odd = _with_third_leg(walk)
    with pytest.raises(RetargetError) as err:
        detect_roles(odd.skeleton, odd.name, odd)
    msg = str(err.value)
    assert msg.startswith("three_legs.bvh: cannot tell the skeleton's roles")
    assert "cannot tell the legs (l_hip, r_hip) apart" in msg and "\n" not in msg


def test_mirrored_clip_swaps_left_and_right_by_shape(walk: Motion) -> None:
    """Left and right come from the facing direction, not from the joint order."""
    clip = renamed(walk, "builtin", MEANINGLESS)
    flip = np.diag([-1.0, 1.0, 1.0])  # mirror X (left) in every frame and offset
    sk = dataclasses.replace(clip.skeleton, offsets=clip.skeleton.offsets @ flip)
    mirrored = Motion(sk, flip @ clip.rotations @ flip, clip.translations @ flip, clip.fps)
    got = detect_roles(sk, motion=mirrored).joints
    want = detect_roles(walk.skeleton, motion=walk).joints
    for part in ("hip", "toe", "shoulder", "wrist"):
        assert got[f"l_{part}"] == want[f"r_{part}"] and got[f"r_{part}"] == want[f"l_{part}"]


def test_map_file_overrides_and_completes(walk: Motion, tmp_path: Path) -> None:
    clip = renamed(walk, "builtin", MEANINGLESS)
    roles = detect_roles(clip.skeleton, motion=clip)
    path = tmp_path / "map.toml"
    path.write_text(f'[roles]\nhead = "{roles.name("neck")}"\n')
    mapped = apply_skeleton_map(clip, read_skeleton_map(path), path)
    got = detect_roles(mapped.skeleton, motion=mapped)
    assert got.how["head"] == "map" and got.name("head") == roles.name("neck")
    assert got.how["l_hip"] == "shape" and got.convention == "map"
    # a full map needs neither names nor shape
    full = tmp_path / "full.toml"
    full.write_text("[roles]\n" + "".join(f'{r} = "{roles.name(r)}"\n' for r in ROLES))
    only = apply_skeleton_map(clip, read_skeleton_map(full), full)
    assert set(detect_roles(only.skeleton).how.values()) == {"map"}


@pytest.mark.parametrize(("text", "message"), [
    ("[roles]\nl_hips = \"j01\"\n", r"map.toml: \[roles\] l_hips: unknown role; expected one of"),
    ("[roles]\nl_hip = 3\n", r"l_hip = 3: expected a joint name"),
    ("[bones]\nl_hip = \"j01\"\n", r"unknown key\(s\) bones"),
    ("[roles\n", r"map.toml: not a valid TOML skeleton map"),
    ("[roles]\nl_hip = \"j01\"\nr_hip = \"j01\"\n", r"l_hip, r_hip all name joint 'j01'"),
])
def test_map_file_errors_name_the_file_and_role(tmp_path: Path, text: str,
                                                 message: str) -> None:
    path = tmp_path / "map.toml"
    path.write_text(text)
    with pytest.raises(RetargetError, match=message):
        read_skeleton_map(path)


def test_map_naming_a_missing_joint_lists_the_joints(walk: Motion, tmp_path: Path) -> None:
    with pytest.raises(RetargetError, match=r"map.toml: \[roles\] l_hip = 'Thigh_L': "
                                            r".* has no such joint; its joints: Hips, Spine"):
        apply_skeleton_map(walk, {"l_hip": "Thigh_L"}, tmp_path / "map.toml")


def _with_end_joints(motion: Motion) -> Motion:
    """The built-in clip with Mixamo-style end joints (HeadTop_End, Left/RightToe_End)."""
    sk = motion.skeleton
    tips = {"Head": (0.0, 0.18, 0.0), "LeftToe": (0.0, 0.0, 0.06), "RightToe": (0.0, 0.0, 0.06)}
    names = list(sk.names) + [("HeadTop" if n == "Head" else n) + "_End" for n in tips]
    parents = list(sk.parents) + [sk.index(n) for n in tips]
    offsets = np.vstack([sk.offsets, np.array(list(tips.values()))])
    k = len(tips)
    skel = Skeleton(tuple(names), np.array(parents), offsets, sk.rotation_orders + ("ZXY",) * k,
                    sk.position_channels + ("",) * k,
                    sk.channel_layout + (("Zrotation", "Xrotation", "Yrotation"),) * k,
                    {}, sk.up_axis, sk.unit_m)
    rot = np.concatenate([motion.rotations, np.tile(np.eye(3), (motion.n_frames, k, 1, 1))],
                         axis=1)
    tr = np.concatenate([motion.translations, np.repeat(offsets[None, -k:], motion.n_frames,
                                                        axis=0)], axis=1)
    return Motion(skel, rot, tr, motion.fps, "ends.bvh")


def test_end_joints_are_not_roles_by_names_or_shape(walk: Motion) -> None:
    ends = _with_end_joints(walk)
    want = dict(detect_roles(walk.skeleton, motion=walk).joints)
    assert dict(detect_roles(ends.skeleton, motion=ends).joints) == want
    odd = dataclasses.replace(ends.skeleton, names=tuple(f"j{i:02d}" for i in
                                                         range(ends.skeleton.n_joints)))
    shaped = detect_roles(odd, motion=Motion(odd, ends.rotations, ends.translations, ends.fps))
    assert dict(shaped.joints) == want and shaped.convention == "shape"


def test_map_completes_what_the_names_miss(walk: Motion) -> None:
    """Names that give all but the toes, plus a map naming the toes: no shape needed."""
    clip = renamed(walk, "builtin", "lafan1")
    names = list(clip.skeleton.names)
    for side in ("Left", "Right"):
        names[names.index(f"{side}Toe")] = f"{side}Digit"
    odd = dataclasses.replace(clip.skeleton, names=tuple(names))
    assert not any(r.endswith("_toe") for r in name_roles(odd)[0])
    mapped = apply_skeleton_map(Motion(odd, clip.rotations, clip.translations, clip.fps),
                                {"l_toe": "LeftDigit", "r_toe": "RightDigit"})
    got = detect_roles(mapped.skeleton, use_shape=False)
    assert got.how["l_toe"] == "map" and got.how["l_knee"] == "pattern"
    assert dict(got.joints) == dict(detect_roles(walk.skeleton).joints)


def without_toes(motion: Motion) -> Motion:
    """The built-in clip with its toe joints turned into End Sites of the feet."""
    sk = motion.skeleton
    keep = [j for j, n in enumerate(sk.names) if not n.endswith("Toe")]
    names = tuple(sk.names[j] for j in keep)
    parents = np.array([keep.index(int(sk.parents[j])) if j else -1 for j in keep])
    ends = {keep.index(sk.index(f"{side}Foot")): sk.offsets[sk.index(f"{side}Toe")]
            for side in ("Left", "Right")}
    skel = Skeleton(names, parents, sk.offsets[keep], tuple(sk.rotation_orders[j] for j in keep),
                    tuple(sk.position_channels[j] for j in keep),
                    tuple(sk.channel_layout[j] for j in keep), ends, sk.up_axis, sk.unit_m)
    return Motion(skel, motion.rotations[:, keep], motion.translations[:, keep], motion.fps,
                  "neuron.bvh")


def test_feet_without_toe_joints_are_named_in_the_error(walk: Motion) -> None:
    """Feet ending in End Sites: the roles need toe joints, and the message says so."""
    skel = without_toes(walk).skeleton
    with pytest.raises(RetargetError, match=r"the names miss l_toe, r_toe \(LeftFoot, "
                                            r"RightFoot end in an End Site: the toe role "
                                            r"needs a joint; with_toe_joints of "
                                            r"fpca_robot.motion.roles_ends makes one\); "
                                            r"by shape: the chain from Hips"):
        detect_roles(skel, "neuron.bvh")


def test_end_sites_of_bare_feet_become_toe_joints(walk: Motion) -> None:
    """Perception Neuron-style feet: a toe joint at the End Site, found by the names."""
    from fpca_robot.motion.kinematics import joint_positions
    from fpca_robot.motion.roles_ends import bare_ankles, with_toe_joints

    bare = renamed(without_toes(walk), "builtin", "perception_neuron")
    assert [bare.skeleton.names[j] for j in bare_ankles(bare.skeleton)] == ["LeftFoot",
                                                                             "RightFoot"]
    toed = with_toe_joints(bare)
    roles = detect_roles(toed.skeleton, motion=toed)
    assert roles.name("l_toe") == "LeftFoot_Toe" and roles.how["r_toe"] == "pattern"
    i, j = walk.skeleton.index("LeftToe"), roles.index("l_toe")
    np.testing.assert_allclose(joint_positions(toed, [j]), joint_positions(walk, [i]),
                               atol=1e-12)
    assert with_toe_joints(walk) is walk
