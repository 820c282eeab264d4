"""One emulated Dynamixel X-series servo: control-table memory, instructions, motion, health.

:class:`ServoEmulator` ``(servo_id=1, model="XM430-W350", *, registers=None)`` holds the
control-table memory of one servo, initialised from the model's defaults
(:mod:`hw.control_table`, checks in :mod:`hw.servo_memory`), and executes the instructions
addressed to it the way X-series firmware does (e-manual, ``docs/en/dxl/x/`` and
``docs/en/dxl/protocol2.md``):

- Write / Reg Write are checked (Data Length, Access, Data Range; see
  :mod:`hw.servo_memory`); a failed write changes nothing.
- Torque Enable going 0 -> 1 sets Goal Position to Present Position (no jump to an old
  goal). With Drive Mode bit 3 ("Torque On by Goal Update") a goal written with torque off
  switches torque on and is carried out. Startup Configuration(60) bit 0 ("Startup Torque
  On") switches torque on at boot (Reboot).
- Homing Offset(20) and Drive Mode bit 0 (reverse) apply ("Present Position = Actual
  Position + Homing Offset"; reverse inverts position, velocity and current), and Present
  Position folds back into one turn on a switch to Position Control Mode, on torque-on in
  it, on Reboot and on Clear (see :mod:`hw.servo_frame`). :attr:`ServoEmulator.actual_position`
  is the physical shaft.
- Hardware errors set Hardware Error Status (70): injected (:meth:`inject_hardware_error`,
  :meth:`inject_overload`), or caused as on the servo: Present Temperature above
  Temperature Limit (31) (overheating, bit 2; the temperature follows the current, see
  :mod:`hw.servo_health`, so a long stall heats the servo to its limit; a shaft bound to a
  simulation heats with the Present Current it publishes), Present Input
  Voltage (144; :meth:`set_input_voltage`) outside Min/Max Voltage Limit (32-34) (bit 0).
  "If those errors are detected, Torque Enable(64) is cleared to '0' ... REBOOT is the only
  method to reset Torque Enable(64) to '1'" for the bits set in Shutdown (63): a Torque
  Enable write of 1 is then accepted but has no effect; every reply carries the Alert bit
  (0x80). Errors stay latched until Reboot, which re-checks the conditions.
- A mechanical stop (:meth:`hold`, :meth:`stall`) blocks the shaft; the servo then presses
  against it with the current its position loop asks for (see :mod:`hw.servo_motion`).
- Reboot and Factory Reset (0xFF all, 0x01 all but ID, 0x02 all but ID and baud rate)
  reply first, then take effect; after an ID write the reply leaves under the old ID.
- Bus Watchdog (98, 1-127 x 20 ms, armed while torque is on): when no packet reaches the
  servo in time, it holds its present position, the register reads 0xFF (-1) and goal writes
  fail with Data Range until 0 is written to it.
- Motion: see :mod:`hw.servo_motion`. Realtime Tick (120) counts milliseconds modulo 32768.

Not modelled: RAM Restore (Startup Configuration bit 1), the Backup instruction, overload
and electrical-shock detection (inject them), encoder errors, the dual-joint mode.

Every Goal Position value a packet carries to the servo (accepted or refused) is recorded
with its time in :attr:`ServoEmulator.goal_history` ``[(time_s, ticks)]``.

``fast_read=False`` (attribute :attr:`ServoEmulator.fast_read`) emulates firmware older than
Fast Sync Read and Fast Bulk Read: the servo hears them but does not answer.

Cost: the servo is lazy. It catches up only when a packet reaches it or a register is
read; the motion and the temperature are solved in closed form where the profile allows;
and the present-value registers are computed only when read. A read of Present Position
alone (the streaming read) computes that register only; the others follow, from the same
state, when anything observes them.

Time is passed in by the caller (the virtual bus) as seconds on its clock; a servo on a
:class:`~hw.emulator.VirtualBus` also catches up with the bus clock whenever :meth:`get`
reads it.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Mapping
from contextlib import AbstractContextManager, nullcontext

from hw.control_table import BAUD_RATES, X_ADDRESS
from hw.errors import BusError
from hw.servo_access import ServoAccess
from hw.servo_frame import fold, frame_of, remap
from hw.servo_health import (
    ELECTRICAL_SHOCK,
    ENCODER_ERROR,
    OVERHEATING,
    OVERLOAD,
    VOLTAGE_ERROR,
    ThermalModel,
    limit_errors,
)
from hw.servo_motion import ShaftModel

__all__ = [
    "ELECTRICAL_SHOCK",
    "ENCODER_ERROR",
    "OVERHEATING",
    "OVERLOAD",
    "VOLTAGE_ERROR",
    "ServoEmulator",
]

_A = X_ADDRESS
_ID, _BAUD, _RDT = _A["id"], _A["baud_rate"], _A["return_delay_time"]
_SECONDARY, _PROTOCOL = _A["secondary_id"], _A["protocol_type"]
_TEMP_LIMIT, _STARTUP, _SHUTDOWN = _A["temperature_limit"], _A["startup_configuration"], \
    _A["shutdown"]
_TORQUE, _SRL = _A["torque_enable"], _A["status_return_level"]
_HW_ERROR, _WATCHDOG = _A["hardware_error_status"], _A["bus_watchdog"]
_GOAL_VEL, _TICK = _A["goal_velocity"], _A["realtime_tick"]
_VOLTAGE, _TEMPERATURE = _A["present_input_voltage"], _A["present_temperature"]
_FIRMWARE = _A["firmware_version"]
_I16 = struct.Struct("<h")
_PRESENT_CURRENT = _A["present_current"]
_PLAIN_PUBLISH = ShaftModel.publish


class ServoEmulator(ServoAccess):
    """One X-series servo.

    Args:
        servo_id: initial ID (0-252).
        model: model name or number (see :data:`hw.control_table.MODELS`).
        registers: initial values by item name, written directly (no checks), e.g.
            ``{"return_delay_time": 0, "present_position": 1024}``.
        fast_read: whether the firmware has Fast Sync Read and Fast Bulk Read; ``False``
            emulates older firmware, which does not answer them (attribute ``fast_read``).

    Attributes:
        thermal: the winding temperature model.

    Raises:
        BusError: unknown model or item, or a bad ID.
    """

    def __init__(self, servo_id: int = 1, model: str | int = "XM430-W350", *,
                 registers: Mapping[str, int] | None = None, fast_read: bool = True):
        super().__init__(model)
        self.fast_read = bool(fast_read)
        self.goal_history: list[tuple[float, int]] = []
        self.clock: Callable[[], float] | None = None
        self.lock: AbstractContextManager[object] = nullcontext()
        self._t: float | None = None
        self._t0 = 0.0
        self._stale = False
        self._partial = False  # only Present Position is current (the rest is stale)
        self._wd_last = 0.0
        self._registered: tuple[int, bytes] | None = None
        self.layout_changed: Callable[[], None] | None = None  # the bus's routing hook
        self.thermal = ThermalModel(self.spec)
        self.shaft = ShaftModel(self.spec, self.mem)
        self._factory_reset(0xFF)
        self._supply = self._raw("present_input_voltage")
        if not 0 <= servo_id <= 252:
            raise BusError(f"servo ID {servo_id} is outside 0-252")
        self._set("id", servo_id)
        for name, value in (registers or {}).items():
            self._set(name, value)
        self.shaft.pos = float(self._get("present_position"))

    # -- registers --------------------------------------------------------------------------

    def _get(self, name: str) -> int:
        self._refresh()
        return self._raw(name)

    def get(self, name: str) -> int:
        """The value of item ``name`` (signed items as signed integers), caught up to now."""
        with self.lock:
            self._catch_up()
            return self._get(name)

    def set(self, name: str, value: int) -> None:
        """Store ``value`` in item ``name`` directly (after catching up), bypassing checks.

        Present Position moves the shaft there, Present Temperature sets the winding
        temperature and Present Input Voltage the supply; limits are then checked.
        """
        with self.lock:
            self._catch_up()
            self._set(name, value)
            if name in ("present_temperature", "present_input_voltage", "temperature_limit",
                        "max_voltage_limit", "min_voltage_limit"):
                self._check_health()

    def _set(self, name: str, value: int) -> None:
        if name == "present_position":
            self.shaft.pos = float(value)
        elif name == "present_temperature":
            self.thermal.temperature_c = float(value)
        elif name == "present_input_voltage":
            self._supply = int(value)
        self._store(name, value)
        if name in ("id", "secondary_id", "protocol_type"):
            self._layout_changed()

    def _layout_changed(self) -> None:
        if self.layout_changed is not None:
            self.layout_changed()

    @property
    def id(self) -> int:
        """Current ID (address 7)."""
        return self.mem[_ID]

    @property
    def baud_code(self) -> int:
        """Current Baud Rate register value (address 8)."""
        return self.mem[_BAUD]

    @property
    def secondary_id(self) -> int:
        """Secondary ID (address 12; 253-255: none)."""
        return self.mem[_SECONDARY]

    @property
    def protocol(self) -> int:
        """Protocol Type (address 13): 1 (Protocol 1.0) or 2."""
        return self.mem[_PROTOCOL]

    @property
    def firmware(self) -> int:
        """Firmware Version (address 6)."""
        return self.mem[_FIRMWARE]

    @property
    def baud(self) -> int:
        """Current baud rate [bit/s] from Baud Rate (address 8)."""
        return BAUD_RATES.get(self.mem[_BAUD], 0)

    @property
    def torque(self) -> bool:
        """Whether Torque Enable is on."""
        return self.mem[_TORQUE] == 1

    @property
    def return_delay_s(self) -> float:
        """Return Delay Time [s] (2 us units)."""
        return self.mem[_RDT] * 2e-6

    @property
    def status_return_level(self) -> int:
        """Status Return Level (0 Ping only, 1 + reads, 2 all)."""
        return self.mem[_SRL]

    @property
    def alert(self) -> bool:
        """Whether Hardware Error Status is non-zero (replies carry the Alert bit)."""
        return self.mem[_HW_ERROR] != 0

    @property
    def actual_position(self) -> float:
        """The physical shaft [ticks, CCW positive]: Present Position without the frame."""
        with self.lock:
            self._catch_up()
            direction, offset = frame_of(self.mem)
            return direction * (self.shaft.pos - offset)

    # -- the physical world -----------------------------------------------------------------

    def _catch_up(self) -> None:
        if self.clock is not None:
            self.advance(self.clock())

    def hold(self, low: float | None, high: float | None) -> None:
        """Put a mechanical stop on the shaft: it stays in ``[low, high]``.

        Bounds are Present Position ticks; ``None`` for no stop on that side (both ``None``
        removes the stop).
        """
        with self.lock:
            self._catch_up()
            self.shaft.hold(low, high)
            self._stale = True

    def stall(self) -> None:
        """Hold the shaft where it is (a load it cannot move); :meth:`release` frees it."""
        with self.lock:
            self._catch_up()
            self.shaft.stall()
            self._stale = True

    def release(self) -> None:
        """Remove a mechanical stop."""
        self.hold(None, None)

    def set_input_voltage(self, volts: float) -> None:
        """Set the supply voltage [V] (Present Input Voltage, 0.1 V units) and check it."""
        self.set("present_input_voltage", round(volts * 10.0))

    # -- errors, reboot, reset ---------------------------------------------------------------

    def _raise_error(self, bits: int) -> None:
        mem = self.mem
        mem[_HW_ERROR] |= bits & 0xFF
        if mem[_SHUTDOWN] & bits:
            mem[_TORQUE] = 0
            self.shaft.stop()
            self._stale = True

    def _check_health(self) -> None:
        self.mem[_TEMPERATURE] = max(0, min(255, round(self.thermal.temperature_c)))
        self.mem[_VOLTAGE:_VOLTAGE + 2] = max(0, min(65535, self._supply)).to_bytes(2, "little")
        bits = limit_errors(self.mem)
        if bits & ~self.mem[_HW_ERROR]:
            self._raise_error(bits)

    def inject_hardware_error(self, bits: int = OVERLOAD) -> None:
        """Raise hardware error ``bits`` (Shutdown bit layout); shutdown if enabled in 63."""
        with self.lock:
            self._catch_up()
            self._raise_error(bits)

    def inject_overload(self) -> None:
        """An overload error (bit 5), which the default Shutdown (52) turns into shutdown."""
        self.inject_hardware_error(OVERLOAD)

    def _factory_reset(self, option: int) -> None:
        keep_id, keep_baud = self.mem[_ID], self.mem[_BAUD]
        before = frame_of(self.mem)
        self._defaults()
        if option in (0x01, 0x02):
            self.mem[_ID] = keep_id
        if option == 0x02:
            self.mem[_BAUD] = keep_baud
        self.shaft.pos = remap(self.shaft.pos, before, frame_of(self.mem))
        self.shaft.invalidate()
        self._layout_changed()

    def reboot(self, now: float) -> None:
        """Reboot: RAM to defaults, errors cleared and re-checked, position in one turn.

        The temperature and the supply voltage are physical and stay. With Startup
        Configuration bit 0 the servo boots with torque on.
        """
        self.advance(now)
        pos = round(fold(self.shaft.pos, frame_of(self.mem), self.spec.ticks_per_rev))
        self._defaults("RAM")
        self._set("present_position", pos)
        self._store("goal_position", pos)
        self.shaft.stop()
        self.shaft.invalidate()
        self.shaft.goal_written()
        self._registered = None
        self._t0 = now
        self._wd_last = now
        self._check_health()
        if self.mem[_STARTUP] & 0x01:
            self._torque_on(now)
        self._stale = True

    # -- time -------------------------------------------------------------------------------

    def advance(self, now: float) -> None:
        """Run the motion, the temperature, the watchdog and the tick up to ``now`` [s].

        The step is split at the instants the Bus Watchdog or the Temperature Limit trip.
        """
        if self._t is None:
            self._t = self._t0 = self._wd_last = now
        if now <= self._t:
            if self._partial:  # the rest of the present values, as of the last read
                self._refresh()
            return
        shaft, mem, thermal = self.shaft, self.mem, self.thermal
        wd = mem[_WATCHDOG]
        bound = type(shaft).publish is not _PLAIN_PUBLISH  # a shaft that is a simulated joint
        if not bound and not shaft.pressing and thermal.temperature_c == thermal.idle_c and (
                not 0 < wd <= 127 or not mem[_TORQUE] or self._wd_last + wd * 0.02 >= now):
            shaft.move(now - self._t)  # nothing can happen on the way: one step
            self._t = now
            self._stale = True
            self._partial = False
            return
        while self._t < now:
            t = self._t
            end, event = now, 0
            wd = mem[_WATCHDOG]
            if 0 < wd <= 127 and mem[_TORQUE]:
                deadline = self._wd_last + wd * 0.02
                if deadline < end:
                    end, event = max(deadline, t), 1
            if not mem[_TORQUE]:
                current = 0.0
            elif bound:  # the current it last published (the simulated actuator's)
                current = abs(_I16.unpack_from(mem, _PRESENT_CURRENT)[0]) * self.spec.current_unit_a
            else:
                current = shaft.heat_current_a()
            if current or thermal.temperature_c != thermal.idle_c:
                if not mem[_HW_ERROR] & OVERHEATING:
                    hot = t + thermal.time_to_reach(mem[_TEMP_LIMIT], current)
                    if hot < end:
                        end, event = max(hot, t), 2
                thermal.heat(end - t, current)
            shaft.move(end - t)
            self._t = end
            if event == 1:
                mem[_WATCHDOG] = 0xFF
                self._store("goal_position", round(shaft.pos))
                shaft.time_cap = None
                mem[_GOAL_VEL:_GOAL_VEL + 4] = bytes(4)
            elif event == 2:
                self._raise_error(OVERHEATING)
        self._stale = True
        self._partial = False

    def _refresh(self) -> None:
        """Bring the present-value registers up to the servo's time (done lazily)."""
        if self._stale and self._t is not None:
            self._stale = self._partial = False
            self.shaft.publish()
            tick = int((self._t - self._t0) * 1000.0) % 32768
            self.mem[_TICK:_TICK + 2] = tick.to_bytes(2, "little")
            self.mem[_TEMPERATURE] = max(0, min(255, round(self.thermal.temperature_c)))
