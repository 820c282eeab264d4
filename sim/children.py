"""Child processes that do not outlive the renderer: the ffmpeg that encodes a video.

imageio starts ffmpeg in a process group of its own (so that Ctrl-C reaches only Python);
a renderer killed outright (SIGKILL, the out-of-memory killer) would leave that ffmpeg
running and writing. On Linux, :func:`ffmpeg_dies_with_parent` has the kernel send the
child SIGKILL when the thread that started it dies (``prctl(PR_SET_PDEATHSIG)``); elsewhere
it changes nothing. The renderer starts and closes its ffmpeg in one thread.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable
from typing import Any

__all__ = ["die_with_parent", "ffmpeg_dies_with_parent"]

_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def die_with_parent(parent: int) -> None:
    """Ask the kernel to kill this process when its parent dies (Linux; a ``preexec_fn``).

    Args:
        parent: the parent's process ID before the fork; if the parent died before this
            ran, the process exits at once.
    """
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != parent:
        os._exit(1)


def _chain(first: Callable[[], Any] | None, parent: int) -> Callable[[], None]:
    def preexec() -> None:
        if first is not None:
            first()
        die_with_parent(parent)

    return preexec


def ffmpeg_dies_with_parent() -> bool:
    """Have every ffmpeg that imageio-ffmpeg starts from now on die with its parent.

    Only on Linux, and only where imageio-ffmpeg builds its ``Popen`` arguments as the
    tested versions do (``imageio_ffmpeg._io._popen_kwargs``); calling it again changes
    nothing.

    Returns:
        Whether ffmpeg children now die with their parent.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        from imageio_ffmpeg import _io as ffmpeg_io  # type: ignore[import-untyped]
    except ImportError:
        return False
    original = getattr(ffmpeg_io, "_popen_kwargs", None)
    if original is None:
        return False
    if getattr(original, "dies_with_parent", False):
        return True

    def popen_kwargs(*args: Any, **kwargs: Any) -> dict[str, Any]:
        options = dict(original(*args, **kwargs))
        options["preexec_fn"] = _chain(options.get("preexec_fn"), os.getpid())
        return options

    popen_kwargs.dies_with_parent = True  # type: ignore[attr-defined]
    ffmpeg_io._popen_kwargs = popen_kwargs
    return True
