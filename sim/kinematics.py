"""Batch kinematics of a joint trajectory on the MuJoCo model.

A trajectory is joint angles ``q`` (T, J) by name plus, optionally, the floating root's path
(pelvis position and orientation per frame). :func:`trajectory_qpos` turns these into full
``qpos`` rows; :func:`replay` runs forward kinematics on every row with one ``MjData`` and
collects what the checks need: site positions (heels, toes, soles), the whole-body centre
of mass, the corners of the sole boxes and, on request, the geom contacts of each frame.

Conventions: angles [rad], positions [m] in the world frame (Z up), quaternions
``(w, x, y, z)``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from sim.errors import SimError
from sim.model import (
    FOOT_GEOMS,
    SOLE_GEOMS,
    WIDE_FOOT_GEOMS,
    geom_bottom_z,
    joint_addresses,
    root_joint,
)

__all__ = [
    "FEET",
    "FOOT_SITES",
    "FootNames",
    "FrameContacts",
    "Replay",
    "floor_fit_root",
    "replay",
    "trajectory_qpos",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Progress = Callable[[int], None]


@dataclass(frozen=True)
class FootNames:
    """Names of one foot's elements in the model.

    Attributes:
        label: how reports name the foot, e.g. ``"left"``.
        geom: the sole geom (a box whose local -Z face is the sole).
        heel: site at the back of the sole.
        toe: site at the front of the sole.
        sole: site at the centre of the sole.
        wide: a second sole box of the foot (overlapping ``geom``), or ``""``.
    """

    label: str
    geom: str
    heel: str
    toe: str
    sole: str
    wide: str = ""

    @property
    def geoms(self) -> tuple[str, ...]:
        """Every sole box of the foot."""
        return (self.geom, self.wide) if self.wide else (self.geom,)


FEET: tuple[FootNames, FootNames] = (
    FootNames("left", FOOT_GEOMS[0], "l_heel", "l_toe", "l_sole", WIDE_FOOT_GEOMS[0]),
    FootNames("right", FOOT_GEOMS[1], "r_heel", "r_toe", "r_sole", WIDE_FOOT_GEOMS[1]),
)
"""The packaged model's feet."""

FOOT_SITES: tuple[str, ...] = tuple(s for f in FEET for s in (f.heel, f.toe, f.sole))
"""Every foot site of the packaged model."""


@dataclass(frozen=True)
class FrameContacts:
    """Geom contacts of one frame.

    Attributes:
        geoms: geom ids of each contact pair, shape (n, 2).
        dist: signed distance [m] of each pair (negative: penetration), shape (n,).
    """

    geoms: IntArray
    dist: FloatArray


@dataclass(frozen=True)
class Replay:
    """Forward kinematics of every frame of a trajectory.

    Attributes:
        qpos: the model coordinates replayed, shape (T, nq).
        sites: ``{site name: positions [m], shape (T, 3)}``.
        com: whole-body centre of mass [m], shape (T, 3).
        sole_corners: ``{foot geom: corners of its sole face [m], shape (T, 4, 3)}``.
        contacts: per frame, the geom contacts (empty when not requested).
    """

    qpos: FloatArray
    sites: dict[str, FloatArray]
    com: FloatArray
    sole_corners: dict[str, FloatArray]
    contacts: list[FrameContacts] = field(default_factory=list)

    @property
    def n_frames(self) -> int:
        """Number of frames T."""
        return int(self.qpos.shape[0])


def _as_frames(name: str, value: ArrayLike, n: int, width: int) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (n, width):
        raise SimError(f"{name} has shape {arr.shape}, expected ({n}, {width})")
    if not np.all(np.isfinite(arr)):
        row = int(np.argmax(~np.isfinite(arr).all(axis=1)))
        raise SimError(f"{name} has NaN or infinity at frame {row}")
    return arr


def floor_fit_root(model: mujoco.MjModel, q: ArrayLike, joint_names: Sequence[str], *,
                   root_quat: ArrayLike | None = None, foot_geoms: Sequence[str] = SOLE_GEOMS,
                   floor_z: float = 0.0) -> tuple[FloatArray, FloatArray]:
    """A root path for a trajectory without one: above the origin, lowest sole on the floor.

    Each frame's pelvis height puts the lowest point of the lowest sole at ``floor_z``; the
    pelvis stays above the origin horizontally (a treadmill view of the motion), upright
    unless ``root_quat`` is given.

    Args:
        model: the compiled model with a free root joint.
        q: joint angles [rad], shape (T, J).
        joint_names: names of the J columns.
        root_quat: pelvis orientations ``wxyz``, shape (T, 4); default upright.
        foot_geoms: the sole geoms.
        floor_z: floor height [m].

    Returns:
        ``(root_pos (T, 3) [m], root_quat (T, 4) wxyz)``.
    """
    qa = np.asarray(q, dtype=np.float64)
    n = qa.shape[0]
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)) if root_quat is None else \
        _as_frames("root_quat", root_quat, n, 4)
    quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    qpos = trajectory_qpos(model, qa, joint_names, np.zeros((n, 3)), quat)
    data = mujoco.MjData(model)
    geoms = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in foot_geoms]
    pos = np.zeros((n, 3))
    for k in range(n):
        data.qpos[:] = qpos[k]
        mujoco.mj_kinematics(model, data)
        pos[k, 2] = floor_z - min(geom_bottom_z(model, data, g) for g in geoms)
    return pos, quat


def trajectory_qpos(model: mujoco.MjModel, q: ArrayLike, joint_names: Sequence[str],
                    root_pos: ArrayLike | None = None,
                    root_quat: ArrayLike | None = None) -> FloatArray:
    """Full model coordinates for each frame of a trajectory.

    Joints not named keep the model's reference value (``qpos0``).

    Args:
        model: the compiled model.
        q: joint angles [rad], shape (T, J).
        joint_names: model joint of each column, shape (J,).
        root_pos: pelvis positions [m], shape (T, 3); default: the model's initial position.
        root_quat: pelvis orientations ``wxyz``, shape (T, 4), normalised here; default
            the model's initial orientation.

    Returns:
        ``qpos`` rows, shape (T, nq).

    Raises:
        SimError: on shapes that disagree or non-finite values; ModelMismatchError for a
            joint the model lacks.
    """
    qa = np.asarray(q, dtype=np.float64)
    if qa.ndim != 2 or qa.shape[1] != len(joint_names):
        raise SimError(f"q has shape {qa.shape}, expected (T, {len(joint_names)}) for joints "
                       f"{', '.join(joint_names)}")
    n = qa.shape[0]
    qa = _as_frames("q", qa, n, len(joint_names))
    addr = joint_addresses(model, list(joint_names))
    cols = np.array([addr[name].qpos_adr for name in joint_names], dtype=np.int64)
    out = np.tile(model.qpos0, (n, 1))
    out[:, cols] = qa
    if root_pos is not None or root_quat is not None:
        root = root_joint(model)
        if root is None:
            raise SimError("the model has no free joint; cannot apply a root path")
        a = root.qpos_adr
        if root_pos is not None:
            out[:, a:a + 3] = _as_frames("root_pos", root_pos, n, 3)
        if root_quat is not None:
            quat = _as_frames("root_quat", root_quat, n, 4)
            norm = np.linalg.norm(quat, axis=1)
            if np.any(norm < 1e-9):
                raise SimError(f"root_quat at frame {int(np.argmin(norm))} is zero")
            out[:, a + 3:a + 7] = quat / norm[:, None]
    return out


def _box_sole_corners(model: mujoco.MjModel, data: mujoco.MjData, g: int) -> FloatArray:
    size = model.geom_size[g]
    local = np.array([[sx * size[0], sy * size[1], -size[2]]
                      for sx, sy in ((1, 1), (1, -1), (-1, -1), (-1, 1))])
    rot = data.geom_xmat[g].reshape(3, 3)
    return np.asarray(data.geom_xpos[g] + local @ rot.T, dtype=np.float64)


def replay(model: mujoco.MjModel, qpos: ArrayLike, *, sites: Sequence[str] = FOOT_SITES,
           foot_geoms: Sequence[str] = SOLE_GEOMS, contacts: bool = False,
           progress: Progress | None = None) -> Replay:
    """Forward kinematics (``mj_kinematics`` + ``mj_comPos``) of every frame.

    Args:
        model: the compiled model.
        qpos: model coordinates, shape (T, nq) (see :func:`trajectory_qpos`).
        sites: sites whose world positions to record.
        foot_geoms: box geoms whose sole-face corners to record.
        contacts: also run collision detection and record each frame's contacts.
        progress: called with the number of frames done since the last call.

    Returns:
        The :class:`Replay`.

    Raises:
        SimError: on a ``qpos`` of the wrong width; ModelMismatchError-style SimError for an
            unknown site or geom.
    """
    qp = np.asarray(qpos, dtype=np.float64)
    if qp.ndim != 2 or qp.shape[1] != model.nq:
        raise SimError(f"qpos has shape {qp.shape}, expected (T, {model.nq})")
    n = qp.shape[0]
    site_ids = {}
    for name in sites:
        s = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
        if s < 0:
            raise SimError(f"site {name!r} not in the model")
        site_ids[name] = s
    geom_ids = {}
    for name in foot_geoms:
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        if g < 0 or int(model.geom_type[g]) != int(mujoco.mjtGeom.mjGEOM_BOX):
            raise SimError(f"foot geom {name!r} is not a box geom of the model")
        geom_ids[name] = g
    out_sites = {name: np.zeros((n, 3)) for name in site_ids}
    corners = {name: np.zeros((n, 4, 3)) for name in geom_ids}
    com = np.zeros((n, 3))
    frames: list[FrameContacts] = []
    data = mujoco.MjData(model)
    root_body = 1 if model.nbody > 1 else 0
    for k in range(n):
        data.qpos[:] = qp[k]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        for name, s in site_ids.items():
            out_sites[name][k] = data.site_xpos[s]
        for name, g in geom_ids.items():
            corners[name][k] = _box_sole_corners(model, data, g)
        com[k] = data.subtree_com[root_body]
        if contacts:
            mujoco.mj_collision(model, data)
            m = int(data.ncon)
            pairs = np.array(data.contact.geom[:m], dtype=np.int64).reshape(m, 2)
            frames.append(FrameContacts(pairs, np.array(data.contact.dist[:m],
                                                        dtype=np.float64)))
        if progress is not None and (k + 1) % 50 == 0:
            progress(50)
    if progress is not None and n % 50:
        progress(n % 50)
    return Replay(qp, out_sites, com, corners, frames)
