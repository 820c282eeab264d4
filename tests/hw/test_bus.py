"""One bus test suite, run on every backend.

Backends: the emulator in-process (``EmulatedPortHandler``), the emulator behind a
pseudo-terminal (``PtyBridge``: pyserial and the SDK end to end), and a real port when
``FPCA_ROBOT_PORT`` is set (``FPCA_ROBOT_BAUD``, default 2000000; ``FPCA_ROBOT_IDS``, a
comma list, default: what a scan finds). On a real robot nothing moves: the joint limits
are the servos' own EEPROM limits (so configuring writes none), goals written are the
present positions, and tests that switch torque on skip unless ``FPCA_ROBOT_TORQUE=1``.
Tests that inject faults need the emulator and skip on a real port.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from hw.bus import ADDR, DynamixelBus, LatencyTimerWarning, usb_latency_timer_ms
from hw.emulator import VirtualBus
from hw.errors import BusTimeoutError, PortError, SafetyError, ServoError, ServoHardwareError
from hw.ports import EmulatedPortHandler, PtyBridge
from hw.safety import SafetyGuard
from hw.servo_emulator import OVERLOAD
from hw.units import ServoGroup, ServoSpec

IDS = (1, 2, 3, 4)
REAL_PORT = os.environ.get("FPCA_ROBOT_PORT")
BACKENDS = ["inproc", "pty"] + (["real"] if REAL_PORT else [])


@pytest.fixture(autouse=True)
def no_bus_left_open() -> Iterator[None]:
    """Fail any test that leaves a DynamixelBus open (and close it)."""
    before = set(map(id, DynamixelBus.open_buses()))
    yield
    leaked = [b for b in DynamixelBus.open_buses() if id(b) not in before]
    for bus in leaked:
        bus.close()
    if leaked:
        pytest.fail(f"test left {len(leaked)} bus(es) open: {leaked}")


@dataclass
class Rig:
    """A backend: how to open a bus on it, and the emulator behind it (None if real)."""

    kind: str
    ids: tuple[int, ...]
    vbus: VirtualBus | None
    target: object  # an EmulatedPortHandler, a device path, or a real port name
    baud: int
    bridge: PtyBridge | None = None

    def open(self, **kw: object) -> DynamixelBus:
        target = self.target
        if self.kind == "inproc":
            assert self.vbus is not None
            target = EmulatedPortHandler(self.vbus)
        return DynamixelBus(target, baud=self.baud, **kw)  # type: ignore[arg-type]

    def emulator(self) -> VirtualBus:
        if self.vbus is None:
            pytest.skip("needs the emulator (fault injection)")
        return self.vbus


def _virtual(clock: object = None) -> VirtualBus:
    vbus = VirtualBus(clock=clock)  # type: ignore[arg-type]
    for servo_id in IDS:
        vbus.add_servo(servo_id, present_position=2048 + 100 * servo_id)
    return vbus


@pytest.fixture(params=BACKENDS)
def rig(request: pytest.FixtureRequest) -> Iterator[Rig]:
    kind = request.param
    if kind == "inproc":
        yield Rig(kind, IDS, _virtual(), None, 2_000_000)
    elif kind == "pty":
        vbus = _virtual(time.monotonic)
        with PtyBridge(vbus) as bridge:
            assert bridge.path is not None
            yield Rig(kind, IDS, vbus, bridge.path, 2_000_000, bridge)
    else:
        baud = int(os.environ.get("FPCA_ROBOT_BAUD", "2000000"))
        env_ids = os.environ.get("FPCA_ROBOT_IDS")
        if env_ids:
            ids = tuple(int(i) for i in env_ids.split(","))
        else:
            with DynamixelBus(REAL_PORT, baud=baud, torque_off_on_close=False) as bus:
                ids = tuple(s.servo_id for s in bus.scan())
        if not ids:
            pytest.skip(f"no servo answers on {REAL_PORT}")
        yield Rig(kind, ids, None, REAL_PORT, baud)


def _eventually(check: object, timeout: float = 2.0) -> None:
    """Wait for ``check()`` to hold (the pty bridge delivers bytes on its own thread)."""
    deadline = time.monotonic() + timeout
    while not check():  # type: ignore[operator]
        if time.monotonic() > deadline:
            raise AssertionError(f"{check} did not hold within {timeout} s")
        time.sleep(0.005)


def _group(ids: tuple[int, ...]) -> ServoGroup:
    return ServoGroup(ServoSpec(f"j{i}", i, min_rad=-1.4, max_rad=1.4, max_velocity_rad_s=3.8)
                      for i in ids)


def _real_group(bus: DynamixelBus, ids: tuple[int, ...]) -> ServoGroup:
    """A group whose limits are the servos' own EEPROM limits (configure changes nothing)."""
    specs = []
    for i in ids:
        lo, hi = bus.read(i, ADDR["min_position"], 4), bus.read(i, ADDR["max_position"], 4)
        probe = ServoSpec(f"j{i}", i, min_rad=-3.0, max_rad=3.0)
        specs.append(ServoSpec(f"j{i}", i, model=bus.ping(i).model, min_rad=probe.ticks_to_rad(lo),
                               max_rad=probe.ticks_to_rad(hi), max_velocity_rad_s=3.8))
    return ServoGroup(specs)


def _configured(rig: Rig, **kw: object) -> tuple[DynamixelBus, ServoGroup, SafetyGuard]:
    bus = rig.open(**kw)
    group = _group(rig.ids) if rig.vbus is not None else _real_group(bus, rig.ids)
    guard = SafetyGuard(group, 0.008)
    bus.configure(group, guard)
    return bus, group, guard


def _torque_on(rig: Rig, bus: DynamixelBus, guard: SafetyGuard) -> None:
    """Hold the present pose, then switch torque on (on a real robot only if allowed)."""
    if rig.vbus is None and os.environ.get("FPCA_ROBOT_TORQUE") != "1":
        pytest.skip("switches torque on: set FPCA_ROBOT_TORQUE=1 to allow it on a real robot")
    bus.write_goal_positions(guard.reset(bus.read_present_positions().ticks))
    bus.set_torque(True)


def test_close_is_idempotent_and_a_context_manager(rig: Rig) -> None:
    with rig.open() as bus:
        assert bus.is_open and bus in DynamixelBus.open_buses()
    assert not bus.is_open
    bus.close()
    with pytest.raises(PortError, match="is closed"):
        bus.ping(rig.ids[0])


def test_scan_and_ping_report_model_and_firmware(rig: Rig) -> None:
    with rig.open() as bus:
        found = bus.scan()
        assert [s.servo_id for s in found] == list(rig.ids)
        info = bus.ping(rig.ids[0])
        assert info == found[0]
        if rig.vbus is not None:
            assert info.model_number == 1020 and info.model == "XM430-W350"
            assert info.firmware == rig.vbus.servo(rig.ids[0]).get("firmware_version")


def test_silent_ids_raise_a_timeout_naming_them(rig: Rig) -> None:
    with rig.open(retries=0) as bus:
        with pytest.raises(BusTimeoutError, match="servo id 201 on .* does not answer"):
            bus.ping(201)
        with pytest.raises(BusTimeoutError, match="servo ids 201, 202 do not answer"):
            bus.ping_all([rig.ids[0], 201, 202])
        assert isinstance(BusTimeoutError("x"), TimeoutError)


def test_configure_writes_eeprom_only_where_it_differs(rig: Rig) -> None:
    bus, group, guard = _configured(rig)
    with bus:
        for spec in group.specs:
            assert bus.read(spec.servo_id, ADDR["return_delay"], 1) == 0
            assert bus.read(spec.servo_id, ADDR["operating_mode"], 1) == 3
            assert bus.read(spec.servo_id, ADDR["min_position"], 4) == spec.min_ticks
            assert bus.read(spec.servo_id, ADDR["max_position"], 4) == spec.max_ticks
        # Torque on: configuring again is fine, nothing differs, nothing is written.
        _torque_on(rig, bus, guard)
        bus.configure(group, SafetyGuard(group, 0.008))
        # A different limit would need an EEPROM write: refused with torque on.
        narrower = ServoGroup([ServoSpec(s.name, s.servo_id, s.model, min_rad=s.min_rad + 0.1,
                                         max_rad=s.max_rad - 0.1) for s in group.specs])
        with pytest.raises(ServoError, match=r"joint j\d+ \(id \d+\): torque is on"):
            bus.configure(narrower, SafetyGuard(narrower, 0.008))
        bus.set_torque(False)


def test_model_mismatch_is_refused(rig: Rig) -> None:
    wrong = ServoGroup([ServoSpec("j", rig.ids[0], model="XL430-W250")])
    with rig.open() as bus, pytest.raises(ServoError, match="config says XL430-W250"):
        bus.configure(wrong, SafetyGuard(wrong, 0.008))


def test_goals_pass_the_final_guard_or_are_not_written(rig: Rig) -> None:
    bus, group, guard = _configured(rig)
    with bus:
        hold = guard.reset(bus.read_present_positions().ticks)
        bus.write_goal_positions(hold)
        bad = hold.copy()
        bad[0] += guard.max_step[0] + 5
        if rig.vbus is not None:
            vb = rig.vbus
            _eventually(lambda: len(vb.goal_history(rig.ids[0])) >= 1)
        count = len(rig.vbus.goal_history(rig.ids[0])) if rig.vbus else 0
        with pytest.raises(SafetyError, match="exceeds the limit"):
            bus.write_goal_positions(bad)
        np.testing.assert_array_equal(guard.last_sent, hold)
        if rig.vbus is not None:
            vbus, first = rig.vbus, rig.ids[0]
            _eventually(lambda: len(vbus.goal_history(first)) >= count >= 1)
            assert len(vbus.goal_history(first)) == count
            assert vbus.goal_history(first)[-1][1] == hold[0]
    with rig.open() as unguarded, pytest.raises(ServoError, match="no safety guard"):
        unguarded.write_goal_positions(hold)


def test_streamed_goals_move_the_servos(rig: Rig) -> None:
    vbus = rig.emulator()
    bus, group, guard = _configured(rig)
    with bus:
        _torque_on(rig, bus, guard)
        target = np.full(len(group), 0.3)
        for _ in range(60):
            bus.write_goal_positions(guard.limit(target))
            if rig.kind == "inproc":
                vbus.advance(0.008)
            else:
                time.sleep(0.008)
        want = group.rad_to_ticks(target)
        np.testing.assert_array_equal(guard.last_sent, want)
        deadline = time.monotonic() + 2.0
        while True:
            present = bus.read_present_positions().ticks
            if np.all(np.abs(present - want) <= 1) or time.monotonic() > deadline:
                break
            if rig.kind == "inproc":
                vbus.advance(0.05)
        assert np.all(np.abs(present - want) <= 1)


@pytest.mark.parametrize("mode", ["fast", "sync"])
def test_fast_and_sync_reads_agree(rig: Rig, mode: str) -> None:
    bus, group, _ = _configured(rig, read_mode=mode)
    with bus:
        read = bus.read_present_positions()
        assert read.fast is (mode == "fast")
        assert read.ticks.shape == (len(group),) and not read.alert.any()
        if rig.vbus is not None:
            assert read.ticks.tolist() == [2048 + 100 * i for i in rig.ids]


def test_a_missing_servo_fails_the_read_naming_it(rig: Rig) -> None:
    vbus = rig.emulator()
    bus, _, _ = _configured(rig, read_mode="sync", retries=1)
    with bus:
        vbus.faults.missing_ids.add(3)
        with pytest.raises(BusTimeoutError, match=r"servo id 3 \(j3\)"):
            bus.read_present_positions()
        vbus.faults.missing_ids.clear()
        bus.read_present_positions()


def test_hardware_error_is_named_and_reboot_clears_it(rig: Rig) -> None:
    vbus = rig.emulator()
    bus, _, guard = _configured(rig)
    with bus:
        _torque_on(rig, bus, guard)
        vbus.servo(2).inject_overload()
        read = bus.read_present_positions()
        assert read.alert.tolist() == [i == 2 for i in rig.ids]
        with pytest.raises(ServoHardwareError, match=r"^servo 2 \(j2\) overload \(Hardware "
                           r"Error Status 0x20, on .*\); torque off until it is rebooted$") as err:
            bus.raise_for_alerts(read)
        assert (err.value.servo_id, err.value.status, err.value.joint) == (2, OVERLOAD, "j2")
        assert bus.hardware_errors()[2] == OVERLOAD
        assert bus.read(2, ADDR["torque_enable"], 1) == 0
        bus.reboot(2)
        deadline = time.monotonic() + 2.0
        while True:
            try:
                assert bus.hardware_errors([2]) == {2: 0}
                break
            except BusTimeoutError:
                if time.monotonic() > deadline:
                    raise
        assert not bus.read_present_positions().alert.any()


def test_bounded_retries_ride_over_lost_replies(rig: Rig) -> None:
    vbus = rig.emulator()
    with rig.open(retries=6) as bus:
        vbus.faults.drop_probability = 0.3
        for _ in range(10):
            assert bus.ping(rig.ids[1]).servo_id == rig.ids[1]
        vbus.faults.drop_probability = 1.0
        with pytest.raises(BusTimeoutError):
            bus.read(rig.ids[1], ADDR["torque_enable"], 1)
        vbus.faults.drop_probability = 0.0


def test_a_vanished_port_raises_port_error_and_close_still_works(rig: Rig) -> None:
    vbus = rig.emulator()
    bus, group, guard = _configured(rig)
    hold = guard.reset(bus.read_present_positions().ticks)
    if rig.bridge is not None:
        rig.bridge.vanish()
    else:
        vbus.faults.vanished = True
    with pytest.raises(PortError):
        bus.write_goal_positions(hold)
        bus.read_present_positions(retries=0)
    bus.close()
    bus.close()
    assert not bus.is_open


def test_the_bus_watchdog_stops_a_silent_servo(rig: Rig) -> None:
    vbus = rig.emulator()
    bus, _, guard = _configured(rig)
    with bus:
        _torque_on(rig, bus, guard)
        bus.set_watchdog(2)  # 40 ms
        if rig.kind == "inproc":
            vbus.advance(0.1)
        else:
            time.sleep(0.1)
        vbus.servo(1).advance(vbus.now())
        assert bus.read(1, ADDR["bus_watchdog"], 1) == 0xFF
        bus.set_watchdog(0)
        assert bus.read(1, ADDR["bus_watchdog"], 1) == 0


# -- the e-manual's rules on every backend (issue items 1-4) ----------------------------------
# On a real robot these write EEPROM with torque off and restore it; the broadcast Factory
# Reset test runs there only with FPCA_ROBOT_RESET_TEST=1 and firmware 42 or later.

_TEMP_LIMIT, _HOMING, _MODE = 31, 20, 11


def _reboot_and_wait(bus: DynamixelBus, servo_id: int) -> None:
    bus.reboot(servo_id)
    deadline = time.monotonic() + 2.0
    while True:
        try:
            bus.ping(servo_id)
            return
        except BusTimeoutError:
            if time.monotonic() > deadline:
                raise


def test_broadcast_factory_reset_all_is_ignored_by_firmware_42(rig: Rig) -> None:
    """protocol2.md: a broadcast Factory Reset with option 0xFF "will NOT be activated"
    from X-series firmware 42."""
    with rig.open(torque_off_on_close=False) as bus:
        infos = bus.ping_all(rig.ids)
        if rig.vbus is None and (os.environ.get("FPCA_ROBOT_RESET_TEST") != "1"
                                 or min(i.firmware for i in infos) < 42):
            pytest.skip("set FPCA_ROBOT_RESET_TEST=1 (firmware 42 or later) to try it here")
        bus.packet.factoryReset(bus.port, 0xFE, 0xFF)
        time.sleep(0.05)
        assert [i.servo_id for i in bus.ping_all(rig.ids)] == list(rig.ids)


def test_a_temperature_limit_below_the_temperature_shuts_down_until_reboot(rig: Rig) -> None:
    """Shutdown(63): Overheating (bit 2, in the factory 52) clears Torque Enable; "REBOOT is
    the only method" to clear it; Temperature Limit(31) is the threshold."""
    servo_id = rig.ids[0]
    with rig.open(torque_off_on_close=False) as bus:
        bus.write(servo_id, ADDR["torque_enable"], 1, 0)
        limit = bus.read(servo_id, _TEMP_LIMIT, 1)
        temperature = bus.read(servo_id, 146, 1)
        try:
            bus.write(servo_id, _TEMP_LIMIT, 1, max(0, temperature - 5))
            assert bus.hardware_errors([servo_id])[servo_id] & 0x04
        finally:
            bus.write(servo_id, _TEMP_LIMIT, 1, limit)
        _reboot_and_wait(bus, servo_id)
        assert bus.hardware_errors([servo_id])[servo_id] == 0


def test_present_position_folds_into_one_turn_on_a_switch_to_position_mode(rig: Rig) -> None:
    """Present Position(132) "is reset with the value within 1 rev (0 ~ 4,095) when
    Operating Mode(11) is changed to Position Control Mode"."""
    servo_id = rig.ids[0]
    with rig.open(torque_off_on_close=False) as bus:
        bus.write(servo_id, ADDR["torque_enable"], 1, 0)
        mode = bus.read(servo_id, _MODE, 1)
        try:
            bus.write(servo_id, _MODE, 1, 4)
            if rig.vbus is not None:
                rig.vbus.servo(servo_id).set("present_position", 6644)
            bus.write(servo_id, _MODE, 1, 3)
            present = bus.read(servo_id, ADDR["present_position"], 4)
            assert 0 <= present <= 4095
            if rig.vbus is not None:
                assert present == 6644 - 4096
        finally:
            bus.write(servo_id, _MODE, 1, mode)


def test_homing_offset_shifts_present_position(rig: Rig) -> None:
    """Homing Offset(20): "Present Position(132) = Actual Position + Homing Offset(20)"."""
    servo_id = rig.ids[0]
    with rig.open(torque_off_on_close=False) as bus:
        bus.write(servo_id, ADDR["torque_enable"], 1, 0)
        offset = bus.read(servo_id, _HOMING, 4)
        before = bus.read(servo_id, ADDR["present_position"], 4)
        try:
            bus.write(servo_id, _HOMING, 4, (offset + 100) & 0xFFFFFFFF)
            after = bus.read(servo_id, ADDR["present_position"], 4)
            assert abs(after - before - 100) <= (0 if rig.vbus is not None else 3)
        finally:
            bus.write(servo_id, _HOMING, 4, offset)


def test_unsupported_baud_and_missing_port_are_port_errors() -> None:
    with pytest.raises(PortError, match="baud rate 250000 is not supported"):
        DynamixelBus("/dev/null", baud=250_000)
    with pytest.raises(PortError, match="port /dev/ttyFPCA_nope cannot be opened"):
        DynamixelBus("/dev/ttyFPCA_nope")
    assert isinstance(PortError("x"), OSError)


def test_a_busy_port_is_refused() -> None:
    with PtyBridge(_virtual(time.monotonic)) as bridge:
        assert bridge.path is not None
        with DynamixelBus(bridge.path) as first:
            with pytest.raises(PortError, match="is busy"):
                DynamixelBus(bridge.path)
            assert first.is_open


def test_latency_timer_above_1ms_warns_with_the_fix(tmp_path: Path) -> None:
    timer = tmp_path / "bus/usb-serial/devices/ttyUSB7/latency_timer"
    timer.parent.mkdir(parents=True)
    timer.write_text("16\n")
    assert usb_latency_timer_ms("/dev/ttyUSB7", tmp_path) == 16
    assert usb_latency_timer_ms("/dev/ttyUSB8", tmp_path) is None
    port = EmulatedPortHandler(_virtual(), "/dev/ttyUSB7")
    with pytest.warns(LatencyTimerWarning, match=r"ttyUSB7 is 16 ms.*echo 1 \| sudo tee "
                      r"/sys/bus/usb-serial/devices/ttyUSB7/latency_timer"):
        bus = DynamixelBus(port, sysfs=tmp_path)
    bus.close()
    timer.write_text("1\n")
    with DynamixelBus(EmulatedPortHandler(_virtual(), "/dev/ttyUSB7"), sysfs=tmp_path):
        pass


def test_auto_mode_falls_back_to_sync_read_for_old_firmware() -> None:
    vbus = VirtualBus()
    for servo_id in IDS:
        vbus.add_servo(servo_id, present_position=2048 + 100 * servo_id).fast_read = False
    group = _group(IDS)
    with DynamixelBus(EmulatedPortHandler(vbus), retries=3) as bus:
        assert bus.read_mode == "auto"
        with pytest.warns(UserWarning, match="do not answer Fast Sync Read; using Sync Read"):
            bus.configure(group, SafetyGuard(group, 0.008))
        assert bus.read_mode == "sync"
        read = bus.read_present_positions()
        assert not read.fast and read.ticks.tolist() == [2048 + 100 * i for i in IDS]
    # Servos that answer it: Fast Sync Read is kept, even after lost replies.
    vbus2 = _virtual()
    with DynamixelBus(EmulatedPortHandler(vbus2), retries=3) as bus:
        bus.configure(group, SafetyGuard(group, 0.008))
        assert bus.read_mode == "fast"
        vbus2.faults.drop_probability = 1.0
        for _ in range(4):
            with pytest.raises(BusTimeoutError, match="fast sync read"):
                bus.read_present_positions(retries=1)
        vbus2.faults.drop_probability = 0.0
        assert bus.read_present_positions().fast


def test_one_old_firmware_servo_makes_the_bus_use_sync_read() -> None:
    vbus = _virtual()
    vbus.servo(3).fast_read = False  # a replaced servo with older firmware
    group = _group(IDS)
    with DynamixelBus(EmulatedPortHandler(vbus), retries=1) as bus:
        with pytest.warns(UserWarning, match="do not answer Fast Sync Read; using Sync Read"):
            bus.configure(group, SafetyGuard(group, 0.008))
        assert bus.read_mode == "sync"
        read = bus.read_present_positions()
        assert not read.fast and read.ticks.tolist() == [2048 + 100 * i for i in IDS]
    with DynamixelBus(EmulatedPortHandler(vbus), retries=1, read_mode="fast") as bus:
        bus.configure(group, SafetyGuard(group, 0.008))
        with pytest.raises(BusTimeoutError, match="fast sync read"):
            bus.read_present_positions()
