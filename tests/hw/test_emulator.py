"""The servo emulator and the virtual bus, byte for byte."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hw.emulator import ServoEmulator, VirtualBus
from hw.errors import BusError, PortError
from hw.protocol import (
    BROADCAST_ID,
    Instruction,
    Packet,
    PacketParser,
    decode_packet,
    encode_instruction,
    encode_status,
)
from hw.protocol_forms import (
    bulk_read_params,
    bulk_write_params,
    parse_fast_reply,
    read_params,
    sync_read_params,
    sync_write_params,
    write_params,
)

H = bytes.fromhex
I = Instruction  # noqa: E741

ACCESS, RANGE, LENGTH, INSTR, CRC = 0x07, 0x04, 0x05, 0x02, 0x03


def u32(value: int) -> bytes:
    return (value & 0xFFFFFFFF).to_bytes(4, "little")


def replies(raw: bytes) -> list[Packet]:
    return PacketParser(gap_timeout=None).feed(raw)


def tx(bus: VirtualBus, servo_id: int, inst: int, params: bytes = b"") -> bytes:
    return bus.transact(encode_instruction(servo_id, inst, params))


@pytest.fixture
def bus() -> VirtualBus:
    b = VirtualBus(wire_model=False)
    b.add_servo(1)
    return b


# -- byte-exact replies ------------------------------------------------------------------


def test_ping_reply_is_the_manuals_example() -> None:
    bus = VirtualBus(wire_model=False)
    bus.add_servo(1, "XM430-W210", firmware_version=0x26)
    assert tx(bus, 1, I.PING) == H("FF FF FD 00 01 07 00 55 00 06 04 26 65 5D")


def test_read_and_write_replies_are_the_manuals_examples(bus: VirtualBus) -> None:
    bus.servo(1).set("present_position", 166)
    assert bus.transact(H("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15")) == \
        H("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0")
    assert bus.transact(H("FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89")) == \
        H("FF FF FD 00 01 04 00 55 00 A1 0C")
    assert bus.servo(1).get("goal_position") == 512


@pytest.mark.parametrize("setup, inst, params, error", [
    # EEPROM write with torque on
    ({"torque_enable": 1}, I.WRITE, write_params(48, u32(3000)), ACCESS),
    # read-only item
    ({}, I.WRITE, write_params(132, u32(100)), ACCESS),
    # read past the end of the table
    ({}, I.READ, read_params(660, 4), ACCESS),
    # goal beyond Max Position Limit
    ({"max_position_limit": 3000}, I.WRITE, write_params(116, u32(3001)), RANGE),
    # goal below Min Position Limit (a negative value)
    ({}, I.WRITE, write_params(116, u32(-5)), RANGE),
    # a static range: Status Return Level 3
    ({}, I.WRITE, write_params(68, b"\x03"), RANGE),
    # an operating mode the model does not have
    ({}, I.WRITE, write_params(11, b"\x02"), RANGE),
    # half of a 4-byte item
    ({}, I.WRITE, write_params(116, b"\x00\x08"), LENGTH),
    # Read with 3 parameter bytes
    ({}, I.READ, b"\x84\x00\x04", LENGTH),
    # undefined instruction
    ({}, 0x7F, b"", INSTR),
    # Action with nothing registered
    ({}, I.ACTION, b"", INSTR),
])
def test_error_replies_are_byte_exact(bus: VirtualBus, setup: dict[str, int], inst: int,
                                      params: bytes, error: int) -> None:
    servo = bus.servo(1)
    for name, value in setup.items():
        servo.set(name, value)
    before = bytes(servo.mem)
    assert tx(bus, 1, inst, params) == encode_status(1, error)
    assert bytes(servo.mem[:64]) == before[:64]
    assert servo.get("goal_position") == int.from_bytes(before[116:120], "little")


def test_crc_error_reply(bus: VirtualBus) -> None:
    bad = bytearray(encode_instruction(1, I.WRITE, write_params(65, b"\x01")))
    bad[-1] ^= 0xFF
    assert bus.transact(bytes(bad)) == encode_status(1, CRC)
    assert bus.servo(1).get("led") == 0


def test_status_return_level(bus: VirtualBus) -> None:
    servo = bus.servo(1)
    servo.set("status_return_level", 0)
    assert tx(bus, 1, I.READ, read_params(132, 4)) == b""
    assert decode_packet(tx(bus, 1, I.PING)).params == H("FC 03 2E")
    servo.set("status_return_level", 1)
    assert decode_packet(tx(bus, 1, I.READ, read_params(7, 1))).params == b"\x01"
    assert tx(bus, 1, I.WRITE, write_params(65, b"\x01")) == b""
    assert servo.get("led") == 1


def test_broadcast_ping_answers_in_id_order_and_writes_are_silent() -> None:
    bus = VirtualBus(wire_model=False)
    for i in (5, 2, 9):
        bus.add_servo(i)
    assert [p.id for p in replies(tx(bus, BROADCAST_ID, I.PING))] == [2, 5, 9]
    assert tx(bus, BROADCAST_ID, I.WRITE, write_params(65, b"\x01")) == b""
    assert all(s.get("led") == 1 for s in bus.servos.values())


def test_reg_write_then_action(bus: VirtualBus) -> None:
    servo = bus.servo(1)
    assert tx(bus, 1, I.REG_WRITE, write_params(65, b"\x01")) == encode_status(1, 0)
    assert servo.get("led") == 0 and servo.get("registered_instruction") == 1
    assert tx(bus, BROADCAST_ID, I.ACTION) == b""
    assert servo.get("led") == 1 and servo.get("registered_instruction") == 0


def test_reboot_and_factory_reset(bus: VirtualBus) -> None:
    servo = bus.servo(1)
    tx(bus, 1, I.WRITE, write_params(9, b"\x00"))
    tx(bus, 1, I.WRITE, write_params(64, b"\x01"))
    assert tx(bus, 1, I.REBOOT) == encode_status(1, 0)
    assert servo.get("torque_enable") == 0 and servo.get("return_delay_time") == 0
    tx(bus, 1, I.WRITE, write_params(7, b"\x07"))
    assert tx(bus, 7, I.FACTORY_RESET, b"\x02") == encode_status(7, 0)
    assert servo.id == 7 and servo.get("return_delay_time") == 250
    assert tx(bus, 7, I.FACTORY_RESET, b"\xff") == encode_status(7, 0)
    assert sorted(bus.servos) == [1]
    assert tx(bus, 1, I.PING) == b""  # back at the factory 57,600 bit/s
    bus.baud = 57_600
    assert tx(bus, 1, I.FACTORY_RESET, b"\x05") == encode_status(1, RANGE)


def test_id_change_moves_the_servo() -> None:
    bus = VirtualBus(wire_model=False)
    bus.add_servo(3)
    assert tx(bus, 3, I.WRITE, write_params(7, b"\x0c")) == encode_status(3, 0)
    assert tx(bus, 3, I.PING) == b""
    assert decode_packet(tx(bus, 12, I.PING)).id == 12


def test_an_id_clash_loses_no_servo() -> None:
    bus = VirtualBus(wire_model=False)
    first, second = bus.add_servo(1), bus.add_servo(2)
    tx(bus, 2, I.WRITE, write_params(7, b"\x01"))
    assert bus.servo(1) is first and tx(bus, 2, I.PING) == b""
    tx(bus, BROADCAST_ID, I.WRITE, write_params(65, b"\x01"))
    assert second.get("led") == 1  # it still hears broadcasts
    bus.remove_servo(1)
    assert bus.servo(1) is second


def test_baud_mismatch_is_deaf(bus: VirtualBus) -> None:
    bus.servo(1).set("baud_rate", 3)
    assert tx(bus, 1, I.PING) == b""
    bus.baud = 1_000_000
    assert decode_packet(tx(bus, 1, I.PING)).id == 1


@given(lo=st.integers(0, 4095), hi=st.integers(0, 4095), goal=st.integers(-2**31, 2**31 - 1),
       mode=st.sampled_from([3, 4]))
def test_a_goal_is_accepted_exactly_when_within_limits(lo: int, hi: int, goal: int,
                                                       mode: int) -> None:
    bus = VirtualBus(wire_model=False)
    servo = bus.add_servo(1, min_position_limit=lo, max_position_limit=hi, operating_mode=mode)
    reply = decode_packet(tx(bus, 1, I.WRITE, write_params(116, u32(goal))))
    inside = lo <= goal <= hi if mode == 3 else -1_048_575 <= goal <= 1_048_575
    assert reply.error == (0 if inside else RANGE)
    assert servo.get("goal_position") == (goal if inside else 0)
    assert bus.goal_history(1) == [(0.0, goal)]


def test_xl430_has_no_current_items() -> None:
    bus = VirtualBus(wire_model=False)
    bus.add_servo(1, "XL430-W250")
    assert decode_packet(tx(bus, 1, I.PING)).params == H("24 04 2E")  # model 1060
    assert tx(bus, 1, I.WRITE, write_params(102, b"\x00\x00")) == encode_status(1, ACCESS)
    assert tx(bus, 1, I.WRITE, write_params(11, b"\x00")) == encode_status(1, RANGE)


def test_clear_multi_turn(bus: VirtualBus) -> None:
    bus.servo(1).set("present_position", 3 * 4096 + 100)
    assert tx(bus, 1, I.CLEAR, H("01 44 58 4C 22")) == encode_status(1, 0)
    assert bus.servo(1).get("present_position") == 100
    assert tx(bus, 1, I.CLEAR, H("01 02 03 04 05")) == encode_status(1, RANGE)


def test_a_gap_inside_a_request_drops_it() -> None:
    bus = VirtualBus(wire_model=False)
    bus.add_servo(1)
    ping = encode_instruction(1, I.PING)
    bus.write(ping[:6])
    bus.advance(2e-3)
    bus.write(ping[6:])
    assert bus.pending() == 0
    bus.advance(2e-3)
    assert tx(bus, 1, I.PING) == encode_status(1, 0, H("FC 03 2E"))


# -- hardware errors, shutdown, watchdog ----------------------------------------------------


def test_overload_shutdown_until_reboot(bus: VirtualBus) -> None:
    servo = bus.servo(1)
    tx(bus, 1, I.WRITE, write_params(64, b"\x01"))
    servo.inject_overload()
    assert servo.get("torque_enable") == 0
    ping = decode_packet(tx(bus, 1, I.PING))
    assert ping.error == 0x80
    assert decode_packet(tx(bus, 1, I.READ, read_params(70, 1))).params == b"\x20"
    assert tx(bus, 1, I.WRITE, write_params(64, b"\x01")) == encode_status(1, 0x80)
    assert servo.get("torque_enable") == 0
    tx(bus, 1, I.REBOOT)
    assert tx(bus, 1, I.WRITE, write_params(64, b"\x01")) == encode_status(1, 0)
    assert servo.get("torque_enable") == 1 and servo.get("hardware_error_status") == 0


def test_error_without_shutdown_bit_keeps_torque(bus: VirtualBus) -> None:
    servo = bus.servo(1)
    tx(bus, 1, I.WRITE, write_params(64, b"\x01"))
    servo.inject_hardware_error(0x01)  # voltage: not in the default Shutdown (52)
    assert servo.get("torque_enable") == 1
    assert decode_packet(tx(bus, 1, I.PING)).error == 0x80


def test_bus_watchdog_trips_and_clears(bus: VirtualBus) -> None:
    servo = bus.servo(1)
    tx(bus, 1, I.WRITE, write_params(98, b"\x05"))  # 100 ms
    tx(bus, 1, I.WRITE, write_params(64, b"\x01"))
    tx(bus, 1, I.WRITE, write_params(116, u32(3000)))
    for _ in range(5):  # traffic every 80 ms keeps it fed
        bus.advance(0.08)
        assert decode_packet(tx(bus, 1, I.PING)).error == 0
    assert bus.servo(1).get("bus_watchdog") == 5
    bus.advance(0.15)
    held = decode_packet(tx(bus, 1, I.READ, read_params(132, 4))).params
    assert decode_packet(tx(bus, 1, I.READ, read_params(98, 1))).params == b"\xff"
    bus.advance(0.5)
    assert decode_packet(tx(bus, 1, I.READ, read_params(132, 4))).params == held
    assert tx(bus, 1, I.WRITE, write_params(116, u32(2048))) == encode_status(1, RANGE)
    assert tx(bus, 1, I.WRITE, write_params(98, b"\x00")) == encode_status(1, 0)
    assert tx(bus, 1, I.WRITE, write_params(116, u32(2048))) == encode_status(1, 0)
    assert servo.torque


# -- motion ----------------------------------------------------------------------------------


def _start(bus: VirtualBus, **registers: int) -> ServoEmulator:
    servo = bus.servo(1)
    for name, value in registers.items():
        servo.set(name, value)
    tx(bus, 1, I.WRITE, write_params(64, b"\x01"))
    return servo


def _present(bus: VirtualBus) -> tuple[int, int, int]:
    data = decode_packet(tx(bus, 1, I.READ, read_params(126, 10))).params
    cur = int.from_bytes(data[0:2], "little", signed=True)
    vel = int.from_bytes(data[2:6], "little", signed=True)
    pos = int.from_bytes(data[6:10], "little", signed=True)
    return pos, vel, cur


def test_motion_is_velocity_limited_by_profile_velocity(bus: VirtualBus) -> None:
    _start(bus, profile_velocity=100)  # 100 x 0.229 rpm = 1563 ticks/s
    tx(bus, 1, I.WRITE, write_params(116, u32(3048)))
    bus.advance(0.5)
    pos, vel, cur = _present(bus)
    assert pos == pytest.approx(2048 + 0.5 * 100 * 0.229 / 60 * 4096, abs=2)
    assert vel == 100 and cur > 0
    bus.advance(0.5)
    assert _present(bus)[:2] == (3048, 0)


def test_motion_cap_is_the_no_load_speed(bus: VirtualBus) -> None:
    _start(bus, velocity_limit=1023)
    tx(bus, 1, I.WRITE, write_params(116, u32(4000)))
    bus.advance(0.1)
    pos, vel, _ = _present(bus)
    no_load = 46 / 60 * 4096  # ticks/s
    assert pos - 2048 == pytest.approx(0.1 * no_load, abs=2)
    assert vel == round(no_load / (0.229 / 60 * 4096))


def test_profile_acceleration_ramps_up(bus: VirtualBus) -> None:
    _start(bus, profile_acceleration=20, profile_velocity=200)
    tx(bus, 1, I.WRITE, write_params(116, u32(4000)))
    velocities = []
    for _ in range(20):
        bus.advance(0.02)
        velocities.append(_present(bus)[1])
    steps = [b - a for a, b in zip(velocities, velocities[1:], strict=False)]
    assert max(velocities) <= 200
    assert all(s >= 0 for s in steps) and velocities[0] < 100
    # 20 x 214.577 rev/min^2 = 71.5 rpm/s = 312 units/s: about 6 units per 20 ms
    assert max(steps) <= 8


def test_time_based_profile_reaches_goal_on_time(bus: VirtualBus) -> None:
    _start(bus, drive_mode=4, profile_velocity=400)  # 400 ms
    tx(bus, 1, I.WRITE, write_params(116, u32(2448)))
    bus.advance(0.2)
    assert _present(bus)[0] == pytest.approx(2248, abs=2)
    bus.advance(0.21)
    assert _present(bus)[0] == 2448


def test_velocity_mode(bus: VirtualBus) -> None:
    _start(bus, operating_mode=1)
    assert tx(bus, 1, I.WRITE, write_params(104, u32(300))) == encode_status(1, RANGE)
    tx(bus, 1, I.WRITE, write_params(104, u32(-100)))
    bus.advance(1.0)
    pos, vel, _ = _present(bus)
    assert vel == -100 and pos < 2048 - 1400


def test_torque_off_does_not_move(bus: VirtualBus) -> None:
    tx(bus, 1, I.WRITE, write_params(116, u32(3000)))
    bus.advance(1.0)
    assert _present(bus)[:2] == (2048, 0)


def test_realtime_tick_counts_milliseconds(bus: VirtualBus) -> None:
    t0 = int.from_bytes(decode_packet(tx(bus, 1, I.READ, read_params(120, 2))).params, "little")
    bus.advance(0.25)
    t1 = int.from_bytes(decode_packet(tx(bus, 1, I.READ, read_params(120, 2))).params, "little")
    assert t1 - t0 == 250


# -- group instructions ----------------------------------------------------------------------


@pytest.fixture
def bus4() -> VirtualBus:
    b = VirtualBus(wire_model=False)
    for i in range(1, 5):
        b.add_servo(i, present_position=1000 + i)
    return b


def test_sync_read_one_reply_per_servo_in_order(bus4: VirtualBus) -> None:
    out = replies(tx(bus4, BROADCAST_ID, I.SYNC_READ, sync_read_params(132, 4, [3, 1, 4])))
    assert [(p.id, int.from_bytes(p.params, "little")) for p in out] == \
        [(3, 1003), (1, 1001), (4, 1004)]


def test_fast_sync_read_is_one_packet(bus4: VirtualBus) -> None:
    raw = tx(bus4, BROADCAST_ID, I.FAST_SYNC_READ, sync_read_params(132, 4, [2, 4, 1]))
    pkt = decode_packet(raw)
    assert pkt.id == BROADCAST_ID and len(raw) == 8 + 3 * 8
    blocks = parse_fast_reply(pkt, [4, 4, 4])
    assert [(b.id, int.from_bytes(b.data, "little")) for b in blocks] == \
        [(2, 1002), (4, 1004), (1, 1001)]


def test_fast_sync_read_stops_at_a_missing_servo(bus4: VirtualBus) -> None:
    bus4.faults.missing_ids.add(4)
    raw = tx(bus4, BROADCAST_ID, I.FAST_SYNC_READ, sync_read_params(132, 4, [2, 4, 1]))
    assert [b.id for b in parse_fast_reply(decode_packet(raw), [4])] == [2]


def test_bulk_read_and_fast_bulk_read(bus4: VirtualBus) -> None:
    params = bulk_read_params([(2, 132, 4), (3, 7, 1)])
    out = replies(tx(bus4, BROADCAST_ID, I.BULK_READ, params))
    assert [(p.id, p.params) for p in out] == [(2, u32(1002)), (3, b"\x03")]
    blocks = parse_fast_reply(decode_packet(tx(bus4, BROADCAST_ID, I.FAST_BULK_READ, params)),
                              [4, 1])
    assert [(b.id, b.data) for b in blocks] == [(2, u32(1002)), (3, b"\x03")]


def test_sync_and_bulk_write(bus4: VirtualBus) -> None:
    data = [(i, u32(2000 + i)) for i in (1, 2, 3)]
    assert tx(bus4, BROADCAST_ID, I.SYNC_WRITE, sync_write_params(116, 4, data)) == b""
    assert [bus4.servo(i).get("goal_position") for i in (1, 2, 3, 4)] == [2001, 2002, 2003, 0]
    tx(bus4, BROADCAST_ID, I.BULK_WRITE, bulk_write_params([(4, 116, u32(100)),
                                                            (1, 65, b"\x01")]))
    assert bus4.servo(4).get("goal_position") == 100 and bus4.servo(1).get("led") == 1
    assert [g for _, g in bus4.goal_history(1)] == [2001]
    assert [g for _, g in bus4.goal_history(4)] == [100]


def test_goal_history_records_refused_goals_with_time(bus: VirtualBus) -> None:
    bus.servo(1).set("max_position_limit", 3000)
    bus.advance(0.5)
    tx(bus, 1, I.WRITE, write_params(116, u32(2500)))
    tx(bus, 1, I.WRITE, write_params(116, u32(3500)))
    assert bus.goal_history(1) == [(0.5, 2500), (0.5, 3500)]
    assert bus.servo(1).get("goal_position") == 2500


def test_indirect_address_maps_present_position(bus: VirtualBus) -> None:
    bus.servo(1).set("present_position", 0x01020304)
    for k in range(4):
        tx(bus, 1, I.WRITE, write_params(168 + 2 * k, (132 + k).to_bytes(2, "little")))
    assert decode_packet(tx(bus, 1, I.READ, read_params(224, 4))).params == H("04 03 02 01")


# -- wire model and faults --------------------------------------------------------------------


def test_wire_model_times_request_delay_and_reply() -> None:
    bus = VirtualBus(baud=1_000_000, wire_model=True)
    bus.add_servo(1)  # Return Delay Time 250 = 500 us
    request = encode_instruction(1, I.PING)
    bus.write(request)
    assert bus.now() == pytest.approx(10 * 10e-6)
    assert bus.in_waiting() == 0
    assert bus.arrival_time(14) == pytest.approx(10e-6 * 10 + 500e-6 + 14 * 10e-6)
    bus.advance(500e-6 + 13.5 * 10e-6)
    assert bus.in_waiting() == 13
    bus.advance(6e-6)
    assert bus.read() == encode_status(1, 0, H("FC 03 2E"))


def test_sync_read_wire_time_matches_the_facts() -> None:
    bus = VirtualBus(baud=2_000_000, wire_model=True)
    for i in range(1, 21):
        bus.add_servo(i, return_delay_time=0)
    goals = [(i, u32(2048)) for i in range(1, 21)]
    bus.transact(encode_instruction(BROADCAST_ID, I.SYNC_WRITE,
                                    sync_write_params(116, 4, goals)))
    bus.transact(encode_instruction(BROADCAST_ID, I.SYNC_READ,
                                    sync_read_params(132, 4, range(1, 21))))
    assert bus.now() == pytest.approx(2.24e-3, abs=0.01e-3)


def test_lost_and_corrupted_replies_are_seeded(bus4: VirtualBus) -> None:
    def run(seed: int, drop: float, corrupt: float) -> list[bytes]:
        b = VirtualBus(seed=seed, wire_model=False)
        for i in range(1, 5):
            b.add_servo(i)
        b.faults.drop_probability, b.faults.corrupt_probability = drop, corrupt
        return [tx(b, 1 + k % 4, I.PING) for k in range(40)]

    lost = run(1, 0.5, 0.0)
    assert 5 < sum(r == b"" for r in lost) < 35 and lost == run(1, 0.5, 0.0)
    corrupt = run(2, 0.0, 1.0)
    parser = PacketParser()
    assert all(parser.feed(r) == [] for r in corrupt[:5]) or parser.crc_errors > 0
    assert all(r != encode_status(1 + k % 4, 0, H("FC 03 2E")) for k, r in enumerate(corrupt))


def test_missing_servo_and_extra_latency(bus4: VirtualBus) -> None:
    bus4.faults.missing_ids.add(2)
    assert tx(bus4, 2, I.PING) == b""
    out = replies(tx(bus4, BROADCAST_ID, I.SYNC_READ, sync_read_params(132, 4, [1, 2, 3])))
    assert [p.id for p in out] == [1, 3]
    bus4.faults.extra_latency_s = 0.016
    t0 = bus4.now()
    tx(bus4, 1, I.PING)
    assert bus4.now() - t0 == pytest.approx(0.016)


def test_vanished_port_raises(bus: VirtualBus) -> None:
    bus.faults.vanished = True
    with pytest.raises(PortError, match="vanished"):
        tx(bus, 1, I.PING)
    with pytest.raises(OSError):
        bus.read()


def test_clock_is_injectable() -> None:
    now = [10.0]
    bus = VirtualBus(clock=lambda: now[0], wire_model=False)
    bus.add_servo(1, torque_enable=1, profile_velocity=100)
    tx(bus, 1, I.WRITE, write_params(116, u32(3048)))
    now[0] = 10.5
    assert _present(bus)[0] == pytest.approx(2048 + 781, abs=2)
    assert bus.goal_history(1) == [(10.0, 3048)]
    with pytest.raises(BusError, match="external clock"):
        bus.advance(1.0)


def test_registers_read_through_get_catch_up_with_the_bus_clock(bus: VirtualBus) -> None:
    servo = _start(bus, profile_velocity=100)
    tx(bus, 1, I.WRITE, write_params(116, u32(3048)))
    bus.advance_to(bus.now() + 0.5, run_servos=False)
    assert servo.get("present_position") == pytest.approx(2048 + 781, abs=2)
    assert servo.get("moving") == 1 and servo.get("present_velocity") == 100
    assert bus.remove_servo(1) is servo and servo.clock is None


def test_bad_setup_is_named() -> None:
    with pytest.raises(BusError, match="already on the bus"):
        VirtualBus({1: ServoEmulator(1), 2: ServoEmulator(2)}).add_servo(2)
    with pytest.raises(BusError, match="no emulated servo with ID 9"):
        VirtualBus(wire_model=False).servo(9)
    with pytest.raises(BusError, match="not a Dynamixel rate"):
        VirtualBus(baud=123).add_servo(1)
    with pytest.raises(BusError, match="no control-table item 'goal'"):
        ServoEmulator(registers={"goal": 1})
