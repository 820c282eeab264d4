"""The devices of a virtual bus: its clock, its servos and how packets find them.

:class:`BusDevices` is the part of :class:`~hw.emulator.VirtualBus` that keeps the bus
clock (emulated, or an external ``clock`` callable), the line rate, and the attached
devices with their routing tables: by ID (several devices on one ID collide), by
Secondary ID, and those speaking Protocol 1.0. The tables are rebuilt lazily when a
device's ID, Secondary ID or Protocol Type changes.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from hw.control_table import BAUD_RATES
from hw.emulator_routing import Device
from hw.errors import BusError
from hw.servo_emulator import ServoEmulator
from hw.wire import BusFaults

__all__ = ["BusDevices"]


class BusDevices:
    """Clock, line rate and devices of a virtual bus (see :mod:`hw.emulator`).

    Args:
        baud: the line rate [bit/s].
        clock: a callable returning seconds, or ``None`` for the emulated clock.
    """

    def __init__(self, *, baud: int = 2_000_000, clock: Callable[[], float] | None = None):
        self._clock = clock
        self._t = 0.0
        self.lock = threading.RLock()
        self._baud = 0
        self._baud_code: int | None = None
        self.baud = int(baud)
        self.faults = BusFaults()
        self._servos: dict[int, Device] = {}  # Protocol 2.0 devices by ID (the first of a clash)
        self._all: list[Device] = []  # in attach order, so none is lost to an ID clash
        self._dupes: dict[int, list[Device]] = {}  # IDs that several devices answer to
        self._secondary: dict[int, list[Device]] = {}
        self._protocol1: dict[int, list[Device]] = {}
        self._layout: list[tuple[int, int, int]] = []
        self._layout_dirty = True

    # -- clock -----------------------------------------------------------------------------

    @property
    def external_clock(self) -> bool:
        """Whether time comes from a ``clock`` callable rather than the emulated clock."""
        return self._clock is not None

    def now(self) -> float:
        """Bus time [s]."""
        return self._clock() if self._clock is not None else self._t

    def advance(self, dt: float) -> None:
        """Move the emulated clock forward by ``dt`` seconds.

        Servos catch up lazily: when a packet reaches them, when a register is read with
        :meth:`ServoEmulator.get`, or on :meth:`sync`.

        Raises:
            BusError: the bus runs on an external clock, or ``dt`` is negative.
        """
        if dt < 0:
            raise BusError(f"cannot move the bus clock back by {dt} s")
        self.advance_to(self.now() + dt)

    def advance_to(self, t: float, *, run_servos: bool = False) -> None:
        """Move the emulated clock to ``t`` [s] if that is later.

        Args:
            t: new time [s].
            run_servos: also run every servo's model up to ``t`` now.

        Raises:
            BusError: the bus runs on an external clock.
        """
        if self._clock is not None:
            raise BusError("the bus runs on an external clock; advance() needs clock=None")
        if t > self._t:
            self._t = t
        if run_servos:
            self.sync()

    def sync(self) -> None:
        """Run every servo's model up to the bus time (their registers are then current)."""
        now = self.now()
        for servo in self._all:
            servo.advance(now)

    # -- servos ------------------------------------------------------------------------------

    @property
    def baud(self) -> int:
        """Line rate [bit/s]; servos whose Baud Rate names another rate do not hear."""
        return self._baud

    @baud.setter
    def baud(self, bps: int) -> None:
        self._baud = int(bps)
        self._baud_code = next((c for c, b in BAUD_RATES.items() if b == self._baud), None)

    def _code_for_servos(self) -> int:
        if self._baud_code is None:
            raise BusError(f"bus baud rate {self.baud} is not a Dynamixel rate; "
                           f"use one of {sorted(BAUD_RATES.values())}")
        return self._baud_code

    def _attach(self, servo_id: int, servo: Device) -> None:
        if any(d.id == servo_id for d in self._all):
            raise BusError(f"servo ID {servo_id} is already on the bus")
        servo.set("id", servo_id)
        servo.set("baud_rate", self._code_for_servos())
        servo.clock = self.now
        servo.lock = self.lock
        servo.layout_changed = self._mark_layout
        servo.advance(self.now())
        self._all.append(servo)
        self._mark_layout()
        self._rekey()

    def add_servo(self, servo_id: int, model: str | int = "XM430-W350",
                  **initial_registers: int) -> ServoEmulator:
        """Add a servo; registers by item name, e.g. ``return_delay_time=0``.

        Set ``fast_read = False`` on the servo returned to emulate firmware older than
        Fast Sync / Fast Bulk Read: it does not answer them (a Fast Read stops there), so
        a :class:`~hw.bus.DynamixelBus` in ``"auto"`` mode falls back to Sync Read.
        """
        servo = ServoEmulator(servo_id, model)
        self._attach(servo_id, servo)
        for name, value in initial_registers.items():
            servo.set(name, value)
        self._rekey()
        return servo

    def add_device(self, device: Device) -> Device:
        """Attach another Protocol 2.0 device (e.g. :class:`~hw.opencr.OpenCrEmulator`)."""
        self._attach(device.id, device)
        return device

    def remove_servo(self, servo_id: int) -> Device:
        """Take a servo (or device) off the bus (it keeps its state)."""
        device = self.device(servo_id)
        self._all.remove(device)
        device.layout_changed = None
        self._mark_layout()
        self._rekey()
        device.clock = None
        return device

    @property
    def servos(self) -> dict[int, ServoEmulator]:
        """Servos (not other devices) by current ID, the first attached of a clash."""
        out: dict[int, ServoEmulator] = {}
        for d in self._all:
            if isinstance(d, ServoEmulator):
                out.setdefault(d.id, d)
        return out

    def device(self, servo_id: int) -> Device:
        """The device with ID ``servo_id`` (the first attached, if several share it).

        Raises:
            BusError: no such device.
        """
        for d in self._all:
            if d.id == servo_id:
                return d
        raise BusError(f"no emulated servo with ID {servo_id}; "
                       f"IDs: {sorted(d.id for d in self._all)}")

    def servo(self, servo_id: int) -> ServoEmulator:
        """The servo with ID ``servo_id``.

        Raises:
            BusError: no such servo (or the device there is not a servo).
        """
        device = self.device(servo_id)
        if not isinstance(device, ServoEmulator):
            raise BusError(f"ID {servo_id} is a {type(device).__name__}, not a servo")
        return device

    def goal_history(self, servo_id: int) -> list[tuple[float, int]]:
        """``[(time_s, ticks)]`` of every Goal Position value sent to ``servo_id``."""
        return list(self.servo(servo_id).goal_history)

    def _hears(self, servo: Device) -> bool:
        return servo.baud_code == self._baud_code and servo.id not in self.faults.missing_ids

    def _listening(self, servo_id: int) -> Device | None:
        servo = self._servos.get(servo_id)
        if servo is None or servo.baud_code != self._baud_code or \
                servo_id in self.faults.missing_ids:
            return None
        return servo

    def _all_listening(self, servo_id: int) -> list[Device]:
        """Every Protocol 2.0 device that hears a packet to ``servo_id`` (several: a clash)."""
        group = self._dupes.get(servo_id)
        if group is None:
            servo = self._listening(servo_id)
            return [] if servo is None else [servo]
        return [s for s in group if self._hears(s)]

    def _mark_layout(self) -> None:
        """A device's ID, Secondary ID or Protocol Type may have changed."""
        self._layout_dirty = True

    def _rekey(self) -> None:
        """Rebuild the routing tables when an ID, Secondary ID or Protocol Type changed."""
        if not self._layout_dirty:
            return
        self._layout_dirty = False
        layout = [(d.id, d.secondary_id, d.protocol) for d in self._all]
        if layout == self._layout:
            return
        self._layout = layout
        by_id: dict[int, Device] = {}
        dupes: dict[int, list[Device]] = {}
        secondary: dict[int, list[Device]] = {}
        protocol1: dict[int, list[Device]] = {}
        for device, (i, sec, proto) in zip(self._all, layout, strict=True):
            if proto == 1:
                protocol1.setdefault(i, []).append(device)
                continue
            if i in by_id:
                dupes.setdefault(i, [by_id[i]]).append(device)
            else:
                by_id[i] = device
            if sec <= 252 and sec != i:
                secondary.setdefault(sec, []).append(device)
        self._servos, self._dupes = by_id, dupes
        self._secondary, self._protocol1 = secondary, protocol1
