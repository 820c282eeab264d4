"""The built-in gait family: determinism, BVH round trip, normative ranges, contact."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fpca_robot.cli import main
from fpca_robot.demo.family import (
    ALL_FAMILIES,
    DemoDataError,
    gait_phases,
    generate_clip,
    generate_family,
    write_family,
)
from fpca_robot.demo.gait_norms import FAMILIES, SAGITTAL_FOURIER, fourier_curve
from fpca_robot.demo.skeleton import STANDING_HIP_HEIGHT, builtin_skeleton, sole_positions
from fpca_robot.motion.bvh import read_bvh
from fpca_robot.motion.kinematics import joint_positions, rest_pose_positions
from fpca_robot.motion.motion import Motion
from fpca_robot.motion.rotations import log_map, matrix_to_euler
from fpca_robot.motion.skeletons import detect_convention

NAMES = builtin_skeleton().names


def sagittal(motion: Motion) -> dict[str, np.ndarray]:
    """Left hip / knee flexion and ankle dorsiflexion [deg] per frame, from the rotations."""
    euler = matrix_to_euler(motion.rotations, "ZXY")
    return {"hip": -euler[:, NAMES.index("LeftUpLeg"), 1],
            "knee": euler[:, NAMES.index("LeftLeg"), 1],
            "ankle": -euler[:, NAMES.index("LeftFoot"), 1]}


def clips(family: str, n: int = 4, seed: int = 5, n_cycles: int = 1) -> list[Motion]:
    return [generate_clip(family, seed=seed, clip_index=i, n_cycles=n_cycles)
            for i in range(n)]


def foot_clearance(motion: Motion) -> float:
    """Highest lift of the left foot's lowest sole point over the cycle [m]."""
    return float(sole_positions(motion)[:, 0, :, 1].min(axis=1).max())


def speed(motion: Motion, n_cycles: int = 1) -> float:
    """Average forward speed over whole cycles [m/s], from a clip one cycle longer."""
    two = generate_clip(motion.name.rsplit("_", 1)[0], seed=5,
                        clip_index=int(motion.name.rsplit("_", 1)[1]), n_cycles=2)
    n = two.n_frames // 2
    travel = two.translations[n, 0] - two.translations[0, 0]
    return float(travel[2] / (n / two.fps))


# -- determinism and files --------------------------------------------------------------

def test_same_seed_gives_bit_identical_clips_and_files(tmp_path: Path) -> None:
    a = generate_family(seed=3, clips_per_family=2)
    b = generate_family(seed=3, clips_per_family=2)
    assert [m.name for m in a] == [m.name for m in b]
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.rotations, y.rotations)
        assert np.array_equal(x.translations, y.translations)
    c = generate_family(seed=4, clips_per_family=2)
    assert not np.array_equal(a[0].rotations, c[0].rotations)
    assert not np.array_equal(a[0].rotations, a[1].rotations)  # clips of a family differ
    first = write_family(tmp_path / "one", seed=3, clips_per_family=1)
    second = write_family(tmp_path / "two", seed=3, clips_per_family=1)
    assert [p.read_bytes() for p in first] == [p.read_bytes() for p in second]


def test_default_set_has_the_papers_size() -> None:
    motions = generate_family()
    assert [m.name for m in motions[:4]] == ["shuffle_000", "shuffle_001", "shuffle_002",
                                             "shuffle_003"]
    assert len(motions) == 20
    assert 1000 <= sum(m.n_frames for m in motions) <= 2400
    assert {m.name.rsplit("_", 1)[0] for m in motions} == set(ALL_FAMILIES)


def test_every_clip_round_trips_through_bvh(tmp_path: Path) -> None:
    motions = generate_family(seed=1, clips_per_family=2, n_cycles=2)
    paths = write_family(tmp_path, seed=1, clips_per_family=2, n_cycles=2)
    assert [p.name for p in paths] == [f"{m.name}.bvh" for m in motions]
    for motion, path in zip(motions, paths, strict=True):
        back = read_bvh(path)
        assert back.skeleton.names == motion.skeleton.names
        assert back.skeleton.unit_m == 1.0 and back.skeleton.up_axis == "Y"
        assert back.fps == pytest.approx(motion.fps)
        assert np.abs(back.rotations - motion.rotations).max() < 1e-6
        assert np.abs(back.translations - motion.translations).max() < 1e-6
        assert sorted(back.skeleton.end_sites) == sorted(motion.skeleton.end_sites)


def test_skeleton_is_the_builtin_convention_with_adult_proportions() -> None:
    skel = builtin_skeleton()
    assert detect_convention(skel) == "builtin"
    assert skel.channel_layout[0][:3] == ("Xposition", "Yposition", "Zposition")
    assert all(len(layout) == 3 for layout in skel.channel_layout[1:])
    assert set(skel.rotation_orders) == {"ZXY"}
    ends = {skel.names[j] for j in skel.end_sites}
    assert ends == {"Head", "LeftHand", "RightHand", "LeftToe", "RightToe"}
    pos, end_pos = rest_pose_positions(skel)
    pos = pos + [0.0, STANDING_HIP_HEIGHT, 0.0]
    assert np.linalg.norm(pos[NAMES.index("LeftUpLeg")] - pos[NAMES.index("RightUpLeg")]) \
        == pytest.approx(0.18)
    assert pos[NAMES.index("LeftFoot"), 1] == pytest.approx(0.08)  # ankle height
    head_top = end_pos[NAMES.index("Head")][1] + STANDING_HIP_HEIGHT
    assert 1.6 < head_top < 1.85


# -- normative kinematics ---------------------------------------------------------------

def test_walk_matches_the_normative_curves() -> None:
    for m in clips("walk"):
        a = sagittal(m)
        n = m.n_frames
        assert 55 <= a["knee"].max() <= 70, "swing knee peak"
        assert 0 <= a["knee"][0] <= 10, "knee at heel strike"
        assert 12 <= a["knee"][: n // 4].max() <= 25, "loading-response knee flexion"
        assert 25 <= a["hip"].max() <= 40 and -16 <= a["hip"].min() <= -5
        assert 5 <= a["ankle"].max() <= 15 and -25 <= a["ankle"].min() <= -10
        assert 1.0 <= speed(m) <= 1.6
        cadence = 2 * 60 / m.duration  # steps per minute
        assert 100 <= cadence <= 125


def test_nominal_curves_follow_their_coefficients() -> None:
    m = generate_clip("walk", seed=0, variation=0.0)
    phase = gait_phases("walk", seed=0, variation=0.0)[:, 0]
    assert phase[0] == 0.0 and np.all(np.diff(phase) > 0) and phase[-1] < 1.0
    a = sagittal(m)
    for joint in ("hip", "knee", "ankle"):
        expected = fourier_curve(SAGITTAL_FOURIER["walk"][joint], phase)
        assert np.abs(a[joint] - expected).max() < 1e-9


def test_jog_flexes_more_at_higher_cadence_with_flight() -> None:
    for m in clips("jog"):
        a = sagittal(m)
        assert 80 <= a["knee"].max() <= 100
        assert 30 <= a["knee"][: m.n_frames * 4 // 10].max() <= 50, "stance knee flexion"
        cadence = 2 * 60 / m.duration
        assert 155 <= cadence <= 185
        assert 2.0 <= speed(m) <= 3.5
        low = sole_positions(m)[..., 1].min(axis=2)  # (T, 2)
        flight = (low > 0.005).all(axis=1)
        assert flight.sum() >= 2, "no frame with both feet off the ground"
    assert FAMILIES["jog"].stance_fraction < 0.45


def test_shuffle_has_short_low_steps() -> None:
    walks, shuffles = clips("walk"), clips("shuffle")
    assert max(foot_clearance(m) for m in shuffles) < min(foot_clearance(m) for m in walks)
    assert max(speed(m) for m in shuffles) < 0.8 < min(speed(m) for m in walks)
    assert max(np.ptp(sagittal(m)["hip"]) for m in shuffles) < \
        min(np.ptp(sagittal(m)["hip"]) for m in walks)
    assert all(sagittal(m)["knee"].max() < 55 for m in shuffles)


def test_stairs_flex_more_and_rise_by_steps() -> None:
    walk_hip = max(sagittal(m)["hip"].max() for m in clips("walk"))
    for family, sign in (("upstairs", 1.0), ("downstairs", -1.0)):
        for m in clips(family, n=3, n_cycles=2):
            a = sagittal(m)
            assert 85 <= a["knee"].max() <= 100
            n = m.n_frames // 2
            rise = (m.translations[n, 0, 1] - m.translations[0, 0, 1]) / 2  # per step
            assert 0.14 <= sign * rise <= 0.24
            if family == "upstairs":
                assert a["hip"].max() > walk_hip + 15
                assert 55 <= a["hip"].max() <= 70


def test_pelvis_bobs_twice_per_cycle_and_arms_swing_against_the_legs() -> None:
    m = generate_clip("walk", seed=0, variation=0.0)
    height = m.translations[:, 0, 1]
    assert 0.02 <= np.ptp(height) <= 0.06
    spectrum = np.abs(np.fft.rfft(height - height.mean()))
    assert np.argmax(spectrum) == 2
    euler = matrix_to_euler(m.rotations, "ZXY")
    shoulder = -euler[:, NAMES.index("LeftArm"), 1]
    hip = -euler[:, NAMES.index("LeftUpLeg"), 1]
    assert np.corrcoef(shoulder, hip)[0, 1] < -0.8


def test_right_side_is_the_left_half_a_cycle_later() -> None:
    m = generate_clip("jog", seed=2, clip_index=1)
    euler = matrix_to_euler(m.rotations, "ZXY")
    half = m.n_frames // 2
    for left, right in (("LeftUpLeg", "RightUpLeg"), ("LeftLeg", "RightLeg"),
                        ("LeftArm", "RightArm"), ("LeftToe", "RightToe")):
        lft = np.roll(euler[:, NAMES.index(left)], -half, axis=0)
        rgt = euler[:, NAMES.index(right)]
        assert np.allclose(rgt, lft * [-1.0, 1.0, -1.0], atol=1e-7)


# -- contact and periodicity ------------------------------------------------------------

def _skate_per_step(family: str, seed: int, clip_index: int) -> list[float]:
    """Horizontal slide of the touching stance foot's contact point over one step [m]."""
    m = generate_clip(family, seed=seed, clip_index=clip_index, n_cycles=2)
    phases = gait_phases(family, seed=seed, clip_index=clip_index, n_cycles=2)
    sole = sole_positions(m)
    stance = FAMILIES[family].stance_fraction
    t, n = m.n_frames, m.n_frames // 2
    out = []
    for foot, start in ((0, n), (1, n // 2)):
        height = sole[:, foot, :, 1]
        k = height.argmin(axis=1)[:-1]
        low = height.min(axis=1)
        rows = np.arange(t - 1)
        step = np.linalg.norm((sole[1:, foot][rows, k] - sole[:-1, foot][rows, k])[:, [0, 2]],
                              axis=1)
        ph = phases[:, foot]
        touching = ((ph[:-1] < stance) & (ph[1:] < stance) & (ph[1:] > ph[:-1])
                    & (low[:-1] < 0.01) & (low[1:] < 0.01))
        window = np.zeros(t - 1, dtype=bool)
        window[start:start + n] = True
        out.append(float(step[touching & window].sum()))
    return out


@pytest.mark.parametrize("family", ["walk", "jog"])
def test_stance_foot_does_not_skate(family: str) -> None:
    for seed in range(2):
        for clip_index in range(3):
            for slide in _skate_per_step(family, seed, clip_index):
                assert slide < 0.05, f"{family} seed {seed} clip {clip_index}: {slide:.3f} m"


@pytest.mark.parametrize("family", ["shuffle", "walk", "jog"])
def test_feet_stay_above_level_ground(family: str) -> None:
    for m in clips(family, n=3):
        low = sole_positions(m)[..., 1].min()
        assert low > -0.015, f"{m.name}: a foot is {-low:.3f} m under the ground"
        stance_low = joint_positions(m)[:, NAMES.index("LeftFoot"), 1].min()
        assert stance_low > 0.05  # the ankle never dips to the floor


def test_gait_phases_agree_with_the_contacts() -> None:
    for family in ("walk", "jog", "shuffle"):
        for clip_index in range(3):
            m = generate_clip(family, seed=1, clip_index=clip_index)
            phases = gait_phases(family, seed=1, clip_index=clip_index)
            assert phases.shape == (m.n_frames, 2)
            stance = FAMILIES[family].stance_fraction
            low = sole_positions(m)[..., 1].min(axis=2)  # (T, 2)
            core = (phases > 0.25 * stance) & (phases < 0.75 * stance)
            swing = (phases > stance + 0.1) & (phases < 0.9)
            assert np.abs(low[core]).max() < 0.005, f"{m.name}: stance foot off the ground"
            assert low[swing].min() > 0.003, f"{m.name}: swing foot on the ground"


def test_swing_foot_clears_the_stance_step_on_stairs() -> None:
    for family, least in (("upstairs", 0.08), ("downstairs", 0.05)):
        for clip_index in range(3):
            m = generate_clip(family, seed=2, clip_index=clip_index)
            phases = gait_phases(family, seed=2, clip_index=clip_index)
            sole = sole_positions(m)
            swing = np.nonzero((phases[:, 0] >= FAMILIES[family].stance_fraction)
                               & (phases[:, 1] < 0.5))[0]
            # the frame where the swing foot passes the stance foot
            passing = swing[np.argmin(np.abs(sole[swing, 0, 1, 2] - sole[swing, 1, 1, 2]))]
            step = sole[passing, 1, :, 1].min()
            assert sole[passing, 0, :, 1].min() - step > least, m.name


def test_one_cycle_clip_is_periodic() -> None:
    for family in ALL_FAMILIES:
        one = generate_clip(family, seed=9, clip_index=2)
        two = generate_clip(family, seed=9, clip_index=2, n_cycles=2)
        n = one.n_frames
        assert two.n_frames == 2 * n
        assert np.array_equal(two.rotations[:n], one.rotations)
        assert np.allclose(two.rotations[n:], one.rotations, atol=1e-12)
        travel = two.translations[n:, 0] - two.translations[:n, 0]
        assert np.allclose(travel, travel[0], atol=1e-9)
        # The wrap from the last frame to the first is an ordinary frame step.
        rel = np.einsum("tjba,tjbc->tjac", two.rotations[:-1], two.rotations[1:])
        angle = np.linalg.norm(log_map(rel), axis=-1).max(axis=1)
        assert angle[n - 1] <= 1.05 * np.delete(angle, n - 1).max()
        root_step = np.linalg.norm(np.diff(two.translations[:, 0], axis=0), axis=1)
        assert root_step[n - 1] <= 1.05 * np.delete(root_step, n - 1).max()


# -- errors and the command line --------------------------------------------------------

@pytest.mark.parametrize("kwargs, match", [
    ({"family": "run"}, "unknown gait family 'run'.*walk"),
    ({"n_cycles": 0}, "n_cycles 0"),
    ({"fps": 0.0}, "fps 0.0"),
    ({"fps": 6.0}, "frames per .* cycle"),
    ({"seed": -1}, "seed -1"),
    ({"variation": 3.0}, "variation 3.0"),
])
def test_bad_requests_raise_clear_errors(kwargs: dict, match: str) -> None:
    args = {"family": "walk", "seed": 0, **kwargs}
    family = args.pop("family")
    with pytest.raises(DemoDataError, match=match):
        generate_clip(family, **args)


def test_bad_family_lists_raise() -> None:
    with pytest.raises(DemoDataError, match="listed twice: walk"):
        generate_family(families=["walk", "walk"])
    with pytest.raises(DemoDataError, match="no gait family"):
        generate_family(families=[])
    with pytest.raises(DemoDataError, match="clips_per_family 0"):
        generate_family(clips_per_family=0)


def test_cli_writes_the_files_and_reports_them(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "clips"
    assert main(["demo-data", "-o", str(out), "--families", "walk,jog",
                 "--clips-per-family", "2", "--seed", "4", "--fps", "30", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["n_files"] == 4
    assert sorted(p.name for p in out.iterdir()) == ["jog_000.bvh", "jog_001.bvh",
                                                     "walk_000.bvh", "walk_001.bvh"]
    assert report["n_frames_total"] == sum(f["frames"] for f in report["files"])
    assert {f["family"] for f in report["files"]} == {"walk", "jog"}
    assert read_bvh(out / "walk_001.bvh").fps == pytest.approx(30.0)
    assert main(["demo-data", "-o", str(tmp_path / "text"), "--families", "upstairs",
                 "--clips-per-family", "1"]) == 0
    text = capsys.readouterr().out
    assert "upstairs_000.bvh" in text and "rise +0." in text and "wrote 1 clips" in text


def test_cli_bad_input_is_one_line_exit_2_and_no_files(tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]
                                                       ) -> None:
    out = tmp_path / "clips"
    assert main(["demo-data", "-o", str(out), "--families", "walk,sprint"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "sprint" in err and "Traceback" not in err
    assert not out.exists()
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["demo-data", "-o", str(blocker), "--clips-per-family", "1"]) == 2
    assert "not a folder" in capsys.readouterr().err
