"""Reading the user's clips: ``--skeleton-map``, ``--strict``, folders with bad clips.

:func:`read_clip` reads one BVH file and gives its skeleton the roles of a skeleton map
file. :func:`screen_clips` reads many and keeps going past the ones it cannot use
(unreadable, roles not found, another skeleton than the others, no complete gait cycle),
recording each with the reason; the commands list them in their summary and JSON and
exit with status 2 only when nothing usable remains or ``--strict`` is given.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

__all__ = ["ScreenedClips", "add_clip_options", "print_skipped", "read_clip", "screen_clips",
           "skipped_lines", "usable_fit_clips"]


def add_clip_options(parser: argparse.ArgumentParser, *, many: bool = True) -> None:
    """Add ``--skeleton-map`` (and, for commands on many clips, ``--strict``)."""
    parser.add_argument("--skeleton-map", metavar="MAP.toml",
                        help="TOML file naming the joint of each role ([roles] l_hip = "
                        "\"JOINT\" ...) for skeletons whose names and shape say too little")
    if many:
        parser.add_argument("--strict", action="store_true",
                            help="stop (exit 2) at the first clip that cannot be used, "
                            "instead of skipping it")


def read_clip(path: str | Path, skeleton_map: str | None = None) -> Any:
    """One BVH clip, its skeleton carrying the map file's roles (when given).

    Feet that end in an End Site get a toe joint there
    (:func:`fpca_robot.motion.roles_ends.with_toe_joints`).
    """
    from fpca_robot.motion.bvh import read_bvh
    from fpca_robot.motion.roles_ends import with_toe_joints
    from fpca_robot.motion.roles_map import apply_skeleton_map, read_skeleton_map

    motion = read_bvh(path)
    if skeleton_map:
        motion = apply_skeleton_map(motion, read_skeleton_map(skeleton_map), skeleton_map)
    return with_toe_joints(motion)


@dataclass
class ScreenedClips:
    """The clips that can be used and those that cannot.

    Attributes:
        usable: ``(path, motion, extra)`` per usable clip, in input order (``extra`` is
            what the ``check`` returned, e.g. the clip's cycles).
        skipped: ``{"clip": path, "reason": text}`` per clip left out.
    """

    usable: list[tuple[Path, Any, Any]] = field(default_factory=list)
    skipped: list[dict[str, str]] = field(default_factory=list)


def screen_clips(paths: Sequence[Path], *, skeleton_map: str | None = None,
                 check: Callable[[Any], Any] | None = None, same_skeleton: bool = False,
                 strict: bool = False, error: Callable[[str], Exception],
                 progress: str = "reading clips") -> ScreenedClips:
    """Read clips, keeping those that can be used.

    Args:
        paths: the BVH files.
        skeleton_map: a skeleton map file applied to every clip.
        check: called on each motion; its result is kept, and a project error it raises
            (say, no complete gait cycle) leaves the clip out with that message.
        same_skeleton: leave out clips whose skeleton (joint names and parents) differs
            from the first usable clip's.
        strict: raise at the first clip that cannot be used.
        error: makes the exception raised (with ``strict``, or when nothing is usable).
        progress: label of the progress bar (shown for two clips or more).

    Raises:
        The ``error`` exception: with ``strict``, naming the first bad clip and why; or
        when no clip is usable, listing every clip and why.
    """
    from tqdm import tqdm

    from fpca_robot.errors import FpcaRobotError
    from fpca_robot.motion.roles import detect_roles

    out = ScreenedClips()
    first: Any = None
    last: Exception | None = None
    with tqdm(list(paths), desc=progress, unit="clip", file=sys.stderr,
              disable=len(paths) < 2) as bar:
        for path in bar:
            try:
                motion = read_clip(path, skeleton_map)
                if first is not None and same_skeleton \
                        and not motion.skeleton.same_topology(first.skeleton):
                    ours, theirs = set(first.skeleton.names), set(motion.skeleton.names)
                    diff = ", ".join(sorted(theirs ^ ours)[:4]) or "same names, other parents"
                    raise _SkipError(f"another skeleton than {Path(first.name).name}'s "
                                     f"({motion.skeleton.n_joints} joints vs "
                                     f"{first.skeleton.n_joints}; not in both: {diff})")
                detect_roles(motion.skeleton, str(path), motion)
                extra = check(motion) if check is not None else None
            except FileNotFoundError as exc:
                reason, last = "no such file", exc
            except (FpcaRobotError, _SkipError) as exc:
                reason, last = str(exc), exc
            else:
                out.usable.append((Path(path), motion, extra))
                first = first if first is not None else motion
                continue
            if reason.startswith(f"{path}: "):
                reason = reason[len(str(path)) + 2:]
            elif reason.startswith(f"{path}:"):  # a line number follows
                reason = "line " + reason[len(str(path)) + 1:]
            if strict:
                raise error(f"{path}: {reason} (--strict: stopping at the first clip that "
                            "cannot be used)")
            out.skipped.append({"clip": str(path), "reason": reason})
    if not out.usable:
        if len(out.skipped) == 1 and last is not None and not isinstance(last, _SkipError):
            raise last  # one clip: its own error, as reading it alone would give
        shown = "; ".join(f"{Path(s['clip']).name}: {s['reason']}" for s in out.skipped[:5])
        more = f"; and {len(out.skipped) - 5} more" if len(out.skipped) > 5 else ""
        raise error(f"no usable clip among {len(out.skipped)}: {shown}{more}")
    return out


class _SkipError(Exception):
    """A clip left out for a reason found here (another skeleton)."""


def skipped_lines(skipped: list[dict[str, str]]) -> list[str]:
    """Human-readable lines for the skipped clips (none when nothing was skipped)."""
    if not skipped:
        return []
    return [f"skipped {len(skipped)} clip(s):"] + [
        f"  {Path(s['clip']).name}: {s['reason']}" for s in skipped]


def print_skipped(skipped: list[dict[str, str]], stream: TextIO) -> None:
    """Print :func:`skipped_lines` to ``stream``."""
    for line in skipped_lines(skipped):
        print(line, file=stream)


def usable_fit_clips(paths: Sequence[Path], args: argparse.Namespace,
                     ) -> tuple[list[Any], list[dict[str, str]]]:
    """The clips ``fit`` can use, and the skipped ones with the reason.

    A clip is usable when it reads, its roles are found, it has the first usable clip's
    skeleton and enough frames for the basis, and (with ``args.cycles``) at least one
    complete gait cycle, every cycle as long as the basis. ``args`` gives ``n_basis``,
    ``cycles``, ``skeleton_map`` and ``strict``.

    Raises:
        FitError: with ``--strict`` at the first clip it cannot use; or when fewer than two
            usable clips remain (the model needs two examples).
    """
    from fpca_robot.errors import FitError
    from fpca_robot.model.motion_model import check_motions
    from fpca_robot.motion.cycles import extract_cycles

    n_basis = args.n_basis

    def check(motion: Any) -> None:
        check_motions([motion], n_basis)
        if not args.cycles:
            return
        cycles = extract_cycles(motion)
        if not cycles:
            raise FitError("no complete gait cycle found (a cycle needs two touch-downs of "
                           "the left foot with one of the right between them)")
        short = min(cycles, key=lambda c: c.n_frames)
        if short.n_frames < n_basis:
            raise FitError(f"a gait cycle of {short.n_frames} frames, fewer than the "
                           f"{n_basis} basis functions")

    screened = screen_clips(paths, skeleton_map=args.skeleton_map, check=check,
                            same_skeleton=True, strict=args.strict, error=FitError,
                            progress="loading clips")
    motions = [motion for _, motion, _ in screened.usable]
    if len(motions) == 1 and len(paths) > 1:
        shown = "; ".join(f"{Path(s['clip']).name}: {s['reason']}" for s in screened.skipped[:5])
        raise FitError(f"only 1 usable clip of {len(paths)}, the model needs at least 2; "
                       f"skipped {shown}")
    return motions, screened.skipped
