"""The root's height from the robot's own soles: the lower sole on the floor.

The human's pelvis height, scaled, does not fit the robot's leg poses (different
proportions, a different foot), so the robot's soles would float or sink. Instead the
pelvis height is chosen frame by frame from the robot's kinematics: the lowest corner of
the two sole boxes (the foot bodies' collision boxes in the MJCF) is put at the height
the human's lowest foot point has above its own ground (less a deadband of about 1 cm,
see :func:`ground_clearance`), scaled by the leg-length ratio.
In stance the human's foot is on its ground, so the robot's lower sole touches the floor
(``z = 0``) without penetrating it; in a run's flight phase both human feet are up and
the robot flies as high, scaled; on stairs the lower sole climbs the scaled rise.

The human's *ground clearance* ``h(t)`` is the least, over the ankle and toe joints of
both feet, of the point's height above the lowest height that point reaches in the clip.
A lowest corner is a minimum of smooth functions, so the height is continuous (kinks where
the support changes feet, no jumps).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from fpca_robot.errors import RetargetError
from fpca_robot.motion.kinematics import global_transforms, up_index
from fpca_robot.motion.motion import Motion
from fpca_robot.motion.rotations import quat_to_matrix
from fpca_robot.retarget.calibration import Calibration
from fpca_robot.retarget.ik import RobotLegs
from fpca_robot.retarget.legs import legs_fk

__all__ = ["DEADBAND", "SoleBoxes", "ground_clearance", "root_heights", "sole_boxes",
           "sole_corners"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class SoleBoxes:
    """Each foot's sole boxes, in its foot body's frame.

    A foot may have several overlapping sole boxes (the OP3's soles are two, a long and a
    wide one); ``B`` is their number.

    Attributes:
        centre: ``{"l"|"r": box centres relative to the leg's ankle point [m], shape (B, 3)}``,
            in the foot body's axes.
        rot: ``{"l"|"r": box axes in the foot body, shape (B, 3, 3)}``.
        half: ``{"l"|"r": half sizes [m], shape (B, 3)}``.
        names: ``{"l"|"r": geom names, B of them}``.
    """

    centre: dict[str, FloatArray]
    rot: dict[str, FloatArray]
    half: dict[str, FloatArray]
    names: dict[str, tuple[str, ...]]


SOLE_TOLERANCE = 1e-3
"""Boxes whose sole face lies within this of the lowest one [m] are all sole boxes."""


def sole_boxes(model: mujoco.MjModel, foot_bodies: dict[str, str],
               ankle_local: dict[str, FloatArray]) -> SoleBoxes:
    """Find each foot body's colliding box geoms whose bottom faces form the sole.

    Args:
        model: the robot's fixed-base model.
        foot_bodies: ``{"l"|"r": foot body name}``.
        ankle_local: ``{"l"|"r": ankle point in the foot body's frame [m], shape (3,)}``.

    Raises:
        RetargetError: a foot body has no colliding box geom.
    """
    centre, rot, half, names = {}, {}, {}, {}
    for side, body_name in foot_bodies.items():
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body_name)
        boxes = [g for g in range(model.ngeom)
                 if int(model.geom_bodyid[g]) == body
                 and int(model.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_BOX)
                 and (int(model.geom_contype[g]) or int(model.geom_conaffinity[g]))]
        if not boxes:
            raise RetargetError(f"foot body {body_name!r} has no colliding box geom (the "
                                "sole); the root height needs one")
        mats = []
        for g in boxes:
            r = np.empty(9)
            mujoco.mju_quat2Mat(r, model.geom_quat[g])
            mats.append(r.reshape(3, 3))
        # lowest point of each box along the foot's -Z, from its centre and turned half sizes
        bottom = [float(model.geom_pos[g][2]) - float(np.abs(m[2]) @ model.geom_size[g])
                  for g, m in zip(boxes, mats, strict=True)]
        low = min(bottom)
        keep = [i for i, b in enumerate(bottom) if b <= low + SOLE_TOLERANCE]
        centre[side] = np.array([np.asarray(model.geom_pos[boxes[i]], dtype=np.float64)
                                 - ankle_local[side] for i in keep])
        rot[side] = np.array([mats[i] for i in keep])
        half[side] = np.array([np.asarray(model.geom_size[boxes[i]], dtype=np.float64)
                               for i in keep])
        names[side] = tuple(model.geom(boxes[i]).name or f"geom {boxes[i]}" for i in keep)
    return SoleBoxes(centre, rot, half, names)


_SOLE_SIGNS = np.array([[sx, sy, -1.0] for sx in (1.0, -1.0) for sy in (1.0, -1.0)])


def sole_corners(legs: RobotLegs, soles: SoleBoxes, q: FloatArray) -> FloatArray:
    """Corners of every sole face of both feet in the torso frame [m], shape (T, 4 B, 3).

    The left foot's ``4 B_l`` corners come first, then the right foot's.

    Args:
        legs: the robot's legs.
        soles: the sole boxes.
        q: joint angles [rad], shape (T, J) in config order.
    """
    out = []
    for side in "lr":
        leg = legs.legs[side]
        ankle, rot = legs_fk(leg, q[:, list(leg.columns)])
        signed = _SOLE_SIGNS[None, :, :] * soles.half[side][:, None, :]
        local = (soles.centre[side][:, None, :]
                 + np.einsum("bij,bkj->bki", soles.rot[side], signed)).reshape(-1, 3)
        out.append(ankle[:, None, :] + np.einsum("tab,kb->tka", rot, local))
    return np.concatenate(out, axis=1)


DEADBAND = 0.012
"""Clearance treated as contact, as a fraction of the human's leg length (about 1 cm)."""


def ground_clearance(motion: Motion, calib: Calibration,
                     deadband: float = DEADBAND) -> FloatArray:
    """Height [m] of the human's lowest foot point above its ground, shape (T,).

    Each foot point (ankle and toe joints, both sides) is measured from the lowest height
    it reaches in the clip; the least of these is the raw clearance. The joints are not
    the sole: at heel strike, with the toes up and the heel (which is no joint) down, the
    raw clearance of a walk reaches about 1 cm. So clearances up to ``deadband`` times
    the leg length count as contact (0), and above it the clearance rises from 0 with a
    continuous slope (a quadratic blend over a further half deadband), so a run's flight
    phase keeps most of its height.
    """
    _, pos = global_transforms(motion)
    axis = up_index(motion.skeleton)
    joints = [calib.roles[f"{s}_{r}"] for s in "lr" for r in ("ankle", "toe")]
    heights = pos[:, joints, axis] * motion.skeleton.unit_m
    raw = (heights - heights.min(axis=0)).min(axis=1)
    band = deadband * calib.leg_length_m
    blend = 0.5 * band
    over = np.maximum(raw - band, 0.0)
    out = np.where(over < blend, over * over / (2.0 * blend), over - 0.5 * blend) \
        if blend > 0 else over
    return np.asarray(out, dtype=np.float64)


def root_heights(legs: RobotLegs, soles: SoleBoxes, q: FloatArray, root_quat: FloatArray,
                 clearance: FloatArray) -> FloatArray:
    """Pelvis height [m] per frame putting the lowest sole corner at ``clearance``.

    Args:
        legs: the robot's legs.
        soles: the sole boxes.
        q: joint angles [rad], shape (T, J).
        root_quat: torso orientation ``wxyz``, shape (T, 4).
        clearance: height of the lowest sole corner above the floor [m], shape (T,).

    Returns:
        Heights [m], shape (T,).
    """
    corners = sole_corners(legs, soles, q)
    rot = quat_to_matrix(root_quat)
    z = np.einsum("tb,tkb->tk", rot[:, 2, :], corners)
    return np.asarray(clearance - z.min(axis=1), dtype=np.float64)
