"""Joint naming conventions: which joint of a skeleton plays which anatomical role.

Each convention maps the roles (``pelvis``, ``spine``, ``chest``, ``neck``, ``head``, and per
side ``hip`` (thigh), ``knee``, ``ankle``, ``toe``, ``shoulder`` (upper arm), ``elbow``,
``wrist``, prefixed ``l_`` or ``r_``) to the joint names of one family of BVH files. The
joint named for a role is the one whose *rotation* moves that segment, and whose
*position* is that anatomical point (``l_hip`` is at the hip and rotates the thigh).

These exact tables are the known namings; any other skeleton's roles come from its names
by pattern, its shape, or a skeleton map file (:func:`fpca_robot.motion.roles.detect_roles`,
which every part of the project uses). :func:`detect_convention` and the ``role_*``
functions here look at the exact tables only.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Final

from fpca_robot.errors import RetargetError
from fpca_robot.motion.motion import Skeleton

__all__ = ["CONVENTIONS", "ROLES", "detect_convention", "role_index", "role_indices",
           "role_name"]

_CENTRE = ("pelvis", "spine", "chest", "neck", "head")
_SIDE = ("hip", "knee", "ankle", "toe", "shoulder", "elbow", "wrist")
ROLES: Final[tuple[str, ...]] = (_CENTRE + tuple(f"l_{r}" for r in _SIDE)
                                 + tuple(f"r_{r}" for r in _SIDE))


def _sided(left: dict[str, str], right: dict[str, str]) -> dict[str, str]:
    return {**{f"l_{k}": v for k, v in left.items()}, **{f"r_{k}": v for k, v in right.items()}}


# The built-in demo skeleton (fpca_robot's generator): metres, Y up, ZXY.
_BUILTIN = {
    "pelvis": "Hips", "spine": "Spine", "chest": "Chest", "neck": "Neck", "head": "Head",
    **_sided(
        {"hip": "LeftUpLeg", "knee": "LeftLeg", "ankle": "LeftFoot", "toe": "LeftToe",
         "shoulder": "LeftArm", "elbow": "LeftForeArm", "wrist": "LeftHand"},
        {"hip": "RightUpLeg", "knee": "RightLeg", "ankle": "RightFoot", "toe": "RightToe",
         "shoulder": "RightArm", "elbow": "RightForeArm", "wrist": "RightHand"}),
}

# Bandai-Namco-Research-Motiondataset (ROOT joint_Root, then Hips; Foo_L / Foo_R).
_BANDAI = {
    "pelvis": "Hips", "spine": "Spine", "chest": "Chest", "neck": "Neck", "head": "Head",
    **_sided(
        {"hip": "UpperLeg_L", "knee": "LowerLeg_L", "ankle": "Foot_L", "toe": "Toes_L",
         "shoulder": "UpperArm_L", "elbow": "LowerArm_L", "wrist": "Hand_L"},
        {"hip": "UpperLeg_R", "knee": "LowerLeg_R", "ankle": "Foot_R", "toe": "Toes_R",
         "shoulder": "UpperArm_R", "elbow": "LowerArm_R", "wrist": "Hand_R"}),
}

# CMU mocap, "3dsMax-friendly" release (LHipJoint, LeftHip, ..., lowerback, Chest, Chest2).
# ``lowerback`` sits at the hips with a zero offset, so the spine role is ``Chest``.
_CMU = {
    "pelvis": "Hips", "spine": "Chest", "chest": "Chest2", "neck": "Neck", "head": "Head",
    **_sided(
        {"hip": "LeftHip", "knee": "LeftKnee", "ankle": "LeftAnkle", "toe": "LeftToe",
         "shoulder": "LeftShoulder", "elbow": "LeftElbow", "wrist": "LeftWrist"},
        {"hip": "RightHip", "knee": "RightKnee", "ankle": "RightAnkle", "toe": "RightToe",
         "shoulder": "RightShoulder", "elbow": "RightElbow", "wrist": "RightWrist"}),
}

CONVENTIONS: Final = MappingProxyType({
    "builtin": MappingProxyType(_BUILTIN),
    "bandai": MappingProxyType(_BANDAI),
    "cmu": MappingProxyType(_CMU),
})
"""``{convention: {role: joint name}}``, tried in this order by :func:`detect_convention`."""


def _missing(skeleton: Skeleton, convention: str) -> list[str]:
    names = set(skeleton.names)
    return [role for role in ROLES if CONVENTIONS[convention][role] not in names]


def detect_convention(skeleton: Skeleton, name: str = "skeleton") -> str:
    """The naming convention whose joints the skeleton has, for every role.

    Args:
        skeleton: the skeleton to identify.
        name: how to call it in an error message (e.g. the BVH path).

    Returns:
        The convention's name, a key of :data:`CONVENTIONS`.

    Raises:
        RetargetError: no convention names every role; the message lists, per convention
            tried, the roles (and joint names) it could not find, and how to add one.
    """
    report = []
    for conv in CONVENTIONS:
        missing = _missing(skeleton, conv)
        if not missing:
            return conv
        shown = ", ".join(f"{r} ({CONVENTIONS[conv][r]})" for r in missing[:6])
        more = f" and {len(missing) - 6} more" if len(missing) > 6 else ""
        report.append(f"{conv}: missing {shown}{more}")
    raise RetargetError(
        f"{name}: unknown skeleton naming (joints: {', '.join(skeleton.names[:8])}"
        f"{', ...' if skeleton.n_joints > 8 else ''}); tried " + "; ".join(report)
        + ". Other namings: fpca_robot.motion.roles.detect_roles (names, shape) or a "
        "skeleton map file (--skeleton-map map.toml)")


def role_name(skeleton: Skeleton, role: str, convention: str | None = None) -> str:
    """The joint name that plays ``role`` in the skeleton.

    Args:
        skeleton: the skeleton.
        role: one of :data:`ROLES`.
        convention: the naming convention; detected when ``None``.

    Raises:
        RetargetError: unknown role, or the skeleton matches no convention.
    """
    if role not in ROLES:
        raise RetargetError(f"unknown role {role!r}; expected one of {', '.join(ROLES)}")
    conv = detect_convention(skeleton) if convention is None else convention
    if conv not in CONVENTIONS:
        raise RetargetError(f"unknown convention {conv!r}; expected one of "
                            f"{', '.join(CONVENTIONS)}")
    joint = CONVENTIONS[conv][role]
    if joint not in skeleton.names:
        raise RetargetError(f"role {role}: joint {joint!r} of convention {conv!r} is not in "
                            "the skeleton")
    return joint


def role_index(skeleton: Skeleton, role: str, convention: str | None = None) -> int:
    """Index of the joint that plays ``role`` (see :func:`role_name`)."""
    return skeleton.names.index(role_name(skeleton, role, convention))


def role_indices(skeleton: Skeleton, convention: str | None = None) -> dict[str, int]:
    """``{role: joint index}`` for every role in :data:`ROLES`."""
    conv = detect_convention(skeleton) if convention is None else convention
    return {role: role_index(skeleton, role, conv) for role in ROLES}
