"""A ``render`` killed outright leaves no ffmpeg running; its temporary file goes later.

The test holds ffmpeg's input pipe open before killing the renderer, so that an ffmpeg left
alive cannot end by itself on the closed pipe: only the kernel's parent-death signal ends it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import validation_cases as cases

from fpca_robot.fileio import atomic_write
from fpca_robot.robot import load_robot

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="parent-death signals are Linux only")


def _children(pid: int) -> dict[int, str]:
    """Child process ID -> command name of the live (not zombie) children of ``pid``."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        name = stat[stat.index("(") + 1:stat.rindex(")")]
        state, ppid = stat[stat.rindex(")") + 2:].split()[:2]
        if int(ppid) == pid and state != "Z":
            found[int(entry.name)] = name
    return found


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2] != "Z"


def _wait_for(condition: object, seconds: float) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if condition():  # type: ignore[operator]
            return True
        time.sleep(0.05)
    return False


def test_a_killed_render_takes_its_ffmpeg_along(tmp_path: Path) -> None:
    traj = cases.save_case(tmp_path / "stand.npz",
                           cases.standing(load_robot("op3"), seconds=120.0))
    out = tmp_path / "stand.mp4"
    env = {k: v for k, v in os.environ.items()
           if k not in ("DISPLAY", "WAYLAND_DISPLAY", "PYOPENGL_PLATFORM")}
    env.setdefault("MUJOCO_GL", "egl")
    render = subprocess.Popen([sys.executable, "-m", "fpca_robot", "render", str(traj),
                               "-o", str(out), "--width", "160", "--height", "120",
                               "--fps", "30"], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE)
    ffmpeg: list[int] = []
    held = -1
    try:
        def started() -> bool:
            ffmpeg[:] = [p for p, name in _children(render.pid).items()
                         if name.startswith("ffmpeg")]
            parts = list(tmp_path.glob(f".stand.mp4.{render.pid}.*.part.mp4"))
            return bool(ffmpeg) and bool(parts) and parts[0].stat().st_size > 0 \
                or render.poll() is not None
        assert _wait_for(started, 180.0), "render never started ffmpeg"
        assert render.poll() is None and ffmpeg, render.stderr.read() if render.stderr else ""
        # a second writer of ffmpeg's input: an orphan would wait on it, not see its end
        held = os.open(f"/proc/{ffmpeg[0]}/fd/0", os.O_WRONLY)
        render.kill()
        render.wait(timeout=30)
        assert _wait_for(lambda: not _alive(ffmpeg[0]), 20.0), "ffmpeg outlived render"
    finally:
        if held >= 0:
            os.close(held)
        if render.poll() is None:
            render.kill()
            render.wait()
        for pid in ffmpeg:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        if render.stderr is not None:
            render.stderr.close()
    stale = list(tmp_path.glob(".stand.mp4.*.part.mp4"))
    assert [p.name.split(".")[3] for p in stale] == [str(render.pid)]
    assert not out.exists()
    with atomic_write(out, "wb") as fh:  # the next write to the same destination
        fh.write(b"video")
    assert not list(tmp_path.glob(".stand.mp4.*")) and out.read_bytes() == b"video"
