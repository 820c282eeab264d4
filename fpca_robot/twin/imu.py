"""The twin's sub-controller: the OpenCR (ID 200) on the twin's bus, its IMU from the physics.

:func:`attach_imu` puts an :class:`~hw.opencr.OpenCrEmulator` on a
:class:`~fpca_robot.twin.servo_twin.ServoTwin`'s bus and registers a physics-step hook
that sets its IMU items from the simulated torso after every MuJoCo step, so whatever
reads the bus (:class:`hw.imu.ImuReader`) reads what the simulated robot feels:

- gyro: the torso's angular velocity in the torso frame [rad/s]
  (``mj_objectVelocity``, local);
- accelerometer: the specific force at the torso frame's origin in the torso frame
  [m/s^2] (``mj_objectAcceleration`` after ``mj_rnePostConstraint``: about
  ``(0, 0, +9.81)`` standing still);
- orientation: roll, pitch, yaw [rad] of the torso in the world, Z-Y-X (yaw about Z,
  then pitch about Y, then roll about X;
  :func:`fpca_robot.balance.streaming.quat_from_rpy` inverts it).

The IMU's frame is taken as the torso body's frame (x forward, y left, z up): the model
has no separate IMU site, and the OpenCR sits on the torso; the board's own axes (half a
turn about z) are :mod:`hw.opencr`'s business. :func:`detach_imu` unplugs it (a fault for
tests: reads of ID 200 then time out).

Units: SI (rad, rad/s, m/s^2).
"""

from __future__ import annotations

from contextlib import AbstractContextManager, nullcontext
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from fpca_robot.balance.streaming import rpy_from_quat
from hw.opencr import OPENCR_ID, OpenCrEmulator

if TYPE_CHECKING:
    from fpca_robot.twin.servo_twin import ServoTwin

__all__ = ["TwinImu", "TwinOpenCr", "attach_imu", "detach_imu"]

FloatArray = NDArray[np.float64]


class TwinOpenCr(OpenCrEmulator):
    """The OpenCR on the twin's bus, answering with the IMU of the packet's instant.

    A packet reaching it brings the physics up to date first, as a packet reaching a
    servo does.

    Args:
        twin: the servo twin.
        servo_id: its ID.
    """

    def __init__(self, twin: ServoTwin, servo_id: int = OPENCR_ID):
        super().__init__(servo_id)
        self._twin = twin

    # The bus would hand the device its lock; the twin's physics steps (which set the IMU)
    # run under the twin's lock, which the real-time thread takes after the bus's, so
    # taking the bus's lock here would invert the order and deadlock. The registers are
    # written in one ``struct.pack_into`` call, atomic under the GIL, so no reader sees
    # half an update without it.
    @property
    def lock(self) -> AbstractContextManager[object]:
        """No lock of its own (see above)."""
        return nullcontext()

    @lock.setter
    def lock(self, value: AbstractContextManager[object]) -> None:
        del value

    def touch(self, now: float) -> None:
        """A packet arrived at bus time ``now`` [s]: step the physics to it."""
        self._twin.advance_to(now)


class TwinImu:
    """The hook that copies the simulated torso's motion into the OpenCR's IMU items.

    Args:
        twin: the servo twin (its model, data and torso body).
        device: the sub-controller on the twin's bus.

    Attributes:
        device: the :class:`~hw.opencr.OpenCrEmulator`.
        updates: physics steps that set the IMU.
    """

    def __init__(self, twin: ServoTwin, device: OpenCrEmulator):
        import mujoco

        self._mj = mujoco
        self.twin, self.device = twin, device
        self.updates = 0
        self._vel = np.zeros(6)
        self._acc = np.zeros(6)

    def reading(self) -> tuple[FloatArray, FloatArray, tuple[float, float, float]]:
        """``(gyro [rad/s] (3,), specific force [m/s^2] (3,), roll pitch yaw [rad])`` now."""
        mj, m, d = self._mj, self.twin.model, self.twin.data
        body = self.twin.torso_body
        mj.mj_objectVelocity(m, d, mj.mjtObj.mjOBJ_BODY, body, self._vel, 1)
        mj.mj_rnePostConstraint(m, d)
        mj.mj_objectAcceleration(m, d, mj.mjtObj.mjOBJ_BODY, body, self._acc, 1)
        return self._vel[:3].copy(), self._acc[3:].copy(), rpy_from_quat(d.xquat[body])

    def __call__(self) -> None:
        """Set the IMU items from the current physics state (one physics step)."""
        gyro, acc, rpy = self.reading()
        self.device.set_imu(gyro.tolist(), acc.tolist(), rpy)
        self.updates += 1


def attach_imu(twin: ServoTwin, servo_id: int = OPENCR_ID) -> TwinImu:
    """Put the sub-controller on the twin's bus, its IMU following the torso every step.

    Args:
        twin: the servo twin.
        servo_id: the sub-controller's ID (200 on the OP3).

    Returns:
        The hook (its ``device`` is the emulated OpenCR).
    """
    device = TwinOpenCr(twin, servo_id)
    with twin.lock:
        twin.bus.add_device(device)
        hook = TwinImu(twin, device)
        hook()
        twin.step_hooks.append(hook)
    return hook


def detach_imu(twin: ServoTwin, hook: TwinImu) -> Any:
    """Unplug the sub-controller (reads of its ID then time out); returns the device."""
    with twin.lock:
        if hook in twin.step_hooks:
            twin.step_hooks.remove(hook)
        return twin.bus.remove_servo(hook.device.id)
