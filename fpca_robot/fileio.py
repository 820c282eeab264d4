"""Atomic file output: a failed run never leaves a half-written file."""

from __future__ import annotations

import contextlib
import errno
import math
import os
import re
import shutil
import stat
import tempfile
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

from fpca_robot.errors import FpcaRobotError, OutputError

__all__ = ["MAX_ARRAY_BYTES", "STALE_UNKNOWN_S", "atomic_path", "atomic_write",
           "check_destination", "check_npz_sizes", "clear_protected_inputs", "json_ready",
           "npz_read_problem", "protect_inputs", "remove_stale_parts", "save_npz_atomic",
           "umask", "write_error"]


def umask() -> int:
    """The process's file-creation mask (read without changing it)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


_PROTECTED: set[tuple[int, int]] = set()  # (device, inode) of this run's input files
_WRITE_ERRNOS = {errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EPERM, errno.EDQUOT,
                 errno.EFBIG, errno.EISDIR, errno.ENOTDIR}


def write_error(path: str | os.PathLike[str], exc: BaseException) -> OutputError | None:
    """The one-line error for a write to ``path`` that the file system refused.

    Returns:
        An :class:`OutputError` naming ``path`` for a read-only or full file system, a
        missing permission and the like; ``None`` for any other exception.
    """
    if isinstance(exc, OSError) and not isinstance(exc, FpcaRobotError) and \
            exc.errno in _WRITE_ERRNOS:
        return OutputError(f"{path}: cannot write: {exc.strerror or exc}")
    return None


def _pid_alive(pid: int) -> bool:
    """Whether process ``pid`` may still run (``True`` when it cannot be told)."""
    if os.name != "posix" or not 0 < pid < 2**31:
        return True  # os.kill(pid, 0) would terminate the process on Windows
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True  # another user's process
    return True


STALE_UNKNOWN_S = 24 * 3600.0
"""Age [s] after which a temporary without a process ID in its name counts as stale."""


def _untouched(entry: os.DirEntry[str]) -> bool:
    """Whether ``entry`` was last modified more than :data:`STALE_UNKNOWN_S` ago."""
    try:
        return entry.stat(follow_symlinks=False).st_mtime < time.time() - STALE_UNKNOWN_S
    except OSError:
        return False


def remove_stale_parts(target: str | os.PathLike[str], suffix: str = "") -> list[Path]:
    """Remove the temporaries of earlier writes to ``target`` whose process is dead.

    Temporaries are named ``.NAME.<pid>.XXXXXXXX.part<suffix>`` beside ``target``; one
    whose ``pid`` no longer runs is left over from a killed run (SIGKILL, a power cut).
    Those of live processes are kept, and nothing else is touched. Temporaries of the
    earlier naming without a process ID (``.NAME.XXXXXXXX.part<suffix>``) are removed once
    untouched for :data:`STALE_UNKNOWN_S`.

    Args:
        target: the destination (a file, or a folder for :mod:`fpca_robot.fileset`).
        suffix: the temporaries' ending after ``.part`` (the target's own suffix for
            files written by :func:`atomic_path`).

    Returns:
        The paths removed.
    """
    dest = Path(target)
    name, end = re.escape(dest.name), re.escape(suffix)
    pattern = re.compile(rf"\.{name}\.(\d+)\.[A-Za-z0-9_]+\.part{end}")
    unowned = re.compile(rf"\.{name}\.[A-Za-z0-9_]{{8}}\.part{end}")
    removed: list[Path] = []
    try:
        entries = list(os.scandir(dest.parent))
    except OSError:
        return removed
    for entry in entries:
        match = pattern.fullmatch(entry.name)
        if match is not None:
            if _pid_alive(int(match.group(1))):
                continue
        elif unowned.fullmatch(entry.name) is None or not _untouched(entry):
            continue
        path = Path(entry.path)
        with contextlib.suppress(OSError):
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(path)
            else:
                path.unlink()
            removed.append(path)
    return removed


def protect_inputs(paths: Iterable[str | os.PathLike[str]]) -> None:
    """Register the run's input files: :func:`atomic_path` then refuses to replace them.

    Paths that do not name an existing file are ignored.
    """
    for p in paths:
        with contextlib.suppress(OSError, ValueError):
            st = os.stat(p)
            if stat.S_ISREG(st.st_mode):
                _PROTECTED.add((st.st_dev, st.st_ino))


def clear_protected_inputs() -> None:
    """Forget the inputs registered by :func:`protect_inputs` (the next run's are others)."""
    _PROTECTED.clear()


def check_destination(path: str | os.PathLike[str], *, allow_directory: bool = False) -> Path:
    """The file an output to ``path`` replaces, after the checks that keep data safe.

    A symlink is followed (the file it points at is replaced; the link stays).

    Args:
        path: the output path as given.
        allow_directory: accept an existing directory (for outputs that are folders).

    Returns:
        The resolved destination.

    Raises:
        OutputError: ``path`` is an input of this run, a directory, or a device, FIFO or
            socket (which a replacement would turn into a regular file).
    """
    real = Path(os.path.realpath(path))
    try:
        st = os.stat(real)
    except FileNotFoundError:
        return real
    except OSError as exc:
        raise OutputError(f"{path}: cannot write there: {exc.strerror or exc}") from None
    if stat.S_ISDIR(st.st_mode):
        if allow_directory:
            return real
        raise OutputError(f"{path}: is a directory; expected a file name")
    if not stat.S_ISREG(st.st_mode):
        raise OutputError(f"{path}: is not a regular file (a device, FIFO or socket); "
                          "refusing to replace it")
    if (st.st_dev, st.st_ino) in _PROTECTED:
        raise OutputError(f"{path}: is also an input of this command; refusing to replace "
                          "it (choose another output name)")
    return real


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically.

    On any exception the temporary file is removed and ``path`` is left as it was. The
    parent folder is created if needed. An existing file keeps its mode and (where the
    process may set it) its owner; a symlink's target is replaced, not the link. The
    temporary name holds this process's ID, and the temporaries of the same destination
    left by dead processes are removed first (:func:`remove_stale_parts`).

    Raises:
        OutputError: see :func:`check_destination`; or the file system refuses the write
            (read-only, full, no permission), naming ``path``.
    """
    target = check_destination(path)
    try:
        before: os.stat_result | None = os.stat(target)
    except FileNotFoundError:
        before = None
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_parts(target, target.suffix)
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.{os.getpid()}.",
                                        suffix=".part" + target.suffix, dir=target.parent)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write: {exc.strerror or exc}") from None
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        if before is None:
            os.chmod(tmp, 0o666 & ~umask())  # mkstemp makes it private; use the usual mode
        else:
            os.chmod(tmp, stat.S_IMODE(before.st_mode))
            with contextlib.suppress(PermissionError):
                os.chown(tmp, before.st_uid, before.st_gid)
        os.replace(tmp, target)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        error = write_error(path, exc)
        if error is not None:
            raise error from None
        raise


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "w",
                 encoding: str | None = "utf-8") -> Iterator[IO[Any]]:
    """Open a file for writing that appears at ``path`` only when the block succeeds."""
    if "b" in mode:
        encoding = None
    with atomic_path(path) as tmp, open(tmp, mode, encoding=encoding) as fh:
        yield fh
        fh.flush()
        os.fsync(fh.fileno())


MAX_ARRAY_BYTES = 1 << 30
"""Largest array an input ``.npz`` may hold once inflated [bytes] (1 GiB)."""


def check_npz_sizes(path: str | os.PathLike[str], max_bytes: int = MAX_ARRAY_BYTES) -> None:
    """Refuse an ``.npz`` whose arrays would be too large, before anything is inflated.

    Each member's declared uncompressed size and its ``.npy`` header (shape and dtype) are
    read without reading the data, so a small file that inflates to gigabytes or a header
    declaring a huge array is refused at once.

    Raises:
        ValueError: naming the array, its size and the cap; or a header that cannot be read
            (a file that is not a zip archive is left to the caller's reader).
    """
    import zipfile

    if not zipfile.is_zipfile(path):
        return
    with zipfile.ZipFile(path) as archive:
        for info in archive.infolist():
            name = info.filename.removesuffix(".npy")
            if info.file_size > max_bytes + 4096:
                raise ValueError(f"array {name!r} inflates to {info.file_size} bytes, more "
                                 f"than the {max_bytes} allowed")
            with archive.open(info) as fh:
                version = np.lib.format.read_magic(fh)
                if version == (1, 0):
                    shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
                else:
                    shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
            size = math.prod(int(d) for d in shape) * dtype.itemsize
            if size > max_bytes:
                raise ValueError(f"array {name!r} declares shape {tuple(shape)} of {dtype} "
                                 f"({size} bytes), more than the {max_bytes} allowed")


def npz_read_problem(path: str | os.PathLike[str], exc: BaseException, what: str) -> str:
    """Why ``np.load(path, allow_pickle=False)`` (or reading a member) failed, in words.

    numpy takes any file that is neither a zip archive nor a ``.npy`` array for a pickle,
    and refuses object arrays: those are told apart from plain corruption.

    Args:
        path: the file.
        exc: what numpy (or zipfile, zlib) raised.
        what: the kind of file expected (``"trajectory"``, ``"model"``).

    Returns:
        The message, starting with ``path``.
    """
    text = str(exc)
    if "pickle" in text.lower():
        try:
            with open(path, "rb") as fh:
                head = fh.read(2)
        except OSError:
            head = b""
        if "Object arrays" in text:
            return (f"{path}: an array in it holds pickled Python objects, which are not "
                    f"loaded for safety; a {what} file holds plain numbers and strings")
        if head[:1] == b"\x80":
            return (f"{path}: holds pickled Python objects, which are not loaded for "
                    f"safety; expected a {what} .npz file")
        return (f"{path}: not a {what} .npz file (neither a zip archive nor a .npy "
                "array)")
    return f"{path}: not a readable .npz {what} file (corrupt or truncated): {text}"


def save_npz_atomic(path: str | os.PathLike[str], **arrays: Any) -> None:
    """Write arrays to an ``.npz`` file atomically (no pickles: object arrays refused)."""
    with atomic_write(path, "wb") as fh:
        np.savez(fh, **arrays)


def json_ready(value: Any) -> Any:
    """``value`` in plain JSON types, with every non-finite float as ``None``.

    Numpy scalars and arrays become Python numbers and lists, paths strings, tuples lists
    (JSON has no inf or NaN). Dicts and lists are copied recursively (keys become strings);
    other values are returned as they are.
    """
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, Path):
        return str(value)
    return value
