"""A walk streamed into the servo twin, free-standing, with the stabilizer on the bus.

:func:`stream_walk` is the whole closed loop as it would run on the OP3, in lockstep so
it is deterministic: a :class:`~fpca_robot.twin.servo_twin.ServoTwin` standing on the
floor (no stand) with the sub-controller on its bus (:func:`~fpca_robot.twin.imu.attach_imu`),
the real ``dynamixel_sdk`` through :class:`hw.ports.EmulatedPortHandler`, and the
:class:`hw.streamer.Streamer` reading the IMU each cycle (:class:`hw.imu.ImuReader`)
and correcting its goals with :class:`~fpca_robot.balance.streaming.BusStabilizer`
before its safety guard. It reports the stream's statistics and what the simulated robot
did: how long it stayed up, the footfalls it made (:func:`count_footfalls` on the feet's
floor loads, recorded by :class:`FootLoadRecorder`) and how far it walked.

Faults for tests: ``unplug_imu_at_s`` takes the sub-controller off the bus at that
simulated time; ``push`` applies a force to the torso.

Units: times [s], forces [N], distances [m].
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.trajectory import Trajectory
from fpca_robot.twin.imu import TwinImu, attach_imu, detach_imu
from fpca_robot.twin.servo_twin import ServoTwin

__all__ = ["FALL_TILT_DEG", "FootLoadRecorder", "Push", "make_twin", "stream_walk",
           "walk_figures"]

FALL_TILT_DEG = 45.0
"""Torso tilt that counts as a fall [deg] (as validation's)."""

FALL_HEIGHT_FRACTION = 0.5
"""Pelvis below this fraction of the standing height counts as a fall."""


@dataclass(frozen=True)
class Push:
    """A force on the torso: ``force_n`` (world x, y, z) from ``at_s`` for ``duration_s``."""

    at_s: float
    force_n: tuple[float, float, float]
    duration_s: float = 0.2


class FootLoadRecorder:
    """Step hook recording each foot's floor load and the pelvis position.

    Args:
        twin: the servo twin.
        every_s: recording interval [s] of simulated time.
        feet: each foot's sole geoms (left, right).

    Attributes:
        t: times [s]; loads: (left, right) normal force [N]; pelvis: (x, y) [m].
    """

    def __init__(self, twin: ServoTwin, every_s: float = 0.01,
                 feet: Sequence[Sequence[str]] | None = None):
        import mujoco

        from sim.playback import FOOT_GEOM_SETS

        self.twin, self.every_s = twin, float(every_s)
        sets = FOOT_GEOM_SETS if feet is None else feet
        self._of = np.full(twin.model.ngeom, -1, dtype=np.int64)
        for i, names in enumerate(sets):
            for name in names:
                g = mujoco.mj_name2id(twin.model, mujoco.mjtObj.mjOBJ_GEOM, name)
                if g >= 0:
                    self._of[g] = i
        self._n = len(sets)
        self._next = 0.0
        self.t: list[float] = []
        self.loads: list[np.ndarray] = []
        self.pelvis: list[np.ndarray] = []

    def __call__(self) -> None:
        """Record, when the interval has passed."""
        from sim.playback import foot_loads

        tw = self.twin
        if tw.sim_time + 1e-9 < self._next:
            return
        self._next += self.every_s
        self.t.append(tw.sim_time)
        self.loads.append(foot_loads(tw.model, tw.data, self._of, self._n))
        a = tw.root_qpos
        self.pelvis.append(np.array(tw.data.qpos[a:a + 2], dtype=np.float64))


def make_twin(robot: RobotConfig, *, harness: bool = False, harness_lift_m: float = 0.0,
              realtime: bool = False) -> ServoTwin:
    """The robot's servo twin in its standing pose (lockstep unless ``realtime``)."""
    specs = robot.servo_specs()
    return ServoTwin(robot.joint_names, [s.servo_id for s in specs],
                     offset_rad=[s.offset_rad for s in specs],
                     direction=[s.direction for s in specs],
                     servo_model=[s.model for s in specs], scene=robot.scene_path,
                     initial_q=robot.standing_q(), realtime=realtime,
                     baud=int(robot.bus.baudrate), wire_model=True, harness=harness,
                     harness_lift_m=harness_lift_m)


def walk_figures(twin: ServoTwin, rec: FootLoadRecorder, traj: Trajectory) -> dict[str, Any]:
    """What the simulated robot did while ``traj`` was streamed.

    Returns:
        ``sim_time_s``, ``fell``, ``fell_at_s``, ``upright_s`` (until the fall, or the
        whole simulated time), ``max_tilt_deg``, ``steps`` (footfalls before any fall),
        ``distance_m`` (pelvis travel along the trajectory's heading before any fall),
        ``fall_rule``.
    """
    import mujoco

    from fpca_robot.validation.walk import count_footfalls

    t, tilt, height = twin.upright_series()
    fallen = (tilt > FALL_TILT_DEG) | (height < FALL_HEIGHT_FRACTION * twin.standing_height)
    fell_at = float(t[int(np.argmax(fallen))]) if fallen.any() else None
    loads = np.array(rec.loads) if rec.loads else np.zeros((0, 2))
    pelvis = np.array(rec.pelvis) if rec.pelvis else np.zeros((0, 2))
    stop = len(rec.t) if fell_at is None else int(np.searchsorted(rec.t, fell_at))
    weight = float(mujoco.mj_getTotalmass(twin.model)) * float(-twin.model.opt.gravity[2])
    steps = count_footfalls(loads[:stop], weight, rec.every_s) if stop > 1 else 0
    travel = pelvis[max(stop - 1, 0)] - pelvis[0] if stop else np.zeros(2)
    heading = _heading(traj)
    return {"sim_time_s": float(twin.sim_time), "fell": fell_at is not None,
            "fell_at_s": fell_at,
            "upright_s": fell_at if fell_at is not None else float(twin.sim_time),
            "max_tilt_deg": float(tilt.max()) if tilt.size else 0.0, "steps": steps,
            "distance_m": float(travel @ heading),
            "fall_rule": f"torso tilt > {FALL_TILT_DEG:g} deg or pelvis below "
                         f"{FALL_HEIGHT_FRACTION:g} x the standing height"}


def _heading(traj: Trajectory) -> np.ndarray:
    if traj.root_pos is not None:
        d = np.asarray(traj.root_pos[-1, :2] - traj.root_pos[0, :2], dtype=np.float64)
        if float(np.linalg.norm(d)) > 1e-3:
            return d / float(np.linalg.norm(d))
    return np.array([1.0, 0.0])


def stream_walk(robot: RobotConfig, traj: Trajectory, *, stabilizer: bool = True,
                imu: bool = True, loops: int = 1, unplug_imu_at_s: float | None = None,
                push: Push | None = None, twin: ServoTwin | None = None) -> dict[str, Any]:
    """Stream ``traj`` into a free-standing twin in lockstep (see the module docstring).

    Args:
        robot: the robot config (servos, bus rate, ``[stabilizer]`` gains).
        traj: the walk; its servo goals (``q`` plus ``goal_offset``) are streamed.
        stabilizer: correct the goals with the stabilizer (needs ``imu``).
        imu: put the sub-controller on the bus and read it each cycle; a torso tilt
            beyond the ``[stabilizer]`` table's ``fall_tilt_deg`` then stops the stream
            as ``fallen`` (torque off), with or without the stabilizer.
        loops: times the trajectory is played.
        unplug_imu_at_s: take the sub-controller off the bus at this simulated time [s].
        push: a force on the torso.
        twin: a twin to stream into (default :func:`make_twin`).

    Returns:
        The streamer's statistics (``stopped_reason``, ``imu_reads``, ...) with
        ``twin`` (:func:`walk_figures`: ``upright_s``, ``fell_at_s``, ``steps``,
        ``distance_m``, ...), ``stabilizer`` (its summary, or ``None``) and
        ``foot_load`` (where the stabilizer's load weights came from).
    """
    from fpca_robot.balance import Stabilizer, stabilizer_gains
    from fpca_robot.balance.streaming import BusStabilizer, planned_support
    from hw.bus import DynamixelBus
    from hw.imu import ImuReader
    from hw.ports import EmulatedPortHandler
    from hw.streamer import StreamConfig, Streamer
    from hw.units import ServoGroup

    if stabilizer and not imu:
        raise ValueError("stream_walk: the stabilizer needs the IMU")
    tw = twin if twin is not None else make_twin(robot)
    hook: TwinImu | None = attach_imu(tw) if imu else None
    rec = FootLoadRecorder(tw)
    tw.step_hooks.append(rec)
    if push is not None:
        body, p = tw.torso_body, push

        def pusher() -> None:
            on = p.at_s <= tw.sim_time < p.at_s + p.duration_s
            tw.data.xfrc_applied[body, :3] = p.force_n if on else (0.0, 0.0, 0.0)

        tw.step_hooks.append(pusher)
    if unplug_imu_at_s is not None and hook is not None:
        imu_hook = hook

        def unplug() -> None:
            if tw.sim_time >= float(unplug_imu_at_s) and imu_hook in tw.step_hooks:
                detach_imu(tw, imu_hook)

        tw.step_hooks.append(unplug)
    specs = {s.name: s for s in robot.servo_specs()}
    group = ServoGroup(specs[n] for n in robot.joint_names)
    goals = traj.goals[:, group.index_of(traj.joint_names)]
    rate = float(robot.bus.rate_hz)
    config = StreamConfig(rate_hz=rate, loops=loops, on_stop="hold",
                          return_delay_us=int(robot.bus.return_delay_us),
                          max_tilt_deg=stabilizer_gains(robot).fall_tilt_deg if imu else None)
    bus = DynamixelBus(EmulatedPortHandler(tw.bus, "twin"), baud=int(robot.bus.baudrate),
                       torque_off_on_close=True)
    corr = None
    try:
        reader = ImuReader(bus) if imu else None
        if stabilizer:
            corr = BusStabilizer(robot, Stabilizer(robot, stabilizer_gains(robot)),
                                 group.names, planned_support(robot, traj))
        streamer = Streamer(bus, group, config=config, clock=tw.bus.now, sleep=tw.bus.advance,
                            handle_signals=False, imu=reader, correct=corr,
                            imu_required=stabilizer)
        stats = streamer.run(traj.t, goals)
        if stats.final_torque is not None and stats.final_torque.on:
            bus.torque_off_on_close = False
    finally:
        bus.close()
    report: dict[str, Any] = stats.to_dict()
    report["rate_hz"] = rate
    report["twin"] = walk_figures(tw, rec, traj)
    report["stabilizer"] = corr.summary() if corr is not None else None
    report["imu_updates"] = hook.updates if hook is not None else 0
    report["harness"] = tw.harnessed
    report["planned_distance_m"] = float(
        np.linalg.norm(traj.root_pos[-1, :2] - traj.root_pos[0, :2]) * loops) \
        if traj.root_pos is not None else math.nan
    return report
