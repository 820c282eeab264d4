"""BVH motion files: reading (any channel layout) and writing.

The HIERARCHY is parsed token by token with line numbers; the MOTION block is converted in
one call to numpy's C text reader (``numpy.loadtxt``), and only when the result is not the
announced number of finite rows is it searched line by line to name the offending line.
Every problem raises :class:`~fpca_robot.errors.MotionFormatError` with the file and the
1-based line. Any channel order and any subset of the six channels per joint is accepted;
the writer keeps each joint's channel layout, so a file reads back as it was.

Units and up axis are not stored in BVH. :func:`read_bvh` guesses them from the skeleton
(see :mod:`fpca_robot.motion.bvh_guess`) unless the caller says; the guess is recorded on the
skeleton (``unit_m``, ``up_axis``).
"""

from __future__ import annotations

import io
import os
import re
import warnings
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from fpca_robot.errors import MotionFormatError
from fpca_robot.fileio import atomic_write
from fpca_robot.motion.bvh_guess import guess_unit_and_up
from fpca_robot.motion.bvh_hierarchy import CHANNEL_AXES, parse_hierarchy
from fpca_robot.motion.motion import Motion, Skeleton
from fpca_robot.motion.rotations import euler_to_matrix, matrix_to_euler

__all__ = ["MAX_POSITION", "MAX_ROTATION_DEG", "format_bvh", "parse_bvh", "read_bvh",
           "write_bvh"]

MAX_POSITION = 1e7
"""Largest position channel value accepted [file units] (100 km in centimetres)."""
MAX_ROTATION_DEG = 1e6
"""Largest rotation channel value accepted [degrees] (2,778 turns)."""

FloatArray = NDArray[np.float64]

_MOTION_RE = re.compile(rb"^[ \t]*MOTION[ \t\r]*$", re.MULTILINE)
_FPS_SNAP = 1e-4


def _line_of(data: bytes, pos: int) -> int:
    """1-based line number of byte offset ``pos``."""
    return data.count(b"\n", 0, pos) + 1


def _next_line(data: bytes, pos: int) -> tuple[bytes, int, int]:
    """The next non-blank line from ``pos``: (stripped content, its start, the next start)."""
    while pos < len(data):
        end = data.find(b"\n", pos)
        end = len(data) if end < 0 else end
        content = data[pos:end].strip()
        if content:
            return content, pos, end + 1
        pos = end + 1
    return b"", len(data), len(data)


def _header_value(data: bytes, pos: int, pattern: bytes, expected: str,
                  name: str) -> tuple[bytes, int, int]:
    """The value of the header line at ``pos``, which must match ``pattern`` (one group).

    Returns:
        (the value's bytes, the line's number, byte offset of the next line).

    Raises:
        MotionFormatError: the line does not match ("expected ``expected``, found ...").
    """
    content, start, pos = _next_line(data, pos)
    line = _line_of(data, start)
    m = re.fullmatch(pattern, content)
    if not m:
        raise MotionFormatError(f"expected {expected}, found "
                                f"{content.decode(errors='replace')[:40]!r}", name, line)
    return m.group(1), line, pos


def _frames_header(data: bytes, pos: int, name: str) -> tuple[int, float, int, int]:
    """Parse ``Frames:`` and ``Frame Time:`` after MOTION.

    Returns:
        (frame count, fps, byte offset of the frame data, line number of ``Frames:``).
    """
    raw, line, pos = _header_value(data, pos, rb"Frames\s*:?\s*(\S+)",
                                   "'Frames: N' after MOTION", name)
    try:
        n_frames = int(raw)
    except ValueError:
        n_frames = -1
    if n_frames < 1:
        raise MotionFormatError(f"frame count {raw.decode(errors='replace')!r} is not "
                                "a positive integer (a motion needs at least one frame)",
                                name, line)
    raw, ft_line, pos = _header_value(data, pos, rb"Frame\s+Time\s*:?\s*(\S+)",
                                      "'Frame Time: SECONDS' after Frames", name)
    try:
        frame_time = float(raw)
    except ValueError:
        frame_time = float("nan")
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise MotionFormatError(f"frame time {raw.decode(errors='replace')!r} is not a "
                                "positive number of seconds", name, ft_line)
    fps = 1.0 / frame_time
    if abs(fps - round(fps)) < _FPS_SNAP * fps:
        fps = float(round(fps))
    return n_frames, fps, pos, line


def _frame_values(block: bytes, first_line: int, n_frames: int, n_channels: int,
                  frames_line: int, name: str) -> FloatArray:
    """The frame data as an array (T, C), or a MotionFormatError naming the bad line.

    The fast path is one call to numpy's C reader; only when its result is not exactly
    ``n_frames`` rows of ``n_channels`` finite values is the block scanned line by line
    to name the first offending line.
    """
    values: FloatArray | None = None
    if n_frames > 0 and n_channels > 0:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                values = np.loadtxt(io.BytesIO(block), dtype=np.float64, comments=None,
                                    ndmin=2)
        except ValueError:
            values = None
    if (values is not None and values.shape == (n_frames, n_channels)
            and np.isfinite(values).all()):
        return values
    _diagnose(block, first_line, n_frames, n_channels, frames_line, name)
    return np.zeros((n_frames, n_channels))


def _diagnose(block: bytes, first_line: int, n_frames: int, n_channels: int,
              frames_line: int, name: str) -> None:
    """Raise a MotionFormatError for the first problem of a frame block (if any)."""
    tokens = [line.split() for line in block.split(b"\n")]
    counts = np.array([len(t) for t in tokens], dtype=np.int64)
    filled = np.flatnonzero(counts)
    wrong = filled[counts[filled] != n_channels]
    if wrong.size:
        k = int(wrong[0])
        frame = int(np.searchsorted(filled, k))
        last = k == filled[-1] and frame == min(n_frames, filled.size) - 1
        hint = " (the file looks truncated)" if last and counts[k] < n_channels else ""
        raise MotionFormatError(f"frame {frame} has {counts[k]} values, expected "
                                f"{n_channels}{hint}", name, first_line + k)
    if filled.size != n_frames:
        if filled.size < n_frames:
            end_line = first_line + (int(filled[-1]) if filled.size else 0)
            raise MotionFormatError(f"the file ends after {filled.size} of the {n_frames} "
                                    "frames that 'Frames:' announces (truncated?)",
                                    name, end_line)
        raise MotionFormatError(f"'Frames: {n_frames}' disagrees with the data: "
                                f"{filled.size} frame lines follow", name, frames_line)
    if n_frames:
        _raise_bad_value(tokens, filled, first_line, name)


def _raise_bad_value(tokens: list[list[bytes]], filled: NDArray[np.int64], first_line: int,
                     name: str) -> None:
    """Find the first non-numeric or non-finite value and raise naming its line."""
    for frame, k in enumerate(filled):
        for col, tok in enumerate(tokens[int(k)]):
            text = tok.decode(errors="replace")
            try:
                value = float(tok)
            except ValueError:
                raise MotionFormatError(f"frame {frame}, value {col + 1}: {text!r} is not a "
                                        "number", name, first_line + int(k)) from None
            if not np.isfinite(value):
                raise MotionFormatError(f"frame {frame}, value {col + 1}: {text!r} is not "
                                        "finite", name, first_line + int(k))
    raise MotionFormatError("frame data could not be read as numbers", name, first_line)


def _check_ranges(skeleton: Skeleton, values: FloatArray, block: bytes, first_line: int,
                  name: str) -> None:
    """Refuse channel values beyond :data:`MAX_POSITION` or :data:`MAX_ROTATION_DEG`.

    Raises:
        MotionFormatError: naming the line, frame, joint, channel, value and the bound.
    """
    channels = [(joint, ch) for joint, layout in zip(skeleton.names, skeleton.channel_layout,
                                                     strict=True) for ch in layout]
    if not channels:
        return
    bounds = np.array([MAX_ROTATION_DEG if CHANNEL_AXES[ch][0] == "rotation" else MAX_POSITION
                       for _, ch in channels])
    bad = np.abs(values) > bounds
    if not bad.any():
        return
    frame, col = (int(v) for v in np.argwhere(bad)[0])
    joint, channel = channels[col]
    rows = [k for k, line in enumerate(block.split(b"\n")) if line.split()]
    what = "an angle in degrees" if bounds[col] == MAX_ROTATION_DEG else \
        "a position in the file's length unit"
    raise MotionFormatError(f"frame {frame}, joint {joint!r}, channel {channel}: "
                            f"{float(values[frame, col]):g} is beyond +-{bounds[col]:g}; "
                            f"expected {what}", name, first_line + rows[frame])


def _to_motion(skeleton: Skeleton, values: FloatArray, fps: float, name: str) -> Motion:
    """Local rotations and translations from the frame values (T, C)."""
    n_frames, n_joints = values.shape[0], skeleton.n_joints
    padded = np.concatenate([values, np.zeros((n_frames, 1))], axis=1)
    rot_cols = np.full((n_joints, 3), -1, dtype=np.int64)
    pos_j, pos_axis, pos_col = [], [], []
    col = 0
    for j, layout in enumerate(skeleton.channel_layout):
        order = skeleton.rotation_orders[j]
        for ch in layout:
            kind, axis = CHANNEL_AXES[ch]
            if kind == "rotation":
                rot_cols[j, order.index("XYZ"[axis])] = col
            else:
                pos_j.append(j)
                pos_axis.append(axis)
                pos_col.append(col)
            col += 1
    angles = padded[:, rot_cols]
    rotations = np.empty((n_frames, n_joints, 3, 3))
    for order in sorted(set(skeleton.rotation_orders)):
        js = [j for j, o in enumerate(skeleton.rotation_orders) if o == order]
        rotations[:, js] = euler_to_matrix(angles[:, js], order)
    translations = np.repeat(skeleton.offsets[None], n_frames, axis=0)
    if pos_j:
        translations[:, pos_j, pos_axis] = values[:, pos_col]
    return Motion(skeleton, rotations, translations, fps, name)


def parse_bvh(text: str | bytes, name: str = "<bvh>", *, unit_m: float | None = None,
              up_axis: str | None = None) -> Motion:
    """Parse BVH text into a :class:`Motion`.

    Args:
        text: the whole file's content.
        name: the file name used in messages and as the motion's name.
        unit_m: metres per file unit; guessed from the skeleton height when ``None``.
        up_axis: ``"Y"`` or ``"Z"``; guessed from the rest pose when ``None``.

    Raises:
        MotionFormatError: the text is not a valid BVH file; names the line.
    """
    data = text.encode("utf-8") if isinstance(text, str) else bytes(text)
    if up_axis is not None and up_axis not in ("Y", "Z"):
        raise MotionFormatError(f"up axis {up_axis!r}: expected 'Y' or 'Z'", name)
    if unit_m is not None and not (np.isfinite(unit_m) and unit_m > 0):
        raise MotionFormatError(f"unit {unit_m!r} m: expected a positive number", name)
    match = _MOTION_RE.search(data)
    header_end = match.start() if match else len(data)
    skeleton = parse_hierarchy(data[:header_end].decode("utf-8", errors="replace"), name,
                               _line_of(data, header_end) if match else None)
    if match is None:
        raise MotionFormatError("no MOTION section after the HIERARCHY", name,
                                _line_of(data, len(data.rstrip())))
    n_frames, fps, data_start, frames_line = _frames_header(data, match.end(), name)
    n_channels = sum(len(layout) for layout in skeleton.channel_layout)
    values = _frame_values(data[data_start:], _line_of(data, data_start), n_frames,
                           n_channels, frames_line, name)
    _check_ranges(skeleton, values, data[data_start:], _line_of(data, data_start), name)
    motion = _to_motion(skeleton, values, fps, name)
    if unit_m is None or up_axis is None:
        guessed_unit, guessed_up = guess_unit_and_up(motion, up_axis)
        unit_m = guessed_unit if unit_m is None else unit_m
        up_axis = guessed_up
    final = replace(skeleton, unit_m=float(unit_m), up_axis=up_axis)
    return Motion(final, motion.rotations, motion.translations, fps, name)


def read_bvh(path: str | os.PathLike[str], *, unit_m: float | None = None,
             up_axis: str | None = None) -> Motion:
    """Read a BVH file.

    Args:
        path: the file.
        unit_m: metres per file unit (0.01 for centimetres); guessed when ``None`` from the
            skeleton height (a standing human is 1.5-2.0 m).
        up_axis: ``"Y"`` or ``"Z"``; guessed when ``None`` (the axis along which head minus
            feet is largest).

    Raises:
        MotionFormatError: the file is malformed (names the line) or cannot be read.
    """
    p = os.fspath(path)
    try:
        with open(p, "rb") as fh:
            data = fh.read()
    except IsADirectoryError:
        raise MotionFormatError("is a folder, not a BVH file", p) from None
    except FileNotFoundError:
        raise MotionFormatError("no such file", p) from None
    except OSError as exc:
        raise MotionFormatError(f"cannot read: {exc.strerror}", p) from None
    return parse_bvh(data, p, unit_m=unit_m, up_axis=up_axis)


def _fmt(x: float) -> str:
    return f"{x:.9g}"


def _hierarchy_lines(skeleton: Skeleton) -> list[str]:
    out = ["HIERARCHY"]
    children: dict[int, list[int]] = {j: [] for j in range(skeleton.n_joints)}
    for j in range(1, skeleton.n_joints):
        children[int(skeleton.parents[j])].append(j)

    def emit(j: int, depth: int) -> None:
        ind = "\t" * depth
        out.append(f"{ind}{'ROOT' if j == 0 else 'JOINT'} {skeleton.names[j]}")
        out.append(f"{ind}{{")
        out.append(f"{ind}\tOFFSET " + " ".join(_fmt(v) for v in skeleton.offsets[j]))
        layout = skeleton.channel_layout[j]
        out.append(f"{ind}\tCHANNELS {len(layout)}" + "".join(f" {c}" for c in layout))
        for c in children[j]:
            emit(c, depth + 1)
        if j in skeleton.end_sites:
            off = np.asarray(skeleton.end_sites[j], dtype=np.float64)
            out.extend([f"{ind}\tEnd Site", f"{ind}\t{{",
                    f"{ind}\t\tOFFSET " + " ".join(_fmt(v) for v in off), f"{ind}\t}}"])
        out.append(f"{ind}}}")

    emit(0, 0)
    return out


def _frame_matrix(motion: Motion) -> FloatArray:
    """The frame values (T, C) in the skeleton's channel layout."""
    sk = motion.skeleton
    angles = np.empty((motion.n_frames, sk.n_joints, 3))
    for order in sorted(set(sk.rotation_orders)):
        js = [j for j, o in enumerate(sk.rotation_orders) if o == order]
        angles[:, js] = matrix_to_euler(motion.rotations[:, js], order)
    cols = []
    for j, layout in enumerate(sk.channel_layout):
        for ch in layout:
            kind, axis = CHANNEL_AXES[ch]
            if kind == "rotation":
                cols.append(angles[:, j, sk.rotation_orders[j].index("XYZ"[axis])])
            else:
                cols.append(motion.translations[:, j, axis])
    if not cols:
        return np.zeros((motion.n_frames, 0))
    return np.stack(cols, axis=1)


def format_bvh(motion: Motion) -> str:
    """The BVH text of a motion (tabs, LF line ends, 6 decimals in the frame data)."""
    lines = _hierarchy_lines(motion.skeleton)
    lines += ["MOTION", f"Frames: {motion.n_frames}", f"Frame Time: {1.0 / motion.fps:.10g}"]
    values = _frame_matrix(motion)
    row = " ".join(["%.6f"] * values.shape[1])
    lines += [row % tuple(r) for r in values.tolist()]
    return "\n".join(lines) + "\n"


def write_bvh(motion: Motion, path: str | os.PathLike[str]) -> None:
    """Write a motion as a BVH file, atomically (no partial file on failure)."""
    text = format_bvh(motion)
    with atomic_write(path, "w") as fh:
        fh.write(text)
