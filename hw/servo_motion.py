"""Motion model of one emulated X-series servo: the shaft and its profile.

:class:`ShaftModel` reads the servo's control-table memory (Torque Enable, Operating Mode,
Drive Mode, Goal Position / Velocity, Profile Acceleration / Velocity, Velocity Limit) and
integrates the shaft:

- position modes (3, 4, 5): Present Position moves toward Goal Position at the speed cap
  min(Profile Velocity, Velocity Limit, the model's no-load speed), solved in closed form
  for any time step; with Profile Acceleration set, a trapezoidal profile (1 ms
  sub-steps); with a time-based profile (Drive Mode bit 2) the move lasts Profile Velocity
  milliseconds;
- velocity mode (1): Present Velocity goes to Goal Velocity (ramped by Profile
  Acceleration), the position integrates it;
- torque off, current mode (0), PWM mode (16) or a tripped Bus Watchdog: the shaft stays.

A mechanical stop (:meth:`ShaftModel.hold`, e.g. a joint pushed against its frame or a
load it cannot lift) confines the shaft to a range of Present Position ticks; :meth:`stall`
holds it where it is. A servo pressing against a stop draws the current its position loop
asks for: PWM = Position P Gain / 128 x position error (ticks), as a fraction of 885 of the
stall current, clamped to Current Limit; its Moving Status reports a following error.

Present Current is otherwise an estimate: the no-load current (0.12 A) scaled by speed,
plus the current that accelerates a load inertia of 0.002 kg m^2 (an OP3 limb), clamped to
Current Limit. Units on the wire: ticks (4096 a turn), 0.229 rpm, 2.69 mA (from the model's
:class:`~hw.control_table.ModelSpec`).

Moving (122) and Moving Status (123) follow the e-manual (X series): Moving is 1 while the
speed exceeds Moving Threshold(24) "or Profile is in progress"; Moving Status bit 0
In-Position, bit 1 Profile Ongoing, bit 3 Following Error, bits 4-5 the velocity profile
chosen at the last Goal Position write: 00 step (Profile Velocity 0), 01 rectangular
(Profile Acceleration 0), 10 triangular (the move is too short to reach Profile Velocity),
11 trapezoidal.
"""

from __future__ import annotations

import math
import struct

from hw.control_table import X_ADDRESS, ModelSpec

__all__ = ["ShaftModel"]

_SUBSTEP_S = 1e-3
_NO_LOAD_CURRENT_A = 0.12
_LOAD_INERTIA = 0.002  # kg m^2
_I32 = struct.Struct("<i")
_A = X_ADDRESS
_TORQUE, _MODE, _DRIVE = _A["torque_enable"], _A["operating_mode"], _A["drive_mode"]
_WATCHDOG, _GOAL, _PRESENT_POS = _A["bus_watchdog"], _A["goal_position"], _A["present_position"]
_GOAL_VEL, _PROFILE_ACC = _A["goal_velocity"], _A["profile_acceleration"]
_PROFILE_VEL, _VEL_LIMIT = _A["profile_velocity"], _A["velocity_limit"]
_CURRENT_LIMIT, _P_GAIN = _A["current_limit"], _A["position_p_gain"]
_MOVING, _MOVING_STATUS = _A["moving"], _A["moving_status"]
_THRESHOLD, _POS_TRAJ = _A["moving_threshold"], _A["position_trajectory"]
_PRESENT_PWM = _A["present_pwm"]
# Velocity Limit and Profile Velocity, Present PWM / Current / Velocity / Position.
_LIMITS = struct.Struct(f"<i{_PROFILE_VEL - _VEL_LIMIT - 4}xi")
_PRESENT = struct.Struct("<hhii")
assert _PRESENT_POS - _PRESENT_PWM == 8, "Present PWM .. Position are contiguous"
_STEP, _RECTANGULAR, _TRIANGULAR, _TRAPEZOIDAL = 0x00, 0x10, 0x20, 0x30


class ShaftModel:
    """Shaft state of one servo, integrated from its control-table memory.

    Args:
        spec: the servo model.
        mem: the servo's control-table memory (shared, read and updated in place).

    Attributes:
        pos: position [ticks].
        vel: velocity [ticks/s].
        time_cap: speed cap of the current time-based move [ticks/s], or ``None``.
    """

    def __init__(self, spec: ModelSpec, mem: bytearray):
        self.spec = spec
        self.mem = mem
        self.pos = float(self.i32(_PRESENT_POS))
        self.vel = 0.0
        self._acc = 0.0
        self.time_cap: float | None = None
        self.stop_range: tuple[float, float] | None = None
        self.pressing = False
        self.profile_bits = _STEP
        self.ticks_per_unit = spec.velocity_unit_rpm / 60.0 * spec.ticks_per_rev
        self._accel_unit = spec.acceleration_unit_rpm2 / 3600.0 * spec.ticks_per_rev
        self.vmax = spec.no_load_speed_rad_s / (2 * math.pi) * spec.ticks_per_rev
        self._rad_per_tick = 2 * math.pi / spec.ticks_per_rev
        self._has_current_limit = "current_limit" in spec.table
        self._published: tuple[float, float, int] | None = None
        self._cap_key: tuple[int, int] | None = None
        self._cap_value = self.vmax

    def hold(self, low: float | None, high: float | None) -> None:
        """Confine the shaft to ``[low, high]`` [Present Position ticks]; ``None``: no stop.

        The shaft is moved into the range at once if it is outside.
        """
        if low is None and high is None:
            self.stop_range = None
            self.pressing = False
            return
        lo = -math.inf if low is None else float(low)
        hi = math.inf if high is None else float(high)
        if lo > hi:
            raise ValueError(f"mechanical stop [{lo}, {hi}] is empty")
        self.stop_range = (lo, hi)
        self.pos = min(max(self.pos, lo), hi)

    def stall(self) -> None:
        """Hold the shaft where it is (a load it cannot move)."""
        self.hold(self.pos, self.pos)

    def _against_stop(self) -> None:
        rng = self.stop_range
        if rng is None:
            self.pressing = False
            return
        lo, hi = rng
        if self.pos < lo or self.pos > hi:
            self.pos = lo if self.pos < lo else hi
            self.vel = 0.0
            self.pressing = True
            return
        self.pressing = False
        if self.vel == 0.0 and self.mem[_TORQUE]:  # standing on a stop, pushed into it?
            push = self._push()
            self.pressing = (push > 0 and self.pos >= hi) or (push < 0 and self.pos <= lo)

    def _push(self) -> float:
        """The direction the controller drives the shaft in (its error), 0 when idle."""
        mem = self.mem
        mode = mem[_MODE]
        if mode == 1:
            return float(self.i32(_GOAL_VEL))
        if mode in (3, 4, 5):
            return self.i32(_GOAL) - self.pos
        return 0.0

    def i32(self, address: int) -> int:
        """The signed 4-byte value at ``address``."""
        return int(_I32.unpack_from(self.mem, address)[0])

    def stop(self) -> None:
        """Stand still where the shaft is."""
        self.vel = 0.0
        self._acc = 0.0

    def invalidate(self) -> None:
        """The present-value registers were overwritten (every publish recomputes them)."""
        self._published = None

    def goal_written(self) -> None:
        """Goal Position changed: choose the profile; start a time-based move if that is on."""
        self.time_cap = None
        mem = self.mem
        pv = self.i32(_PROFILE_VEL)
        if pv <= 0:
            self.profile_bits = _STEP
            return
        pa = self.i32(_PROFILE_ACC)
        time_based = bool(mem[_DRIVE] & 0x04)
        if pa <= 0:
            self.profile_bits = _RECTANGULAR
        elif time_based:  # acceleration time of at least half the move: a triangle
            self.profile_bits = _TRIANGULAR if 2 * pa >= pv else _TRAPEZOIDAL
        else:
            v, a = pv * self.ticks_per_unit, pa * self._accel_unit
            dist = abs(self.i32(_GOAL) - self.pos)
            self.profile_bits = _TRIANGULAR if dist < v * v / a else _TRAPEZOIDAL
        if time_based:
            self.time_cap = max(abs(self.i32(_GOAL) - self.pos) / (pv / 1000.0), 1e-9)

    def _cap(self) -> float:
        if self.time_cap is not None:
            return min(self.time_cap, self.vmax)
        key = _LIMITS.unpack_from(self.mem, _VEL_LIMIT)  # (Velocity Limit, Profile Velocity)
        if key == self._cap_key:
            return self._cap_value
        vl, pv = key
        cap = self.vmax
        if vl > 0:
            cap = min(cap, vl * self.ticks_per_unit)
        if pv > 0:
            cap = min(cap, pv * self.ticks_per_unit)
        self._cap_key, self._cap_value = key, cap
        return cap

    def move(self, dt: float) -> None:
        """Integrate ``dt`` seconds.

        Position modes without Profile Acceleration (the streaming case) are solved in
        closed form: the shaft moves at the speed cap and stops on the goal.
        """
        if dt <= 0:
            return
        mem = self.mem
        mode = mem[_MODE]
        if not mem[_TORQUE] or mode == 0 or mode == 16 or mem[_WATCHDOG] == 0xFF:
            self.stop()
            self.pressing = False
            return
        if self.stop_range is not None:
            self._move(dt)
            self._against_stop()
            return
        self._move(dt)

    def _move(self, dt: float) -> None:
        mem = self.mem
        mode = mem[_MODE]
        v0 = self.vel
        if mode != 1:
            goal = _I32.unpack_from(mem, _GOAL)[0]
            if v0 == 0.0 and self.pos == goal:
                self._acc = 0.0
                return
            if self.time_cap is not None or mem[_DRIVE] & 0x04 or not (
                    mem[_PROFILE_ACC] or mem[_PROFILE_ACC + 1] or mem[_PROFILE_ACC + 2]
                    or mem[_PROFILE_ACC + 3]):
                err = goal - self.pos
                if err == 0.0 and v0 == 0.0:
                    self._acc = 0.0
                    return
                cap = self._cap()
                reach = cap * dt
                if reach < abs(err):
                    self.pos += reach if err > 0 else -reach
                    self.vel = cap if err > 0 else -cap
                else:
                    self.pos += err
                    self.vel = 0.0
                self._acc = (self.vel - v0) / dt
                return
            self._position_mode(dt, self.i32(_PROFILE_ACC) * self._accel_unit)
        else:
            self._velocity_mode(dt, self.i32(_PROFILE_ACC) * self._accel_unit)
        self._acc = (self.vel - v0) / dt

    def _velocity_mode(self, dt: float, acc: float) -> None:
        cap = self._cap()
        target = max(-cap, min(cap, self.i32(_GOAL_VEL) * self.ticks_per_unit))
        if acc <= 0.0 or self.vel == target:
            self.pos += target * dt
            self.vel = target
            return
        ramp = min(dt, abs(target - self.vel) / acc)
        v_end = self.vel + math.copysign(acc * ramp, target - self.vel)
        self.pos += 0.5 * (self.vel + v_end) * ramp + v_end * (dt - ramp)
        self.vel = v_end

    def _position_mode(self, dt: float, acc: float) -> None:
        goal = float(self.i32(_GOAL))
        err = goal - self.pos
        if err == 0.0 and self.vel == 0.0:
            return
        cap = self._cap()
        if acc <= 0.0:
            step = min(abs(err), cap * dt)
            self.pos += math.copysign(step, err)
            self.vel = math.copysign(cap, err) if step < abs(err) else 0.0
            return
        while dt > 0:
            h = min(_SUBSTEP_S, dt)
            dt -= h
            err = goal - self.pos
            if abs(err) < 0.5 and abs(self.vel) < acc * h:
                self.pos, self.vel = goal, 0.0
                return
            v_des = math.copysign(min(cap, math.sqrt(2.0 * acc * abs(err))), err)
            v_new = self.vel + max(-acc * h, min(acc * h, v_des - self.vel))
            self.pos += 0.5 * (self.vel + v_new) * h
            self.vel = v_new

    def current_a(self) -> float:
        """The current the motor draws now [A], signed, clamped to Current Limit."""
        spec, mem = self.spec, self.mem
        if not mem[_TORQUE]:
            return 0.0
        if self.pressing:
            push = self._push()
            if mem[_MODE] == 1:
                frac = 1.0
            else:
                kp = (mem[_P_GAIN] | mem[_P_GAIN + 1] << 8) / 128.0
                frac = min(1.0, kp * abs(push) / spec.pwm_max)
            current = math.copysign(frac * spec.stall_current_a, push)
        else:
            torque = _LOAD_INERTIA * self._acc * self._rad_per_tick
            current = _NO_LOAD_CURRENT_A * (self.vel / self.vmax) + spec.stall_current_a * (
                torque / spec.stall_torque_nm)
        limit = self._current_limit_a()
        return max(-limit, min(limit, current))

    def heat_current_a(self) -> float:
        """The current that heats the winding [A], unsigned.

        It is the current of a shaft pressing against a stop. Free motion (no-load current
        and the acceleration of a light limb) is taken as heat-neutral, which keeps the
        streaming path cheap; a shaft bound to a simulation should report its actuator's
        current instead.
        """
        return abs(self.current_a()) if self.pressing else 0.0

    def _current_limit_a(self) -> float:
        mem = self.mem
        units = (mem[_CURRENT_LIMIT] | mem[_CURRENT_LIMIT + 1] << 8) \
            if self._has_current_limit else self.spec.stall_current_a / self.spec.current_unit_a
        return units * self.spec.current_unit_a

    def publish_position(self) -> None:
        """Write Present Position (132) alone, from the same state :meth:`publish` uses."""
        _I32.pack_into(self.mem, _PRESENT_POS, max(-2**31, min(2**31 - 1, round(self.pos))))

    def publish(self) -> None:
        """Write Present PWM / Current / Velocity / Position, Moving, Moving Status.

        The registers are a function of the shaft's state and the control table now, so
        publishing late (when something reads them) gives what publishing early would.
        """
        mem = self.mem
        goal = _I32.unpack_from(mem, _GOAL)[0]
        spec = self.spec
        vel = self.vel
        pos = round(self.pos)
        vel_units = round(vel / self.ticks_per_unit)
        current_a = self.current_a()
        cur = round(current_a / spec.current_unit_a)
        duty = current_a / spec.stall_current_a if self.pressing else vel / self.vmax
        pwm = round(spec.pwm_max * max(-1.0, min(1.0, duty)))
        _PRESENT.pack_into(mem, _PRESENT_PWM, pwm, cur, vel_units,
                           max(-2**31, min(2**31 - 1, pos)))
        mem[_POS_TRAJ:_POS_TRAJ + 4] = mem[_GOAL:_GOAL + 4]
        in_position = -1 <= goal - pos <= 1
        position_mode = mem[_MODE] in (3, 4, 5) and mem[_TORQUE] == 1
        ongoing = position_mode and not self.pressing and (vel != 0.0 or not in_position)
        moving = abs(vel_units) > _I32.unpack_from(mem, _THRESHOLD)[0] or ongoing
        mem[_MOVING] = 1 if moving else 0
        status = (0x01 if in_position else 0) | (0x02 if ongoing else 0)
        if position_mode:
            status |= self.profile_bits | (0x08 if self.pressing and not in_position else 0)
        mem[_MOVING_STATUS] = status
