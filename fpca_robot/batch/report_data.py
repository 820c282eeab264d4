"""What the batch report shows, computed from the ``runs`` table.

:func:`load_report` reads a results database and returns the summary, the pass rate of
every check, the values of the histograms, the worst clips and the rows of the clip table.
The HTML is made by :mod:`fpca_robot.batch.report_html`.
"""

from __future__ import annotations

import json
import os
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from fpca_robot.batch.store import read_runs

__all__ = ["HISTOGRAMS", "TABLE_COLUMNS", "CheckRate", "ReportData", "load_report"]

HISTOGRAMS: tuple[tuple[str, str], ...] = (
    ("seconds", "task wall time per clip [s]"),
    ("duration_s", "robot trajectory duration [s]"),
    ("speed_m_s", "robot root speed [m/s]"),
    ("time_scale", "retarget slow-down factor"),
    ("max_tilt_deg", "largest torso tilt in physics [deg]"),
    ("fell_at_s", "time of the fall [s]"),
)
"""Columns drawn as histograms, with their axis labels."""

TABLE_COLUMNS: tuple[tuple[str, str], ...] = (
    ("clip_path", "clip"), ("status", "status"), ("n_hard_failed", "hard failed"),
    ("hard_failures", "hard failures"), ("warnings", "warnings"),
    ("convention", "skeleton"), ("duration_s", "duration [s]"),
    ("speed_m_s", "speed [m/s]"), ("time_scale", "slow-down"),
    ("fell_at_s", "fell at [s]"), ("max_tilt_deg", "max tilt [deg]"),
    ("seconds", "task [s]"), ("worker", "worker"), ("error", "error"),
)
"""Columns of the clip table: database column, heading."""


@dataclass(frozen=True)
class CheckRate:
    """How often one validation check passed.

    Attributes:
        name: the check.
        hard: a hard check (decides ``passed``) or a soft one (a warning).
        passed: clips where it passed; total: clips where it was evaluated.
    """

    name: str
    hard: bool
    passed: int
    total: int

    @property
    def rate(self) -> float:
        """Fraction passed, in [0, 1] (0 when never evaluated)."""
        return self.passed / self.total if self.total else 0.0


@dataclass
class ReportData:
    """Everything the report shows.

    Attributes:
        db: the database file.
        summary: ``clips``, ``passed``, ``failed``, ``errors``, ``robots``, ``versions``,
            ``workers``, ``task_seconds`` (sum), ``first``/``last`` finished_at.
        checks: pass rates, in the validation's order.
        values: column name to the finite values of each histogram column.
        worst: the worst rows that did not pass (errors first, then most hard checks
            failed, then the earliest fall), at most ``n_worst``.
        rows: every row (the table's columns only), sorted by clip path.
    """

    db: str
    summary: dict[str, Any]
    checks: list[CheckRate]
    values: dict[str, list[float]]
    worst: list[dict[str, Any]]
    rows: list[dict[str, Any]] = field(default_factory=list)


def _badness(row: dict[str, Any]) -> tuple[float, ...]:
    status = {"error": 0, "failed": 1, "passed": 2}.get(row["status"], 0)
    fell = row.get("fell_at_s")
    return (status, -(row.get("n_hard_failed") or 0), fell if fell is not None else 1e300,
            -(row.get("max_tilt_deg") or 0.0))


def load_report(db: str | os.PathLike[str], *, n_worst: int = 10) -> ReportData:
    """Read the results database and compute the report.

    Args:
        db: a database written by ``fpca-robot batch``.
        n_worst: how many worst clips to list.

    Raises:
        BatchError: the file is missing or not a results database.
    """
    runs = list(read_runs(db))
    status = Counter(r["status"] for r in runs)
    passed: Counter[str] = Counter()
    total: Counter[str] = Counter()
    hard: dict[str, bool] = {}
    for r in runs:
        if not r["report"]:
            continue
        for check in json.loads(r["report"]).get("checks", []):
            name = check["name"]
            hard.setdefault(name, bool(check["hard"]))
            total[name] += 1
            passed[name] += bool(check["passed"])
    values = {col: [float(r[col]) for r in runs if isinstance(r.get(col), (int, float))]
              for col, _ in HISTOGRAMS}
    finished = sorted(str(r["finished_at"]) for r in runs if r["finished_at"])
    summary = {
        "clips": len(runs), "passed": status["passed"], "failed": status["failed"],
        "errors": status["error"],
        "robots": sorted({str(r["robot"]) for r in runs if r["robot"]}),
        "versions": sorted({str(r["version"]) for r in runs if r["version"]}),
        "workers": len({r["worker"] for r in runs if r["worker"] and r["worker"] != "client"}),
        "task_seconds": float(sum(r["seconds"] or 0.0 for r in runs)),
        "first": finished[0] if finished else None,
        "last": finished[-1] if finished else None,
    }
    cols = [c for c, _ in TABLE_COLUMNS]
    rows = sorted(({c: r.get(c) for c in cols} for r in runs), key=lambda r: str(r["clip_path"]))
    worst = [r for r in sorted(rows, key=_badness) if r["status"] != "passed"][:n_worst]
    checks = [CheckRate(n, hard[n], passed[n], total[n]) for n in hard]
    return ReportData(os.fspath(db), summary, checks, values, worst, rows)
