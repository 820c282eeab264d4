"""Fixed-rate streaming of a joint trajectory to a Dynamixel bus, safely.

The loop runs against absolute deadlines (``due += period``), samples the trajectory at the
scheduled time (linear interpolation, looped), and per cycle sync-writes goals through the
:class:`~hw.safety.SafetyGuard` and reads the present positions. It starts with a
minimum-jerk move from the present pose to the first frame, slow enough for every joint's
speed limit, and stops safely (a ramp to a hold, then hold or torque off) on Ctrl-C or
SIGTERM, a servo hardware error, too many failed reads in a row, or a tracking error. The
Bus Watchdog is armed, so servos stop by themselves if the process dies.
"""

from __future__ import annotations

import bisect
import logging
import math
import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hw.bus import DynamixelBus
from hw.errors import BusError, BusTimeoutError, PortError, SafetyError, ServoHardwareError
from hw.imu import ImuReader, ImuSample
from hw.safety import SafetyGuard
from hw.stream_types import StopReason, StreamConfig, StreamStats, TorqueState, minimum_jerk
from hw.units import ServoGroup, rad_per_tick

__all__ = ["GoalCorrection", "StopReason", "StreamConfig", "StreamStats", "Streamer",
           "TorqueState", "minimum_jerk"]

_log = logging.getLogger(__name__)

#: ``(trajectory time [s] or None during the safe start, goal [rad] (J,), latest IMU
#: reading or None when the last read failed) -> goal [rad] (J,)``.
GoalCorrection = Callable[[float | None, NDArray[np.float64], ImuSample | None],
                          NDArray[np.float64]]


class _StopError(Exception):
    def __init__(self, reason: StopReason, detail: str = ""):
        super().__init__(detail or reason.value)
        self.reason = reason
        self.detail = detail


class Streamer:
    """Streams joint trajectories to the servos of a group at a fixed rate.

    Args:
        bus: an open bus.
        group: the joints, in the column order of the trajectories given to :meth:`run`.
        config: rate, start, stop and fault settings.
        clock: monotonic time [s]; the emulator's clock in tests.
        sleep: sleeps a duration [s]; the emulator's in tests.
        on_cycle: called with the cycle index at the start of every cycle (tests use it to
            inject faults or signals).
        handle_signals: turn SIGINT / SIGTERM into a safe stop while running (main thread).
        imu: read the sub-controller's IMU every cycle, after the positions (a failed IMU
            read is counted in ``imu_failures`` and does not stop the stream); the latest
            reading is :attr:`last_imu`.
        correct: called every cycle with the trajectory time, the planned goal and the
            latest IMU reading (``None`` after a failed read); its goal goes to the
            servos through the same safety guard (a closed-loop controller).
        imu_required: stop (``imu_lost``, then ``on_stop``) after ``max_read_failures``
            IMU reads in a row failed, instead of carrying on.

    With an ``imu`` and ``config.max_tilt_deg`` set, a reading tilted beyond it stops the
    stream as ``fallen`` and switches torque off at once (no stop ramp).
    """

    def __init__(self, bus: DynamixelBus, group: ServoGroup, *,
                 config: StreamConfig | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep,
                 on_cycle: Callable[[int], None] | None = None, handle_signals: bool = True,
                 imu: ImuReader | None = None, correct: GoalCorrection | None = None,
                 imu_required: bool = False):
        self.bus, self.group = bus, group
        self.config = config or StreamConfig()
        self.period = 1.0 / self.config.rate_hz
        self.guard = SafetyGuard(group, self.period)
        self.clock, self.sleep, self.on_cycle = clock, sleep, on_cycle
        self.handle_signals = handle_signals
        self.imu = imu
        self.last_imu: ImuSample | None = None
        self.correct, self.imu_required = correct, imu_required
        self._imu_fresh = False
        self._imu_misses = 0
        self._stop_request: StopReason | None = None
        self._last_warn = -math.inf
        self._last_step = np.zeros(len(group), dtype=np.int64)

    def request_stop(self, reason: StopReason | str = StopReason.INTERRUPTED) -> None:
        """Ask the loop to stop safely at the next cycle (``reason``: a :class:`StopReason`).

        Raises:
            ValueError: ``reason`` is not a stop reason.
        """
        self._stop_request = StopReason(reason)

    @contextmanager
    def _signals(self) -> Iterator[None]:
        if not self.handle_signals or threading.current_thread() is not threading.main_thread():
            yield
            return

        def handler(signum: int, frame: FrameType | None) -> None:
            self.request_stop(StopReason.INTERRUPTED if signum == signal.SIGINT
                              else StopReason.TERMINATED)

        old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield
        finally:
            for s, h in old.items():
                signal.signal(s, h)

    def _check_trajectory(self, t: ArrayLike, q: ArrayLike) -> tuple[NDArray[np.float64],
                                                                     NDArray[np.float64]]:
        tt = np.asarray(t, dtype=float)
        qq = np.asarray(q, dtype=float)
        if tt.ndim != 1 or tt.size < 2:
            raise SafetyError(f"trajectory t: expected shape (T,) with T >= 2, got {tt.shape}")
        if qq.shape != (tt.size, len(self.group)):
            raise SafetyError(f"trajectory q: expected shape ({tt.size}, {len(self.group)}), "
                              f"got {qq.shape}")
        if not np.all(np.isfinite(tt)) or np.any(np.diff(tt) <= 0):
            raise SafetyError("trajectory t: times must be finite and strictly increasing")
        bad = ~np.isfinite(qq)
        if bad.any():
            i, j = (int(v) for v in np.argwhere(bad)[0])
            raise SafetyError(f"trajectory q: {self.group.label(j)} is {qq[i, j]} at frame {i}")
        return tt, qq

    def run(self, t: ArrayLike, q: ArrayLike) -> StreamStats:
        """Play ``q`` at times ``t`` ``config.loops`` times; return what happened.

        Args:
            t: frame times [s], shape (T,), strictly increasing.
            q: joint angles [rad], shape (T, J), columns in the group's order.

        Returns:
            The statistics; ``stopped_reason`` is ``"completed"`` or what stopped the stream
            (``interrupted``, ``terminated``, a servo's hardware error: ``overheating``,
            ``overload``, ``input_voltage``, ``electrical_shock``, ``motor_encoder`` or
            ``hardware_error``; ``read_failures``, ``tracking_error``, ``port_lost``,
            ``safety``, ``imu_lost``, ``fallen``); ``stopped_servo`` and ``stopped_joint``
            name the servo concerned.

        Raises:
            SafetyError / BusError: before torque is switched on (bad trajectory, servos
                missing or outside their limits); the servos are left as they were. Any
                error after that which is not a diagnosed stop switches torque off (a
                broadcast) before it propagates.
        """
        tt, qq = self._check_trajectory(t, q)
        span = float(tt[-1] - tt[0])
        t_list = tt.tolist()
        played = self.config.loops * span

        def trajectory_time(u: float) -> float:
            return t_list[0] + (u % span if u < played else span)

        def source(u: float) -> NDArray[np.float64]:
            return self._interp(t_list, qq, trajectory_time(u))

        return self.run_source(qq[0], source, played, trajectory_time=trajectory_time)

    def run_source(self, first: ArrayLike, source: Callable[[float], ArrayLike],
                   duration: float, *,
                   trajectory_time: Callable[[float], float] | None = None) -> StreamStats:
        """Stream goals computed cycle by cycle by ``source``; return what happened.

        The safe start moves from the present pose to ``first``; then every cycle's goal is
        ``source(u)`` with ``u`` [s] the time since the safe start ended (the cycle's
        scheduled time), until ``u`` passes ``duration`` (``math.inf``: until a stop).
        :meth:`run` streams a trajectory this way; a live synthesizer gives its own source.

        Args:
            first: the first goal [rad], shape (J,) (the source's goal at ``u = 0``).
            source: ``u -> goal`` [rad], shape (J,), columns in the group's order; called
                once per cycle, so it must be quick (it runs inside the cycle's deadline).
            duration: the source's duration [s] after the safe start.
            trajectory_time: ``u ->`` the time the :attr:`correct` controller is told
                (the trajectory's own time, looped); ``u`` itself when ``None``.

        Returns / Raises: as :meth:`run`.
        """
        q0 = np.asarray(first, dtype=float).reshape(-1)
        if q0.shape != (len(self.group),) or not np.all(np.isfinite(q0)):
            raise SafetyError(f"first goal: expected {len(self.group)} finite angles, got "
                              f"{q0.tolist()}")
        if not duration >= 0:
            raise SafetyError(f"stream duration {duration} s must be >= 0")
        cfg, bus, guard = self.config, self.bus, self.guard
        stats = StreamStats(rate_hz_target=cfg.rate_hz)
        bus.configure(self.group, guard, return_delay=cfg.return_delay_us // 2)
        first_read = bus.read_present_positions(retries=max(2, bus.retries))
        stats.read_mode = "fast_sync_read" if first_read.fast else "sync_read"
        bus.raise_for_alerts(first_read)
        hold = guard.reset(first_read.ticks)
        bus.write_goal_positions(hold)
        bus.set_watchdog(0)
        bus.set_watchdog(cfg.watchdog_20ms)
        try:
            bus.set_torque(True)
        except BaseException:
            self._torque_off_quietly()
            raise
        start_q = self.group.ticks_to_rad(hold)
        delta = np.abs(np.clip(q0, self.group.min_rad, self.group.max_rad) - start_q)
        speed = cfg.start_speed_fraction * self.group.max_velocity_rad_s
        t_start = max(cfg.min_start_s, float(np.max(1.875 * delta / speed)))
        stats.start_duration_s = t_start
        total = t_start + duration

        def plan(tau: float) -> NDArray[np.float64]:
            traj_t: float | None = None
            if tau < t_start:
                goal = start_q + (q0 - start_q) * minimum_jerk(tau / t_start)
            else:
                u = min(tau, total) - t_start
                goal = np.asarray(source(u), dtype=np.float64)
                traj_t = trajectory_time(u) if trajectory_time is not None else u
            if self.correct is None:
                return goal
            imu = self.last_imu if self._imu_fresh else None
            return np.asarray(self.correct(traj_t, goal, imu), dtype=np.float64)

        last_goal = hold
        with self._signals():
            try:
                last_goal = self._loop(plan, total, hold, stats)
                stats.stopped_reason = StopReason.COMPLETED
            except _StopError as stop:
                stats.stopped_reason, stats.stop_detail = stop.reason, stop.detail
                last_goal = guard.last_sent if guard.last_sent is not None else hold
            except KeyboardInterrupt:
                stats.stopped_reason = StopReason.INTERRUPTED
                last_goal = guard.last_sent if guard.last_sent is not None else hold
            except BaseException:
                self._torque_off_quietly()
                raise
            self._safe_stop(stats, last_goal)
        c = guard.counts
        stats.limited_nonfinite, stats.limited_position, stats.limited_step = (
            c.nonfinite, c.position, c.step)
        stats.finish(self.period)
        return stats

    @staticmethod
    def _interp(t: list[float], q: NDArray[np.float64], x: float) -> NDArray[np.float64]:
        i = min(max(bisect.bisect_right(t, x) - 1, 0), len(t) - 2)
        w = min(1.0, max(0.0, (x - t[i]) / (t[i + 1] - t[i])))
        return np.asarray(q[i] + w * (q[i + 1] - q[i]), dtype=np.float64)

    def _send(self, goal: NDArray[np.int64], prev: NDArray[np.int64],
              stats: StreamStats) -> None:
        delta = goal - prev
        step = np.abs(delta)
        g = self.guard
        stats.limit_violations_sent += int(((goal < g.min_ticks) | (goal > g.max_ticks)
                                            | (step > g.max_step)).sum())
        stats.max_goal_step_ticks = max(stats.max_goal_step_ticks, int(step.max()))
        self.bus.write_goal_positions(goal)
        self._last_step = delta

    def _wait(self, due: float) -> float:
        now = self.clock()
        if now < due:
            self.sleep(due - now)
            now = self.clock()
        return now

    def _late(self, now: float, lateness: float) -> None:
        if now - self._last_warn >= self.config.warn_every_s:
            self._last_warn = now
            _log.warning("streaming cycle late by %.2f ms (period %.2f ms)", lateness * 1e3,
                         self.period * 1e3)

    def _loop(self, plan: Callable[[float], NDArray[np.float64]], total: float,
              hold: NDArray[np.int64], stats: StreamStats) -> NDArray[np.int64]:
        cfg, bus, guard, group = self.config, self.bus, self.guard, self.group
        t0 = self.clock()
        due, k, failures = t0, 0, 0
        prev_goal = hold
        track_ticks = cfg.max_tracking_error_rad / rad_per_tick()
        while True:
            now = self._wait(due)
            if self.on_cycle is not None:
                self.on_cycle(k)
            if self._stop_request is not None:
                raise _StopError(self._stop_request)
            tau = due - t0
            if tau > total + 1e-9:
                return prev_goal
            stats.starts.append(now)
            stats.lateness_us_max = max(stats.lateness_us_max, (now - due) * 1e6)
            goal = guard.limit(plan(tau))
            b0 = self.clock()
            try:
                self._send(goal, prev_goal, stats)
                read = bus.read_present_positions(retries=cfg.read_retries)
                failures = 0
                bus.raise_for_alerts(read)
                err_ticks = np.abs(read.ticks - prev_goal)
                if int(err_ticks.max()) > track_ticks:
                    err = err_ticks * rad_per_tick()
                    j = int(np.argmax(err))
                    stats.stopped_servo, stats.stopped_joint = group.ids[j], group.names[j]
                    raise _StopError(StopReason.TRACKING_ERROR,
                                f"{group.label(j)}: tracking error {err[j]:.3f} rad exceeds "
                                f"{cfg.max_tracking_error_rad} rad")
                if self.imu is not None:
                    self._read_imu(stats)
            except BusTimeoutError as exc:
                stats.read_failures += 1
                failures += 1
                if failures >= cfg.max_read_failures:
                    raise _StopError(StopReason.READ_FAILURES, f"{failures} reads in a row failed: "
                                     f"{exc}{self._silent_servos()}") from exc
            except ServoHardwareError as exc:
                stats.stopped_servo, stats.stopped_joint = exc.servo_id, exc.joint or ""
                raise _StopError(StopReason.for_hardware_status(exc.status), str(exc)) from exc
            except PortError as exc:
                raise _StopError(StopReason.PORT_LOST, str(exc)) from exc
            except SafetyError as exc:
                raise _StopError(StopReason.SAFETY, str(exc)) from exc
            finally:
                stats.bus_times.append(self.clock() - b0)
                stats.cycles = len(stats.starts)
            prev_goal = guard.last_sent if guard.last_sent is not None else goal
            k += 1
            due += self.period
            end = self.clock()
            if end > due:
                stats.overruns += 1
                self._late(end, end - due)
                while end > due + self.period:
                    due += self.period
                    stats.skipped_cycles += 1

    def _read_imu(self, stats: StreamStats) -> None:
        assert self.imu is not None
        try:
            self.last_imu = self.imu.read()
            stats.imu_reads += 1
            self._imu_fresh, self._imu_misses = True, 0
            tilt = math.degrees(self.last_imu.tilt_rad)
            stats.max_tilt_deg = max(stats.max_tilt_deg, tilt)
            limit = self.config.max_tilt_deg
            if limit is not None and tilt > limit:
                raise _StopError(StopReason.FALLEN, f"torso tilt {tilt:.1f} deg (IMU, ID "
                                 f"{self.imu.servo_id}) exceeds the {limit:g} deg limit: the "
                                 "robot has fallen; torque off")
        except BusTimeoutError as exc:
            stats.imu_failures += 1
            self._imu_fresh = False
            self._imu_misses += 1
            if self.imu_required and self._imu_misses >= self.config.max_read_failures:
                raise _StopError(StopReason.IMU_LOST, f"{self._imu_misses} IMU reads in a "
                                 f"row failed (ID {self.imu.servo_id}): {exc}") from exc

    def _torque_off_quietly(self) -> None:
        """Torque off on every servo after an unexpected error (best effort)."""
        try:
            self.bus.torque_off_broadcast()
        except BusError:
            pass

    def _silent_servos(self) -> str:
        try:
            self.bus.ping_all(self.group.ids)
        except BusTimeoutError as exc:
            return f"; {exc}"
        except BusError:
            pass
        return ""

    def _safe_stop(self, stats: StreamStats, last_goal: NDArray[np.int64]) -> None:
        """Ramp the goals' velocity to zero, then hold or switch torque off."""
        bus, guard, cfg = self.bus, self.guard, self.config
        if stats.stopped_reason is StopReason.PORT_LOST:
            stats.final_torque = TorqueState.UNKNOWN_PORT_LOST
            return
        if stats.stopped_reason is StopReason.FALLEN:  # limp at once: no ramp, no fight
            try:
                bus.torque_off_broadcast()
                stats.final_torque = TorqueState.OFF
            except BusError as exc:
                stats.stop_detail += f"; during the stop: {exc}"
                stats.final_torque = TorqueState.UNKNOWN
            return
        # A completed trajectory ends on its last frame; anything else ramps down from the
        # goals' last velocity.
        velocity = self._last_step.astype(float)
        if stats.stopped_reason is StopReason.COMPLETED:
            velocity[:] = 0.0
        n = max(1, math.ceil(cfg.stop_ramp_s * cfg.rate_hz))
        current = last_goal.astype(float)
        due = self.clock()
        try:
            for i in range(1, n + 1):
                current = current + velocity * (1.0 - i / n)
                goal = guard.limit(self.group.ticks_to_rad(current))
                self._send(goal, guard.last_sent if guard.last_sent is not None else goal,
                           stats)
                due += self.period
                self._wait(due)
            if cfg.on_stop == "torque_off" or stats.stopped_reason is None or \
                    not stats.stopped_reason.clean:
                bus.torque_off_broadcast()
                stats.final_torque = TorqueState.OFF
            else:
                bus.set_watchdog(0)
                stats.final_torque = TorqueState.HOLDING
        except BusError as exc:
            stats.stop_detail = (stats.stop_detail + "; " if stats.stop_detail else "") + (
                f"during the stop: {exc}")
            try:
                bus.torque_off_broadcast()
                stats.final_torque = TorqueState.OFF
            except BusError:
                stats.final_torque = TorqueState.UNKNOWN
