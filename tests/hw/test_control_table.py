"""Control tables as data: layout invariants and the figures quoted in the design facts."""

from __future__ import annotations

import math

import pytest

from hw.control_table import BAUD_RATES, MODELS, item, items_in_range, model_spec
from hw.errors import BusError


@pytest.mark.parametrize("name", sorted(MODELS))
def test_items_do_not_overlap_and_fit_their_range(name: str) -> None:
    spec = MODELS[name]
    used: dict[int, str] = {}
    for it in spec.table.values():
        assert it.size in (1, 2, 4), it
        assert it.min <= it.default <= it.max or it.name == "secondary_id", it
        assert (it.memory == "EEPROM") == (it.address < 64), it
        bits = 8 * it.size
        lo, hi = (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1) if it.signed else (0, 2**bits - 1)
        assert lo <= it.min and it.max <= hi, it
        for a in range(it.address, it.address + it.size):
            assert a not in used, f"{it.name} overlaps {used[a]} at {a}"
            used[a] = it.name


@pytest.mark.parametrize("name, address, size, default", [
    ("model_number", 0, 2, 1020), ("id", 7, 1, 1), ("baud_rate", 8, 1, 1),
    ("return_delay_time", 9, 1, 250), ("operating_mode", 11, 1, 3),
    ("homing_offset", 20, 4, 0), ("velocity_limit", 44, 4, 200),
    ("max_position_limit", 48, 4, 4095), ("min_position_limit", 52, 4, 0),
    ("shutdown", 63, 1, 52), ("torque_enable", 64, 1, 0), ("status_return_level", 68, 1, 2),
    ("hardware_error_status", 70, 1, 0), ("position_p_gain", 84, 2, 800),
    ("bus_watchdog", 98, 1, 0), ("goal_position", 116, 4, 0), ("realtime_tick", 120, 2, 0),
    ("present_position", 132, 4, 2048), ("present_temperature", 146, 1, 35),
    ("indirect_address_1", 168, 2, 224), ("indirect_data_28", 251, 1, 0),
])
def test_xm430_w350_matches_the_facts(name: str, address: int, size: int, default: int) -> None:
    it = item("XM430-W350", name)
    assert (it.address, it.size) == (address, size)
    if name != "present_position":  # the emulator's resting pose, not a factory value
        assert it.default == default


def test_model_figures() -> None:
    xm = model_spec("XM430-W350")
    assert xm.model_number == 1020 and xm.ticks_per_rev == 4096
    assert xm.stall_torque_nm == pytest.approx(4.1)
    assert xm.no_load_speed_rad_s == pytest.approx(4.817, abs=1e-3)
    assert xm.velocity_unit_rad_s * 200 == pytest.approx(4.796, abs=1e-3)
    xl = model_spec(1060)
    assert xl.name == "XL430-W250" and xl.stall_torque_nm == pytest.approx(1.5)
    assert xl.no_load_speed_rad_s == pytest.approx(61 * 2 * math.pi / 60)  # at 12 V
    assert "current_limit" not in xl.table and 0 not in xl.operating_modes
    assert {model_spec(n).model_number for n in ("XM430-W210", "XM540-W270")} == {1030, 1120}
    assert BAUD_RATES[4] == 2_000_000 and BAUD_RATES[6] == 4_000_000


@pytest.mark.parametrize("name", list(MODELS))
def test_no_load_speed_agrees_with_the_factory_velocity_limit(name: str) -> None:
    """Each model's factory Velocity Limit(44) is its no-load speed at 12 V in 0.229 rpm."""
    spec = model_spec(name)
    limit_rpm = spec.table["velocity_limit"].default * spec.velocity_unit_rpm
    assert limit_rpm == pytest.approx(spec.no_load_speed_rad_s * 60 / (2 * math.pi), rel=0.03)


def test_lookups_by_address_and_name() -> None:
    names = [it.name for it in items_in_range("XM430-W350", 112, 10)]
    assert names == ["profile_velocity", "goal_position", "realtime_tick"]
    assert [it.name for it in items_in_range("XM430-W350", 118, 1)] == ["goal_position"]
    assert items_in_range("XM430-W350", 14, 6) == []


def test_unknown_model_and_item_are_named() -> None:
    with pytest.raises(BusError, match="unknown Dynamixel model 'XM999'.*XM430-W350"):
        model_spec("XM999")
    with pytest.raises(BusError, match="XL430-W250 has no control-table item 'current_limit'"):
        item("XL430-W250", "current_limit")
