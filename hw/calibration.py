"""Calibration of a servo group: offsets from a reference pose, written as Homing Offset.

The user holds the robot in a reference pose (the OP3's: every joint at 0 rad, as in
ROBOTIS's offset tuner) with torque off; :func:`read_pose` reads every servo;
:func:`compute_offsets` turns the readings into per-joint calibration offsets;
:func:`check_offsets` refuses an offset that would put a joint's range outside the servo's
(0-4095 ticks); and :func:`write_homing_offsets` stores them in the servos' Homing Offset
(20), so that the reference pose then reads as its nominal ticks, refusing a Homing
Offset beyond what Position Control Mode accepts. :func:`verify` reads the pose again.

Rules from the e-manual (X series, Homing Offset(20)): "Present Position(132) = Actual
Position + Homing Offset(20)"; "In case of the Position Control Mode ... any invalid Homing
Offset(20) values will be ignored (valid range : -1,024 ~ 1,024)"; Homing Offset is EEPROM,
written only with torque off.

Two ways to use the result: keep the offsets in software (``ServoSpec.offset_rad``, see
:func:`calibrated_group`), or move them into the servos (:func:`write_homing_offsets`, then
the group's offsets are 0). Units: radians in the joint frame, ticks in the servo frame.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hw.bus import DynamixelBus
from hw.bus_types import ADDR
from hw.control_table import X_ADDRESS
from hw.errors import SafetyError
from hw.units import ServoGroup, rad_per_tick

__all__ = [
    "HOMING_OFFSET_LIMIT",
    "Calibration",
    "calibrated_group",
    "check_offsets",
    "compute_offsets",
    "read_pose",
    "verify",
    "write_homing_offsets",
]

HOMING_OFFSET_LIMIT = 1024  # ticks; larger values are ignored in Position Control Mode
_HOMING = X_ADDRESS["homing_offset"]


@dataclass(frozen=True)
class Calibration:
    """Offsets of a group, from one reading of the reference pose.

    Attributes:
        names: joint names, shape (J,).
        offset_rad: calibration offset of each joint in the servo frame [rad], shape (J,).
        present_ticks: what the servos read in the reference pose, shape (J,) [ticks].
        homing_ticks: the Homing Offset each servo had while it was read, shape (J,).
    """

    names: tuple[str, ...]
    offset_rad: NDArray[np.float64]
    present_ticks: NDArray[np.int64]
    homing_ticks: NDArray[np.int64]

    def as_dict(self) -> dict[str, float]:
        """``{joint name: offset [rad]}``, for a calibration file."""
        return {n: float(o) for n, o in zip(self.names, self.offset_rad, strict=True)}


def _signed(value: int) -> int:
    return value - (1 << 32) if value & 0x80000000 else value


def read_pose(bus: DynamixelBus, group: ServoGroup) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Switch the group's torque off and read every servo.

    Returns:
        ``(present position, homing offset)`` of each joint, shapes (J,) [ticks].
    """
    bus.set_torque(False, group.ids)
    present = np.array([_signed(bus.read(i, ADDR["present_position"], 4)) for i in group.ids],
                       dtype=np.int64)
    homing = np.array([_signed(bus.read(i, _HOMING, 4)) for i in group.ids], dtype=np.int64)
    return present, homing


def compute_offsets(group: ServoGroup, present_ticks: ArrayLike, reference_rad: ArrayLike,
                    homing_ticks: ArrayLike | None = None) -> Calibration:
    """Offsets that make ``present_ticks`` read as the reference pose.

    With joint angle ``q`` mapping to ``2048 + (direction q + offset) 4096 / 2 pi``, the
    offset of joint j is ``(present - 2048) * 2 pi / 4096 - direction q_ref`` [rad].

    Args:
        group: the joints (their own offsets are ignored).
        present_ticks: the servos' readings in the reference pose, shape (J,).
        reference_rad: the reference pose [rad], shape (J,).
        homing_ticks: the Homing Offsets in force during the reading (default 0), shape (J,).

    Raises:
        SafetyError: a shape mismatch or a non-finite value, naming the input.
    """
    present = np.asarray(present_ticks, dtype=np.int64).reshape(-1)
    ref = np.asarray(reference_rad, dtype=float).reshape(-1)
    homing = np.zeros(len(group), dtype=np.int64) if homing_ticks is None else \
        np.asarray(homing_ticks, dtype=np.int64).reshape(-1)
    for what, a in (("present_ticks", present), ("reference_rad", ref), ("homing_ticks", homing)):
        if a.shape != (len(group),):
            raise SafetyError(f"calibration {what}: expected {len(group)} values "
                              f"({', '.join(group.names)}), got {a.size}")
    if not np.isfinite(ref).all():
        raise SafetyError("calibration reference_rad: every angle must be finite")
    offset = (present - 2048) * rad_per_tick() - group.direction * ref
    return Calibration(group.names, offset.astype(np.float64), present, homing)


def check_offsets(group: ServoGroup, calibration: Calibration) -> None:
    """Refuse offsets that put a joint's range outside the servo's (0-4095 ticks).

    Raises:
        SafetyError: naming the first joint refused, its offset and why.
    """
    for spec, offset in zip(group.specs, calibration.offset_rad, strict=True):
        try:
            dataclasses.replace(spec, offset_rad=float(offset))
        except SafetyError as exc:
            raise SafetyError(f"calibration refused: offset {offset:.4f} rad of {spec.label} "
                              f"puts its range outside the servo's: {exc}") from None


def write_homing_offsets(bus: DynamixelBus, group: ServoGroup,
                         calibration: Calibration) -> NDArray[np.int64]:
    """Store the offsets in Homing Offset (torque off), after :func:`check_offsets`.

    The Homing Offset in force during the reading is taken into account, so calibrating
    twice gives the same values.

    Returns:
        The Homing Offset written to each servo, shape (J,) [ticks].

    Raises:
        SafetyError: see :func:`check_offsets`.
    """
    check_offsets(group, calibration)
    written = np.empty(len(group), dtype=np.int64)
    for j, spec in enumerate(group.specs):
        # Present = Actual + Homing: removing the offset lowers Homing by it.
        ticks = int(calibration.homing_ticks[j]) - round(
            float(calibration.offset_rad[j]) / rad_per_tick())
        if abs(ticks) > HOMING_OFFSET_LIMIT:
            raise SafetyError(
                f"calibration refused: {spec.label} needs a Homing Offset of {ticks} ticks, "
                f"beyond the +-{HOMING_OFFSET_LIMIT} Position Control Mode accepts")
        written[j] = ticks
    bus.set_torque(False, group.ids)
    for spec, value in zip(group.specs, written.tolist(), strict=True):
        bus.write(spec.servo_id, _HOMING, 4, int(value) & 0xFFFFFFFF)
    return written


def calibrated_group(group: ServoGroup, calibration: Calibration) -> ServoGroup:
    """The group with the calibration offsets in software (``offset_rad``), checked."""
    check_offsets(group, calibration)
    return ServoGroup(dataclasses.replace(s, offset_rad=float(o))
                      for s, o in zip(group.specs, calibration.offset_rad, strict=True))


def verify(bus: DynamixelBus, group: ServoGroup, reference_rad: Sequence[float], *,
           tolerance_ticks: int = 2) -> NDArray[np.float64]:
    """Read the pose again and compare it with the reference (the robot still held there).

    Returns:
        The error of each joint [rad], shape (J,).

    Raises:
        SafetyError: a joint off by more than ``tolerance_ticks``, naming it.
    """
    present, _ = read_pose(bus, group)
    error = group.ticks_to_rad(present) - np.asarray(reference_rad, dtype=float)
    ticks = np.abs(error) / rad_per_tick()
    if (ticks > tolerance_ticks + 1e-9).any():
        j = int(np.argmax(ticks))
        raise SafetyError(f"calibration check failed: {group.label(j)} reads "
                          f"{error[j]:+.4f} rad from the reference pose")
    return np.asarray(error, dtype=np.float64)
