"""Control-table memory of one emulated X-series servo, with the firmware's access checks.

:class:`ServoMemory` holds the bytes of a model's control table (:mod:`hw.control_table`)
and answers the questions every instruction asks of them:

- reads, with Indirect Data 1-28 (224-251) and 29-56 (634-661, XM models) read through
  their Indirect Address items; a read past the table is an Access error, of 0 bytes a Data
  Length error;
- write checks, in the firmware's order: Data Length (the bytes must cover whole items),
  Access (read-only or undefined bytes, EEPROM with torque on), Data Range (static ranges,
  Goal Position within Min/Max Position Limit in position mode, goals within the PWM /
  Current / Velocity limits, a supported Baud Rate and Operating Mode, any goal while the
  Bus Watchdog has tripped);
- the runs of target bytes a write to Indirect Data stands for.

Addresses come from :data:`~hw.control_table.X_ADDRESS` by item name.
"""

from __future__ import annotations

from collections.abc import Mapping

from hw.control_table import X_ADDRESS, ControlItem, ModelSpec, items_in_range, model_spec
from hw.errors import BusError
from hw.protocol import ErrorCode

__all__ = ["ServoMemory"]

_A = X_ADDRESS
_TORQUE, _MODE, _WATCHDOG = _A["torque_enable"], _A["operating_mode"], _A["bus_watchdog"]
_DATA_1, _ADDR_1 = _A["indirect_data_1"], _A["indirect_address_1"]
_DATA_29, _ADDR_29 = _A["indirect_data_29"], _A["indirect_address_29"]
_DATA_1_END, _DATA_29_END = _DATA_1 + 28, _DATA_29 + 28
_GOALS = ("goal_pwm", "goal_current", "goal_velocity", "goal_position")


class ServoMemory:
    """The control-table memory of one servo model.

    Args:
        model: model name or number (see :data:`hw.control_table.MODELS`).

    Attributes:
        spec: the model.
        mem: the memory, one byte per address.

    Raises:
        BusError: unknown model.
    """

    def __init__(self, model: str | int = "XM430-W350"):
        self.spec: ModelSpec = model_spec(model)
        self.mem = bytearray(self.spec.size)
        self._items: Mapping[str, ControlItem] = self.spec.table
        self._ranges: dict[tuple[int, int], tuple[tuple[ControlItem, ...], int]] = {}
        self._direct_end = min(_DATA_1, len(self.mem))  # reads below here hold no indirect data
        self._has_upper_indirect = len(self.mem) >= _DATA_29_END

    def _item(self, name: str) -> ControlItem:
        try:
            return self._items[name]
        except KeyError:
            raise BusError(f"{self.spec.name} has no control-table item {name!r}") from None

    def _raw(self, name: str) -> int:
        it = self._item(name)
        return int.from_bytes(self.mem[it.address:it.address + it.size], "little",
                              signed=it.signed)

    def _store(self, name: str, value: int) -> None:
        it = self._item(name)
        mask = (1 << (8 * it.size)) - 1
        self.mem[it.address:it.address + it.size] = (int(value) & mask).to_bytes(it.size, "little")

    def _defaults(self, memory: str | None = None) -> None:
        """Every item (of ``memory``, ``"RAM"`` or ``"EEPROM"``, if given) to its default."""
        for it in self._items.values():
            if memory is None or it.memory == memory:
                self.mem[it.address:it.address + it.size] = (
                    it.default & ((1 << (8 * it.size)) - 1)).to_bytes(it.size, "little")

    # -- reads --------------------------------------------------------------------------------

    def read_memory(self, address: int, length: int) -> tuple[int, bytes]:
        """``(error, data)`` of ``length`` bytes from ``address``, Indirect Data resolved."""
        end = address + length
        if 0 < length and end <= self._direct_end:  # no indirect data in the range
            return ErrorCode.NONE, bytes(self.mem[address:end])
        if length == 0:
            return ErrorCode.DATA_LENGTH, b""
        if end > len(self.mem):
            return ErrorCode.ACCESS, b""
        data = bytearray(self.mem[address:end])
        if end > _DATA_1 and address < _DATA_1_END:
            for k in range(max(address, _DATA_1), min(end, _DATA_1_END)):
                data[k - address] = self._indirect_target(_ADDR_1 + 2 * (k - _DATA_1))
        if self._has_upper_indirect and end > _DATA_29 and address < _DATA_29_END:
            for k in range(max(address, _DATA_29), min(end, _DATA_29_END)):
                data[k - address] = self._indirect_target(_ADDR_29 + 2 * (k - _DATA_29))
        return ErrorCode.NONE, bytes(data)

    def _indirect_target(self, address_item: int) -> int:
        target = self.mem[address_item] | self.mem[address_item + 1] << 8
        return self.mem[target] if target < len(self.mem) else 0

    # -- write checks -------------------------------------------------------------------------

    def is_indirect(self, address: int) -> bool:
        """Whether ``address`` is an Indirect Data byte."""
        return _DATA_1 <= address < _DATA_1_END or (
            self._has_upper_indirect and _DATA_29 <= address < _DATA_29_END)

    def indirect_runs(self, address: int, data: bytes) -> list[tuple[int, bytes]] | None:
        """The ``(target address, bytes)`` runs a write to Indirect Data stands for.

        Returns:
            The runs, or ``None`` when the write runs past the end of its Indirect Data
            block (an Access error).
        """
        low = address < _DATA_1_END
        if address + len(data) > (_DATA_1_END if low else _DATA_29_END):
            return None
        runs: list[tuple[int, bytearray]] = []
        for k, byte in zip(range(address, address + len(data)), data, strict=True):
            item_addr = _ADDR_1 + 2 * (k - _DATA_1) if low else _ADDR_29 + 2 * (k - _DATA_29)
            tgt = self.mem[item_addr] | self.mem[item_addr + 1] << 8
            if runs and runs[-1][0] + len(runs[-1][1]) == tgt:
                runs[-1][1].append(byte)
            else:
                runs.append((tgt, bytearray((byte,))))
        return [(tgt, bytes(chunk)) for tgt, chunk in runs]

    def check_write(self, address: int, data: bytes) -> int:
        """The error code a write of ``data`` at ``address`` gets (0 when it is accepted)."""
        end = address + len(data)
        if not data:
            return ErrorCode.DATA_LENGTH
        if end > len(self.mem):
            return ErrorCode.ACCESS
        key = (address, len(data))
        cached = self._ranges.get(key)
        if cached is None:
            items = tuple(items_in_range(self.spec, address, len(data)))
            shape: int = ErrorCode.NONE
            if any(it.address < address or it.address + it.size > end for it in items):
                shape = ErrorCode.DATA_LENGTH
            elif sum(it.size for it in items) != len(data):
                shape = ErrorCode.ACCESS
            cached = self._ranges[key] = (items, shape)
        items, shape = cached
        if shape:
            return shape
        torque = self.mem[_TORQUE] == 1
        for it in items:
            if it.access == "R" or (torque and it.memory == "EEPROM"):
                return ErrorCode.ACCESS
        for it in items:
            off = it.address - address
            value = int.from_bytes(data[off:off + it.size], "little", signed=it.signed)
            if not self._in_range(it, value):
                return ErrorCode.DATA_RANGE
        return ErrorCode.NONE

    def _in_range(self, it: ControlItem, value: int) -> bool:
        name = it.name
        if name in _GOALS and self.mem[_WATCHDOG] == 0xFF:
            return False
        if name == "goal_position" and self.mem[_MODE] == 3:
            return self._raw("min_position_limit") <= value <= self._raw("max_position_limit")
        if name == "goal_velocity":
            return abs(value) <= self._raw("velocity_limit")
        if name == "goal_current" and "current_limit" in self._items:
            return abs(value) <= self._raw("current_limit")
        if name == "goal_pwm":
            return abs(value) <= self._raw("pwm_limit")
        if name == "operating_mode":
            return value in self.spec.operating_modes
        if name == "baud_rate":
            return value in self.spec.baud_rates
        return it.min <= value <= it.max
