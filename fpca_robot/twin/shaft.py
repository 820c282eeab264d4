"""The shaft of a servo bound to a simulated joint, and the twin's recorder.

:class:`TwinShaft` takes the place of :class:`~hw.servo_motion.ShaftModel` in a
:class:`~hw.servo_emulator.ServoEmulator` (the servo's ``shaft`` attribute, the seam the
emulator calls on every time step): instead of integrating a profile, :meth:`TwinShaft.move`
asks the twin to run the physics up to the servo's time, and :meth:`TwinShaft.publish`
writes the present-value registers from the simulated joint. The joint sets the servo's
*actual* (physical) position ``a = 2048 + (direction * q + offset_rad) * 4096 / (2 pi)``
[ticks]; the registers see it through the servo's own frame (:mod:`hw.servo_frame`:
Homing Offset(20) and Drive Mode reverse, bit 0), as the e-manual states ("Present Position
= Actual Position + Homing Offset"; reverse inverts position, velocity and current):

- Present Position (132) [ticks] = ``r * a + homing_offset`` (``r`` = -1 in reverse mode);
- Present Velocity (128) [0.229 rpm] from ``r * direction * qdot``;
- Present Current (126) [2.69 mA] = ``r * direction * actuator force / torque constant``,
  clamped to Current Limit (38);
- Present PWM (124) [885 = 100 %], an estimate: current over stall current plus speed over
  no-load speed;
- Moving (122), Position Trajectory (140) and Moving Status (123) with the firmware's bits:
  0 in position, 1 profile ongoing, 3 following error (the actuator at its current limit
  short of the goal), 4-5 the profile type, always a step here (goals are steps).

Goal Position is read back through the same frame (:meth:`TwinShaft.goal_actual`).
"""

from __future__ import annotations

import math
import struct
from collections import deque
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from hw.control_table import ModelSpec
from hw.servo_frame import frame_of
from hw.servo_motion import ShaftModel

__all__ = ["JointState", "TwinRecorder", "TwinShaft"]

_MA_PER_UNIT = 2.69
_PRESENT = struct.Struct("<hhii")  # Present PWM, Current, Velocity, Position (124..135)
_I32 = struct.Struct("<i")


class JointState(Protocol):
    """What a shaft needs from the twin (:class:`~fpca_robot.twin.servo_twin.ServoTwin`)."""

    def advance_to(self, t: float) -> None:
        """Run the physics up to bus time ``t`` [s]."""

    def joint_state(self, j: int) -> tuple[float, float, float]:
        """``(q [rad], qdot [rad/s], actuator force [N m])`` of joint ``j``, joint side."""


class TwinShaft(ShaftModel):
    """A servo shaft that is a simulated joint.

    Args:
        spec: the servo model.
        mem: the servo's control-table memory.
        twin: the simulation it reads (see :class:`JointState`).
        index: the joint's index in the twin.
        offset_rad: calibration offset in the servo's frame [rad].
        direction: +1, or -1 for a servo that turns against the joint.
        torque_constant_nm_a: motor torque per ampere at the output [N m/A].
        t0: bus time at which the shaft takes over [s] (the servo's own time then).

    Attributes:
        t: the servo's time [s], advanced by :meth:`move`.
    """

    def __init__(self, spec: ModelSpec, mem: bytearray, twin: JointState, index: int, *,
                 offset_rad: float, direction: int, torque_constant_nm_a: float, t0: float):
        super().__init__(spec, mem)
        self.twin, self.index = twin, index
        self.offset_rad, self.direction = float(offset_rad), int(direction)
        self.kt = float(torque_constant_nm_a)
        self.t = float(t0)
        self._ticks_per_rad = spec.ticks_per_rev / (2.0 * math.pi)
        self._center = spec.ticks_per_rev // 2
        self._current_limit_item = "current_limit" in spec.table

    def actual(self) -> float:
        """The physical shaft of the simulated joint [ticks] (unrounded, no register frame)."""
        q = self.twin.joint_state(self.index)[0]
        return self._center + (self.direction * q + self.offset_rad) * self._ticks_per_rad

    def goal_actual(self) -> float:
        """Goal Position (116) as a physical shaft position [ticks] (through the frame)."""
        return float(self.to_actual(_I32.unpack_from(self.mem, 116)[0]))

    def to_actual(self, ticks: NDArray[np.float64] | float) -> NDArray[np.float64] | float:
        """Register positions [ticks] (Goal or Present Position) as physical shaft positions.

        Through the servo's frame now (Homing Offset and Drive Mode are EEPROM items, set
        with torque off before the servo is driven).
        """
        sign, offset = frame_of(self.mem)
        return sign * (ticks - offset)

    @property
    def pos(self) -> float:
        """Present Position of the simulated joint [ticks] (unrounded, register frame)."""
        sign, offset = frame_of(self.mem)
        return sign * self.actual() + offset

    @pos.setter
    def pos(self, value: float) -> None:
        """The simulation owns the position: a write (e.g. by Reboot) changes nothing."""

    @property
    def vel(self) -> float:
        """Velocity of the simulated joint [ticks/s] (register frame)."""
        sign = frame_of(self.mem)[0]
        return sign * self.direction * self.twin.joint_state(self.index)[1] * self._ticks_per_rad

    @vel.setter
    def vel(self, value: float) -> None:
        """The simulation owns the velocity: a write changes nothing."""

    def move(self, dt: float) -> None:
        """Run the simulation ``dt`` seconds further (to the servo's new time)."""
        if dt > 0:
            self.t += dt
            self.twin.advance_to(self.t)

    def stop(self) -> None:
        """Torque went off: nothing to do, the simulated joint goes limp by itself."""

    def goal_written(self) -> None:
        """Goal Position changed: the twin reads it from memory at its next step."""
        self.time_cap = None

    def publish(self) -> None:
        """Write the present-value registers from the simulated joint."""
        mem = self.mem
        q, qd, force = self.twin.joint_state(self.index)
        sign, offset = frame_of(mem)
        d = sign * self.direction
        pos_f = sign * (self._center + (self.direction * q + self.offset_rad)
                        * self._ticks_per_rad) + offset
        vel = d * qd * self._ticks_per_rad
        pos = round(pos_f)
        vel_units = round(vel / self.ticks_per_unit)
        current_a = d * force / self.kt
        limit = (mem[38] | mem[39] << 8) if self._current_limit_item else 1193
        cur = max(-limit, min(limit, round(current_a * 1000.0 / _MA_PER_UNIT)))
        duty = current_a / self.spec.stall_current_a + vel / self.vmax
        pwm = round(885 * max(-1.0, min(1.0, duty))) if mem[64] else 0
        _PRESENT.pack_into(mem, 124, pwm, cur, vel_units, max(-2**31, min(2**31 - 1, pos)))
        mem[140:144] = mem[116:120]
        in_position = abs(_I32.unpack_from(mem, 116)[0] - pos) <= 1
        position_mode = mem[11] in (3, 4, 5) and mem[64] == 1
        saturated = abs(cur) >= limit
        ongoing = position_mode and not saturated and (abs(vel_units) > 0 or not in_position)
        moving = abs(vel_units) > _I32.unpack_from(mem, 24)[0] or ongoing
        mem[122] = 1 if moving else 0
        status = (0x01 if in_position else 0) | (0x02 if ongoing else 0)
        if position_mode and saturated and not in_position:
            status |= 0x08  # following error; profile bits 4-5: 00, a step
        mem[123] = status


class TwinRecorder:
    """Samples of the simulation state: ``(time, qpos)`` every ``every_s`` seconds.

    Args:
        every_s: sampling interval [s] of simulated time (0: every physics step).
        max_samples: oldest samples are dropped beyond this many (the default, an hour at
            100 Hz).

    Attributes:
        every_s: the interval [s].
    """

    def __init__(self, every_s: float = 0.01, max_samples: int = 360_000):
        self.every_s = float(every_s)
        self._t: deque[float] = deque(maxlen=int(max_samples))
        self._q: deque[NDArray[np.float64]] = deque(maxlen=int(max_samples))
        self._next = -math.inf

    def offer(self, t: float, qpos: NDArray[np.float64]) -> None:
        """Keep a copy of ``qpos`` if ``t`` [s] is due."""
        if t + 1e-12 < self._next:
            return
        self._next = t + self.every_s
        self._t.append(t)
        self._q.append(np.array(qpos, dtype=np.float64))

    def __len__(self) -> int:
        return len(self._t)

    @property
    def t(self) -> NDArray[np.float64]:
        """Sample times [s] (simulated time, from the twin's start), shape (N,)."""
        return np.asarray(list(self._t), dtype=np.float64)

    @property
    def qpos(self) -> NDArray[np.float64]:
        """Simulation coordinates at those times, shape (N, nq) (root first)."""
        return np.asarray(list(self._q), dtype=np.float64).reshape(len(self._q), -1)

    def clear(self) -> None:
        """Forget every sample."""
        self._t.clear()
        self._q.clear()
        self._next = -math.inf
