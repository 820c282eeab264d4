"""``fpca-robot report``: the HTML report of a batch's results database."""

from __future__ import annotations

import argparse
from typing import Any

from fpca_robot.cli.common import int_at_least

__all__ = ["register", "run"]

_EPILOG = """\
The report is one self-contained HTML file (images and script inline, nothing fetched):
the summary (clips passed, failed, errors), the pass rate of every check, histograms of
the task time, trajectory duration, speed, slow-down, tilt and fall time, the worst
clips, and a table of every clip that sorts on a click of a heading and filters by text
and status. It can be written while a batch is still running.

examples:
  fpca-robot report results.sqlite -o report.html
  fpca-robot report results.sqlite -o report.html --worst 25
"""


def run(args: argparse.Namespace) -> int:
    """Write the report and say what it holds."""
    from fpca_robot.batch.report_html import write_report

    data = write_report(args.db, args.output, n_worst=args.worst)
    s = data.summary
    print(f"{args.output}: {s['clips']} clips ({s['passed']} passed, {s['failed']} failed, "
          f"{s['errors']} errors), {len(data.checks)} checks")
    return 0


def register(subparsers: Any) -> None:
    """Add the ``report`` subcommand."""
    p = subparsers.add_parser(
        "report", help="HTML report of a batch's results database",
        description="Write one self-contained HTML page about a results database of "
        "'fpca-robot batch': summary, pass rates per check, histograms, the worst clips "
        "and a sortable, filterable table of every clip.",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("db", metavar="RESULTS.sqlite", help="the batch's results database")
    p.add_argument("-o", "--output", required=True, metavar="REPORT.html",
                   help="the HTML file to write")
    p.add_argument("--worst", type=int_at_least(0, "number of clips (0 or more)"),
                   default=10, metavar="N", help="worst clips listed (default 10)")
    p.set_defaults(func=run)
