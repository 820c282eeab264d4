"""Pictures of a trajectory: offscreen video (``.mp4``, ``.gif``) and the interactive viewer.

Frames are ``model`` coordinates (``qpos`` rows: a kinematic replay with its root path, or
the states of a physics playback) at given times; the video samples them at its own frame
rate (nearest sample). The camera follows the robot (the scene's ``track`` camera, which
keeps a fixed offset from the centre of mass), and each stance foot gets a green outline
drawn on the floor around its sole.

Offscreen rendering needs an OpenGL context without a window: where ``MUJOCO_GL`` is unset
and there is no display, importing this module sets ``MUJOCO_GL=egl``. MuJoCo picks its GL
back end when ``mujoco`` is first imported; where that happened earlier and it picked the
windowed back end (GLFW) although there is no display, the first renderer reloads MuJoCo's
GL-context module so that it picks the back end ``MUJOCO_GL`` names.
"""

from __future__ import annotations

import os
import sys


def has_display() -> bool:
    """Whether a window can be opened (a display on Linux; always on macOS and Windows)."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


if "MUJOCO_GL" not in os.environ and not has_display():
    os.environ["MUJOCO_GL"] = "egl"

import importlib  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from types import TracebackType  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import ArrayLike, NDArray  # noqa: E402

from sim.children import ffmpeg_dies_with_parent  # noqa: E402
from sim.errors import SimError  # noqa: E402
from sim.kinematics import FEET, FootNames  # noqa: E402

__all__ = [
    "FrameRenderer",
    "RenderError",
    "RenderStats",
    "frame_indices",
    "has_display",
    "render_video",
    "view",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Progress = Callable[[int], None]

_STANCE_RGBA = np.array([0.1, 0.85, 0.2, 0.9], dtype=np.float32)
_FORMATS = (".mp4", ".gif")


class RenderError(SimError, RuntimeError):
    """Rendering is impossible here (no GL back end, no display) or the output is bad."""


@dataclass(frozen=True)
class RenderStats:
    """What :func:`render_video` wrote.

    Attributes:
        path: the video file.
        frames: number of frames.
        fps: frame rate [1/s].
        width: frame width [px].
        height: frame height [px].
        seconds: wall-clock time of rendering and encoding [s].
    """

    path: Path
    frames: int
    fps: float
    width: int
    height: int
    seconds: float

    @property
    def seconds_per_frame(self) -> float:
        """Wall-clock time per frame [s]."""
        return self.seconds / self.frames if self.frames else 0.0


def frame_indices(t: ArrayLike, fps: float) -> IntArray:
    """For each video frame at ``fps`` over the span of ``t``, the nearest sample index.

    Args:
        t: sample times [s], shape (T,), increasing.
        fps: video frame rate [1/s].
    """
    ta = np.asarray(t, dtype=np.float64)
    if not (np.isfinite(fps) and fps > 0):
        raise RenderError(f"frame rate {fps!r}: expected a positive number")
    n = int(np.floor((ta[-1] - ta[0]) * fps + 1e-9)) + 1
    times = ta[0] + np.arange(n) / fps
    right = np.clip(np.searchsorted(ta, times), 1, max(ta.size - 1, 1))
    left = right - 1
    if ta.size == 1:
        return np.zeros(n, dtype=np.int64)
    pick = np.where(np.abs(ta[left] - times) <= np.abs(ta[right] - times), left, right)
    return np.asarray(pick, dtype=np.int64)


def _ensure_offscreen_gl() -> None:
    """Make MuJoCo's renderer use ``MUJOCO_GL``'s back end where GLFW cannot open a window."""
    if has_display():
        return
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        gl = importlib.import_module("mujoco.rendering.classic.gl_context")
    except ImportError:  # pragma: no cover - older layouts choose per import only
        return
    current = getattr(gl, "GLContext", None)
    if current is not None and "glfw" in getattr(current, "__module__", "") \
            and os.environ["MUJOCO_GL"].lower() in ("egl", "osmesa"):
        importlib.reload(gl)


class FrameRenderer:
    """Offscreen renderer of single frames with stance marks (a context manager).

    Args:
        model: the compiled scene.
        width: frame width [px].
        height: frame height [px].
        camera: name of a model camera; ``None`` or a missing name: a free camera
            looking at the centre of mass.
        feet: the feet whose stance is marked.
        shadows: render shadows and reflections (slower on software GL).
        floor_z: floor height [m], where stance marks are drawn.

    Raises:
        RenderError: no GL back end, or a size beyond the scene's offscreen buffer.
    """

    def __init__(self, model: mujoco.MjModel, width: int = 640, height: int = 480, *,
                 camera: str | None = "track", feet: Sequence[FootNames] = FEET,
                 shadows: bool = False, floor_z: float = 0.0) -> None:
        if width < 16 or height < 16:
            raise RenderError(f"frame size {width}x{height}: expected at least 16x16 px")
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise RenderError(f"frame size {width}x{height} exceeds the scene's offscreen "
                              f"buffer {model.vis.global_.offwidth}x"
                              f"{model.vis.global_.offheight} (<visual><global offwidth "
                              "offheight>)")
        self.model = model
        self.data = mujoco.MjData(model)
        _ensure_offscreen_gl()
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as exc:  # mujoco raises FatalError or RuntimeError by back end
            gl = os.environ.get("MUJOCO_GL", "<unset>")
            raise RenderError(
                f"offscreen rendering unavailable (MUJOCO_GL={gl}, display "
                f"{'present' if has_display() else 'absent'}): {exc}; set MUJOCO_GL=egl "
                "(or osmesa) before mujoco is first imported") from None
        self._cam_id = -1 if camera is None else \
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        self._free = mujoco.MjvCamera()
        mujoco.mjv_defaultFreeCamera(model, self._free)
        self._free.distance = 1.3
        self._free.elevation = -15.0
        self._free.azimuth = 135.0
        self._shadows = shadows
        self._floor_z = float(floor_z)
        self._feet = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f.geom) for f in feet]

    def __enter__(self) -> FrameRenderer:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        """Free the GL context (idempotent)."""
        renderer = getattr(self, "_renderer", None)
        if renderer is not None:
            renderer.close()
            self._renderer = None

    def _mark_stance(self, stance: Sequence[bool]) -> None:
        """A flat green outline on the floor under each stance foot, turned with the foot."""
        scn = self._renderer.scene
        for g, on in zip(self._feet, stance, strict=False):
            if not on or g < 0 or scn.ngeom >= scn.maxgeom:
                continue
            size = self.model.geom_size[g]
            rot = self.data.geom_xmat[g].reshape(3, 3)
            yaw = math.atan2(rot[1, 0], rot[0, 0])
            c, s = math.cos(yaw), math.sin(yaw)
            flat = np.array([c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0])
            centre = self.data.geom_xpos[g] - rot[:, 2] * size[2]
            pos = np.array([centre[0], centre[1], self._floor_z + 0.001])
            mujoco.mjv_initGeom(scn.geoms[scn.ngeom], int(mujoco.mjtGeom.mjGEOM_BOX),
                                np.array([size[0] + 0.008, size[1] + 0.008, 0.001]), pos,
                                flat, _STANCE_RGBA)
            scn.ngeom += 1

    def render(self, qpos: ArrayLike, stance: Sequence[bool] | None = None) -> NDArray[np.uint8]:
        """One frame, shape (height, width, 3), RGB.

        Args:
            qpos: model coordinates, shape (nq,).
            stance: per foot, whether to mark it as in stance.
        """
        if self._renderer is None:
            raise RenderError("renderer is closed")
        self.data.qpos[:] = np.asarray(qpos, dtype=np.float64).reshape(self.model.nq)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        if self._cam_id >= 0:
            self._renderer.update_scene(self.data, camera=self._cam_id)
        else:
            self._free.lookat[:] = self.data.subtree_com[1 if self.model.nbody > 1 else 0]
            self._renderer.update_scene(self.data, camera=self._free)
        flags = self._renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = int(self._shadows)
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = int(self._shadows)
        if stance is not None:
            self._mark_stance(stance)
        return np.asarray(self._renderer.render(), dtype=np.uint8)


def render_video(model: mujoco.MjModel, qpos: ArrayLike, t: ArrayLike,
                 path: str | os.PathLike[str], *, fps: float | None = None,
                 stance: ArrayLike | None = None, width: int = 640,
                 height: int = 480,
                 camera: str | None = "track", shadows: bool = False,
                 progress: Progress | None = None) -> RenderStats:
    """Render frames to an ``.mp4`` (H.264) or ``.gif``.

    The file is written in place: a caller that must not leave a half-written video
    renders into a temporary path and moves it (as :func:`fpca_robot.fileio.atomic_path`
    does; the suffix picks the format, so the temporary path keeps it).

    Args:
        model: the compiled scene.
        qpos: model coordinates per sample, shape (T, nq).
        t: sample times [s], shape (T,).
        path: output file; its suffix picks the format.
        fps: video frame rate [1/s]; default the samples' own rate (at most 60).
        stance: stance flags per sample and foot, shape (T, F); ``None``: no marks.
        width: frame width [px] (even for mp4).
        height: frame height [px] (even for mp4).
        camera: model camera to film with (see :class:`FrameRenderer`).
        shadows: shadows and reflections (slower).
        progress: called with 1 after each frame.

    Raises:
        RenderError: unknown suffix, odd mp4 size, shapes that disagree, no GL back end.
    """
    import imageio.v2 as imageio

    out = Path(path)
    suffix = out.suffix.lower()
    if suffix not in _FORMATS:
        raise RenderError(f"{out}: unknown video format {suffix or '(none)'}; use "
                          f"{' or '.join(_FORMATS)}")
    if suffix == ".mp4" and (width % 2 or height % 2):
        raise RenderError(f"{out}: mp4 frames need an even size, got {width}x{height}")
    qp = np.asarray(qpos, dtype=np.float64)
    ta = np.asarray(t, dtype=np.float64)
    if qp.ndim != 2 or qp.shape[1] != model.nq or ta.shape != (qp.shape[0],) or ta.size == 0:
        raise RenderError(f"qpos has shape {qp.shape} and t {ta.shape}; expected (T, "
                          f"{model.nq}) and (T,) with T >= 1")
    st = None if stance is None else np.asarray(stance, dtype=bool)
    if st is not None and st.shape[0] != qp.shape[0]:
        raise RenderError(f"stance has {st.shape[0]} rows, expected {qp.shape[0]}")
    if fps is None:
        own = 1.0 / float(np.median(np.diff(ta))) if ta.size > 1 else 30.0
        fps = min(own, 60.0)
    picks = frame_indices(ta, fps)
    start = time.perf_counter()
    out.parent.mkdir(parents=True, exist_ok=True)
    with FrameRenderer(model, width, height, camera=camera, shadows=shadows) as fr:
        if suffix == ".mp4":
            ffmpeg_dies_with_parent()  # no ffmpeg left writing if this process is killed
            writer = imageio.get_writer(out, format="FFMPEG", fps=fps, codec="libx264",
                                        macro_block_size=2, ffmpeg_log_level="error",
                                        ffmpeg_params=["-preset", "veryfast"])
        else:
            writer = imageio.get_writer(out, format="GIF", mode="I",
                                        duration=1000.0 / fps, loop=0)
        with writer:
            for k in picks:
                writer.append_data(fr.render(qp[k], None if st is None else st[k].tolist()))
                if progress is not None:
                    progress(1)
    return RenderStats(out, int(picks.size), float(fps), width, height,
                       time.perf_counter() - start)


def view(model: mujoco.MjModel, qpos: ArrayLike, t: ArrayLike, *, loop: bool = True) -> None:
    """Play frames in MuJoCo's interactive viewer at real time until the window closes.

    Args:
        model: the compiled scene.
        qpos: model coordinates per sample, shape (T, nq).
        t: sample times [s], shape (T,).
        loop: start again after the last frame.

    Raises:
        RenderError: there is no display.
    """
    if not has_display():
        raise RenderError("no display (DISPLAY and WAYLAND_DISPLAY are unset): the "
                          "interactive viewer needs one; use 'fpca-robot render' to write a "
                          "video instead")
    import mujoco.viewer

    qp = np.asarray(qpos, dtype=np.float64)
    ta = np.asarray(t, dtype=np.float64)
    data = mujoco.MjData(model)
    with mujoco.viewer.launch_passive(model, data) as viewer:
        while viewer.is_running():
            begin = time.perf_counter()
            for k in range(qp.shape[0]):
                if not viewer.is_running():
                    break
                data.qpos[:] = qp[k]
                mujoco.mj_forward(model, data)
                viewer.sync()
                due = begin + (ta[k] - ta[0])
                time.sleep(max(0.0, due - time.perf_counter()))
            if not loop:
                break
