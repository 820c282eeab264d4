"""The stabilizer in a streaming loop: the IMU read over the bus, foot loads from the plan.

:class:`BusStabilizer` adapts :class:`~fpca_robot.balance.stabilizer.Stabilizer` to the
streamer's per-cycle goal correction (:data:`hw.streamer.GoalCorrection`): each cycle it
gets the trajectory time, the planned goal (the streamer's column order) and the IMU
reading the streamer took over the bus (:class:`hw.imu.ImuSample`: gyro and roll, pitch,
yaw in the body frame), and returns the corrected goal, which the streamer sends through
its safety guard (limits, speed limit per cycle) like any other.

**Foot loads.** The OP3 has no foot sensors, so on the robot the stabilizer's load
weights come from the *plan*: :func:`planned_support` replays the trajectory's planned
pose (joints and root path) kinematically, finds each foot's stance (sole on the floor,
still: :func:`fpca_robot.validation.stance.foot_stance`), and in double support shares
the load between the feet by where the planned centre of mass lies between them (its
projection on the line from one sole centre to the other), which is how the load moves
across in a quasi-static walk whose ZMP follows the CoM. Single support puts all of it on
the stance foot. This needs nothing from the robot but the trajectory, adds no bus
traffic and no sensor lag. The alternative, the legs' present current (a loaded knee
draws several times a swinging one's current), would see a foot that lands early or
late, but it is the stabilizer's own output that changes those currents (a loop through
the servos' load), it is noisy at 125 Hz, and it costs a second read per cycle.

**Lost IMU reads.** A cycle without a fresh reading holds the last correction (as the
servos hold the last goal); the streamer stops the stream (``imu_lost``) after
``max_read_failures`` failed reads in a row when it is told the IMU is required
(``Streamer(imu_required=True)``), which ``play --stabilizer`` and the demo do: a
stabilized walk should not go on blind.

Units: angles [rad], rates [rad/s], times [s].
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from fpca_robot.balance.stabilizer import Stabilizer
from fpca_robot.errors import ConfigError
from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.trajectory import Trajectory

if TYPE_CHECKING:
    from hw.imu import ImuSample

__all__ = ["BusImu", "BusStabilizer", "FootSupport", "planned_support", "quat_from_rpy",
           "rpy_from_quat"]

FloatArray = NDArray[np.float64]


def rpy_from_quat(quat: FloatArray) -> tuple[float, float, float]:
    """Z-Y-X ``(roll, pitch, yaw)`` [rad] of an orientation ``wxyz``."""
    w, x, y, z = (float(v) for v in quat)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def quat_from_rpy(rpy: Sequence[float] | FloatArray) -> FloatArray:
    """Orientation ``wxyz``, shape (4,), of Z-Y-X ``(roll, pitch, yaw)`` [rad]."""
    r, p, y = (0.5 * float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


@dataclass(frozen=True)
class BusImu:
    """A bus IMU reading in the stabilizer's form (:class:`ImuLike`).

    Attributes:
        quat: torso orientation ``wxyz`` from the reading's roll, pitch, yaw, shape (4,).
        gyro: angular rate in the torso frame [rad/s], shape (3,).
    """

    quat: FloatArray
    gyro: FloatArray

    @classmethod
    def from_sample(cls, sample: ImuSample) -> BusImu:
        """From :class:`hw.imu.ImuSample`."""
        return cls(quat_from_rpy(sample.rpy_rad), np.asarray(sample.gyro_rad_s, dtype=float))


@dataclass(frozen=True, eq=False)
class FootSupport:
    """The planned share of the robot's weight on each foot over a trajectory.

    Attributes:
        t: sample times [s], shape (T,).
        weight: share on the left and right foot, shape (T, 2), each row summing to 1
            (0.5 each where neither foot is planned down).
        stance: planned stance flags (left, right), shape (T, 2).
    """

    t: FloatArray
    weight: FloatArray
    stance: NDArray[np.bool_]

    def at(self, t: float | None) -> FloatArray:
        """Shares at trajectory time ``t`` [s] (linear), shape (2,); ``None``: 0.5 each."""
        if t is None:
            return np.full(2, 0.5)
        return np.array([float(np.interp(t, self.t, self.weight[:, i])) for i in range(2)])


def planned_support(robot: RobotConfig, traj: Trajectory, *,
                    where: str = "<trajectory>") -> FootSupport:
    """Each foot's planned share of the load over ``traj`` (see the module docstring).

    Args:
        robot: the robot config (its scene).
        traj: the trajectory, with its root path (a path is fitted to the floor if it
            has none).
        where: the trajectory's name, for error messages.

    Raises:
        ConfigError / TrajectoryFileError: as :func:`fpca_robot.robot.scene.prepare`.
    """
    from fpca_robot.robot.scene import prepare
    from fpca_robot.validation.stance import foot_stance
    from sim.kinematics import FEET, replay

    prep = prepare(robot, traj, where=where)
    rep = replay(prep.model, prep.qpos)
    stance = foot_stance(rep, prep.t) if prep.t.size > 1 else np.ones((1, 2), dtype=bool)
    centre = [rep.sites[f.sole][:, :2] for f in FEET]
    span = centre[0] - centre[1]
    along = np.einsum("ij,ij->i", rep.com[:, :2] - centre[1], span)
    left_share = np.clip(along / np.maximum(np.einsum("ij,ij->i", span, span), 1e-12),
                         0.0, 1.0)
    weight = np.stack([left_share, 1.0 - left_share], axis=1)
    weight[stance[:, 0] & ~stance[:, 1]] = (1.0, 0.0)
    weight[~stance[:, 0] & stance[:, 1]] = (0.0, 1.0)
    weight[~stance[:, 0] & ~stance[:, 1]] = (0.5, 0.5)
    return FootSupport(prep.t.copy(), weight, stance)


class BusStabilizer:
    """The stabilizer as the streamer's goal correction (see the module docstring).

    Args:
        robot: the robot config.
        stabilizer: the stabilizer (robot joint order).
        columns: the robot joint of each streamed column, shape (C,).
        support: the planned foot loads; ``None``: equal shares throughout.

    Attributes:
        cycles: corrections made; fresh: of them with a fresh IMU reading.
        max_correction_rad: largest correction added to any joint so far [rad].

    Raises:
        ConfigError: a column that is not a joint of the robot.
    """

    def __init__(self, robot: RobotConfig, stabilizer: Stabilizer, columns: Sequence[str],
                 support: FootSupport | None = None) -> None:
        unknown = [c for c in columns if c not in robot.joint_names]
        if unknown:
            raise ConfigError(f"robot {robot.name}: streamed joints {', '.join(unknown)} "
                              "are not the robot's")
        self.stabilizer, self.support = stabilizer, support
        self._cols = np.array([robot.index(c) for c in columns], dtype=np.int64)
        self._full = robot.standing_q().astype(np.float64)
        self._held = np.zeros(len(self._cols))
        self.cycles = self.fresh = 0
        self.max_correction_rad = 0.0

    def __call__(self, t: float | None, goal: FloatArray, imu: ImuSample | None) -> FloatArray:
        """The corrected goal [rad], shape (C,), for trajectory time ``t`` [s]."""
        self.cycles += 1
        g = np.asarray(goal, dtype=np.float64)
        if imu is not None:
            self.fresh += 1
            full = self._full.copy()
            full[self._cols] = g
            shares = self.support.at(t) if self.support is not None else np.full(2, 0.5)
            out = self.stabilizer(t or 0.0, BusImu.from_sample(imu), shares, full)
            self._held = out[self._cols] - g
            self.max_correction_rad = max(self.max_correction_rad,
                                          float(np.abs(self._held).max(initial=0.0)))
        return np.asarray(g + self._held, dtype=np.float64)

    def summary(self) -> dict[str, Any]:
        """JSON-ready figures of the run so far.

        Returns:
            ``cycles``, ``fresh_imu_cycles``, ``max_correction_rad``, ``foot_load``
            (``"planned support"`` or ``"equal"``).
        """
        return {"cycles": self.cycles, "fresh_imu_cycles": self.fresh,
                "max_correction_rad": self.max_correction_rad,
                "foot_load": "planned support" if self.support is not None else "equal"}
