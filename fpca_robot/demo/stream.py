"""The demo's streaming step: trajectories to emulated servos at the bus rate.

Each trajectory goes to a fresh :class:`fpca_robot.twin.servo_twin.ServoTwin` (emulated servos whose
shafts are the joints of the MuJoCo robot, standing on the floor in the config's standing pose)
through the real ``dynamixel_sdk`` (:class:`hw.ports.EmulatedPortHandler`,
:class:`hw.bus.DynamixelBus`) by the :class:`hw.streamer.Streamer`: safe start, fixed-rate
sync write and fast sync read, safe stop. Where the twin cannot be imported the servos are
plain emulators (:class:`hw.emulator.VirtualBus`, no physics) and ``stats.json`` says so.
A trajectory that validation found would fall (``physics_upright`` failed) is streamed with
the twin's torso held on a stand, feet clear of the floor, as one would try it on a real
robot; ``stats.json`` records ``harness`` per trajectory. A balanced walk is streamed on the
free robot with the stabilizer: the sub-controller (OpenCR, ID 200) is on the twin's bus,
its IMU following the simulated torso (:func:`fpca_robot.twin.imu.attach_imu`), the
streamer reads it every cycle and corrects the goals before its guard
(:class:`fpca_robot.balance.streaming.BusStabilizer`, foot loads from the planned
support); ``stats.json`` adds ``stabilizer`` and the twin's ``steps`` and ``distance_m``.
It always runs on the emulated clock (lockstep), whatever ``--stream-clock`` says: a
real-time twin that falls behind the wall clock drops physics, which a free robot does not
survive; each stream's ``clock`` says which it ran on.

After each stream the servos are read back over the bus (torque and hardware error of
every ID) so the statistics record the state the stop left them in. A Ctrl-C or SIGTERM
during a stream ends it safely (the streamer's stop policy, ``hold``); the statistics are
written, then ``KeyboardInterrupt`` propagates.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from fpca_robot.demo.state import DemoState

__all__ = ["stream_all", "stream_one"]

FALL_TILT_DEG = 45.0
FALL_HEIGHT_FRACTION = 0.5
HARNESS_LIFT_M = 0.1
"""Height of the twin's stand above the standing pose [m]: the swinging feet clear the floor."""


def _plain_bus(robot: Any, realtime: bool) -> Any:
    """Plain emulated servos (no physics), standing, on the wall or the emulated clock."""
    from hw.emulator import VirtualBus
    from hw.units import ServoGroup

    group = ServoGroup(robot.servo_specs())
    standing = group.rad_to_ticks(np.clip(robot.standing_q(), group.min_rad, group.max_rad))
    vbus = VirtualBus(baud=int(robot.bus.baudrate), wire_model=True,
                      clock=time.monotonic if realtime else None)
    for spec, ticks in zip(group.specs, standing.tolist(), strict=True):
        vbus.add_servo(spec.servo_id, spec.model, present_position=int(ticks))
    return vbus


def _twin(robot: Any, realtime: bool, harness: bool) -> Any:
    from fpca_robot.twin.walk import make_twin

    return make_twin(robot, harness=harness, realtime=realtime,
                     harness_lift_m=HARNESS_LIFT_M if harness else 0.0)


def _servos_after(bus: Any, ids: tuple[int, ...]) -> dict[str, Any]:
    """Torque and hardware-error state of every servo, read over the bus."""
    from hw.bus import ADDR
    from hw.errors import BusError

    torque: dict[str, int] = {}
    errors: dict[str, int] = {}
    for sid in ids:
        try:
            torque[str(sid)] = bus.read(sid, ADDR["torque_enable"], 1)
            errors[str(sid)] = bus.read(sid, ADDR["hardware_error"], 1)
        except BusError:
            torque[str(sid)] = errors[str(sid)] = -1
    return {"torque_on": sum(1 for v in torque.values() if v == 1),
            "torque_off": sum(1 for v in torque.values() if v == 0),
            "unreadable": sum(1 for v in torque.values() if v < 0),
            "torque_enable": torque, "hardware_error": errors}


def _twin_figures(twin: Any) -> dict[str, Any]:
    """Tracking error and uprightness of the simulated robot during the stream."""
    t_err, err = twin.tracking_errors()
    finite = np.isfinite(err)
    per_joint = [float(np.sqrt(np.mean(col[ok] ** 2))) if ok.any() else None
                 for col, ok in zip(err.T, finite.T, strict=True)]
    t, tilt, height = twin.upright_series()
    fallen = (tilt > FALL_TILT_DEG) | (height < FALL_HEIGHT_FRACTION * twin.standing_height)
    fell_at = float(t[int(np.argmax(fallen))]) if fallen.any() else None
    return {
        "tracking_rmse_rad": float(np.sqrt(np.mean(err[finite] ** 2))) if finite.any()
        else None,
        "tracking_max_rad": float(np.abs(err[finite]).max()) if finite.any() else None,
        "per_joint_rmse_rad": dict(zip(twin.joint_names, per_joint, strict=True)),
        "sim_time_s": float(twin.sim_time),
        "max_tilt_deg": float(tilt.max()) if tilt.size else 0.0,
        "fell": fell_at is not None,
        "fell_at_s": fell_at,
        "upright_s": fell_at if fell_at is not None else float(twin.sim_time),
        "fall_rule": f"torso tilt > {FALL_TILT_DEG:g} deg or pelvis below "
                     f"{FALL_HEIGHT_FRACTION:g} x the standing height",
        "overloads": [{"t_s": float(ts), "joint": twin.joint_names[j]}
                      for ts, j in twin.overloads],
    }


def stream_one(state: DemoState, name: str, traj: Any, use_twin: bool,
               harness: bool = False, stabilize: bool = False) -> dict[str, Any]:
    """Stream one trajectory; returns its statistics (``stopped_reason`` says how it ended).

    Args:
        state: the pipeline state (robot, options, hooks).
        name: the trajectory's name (for the hooks and the report).
        traj: the robot trajectory.
        use_twin: the servos are the twin (else plain emulators).
        harness: the twin's torso is held on a stand :data:`HARNESS_LIFT_M` above the
            standing pose (it cannot fall; the feet swing clear of the floor).
        stabilize: run the stabilizer on the IMU read over the bus (needs the twin).
    """
    from fpca_robot.balance import fall_tilt_deg
    from hw.bus import DynamixelBus
    from hw.ports import EmulatedPortHandler
    from hw.streamer import StreamConfig, Streamer
    from hw.units import ServoGroup

    robot, opts, hooks = state.robot, state.options, state.hooks
    # A free-standing walk runs in lockstep whatever the clock option: a real-time twin
    # that cannot keep up (a loaded machine) drops physics backlog, which a robot on a
    # stand shrugs off but a robot on its own feet does not (measured: it fell in the
    # safe start at 77 Hz achieved on two busy cores).
    realtime = opts.stream_clock == "wall" and not (stabilize and use_twin)
    specs = {s.name: s for s in robot.servo_specs()}
    group = ServoGroup(specs[n] for n in robot.joint_names)
    q = traj.goals[:, group.index_of(traj.joint_names)]
    rate = float(robot.bus.rate_hz)
    twin = _twin(robot, realtime, harness) if use_twin else None
    stabilize = stabilize and twin is not None
    config = StreamConfig(rate_hz=rate, on_stop="hold",
                          return_delay_us=int(robot.bus.return_delay_us),
                          max_tilt_deg=fall_tilt_deg(robot) if stabilize else None)
    span = float(traj.t[-1] - traj.t[0])
    cycles_total = int(math.ceil((span + 2.0) * rate))

    def on_cycle(k: int) -> None:
        hooks.tick("stream", min(k, cycles_total), cycles_total)
        if hooks.stream_cycle is not None:
            hooks.stream_cycle(name, k)

    extra = _stabilizer_parts(robot, group, traj, twin) if stabilize else None
    vbus = twin.bus if twin is not None else _plain_bus(robot, realtime)
    timing: dict[str, Any] = {} if realtime else {"clock": vbus.now, "sleep": vbus.advance}
    started = time.perf_counter()
    if twin is not None:
        twin.__enter__()
    try:
        bus = DynamixelBus(EmulatedPortHandler(vbus, "twin" if twin else "emulator"),
                           baud=int(robot.bus.baudrate), torque_off_on_close=True)
        try:
            if extra is not None:
                from hw.imu import ImuReader

                timing.update(imu=ImuReader(bus), correct=extra[0], imu_required=True)
            stats = Streamer(bus, group, config=config, on_cycle=on_cycle,
                             **timing).run(traj.t, q)
            if stats.final_torque is not None and stats.final_torque.on:
                bus.torque_off_on_close = False
            after = _servos_after(bus, group.ids)
        finally:
            bus.close()
    finally:
        if twin is not None:
            twin.__exit__(None, None, None)
    report: dict[str, Any] = stats.to_dict()
    report.update(trajectory=f"{name}.npz", frames=traj.n_frames, duration_s=span,
                  clock="wall" if realtime else "emulated",
                  wall_time_s=time.perf_counter() - started, servos_after=after)
    if twin is not None:
        report["twin"] = {"harness": harness, **_twin_figures(twin)}
    report["stabilizer"] = None
    if extra is not None and twin is not None:
        from fpca_robot.twin.walk import walk_figures

        report["stabilizer"] = extra[0].summary()
        figures = walk_figures(twin, extra[1], traj)
        report["twin"].update(steps=figures["steps"], distance_m=figures["distance_m"])
    return report



def _stabilizer_parts(robot: Any, group: Any, traj: Any, twin: Any) -> tuple[Any, Any]:
    """The IMU on the twin's bus, a foot-load recorder, and the bus stabilizer."""
    from fpca_robot.balance import Stabilizer, stabilizer_gains
    from fpca_robot.balance.streaming import BusStabilizer, planned_support
    from fpca_robot.twin.imu import attach_imu
    from fpca_robot.twin.walk import FootLoadRecorder

    attach_imu(twin)
    recorder = FootLoadRecorder(twin)
    twin.step_hooks.append(recorder)
    correct = BusStabilizer(robot, Stabilizer(robot, stabilizer_gains(robot)), group.names,
                            planned_support(robot, traj))
    return correct, recorder


def stream_all(state: DemoState) -> None:
    """Stream every trajectory, write ``stats.json``; re-raise an interruption after it."""
    from hw.stream_types import StopReason

    opts = state.options
    try:
        import fpca_robot.twin.servo_twin  # noqa: F401

        use_twin = True
    except ImportError as exc:
        use_twin = False
        state.skipped["twin"] = f"the servo twin is unavailable ({exc}); streamed into " \
                                "plain emulated servos"
    streams: dict[str, Any] = {}
    interrupted = None
    validation = state.summary.get("validation", {})
    retargeted = state.summary.get("retarget", {})
    for name, traj in state.trajectories.items():
        harness = "physics_upright" in validation.get(name, {}).get("hard_failures", [])
        stabilize = bool(retargeted.get(name, {}).get("balanced")) and not harness
        report = stream_one(state, name, traj, use_twin, harness, stabilize)
        streams[name] = report
        if StopReason(report["stopped_reason"]).interruption:
            interrupted = report["stopped_reason"]
            break
    data = {"target": "twin" if use_twin else "emulator", "clock": opts.stream_clock,
            "rate_hz": float(state.robot.bus.rate_hz), "robot": state.robot.name,
            "interrupted": interrupted is not None, "trajectories": streams}
    state.write_json("stats", "stats.json", data)
    brief: dict[str, Any] = {"target": data["target"], "clock": opts.stream_clock,
                             "rate_hz": data["rate_hz"]}
    for name, r in streams.items():
        entry = {k: r.get(k) for k in ("stopped_reason", "stop_detail", "cycles",
                                       "rate_hz_achieved", "overruns", "final_torque",
                                       "clock")}
        if "twin" in r:
            entry.update({k: r["twin"][k] for k in ("harness", "fell_at_s",
                                                    "tracking_rmse_rad")})
            entry.update({k: r["twin"][k] for k in ("steps", "distance_m") if k in r["twin"]})
        entry["stabilizer"] = r.get("stabilizer") is not None
        brief[name] = entry
    state.summary["stream"] = brief
    if interrupted is not None:
        raise KeyboardInterrupt(interrupted)
