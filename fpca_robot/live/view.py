"""A view of the robot for the control page: MuJoCo renders made in another process.

:class:`RobotView` keeps the latest JPEG of the robot for ``GET /view.jpg``. Its pose
comes from a ``pose()`` callable, called on the view's own thread a few times a second:

- with the servo twin, :func:`twin_pose`: the simulated robot's ``qpos`` (copied under
  the twin's lock: microseconds), so the picture is what the physics does;
- otherwise (the emulator, a real robot), :func:`commanded_pose`: the last goal the loop
  synthesized, laid on the floor kinematically (torso upright, lowest sole on the floor).

Rendering (MuJoCo's offscreen GL, ``MUJOCO_GL=egl``: tens of milliseconds a frame in
software) runs in a child process: MuJoCo's renderer holds Python's global lock while it
draws, so a render thread in the control loop's process would delay the loop's cycles by
a whole frame. The child (spawned, importing only :mod:`sim`) compiles the robot's scene,
renders each pose it is sent and answers with the JPEG bytes; the parent only sends a
few numbers and waits in a pipe read, which releases the lock. The child runs in a
session of its own at a low priority (:func:`_lowest_priority`), so its CPU time is not
taken from the loop's. Frames are rendered only while someone is looking (a
``/view.jpg`` request within the last ``idle_s`` seconds), at most ``hz`` a second; on
a contended machine fewer.

Units: angles [rad], rates [1/s].
"""

from __future__ import annotations

import multiprocessing as mp
import threading
import time
from collections.abc import Callable
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fpca_robot.errors import ConfigError

__all__ = ["RobotView", "commanded_pose", "twin_pose"]

FloatArray = NDArray[np.float64]
Pose = tuple[str, FloatArray]
"""``("qpos", model coordinates (nq,))`` or ``("q", joint angles (J,) in the robot's order)``."""


def _serve(conn: Connection, scene: str, joint_names: list[str], width: int,
           height: int) -> None:  # pragma: no cover - runs in the child process
    """The child: compile the scene, then render each pose received until ``None``.

    It draws at the lowest CPU priority (:func:`_lowest_priority`) with one software-GL
    thread, so that on a machine with few cores the control loop's process is served
    first.
    """
    import io
    import os

    os.environ.setdefault("LP_NUM_THREADS", "1")  # llvmpipe (software GL): one thread
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported
    try:
        import imageio.v3 as iio
        import mujoco

        from sim.kinematics import floor_fit_root, trajectory_qpos
        from sim.render import FrameRenderer

        model = mujoco.MjModel.from_xml_path(scene)
        renderer = FrameRenderer(model, width, height)
    except Exception as exc:  # noqa: BLE001 - reported to the parent as text
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    _lowest_priority()
    conn.send(("ready", model.nq))
    with renderer:
        while True:
            try:
                msg = conn.recv()
            except EOFError:
                return
            if msg is None:
                return
            kind, values = msg
            try:
                if kind == "q":
                    q = np.asarray(values, dtype=np.float64)[None, :]
                    pos, quat = floor_fit_root(model, q, joint_names)
                    qpos = trajectory_qpos(model, q, joint_names, pos, quat)[0]
                else:
                    qpos = np.asarray(values, dtype=np.float64)
                img = renderer.render(qpos)
                buf = io.BytesIO()
                buf.write(iio.imwrite("<bytes>", img, extension=".jpeg"))
                conn.send(("jpeg", buf.getvalue()))
            except Exception as exc:  # noqa: BLE001
                conn.send(("error", f"{type(exc).__name__}: {exc}"))


def _lowest_priority() -> None:  # pragma: no cover - runs in the child process
    """Draw at the lowest CPU priority, charged to no one else's share.

    Linux shares the CPU between sessions first (autogroups) and by nice value within
    one: a renderer in the control loop's session would use up that session's share,
    whatever its nice value (measured: a loop of the emulated servos at 125 Hz lost 1.3 %
    of its cycles to a nice-19 renderer in its own session on a loaded two-core machine,
    none to one in a session of its own). So the child starts a session of its own, sets
    that session's nice value to 10 where the kernel has autogroups (a tenth of another
    session's share when the CPU is contended), and its own to 19 where it has not.
    """
    import os

    try:
        os.setsid()
    except OSError:
        pass
    try:
        with open("/proc/self/autogroup", "w", encoding="ascii") as fh:
            fh.write("10")
    except OSError:
        pass
    try:
        os.nice(19)
    except OSError:
        pass


def commanded_pose(synth: Any, robot: Any) -> Callable[[], Pose | None]:
    """The loop's last synthesized goal in the robot's joint order (before it, the first)."""
    cols = np.array([robot.index(n) for n in synth.model.joint_names], dtype=np.int64)
    stand = robot.standing_q().astype(np.float64)

    def pose() -> Pose | None:
        goal = synth.last_goal
        q = stand.copy()
        q[cols] = synth.first_goal() if goal is None else goal
        return "q", q

    return pose


def twin_pose(twin: Any) -> Callable[[], Pose | None]:
    """The servo twin's simulated ``qpos`` (copied under its lock)."""

    def pose() -> Pose | None:
        with twin.lock:
            return "qpos", np.array(twin.data.qpos, dtype=np.float64)

    return pose


class RobotView:
    """The latest picture of the robot (module docstring).

    Args:
        scene: the robot's MuJoCo scene file (robot on a floor).
        joint_names: the robot's joints (the order of ``("q", ...)`` poses).
        pose: the pose to show, called on the view's thread.
        hz: frames per second at most.
        width / height: frame size [px].
        idle_s: render only within this time [s] after the last :meth:`jpeg` request.

    Attributes:
        frames: frames rendered; error: why there is no picture (``""`` while fine).
    """

    def __init__(self, scene: str | Path, joint_names: list[str] | tuple[str, ...],
                 pose: Callable[[], Pose | None], *, hz: float = 2.0, width: int = 320,
                 height: int = 240, idle_s: float = 3.0) -> None:
        if not hz > 0:
            raise ConfigError(f"view rate {hz!r} frames/s must be positive")
        self.scene, self.joint_names = str(scene), list(joint_names)
        self.pose, self.period, self.idle_s = pose, 1.0 / float(hz), float(idle_s)
        self.width, self.height = int(width), int(height)
        self.frames = 0
        self.error = ""
        self._jpeg: bytes | None = None
        self._asked = -np.inf
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._proc: Any = None
        self._conn: Connection | None = None
        self._thread = threading.Thread(target=self._run, name="live-view", daemon=True)

    def start(self) -> RobotView:
        """Spawn the renderer and start the view's thread."""
        ctx = mp.get_context("spawn")
        parent, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, name="fpca-robot-view", daemon=True,
                                 args=(child, self.scene, self.joint_names, self.width,
                                       self.height))
        self._proc.start()
        child.close()
        self._conn = parent
        self._thread.start()
        return self

    def jpeg(self) -> bytes | None:
        """The latest frame (JPEG bytes), ``None`` before the first; marks a viewer."""
        self._asked = time.monotonic()
        with self._lock:
            return self._jpeg

    def close(self) -> None:
        """Stop the thread and the renderer process."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5)
        if self._conn is not None:
            try:
                self._conn.send(None)
            except (OSError, ValueError):
                pass
            self._conn.close()
        if self._proc is not None:
            self._proc.join(timeout=5)
            if self._proc.is_alive():
                self._proc.terminate()
                self._proc.join(timeout=5)

    def _run(self) -> None:
        conn = self._conn
        assert conn is not None
        try:
            if not conn.poll(60.0):
                self.error = "the renderer did not start within 60 s"
                return
            kind, value = conn.recv()
        except (EOFError, OSError) as exc:
            self.error = f"the renderer did not start: {type(exc).__name__} {exc}"
            return
        if kind == "error":
            self.error = f"no view: {value}"
            return
        while not self._stop.wait(self.period):
            if time.monotonic() - self._asked > self.idle_s:
                continue
            pose = self.pose()
            if pose is None:
                continue
            try:
                conn.send(pose)
                kind, value = conn.recv()
            except (EOFError, OSError) as exc:
                self.error = f"the renderer stopped: {exc}"
                return
            if kind == "jpeg":
                with self._lock:
                    self._jpeg = value
                self.frames += 1
                self.error = ""
            else:
                self.error = f"render failed: {value}"
