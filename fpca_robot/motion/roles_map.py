"""Skeleton map files: the user's own ``{role: joint name}`` for skeletons nothing else reads.

A map file is TOML with one table::

    [roles]
    l_hip = "Bone_012"     # the joint at the left hip, whose rotation moves the thigh
    r_hip = "Bone_017"
    # ... any of the roles of fpca_robot.motion.skeletons.ROLES

Roles it names override the detection from names or shape
(:func:`fpca_robot.motion.roles.detect_roles`); roles it leaves out are still detected. The
roles travel with the skeleton (:attr:`fpca_robot.motion.motion.Skeleton.roles`), so every
step that looks roles up (retargeting, cycles, the root, the model) uses them.
"""

from __future__ import annotations

import dataclasses
import os
import sys
from pathlib import Path

from fpca_robot.errors import RetargetError
from fpca_robot.motion.motion import Motion
from fpca_robot.motion.skeletons import ROLES

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["apply_skeleton_map", "read_skeleton_map"]


def read_skeleton_map(path: str | os.PathLike[str]) -> dict[str, str]:
    """The ``[roles]`` table of a skeleton map file.

    Args:
        path: the TOML file.

    Returns:
        ``{role: joint name}``, in the file's order.

    Raises:
        RetargetError: the file cannot be read or parsed, has keys other than ``[roles]``,
            names an unknown role, or gives a joint that is not a non-empty string; the
            message names the file and the key.
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            doc = tomllib.load(fh)
    except OSError as exc:
        raise RetargetError(f"{p}: cannot read the skeleton map: "
                            f"{exc.strerror or exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise RetargetError(f"{p}: not a valid TOML skeleton map: {exc}") from exc
    extra = sorted(set(doc) - {"roles"})
    if extra:
        raise RetargetError(f"{p}: unknown key(s) {', '.join(extra)}; a skeleton map has one "
                            "table, [roles]")
    table = doc.get("roles")
    if not isinstance(table, dict) or not table:
        raise RetargetError(f"{p}: no [roles] table; expected e.g. [roles] l_hip = \"JOINT\"")
    out: dict[str, str] = {}
    for role, joint in table.items():
        if role not in ROLES:
            raise RetargetError(f"{p}: [roles] {role}: unknown role; expected one of "
                                f"{', '.join(ROLES)}")
        if not isinstance(joint, str) or not joint:
            raise RetargetError(f"{p}: [roles] {role} = {joint!r}: expected a joint name "
                                "(a non-empty string)")
        out[role] = joint
    joints = list(out.values())
    dup = sorted({j for j in joints if joints.count(j) > 1})
    if dup:
        roles = [r for r, j in out.items() if j == dup[0]]
        raise RetargetError(f"{p}: [roles] {', '.join(roles)} all name joint {dup[0]!r}; "
                            "each role needs its own joint")
    return out


def apply_skeleton_map(motion: Motion, roles: dict[str, str],
                       source: str | os.PathLike[str] = "skeleton map") -> Motion:
    """The motion on a skeleton carrying ``roles``.

    Args:
        motion: the clip.
        roles: ``{role: joint name}`` (from :func:`read_skeleton_map`).
        source: the map file, for messages.

    Raises:
        RetargetError: a role names a joint the skeleton lacks; the message names the
            file, the role, the joint and the joints that exist.
    """
    names = motion.skeleton.names
    for role, joint in roles.items():
        if joint not in names:
            raise RetargetError(f"{source}: [roles] {role} = {joint!r}: {motion.name} has no "
                                f"such joint; its joints: {', '.join(names)}")
    skeleton = dataclasses.replace(motion.skeleton, roles=dict(roles))
    return Motion(skeleton, motion.rotations, motion.translations, motion.fps, motion.name)
