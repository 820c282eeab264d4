"""The servo twin: emulated Dynamixel servos that move a simulated MuJoCo robot.

``ServoTwin(joint_names, servo_ids, ...)`` puts one emulated X-series servo per joint on a
:class:`~hw.emulator.VirtualBus` and replaces each servo's shaft model with the simulated
joint (:class:`~fpca_robot.twin.shaft.TwinShaft`). Whatever talks to the bus (the real
``dynamixel_sdk`` through :class:`~hw.ports.EmulatedPortHandler` or a pty) then drives the
robot:

- Goal Position [ticks] becomes the joint's position-actuator target
  ``q = direction * ((ticks - 2048) * 2 pi / 4096 - offset_rad)`` [rad], held until the
  next write (goals are read from the servos' memory at each physics step);
- Torque Enable 0 (written, after a Shutdown, or any non-position operating mode) sets the
  actuator's gains to 0: the joint is limp; with torque on, the stiffness is the MJCF's kp
  scaled by Position P Gain (84) over its factory value. Homing Offset (20) and Drive Mode
  reverse (bit 0) apply both ways (see :mod:`~fpca_robot.twin.shaft`); Profile Velocity /
  Acceleration, the other Drive Mode bits and Goal Current are not applied (goals are
  steps, as with the streamer's zero profiles); velocity, current and PWM modes are not
  modelled (limp);
- present position, velocity and current come back from the simulation; the current is
  the actuator force over the torque constant, stall torque over stall current of the
  servo model (XM430-W350: 4.1 N m / 2.3 A = 1.78 N m/A);
- overload: an actuator whose force stays above ``overload_fraction`` of its force range
  for ``overload_s`` seconds raises the servo's overload hardware error (bit 5 of 70);
  with the factory Shutdown (63 = 52) that drops torque and sets the Alert bit until a
  Reboot, as on a real servo.

Time: in *lockstep* mode (``realtime=False``, the default) the bus runs on its own emulated
clock and the physics advances exactly as far as the bus time when a packet reaches a
servo (each transaction's wire time, the SDK's waits, ``bus.advance`` by the caller):
runs are deterministic. In *real-time* mode the bus clock is ``time.monotonic`` and a
background thread (:meth:`start`) steps the physics to keep up with it.

This module imports MuJoCo and :mod:`sim` only inside the constructor, so :mod:`hw` still
imports without them. Units: angles [rad], times [s], forces [N m], heights [m].
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.twin.model import build_scene
from fpca_robot.twin.shaft import TwinRecorder, TwinShaft
from hw.emulator import VirtualBus
from hw.errors import BusError
from hw.servo_emulator import OVERLOAD

__all__ = ["ServoTwin", "serve_twin"]

FloatArray = NDArray[np.float64]
_POSITION_MODES = (3, 4, 5)


def _per_joint(name: str, value: ArrayLike | None, n: int, default: float) -> FloatArray:
    a = np.full(n, default, dtype=np.float64) if value is None else \
        np.asarray(value, dtype=np.float64).reshape(-1)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise BusError(f"servo twin: {name} must be {n} finite numbers (one per joint), got "
                       f"{np.asarray(value).tolist() if value is not None else None}")
    return a


class ServoTwin:
    """Emulated servos bound to the joints of a simulated robot (module docstring).

    Args:
        joint_names: MJCF joints driven by servos, each with a position actuator named
            after it, shape (J,).
        servo_ids: Dynamixel ID of each joint, shape (J,).
        offset_rad: calibration offset of each servo [rad], shape (J,); default 0.
        direction: +1 / -1 per servo, shape (J,); default +1.
        servo_model: servo model name, for every servo or one per joint (J,).
        scene: MJCF file of the robot on a floor (default: :data:`sim.model.SCENE_XML`).
        initial_q: start pose [rad], shape (J,); the robot starts at rest, upright, its
            soles on the floor.
        realtime: real-time mode (bus on ``time.monotonic``) instead of lockstep.
        baud: line rate [bit/s]; wire_model: model wire time and Return Delay Time (see
            ``VirtualBus``; on by default, as on a real bus; off for speed).
        harness: weld the torso to a fixed stand at the start pose, raised by
            ``harness_lift_m`` (a robot on a test stand; it cannot fall).
        harness_lift_m: stand height above the standing pose [m].
        overload_fraction: force fraction of the range that counts as saturated.
        overload_s: saturation time that raises the overload error [s].
        record_every_s: recorder interval [s] of simulated time, or ``None`` for none.
        torso: the root body, for height and tilt.

    Attributes:
        model: the MuJoCo ``MjModel`` (gains change with Torque Enable; inspect freely).
        data: the ``MjData`` (torso height, tilt, contacts...).
        bus: the :class:`~hw.emulator.VirtualBus` to open a port on.
        servos: the emulated servos, in joint order.
        recorder: ``(time, qpos)`` samples (:class:`~fpca_robot.twin.shaft.TwinRecorder`) or
        ``None``. standing_height: pelvis height of the start pose with the soles on the floor [m].
        torque_constant_nm_a: torque per ampere of each servo [N m/A], shape (J,).
        overloads: ``(sim time [s], servo ID)`` of every overload error raised.
        qpos_indices, dof_indices, actuator_ids: where each joint lives in the model.
        start_time: bus time at which the simulation started [s].
        idle_step_s: in real time, the longest wall time between two catch-ups of the
            physics when no packet arrives [s].
        step_hooks: called (no arguments) after every physics step, e.g. the emulated
            IMU (:func:`fpca_robot.twin.imu.attach_imu`).
        torso_body: body index of the torso; root_qpos: ``data.qpos`` index of the root.

    Raises:
        BusError: bad arrays, or a scene whose joints or actuators do not match.
    """

    def __init__(self, joint_names: Sequence[str], servo_ids: Sequence[int], *,
                 offset_rad: ArrayLike | None = None, direction: ArrayLike | None = None,
                 servo_model: str | Sequence[str] = "XM430-W350",
                 scene: str | Path | None = None, initial_q: ArrayLike | None = None,
                 realtime: bool = False, baud: int = 2_000_000, wire_model: bool = True,
                 harness: bool = False, harness_lift_m: float = 0.0,
                 overload_fraction: float = 0.95, overload_s: float = 2.0,
                 record_every_s: float | None = 0.01,
                 torso: str = "torso"):
        import mujoco

        self._mj = mujoco
        names = [str(n) for n in joint_names]
        n = len(names)
        ids = [int(i) for i in servo_ids]
        if n == 0 or len(ids) != n or len(set(ids)) != n or len(set(names)) != n:
            raise BusError(f"servo twin: need one distinct servo ID per distinct joint; got "
                           f"{n} joints ({', '.join(names)}) and IDs {ids}")
        self.joint_names, self.servo_ids = tuple(names), tuple(ids)
        self.offset_rad = _per_joint("offset_rad", offset_rad, n, 0.0)
        dirs = _per_joint("direction", direction, n, 1.0)
        if not np.all(np.abs(dirs) == 1.0):
            raise BusError(f"servo twin: direction must be +1 or -1, got {dirs.tolist()}")
        self.direction = dirs
        q0 = _per_joint("initial_q", initial_q, n, 0.0)
        if not (0.0 < overload_fraction <= 1.0 and overload_s > 0):
            raise BusError(f"servo twin: overload_fraction {overload_fraction} must be in "
                           f"(0, 1] and overload_s {overload_s} positive")
        self.overload_fraction, self.overload_s = float(overload_fraction), float(overload_s)
        models = [servo_model] * n if isinstance(servo_model, str) else list(servo_model)
        if len(models) != n:
            raise BusError(f"servo twin: {len(models)} servo models for {n} joints")
        built = build_scene(scene, names, q0, harness=harness, harness_lift_m=harness_lift_m,
                            torso=torso)
        self.model: Any = built.model
        self.data: Any = built.data
        self.standing_height = built.standing_height
        self._qadr = self.qpos_indices = built.qpos_indices
        self._dadr = self.dof_indices = built.dof_indices
        self._act = self.actuator_ids = built.actuator_ids
        self._root_adr, self._torso = built.root_qpos, built.torso_body
        self.torso_body, self.root_qpos = int(built.torso_body), int(built.root_qpos)
        self.step_hooks: list[Callable[[], None]] = []
        self._kp = self.model.actuator_gainprm[self._act, 0].copy()
        self._kv = -self.model.actuator_biasprm[self._act, 2].copy()
        self._fmax = np.abs(self.model.actuator_forcerange[self._act]).max(axis=1)
        self.harnessed = bool(harness)
        self.dt = float(self.model.opt.timestep)
        self.steps = 0
        self._saturated = np.zeros(n)
        self.overloads: list[tuple[float, int]] = []
        self.recorder = TwinRecorder(record_every_s) if record_every_s is not None else None
        self.lock = threading.RLock()
        self.realtime = bool(realtime)
        self.bus = VirtualBus(baud=baud, wire_model=wire_model,
                              clock=time.monotonic if realtime else None)
        self.servos = [self.bus.add_servo(i, mdl) for i, mdl in zip(ids, models, strict=True)]
        self._p_default = np.array([s.spec.table["position_p_gain"].default
                                    for s in self.servos], dtype=np.float64)
        self.torque_constant_nm_a = np.array([s.spec.stall_torque_nm / s.spec.stall_current_a
                                              for s in self.servos])
        self._snapshot()
        self.bus.sync()
        self._t0 = self.start_time = self.bus.now()
        self._time_slip = 0.0
        self._shafts: list[TwinShaft] = []
        for j, servo in enumerate(self.servos):
            servo.shaft = TwinShaft(servo.spec, servo.mem, self, j,
                                    offset_rad=self.offset_rad[j],
                                    direction=int(self.direction[j]),
                                    torque_constant_nm_a=float(self.torque_constant_nm_a[j]),
                                    t0=self._t0)
            self._shafts.append(servo.shaft)
            servo.shaft.publish()
        self._record()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.max_lag_s = 0.0
        self.idle_step_s = 0.01

    # -- the physics ----------------------------------------------------------------------

    def joint_state(self, j: int) -> tuple[float, float, float]:
        """``(q [rad], qdot [rad/s], actuator force [N m])`` of joint ``j``, now."""
        return self._state[j]

    def _snapshot(self) -> None:
        d = self.data
        self._state = list(zip(d.qpos[self._qadr].tolist(), d.qvel[self._dadr].tolist(),
                               d.actuator_force[self._act].tolist(), strict=True))

    def _joint_angle(self, j: int, actual: Any) -> Any:
        """Joint ``j``'s angle [rad] at physical shaft position(s) ``actual`` [ticks]."""
        return self.direction[j] * ((actual - 2048) * (2 * math.pi / 4096)
                                    - self.offset_rad[j])

    def _apply_servo_commands(self) -> None:
        m, d = self.model, self.data
        for j, servo in enumerate(self.servos):
            mem = servo.mem
            a = self._act[j]
            # through Homing Offset and reverse mode
            d.ctrl[a] = self._joint_angle(j, self._shafts[j].goal_actual())
            on = mem[64] == 1 and mem[11] in _POSITION_MODES
            scale = (mem[84] | mem[85] << 8) / self._p_default[j] if on else 0.0
            m.actuator_gainprm[a, 0] = self._kp[j] * scale
            m.actuator_biasprm[a, 1] = -self._kp[j] * scale
            m.actuator_biasprm[a, 2] = -self._kv[j] * scale
            if not on:
                self._saturated[j] = 0.0

    def _check_overload(self) -> None:
        force = np.abs(self.data.actuator_force[self._act])
        hot = force > self.overload_fraction * self._fmax
        self._saturated = np.where(hot, self._saturated + self.dt, 0.0)
        for j in np.flatnonzero(self._saturated >= self.overload_s):
            mem = self.servos[j].mem
            mem[70] |= OVERLOAD
            if mem[63] & OVERLOAD:
                mem[64] = 0
            self._saturated[j] = 0.0
            self.overloads.append((self.sim_time, self.servo_ids[j]))
            self._apply_servo_commands()

    def _record(self) -> None:
        if self.recorder is not None:
            self.recorder.offer(self.sim_time, self.data.qpos)

    def advance_to(self, t: float) -> None:
        """Step the physics up to bus time ``t`` [s] (never backwards).

        In real-time mode a backlog beyond 0.25 s is dropped (the simulation slips behind
        the wall clock; :attr:`max_lag_s` records the worst backlog).
        """
        with self.lock:
            target = math.floor((t - self._t0 - self._time_slip) / self.dt + 1e-9)
            if target <= self.steps:
                return
            if self.realtime and (target - self.steps) * self.dt > 0.25:
                lag = (target - self.steps) * self.dt
                self.max_lag_s = max(self.max_lag_s, lag)
                self._time_slip += lag - 0.25
                target = self.steps + round(0.25 / self.dt)
            self._apply_servo_commands()
            mj_step, m, d, hooks = self._mj.mj_step, self.model, self.data, self.step_hooks
            while self.steps < target:
                mj_step(m, d)
                self.steps += 1
                for hook in hooks:
                    hook()
                self._check_overload()
                self._record()
            self._snapshot()

    @property
    def sim_time(self) -> float:
        """Simulated time since the start [s]."""
        return self.steps * self.dt

    # -- inspection -----------------------------------------------------------------------

    def joint_positions(self) -> FloatArray:
        """Simulated joint angles [rad], shape (J,)."""
        return np.asarray(self.data.qpos[self._qadr], dtype=np.float64).copy()

    def pelvis_height(self) -> float:
        """Height of the root (pelvis) origin above the floor [m]."""
        return float(self.data.qpos[self._root_adr + 2])

    def torso_tilt_deg(self) -> float:
        """Angle between the torso's Z axis and the vertical [deg]."""
        return math.degrees(math.acos(float(np.clip(self.data.xmat[self._torso][8], -1, 1))))

    def upright_series(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """From the recorder: ``(t [s], tilt [deg], pelvis height [m])``, each shape (N,).

        Raises:
            BusError: the twin was made without a recorder.
        """
        if self.recorder is None:
            raise BusError("servo twin: no recorder (record_every_s=None)")
        qpos = self.recorder.qpos
        a = self._root_adr
        x, y = qpos[:, a + 4], qpos[:, a + 5]
        norm = np.sum(qpos[:, a + 3:a + 7] ** 2, axis=1)
        zz = 1.0 - 2.0 * (x * x + y * y) / np.where(norm > 0, norm, 1.0)  # torso Z . world Z
        return self.recorder.t, np.degrees(np.arccos(np.clip(zz, -1, 1))), qpos[:, a + 2]

    def recorded_joints(self) -> FloatArray:
        """Recorded joint angles [rad], shape (N, J), at :attr:`recorder` times."""
        if self.recorder is None:
            raise BusError("servo twin: no recorder (record_every_s=None)")
        return self.recorder.qpos[:, self._qadr]

    def tracking_errors(self) -> tuple[FloatArray, FloatArray]:
        """Recorded joint angle minus the goal last written before it, per joint.

        Goals are read through each servo's register frame (Homing Offset and Drive Mode
        reverse, as its present positions), so both are joint angles.

        Returns:
            ``(t [s], error [rad])`` of shapes (N,) and (N, J), at the recorder's times
            from the first goal written to any servo; an error is NaN before that joint's
            first goal.

        Raises:
            BusError: the twin was made without a recorder.
        """
        q_sim = self.recorded_joints()
        t = self.recorder.t if self.recorder is not None else np.zeros(0)
        err = np.full(q_sim.shape, np.nan)
        first = math.inf
        for j, servo in enumerate(self.servos):
            hist = servo.goal_history
            if not hist:
                continue
            gt = np.array([h[0] for h in hist]) - self.start_time - self._time_slip
            ticks = np.array([h[1] for h in hist], dtype=np.float64)  # register frame
            goal = self._joint_angle(j, self._shafts[j].to_actual(ticks))
            k = np.searchsorted(gt, t, side="right") - 1
            ok = k >= 0
            err[ok, j] = q_sim[ok, j] - goal[k[ok]]
            first = min(first, float(gt[0]))
        keep = t >= first
        return t[keep], err[keep]

    # -- real time --------------------------------------------------------------------------

    def start(self) -> None:
        """Start the background thread that keeps the physics up with the wall clock.

        Raises:
            BusError: the twin is in lockstep mode.
        """
        if not self.realtime:
            raise BusError("servo twin: start() needs realtime=True (lockstep mode advances "
                           "with the bus clock)")
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="ServoTwin", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        # Packets reaching a servo advance the physics too; this thread covers quiet times.
        while not self._stop.wait(self.idle_step_s):
            with self.bus.lock:
                self.advance_to(self.bus.now())

    @property
    def running(self) -> bool:
        """Whether the real-time thread is stepping the physics."""
        return self._thread is not None

    def stop(self) -> None:
        """Stop the background thread (idempotent)."""
        thread, self._thread = self._thread, None
        if thread is not None:
            self._stop.set()
            thread.join(timeout=5.0)

    def __enter__(self) -> ServoTwin:
        if self.realtime:
            self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def serve_twin(joint_names: Sequence[str], servo_ids: Sequence[int], *,
               offset_rad: ArrayLike | None = None, direction: ArrayLike | None = None,
               servo_model: str | Sequence[str] = "XM430-W350",
               scene: str | Path | None = None, initial_q: ArrayLike | None = None,
               baud: int = 2_000_000, wire_model: bool = True, harness: bool = False,
               on_ready: Callable[[str, ServoTwin], None] | None = None,
               stop: threading.Event | None = None, poll_s: float = 0.2,
               setup: Callable[[ServoTwin], object] | None = None) -> ServoTwin:
    """Serve a real-time servo twin on a pseudo-terminal until ``stop`` is set.

    Args:
        joint_names: MJCF joints driven by servos, shape (J,).
        servo_ids: Dynamixel ID of each joint, shape (J,).
        offset_rad: calibration offset of each servo [rad], shape (J,).
        direction: +1 / -1 per servo, shape (J,).
        servo_model: servo model name, for every servo or one per joint.
        scene: MJCF scene (default: the packaged one).
        initial_q: start pose [rad], shape (J,).
        baud: line rate [bit/s] the servos listen at.
        wire_model: delay replies by their wire time and Return Delay Time.
        harness: hold the torso on a stand (see :class:`ServoTwin`).
        on_ready: called with the pty path (``/dev/pts/N``) and the twin once serving.
        stop: event that ends serving; ``None`` serves until KeyboardInterrupt.
        poll_s: interval of the checks of ``stop`` and of the bridge [s].
        setup: called with the twin before it serves, e.g.
            :func:`fpca_robot.twin.imu.attach_imu` to put the sub-controller (OpenCR, ID
            200) on the bus, its IMU following the simulated torso.

    Returns:
        The twin, stopped (its state and recorder can still be read).

    Raises:
        BusError: bad arguments; PortError: no pty; any error of the bridge thread.
    """
    from hw.ports import PtyBridge

    twin = ServoTwin(joint_names, servo_ids, offset_rad=offset_rad, direction=direction,
                     servo_model=servo_model, scene=scene, initial_q=initial_q, realtime=True,
                     baud=baud, wire_model=wire_model, harness=harness, record_every_s=None)
    if setup is not None:
        setup(twin)
    done = stop if stop is not None else threading.Event()
    bridge = PtyBridge(twin.bus)
    try:
        path = bridge.start()
        twin.start()
        if on_ready is not None:
            on_ready(path, twin)
        try:
            while not done.wait(poll_s):
                if bridge.error is not None:
                    raise bridge.error
        except KeyboardInterrupt:
            pass
    finally:
        bridge.stop()
        twin.stop()
    return twin
