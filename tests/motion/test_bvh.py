from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fpca_robot.errors import MotionFormatError
from fpca_robot.motion.bvh import format_bvh, parse_bvh, read_bvh, write_bvh
from fpca_robot.motion.bvh_guess import UNIT_CANDIDATES
from fpca_robot.motion.motion import Motion
from fpca_robot.motion.rotations import euler_to_matrix

# A small file: a 6-channel root, a 3-channel joint (another order) and a 6-channel
# joint with a third order; End Sites on both children. 15 values per frame.
HEADER = [
    "HIERARCHY",                                                          # 1
    "ROOT Hips",                                                          # 2
    "{",                                                                  # 3
    "\tOFFSET 0 0 0",                                                     # 4
    "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",  # 5
    "\tJOINT Spine",                                                      # 6
    "\t{",                                                                # 7
    "\t\tOFFSET 0 10 0",                                                  # 8
    "\t\tCHANNELS 3 Xrotation Yrotation Zrotation",                       # 9
    "\t\tEnd Site",                                                       # 10
    "\t\t{",                                                              # 11
    "\t\t\tOFFSET 0 5 0",                                                 # 12
    "\t\t}",                                                              # 13
    "\t}",                                                                # 14
    "\tJOINT Leg",                                                        # 15
    "\t{",                                                                # 16
    "\t\tOFFSET 3 -2 0.5",                                                # 17
    "\t\tCHANNELS 6 Zposition Xposition Yposition Yrotation Zrotation Xrotation",  # 18
    "\t\tEnd Site",                                                       # 19
    "\t\t{",                                                              # 20
    "\t\t\tOFFSET 0 -8 0",                                                # 21
    "\t\t}",                                                              # 22
    "\t}",                                                                # 23
    "}",                                                                  # 24
    "MOTION",                                                             # 25
    "Frames: 3",                                                          # 26
    "Frame Time: 0.04",                                                   # 27
]
FRAMES = [                                                                # lines 28-30
    "1 2 3 10 20 30 5 6 7 0.5 3 -2 40 50 60",
    "1.5 2.5 3.5 -10 -20 -30 15 16 17 0.5 3 -2 -40 -50 -60",
    "2 3 4 100 80 -170 -5 -6 -7 0.7 3.1 -2.1 170 -85 10",
]
FIRST_FRAME_LINE = len(HEADER) + 1


def sample_text(frames: list[str] | None = None, header: list[str] | None = None,
                eol: str = "\n") -> str:
    return eol.join((header or HEADER) + (FRAMES if frames is None else frames)) + eol


def test_sample_values_land_in_the_right_joint_and_axis() -> None:
    m = parse_bvh(sample_text(), "sample.bvh", unit_m=0.01)
    assert m.skeleton.names == ("Hips", "Spine", "Leg")
    assert m.skeleton.rotation_orders == ("ZXY", "XYZ", "YZX")
    assert m.skeleton.position_channels == ("XYZ", "", "ZXY")
    assert m.fps == 25.0 and m.n_frames == 3
    values = np.array([[float(v) for v in line.split()] for line in FRAMES])
    np.testing.assert_allclose(m.translations[:, 0], values[:, 0:3])
    np.testing.assert_allclose(m.rotations[:, 0], euler_to_matrix(values[:, 3:6], "ZXY"))
    np.testing.assert_allclose(m.rotations[:, 1], euler_to_matrix(values[:, 6:9], "XYZ"))
    np.testing.assert_allclose(m.translations[:, 1], np.tile([0, 10, 0], (3, 1)))
    # Leg positions are listed Z X Y.
    np.testing.assert_allclose(m.translations[:, 2], values[:, [10, 11, 9]])
    np.testing.assert_allclose(m.rotations[:, 2], euler_to_matrix(values[:, 12:15], "YZX"))
    np.testing.assert_allclose(m.skeleton.end_sites[1], [0, 5, 0])
    np.testing.assert_allclose(m.skeleton.end_sites[2], [0, -8, 0])


def test_crlf_tabs_trailing_spaces_and_blank_lines_read_the_same() -> None:
    plain = parse_bvh(sample_text(), "a.bvh", unit_m=1.0, up_axis="Y")
    messy_header = [line.replace("\t", "  \t") + " \t " for line in HEADER]
    messy_header.insert(3, "")
    messy_frames = ["\t" + f.replace(" ", " \t ") + "   " for f in FRAMES] + ["", "  "]
    messy = parse_bvh(sample_text(messy_frames, messy_header, eol="\r\n"), "b.bvh",
                      unit_m=1.0, up_axis="Y")
    np.testing.assert_array_equal(plain.rotations, messy.rotations)
    np.testing.assert_array_equal(plain.translations, messy.translations)
    assert plain.skeleton.channel_layout == messy.skeleton.channel_layout


def test_joint_names_with_spaces_and_braces_on_the_name_line() -> None:
    header = list(HEADER)
    header[5] = "\tJOINT Upper Spine {"
    del header[6]
    m = parse_bvh(sample_text(header=header), "s.bvh")
    assert m.skeleton.names == ("Hips", "Upper Spine", "Leg")
    back = parse_bvh(format_bvh(m), "t.bvh")
    assert back.skeleton.names == m.skeleton.names


def test_write_read_round_trip_of_sample(tmp_path: Path) -> None:
    m = parse_bvh(sample_text(), "sample.bvh")
    path = tmp_path / "out" / "copy.bvh"
    write_bvh(m, path)
    back = read_bvh(path)
    assert back.skeleton.channel_layout == m.skeleton.channel_layout
    assert back.skeleton.unit_m == m.skeleton.unit_m
    np.testing.assert_allclose(back.rotations, m.rotations, atol=1e-6)
    np.testing.assert_allclose(back.translations, m.translations, atol=1e-6)
    assert back.fps == m.fps
    assert [p.name for p in path.parent.iterdir()] == ["copy.bvh"]


def _bandai_files(bandai_dir: Path) -> list[Path]:
    files = sorted(bandai_dir.glob("*.bvh"))
    assert len(files) == 46
    return files


def test_every_shared_file_loads_with_plausible_unit_and_axis(mocap_dir: Path,
                                                             bandai_dir: Path) -> None:
    for path in _bandai_files(bandai_dir):
        m = read_bvh(path)
        assert m.skeleton.n_joints == 22 and m.skeleton.names[:2] == ("joint_Root", "Hips")
        assert all(len(c) == 6 for c in m.skeleton.channel_layout)
        assert m.fps == 30.0
        assert m.skeleton.unit_m == UNIT_CANDIDATES["cm"] and m.skeleton.up_axis == "Y"
        assert m.name == str(path)
    for path in sorted((mocap_dir / "cmu_131").glob("*.bvh")):
        m = read_bvh(path)
        assert m.skeleton.n_joints == 31 and m.fps == 120.0 and m.skeleton.up_axis == "Y"
        # CMU lengths are in the ASF unit (1/0.45 inch): a ~1.7 m subject is ~30 units.
        assert m.skeleton.unit_m == pytest.approx(0.0254 / 0.45)


def test_every_shared_file_round_trips_to_1e6(mocap_dir: Path) -> None:
    files = sorted(mocap_dir.glob("*/*.bvh"))
    assert len(files) == 49
    for path in files:
        m = read_bvh(path)
        back = parse_bvh(format_bvh(m), "copy.bvh")
        assert back.skeleton.same_topology(m.skeleton)
        assert back.skeleton.channel_layout == m.skeleton.channel_layout
        assert (back.skeleton.unit_m, back.skeleton.up_axis) == (m.skeleton.unit_m,
                                                                m.skeleton.up_axis)
        assert abs(back.fps - m.fps) < 1e-6
        np.testing.assert_allclose(back.skeleton.offsets, m.skeleton.offsets, atol=1e-6)
        np.testing.assert_allclose(back.rotations, m.rotations, atol=1e-6, err_msg=str(path))
        np.testing.assert_allclose(back.translations, m.translations, atol=1e-6,
                                   err_msg=str(path))


def test_overrides_win_over_guesses() -> None:
    m = parse_bvh(sample_text(), "s.bvh", unit_m=0.5, up_axis="Z")
    assert (m.skeleton.unit_m, m.skeleton.up_axis) == (0.5, "Z")


def _stick_figure(up: str, height: float) -> str:
    """A builtin-named standing skeleton of a given head-over-feet height."""
    axis = 1 if up == "Y" else 2

    def off(v: float) -> str:
        vec = [0.0, 0.0, 0.0]
        vec[axis] = v
        return " ".join(str(x) for x in vec)

    leg = height * 0.5
    lines = ["HIERARCHY", "ROOT Hips", "{", f"OFFSET {off(leg)}",
             "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"]
    lines += ["JOINT Head", "{", f"OFFSET {off(leg)}", "CHANNELS 3 Zrotation Xrotation "
              "Yrotation", "}"]
    for side in ("Left", "Right"):
        lines += [f"JOINT {side}Foot", "{", f"OFFSET {off(-leg)}",
                  "CHANNELS 3 Zrotation Xrotation Yrotation", "}"]
    lines += ["}", "MOTION", "Frames: 1", "Frame Time: 0.01",
              " ".join(["0"] * 15)]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(("up", "height", "unit"), [
    ("Y", 160.0, "cm"), ("Y", 1.6, "m"), ("Z", 63.0, "inch"), ("Z", 1650.0, "mm"),
    ("Z", 1.55, "m"), ("Y", 29.0, "cmu"),
])
def test_unit_and_up_axis_guess(up: str, height: float, unit: str) -> None:
    m = parse_bvh(_stick_figure(up, height), "fig.bvh")
    assert m.skeleton.up_axis == up
    assert m.skeleton.unit_m == UNIT_CANDIDATES[unit]


def test_unit_is_measured_along_a_given_up_axis() -> None:
    m = parse_bvh(_stick_figure("Z", 170.0), "fig.bvh", up_axis="Z")
    assert (m.skeleton.up_axis, m.skeleton.unit_m) == ("Z", 0.01)
    m = parse_bvh(_stick_figure("Z", 170.0), "fig.bvh", unit_m=0.5)
    assert (m.skeleton.up_axis, m.skeleton.unit_m) == ("Z", 0.5)


def _case(lines: list[str]) -> str:
    return "\n".join(lines) + "\n"


def _with_frames(frames: list[str], n: int | None = None) -> str:
    header = list(HEADER)
    if n is not None:
        header[25] = f"Frames: {n}"
    return _case(header + frames)


BAD_CASES = {
    "truncated_in_hierarchy": (_case(HEADER[:12]), 12, "truncated"),
    "truncated_last_frame": (_with_frames(FRAMES[:2] + [FRAMES[2][:20]]),
                             FIRST_FRAME_LINE + 2, "expected 15 (the file looks truncated)"),
    "truncated_missing_frames": (_with_frames(FRAMES[:2]), FIRST_FRAME_LINE + 1,
                                 "2 of the 3 frames"),
    "too_few_values": (_with_frames([FRAMES[0], FRAMES[1].rsplit(" ", 1)[0], FRAMES[2]]),
                       FIRST_FRAME_LINE + 1, "frame 1 has 14 values, expected 15"),
    "too_many_values": (_with_frames([FRAMES[0] + " 9", FRAMES[1], FRAMES[2]]),
                        FIRST_FRAME_LINE, "frame 0 has 16 values, expected 15"),
    "nan": (_with_frames([FRAMES[0], FRAMES[1], FRAMES[2].replace("100", "nan", 1)]),
            FIRST_FRAME_LINE + 2, "'nan' is not finite"),
    "inf": (_with_frames([FRAMES[0], FRAMES[1].replace("-20", "-inf", 1), FRAMES[2]]),
            FIRST_FRAME_LINE + 1, "'-inf' is not finite"),
    "non_numeric": (_with_frames([FRAMES[0].replace("20", "2O", 1), FRAMES[1], FRAMES[2]]),
                    FIRST_FRAME_LINE, "'2O' is not a number"),
    "unknown_channel": (_case(HEADER[:8] + ["\t\tCHANNELS 3 Xrot Yrotation Zrotation"]
                              + HEADER[9:] + FRAMES), 9, "unknown channel 'Xrot'"),
    "missing_motion": (_case(HEADER[:24]), 24, "no MOTION section"),
    "frames_count_too_small": (_with_frames(FRAMES, n=2), 26,
                               "'Frames: 2' disagrees with the data: 3 frame lines"),
    "frames_count_too_large": (_with_frames(FRAMES, n=5), FIRST_FRAME_LINE + 2,
                               "3 of the 5 frames"),
    "bad_offset": (_case(HEADER[:7] + ["\t\tOFFSET 0 ten 0"] + HEADER[8:] + FRAMES), 8,
                   "'ten' is not a number"),
    "zero_frames": (_case(HEADER[:25] + ["Frames: 0"] + HEADER[26:]), 26,
                    "not a positive integer"),
    "bad_frame_time": (_case(HEADER[:26] + ["Frame Time: 0"] + FRAMES), 27,
                       "not a positive number"),
    "no_frame_time": (_case(HEADER[:26] + FRAMES), 27, "expected 'Frame Time"),
    "unclosed_joint_at_motion": (_case(HEADER[:23] + HEADER[24:] + FRAMES), 24,
                                 "MOTION reached while joint 'Hips' is still open"),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_input_names_file_and_line(case: str, tmp_path: Path) -> None:
    text, line, fragment = BAD_CASES[case]
    path = tmp_path / f"{case}.bvh"
    path.write_text(text)
    with pytest.raises(MotionFormatError) as info:
        read_bvh(path)
    err = info.value
    assert err.path == str(path)
    assert err.line == line, str(err)
    assert fragment in str(err)
    assert str(err).startswith(f"{path}:{line}: ")
    assert "\n" not in str(err)


def test_missing_file_is_a_motion_format_error(tmp_path: Path) -> None:
    with pytest.raises(MotionFormatError, match="no such file"):
        read_bvh(tmp_path / "absent.bvh")


def test_failed_write_leaves_no_file(tmp_path: Path) -> None:
    m = parse_bvh(sample_text(), "s.bvh")
    broken = Motion(m.skeleton, m.rotations, m.translations, m.fps, m.name)
    object.__setattr__(broken, "rotations", m.rotations[:, :2])
    with pytest.raises(Exception):  # noqa: B017 - any failure must leave no file
        write_bvh(broken, tmp_path / "x.bvh")
    assert list(tmp_path.iterdir()) == []


ORDERS = ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"]


def _two_joint_text(orders: tuple[str, str], angles: np.ndarray) -> str:
    layout = [" ".join(f"{a}rotation" for a in o) for o in orders]
    lines = ["HIERARCHY", "ROOT A", "{", "OFFSET 0 0 0",
             f"CHANNELS 6 Xposition Yposition Zposition {layout[0]}",
             "JOINT B", "{", "OFFSET 0 1 0", f"CHANNELS 3 {layout[1]}",
             "End Site", "{", "OFFSET 0 1 0", "}", "}", "}", "MOTION",
             f"Frames: {len(angles)}", "Frame Time: 0.01"]
    lines += [" ".join(["0.1", "0.2", "0.3"] + [repr(float(v)) for v in row])
              for row in angles]
    return "\n".join(lines) + "\n"


@settings(max_examples=60, deadline=None)
@given(orders=st.tuples(st.sampled_from(ORDERS), st.sampled_from(ORDERS)),
       angles=st.lists(st.lists(st.floats(-360.0, 360.0), min_size=6, max_size=6),
                       min_size=1, max_size=4))
def test_any_rotation_order_round_trips(orders: tuple[str, str],
                                        angles: list[list[float]]) -> None:
    a = np.array(angles)
    m = parse_bvh(_two_joint_text(orders, a), "h.bvh", unit_m=1.0)
    np.testing.assert_allclose(m.rotations[:, 0], euler_to_matrix(a[:, :3], orders[0]),
                               atol=1e-12)
    np.testing.assert_allclose(m.rotations[:, 1], euler_to_matrix(a[:, 3:], orders[1]),
                               atol=1e-12)
    back = parse_bvh(format_bvh(m), "h2.bvh", unit_m=1.0)
    np.testing.assert_allclose(back.rotations, m.rotations, atol=1e-6)
    np.testing.assert_allclose(back.translations, m.translations, atol=1e-6)


def test_format_is_plain_bvh() -> None:
    text = format_bvh(parse_bvh(sample_text(), "s.bvh"))
    lines = text.splitlines()
    assert lines[0] == "HIERARCHY" and lines[1] == "ROOT Hips"
    assert "MOTION" in lines and "Frames: 3" in lines and "Frame Time: 0.04" in lines
    assert len(lines[-1].split()) == 15
    json.dumps(text)


def test_partial_channel_layouts_round_trip() -> None:
    text = "\n".join([
        "HIERARCHY", "ROOT R", "{", "OFFSET 0 0 0", "CHANNELS 3 Xposition Yposition Zposition",
        "JOINT K", "{", "OFFSET 0 1 0", "CHANNELS 1 Xrotation",
        "JOINT N", "{", "OFFSET 0 1 0", "CHANNELS 0", "}", "}", "}",
        "MOTION", "Frames: 2", "Frame Time: 0.01", "1 2 3 30", "4 5 6 -45", ""])
    m = parse_bvh(text, "p.bvh", unit_m=1.0)
    assert m.skeleton.rotation_orders == ("XYZ", "XYZ", "XYZ")
    np.testing.assert_allclose(m.rotations[:, 0], np.tile(np.eye(3), (2, 1, 1)))
    np.testing.assert_allclose(m.rotations[1, 1], euler_to_matrix([-45.0, 0, 0], "XYZ"))
    np.testing.assert_allclose(m.translations[:, 0], [[1, 2, 3], [4, 5, 6]])
    back = parse_bvh(format_bvh(m), "q.bvh", unit_m=1.0)
    assert back.skeleton.channel_layout == (("Xposition", "Yposition", "Zposition"),
                                            ("Xrotation",), ())
    np.testing.assert_allclose(back.rotations, m.rotations, atol=1e-9)
