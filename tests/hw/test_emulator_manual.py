"""The emulator against the X-series e-manual, through the real ``dynamixel_sdk``.

Each test sends real packets with ``dynamixel_sdk.PacketHandler`` over the in-process
``EmulatedPortHandler`` (emulated time: deterministic and fast) and states, in its
docstring, the e-manual's rule it checks (``docs/en/dxl/x/xm430-w350.md`` control table
and ``docs/en/dxl/protocol2.md``).
"""

from __future__ import annotations

import logging

import dynamixel_sdk as sdk
import pytest

from hw.emulator import VirtualBus
from hw.ports import EmulatedPortHandler
from hw.servo_emulator import OVERHEATING, VOLTAGE_ERROR

PH = sdk.PacketHandler(2.0)
ALERT = 0x80
A = {"drive_mode": 10, "operating_mode": 11, "secondary_id": 12, "protocol_type": 13,
     "homing_offset": 20, "temperature_limit": 31, "max_voltage_limit": 32,
     "startup_configuration": 60, "shutdown": 63, "torque_enable": 64, "led": 65,
     "hardware_error": 70, "goal_position": 116, "moving": 122, "moving_status": 123,
     "present_current": 126, "present_velocity": 128, "present_position": 132,
     "present_temperature": 146, "profile_acceleration": 108, "profile_velocity": 112,
     "return_delay_time": 9}


def _rig(ids: tuple[int, ...] = (1,), *, wire_model: bool = False,
         **registers: int) -> tuple[VirtualBus, EmulatedPortHandler]:
    bus = VirtualBus(wire_model=wire_model)
    for i in ids:
        bus.add_servo(i, **registers)
    port = EmulatedPortHandler(bus)
    assert port.openPort()
    return bus, port


def _signed(value: int) -> int:
    return value - (1 << 32) if value & 0x80000000 else value


def read(port: EmulatedPortHandler, servo_id: int, name: str, size: int = 1) -> int:
    fn = {1: PH.read1ByteTxRx, 2: PH.read2ByteTxRx, 4: PH.read4ByteTxRx}[size]
    value, result, _ = fn(port, servo_id, A[name])
    assert result == sdk.COMM_SUCCESS, PH.getTxRxResult(result)
    return _signed(value) if size == 4 else (value - 65536 if size == 2 and value & 0x8000
                                              else value)


def write(port: EmulatedPortHandler, servo_id: int, name: str, value: int,
          size: int = 1) -> int:
    """Write and return the status ERR byte."""
    fn = {1: PH.write1ByteTxRx, 2: PH.write2ByteTxRx, 4: PH.write4ByteTxRx}[size]
    result, error = fn(port, servo_id, A[name], value & 0xFFFFFFFF)
    assert result == sdk.COMM_SUCCESS, PH.getTxRxResult(result)
    return int(error)


# -- 1. broadcast Factory Reset ------------------------------------------------------------


def test_broadcast_factory_reset_all_is_ignored_from_firmware_42() -> None:
    """protocol2.md, Factory Reset: "In case of when Packet ID is a Broadcast ID 0xFE and
    Option is Reset All 0xFF, Factory Reset Instruction(0x06) will NOT be activated. This
    feature is applied from ... X-series FW42 or above." Other options still apply."""
    bus, port = _rig((1, 2, 3), return_delay_time=0)
    old = bus.servo(3)
    old.set("firmware_version", 41)
    PH.factoryReset(port, sdk.BROADCAST_ID, 0xFF)
    assert [PH.ping(port, i)[1] for i in (1, 2)] == [sdk.COMM_SUCCESS] * 2
    assert PH.ping(port, 3)[1] != sdk.COMM_SUCCESS  # firmware 41: reset to ID 1, 57600
    assert old.id == 1 and old.baud == 57_600
    PH.factoryReset(port, sdk.BROADCAST_ID, 0x02)  # all but ID and baud rate: carried out
    assert read(port, 2, "return_delay_time") == 250
    assert bus.servo(2).id == 2


# -- 2. hardware errors caused over the bus, and heat -----------------------------------------


def test_a_temperature_limit_below_the_temperature_trips_overheating_shutdown() -> None:
    """Shutdown(63): "If those errors are detected, Torque Enable(64) is cleared to '0' ...
    REBOOT is the only method to reset Torque Enable(64) to '1'. Check Alert Bit(0x80) in an
    error field of Status Packet"; Overheating (bit 2, in the default 52) "Detects that
    internal temperature exceeds the configured operating temperature"."""
    _, port = _rig()
    assert read(port, 1, "present_temperature") == 35
    assert write(port, 1, "temperature_limit", 30) == ALERT  # the reply already alerts
    assert read(port, 1, "hardware_error") == OVERHEATING
    assert write(port, 1, "torque_enable", 1) == ALERT
    assert read(port, 1, "torque_enable") == 0
    assert write(port, 1, "temperature_limit", 80) == ALERT  # latched until reboot
    assert PH.reboot(port, 1) == (sdk.COMM_SUCCESS, ALERT)  # answered, then rebooted
    assert read(port, 1, "hardware_error") == 0
    assert write(port, 1, "torque_enable", 1) == 0 and read(port, 1, "torque_enable") == 1


def test_a_max_voltage_limit_below_the_supply_alerts_and_shuts_down_only_if_enabled() -> None:
    """Input Voltage Error (bit 0) "Detects that input voltage exceeds the configured
    operating voltage"; it is not in the default Shutdown (52), so torque stays on but the
    Alert bit is set; with bit 0 in Shutdown, torque goes off."""
    bus, port = _rig()
    assert write(port, 1, "max_voltage_limit", 110, 2) == ALERT  # 11.0 V < 12.0 V
    assert read(port, 1, "hardware_error") == VOLTAGE_ERROR
    assert write(port, 1, "torque_enable", 1) == ALERT and read(port, 1, "torque_enable") == 1
    assert write(port, 1, "torque_enable", 0) == ALERT
    assert write(port, 1, "shutdown", 52 | VOLTAGE_ERROR) == ALERT
    PH.reboot(port, 1)
    assert read(port, 1, "hardware_error") == VOLTAGE_ERROR  # still over: re-detected
    assert write(port, 1, "torque_enable", 1) == ALERT and read(port, 1, "torque_enable") == 0
    bus.servo(1).set_input_voltage(10.8)
    write(port, 1, "max_voltage_limit", 160, 2)
    PH.reboot(port, 1)
    assert read(port, 1, "hardware_error") == 0


def test_a_long_stall_heats_the_servo_to_its_limit_and_it_shuts_down() -> None:
    """Temperature Limit(31), 80 C: a stalled servo draws its stall current; the heat brings
    Present Temperature(146) past the limit, then Overheating shuts it down (Torque Enable 0,
    Alert bit), and without current it cools again."""
    bus, port = _rig()
    servo = bus.servo(1)
    write(port, 1, "torque_enable", 1)
    servo.stall()
    write(port, 1, "goal_position", 2048 + 500, 4)
    bus.advance(1.0)
    amps = read(port, 1, "present_current", 2) * 2.69e-3
    assert amps == pytest.approx(servo.spec.stall_current_a, rel=0.01)
    assert read(port, 1, "moving_status") & 0x08  # following error: the shaft does not follow
    trip = None
    for second in range(2, 200):
        bus.advance(1.0)
        if PH.ping(port, 1)[2] & ALERT:
            trip = second
            break
        assert read(port, 1, "present_temperature") <= 80
    assert trip is not None and 70 <= trip <= 85  # 78 s for the XM430-W350 (control_table.py)
    assert read(port, 1, "hardware_error") == OVERHEATING
    assert read(port, 1, "torque_enable") == 0 and read(port, 1, "present_temperature") >= 79
    bus.advance(600.0)
    assert read(port, 1, "present_temperature") < 40
    PH.reboot(port, 1)
    assert read(port, 1, "hardware_error") == 0


# -- 3. multi-turn folding ------------------------------------------------------------------


def test_present_position_folds_into_one_turn_as_the_manual_lists() -> None:
    """Present Position(132) "is reset with the value within 1 rev (0 ~ 4,095) when Operating
    Mode(11) is changed to Position Control Mode", "when Torque is turned on in Position
    Control Mode" and when the servo is rebooted; "Reset Present Position(132) value can be
    affected by Homing Offset(20)". A goal afterwards takes the short way."""
    bus, port = _rig(operating_mode=4, profile_velocity=0)
    servo = bus.servo(1)
    servo.set("present_position", 6644)
    assert write(port, 1, "operating_mode", 3) == 0
    assert read(port, 1, "present_position", 4) == 6644 - 4096
    write(port, 1, "torque_enable", 1)
    write(port, 1, "goal_position", 2548 - 952, 4)
    bus.advance(0.35)  # 952 ticks at the no-load speed (3140 ticks/s) take 0.30 s; 5048: 1.6 s
    assert read(port, 1, "present_position", 4) == 1596

    write(port, 1, "torque_enable", 0)
    servo.set("present_position", 7548)  # torque off: multi-turn
    assert read(port, 1, "present_position", 4) == 7548
    write(port, 1, "torque_enable", 1)
    assert read(port, 1, "present_position", 4) == 7548 - 4096

    write(port, 1, "torque_enable", 0)
    write(port, 1, "operating_mode", 4)
    write(port, 1, "homing_offset", 100, 4)
    servo.set("present_position", 12144)
    PH.reboot(port, 1)
    assert read(port, 1, "present_position", 4) == (12144 - 100) % 4096 + 100


# -- 4. Homing Offset and reverse mode -----------------------------------------------------------


def test_homing_offset_and_reverse_mode_apply_to_every_reading() -> None:
    """Homing Offset(20): "Present Position(132) = Actual Position + Homing Offset(20)";
    Drive Mode(10) bit 0: "[1] Reverse Mode: CCW(Negative), CW(Positive)" so position,
    velocity and current are inverted; "the sign of Homing Offset value will not be
    reversed"."""
    bus, port = _rig(operating_mode=4, present_position=1000, profile_velocity=50,
                     profile_acceleration=20)
    servo = bus.servo(1)
    write(port, 1, "homing_offset", 100, 4)
    assert read(port, 1, "present_position", 4) == 1100 and servo.actual_position == 1000
    write(port, 1, "torque_enable", 1)
    write(port, 1, "goal_position", 1500, 4)
    bus.advance(3.0)
    assert read(port, 1, "present_position", 4) == 1500 and servo.actual_position == 1400
    write(port, 1, "torque_enable", 0)
    write(port, 1, "drive_mode", 1)
    assert read(port, 1, "present_position", 4) == -1400 + 100
    write(port, 1, "torque_enable", 1)
    write(port, 1, "goal_position", -300, 4)  # up in the register frame
    bus.advance(0.2)
    assert read(port, 1, "present_velocity", 4) > 0
    assert read(port, 1, "present_current", 2) > 0  # accelerating up (register frame)
    assert servo.actual_position < 1400  # the shaft turns the other way
    bus.advance(5.0)
    assert read(port, 1, "present_position", 4) == -300 and servo.actual_position == 400


# -- 5. torque on by goal update, startup torque ---------------------------------------------------


def test_torque_on_by_goal_update_and_startup_torque_on() -> None:
    """Drive Mode(10) bit 3 "Torque On by Goal Update": "If the value of Torque Enable(64) is
    '0' and the command is given, the Torque Enable(64) switches to '1' and perform the
    command"; Startup Configuration(60) bit 0 "Startup Torque On": torque on at boot."""
    bus, port = _rig()
    servo = bus.servo(1)
    write(port, 1, "goal_position", 3000, 4)
    bus.advance(1.0)
    assert read(port, 1, "torque_enable") == 0 and read(port, 1, "present_position", 4) == 2048
    write(port, 1, "drive_mode", 0x08)
    assert write(port, 1, "goal_position", 2500, 4) == 0
    assert read(port, 1, "torque_enable") == 1
    bus.advance(1.0)
    assert read(port, 1, "present_position", 4) == 2500
    write(port, 1, "torque_enable", 0)
    write(port, 1, "startup_configuration", 1)
    PH.reboot(port, 1)
    assert read(port, 1, "torque_enable") == 1
    assert read(port, 1, "goal_position", 4) == 2500 and servo.torque


# -- 6. Secondary ID ---------------------------------------------------------------------------


def test_a_write_to_a_secondary_id_reaches_the_group_without_a_reply() -> None:
    """Secondary ID(12): "devices with the same Secondary ID value form a group"; "ID(7) has a
    higher priority"; "The EEPROM area of the Control Table cannot be modified with Secondary
    ID(12)"; "If Instruction Packet ID is the same as Secondary ID(12), the Status Packet will
    not be returned"."""
    bus, port = _rig((1, 2, 3, 7))
    for i in (1, 2):
        write(port, i, "secondary_id", 5)
    write(port, 3, "secondary_id", 7)
    result, _ = PH.write1ByteTxRx(port, 5, A["led"], 1)
    assert result == sdk.COMM_RX_TIMEOUT  # no status packet
    assert [bus.servo(i).get("led") for i in (1, 2, 3, 7)] == [1, 1, 0, 0]
    PH.write1ByteTxOnly(port, 5, A["return_delay_time"], 0)  # EEPROM: refused
    assert bus.servo(1).get("return_delay_time") == 250
    assert write(port, 7, "led", 1) == 0  # ID 7 answers; servo 3 (secondary 7) follows
    assert bus.servo(3).get("led") == 1


# -- 7. the wire model is the default --------------------------------------------------------


def test_the_default_bus_answers_after_the_return_delay_time() -> None:
    """Return Delay Time(9): "the delay time ... to return the Status Packet", 2 us units,
    factory 250 = 500 us; at 2 Mbps a byte takes 5 us (8N1)."""
    bus = VirtualBus()
    bus.add_servo(1)
    port = EmulatedPortHandler(bus)
    port.openPort()
    t0 = bus.now()
    assert PH.ping(port, 1)[1] == sdk.COMM_SUCCESS
    assert bus.now() - t0 == pytest.approx((10 + 14) * 5e-6 + 500e-6, abs=6e-6)
    fast = VirtualBus(wire_model=False)
    fast.add_servo(1)
    port = EmulatedPortHandler(fast)
    port.openPort()
    assert PH.ping(port, 1)[1] == sdk.COMM_SUCCESS and fast.now() < 1e-6


# -- 8. Protocol Type, Moving Status, duplicate IDs ----------------------------------------------


def test_protocol_type_1_makes_the_servo_speak_protocol_1() -> None:
    """Protocol Type(13): "1: Protocol 1.0, 2: Protocol 2.0"; after the change the servo
    answers Protocol 1.0 packets only."""
    bus, port = _rig((1, 2))
    assert write(port, 1, "protocol_type", 1) == 0  # the reply is still Protocol 2.0
    assert PH.ping(port, 1)[1] == sdk.COMM_RX_TIMEOUT
    ph1 = sdk.PacketHandler(1.0)
    model, result, error = ph1.ping(port, 1)
    assert (model, result, error) == (1020, sdk.COMM_SUCCESS, 0)
    assert ph1.write1ByteTxRx(port, 1, A["led"], 1) == (sdk.COMM_SUCCESS, 0)
    assert ph1.read1ByteTxRx(port, 1, A["led"]) == (1, sdk.COMM_SUCCESS, 0)
    assert ph1.write1ByteTxRx(port, 1, A["operating_mode"], 2)[1] == 0x08  # 1.0 Range Error
    assert ph1.ping(port, 2)[1] == sdk.COMM_RX_TIMEOUT and PH.ping(port, 2)[1] == 0
    sync = sdk.GroupSyncWrite(port, ph1, A["led"], 1)  # a Protocol 1.0 Sync Write
    assert sync.addParam(1, [0]) and sync.txPacket() == sdk.COMM_SUCCESS
    assert bus.servo(1).get("led") == 0
    bad = bytearray(b"\xff\xff\x01\x02\x01\x00")  # Ping with a wrong checksum
    bus.clear_input()
    bus.write(bytes(bad))
    bus.advance(0.01)
    assert bus.read() == b"\xff\xff\x01\x02\x10\xec"  # 1.0 Checksum Error (bit 4)
    assert ph1.write1ByteTxRx(port, 1, A["protocol_type"], 2) == (sdk.COMM_SUCCESS, 0)
    assert PH.ping(port, 1)[1] == sdk.COMM_SUCCESS


@pytest.mark.parametrize("pv, pa, distance, bits", [
    (0, 0, 1000, 0x00),     # Profile Velocity 0: step
    (100, 0, 1000, 0x10),   # no acceleration: rectangular
    (100, 5, 1000, 0x20),   # the move is too short to reach Profile Velocity: triangular
    (50, 100, 2000, 0x30),  # trapezoidal
])
def test_moving_status_reports_the_profile_and_its_progress(pv: int, pa: int, distance: int,
                                                            bits: int) -> None:
    """Moving Status(123): bits 4-5 "11 Trapezoidal, 10 Triangular, 01 Rectangular, 00
    Profile not used (Step)"; bit 1 "Profile Ongoing"; bit 0 In-Position; Moving(122) is 1
    "while Profile is in progress"."""
    bus, port = _rig(profile_velocity=pv, profile_acceleration=pa)
    write(port, 1, "torque_enable", 1)
    write(port, 1, "goal_position", 2048 + distance, 4)
    bus.advance(0.01)
    status = read(port, 1, "moving_status")
    assert status & 0x30 == bits and status & 0x03 == 0x02 and read(port, 1, "moving") == 1
    bus.advance(10.0)
    assert read(port, 1, "moving_status") == bits | 0x01 and read(port, 1, "moving") == 0


def test_duplicate_ids_collide_instead_of_answering_cleanly() -> None:
    """Two servos on one ID both execute what is sent to it and answer at once: the host
    receives a garbled packet, as on a real bus."""
    bus, port = _rig((1, 2), return_delay_time=0)
    assert write(port, 2, "led", 0) == 0
    PH.write1ByteTxOnly(port, 2, 7, 1)  # servo 2 becomes ID 1
    assert PH.ping(port, 1)[1] in (sdk.COMM_RX_CORRUPT, sdk.COMM_RX_TIMEOUT, sdk.COMM_RX_FAIL)
    PH.write1ByteTxOnly(port, 1, A["led"], 1)
    assert [s.get("led") for s in bus._all] == [1, 1]  # noqa: SLF001 - both on one ID
    assert bus.stats["collisions"] >= 1


# -- 9. what the SDK sends, and what the emulator drops --------------------------------------


def test_an_unstuffed_header_in_the_parameters_is_dropped_and_logged(
        caplog: pytest.LogCaptureFixture) -> None:
    """protocol2.md, Processing Order of Transmission: "When the pattern 0xFF 0xFF 0xFD
    appears, add Byte Stuffing (0xFD)". dynamixel_sdk 4.1.0's Python ``txPacket`` calls
    ``addStuffing`` but keeps the unstuffed list when stuffing lengthens it, so the bytes go
    out unstuffed; the servo drops such a packet, and the emulator says so in its log."""
    bus, port = _rig()
    sent: list[bytes] = []
    original = bus.write

    def spy(data: bytes) -> int:
        sent.append(bytes(data))
        return original(data)

    bus.write = spy  # type: ignore[method-assign]
    with caplog.at_level(logging.WARNING, logger="hw.emulator"):
        result, _ = PH.writeTxRx(port, 1, 224, 4, [0xFF, 0xFF, 0xFD, 0x01])
    assert result == sdk.COMM_RX_TIMEOUT
    assert b"\xff\xff\xfd\x01" in sent[0] and b"\xff\xff\xfd\xfd" not in sent[0]
    assert bus.servo(1).get("indirect_data_1") == 0
    assert any("unstuffed FF FF FD" in r.message and "ID 1" in r.message
               for r in caplog.records)


def test_a_shaft_bound_to_a_simulation_heats_with_the_current_it_publishes() -> None:
    """The temperature follows the current also when the shaft is a simulated joint (the
    servo twin): its published Present Current(126) is the heating current."""
    from hw.servo_motion import ShaftModel

    class HeldJoint(ShaftModel):  # a joint that holds a load at the stall current
        def publish(self) -> None:
            super().publish()
            self.mem[126:128] = round(2.3 / 2.69e-3).to_bytes(2, "little", signed=True)

    bus, port = _rig()
    servo = bus.servo(1)
    servo.shaft = HeldJoint(servo.spec, servo.mem)
    write(port, 1, "torque_enable", 1)
    read(port, 1, "present_current", 2)  # published once
    bus.advance(60.0)
    assert 70 <= read(port, 1, "present_temperature") <= 80
    bus.advance(30.0)
    assert read(port, 1, "hardware_error") == OVERHEATING and read(port, 1, "torque_enable") == 0
