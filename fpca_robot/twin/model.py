"""The MuJoCo side of the servo twin: the scene compiled, the start pose, an optional stand.

:func:`build_scene` compiles the robot's MJCF scene (optionally with a stand: a mocap body
welded to the torso), finds each servo joint's coordinate, velocity and position actuator,
and puts the robot at rest in the start pose, upright, its soles on the floor (or on the
stand, raised). MuJoCo and :mod:`sim` are imported inside the function only, so :mod:`hw`
imports without them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hw.errors import BusError

__all__ = ["TwinScene", "build_scene"]

@dataclass(frozen=True, eq=False)
class TwinScene:
    """A compiled scene ready to simulate.

    Attributes:
        model: the ``mujoco.MjModel``.
        data: its ``mujoco.MjData``, at the start pose.
        qpos_indices: ``data.qpos`` index of each servo joint, shape (J,).
        dof_indices: ``data.qvel`` index of each servo joint, shape (J,).
        actuator_ids: position actuator of each servo joint, shape (J,).
        root_qpos: ``data.qpos`` index of the free root joint (position, then quaternion).
        torso_body: body index of the torso.
        standing_height: pelvis height of the start pose with the soles on the floor [m].
        path: the MJCF file.
    """

    model: Any
    data: Any
    qpos_indices: NDArray[np.int64]
    dof_indices: NDArray[np.int64]
    actuator_ids: NDArray[np.int64]
    root_qpos: int
    torso_body: int
    standing_height: float
    path: Path


def build_scene(scene: str | Path | None, joint_names: Sequence[str],
                initial_q: NDArray[np.float64], *, harness: bool = False,
                harness_lift_m: float = 0.0, torso: str = "torso") -> TwinScene:
    """Compile the scene and set the robot at rest in ``initial_q``.

    Args:
        scene: MJCF scene file (default: :data:`sim.model.SCENE_XML`).
        joint_names: the servo joints, shape (J,).
        initial_q: start pose [rad], shape (J,).
        harness: weld the torso to a fixed stand (a robot on a test stand).
        harness_lift_m: raise the robot (and the stand) this much above standing [m].
        torso: the root body.

    Raises:
        BusError: the file does not compile, or it lacks a joint, an actuator, a free root
            joint or the torso (the message names the file and what is missing).
    """
    import copy

    import mujoco

    from fpca_robot.robot.scene import STAND_BODY, compiled
    from sim.errors import SimError
    from sim.model import SCENE_XML, joint_addresses, pelvis_height_on_floor, root_joint

    names = list(joint_names)
    path = Path(scene) if scene is not None else SCENE_XML
    try:
        # The twin changes its model (the stand's weld), so it works on a copy.
        model = copy.deepcopy(compiled(path, "stand" if harness else "model", torso=torso))
        addr = joint_addresses(model, names)
        z0 = pelvis_height_on_floor(model, dict(zip(names, initial_q.tolist(), strict=True)))
    except (SimError, ValueError) as exc:
        raise BusError(f"servo twin: scene {path}: {exc}") from None
    root = root_joint(model)
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, torso)
    missing = [a.name for a in addr.values() if a.actuator_id is None]
    if root is None or body < 0 or missing:
        raise BusError(f"servo twin: scene {path} needs a free root joint, a body {torso!r} "
                       f"and an actuator per joint (none for: {', '.join(missing) or '-'})")
    qadr = np.array([addr[k].qpos_adr for k in names], dtype=np.int64)
    act = np.array([addr[k].actuator_id for k in names], dtype=np.int64)
    data = mujoco.MjData(model)
    a = root.qpos_adr
    data.qpos[a:a + 7] = (0.0, 0.0, z0 + 1e-4 + harness_lift_m, 1.0, 0.0, 0.0, 0.0)
    data.qpos[qadr] = initial_q
    data.ctrl[act] = initial_q
    mujoco.mj_forward(model, data)
    if harness:
        stand = int(model.body_mocapid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY,
                                                         STAND_BODY)])
        data.mocap_pos[stand] = data.xpos[body]
        data.mocap_quat[stand] = data.xquat[body]
        eq = model.eq_data[model.neq - 1]
        eq[:] = 0.0
        eq[6], eq[10] = 1.0, 1.0  # identity relative pose, full torque scale
    return TwinScene(model, data, qadr,
                     np.array([addr[k].dof_adr for k in names], dtype=np.int64), act,
                     int(a), int(body), float(z0), path)
