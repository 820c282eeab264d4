"""The robot's human-joint map for any skeleton, through the roles.

A robot config maps human joints to robot joints once per naming convention
(``[map.builtin]``, ``[map.bandai]``, ... in ``configs/op3.toml``), by joint name. The roles
(:mod:`fpca_robot.motion.roles`) are the vocabulary those tables share: ``LeftUpLeg`` in
``[map.builtin]`` and ``UpperLeg_L`` in ``[map.bandai]`` are both ``l_hip``. So a skeleton
whose roles match no table still gets the robot's map: one of the robot's tables has every
joint name it uses turned into its role (through that convention's table) and then into
the skeleton's joint for that role.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

from fpca_robot.errors import ConfigError, RetargetError
from fpca_robot.motion.skeletons import CONVENTIONS
from fpca_robot.retarget.calibration import Calibration
from fpca_robot.robot.config import MapEntry, RobotConfig

__all__ = ["map_in_roles", "skeleton_joint_map"]


def map_in_roles(robot: RobotConfig, convention: str) -> dict[str, MapEntry] | None:
    """The robot's ``[map.<convention>]`` with role names for joint names.

    Returns:
        ``{robot joint: MapEntry}`` whose ``source`` / ``relative_to`` are roles, or
        ``None`` when ``convention`` is not a table of ``CONVENTIONS`` or the map names a
        joint that plays no role in it.
    """
    if convention not in CONVENTIONS or convention not in robot.conventions:
        return None
    role_of = {joint: role for role, joint in CONVENTIONS[convention].items()}
    out = {}
    for robot_joint, entry in robot.joint_map(convention).items():
        if entry.source not in role_of or (entry.relative_to is not None
                                           and entry.relative_to not in role_of):
            return None
        rel = None if entry.relative_to is None else role_of[entry.relative_to]
        out[robot_joint] = dataclasses.replace(entry, source=role_of[entry.source],
                                               relative_to=rel)
    return out


def skeleton_joint_map(robot: RobotConfig, calib: Calibration) -> Mapping[str, MapEntry]:
    """The robot's map (``{robot joint: MapEntry}``) in the calibrated skeleton's joints.

    The robot's own table for the skeleton's convention when it has one; otherwise the
    first of its tables (in config order) that is written in roles alone, translated.

    Raises:
        ConfigError: the robot has no table for the convention and none of its tables can
            be read in roles (the message lists its tables).
    """
    if calib.convention in robot.conventions:
        return robot.joint_map(calib.convention)
    for conv in robot.conventions:
        in_roles = map_in_roles(robot, conv)
        if in_roles is None:
            continue
        try:
            return {j: dataclasses.replace(
                e, source=calib.role_name(e.source),
                relative_to=None if e.relative_to is None else calib.role_name(e.relative_to))
                for j, e in in_roles.items()}
        except KeyError as exc:  # pragma: no cover - every role is calibrated
            raise RetargetError(f"role {exc} missing from the calibration") from exc
    where = f" ({robot.source})" if robot.source else ""
    raise ConfigError(f"robot {robot.name}{where}: no joint map for this skeleton (roles "
                      f"found by {calib.convention}); its maps [{', '.join(robot.conventions)}]"
                      " name joints that play no role in their convention; add a "
                      f"[map.{calib.convention}] table naming this skeleton's joints")
