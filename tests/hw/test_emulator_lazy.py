"""The emulator's shortcuts change nothing on the wire: lazy servos, old firmware."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hw.emulator import ServoEmulator, VirtualBus
from hw.protocol import BROADCAST_ID, Instruction, PacketParser, decode_packet, encode_instruction
from hw.protocol_forms import (
    bulk_read_params,
    parse_fast_reply,
    read_params,
    sync_read_params,
    sync_write_params,
)
from hw.servo_motion import ShaftModel

I = Instruction  # noqa: E741
IDS = (1, 2, 3)
PRESENT = (120, 28)  # Realtime Tick .. Present Temperature: every present value


def tx(bus: VirtualBus, servo_id: int, inst: int, params: bytes = b"") -> bytes:
    return bus.transact(encode_instruction(servo_id, inst, params))


def _bus(**registers: int) -> VirtualBus:
    # no wire model: both buses keep one clock, moved by advance()
    bus = VirtualBus(wire_model=False)
    for i in IDS:
        servo = bus.add_servo(i, return_delay_time=0, present_position=2048, **registers)
        servo.set("torque_enable", 1)
        servo.set("goal_position", 2048)
    return bus


def _goals(rng: random.Random) -> bytes:
    return sync_write_params(116, 4, [(i, rng.randrange(1800, 2300).to_bytes(4, "little"))
                                      for i in IDS])


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), accel=st.sampled_from([0, 0, 20]),
       profile_velocity=st.sampled_from([0, 0, 50]))
def test_reading_present_position_alone_matches_reading_everything(
        seed: int, accel: int, profile_velocity: int) -> None:
    """Bus A reads Present Position alone (partial refresh), bus B every present value.

    After any sequence of goal writes, reads and waits, both answer the same bytes, and the
    whole control table agrees once bus A's servos are observed.
    """
    regs = {"profile_acceleration": accel, "profile_velocity": profile_velocity}
    a, b = _bus(**regs), _bus(**regs)
    rng = random.Random(seed)
    for _ in range(40):
        action = rng.random()
        if action < 0.4:
            goals = _goals(rng)
            for bus in (a, b):
                tx(bus, BROADCAST_ID, I.SYNC_WRITE, goals)
        elif action < 0.8:
            fast = decode_packet(tx(a, BROADCAST_ID, I.FAST_SYNC_READ,
                                    sync_read_params(132, 4, IDS)))
            full = decode_packet(tx(b, BROADCAST_ID, I.FAST_SYNC_READ,
                                    sync_read_params(*PRESENT, IDS)))
            ticks = [blk.data for blk in parse_fast_reply(fast, [4] * len(IDS))]
            assert ticks == [blk.data[12:16] for blk in parse_fast_reply(full, [28] * len(IDS))]
        elif action < 0.9:
            servo_id = rng.choice(IDS)
            assert tx(a, servo_id, I.READ, read_params(*PRESENT)) == \
                tx(b, servo_id, I.READ, read_params(*PRESENT))
        else:
            dt = rng.choice([1e-4, 0.003, 0.02])
            a.advance(dt)
            b.advance(dt)
    assert a.now() == b.now()
    for i in IDS:
        assert a.servo(i).get("moving_status") == b.servo(i).get("moving_status")
        assert bytes(a.servo(i).mem) == bytes(b.servo(i).mem)


def test_a_goal_written_at_the_instant_of_a_read_does_not_leak_into_that_read() -> None:
    """Without the wire model a read and a write can share one instant: the present values
    of the read are those of that instant, whatever the write does afterwards."""
    buses = [VirtualBus(wire_model=False), VirtualBus(wire_model=False)]
    for bus in buses:
        servo = bus.add_servo(1, present_position=2048)
        servo.set("torque_enable", 1)
        servo.set("goal_position", 2048)
        bus.advance(0.01)
    a, b = buses
    tx(a, BROADCAST_ID, I.FAST_SYNC_READ, sync_read_params(132, 4, [1]))  # position only
    tx(b, BROADCAST_ID, I.FAST_SYNC_READ, sync_read_params(*PRESENT, [1]))  # everything
    write = sync_write_params(116, 4, [(1, (3000).to_bytes(4, "little"))])
    for bus in buses:
        tx(bus, BROADCAST_ID, I.SYNC_WRITE, write)
        assert bus.now() == 0.01
    assert bytes(a.servo(1).mem) == bytes(b.servo(1).mem)
    assert a.servo(1).get("moving_status") == 0x01  # in position, at the read's instant


def test_a_servo_bound_elsewhere_keeps_the_full_refresh() -> None:
    """A replaced shaft (the servo twin's seam) always publishes through its own publish()."""
    calls: list[str] = []

    class CountingShaft(ShaftModel):
        def publish(self) -> None:
            calls.append("publish")
            super().publish()

    bus = VirtualBus(wire_model=False)
    servo = bus.add_servo(1, present_position=1500)
    servo.shaft = CountingShaft(servo.spec, servo.mem)
    servo.shaft.pos = 1500.0
    bus.advance(0.01)
    fast = decode_packet(tx(bus, BROADCAST_ID, I.FAST_SYNC_READ, sync_read_params(132, 4, [1])))
    assert parse_fast_reply(fast, [4])[0].data == (1500).to_bytes(4, "little")
    assert calls == ["publish"]


# -- firmware without Fast Sync Read --------------------------------------------------------


@pytest.fixture
def mixed() -> VirtualBus:
    bus = VirtualBus(wire_model=False)
    for i in (1, 2, 3):
        bus.add_servo(i, present_position=1000 + i).fast_read = i != 2
    return bus


def test_old_firmware_servo_breaks_the_fast_read_chain(mixed: VirtualBus) -> None:
    assert not mixed.servo(2).fast_read and mixed.servo(1).fast_read
    raw = tx(mixed, BROADCAST_ID, I.FAST_SYNC_READ, sync_read_params(132, 4, [1, 2, 3]))
    assert [b.id for b in parse_fast_reply(decode_packet(raw), [4])] == [1]
    raw = tx(mixed, BROADCAST_ID, I.FAST_SYNC_READ, sync_read_params(132, 4, [2, 1, 3]))
    assert raw == b""  # the first listed servo never starts the reply
    raw = tx(mixed, BROADCAST_ID, I.FAST_BULK_READ, bulk_read_params([(3, 132, 4), (2, 132, 4)]))
    assert [b.id for b in parse_fast_reply(decode_packet(raw), [4])] == [3]


def test_old_firmware_servo_still_answers_sync_read_and_hears_the_packet(
        mixed: VirtualBus) -> None:
    out = PacketParser(gap_timeout=None).feed(
        tx(mixed, BROADCAST_ID, I.SYNC_READ, sync_read_params(132, 4, [1, 2, 3])))
    assert [(p.id, int.from_bytes(p.params, "little")) for p in out] == \
        [(1, 1001), (2, 1002), (3, 1003)]
    servo = mixed.servo(2)
    servo.set("torque_enable", 1)
    servo.set("bus_watchdog", 1)  # 20 ms
    for _ in range(5):  # Fast Sync Reads feed its watchdog although it does not answer
        mixed.advance(0.015)
        tx(mixed, BROADCAST_ID, I.FAST_SYNC_READ, sync_read_params(132, 4, [2]))
    assert servo.get("bus_watchdog") == 1


def test_fast_read_flag_defaults_and_constructor() -> None:
    assert VirtualBus(wire_model=False).add_servo(1).fast_read
    old = ServoEmulator(2, "XL430-W250", registers={"return_delay_time": 0}, fast_read=False)
    bus = VirtualBus({2: old})
    assert not bus.servo(2).fast_read and bus.servo(2).get("return_delay_time") == 0
    raw = tx(bus, BROADCAST_ID, I.FAST_SYNC_READ, sync_read_params(132, 4, [2]))
    assert raw == b""
