"""The HIERARCHY section of a BVH file: a recursive-descent parser to a :class:`Skeleton`."""

from __future__ import annotations

import numpy as np

from fpca_robot.errors import MotionFormatError
from fpca_robot.motion.motion import Skeleton

__all__ = ["CHANNEL_AXES", "MAX_DEPTH", "MAX_OFFSET", "parse_hierarchy"]

MAX_OFFSET = 1e6
"""Largest bone offset component accepted [file units] (10 km in centimetres, 1,000 km in
metres; larger values are corruption, and would overflow the kinematics)."""

CHANNEL_AXES: dict[str, tuple[str, int]] = {
    f"{a}{kind}": (kind, i) for kind in ("position", "rotation") for i, a in enumerate("XYZ")
}
"""Canonical BVH channel name -> (``"position"`` or ``"rotation"``, axis index)."""

_CANONICAL = {k.lower(): k for k in CHANNEL_AXES}
MAX_DEPTH = 200
"""Deepest joint chain read (human skeletons are under 30 deep; deeper is refused)."""


class _Tokens:
    """Whitespace-separated tokens with their 1-based line numbers."""

    def __init__(self, text: str, name: str, motion_line: int | None):
        lines = text.split("\n")
        self.motion_line = motion_line
        self.items = [(tok, n) for n, line in enumerate(lines, start=1) for tok in line.split()]
        self.pos = 0
        self.name = name
        self.last_line = self.items[-1][1] if self.items else 1
        self.open_joint: str | None = None

    def next(self, what: str) -> tuple[str, int]:
        """The next token, or a truncation error saying what was expected."""
        if self.pos >= len(self.items):
            if self.motion_line is not None and self.open_joint is not None:
                raise MotionFormatError(
                    f"MOTION reached while joint {self.open_joint!r} is still open (a "
                    f"closing '}}' is missing; expected {what})", self.name, self.motion_line)
            raise MotionFormatError(f"the file ends inside the HIERARCHY while expecting "
                                    f"{what} (truncated?)", self.name, self.last_line)
        tok = self.items[self.pos]
        self.pos += 1
        return tok

    def joint_name(self, what: str) -> tuple[str, int]:
        """A joint name: the rest of the keyword's line (names may hold spaces)."""
        first, line = self.next(what)
        parts = [first]
        while (self.pos < len(self.items) and self.items[self.pos][1] == line
               and self.items[self.pos][0] != "{"):
            parts.append(self.items[self.pos][0])
            self.pos += 1
        return " ".join(parts), line

    def expect(self, word: str) -> int:
        tok, line = self.next(repr(word))
        if tok != word:
            raise MotionFormatError(f"expected {word!r}, found {tok!r}", self.name, line)
        return line

    def number(self, what: str, bound: float | None = None) -> float:
        tok, line = self.next(what)
        try:
            value = float(tok)
        except ValueError:
            raise MotionFormatError(f"{what}: {tok!r} is not a number", self.name,
                                    line) from None
        if not np.isfinite(value):
            raise MotionFormatError(f"{what}: {tok!r} is not finite", self.name, line)
        if bound is not None and abs(value) > bound:
            raise MotionFormatError(f"{what}: {tok} is beyond +-{bound:g}; expected a bone "
                                    "offset in the file's length unit (cm, inches or m)",
                                    self.name, line)
        return value

    def offset(self, joint: str) -> list[float]:
        self.expect("OFFSET")
        return [self.number(f"OFFSET {axis} of {joint}", MAX_OFFSET) for axis in "XYZ"]


class _Builder:
    def __init__(self, tokens: _Tokens):
        self.t = tokens
        self.names: list[str] = []
        self.parents: list[int] = []
        self.offsets: list[list[float]] = []
        self.layouts: list[tuple[str, ...]] = []
        self.end_sites: dict[int, list[float]] = {}

    def channels(self, joint: str) -> tuple[str, ...]:
        tok, line = self.t.next(f"CHANNELS of {joint}")
        if tok != "CHANNELS":
            raise MotionFormatError(f"joint {joint!r}: expected CHANNELS after OFFSET, found "
                                    f"{tok!r}", self.t.name, line)
        count, line = self.t.next("the channel count")
        if not (count.isascii() and count.isdigit()) or int(count) > 6:
            raise MotionFormatError(f"joint {joint!r}: channel count {count!r} is not an "
                                    "integer from 0 to 6", self.t.name, line)
        layout = []
        for _ in range(int(count)):
            tok, cline = self.t.next(f"a channel name of {joint}")
            canon = _CANONICAL.get(tok.lower())
            if canon is None:
                raise MotionFormatError(
                    f"joint {joint!r}: unknown channel {tok!r}; expected one of "
                    f"{', '.join(CHANNEL_AXES)}", self.t.name, cline)
            if canon in layout:
                raise MotionFormatError(f"joint {joint!r}: channel {canon} listed twice",
                                        self.t.name, cline)
            layout.append(canon)
        return tuple(layout)

    def joint(self, name: str, line: int, parent: int) -> None:
        if name in self.names:
            raise MotionFormatError(f"joint name {name!r} used twice", self.t.name, line)
        j = len(self.names)
        depth, up = 0, parent
        while up >= 0:
            depth, up = depth + 1, self.parents[up]
        if depth >= MAX_DEPTH:
            raise MotionFormatError(f"joint {name!r} is {depth} joints below the root; a "
                                    f"hierarchy may be at most {MAX_DEPTH} deep", self.t.name,
                                    line)
        self.names.append(name)
        self.parents.append(parent)
        self.t.expect("{")
        self.offsets.append(self.t.offset(name))
        self.layouts.append(self.channels(name))
        while True:
            self.t.open_joint = name
            tok, line = self.t.next(f"JOINT, End Site or '}}' closing {name!r}")
            if tok == "}":
                self.t.open_joint = self.names[parent] if parent >= 0 else None
                return
            if tok == "JOINT":
                child, cline = self.t.joint_name("a joint name")
                self.joint(child, cline, j)
            elif tok == "End":
                self.t.expect("Site")
                if j in self.end_sites:
                    raise MotionFormatError(f"joint {name!r} has two End Sites", self.t.name,
                                            line)
                self.t.expect("{")
                self.end_sites[j] = self.t.offset(f"End Site of {name}")
                self.t.expect("}")
            else:
                raise MotionFormatError(f"inside joint {name!r}: expected JOINT, End Site or "
                                        f"'}}', found {tok!r}", self.t.name, line)


def _orders(layout: tuple[str, ...]) -> tuple[str, str]:
    """(rotation order, position channel order) of a channel layout.

    Rotation axes absent from the layout are appended (their angle is always 0).
    """
    rot = "".join("XYZ"[CHANNEL_AXES[c][1]] for c in layout if CHANNEL_AXES[c][0] == "rotation")
    pos = "".join("XYZ"[CHANNEL_AXES[c][1]] for c in layout if CHANNEL_AXES[c][0] == "position")
    rot += "".join(a for a in "XYZ" if a not in rot)
    return rot, pos


def parse_hierarchy(text: str, name: str, motion_line: int | None = None) -> Skeleton:
    """Parse the HIERARCHY section (the file up to ``MOTION``).

    Args:
        text: the file's text before the MOTION line.
        name: the file name for messages.
        motion_line: line number of the MOTION line, or ``None`` when the file has none.

    Returns:
        The skeleton, with ``unit_m=1`` and ``up_axis="Y"`` (the caller decides those).

    Raises:
        MotionFormatError: naming the line of the first problem.
    """
    tokens = _Tokens(text, name, motion_line)
    tokens.expect("HIERARCHY")
    tok, line = tokens.next("ROOT")
    if tok != "ROOT":
        raise MotionFormatError(f"expected ROOT after HIERARCHY, found {tok!r}", name, line)
    root, line = tokens.joint_name("the root joint's name")
    builder = _Builder(tokens)
    builder.joint(root, line, -1)
    if tokens.pos < len(tokens.items):
        tok, line = tokens.items[tokens.pos]
        if tok == "MOTION":
            problem = ("MOTION shares its line with other text; expected the MOTION "
                       "keyword alone on its line")
        elif tok.upper() == "MOTION":
            problem = f"found {tok!r}; expected the keyword MOTION, in capitals"
        elif tok == "ROOT":
            problem = ("found a second ROOT (only one skeleton per file is supported); "
                       "expected the MOTION line")
        else:
            problem = f"found {tok!r}; expected the MOTION line"
        raise MotionFormatError(f"after the root joint's closing '}}': {problem}", name, line)
    orders = [_orders(layout) for layout in builder.layouts]
    return Skeleton(
        names=tuple(builder.names),
        parents=np.array(builder.parents, dtype=np.int64),
        offsets=np.array(builder.offsets, dtype=np.float64),
        rotation_orders=tuple(o[0] for o in orders),
        position_channels=tuple(o[1] for o in orders),
        channel_layout=tuple(builder.layouts),
        end_sites={j: np.array(v, dtype=np.float64) for j, v in builder.end_sites.items()},
    )
