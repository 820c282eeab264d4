"""What a stream is told and what it reports: settings, statistics, the stop reasons.

:class:`StreamConfig` holds a stream's settings (checked on construction),
:class:`StreamStats` what it did (its :meth:`~StreamStats.to_dict` gives the
``--stats-json`` keys), and :func:`minimum_jerk` the profile of the safe start. The
streaming loop itself is :class:`hw.streamer.Streamer`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np

from hw.control_table import ERROR_BITS
from hw.errors import SafetyError

__all__ = ["StopReason", "StreamConfig", "StreamStats", "TorqueState", "minimum_jerk"]


class _Named(str, Enum):
    """A str-valued enum that prints, formats and serialises as its value."""

    def __str__(self) -> str:
        return str(self.value)

    def __format__(self, spec: str) -> str:
        return format(str(self.value), spec)


class StopReason(_Named):
    """Why a stream stopped (``stopped_reason`` in the statistics; the values are the JSON's).

    ``COMPLETED``, ``INTERRUPTED`` (Ctrl-C), ``TERMINATED`` (SIGTERM), ``STOP_COMMAND`` (a
    ``stop`` command of a live session), ``DURATION`` (a live session's time is up) and
    ``IMU_LOST`` (the stabilizer's IMU stopped answering: not a servo fault, the servos can
    hold the robot where it stands) are clean stops, after which the configured ``on_stop``
    applies; after every other (a fault) torque goes off. A servo's hardware error stops
    with the kind its Hardware Error Status names (``OVERHEATING``, ``ELECTRICAL_SHOCK``,
    ``MOTOR_ENCODER``, ``OVERLOAD``, ``INPUT_VOLTAGE``: the most serious bit set, see
    :meth:`for_hardware_status`), ``HARDWARE_ERROR`` when the status cannot be read.
    ``FALLEN`` (the IMU's torso tilt beyond :attr:`StreamConfig.max_tilt_deg`) switches
    torque off at once, without the stop ramp: a robot on the floor should not fight it.
    """

    COMPLETED = "completed"
    INTERRUPTED = "interrupted"
    TERMINATED = "terminated"
    STOP_COMMAND = "stop_command"
    DURATION = "duration"
    IMU_LOST = "imu_lost"
    HARDWARE_ERROR = "hardware_error"
    OVERHEATING = "overheating"
    ELECTRICAL_SHOCK = "electrical_shock"
    MOTOR_ENCODER = "motor_encoder"
    OVERLOAD = "overload"
    INPUT_VOLTAGE = "input_voltage"
    READ_FAILURES = "read_failures"
    PORT_LOST = "port_lost"
    TRACKING_ERROR = "tracking_error"
    SAFETY = "safety"
    FALLEN = "fallen"

    @property
    def clean(self) -> bool:
        """Whether this is a clean stop (completion or a request), not a fault."""
        return self in (StopReason.COMPLETED, StopReason.INTERRUPTED, StopReason.TERMINATED,
                        StopReason.STOP_COMMAND, StopReason.DURATION, StopReason.IMU_LOST)

    @classmethod
    def for_hardware_status(cls, status: int | None) -> StopReason:
        """The stop reason of a Hardware Error Status (address 70): its most serious bit.

        Overheating first, then electrical shock, motor encoder, overload and input
        voltage; ``HARDWARE_ERROR`` for ``None`` (unreadable) or no known bit.
        """
        for bit in (0x04, 0x10, 0x08, 0x20, 0x01):
            if status is not None and status & bit:
                return cls(ERROR_BITS[bit].replace(" ", "_"))
        return cls.HARDWARE_ERROR

    @property
    def hardware(self) -> bool:
        """Whether a servo's hardware error stopped the stream (any of its kinds)."""
        return self in (StopReason.HARDWARE_ERROR, StopReason.OVERHEATING,
                        StopReason.ELECTRICAL_SHOCK, StopReason.MOTOR_ENCODER,
                        StopReason.OVERLOAD, StopReason.INPUT_VOLTAGE)

    @property
    def interruption(self) -> bool:
        """Whether a signal (Ctrl-C or SIGTERM) stopped the stream."""
        return self in (StopReason.INTERRUPTED, StopReason.TERMINATED)


class TorqueState(_Named):
    """The servos' torque after a stream (``final_torque``; the values are the JSON's)."""

    OFF = "off"
    HOLDING = "on (holding)"
    UNKNOWN_PORT_LOST = "unknown (port lost; the bus watchdog stops the servos)"
    UNKNOWN = "unknown (the bus watchdog stops the servos)"

    @property
    def on(self) -> bool:
        """Whether torque was left on (the servos hold the last pose)."""
        return self is TorqueState.HOLDING


def minimum_jerk(u: float) -> float:
    """Minimum-jerk profile s(u) = 10u^3 - 15u^4 + 6u^5 for u in [0, 1] (clipped)."""
    u = min(1.0, max(0.0, u))
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


@dataclass(frozen=True)
class StreamConfig:
    """Settings of a stream.

    Attributes:
        rate_hz: control rate [Hz] (OP3 runs 125 Hz).
        loops: times the trajectory is played.
        start_speed_fraction: peak speed of the safe start, as a fraction of each joint's
            speed limit.
        min_start_s: shortest safe start [s].
        stop_ramp_s: time to ramp the goals' velocity to zero on a stop [s].
        on_stop: after completion or Ctrl-C / SIGTERM, ``"hold"`` (keep torque on the last
            pose) or ``"torque_off"``; after a fault torque always goes off.
        max_read_failures: consecutive failed reads that stop the stream.
        max_tracking_error_rad: present-vs-goal error that stops the stream [rad].
        watchdog_20ms: Bus Watchdog time, x 20 ms (servos stop if the bus is silent longer).
        read_retries: extra attempts of a failed read within one cycle.
        warn_every_s: least time between two warnings about late cycles [s].
        return_delay_us: Return Delay Time the servos are configured with [us], even,
            0-508 (factory 500; 0 for streaming).
        max_tilt_deg: torso tilt from the vertical [deg], as the IMU reads it (when the
            stream reads one), beyond which the robot has fallen: the stream stops
            (``fallen``) and torque goes off at once; ``None``: no fall check.
    """

    rate_hz: float = 125.0
    loops: int = 1
    start_speed_fraction: float = 0.5
    min_start_s: float = 0.5
    stop_ramp_s: float = 0.25
    on_stop: str = "hold"
    max_read_failures: int = 5
    max_tracking_error_rad: float = 0.5
    watchdog_20ms: int = 10
    read_retries: int = 0
    warn_every_s: float = 5.0
    return_delay_us: int = 0
    max_tilt_deg: float | None = None

    def __post_init__(self) -> None:
        checks = [
            (math.isfinite(self.rate_hz) and 1.0 <= self.rate_hz <= 2000.0,
             f"rate_hz {self.rate_hz} must be in [1, 2000] Hz"),
            (self.loops >= 1, f"loops {self.loops} must be at least 1"),
            (0.0 < self.start_speed_fraction <= 1.0,
             f"start_speed_fraction {self.start_speed_fraction} must be in (0, 1]"),
            (self.on_stop in ("hold", "torque_off"),
             f"on_stop {self.on_stop!r} must be 'hold' or 'torque_off'"),
            (self.max_read_failures >= 1,
             f"max_read_failures {self.max_read_failures} must be at least 1"),
            (1 <= self.watchdog_20ms <= 127, f"watchdog_20ms {self.watchdog_20ms} must be in "
             "[1, 127]"),
            (self.max_tracking_error_rad > 0, "max_tracking_error_rad must be positive"),
            (0 <= self.return_delay_us <= 508 and self.return_delay_us % 2 == 0,
             f"return_delay_us {self.return_delay_us} must be even, in [0, 508] us"),
            (self.max_tilt_deg is None or (math.isfinite(self.max_tilt_deg)
                                           and 0.0 < self.max_tilt_deg <= 180.0),
             f"max_tilt_deg {self.max_tilt_deg} must be in (0, 180] degrees"),
        ]
        for ok, message in checks:
            if not ok:
                raise SafetyError(f"stream settings: {message}")


@dataclass
class StreamStats:
    """What a stream did; :meth:`to_dict` gives the ``--stats-json`` keys.

    ``stopped_servo`` (Dynamixel ID) and ``stopped_joint`` name the servo a hardware error
    or a tracking error stopped the stream at (``None`` and ``""`` otherwise).
    """

    rate_hz_target: float
    cycles: int = 0
    rate_hz_achieved: float = 0.0
    period_jitter_us_p50: float = 0.0
    period_jitter_us_p99: float = 0.0
    period_jitter_us_max: float = 0.0
    lateness_us_max: float = 0.0
    overruns: int = 0
    skipped_cycles: int = 0
    bus_time_us_mean: float = 0.0
    bus_time_us_max: float = 0.0
    read_failures: int = 0
    limit_violations_sent: int = 0
    max_goal_step_ticks: int = 0
    limited_nonfinite: int = 0
    limited_position: int = 0
    limited_step: int = 0
    start_duration_s: float = 0.0
    read_mode: str = ""
    stopped_reason: StopReason | None = None
    stop_detail: str = ""
    stopped_servo: int | None = None
    stopped_joint: str = ""
    final_torque: TorqueState | None = None
    imu_reads: int = 0
    imu_failures: int = 0
    max_tilt_deg: float = 0.0
    starts: list[float] = field(default_factory=list, repr=False)
    bus_times: list[float] = field(default_factory=list, repr=False)

    def finish(self, period: float) -> None:
        """Compute the summary figures from the recorded cycle start times."""
        starts = np.asarray(self.starts)
        if starts.size >= 2:
            self.rate_hz_achieved = float((starts.size - 1) / (starts[-1] - starts[0]))
            jitter = np.abs(np.diff(starts) - period) * 1e6
            self.period_jitter_us_p50 = float(np.percentile(jitter, 50))
            self.period_jitter_us_p99 = float(np.percentile(jitter, 99))
            self.period_jitter_us_max = float(jitter.max())
        if self.bus_times:
            self.bus_time_us_mean = float(np.mean(self.bus_times) * 1e6)
            self.bus_time_us_max = float(np.max(self.bus_times) * 1e6)

    def to_dict(self) -> dict[str, Any]:
        """Summary as plain JSON-ready values (without the per-cycle records)."""
        out = {k: v for k, v in self.__dict__.items() if k not in ("starts", "bus_times")}
        for key in ("stopped_reason", "final_torque"):
            out[key] = "" if out[key] is None else str(out[key].value)
        return out
