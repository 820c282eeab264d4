"""Each foot's share of the load per gait phase, from the synthesized cycle's kinematics.

The OP3 has no foot sensors, so ``play --stabilizer`` takes the stabilizer's load weights
from the trajectory's planned support (:func:`fpca_robot.balance.streaming.planned_support`).
A live session has no trajectory beforehand: its motion is whatever the coefficients
make of the model, so the support is derived from that motion itself. For a coefficient
target :meth:`PhaseSupport.table` synthesizes the target's cycle at ``n_phases`` phases,
lays each frame on the floor with the torso upright (the lowest sole on the floor,
:func:`sim.kinematics.floor_fit_root`), and reads each foot's height above the floor (the
lowest corner of its sole boxes):

- a foot within ``height_on`` (12 mm) of the floor is down, one above ``height_off``
  (25 mm) is in the air, linearly in between (so the weights move with the foot, without
  steps). The model's frames are servo goals, which carry the compliance feed-forward
  (a loaded leg's goal is bent beyond its planned pose), so a landing foot reads up to
  about 15 mm high in them; these thresholds, measured against the planned support of
  balanced walks, take that in (``benchmarks/bench_live.py --support``: mean difference
  of the left share 0.03, against 0.11 with 6 / 15 mm);
- with both feet down the load is shared by where the centre of mass lies between the sole
  centres (its projection on the line from one to the other), as the planned support of
  a quasi-static walk; with one down it carries the whole load.

The table is computed when a target is prepared (off the control loop: one
forward-kinematics pass per phase, a few milliseconds); each cycle :class:`SupportBlend`
reads it at the gait phase and, while a blend runs, mixes the table of the motion it
leaves and the target's by the blend's progress: an array lookup, microseconds. The
derivation needs the robot's kinematics only, never a sensor; it assumes level floor and
an upright torso (the stabilizer's own aim), and a foot that lands early or late is not
seen (as with the planned support).

Units: heights [m]; weights are fractions of the robot's weight (each row sums to 1).
"""

from __future__ import annotations

import threading
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.errors import ConfigError
from fpca_robot.model.robot_model import RobotMotionModel
from fpca_robot.robot.config import RobotConfig

__all__ = ["PhaseSupport", "SupportBlend"]

FloatArray = NDArray[np.float64]


class PhaseSupport:
    """Load shares per phase of a model's cycle (module docstring).

    Args:
        robot: the robot config (its scene: the kinematics and the sole boxes).
        joint_names: the model's joints (robot joints; the others stand).
        n_phases: phases per cycle of the table.
        height_on: a sole this close to the floor carries load [m].
        height_off: a sole this high carries none [m].

    Raises:
        ConfigError: a joint that is not the robot's, no scene, or bad thresholds.
    """

    def __init__(self, robot: RobotConfig, joint_names: Sequence[str], *,
                 n_phases: int = 100, height_on: float = 0.012,
                 height_off: float = 0.025) -> None:
        import mujoco

        from fpca_robot.robot.scene import robot_scene
        from sim.kinematics import FEET

        unknown = [n for n in joint_names if n not in robot.joint_names]
        if unknown:
            raise ConfigError(f"robot {robot.name}: joints {', '.join(unknown)} are not the "
                              "robot's")
        if not 0.0 <= height_on < height_off:
            raise ConfigError(f"support heights on {height_on} m, off {height_off} m: "
                              "expected 0 <= on < off")
        if n_phases < 8:
            raise ConfigError(f"support table of {n_phases} phases: expected >= 8")
        self.robot = robot
        self.scene = robot_scene(robot).scene
        self._cols = np.array([robot.index(n) for n in joint_names], dtype=np.int64)
        self._stand = robot.standing_q().astype(np.float64)
        self.n_phases = int(n_phases)
        self.height_on, self.height_off = float(height_on), float(height_off)
        model = self.scene
        ids = []
        for f in FEET:
            geoms = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in f.geoms]
            site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f.sole)
            if site < 0 or not any(g >= 0 for g in geoms):
                raise ConfigError(f"robot {robot.name}: scene {robot.scene_path} lacks the "
                                  f"{f.label} foot's sole box or site {f.sole!r}")
            ids.append(([g for g in geoms if g >= 0], site))
        self._foot_ids = ids
        self._root_body = 1 if model.nbody > 1 else 0
        self._data = mujoco.MjData(model)
        self._lock = threading.Lock()  # targets are prepared on several threads
        self.phases: FloatArray = np.arange(self.n_phases) / self.n_phases

    def heights(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Sole heights above the floor [m], shape (P, 2), and the load shares, (P, 2).

        Args:
            q: the model's joint angles [rad], shape (P, J) (the model's joint order).
        """
        import mujoco

        from sim.kinematics import trajectory_qpos
        from sim.model import geom_bottom_z

        qm = np.asarray(q, dtype=np.float64)
        full = np.tile(self._stand, (qm.shape[0], 1))
        full[:, self._cols] = qm
        n = full.shape[0]
        # One forward-kinematics pass per frame, the pelvis upright above the origin: the
        # heights are then taken from the lowest sole (the floor fit of
        # sim.kinematics.floor_fit_root), the horizontal positions do not depend on it.
        qpos = trajectory_qpos(self.scene, full, self.robot.joint_names,
                               np.zeros((n, 3)), np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)))
        m, d = self.scene, self._data
        bottom = np.zeros((n, 2))
        centre = np.zeros((2, n, 2))
        com = np.zeros((n, 2))
        with self._lock:
            for k in range(n):
                d.qpos[:] = qpos[k]
                mujoco.mj_kinematics(m, d)
                mujoco.mj_comPos(m, d)
                for i, (geoms, site) in enumerate(self._foot_ids):
                    bottom[k, i] = min(geom_bottom_z(m, d, g) for g in geoms)
                    centre[i, k] = d.site_xpos[site, :2]
                com[k] = d.subtree_com[self._root_body, :2]
        bottom -= bottom.min(axis=1, keepdims=True)
        down = np.clip((self.height_off - bottom) / (self.height_off - self.height_on),
                       0.0, 1.0)
        span = centre[0] - centre[1]
        along = np.einsum("ij,ij->i", com - centre[1], span)
        left = np.clip(along / np.maximum(np.einsum("ij,ij->i", span, span), 1e-12), 0.0, 1.0)
        dl, dr = down[:, 0], down[:, 1]
        both = dl * dr
        weight = np.stack([dl * (1.0 - dr) + both * left, dr * (1.0 - dl) + both * (1 - left)],
                          axis=1)
        weight /= np.maximum(weight.sum(axis=1, keepdims=True), 1e-12)
        return bottom, weight

    def table(self, model: RobotMotionModel, alpha: ArrayLike) -> FloatArray:
        """Load shares (left, right) at :attr:`phases` of ``alpha``'s cycle, shape (P, 2)."""
        q = model.joint_curves(np.asarray(alpha, dtype=np.float64), self.phases)
        return self.heights(q)[1]


class SupportBlend:
    """The support table of the motion being streamed, mixed through a blend.

    Args:
        table: the starting motion's table, shape (P, 2) (rows at phases ``k / P``).
        alpha: its coefficients, shape (m,).
    """

    def __init__(self, table: FloatArray, alpha: ArrayLike) -> None:
        self._from = np.asarray(table, dtype=np.float64)
        self._to = self._from
        self._a0 = np.asarray(alpha, dtype=np.float64).copy()
        self._a1 = self._a0
        self._span2 = 0.0
        self._left = (self._from[:, 0].tolist(), self._to[:, 0].tolist())  # for shares()

    def progress(self, alpha: FloatArray) -> float:
        """How far ``alpha`` has moved from the blend's start toward its target, in [0, 1]."""
        if self._span2 <= 0.0:
            return 1.0
        s = float(np.dot(alpha - self._a0, self._a1 - self._a0)) / self._span2
        return min(max(s, 0.0), 1.0)

    def current(self, alpha: FloatArray) -> FloatArray:
        """The mixed table at coefficients ``alpha``, shape (P, 2)."""
        s = self.progress(alpha)
        out: FloatArray = self._from + s * (self._to - self._from)
        return out

    def start(self, alpha_now: FloatArray, alpha_target: FloatArray, table: FloatArray
              ) -> None:
        """A blend begins at ``alpha_now`` toward ``alpha_target`` (whose table is given)."""
        self._from = self.current(np.asarray(alpha_now, dtype=np.float64))
        self._to = np.asarray(table, dtype=np.float64)
        self._a0 = np.asarray(alpha_now, dtype=np.float64).copy()
        self._a1 = np.asarray(alpha_target, dtype=np.float64).copy()
        self._span2 = float(np.dot(self._a1 - self._a0, self._a1 - self._a0))
        self._left = (self._from[:, 0].tolist(), self._to[:, 0].tolist())

    def shares(self, alpha: FloatArray, phase: float) -> FloatArray:
        """Load shares (left, right) at ``phase`` in [0, 1) (periodic linear), shape (2,).

        The per-cycle lookup: Python floats on the left share (the rows sum to 1).
        """
        a, b = self._left
        n = len(a)
        x = (phase % 1.0) * n
        k = int(x) % n
        w = x - int(x)
        k1 = (k + 1) % n
        s = self.progress(alpha)
        left = (1.0 - w) * (a[k] + s * (b[k] - a[k])) + w * (a[k1] + s * (b[k1] - a[k1]))
        return np.array([left, 1.0 - left])
