"""Which joint of a skeleton plays which role: from a map file, the names, or the shape.

:func:`detect_roles` is the one detection every part of the project uses (retargeting,
gait cycles, the root from contacts, the model's pelvis). For each role of
:data:`~fpca_robot.motion.skeletons.ROLES` the joint comes from, in this order:

1. a **skeleton map file** (``--skeleton-map``, :mod:`fpca_robot.motion.roles_map`), whose
   roles travel with the skeleton (:attr:`Skeleton.roles`);
2. the **names** (``"pattern"``): case-insensitive, namespaces (``mixamorig:``) and
   prefixes (``Bip01 ``, ``Character1_``) ignored, separators and side markers
   (``Left``/``L``/``l_``/``_L``/``.L``, ``Right``/...) understood, with the usual synonyms
   per role (thigh: UpLeg, UpperLeg, Thigh, Hip; shin: Leg, LowerLeg, Knee, Shin, Calf;
   Foot, Ankle; ToeBase, Toe, Toes; upper arm: Arm, UpperArm, Shoulder; ForeArm, LowerArm,
   Elbow; Hand, Wrist; Neck; Head). Where a limb has several joints of one kind, the
   most specific word wins (UpLeg over Hip, Arm over Shoulder, Ankle over Foot), then a
   joint of non-zero length over a zero-length helper (CMU's ``LHipJoint``), then the one
   nearer the body; a Foot below an Ankle is the toe (SMPL). The centre roles follow from
   the limbs: the pelvis is where the legs branch, the chest where the arms branch, the
   neck the first joint above it (a Neck by name if there is one), the spine the first
   joint above the pelvis; helpers of zero length are skipped;
3. the **shape** (:mod:`fpca_robot.motion.roles_shape`) when the names leave a role open.

The result's ``convention`` is the name of a table of
:data:`~fpca_robot.motion.skeletons.CONVENTIONS` when the roles are exactly that table's
joints (so robot configs keep their per-convention maps), else ``"pattern"``,
``"shape"`` or ``"map"`` (the last source used).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

from fpca_robot.errors import RetargetError
from fpca_robot.motion.kinematics import global_transforms, rest_pose_positions
from fpca_robot.motion.motion import Motion, Skeleton
from fpca_robot.motion.roles_shape import shape_roles, zero_length
from fpca_robot.motion.skeletons import CONVENTIONS, ROLES

__all__ = ["SkeletonRoles", "classify_name", "detect_roles", "name_roles"]

FloatArray = NDArray[np.float64]

_SHAPE_FRAMES = 24

# Limb words: key (lower case, no separators, side or digits) -> (kind, specificity).
_LIMB: dict[str, tuple[str, int]] = {
    "upleg": ("hip", 3), "upperleg": ("hip", 3), "thigh": ("hip", 3), "hip": ("hip", 1),
    "hipjoint": ("hip", 0),
    "leg": ("knee", 2), "lowerleg": ("knee", 3), "knee": ("knee", 3), "shin": ("knee", 3),
    "calf": ("knee", 3),
    "foot": ("ankle", 2), "ankle": ("ankle", 3),
    "toebase": ("toe", 3), "toe": ("toe", 3), "toes": ("toe", 3),
    "clavicle": ("clavicle", 3), "collar": ("clavicle", 3), "collarbone": ("clavicle", 3),
    "arm": ("shoulder", 3), "upperarm": ("shoulder", 3), "shoulder": ("shoulder", 1),
    "forearm": ("elbow", 3), "lowerarm": ("elbow", 3), "elbow": ("elbow", 3),
    "hand": ("wrist", 2), "wrist": ("wrist", 3),
}
_CENTRE: dict[str, str] = {"head": "head", "neck": "neck"}
_SIDES = {"l": "l", "left": "l", "r": "r", "right": "r"}
_NAMESPACE = re.compile(r"^.*[:|]")
_TOKEN = re.compile(r"[A-Z]+(?![a-z])|[A-Z]?[a-z]+|\d+")
_LEG = ("hip", "knee", "ankle", "toe")
_ARM = ("shoulder", "elbow", "wrist")


@dataclass(frozen=True)
class SkeletonRoles:
    """The joint of every role and how it was found.

    Attributes:
        joints: ``{role: joint index}`` for every role of ``ROLES``.
        how: ``{role: "table" | "pattern" | "shape" | "map"}``.
        convention: a table name of ``CONVENTIONS`` when the roles are exactly that
            table's joints, else ``"pattern"``, ``"shape"`` or ``"map"``.
        names: the skeleton's joint names, shape (J,).
    """

    joints: Mapping[str, int]
    how: Mapping[str, str]
    convention: str
    names: tuple[str, ...]

    def index(self, role: str) -> int:
        """Joint index of ``role``."""
        if role not in self.joints:
            raise RetargetError(f"unknown role {role!r}; expected one of {', '.join(ROLES)}")
        return self.joints[role]

    def name(self, role: str) -> str:
        """Joint name of ``role``."""
        return self.names[self.index(role)]

    def table(self) -> dict[str, str]:
        """``{role: joint name}``."""
        return {r: self.names[j] for r, j in self.joints.items()}


def classify_name(name: str) -> tuple[str | None, str | None, int]:
    """What a joint name says: ``(side, kind, specificity)``.

    ``side`` is ``"l"``, ``"r"`` or ``None``; ``kind`` a limb part (``hip``, ``knee``,
    ``ankle``, ``toe``, ``clavicle``, ``shoulder``, ``elbow``, ``wrist``), ``head``,
    ``neck`` or ``None`` when the name matches no synonym; ``specificity`` orders
    synonyms of one kind (higher wins). Leading words that match nothing (``Bip01``,
    ``Character1``) are dropped until the rest matches.
    """
    tokens = [t.lower() for t in _TOKEN.findall(_NAMESPACE.sub("", name))]
    sides = {_SIDES[t] for t in tokens if t in _SIDES}
    words = [t for t in tokens if t not in _SIDES and not t.isdigit()]
    if not sides and len(words) == 1:
        for glued in ("left", "right", "l", "r"):  # "lhand", "RIGHTFOOT"
            rest = words[0][len(glued):]
            if words[0].startswith(glued) and rest in _LIMB:
                sides, words = {_SIDES[glued]}, [rest]
                break
    side = sides.pop() if len(sides) == 1 else None
    for start in range(len(words)):
        key = "".join(words[start:])
        if key in _LIMB and side is not None:
            kind, spec = _LIMB[key]
            return side, kind, spec
        if key in _CENTRE and side is None:
            return None, _CENTRE[key], 3
    return side, None, 0


def _ancestors(skeleton: Skeleton, j: int) -> list[int]:
    out = [j]
    while skeleton.parents[out[-1]] >= 0:
        out.append(int(skeleton.parents[out[-1]]))
    return out


def _lca(skeleton: Skeleton, a: int, b: int) -> int:
    up = set(_ancestors(skeleton, a))
    return next(j for j in _ancestors(skeleton, b) if j in up)


def _between(skeleton: Skeleton, top: int, bottom: int) -> list[int]:
    """Joints strictly below ``top`` down to ``bottom`` (inclusive), parent first."""
    chain = _ancestors(skeleton, bottom)
    return chain[:chain.index(top)][::-1] if top in chain else []


def name_roles(skeleton: Skeleton) -> tuple[dict[str, int], list[str]]:
    """The roles the joint names tell (see the module docstring).

    Returns:
        ``(roles, problems)``: ``{role: joint index}`` for the roles found, and why the
        others are missing (empty when every role was found).
    """
    zero = zero_length(skeleton)
    depth = [len(_ancestors(skeleton, j)) for j in range(skeleton.n_joints)]
    cands: dict[tuple[str | None, str], list[tuple[int, int]]] = {}
    for j, name in enumerate(skeleton.names):
        side, kind, spec = classify_name(name)
        if kind is not None:
            cands.setdefault((side, kind), []).append((j, spec))
    roles: dict[str, int] = {}
    problems: list[str] = []

    def best(side: str | None, kind: str, under: int | None = None) -> int | None:
        found = [(j, s) for j, s in cands.get((side, kind), [])
                 if under is None or under in _ancestors(skeleton, j)[1:]]
        if not found:
            return None
        return min(found, key=lambda c: (-c[1], bool(zero[c[0]]), depth[c[0]]))[0]

    for side in "lr":
        for parts in (_LEG, _ARM):
            prev: int | None = None
            for part in parts:
                found = best(side, part, prev)
                if found is None and part == "toe" and prev is not None:
                    found = best(side, "ankle", prev)  # SMPL: ..._ankle, then ..._foot
                if found is None:
                    problems.append(f"{side}_{part}")
                    break
                roles[f"{side}_{part}"] = found
                prev = found
    if all(f"{s}_hip" in roles for s in "lr"):
        roles["pelvis"] = _lca(skeleton, roles["l_hip"], roles["r_hip"])
    if all(f"{s}_shoulder" in roles for s in "lr"):
        chest = _lca(skeleton, roles["l_shoulder"], roles["r_shoulder"])
        if classify_name(skeleton.names[chest])[1] == "neck" and chest != 0:
            chest = int(skeleton.parents[chest])  # arms hang from the neck (3ds Max Biped)
        roles["chest"] = chest
    if "pelvis" in roles and "chest" in roles:
        if roles["pelvis"] not in _ancestors(skeleton, roles["chest"]):
            problems.append("chest (the arms do not branch above the pelvis)")
            del roles["chest"]
        else:
            below = [j for j in _between(skeleton, roles["pelvis"], roles["chest"])[:-1]
                     if not zero[j]]
            roles["spine"] = below[0] if below else roles["chest"]
            head = best(None, "head", roles["chest"])
            if head is None:
                problems.append("head")
            else:
                roles["head"] = head
                path = [j for j in _between(skeleton, roles["chest"], head) if not zero[j]]
                named = [j for j in path if classify_name(skeleton.names[j])[1] == "neck"]
                roles["neck"] = (named or path or [head])[0]
    missing = [r for r in ROLES if r not in roles and not any(p.startswith(r) for p in problems)]
    return roles, problems + missing


def _table_of(joints: Mapping[str, int], names: tuple[str, ...]) -> str | None:
    for conv, table in CONVENTIONS.items():
        if all(names[joints[r]] == table[r] for r in ROLES):
            return conv
    return None


def _poses(skeleton: Skeleton, motion: Motion | None) -> FloatArray:
    """Joint positions (F, J, 3) for the shape: a few frames of the motion, or the rest."""
    if motion is None or motion.skeleton is not skeleton and \
            not motion.skeleton.same_topology(skeleton):
        return rest_pose_positions(skeleton)[0][None]
    idx = np.unique(np.linspace(0, motion.n_frames - 1,
                                min(motion.n_frames, _SHAPE_FRAMES)).astype(np.int64))
    sub = motion.with_frames(motion.rotations[idx], motion.translations[idx])
    return global_transforms(sub)[1]


def _given(skeleton: Skeleton, name: str) -> dict[str, int]:
    out = {}
    for role, joint in skeleton.roles.items():
        if role not in ROLES or joint not in skeleton.names:
            raise RetargetError(f"{name}: skeleton map role {role} = {joint!r}: expected a "
                                f"role of {', '.join(ROLES)} and a joint of the skeleton")
        out[role] = skeleton.names.index(joint)
    return out


def detect_roles(skeleton: Skeleton, name: str = "skeleton", motion: Motion | None = None,
                 *, use_shape: bool = True) -> SkeletonRoles:
    """The joint of every role (see the module docstring).

    Args:
        skeleton: the skeleton.
        name: how to call it in messages (the BVH path).
        motion: a clip on the skeleton; the shape is read from a few of its frames (else
            from the rest pose, which is folded in some rigs).
        use_shape: fall back to the shape when the names leave roles open.

    Raises:
        RetargetError: neither the map, the names nor the shape give every role; one line
            saying what the names missed and why the shape failed, and how to map them.
    """
    given = _given(skeleton, name)
    how: dict[str, str] = {r: "map" for r in given}
    joints = dict(given)
    if len(joints) < len(ROLES):
        by_name, _ = name_roles(skeleton)
        if set(given) | set(by_name) >= set(ROLES):  # the names, completed by the map
            joints.update({r: j for r, j in by_name.items() if r not in given})
            how.update({r: "pattern" for r in by_name if r not in given})
        else:
            open_roles = [r for r in ROLES if r not in given and r not in by_name]
            shape_problem = ""
            if use_shape:
                try:
                    shaped = shape_roles(skeleton, _poses(skeleton, motion))
                except RetargetError as exc:
                    shape_problem = str(exc)
                else:
                    joints.update({r: j for r, j in shaped.items() if r not in given})
                    how.update({r: "shape" for r in shaped if r not in given})
            if len(joints) < len(ROLES):
                said = (f"the names miss {', '.join(open_roles[:6])}"
                        f"{' and more' if len(open_roles) > 6 else ''}" if by_name
                        else "the names match no role")
                bare = [by_name[f"{side}_ankle"] for side in "lr" if f"{side}_ankle" in by_name
                        and f"{side}_toe" not in by_name
                        and not skeleton.children(by_name[f"{side}_ankle"])]
                if bare:
                    said += (f" ({', '.join(skeleton.names[j] for j in bare)} end in an End "
                             "Site: the toe role needs a joint; with_toe_joints of "
                             "fpca_robot.motion.roles_ends makes one)")
                shape = f"; by shape: {shape_problem}" if shape_problem else ""
                joints_shown = ", ".join(skeleton.names[:10]) + (
                    ", ..." if skeleton.n_joints > 10 else "")
                raise RetargetError(
                    f"{name}: cannot tell the skeleton's roles ({joints_shown}): {said}"
                    f"{shape}. Name the joints in a skeleton map: --skeleton-map map.toml "
                    "with [roles] l_hip = \"JOINT\" ...")
    table = _table_of(joints, skeleton.names)
    if table is not None:
        how = {r: "map" if r in given else "table" for r in ROLES}
        convention = table
    else:
        convention = next((k for k in ("map", "shape", "pattern") if k in how.values()),
                          "pattern")
    ordered = {r: joints[r] for r in ROLES}
    return SkeletonRoles(MappingProxyType(ordered),
                         MappingProxyType({r: how[r] for r in ROLES}), convention,
                         skeleton.names)
