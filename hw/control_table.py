"""Dynamixel X-series control tables as data.

Source: ROBOTIS e-manual, X-series pages ``docs/en/dxl/x/xm430-w350.md``,
``xl430-w250.md``, ``xm430-w210.md`` and ``xm540-w270.md`` (control table, firmware 2.x),
and ``../shared/design/facts.md`` for the per-model figures. Addresses below 64 are EEPROM,
writable only with torque off.

Each item is a :class:`ControlItem` (address, size, access, memory area, default, range,
signedness). Items whose range depends on other items (Goal Position within the position
limits, Goal Velocity within the Velocity Limit...) carry their static range here; the
emulator applies the dynamic limits. Item names are snake_case (``goal_position``).

Each model is a :class:`ModelSpec`: model number, ticks per revolution, stall torque,
no-load speed, supported baud rates, the units of its registers, a thermal model and its
table. Look-ups: :func:`model_spec` (by name or number), :func:`item` (by name),
:func:`items_in_range` (by address). :data:`X_ADDRESS` gives every X-series item's address
by name (the layout is the same across the X models), so code that touches memory names
the item instead of a number. :data:`BAUD_RATES` is the one list of line rates in :mod:`hw`.

Per-model figures, at 12 V, from each model's e-manual specification table
(``docs/en/dxl/x/<model>.md``): XM430-W350 4.1 N m, 2.3 A, 46 rpm; XM430-W210 3.0 N m,
2.3 A, 77 rpm; XM540-W270 10.6 N m, 4.4 A, 30 rpm (28 rpm at 11.1 V, 37 rpm at 14.8 V);
XL430-W250 1.5 N m, 1.4 A, 61 rpm (57 rpm is its figure at 11.1 V). The factory Velocity
Limit of each model is its no-load speed in 0.229 rpm units (200, 330, 128, 265), which
checks these figures. Register units from the X-series control table:
Present Current 2.69 mA (the XL430 reports a load instead), velocity 0.229 rpm, Profile
Acceleration 214.577 rev/min^2, PWM 885 = 100 %.

The thermal figures (:attr:`ModelSpec.thermal_resistance_c_w`,
:attr:`ModelSpec.thermal_time_constant_s`) are not in the manual: they are defined here so
that a servo held at its stall current from its idle temperature (35 C) reaches the factory
Temperature Limit (80 C; 72 C for the XL430) in one to two minutes (XM430-W350: 78 s), the
order a stalled X-series servo takes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal

from hw.errors import BusError

__all__ = [
    "BAUD_RATES",
    "ERROR_BITS",
    "X_ADDRESS",
    "MODELS",
    "ControlItem",
    "ModelSpec",
    "item",
    "items_in_range",
    "model_spec",
]


@dataclass(frozen=True)
class ControlItem:
    """One control-table item.

    Attributes:
        name: snake_case name, e.g. ``goal_position``.
        address: first byte address.
        size: size in bytes (1, 2 or 4).
        access: ``"R"`` read-only or ``"RW"``.
        memory: ``"EEPROM"`` (kept across reboot, torque-off writes only) or ``"RAM"``.
        default: value after a factory reset (RAM items: after reboot).
        min: smallest accepted value.
        max: largest accepted value.
        signed: whether the bytes hold a two's-complement value.
    """

    name: str
    address: int
    size: int
    access: Literal["R", "RW"]
    memory: Literal["EEPROM", "RAM"]
    default: int
    min: int
    max: int
    signed: bool = False


#: Baud Rate item (address 8) value -> bits per second.
BAUD_RATES: MappingProxyType[int, int] = MappingProxyType({
    0: 9600, 1: 57600, 2: 115200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000, 6: 4_000_000,
    7: 4_500_000})

#: Hardware Error Status (70) / Shutdown (63) bit -> its name in the e-manual.
ERROR_BITS: MappingProxyType[int, str] = MappingProxyType({
    0x01: "input voltage", 0x04: "overheating", 0x08: "motor encoder",
    0x10: "electrical shock", 0x20: "overload"})

_Row = tuple[str, int, int, str, int, int, int, bool]

# name, address, size, access, default, min, max, signed; memory from the address.
_X_SERIES: tuple[_Row, ...] = (
    ("model_number", 0, 2, "R", 1020, 0, 65535, False),
    ("model_information", 2, 4, "R", 0, 0, 2**32 - 1, False),
    ("firmware_version", 6, 1, "R", 46, 0, 255, False),
    ("id", 7, 1, "RW", 1, 0, 252, False),
    ("baud_rate", 8, 1, "RW", 1, 0, 7, False),
    ("return_delay_time", 9, 1, "RW", 250, 0, 254, False),
    ("drive_mode", 10, 1, "RW", 0, 0, 13, False),
    ("operating_mode", 11, 1, "RW", 3, 0, 16, False),
    ("secondary_id", 12, 1, "RW", 255, 0, 255, False),
    ("protocol_type", 13, 1, "RW", 2, 1, 2, False),
    ("homing_offset", 20, 4, "RW", 0, -1_044_479, 1_044_479, True),
    ("moving_threshold", 24, 4, "RW", 10, 0, 1023, False),
    ("temperature_limit", 31, 1, "RW", 80, 0, 100, False),
    ("max_voltage_limit", 32, 2, "RW", 160, 95, 160, False),
    ("min_voltage_limit", 34, 2, "RW", 95, 95, 160, False),
    ("pwm_limit", 36, 2, "RW", 885, 0, 885, False),
    ("current_limit", 38, 2, "RW", 1193, 0, 1193, False),
    ("velocity_limit", 44, 4, "RW", 200, 0, 1023, False),
    ("max_position_limit", 48, 4, "RW", 4095, 0, 4095, False),
    ("min_position_limit", 52, 4, "RW", 0, 0, 4095, False),
    ("startup_configuration", 60, 1, "RW", 0, 0, 3, False),
    ("shutdown", 63, 1, "RW", 52, 0, 255, False),
    ("torque_enable", 64, 1, "RW", 0, 0, 1, False),
    ("led", 65, 1, "RW", 0, 0, 1, False),
    ("status_return_level", 68, 1, "RW", 2, 0, 2, False),
    ("registered_instruction", 69, 1, "R", 0, 0, 1, False),
    ("hardware_error_status", 70, 1, "R", 0, 0, 255, False),
    ("velocity_i_gain", 76, 2, "RW", 1920, 0, 16383, False),
    ("velocity_p_gain", 78, 2, "RW", 100, 0, 16383, False),
    ("position_d_gain", 80, 2, "RW", 0, 0, 16383, False),
    ("position_i_gain", 82, 2, "RW", 0, 0, 16383, False),
    ("position_p_gain", 84, 2, "RW", 800, 0, 16383, False),
    ("feedforward_2nd_gain", 88, 2, "RW", 0, 0, 16383, False),
    ("feedforward_1st_gain", 90, 2, "RW", 0, 0, 16383, False),
    ("bus_watchdog", 98, 1, "RW", 0, 0, 127, True),
    ("goal_pwm", 100, 2, "RW", 0, -885, 885, True),
    ("goal_current", 102, 2, "RW", 0, -1193, 1193, True),
    ("goal_velocity", 104, 4, "RW", 0, -1023, 1023, True),
    ("profile_acceleration", 108, 4, "RW", 0, 0, 32767, False),
    ("profile_velocity", 112, 4, "RW", 0, 0, 32767, False),
    ("goal_position", 116, 4, "RW", 0, -1_048_575, 1_048_575, True),
    ("realtime_tick", 120, 2, "R", 0, 0, 32767, False),
    ("moving", 122, 1, "R", 0, 0, 1, False),
    ("moving_status", 123, 1, "R", 0, 0, 255, False),
    ("present_pwm", 124, 2, "R", 0, -885, 885, True),
    ("present_current", 126, 2, "R", 0, -32768, 32767, True),
    ("present_velocity", 128, 4, "R", 0, -2**31, 2**31 - 1, True),
    ("present_position", 132, 4, "R", 2048, -2**31, 2**31 - 1, True),
    ("velocity_trajectory", 136, 4, "R", 0, -2**31, 2**31 - 1, True),
    ("position_trajectory", 140, 4, "R", 0, -2**31, 2**31 - 1, True),
    ("present_input_voltage", 144, 2, "R", 120, 0, 65535, False),
    ("present_temperature", 146, 1, "R", 35, 0, 255, False),
    ("backup_ready", 147, 1, "R", 0, 0, 1, False),
)

_INDIRECT_1_28: tuple[_Row, ...] = tuple(
    (f"indirect_address_{n}", 168 + 2 * (n - 1), 2, "RW", 224 + (n - 1), 64, 661, False)
    for n in range(1, 29)) + tuple(
    (f"indirect_data_{n}", 224 + (n - 1), 1, "RW", 0, 0, 255, False) for n in range(1, 29))

_INDIRECT_29_56: tuple[_Row, ...] = tuple(
    (f"indirect_address_{n}", 578 + 2 * (n - 29), 2, "RW", 634 + (n - 29), 64, 661, False)
    for n in range(29, 57)) + tuple(
    (f"indirect_data_{n}", 634 + (n - 29), 1, "RW", 0, 0, 255, False) for n in range(29, 57))


def _build(rows: tuple[_Row, ...], overrides: dict[str, dict[str, int]] | None = None,
           drop: tuple[str, ...] = ()) -> MappingProxyType[str, ControlItem]:
    table: dict[str, ControlItem] = {}
    for name, address, size, access, default, lo, hi, signed in rows:
        if name in drop:
            continue
        fields = {"default": default, "min": lo, "max": hi}
        fields.update((overrides or {}).get(name, {}))
        table[name] = ControlItem(
            name, address, size, "R" if access == "R" else "RW",
            "EEPROM" if address < 64 else "RAM", fields["default"], fields["min"],
            fields["max"], signed)
    return MappingProxyType(table)


@dataclass(frozen=True)
class ModelSpec:
    """Figures and control table of one servo model.

    Attributes:
        name: model name, e.g. ``XM430-W350``.
        model_number: value of Model Number (address 0).
        ticks_per_rev: encoder ticks per output revolution.
        stall_torque_nm: stall torque at 12 V [N m].
        no_load_speed_rad_s: no-load speed at 12 V [rad/s].
        stall_current_a: stall current at 12 V [A].
        operating_modes: accepted values of Operating Mode (address 11).
        baud_rates: accepted Baud Rate values -> bits per second.
        table: items by name.
        current_unit_a: one unit of Present Current / Goal Current / Current Limit [A].
        velocity_unit_rpm: one unit of Present Velocity / Velocity Limit [rev/min].
        acceleration_unit_rpm2: one unit of Profile Acceleration [rev/min^2].
        pwm_max: Goal / Present PWM at 100 % duty.
        supply_voltage_v: nominal supply voltage of the figures above [V].
        idle_temperature_c: temperature of a servo at rest [C] (the emulator's ambient).
        thermal_resistance_c_w: temperature rise per watt of winding loss, at steady
            state [C/W] (defined here, see the module docstring).
        thermal_time_constant_s: time constant of the temperature rise [s] (defined here).
        size: bytes of control-table memory (one past the last address).
    """

    name: str
    model_number: int
    ticks_per_rev: int
    stall_torque_nm: float
    no_load_speed_rad_s: float
    stall_current_a: float
    operating_modes: frozenset[int]
    baud_rates: MappingProxyType[int, int]
    table: MappingProxyType[str, ControlItem]
    current_unit_a: float = 2.69e-3
    velocity_unit_rpm: float = 0.229
    acceleration_unit_rpm2: float = 214.577
    pwm_max: int = 885
    supply_voltage_v: float = 12.0
    idle_temperature_c: float = 35.0
    thermal_resistance_c_w: float = 3.0
    thermal_time_constant_s: float = 100.0

    @property
    def size(self) -> int:
        """Bytes of control-table memory (one past the highest address)."""
        return max(i.address + i.size for i in self.table.values())

    @property
    def velocity_unit_rad_s(self) -> float:
        """One unit of Velocity Limit / Present Velocity (0.229 rpm) [rad/s]."""
        return self.velocity_unit_rpm * 2.0 * math.pi / 60.0

    @property
    def winding_resistance_ohm(self) -> float:
        """Motor winding resistance [ohm]: supply voltage over stall current."""
        return self.supply_voltage_v / self.stall_current_a

    @property
    def torque_constant_nm_a(self) -> float:
        """Output torque per ampere [N m/A]: stall torque over stall current."""
        return self.stall_torque_nm / self.stall_current_a


def _rpm(rpm: float) -> float:
    return rpm * 2.0 * math.pi / 60.0


_XM_MODES = frozenset({0, 1, 3, 4, 5, 16})
_XL_MODES = frozenset({1, 3, 4, 16})
_XM430 = _build(_X_SERIES + _INDIRECT_1_28 + _INDIRECT_29_56)

MODELS: MappingProxyType[str, ModelSpec] = MappingProxyType({
    "XM430-W350": ModelSpec("XM430-W350", 1020, 4096, 4.1, _rpm(46.0), 2.3, _XM_MODES,
                            BAUD_RATES, _XM430),
    "XM430-W210": ModelSpec(
        "XM430-W210", 1030, 4096, 3.0, _rpm(77.0), 2.3, _XM_MODES, BAUD_RATES,
        _build(_X_SERIES + _INDIRECT_1_28 + _INDIRECT_29_56,
               {"model_number": {"default": 1030}, "velocity_limit": {"default": 330}})),
    "XM540-W270": ModelSpec(
        "XM540-W270", 1120, 4096, 10.6, _rpm(30.0), 4.4, _XM_MODES, BAUD_RATES,
        _build(_X_SERIES + _INDIRECT_1_28 + _INDIRECT_29_56,
               {"model_number": {"default": 1120}, "current_limit": {"default": 2047,
                                                                     "max": 2047},
                "goal_current": {"min": -2047, "max": 2047},
                "velocity_limit": {"default": 128}})),
    "XL430-W250": ModelSpec(
        "XL430-W250", 1060, 4096, 1.5, _rpm(61.0), 1.4, _XL_MODES, BAUD_RATES,
        _build(_X_SERIES + _INDIRECT_1_28,
               {"model_number": {"default": 1060}, "temperature_limit": {"default": 72},
                "max_voltage_limit": {"default": 140, "min": 60, "max": 140},
                "min_voltage_limit": {"default": 60, "min": 60, "max": 140},
                "velocity_limit": {"default": 265}, "velocity_i_gain": {"default": 1000},
                "position_p_gain": {"default": 640}, "present_input_voltage": {"default": 111}},
               drop=("current_limit", "goal_current"))),
})

_BY_NUMBER = {spec.model_number: spec for spec in MODELS.values()}

#: Address of every X-series item by name (the same in every model of :data:`MODELS`).
X_ADDRESS: MappingProxyType[str, int] = MappingProxyType(
    {name: it.address for name, it in _XM430.items()})


def model_spec(model: str | int) -> ModelSpec:
    """The :class:`ModelSpec` of a model name (``"XM430-W350"``) or model number (1020).

    Raises:
        BusError: unknown model; the message lists the known ones.
    """
    spec = MODELS.get(model.upper()) if isinstance(model, str) else _BY_NUMBER.get(model)
    if spec is None:
        known = ", ".join(f"{s.name} ({s.model_number})" for s in MODELS.values())
        raise BusError(f"unknown Dynamixel model {model!r}; known: {known}")
    return spec


def item(model: str | int | ModelSpec, name: str) -> ControlItem:
    """The control-table item ``name`` of a model.

    Raises:
        BusError: no such item; the message names the model.
    """
    spec = model if isinstance(model, ModelSpec) else model_spec(model)
    try:
        return spec.table[name]
    except KeyError:
        raise BusError(f"{spec.name} has no control-table item {name!r}") from None


def items_in_range(model: str | int | ModelSpec, address: int, length: int) -> list[ControlItem]:
    """Items that overlap the bytes ``address .. address + length - 1``, by address."""
    spec = model if isinstance(model, ModelSpec) else model_spec(model)
    end = address + length
    return sorted((i for i in spec.table.values()
                   if i.address < end and address < i.address + i.size),
                  key=lambda i: i.address)
