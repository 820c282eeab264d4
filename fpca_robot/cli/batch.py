"""``fpca-robot batch``: retarget and validate a whole mocap library on Dask."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from fpca_robot.cli.common import expand_folders, int_at_least

__all__ = ["register", "run"]

_EPILOG = """\
Each clip is read, its skeleton detected, retargeted (the options of 'fpca-robot
retarget') and validated (those of 'fpca-robot validate'); the result goes into the
SQLite database's table 'runs' as soon as it arrives (see the README for its columns).
A folder stands for its *.bvh files.

Where it runs: by default a local Dask cluster of --workers processes (default: the
CPUs); --scheduler tcp://HOST:PORT uses an existing cluster instead ('dask scheduler' and
'dask worker', dask-jobqueue, Kubernetes). The client sends every clip's bytes and the
robot description (TOML and MJCF files), so the workers need no shared file system; only
the client writes the database. A worker that dies has its clips rerun elsewhere.

A rerun skips the clips whose content and options already have a result (whatever their
file is called now) and does only the missing ones; --force redoes every clip,
--retry-errors only those recorded as errors. A clip that cannot be read or retargeted
is an 'error' row with its message and does not stop the batch.

examples:
  fpca-robot batch clips/ --robot op3 --db results.sqlite
  fpca-robot batch lib/*.bvh --db results.sqlite --workers 2 --time-scale --json summary.json
  fpca-robot batch lib/ --db results.sqlite --scheduler tcp://scheduler-host:8786
  fpca-robot report results.sqlite -o report.html

summary JSON keys: total, done, skipped, passed, failed, errors, seconds, db, robot,
options_sha256, workers. Exit status 0 when the batch ran (whatever the clips' verdicts),
2 on bad input, 130 when interrupted (every finished clip is kept).
"""


def _summary_text(s: dict[str, Any]) -> str:
    rate = s["done"] / s["seconds"] if s["seconds"] > 0 else 0.0
    return (f"batch: {s['total']} clips: {s['done']} run ({s['passed']} passed, "
            f"{s['failed']} failed, {s['errors']} errors), {s['skipped']} already done; "
            f"{s['seconds']:.1f} s ({rate:.2f} clips/s on {s['workers']} worker threads)\n"
            f"results in {s['db']}")


def run(args: argparse.Namespace) -> int:
    """Run the batch, print (and write) the summary."""
    from tqdm import tqdm

    from fpca_robot.batch.options import BatchError, BatchOptions
    from fpca_robot.batch.runner import run_batch
    from fpca_robot.fda.threads import blas_single_thread
    from fpca_robot.fileio import atomic_write

    paths = expand_folders(args.clips, ".bvh",
                           lambda p: BatchError(f"{p}: folder holds no .bvh file"))
    options = BatchOptions(method=args.method, solver=args.solver,
                           time_scale=args.time_scale, smooth=args.smooth,
                           torque_scale=args.torque_scale, periodic=args.periodic,
                           physics=not args.no_physics)
    counts = {"passed": 0, "failed": 0, "error": 0, "skipped": 0}
    with tqdm(total=len(paths), desc="batch", unit="clip", disable=None, leave=False,
              file=sys.stderr, dynamic_ncols=True) as bar:

        def progress(status: str) -> None:
            counts[status] += 1
            done = counts["passed"] + counts["failed"] + counts["error"]
            bar.set_postfix_str(f"done {done}, failed {counts['failed']}, errors "
                                f"{counts['error']}, skipped {counts['skipped']}",
                                refresh=False)
            bar.update(1)

        with blas_single_thread():
            summary = run_batch(paths, args.robot, args.db, options,
                                scheduler=args.scheduler, workers=args.workers,
                                force=args.force, retry_errors=args.retry_errors,
                                progress=progress)
    report = summary.to_json()
    if args.json == "-":
        print(json.dumps(report, indent=2))
        return 0
    if args.json:
        with atomic_write(args.json) as fh:
            fh.write(json.dumps(report, indent=2) + "\n")
    print(_summary_text(report))
    return 0


def register(subparsers: Any) -> None:
    """Add the ``batch`` subcommand."""
    p = subparsers.add_parser(
        "batch", help="retarget and validate a whole mocap library on Dask, into SQLite",
        description="Retarget and validate every clip of a mocap library, on a local Dask "
        "cluster or an existing one; results go into a SQLite database, and a rerun does "
        "only the clips that have none.",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("clips", nargs="+", metavar="CLIP_OR_DIR",
                   help="BVH files, or folders of them")
    p.add_argument("--robot", default="op3",
                   help="robot .toml file, or a name in configs/ (default: op3)")
    p.add_argument("--db", required=True, metavar="RESULTS.sqlite",
                   help="results database (created when missing)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT", default=None,
                       help="an existing Dask scheduler (default: a local cluster)")
    where.add_argument("--workers", type=int_at_least(1, "number of workers (1 or more)"),
                       default=None, metavar="N",
                       help="worker processes of the local cluster (default: the CPUs)")
    p.add_argument("--method", choices=("map", "ik"), default="ik",
                   help="retargeting method (default: ik)")
    p.add_argument("--solver", choices=("batch", "mink"), default="batch",
                   help="IK solver (default: batch)")
    p.add_argument("--time-scale", action="store_true",
                   help="slow each motion so the velocity limits hold")
    p.add_argument("--smooth", action="store_true",
                   help="limit accelerations by smoothing")
    p.add_argument("--torque-scale", action="store_true",
                   help="slow further until the joint torques fit (implies --time-scale)")
    p.add_argument("--periodic", action="store_true",
                   help="every clip is one gait cycle")
    p.add_argument("--no-physics", action="store_true", help="skip physics playback")
    p.add_argument("--force", action="store_true",
                   help="redo every clip, replacing its result")
    p.add_argument("--retry-errors", action="store_true",
                   help="redo the clips whose result is an error")
    p.add_argument("--json", metavar="SUMMARY.json", default=None,
                   help="write the summary as JSON to a file ('-': standard output)")
    p.set_defaults(func=run)
