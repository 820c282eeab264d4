"""The results database: one SQLite file (standard library, WAL mode), table ``runs``.

One row per clip content and options: the primary key is ``(clip_sha256,
options_sha256)``, so a rerun finds what is done whatever the clip's file is called now.
Only the batch's client writes (workers send their records back); every record is
committed as it arrives, so an interrupted batch keeps every finished clip, and readers
(``fpca-robot report``, ``sqlite3``) can look while a batch runs (WAL).
"""

from __future__ import annotations

import os
import sqlite3
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from fpca_robot.batch.options import BatchError

__all__ = ["COLUMNS", "SCHEMA_VERSION", "STATUSES", "ResultStore", "read_runs"]

SCHEMA_VERSION = 1
STATUSES = ("passed", "failed", "error")

COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("clip_path", "TEXT NOT NULL", "the clip as named on the client's command line"),
    ("clip_sha256", "TEXT NOT NULL", "SHA-256 of the clip's bytes"),
    ("options_sha256", "TEXT NOT NULL", "SHA-256 of the options and the robot description"),
    ("status", "TEXT NOT NULL", "passed (every hard check), failed, or error"),
    ("error", "TEXT", "why the clip could not be read, retargeted or validated"),
    ("report", "TEXT", "the validation JSON ('validate --json'), with a retarget summary"),
    ("seconds", "REAL", "wall time of the clip's task on its worker [s]"),
    ("worker", "TEXT", "the Dask worker's address"),
    ("finished_at", "TEXT", "when the task finished (ISO 8601, UTC)"),
    ("version", "TEXT", "fpca-robot version of the worker"),
    ("robot", "TEXT", "robot name"),
    ("options", "TEXT", "the batch options (JSON)"),
    ("convention", "TEXT", "skeleton naming detected (bandai, cmu, ...)"),
    ("source_frames", "INTEGER", "frames of the clip"),
    ("source_fps", "REAL", "frame rate of the clip [1/s]"),
    ("frames", "INTEGER", "frames of the robot trajectory"),
    ("duration_s", "REAL", "duration of the robot trajectory [s]"),
    ("time_scale", "REAL", "slow-down of the retarget (velocity x torque; 1 = none)"),
    ("speed_m_s", "REAL", "mean horizontal speed of the robot's root [m/s]"),
    ("n_hard_failed", "INTEGER", "hard checks failed"),
    ("hard_failures", "TEXT", "names of the failed hard checks, comma-separated"),
    ("warnings", "TEXT", "names of the failed soft checks, comma-separated"),
    ("fell_at_s", "REAL", "time of the fall in physics [s], NULL if upright or no physics"),
    ("max_tilt_deg", "REAL", "largest torso tilt in physics [deg]"),
    ("tracking_rmse_rad", "REAL", "joint tracking RMSE in physics [rad]"),
    ("physics_seconds", "REAL", "wall time of the physics playback [s]"),
    ("read_seconds", "REAL", "wall time: parse the BVH and load the robot [s]"),
    ("retarget_seconds", "REAL", "wall time of the retarget [s]"),
    ("validate_seconds", "REAL", "wall time of the validation, physics included [s]"),
)
NAMES = tuple(name for name, _, _ in COLUMNS)


def _schema() -> str:
    cols = ",\n  ".join(f"{name} {kind}" for name, kind, _ in COLUMNS)
    return (f"CREATE TABLE IF NOT EXISTS runs (\n  {cols},\n"
            "  PRIMARY KEY (clip_sha256, options_sha256),\n"
            f"  CHECK (status IN ({', '.join(repr(s) for s in STATUSES)}))\n)")


def _connect(path: Path, *, create: bool) -> sqlite3.Connection:
    if not create and not path.is_file():
        raise BatchError(f"{path}: no such results database")
    try:
        con = sqlite3.connect(os.fspath(path), timeout=30.0)
        con.execute("PRAGMA user_version").fetchone()
    except sqlite3.DatabaseError as exc:
        raise BatchError(f"{path}: not a results database ({exc})") from None
    return con


class ResultStore:
    """The results database of a batch, open for writing.

    Args:
        path: the SQLite file; created (with its folder) when missing.

    Raises:
        BatchError: the file is not SQLite, or has a ``runs`` table of another schema.
    """

    def __init__(self, path: str | os.PathLike[str]):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._con = _connect(self.path, create=True)
        try:
            self._con.execute("PRAGMA journal_mode=WAL")
            # In WAL mode a commit then survives the process (Ctrl-C, a crash) without
            # waiting for the disk; only a power cut can lose the last ones.
            self._con.execute("PRAGMA synchronous=NORMAL")
            version = self._con.execute("PRAGMA user_version").fetchone()[0]
            tables = {r[0] for r in self._con.execute(
                "SELECT name FROM sqlite_master WHERE type='table'")}
            if "runs" in tables and version != SCHEMA_VERSION:
                raise BatchError(f"{self.path}: table runs has schema version {version}; "
                                 f"expected {SCHEMA_VERSION}")
            with self._con:
                self._con.execute(_schema())
                self._con.execute("CREATE INDEX IF NOT EXISTS runs_status ON runs(status)")
                self._con.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
        except sqlite3.DatabaseError as exc:
            self._con.close()
            raise BatchError(f"{self.path}: not a results database ({exc})") from None
        except BaseException:
            self._con.close()
            raise

    def close(self) -> None:
        """Close the database."""
        self._con.close()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def done_keys(self, options_sha256: str, statuses: Iterable[str] = STATUSES) -> set[str]:
        """``clip_sha256`` of every clip with a result for these options and statuses."""
        wanted = tuple(statuses)
        marks = ",".join("?" * len(wanted))
        rows = self._con.execute(
            f"SELECT clip_sha256 FROM runs WHERE options_sha256 = ? AND status IN ({marks})",
            (options_sha256, *wanted))
        return {r[0] for r in rows}

    def put(self, record: dict[str, Any], *, replace: bool = False) -> None:
        """Write one record and commit it.

        Args:
            record: column name to value (missing columns are NULL; unknown keys refused).
            replace: overwrite a row with the same key (``--force``, an error retried);
                otherwise a second result for the same clip and options is an error.

        Raises:
            BatchError: an unknown column, or a duplicate without ``replace``.
        """
        unknown = set(record) - set(NAMES)
        if unknown:
            raise BatchError(f"record of {record.get('clip_path')}: unknown columns "
                             f"{sorted(unknown)}")
        verb = "INSERT OR REPLACE" if replace else "INSERT"
        values = [record.get(name) for name in NAMES]
        try:
            with self._con:
                self._con.execute(f"{verb} INTO runs ({', '.join(NAMES)}) VALUES "
                                  f"({', '.join('?' * len(NAMES))})", values)
        except sqlite3.IntegrityError as exc:
            raise BatchError(f"{self.path}: second result for {record.get('clip_path')} "
                             f"(clip {record.get('clip_sha256')}): {exc}") from None

    def count(self) -> int:
        """Rows in ``runs``."""
        return int(self._con.execute("SELECT COUNT(*) FROM runs").fetchone()[0])


def read_runs(path: str | os.PathLike[str]) -> Iterator[dict[str, Any]]:
    """Every row of ``runs`` as a dict (column name to value), in ``finished_at`` order.

    Raises:
        BatchError: the file is missing, not SQLite, or has no ``runs`` table.
    """
    p = Path(path)
    con = _connect(p, create=False)
    try:
        con.row_factory = sqlite3.Row
        try:
            rows = con.execute("SELECT * FROM runs ORDER BY finished_at, clip_path")
        except sqlite3.OperationalError as exc:
            raise BatchError(f"{p}: not a results database ({exc})") from None
        for row in rows:
            yield dict(row)
    finally:
        con.close()
