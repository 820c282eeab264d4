"""The MuJoCo model: loading, joint addresses by name, cross-checks, poses and stance height.

The robot's MJCF (``robot.xml``) and the scene that includes it (``scene.xml``: floor,
lights, a tracking camera) ship with this package. Everything here takes names and arrays;
nothing knows about robot configs or servos.

Conventions: joint angles [rad]; positions [m] in the world frame (Z up); quaternions are
``(w, x, y, z)``. The root body is floating (a free joint); its origin is the pelvis.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from sim.errors import ModelMismatchError, SimError

__all__ = [
    "FOOT_GEOMS",
    "SOLE_GEOMS",
    "ROBOT_XML",
    "SCENE_XML",
    "JointAddress",
    "check_actuators",
    "check_model_against_limits",
    "fixed_base_spec",
    "geom_bottom_z",
    "hinge_joint_names",
    "joint_addresses",
    "joint_ranges",
    "load_fixed_base",
    "load_model",
    "load_scene",
    "load_with_stand",
    "pelvis_height_on_floor",
    "qpos_indices",
    "root_joint",
    "set_controls",
    "set_pose",
    "warning_counts",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

ROBOT_XML = Path(__file__).with_name("robot.xml")
"""The OP3-class robot alone."""

SCENE_XML = Path(__file__).with_name("scene.xml")
"""The robot on a floor, with lights and a tracking camera."""

FOOT_GEOMS: tuple[str, str] = ("l_foot", "r_foot")
"""Names of the sole geoms (boxes) of the packaged model: the long box of each foot."""

WIDE_FOOT_GEOMS: tuple[str, str] = ("l_foot_wide", "r_foot_wide")
"""The second, wider and shorter sole box of each foot (MuJoCo Menagerie's OP3 soles)."""

SOLE_GEOMS: tuple[str, ...] = FOOT_GEOMS + WIDE_FOOT_GEOMS
"""Every sole box of the packaged model."""

_JOINT_TYPES = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


@dataclass(frozen=True)
class JointAddress:
    """Where one joint lives in a compiled model.

    Attributes:
        name: joint name.
        joint_id: index into the model's joints.
        qpos_adr: index of its coordinate in ``data.qpos``.
        dof_adr: index of its velocity in ``data.qvel``.
        actuator_id: index of the actuator driving it (named after it, or else the first
            actuator on it), or ``None``.
    """

    name: str
    joint_id: int
    qpos_adr: int
    dof_adr: int
    actuator_id: int | None


def load_model(path: str | Path | None = None) -> mujoco.MjModel:
    """Compile an MJCF file (default: the packaged scene).

    Raises:
        SimError: if the file is missing or does not compile (the message names it).
    """
    target = Path(path) if path is not None else SCENE_XML
    if not target.is_file():
        raise SimError(f"MJCF file {target} not found")
    try:
        return mujoco.MjModel.from_xml_path(str(target))
    except ValueError as exc:
        detail = " ".join(str(exc).split())
        raise SimError(f"{target}: MJCF does not compile: {detail}") from None


def _spec(path: str | Path) -> mujoco.MjSpec:
    target = Path(path)
    if not target.is_file():
        raise SimError(f"MJCF file {target} not found")
    try:
        return mujoco.MjSpec.from_file(str(target))
    except ValueError as exc:
        raise SimError(f"{target}: MJCF does not load: {' '.join(str(exc).split())}") from None


def _compile(spec: mujoco.MjSpec, path: str | Path) -> mujoco.MjModel:
    try:
        return spec.compile()
    except ValueError as exc:
        detail = " ".join(str(exc).split())
        raise SimError(f"{path}: MJCF does not compile: {detail}") from None


def fixed_base_spec(path: str | Path) -> mujoco.MjSpec:
    """An MJCF file as a spec with its free joints removed (the root body fixed in the world).

    Raises:
        SimError: if the file is missing or does not load (the message names it).
    """
    spec = _spec(path)
    for joint in list(spec.joints):
        if joint.type == mujoco.mjtJoint.mjJNT_FREE:
            spec.delete(joint)
    return spec


def load_fixed_base(path: str | Path) -> mujoco.MjModel:
    """Compile an MJCF file with its free joints removed (see :func:`fixed_base_spec`).

    Raises:
        SimError: if the file is missing or does not compile (the message names it).
    """
    return _compile(fixed_base_spec(path), path)


def load_with_stand(path: str | Path, *, torso: str = "torso",
                    stand_body: str = "stand") -> mujoco.MjModel:
    """Compile an MJCF scene with a mocap body ``stand_body`` welded to ``torso``.

    The weld's relative pose is left at zero: whoever places the stand sets it (a robot
    held where it stands). The weld is the model's last equality constraint.

    Raises:
        SimError: if the file is missing, does not compile, or has no body ``torso``.
    """
    spec = _spec(path)
    if spec.body(torso) is None:
        raise SimError(f"{path}: no body {torso!r} to weld a stand to")
    spec.worldbody.add_body(name=stand_body, mocap=True)
    spec.add_equality(type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                      name1=torso, name2=stand_body, name=f"{stand_body}_weld")
    return _compile(spec, path)


def load_scene(path: str | Path | None = None) -> mujoco.MjModel:
    """The packaged scene (robot, floor, lights, camera), or the scene at ``path``."""
    return load_model(SCENE_XML if path is None else path)


def hinge_joint_names(model: mujoco.MjModel) -> tuple[str, ...]:
    """Names of the model's hinge and slide joints (free and ball joints left out)."""
    return tuple(model.joint(j).name for j in range(model.njnt)
                 if int(model.jnt_type[j]) in _JOINT_TYPES)


def root_joint(model: mujoco.MjModel) -> JointAddress | None:
    """The first free joint (the floating root), or ``None`` for a fixed-base model."""
    for j in range(model.njnt):
        if int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE):
            return JointAddress(model.joint(j).name, j, int(model.jnt_qposadr[j]),
                                int(model.jnt_dofadr[j]), None)
    return None


def _actuator_for(model: mujoco.MjModel, joint_id: int, name: str) -> int | None:
    first = None
    for a in range(model.nu):
        if (int(model.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT)
                and model.actuator_trnid[a, 0] == joint_id):
            if model.actuator(a).name == name:
                return a
            first = a if first is None else first
    return first


def joint_addresses(model: mujoco.MjModel,
                    names: Sequence[str] | None = None) -> dict[str, JointAddress]:
    """``{name: JointAddress}`` for ``names`` (default: every hinge/slide joint), in order.

    Raises:
        ModelMismatchError: naming the joints the model does not have.
    """
    wanted = list(hinge_joint_names(model) if names is None else names)
    out: dict[str, JointAddress] = {}
    missing = []
    for name in wanted:
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if j < 0:
            missing.append(name)
            continue
        out[name] = JointAddress(name, j, int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j]),
                                 _actuator_for(model, j, name))
    if missing:
        raise ModelMismatchError(f"joints not in the model: {', '.join(missing)}; model "
                                 f"joints: {', '.join(hinge_joint_names(model))}")
    return out


def qpos_indices(model: mujoco.MjModel, names: Sequence[str]) -> IntArray:
    """``data.qpos`` index of each joint in ``names``, shape (J,)."""
    return np.array([a.qpos_adr for a in joint_addresses(model, names).values()],
                    dtype=np.int64)


def joint_ranges(model: mujoco.MjModel, names: Sequence[str]) -> tuple[FloatArray, FloatArray]:
    """``(lower, upper)`` joint ranges [rad] of ``names``, each shape (J,).

    An unlimited joint reports ``(-inf, inf)``.
    """
    ids = [a.joint_id for a in joint_addresses(model, names).values()]
    lo = np.array([model.jnt_range[j, 0] if model.jnt_limited[j] else -np.inf for j in ids])
    hi = np.array([model.jnt_range[j, 1] if model.jnt_limited[j] else np.inf for j in ids])
    return lo.astype(np.float64), hi.astype(np.float64)


def check_model_against_limits(model: mujoco.MjModel, joint_names: Sequence[str],
                               lower: ArrayLike, upper: ArrayLike, *, atol: float = 1e-6,
                               axes: ArrayLike | None = None, label: str = "MJCF") -> None:
    """Check that the model's joints and ranges are exactly the expected ones.

    Args:
        model: a compiled model.
        joint_names: the expected hinge joints, shape (J,).
        lower: expected lower limits [rad], shape (J,).
        upper: expected upper limits [rad], shape (J,).
        atol: tolerance on each range bound [rad].
        axes: optional expected joint axes in the parent frame, shape (J, 3); compared
            after normalisation.
        label: how the message names the model (e.g. its file).

    Raises:
        ModelMismatchError: one line listing joints missing from the model, extra hinge
            joints in it, joints without a range, and ranges (or axes) that differ.
    """
    names = list(joint_names)
    lo = np.asarray(lower, dtype=np.float64).reshape(-1)
    hi = np.asarray(upper, dtype=np.float64).reshape(-1)
    if lo.shape != (len(names),) or hi.shape != (len(names),):
        raise ValueError(f"lower {lo.shape} and upper {hi.shape} must have shape "
                         f"({len(names)},), one bound per joint name")
    model_names = hinge_joint_names(model)
    problems = []
    missing = [n for n in names if n not in model_names]
    extra = [n for n in model_names if n not in names]
    if missing:
        problems.append(f"joints missing from the model: {', '.join(missing)}")
    if extra:
        problems.append(f"extra joints in the model: {', '.join(extra)}")
    present = [i for i, n in enumerate(names) if n in model_names]
    if present:
        sub = [names[i] for i in present]
        mlo, mhi = joint_ranges(model, sub)
        for k, i in enumerate(present):
            if not np.isfinite(mlo[k]):
                problems.append(f"joint {names[i]} has no range in the model (expected "
                                f"[{lo[i]:.4g}, {hi[i]:.4g}])")
            elif abs(mlo[k] - lo[i]) > atol or abs(mhi[k] - hi[i]) > atol:
                problems.append(f"joint {names[i]} range [{mlo[k]:.4g}, {mhi[k]:.4g}] in the "
                                f"model, expected [{lo[i]:.4g}, {hi[i]:.4g}]")
        if axes is not None:
            want = np.asarray(axes, dtype=np.float64).reshape(len(names), 3)
            addr = joint_addresses(model, sub)
            for k, i in enumerate(present):
                got = model.jnt_axis[addr[sub[k]].joint_id]
                w = want[i] / np.linalg.norm(want[i])
                if not np.allclose(got, w, atol=1e-6):
                    problems.append(f"joint {names[i]} axis {np.round(got, 4).tolist()} in "
                                    f"the model, expected {np.round(w, 4).tolist()}")
    if problems:
        raise ModelMismatchError(f"{label} does not match the robot config: "
                                 + "; ".join(problems))


def check_actuators(model: mujoco.MjModel, joint_names: Sequence[str],
                    label: str = "MJCF") -> None:
    """Check that every joint has an actuator named after it that drives it.

    Raises:
        ModelMismatchError: naming the joints without one.
    """
    bad = [a.name for a in joint_addresses(model, joint_names).values()
           if a.actuator_id is None or model.actuator(a.actuator_id).name != a.name]
    if bad:
        raise ModelMismatchError(f"{label}: no actuator named after joint(s) "
                                 f"{', '.join(bad)}")


def set_pose(model: mujoco.MjModel, data: mujoco.MjData,
             joint_angles: Mapping[str, float] | None = None, *,
             root_pos: ArrayLike | None = None, root_quat: ArrayLike | None = None,
             zero_velocity: bool = True, forward: bool = True) -> None:
    """Set joint angles by name and the floating root's pose, then run forward kinematics.

    Args:
        model: the compiled model.
        data: its data, modified in place.
        joint_angles: ``{joint name: angle [rad]}``; joints not named keep their value.
        root_pos: pelvis position [m], shape (3,).
        root_quat: pelvis orientation ``(w, x, y, z)``, shape (4,); normalised here.
        zero_velocity: also zero every velocity.
        forward: call ``mj_forward`` afterwards (positions, contacts, sensors).

    Raises:
        ModelMismatchError: for a joint name the model lacks.
        SimError: for a root pose on a model without a free joint, or non-finite values.
    """
    if joint_angles:
        addr = joint_addresses(model, list(joint_angles))
        for name, q in joint_angles.items():
            if not math.isfinite(float(q)):
                raise SimError(f"joint {name}: angle {q!r} is not finite")
            data.qpos[addr[name].qpos_adr] = float(q)
    if root_pos is not None or root_quat is not None:
        root = root_joint(model)
        if root is None:
            raise SimError("the model has no free joint; cannot set the root pose")
        if root_pos is not None:
            pos = np.asarray(root_pos, dtype=np.float64).reshape(3)
            if not np.all(np.isfinite(pos)):
                raise SimError(f"root position {pos.tolist()} is not finite")
            data.qpos[root.qpos_adr:root.qpos_adr + 3] = pos
        if root_quat is not None:
            quat = np.asarray(root_quat, dtype=np.float64).reshape(4)
            norm = float(np.linalg.norm(quat))
            if not (np.all(np.isfinite(quat)) and norm > 1e-9):
                raise SimError(f"root quaternion {quat.tolist()} is not a rotation")
            data.qpos[root.qpos_adr + 3:root.qpos_adr + 7] = quat / norm
    if zero_velocity:
        data.qvel[:] = 0.0
    if forward:
        mujoco.mj_forward(model, data)


def set_controls(model: mujoco.MjModel, data: mujoco.MjData,
                 joint_angles: Mapping[str, float]) -> None:
    """Set the position actuators' targets [rad] by joint name.

    Raises:
        ModelMismatchError: for a joint the model lacks or that has no actuator.
    """
    addr = joint_addresses(model, list(joint_angles))
    for name, q in joint_angles.items():
        a = addr[name].actuator_id
        if a is None:
            raise ModelMismatchError(f"joint {name} has no actuator in the model")
        data.ctrl[a] = float(q)


def geom_bottom_z(model: mujoco.MjModel, data: mujoco.MjData, geom: str | int) -> float:
    """Height [m] of the lowest point of a box, capsule, sphere or cylinder geom.

    Needs ``data`` after forward kinematics (``mj_kinematics`` or ``mj_forward``).

    Raises:
        ModelMismatchError: for an unknown geom name; SimError for another geom type.
    """
    g = geom if isinstance(geom, int) else mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM,
                                                              geom)
    if g < 0:
        raise ModelMismatchError(f"geom {geom!r} not in the model")
    centre = data.geom_xpos[g]
    rot = data.geom_xmat[g].reshape(3, 3)
    size = model.geom_size[g]
    kind = int(model.geom_type[g])
    if kind == int(mujoco.mjtGeom.mjGEOM_BOX):
        return float(centre[2] - np.abs(rot[2]) @ size)
    if kind == int(mujoco.mjtGeom.mjGEOM_SPHERE):
        return float(centre[2] - size[0])
    if kind == int(mujoco.mjtGeom.mjGEOM_CAPSULE):
        return float(centre[2] - abs(rot[2, 2]) * size[1] - size[0])
    if kind == int(mujoco.mjtGeom.mjGEOM_CYLINDER):
        radial = math.sqrt(max(0.0, 1.0 - rot[2, 2] ** 2))
        return float(centre[2] - abs(rot[2, 2]) * size[1] - radial * size[0])
    raise SimError(f"geom {model.geom(g).name!r}: type {int(kind)} is not a box, capsule, "
                   "sphere or cylinder")


def pelvis_height_on_floor(model: mujoco.MjModel, joint_angles: Mapping[str, float],
                           root_quat: ArrayLike | None = None,
                           foot_geoms: Sequence[str] = SOLE_GEOMS,
                           floor_z: float = 0.0) -> float:
    """Pelvis height [m] at which the soles rest on a floor at ``floor_z`` in this pose.

    The lowest point of the lowest sole touches the floor; for a symmetric pose (both
    feet at the same height relative to the pelvis) both soles touch.

    Args:
        model: the compiled model (with a free root joint).
        joint_angles: ``{joint name: angle [rad]}``; joints not named are at 0.
        root_quat: pelvis orientation ``(w, x, y, z)``; default upright.
        foot_geoms: the sole geoms.
        floor_z: floor height [m].
    """
    data = mujoco.MjData(model)
    set_pose(model, data, joint_angles, root_pos=(0.0, 0.0, 0.0),
             root_quat=(1.0, 0.0, 0.0, 0.0) if root_quat is None else root_quat,
             forward=False)
    mujoco.mj_kinematics(model, data)
    lowest = min(geom_bottom_z(model, data, g) for g in foot_geoms)
    return float(floor_z - lowest)


def warning_counts(data: mujoco.MjData) -> dict[str, int]:
    """``{warning name: count}`` of every MuJoCo warning raised so far (empty when clean)."""
    out = {}
    for name, w in mujoco.mjtWarning.__members__.items():
        if name == "mjNWARNING":
            continue
        n = int(data.warning[int(w)].number)
        if n:
            out[name] = n
    return out
