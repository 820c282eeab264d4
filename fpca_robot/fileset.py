"""All-or-nothing output of several files into one folder.

:func:`atomic_folder` stages every file in a temporary folder beside the destination
(``.DIR.<pid>.XXXXXXXX.part``) and moves them into place only when the block succeeds: a
full disk, a refused write or an interrupt leaves the destination as it was (the files it
held before are restored, none of the new ones remain). A destination folder that does
not exist yet appears whole, in one rename. Staging folders of killed runs are removed by
the next output to the same folder (see :func:`fpca_robot.fileio.remove_stale_parts`).
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

from fpca_robot.errors import OutputError
from fpca_robot.fileio import (
    atomic_path,
    check_destination,
    remove_stale_parts,
    umask,
    write_error,
)

__all__ = ["FileSet", "atomic_folder"]

class FileSet:
    """The files of one :func:`atomic_folder` block, staged until the block succeeds.

    Attributes:
        directory: the destination folder, as given.
        staging: the temporary folder the files are written into.
    """

    def __init__(self, directory: Path, staging: Path):
        self.directory = directory
        self.staging = staging

    def path(self, name: str) -> Path:
        """The staging path to write the file ``name`` to (a plain file name).

        Raises:
            OutputError: ``name`` is empty, hidden, or holds a path separator.
        """
        if not name or name.startswith(".") or "/" in name or os.sep in name or \
                (os.altsep is not None and os.altsep in name):
            raise OutputError(f"{self.directory}: output name {name!r}: expected a plain "
                              "file name (no folder, not hidden)")
        return self.staging / name

    def final(self, name: str) -> Path:
        """Where the file ``name`` appears once the block succeeds."""
        return self.directory / name

    def names(self) -> list[str]:
        """The files staged so far (sorted; temporary files of unfinished writes excluded)."""
        return sorted(p.name for p in self.staging.iterdir()
                      if not p.name.startswith(".") and p.is_file())


def _move(staged: Path, target: Path) -> None:
    """Put ``staged`` at ``target`` (a rename; a copy beside it on another file system)."""
    try:
        os.replace(staged, target)
    except OSError as exc:
        if exc.errno != errno.EXDEV:
            raise
        with atomic_path(target) as tmp:
            shutil.copyfile(staged, tmp)


def _place_all(fs: FileSet, dest: Path) -> None:
    """Move the staged files into the existing folder ``dest``; undo every move on failure."""
    done: list[tuple[Path, Path | None]] = []  # (target, backup of what it held)
    try:
        for name in fs.names():
            staged = fs.staging / name
            target = check_destination(dest / name)
            backup: Path | None = None
            if target.exists():
                before = os.stat(target)
                os.chmod(staged, stat.S_IMODE(before.st_mode))
                with contextlib.suppress(PermissionError):
                    os.chown(staged, before.st_uid, before.st_gid)
                backup = target.with_name(f".{target.name}.{os.getpid()}.old")
                try:
                    os.link(target, backup)
                except OSError:
                    shutil.copy2(target, backup)
            try:
                _move(staged, target)
            except BaseException:
                if backup is not None:
                    backup.unlink(missing_ok=True)
                raise
            done.append((target, backup))
    except BaseException:
        for target, backup in reversed(done):
            if backup is None:
                target.unlink(missing_ok=True)
            else:
                os.replace(backup, target)
        raise
    for _, backup in done:
        if backup is not None:
            backup.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_folder(directory: str | os.PathLike[str]) -> Iterator[FileSet]:
    """Yield a :class:`FileSet`; its files appear in ``directory`` only if the block succeeds.

    Write each file to ``fileset.path(name)``. On success the files replace those of the
    same names in ``directory`` (created if needed; other files in it are kept; a replaced
    file keeps its mode and, where the process may set it, its owner). On any exception,
    ``directory`` is left exactly as it was and the staged files are removed.

    Raises:
        OutputError: ``directory`` is a file, a device, an input of this run, or the file
            system refuses the write (read-only, full, no permission), naming ``directory``.
    """
    dest = check_destination(directory, allow_directory=True)
    if dest.exists() and not dest.is_dir():
        raise OutputError(f"{directory}: exists and is not a folder")
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_parts(dest)
        staging = Path(tempfile.mkdtemp(prefix=f".{dest.name}.{os.getpid()}.",
                                        suffix=".part", dir=dest.parent))
    except OSError as exc:
        raise OutputError(f"{directory}: cannot write: {exc.strerror or exc}") from None
    fs = FileSet(Path(directory), staging)
    try:
        yield fs
        os.chmod(staging, 0o777 & ~umask())  # mkdtemp makes it private
        renamed = False
        if not dest.exists():
            try:
                os.rename(staging, dest)  # the whole folder appears at once
                renamed = True
            except OSError as exc:
                if exc.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                    raise
        if not renamed:
            _place_all(fs, dest)
    except OutputError as exc:  # a file's own write: name it where it would have gone
        raise OutputError(str(exc).replace(str(staging), str(directory))) from None
    except BaseException as exc:
        error = write_error(directory, exc)
        if error is not None:
            raise error from None
        raise
    finally:
        shutil.rmtree(staging, ignore_errors=True)
