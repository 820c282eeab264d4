"""The balance stabilizer in a live session, as ``play --stabilizer`` runs it.

:class:`LiveStabilizer` is the streamer's per-cycle goal correction
(:data:`hw.streamer.GoalCorrection`): each cycle the streamer reads the sub-controller's
IMU over the bus (:class:`hw.imu.ImuReader`), calls it with the walk time, the
synthesized goal and the reading, and sends the corrected goal through its safety guard.
The correction is the robot's :class:`~fpca_robot.balance.stabilizer.Stabilizer`
(its ``[stabilizer]`` gains, the stance leg's joints weighted by each foot's share of the
load), as :class:`~fpca_robot.balance.streaming.BusStabilizer` applies it for ``play``:
a cycle without a fresh reading holds the last correction; a lost IMU (5 failed reads in
a row) stops the stream to a hold (``imu_lost``). As the OP3 has no foot sensors the load
shares come from the streamed motion's own support per gait phase
(:meth:`fpca_robot.live.synth.LiveSynth.shares`, :mod:`fpca_robot.live.support`), where
``play`` takes them from its trajectory's planned support.

The per-cycle path is the stabilizer's own law on the streamed columns only: the tilt
from the reading (:func:`~fpca_robot.balance.stabilizer.tilt_from_quat`), the PD terms
from the ``[stabilizer]`` gains, and one product of the four load-weighted terms with the
stabilizer's :attr:`~fpca_robot.balance.stabilizer.Stabilizer.leg_weights`, clipped to
``max_correction_rad`` and the joint limits: the numbers of
:meth:`Stabilizer.correction` (a test holds them equal) in a few numpy calls. Its work
is counted in the session's ``compute_us_*`` (the loop's work per cycle: synthesis,
limits, stabilizer) through :meth:`LiveSynth.add_compute`.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from fpca_robot.balance import Stabilizer, stabilizer_gains
from fpca_robot.balance.stabilizer import tilt_from_quat
from fpca_robot.balance.streaming import quat_from_rpy
from fpca_robot.errors import ConfigError
from fpca_robot.live.synth import LiveSynth
from fpca_robot.robot.config import RobotConfig

if TYPE_CHECKING:
    from hw.imu import ImuSample

__all__ = ["LiveStabilizer"]

FloatArray = NDArray[np.float64]


class LiveStabilizer:
    """The stabilizer as the streamer's correction of live goals (module docstring).

    Args:
        robot: the robot config (its ``[stabilizer]`` gains, its joints).
        synth: the live goal source; its model's joints are the streamed columns.

    Attributes:
        cycles: corrections made; fresh: of them with a fresh IMU reading.
        max_correction_rad: largest correction added to any joint so far [rad].
        last_correction: the correction added to the last goal [rad], shape (C,).

    Raises:
        ConfigError: the robot lacks the stabilizer's leg joints, or a model joint.
    """

    def __init__(self, robot: RobotConfig, synth: LiveSynth) -> None:
        names = synth.model.joint_names
        unknown = [n for n in names if n not in robot.joint_names]
        if unknown:
            raise ConfigError(f"robot {robot.name}: streamed joints {', '.join(unknown)} "
                              "are not the robot's")
        self.synth = synth
        self.stabilizer = Stabilizer(robot, stabilizer_gains(robot))
        self._cols = np.array([robot.index(n) for n in names], dtype=np.int64)
        lo, hi = robot.position_limits()
        self._lo, self._hi = lo[self._cols], hi[self._cols]
        pitch, roll = self.stabilizer.leg_weights
        # rows: left pitch, left roll, right pitch, right roll (streamed columns)
        self._weights = np.stack([pitch[0], roll[0], pitch[1], roll[1]])[:, self._cols]
        self._terms = np.zeros(4)
        self.last_correction: FloatArray = np.zeros(len(self._cols))
        self.cycles = self.fresh = 0
        self.max_correction_rad = 0.0

    def __call__(self, t: float | None, goal: FloatArray, imu: ImuSample | None
                 ) -> FloatArray:
        """The corrected goal [rad], shape (C,), for walk time ``t`` [s] (``None``: start)."""
        c0, w0 = time.thread_time(), time.perf_counter()
        self.cycles += 1
        g = np.asarray(goal, dtype=np.float64)
        if imu is not None:
            self.fresh += 1
            out = np.clip(g + self.correction(imu, self.synth.shares(t)), self._lo, self._hi)
            self.last_correction = out - g
            self.max_correction_rad = max(self.max_correction_rad,
                                          float(np.abs(self.last_correction).max()))
        else:
            out = g + self.last_correction
        if t is not None:
            self.synth.add_compute(time.thread_time() - c0, time.perf_counter() - w0)
        return np.asarray(out, dtype=np.float64)

    def correction(self, imu: ImuSample, shares: FloatArray) -> FloatArray:
        """The stabilizer's correction of the streamed columns [rad], shape (C,).

        Args:
            imu: the reading (gyro [rad/s], roll, pitch, yaw [rad]).
            shares: each foot's share of the load (left, right), summing to 1.
        """
        g = self.stabilizer.gains
        ref_pitch, ref_roll = self.stabilizer.reference
        pitch, roll = tilt_from_quat(quat_from_rpy(imu.rpy_rad))
        gyro = imu.gyro_rad_s
        d_pitch = g.pitch_kp * (pitch - ref_pitch) + g.pitch_kd * float(gyro[1])
        d_roll = g.roll_kp * (roll - ref_roll) + g.roll_kd * float(gyro[0])
        left, right = max(float(shares[0]), 0.0), max(float(shares[1]), 0.0)
        total = left + right
        if total > 1e-6:
            left, right = left / total, right / total
        else:
            left = right = 0.5
        terms = self._terms
        terms[0], terms[1] = left * d_pitch, left * d_roll
        terms[2], terms[3] = right * d_pitch, right * d_roll
        m = g.max_correction_rad
        return np.asarray(np.clip(terms @ self._weights, -m, m), dtype=np.float64)

    def summary(self) -> dict[str, Any]:
        """JSON-ready figures of the run so far.

        Returns:
            ``cycles``, ``fresh_imu_cycles``, ``max_correction_rad``, ``foot_load``
            (where the load shares came from).
        """
        return {"cycles": self.cycles, "fresh_imu_cycles": self.fresh,
                "max_correction_rad": self.max_correction_rad,
                "foot_load": "phase support (synthesized cycle)"
                if self.synth.support is not None else "equal"}
