"""``fpca-robot sweep``: synthesize and validate motions on a grid of coefficients."""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import sys
from pathlib import Path
from typing import Any

from fpca_robot.fileio import json_ready

__all__ = ["register", "run", "sweep_json", "sweep_table"]

_EPILOG = """\
grid (values in standard deviations sqrt(lambda_i) of each eigen-motion; the
coefficients after the swept ones are 0; points are numbered from 0, first coefficient
fastest):
  4x3              4 points on alpha_1, 3 on alpha_2, each over [-E, E] (E = --extent,
                   default 2: the paper's 12 points of Fig. 6)
  5                5 points on each of the first --axes coefficients (default 2)
  -2:2:5           from -2 to 2 sd in 5 points, on each of the first --axes coefficients
  -2:2:5,-1:1:3    one LO:HI:N (or N) per coefficient
  4x3x3            three coefficients

A human-motion model (from 'fit') is synthesized, retargeted (--method, --time-scale) and
validated; a robot model (from 'robot-fit') is synthesized as a robot trajectory directly
(--respect-limits: the nearest coefficients inside the position and velocity limits).
Each motion is judged like 'fpca-robot validate' (--no-physics skips the playback;
--stabilizer plays it with the closed-loop stabilizer). --balance re-plans every point's
walk so the robot can walk it, as 'retarget --balance' does (a robot model's synthesized
joints as 'robot-synth --balance'; --torque-scale also slows the plan until the joint
torques fit), and implies --stabilizer: one cycle
of a periodic model, repeated --cycles times (default: the robot config's [balance]
cycles) between a still start and stop; a point the planner refuses (a jog's flight
phases) is an error point with its reason.

examples:
  fpca-robot sweep model.npz --robot configs/op3.toml --grid 4x3 -o sweep/
  fpca-robot sweep model.npz --grid -2:2:5 --no-physics --jobs 2 -o sweep/ --json
  fpca-robot sweep robot_model.npz --grid 3x3 --respect-limits -o sweep_robot/
  fpca-robot sweep walk_model.npz --grid 3x3 --balance --torque-scale -o sweep_balanced/
  fpca-robot sweep model.npz --grid 8x8 --scheduler tcp://scheduler-host:8786 -o sweep/

Points run in a process pool of --jobs workers by default; --dask runs them on a local
Dask cluster of --jobs workers and --scheduler on an existing one (the executor of
'fpca-robot batch': the model and robot files travel with the tasks). The outputs do not
depend on where the points ran.

output (in -o DIR, written only when every point is done):
  sweep.csv   one row per point: point, sd_i, alpha_i[, alpha_used_i], frames,
              duration_s, time_scale, limited_samples, each check's value and
              <check>_pass, n_hard_failed, passed, fell_at_s, error (and with
              --balance zmp_margin_mm, stride_scale, speed_m_per_s)
  sweep.json  model, kind, robot, grid {spec, axes_sd, shape}, stddevs, options,
              checks [{name, threshold, unit, hard, op}], points [{point, sd, alpha,
              alpha_used, passed, hard_failures, warnings, checks {name: {value,
              passed}}, frames, duration_s, time_scale, limited_samples, fell_at_s,
              error, zmp_margin_mm, stride_scale, speed_m_per_s (null without
              --balance)}], summary {n_points, n_passed, passed_per_check}, wall_time_s, jobs
  sweep.png   the coefficient plane (clips, points coloured by failed hard checks,
              letters of the failed checks) and the check-by-point matrix

--json prints sweep.json's content on standard output too. Exit status 0 when the sweep
ran (whatever the points' verdicts), 2 on bad input, 130 when interrupted.
"""

OUTPUTS = ("sweep.csv", "sweep.json", "sweep.png")
BALANCE_KEYS = ("zmp_margin_mm", "stride_scale", "speed_m_per_s")
"""A balanced point's plan figures (as 'retarget --balance' reports them)."""


def _num(value: float | None) -> str:
    if value is None:
        return ""
    if not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    return f"{value:.10g}"


def sweep_table(result: Any) -> tuple[list[str], list[list[str]]]:
    """The CSV header and rows of a :class:`~fpca_robot.sweep.run.SweepResult`."""
    k = result.grid.k
    names = [c["name"] for c in result.check_meta]
    used = result.kind == "robot" and result.options.respect_limits
    header = (["point"] + [f"sd_{i + 1}" for i in range(k)]
              + [f"alpha_{i + 1}" for i in range(k)]
              + ([f"alpha_used_{i + 1}" for i in range(result.stddevs.shape[0])] if used
                 else [])
              + ["frames", "duration_s", "time_scale", "limited_samples"]
              + [h for n in names for h in (n, f"{n}_pass")]
              + ["n_hard_failed", "passed", "fell_at_s", "error"]
              + (list(BALANCE_KEYS) if result.options.balance else []))
    rows = []
    for p in result.points:
        by_name = {c["name"]: c for c in p.checks}
        row = [str(p.index), *map(_num, p.sd), *map(_num, p.alpha[:k])]
        if used:
            row += list(map(_num, p.alpha_used))
        row += [str(p.frames), _num(p.duration_s), _num(p.time_scale), str(p.limited_samples)]
        for n in names:
            c = by_name.get(n)
            row += ["", ""] if c is None else [_num(c["value"]), str(bool(c["passed"]))]
        row += [str(len(p.hard_failures)), str(p.passed), _num(p.fell_at_s), p.error or ""]
        if result.options.balance:
            row += [_num(getattr(p, k)) for k in BALANCE_KEYS]
        rows.append(row)
    return header, rows


def sweep_json(result: Any, model_path: str) -> dict[str, Any]:
    """The ``sweep.json`` report (stable keys; non-finite numbers as ``null``)."""
    from dataclasses import asdict

    names = [c["name"] for c in result.check_meta]
    points = [{"point": p.index, "sd": list(p.sd), "alpha": list(p.alpha),
               "alpha_used": list(p.alpha_used), "passed": p.passed,
               "hard_failures": list(p.hard_failures), "warnings": list(p.warnings),
               "checks": {c["name"]: {"value": c["value"], "passed": bool(c["passed"])}
                          for c in p.checks},
               "frames": p.frames, "duration_s": p.duration_s, "time_scale": p.time_scale,
               "limited_samples": p.limited_samples, "fell_at_s": p.fell_at_s,
               "error": p.error, **{k: getattr(p, k) for k in BALANCE_KEYS}}
              for p in result.points]
    per_check = {n: sum(1 for p in result.points for c in p.checks
                        if c["name"] == n and c["passed"]) for n in names}
    return json_ready({
        "model": model_path, "kind": result.kind, "robot": result.robot,
        "grid": {"spec": result.grid.spec, "axes_sd": [list(a) for a in result.grid.axes],
                 "shape": list(result.grid.shape)},
        "stddevs": [float(v) for v in result.stddevs],
        "options": asdict(result.options), "checks": result.check_meta, "points": points,
        "summary": {"n_points": len(points), "n_passed": sum(p.passed for p in result.points),
                    "passed_per_check": per_check},
        "wall_time_s": result.wall_time_s, "jobs": result.jobs,
    })


def _write_outputs(result: Any, out_dir: Path, report: dict[str, Any]) -> None:
    """Write the three files together: none of them appears unless all were written."""
    from fpca_robot.fileset import atomic_folder
    from fpca_robot.sweep.plot import plot_sweep

    header, rows = sweep_table(result)
    with atomic_folder(out_dir) as files:
        tmp = {name: files.path(name) for name in OUTPUTS}
        with open(tmp["sweep.csv"], "w", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            writer.writerow(header)
            writer.writerows(rows)
        tmp["sweep.json"].write_text(json.dumps(report, indent=2, allow_nan=False) + "\n",
                                     encoding="utf-8")
        plot_sweep(result, tmp["sweep.png"])


def _summary(result: Any, out_dir: Path) -> str:
    names = [c["name"] for c in result.check_meta]
    n = len(result.points)
    lines = [f"sweep {result.grid.spec} ({n} points, {result.kind} model, robot "
             f"{result.robot}): {sum(p.passed for p in result.points)}/{n} pass every hard "
             f"check; {result.wall_time_s:.1f} s with {result.jobs} job(s)"]
    for meta in result.check_meta:
        ok = [p.index for p in result.points for c in p.checks
              if c["name"] == meta["name"] and c["passed"]]
        kind = "hard" if meta["hard"] else "soft"
        lines.append(f"  {meta['name']:<22}{kind}  passes at {len(ok):>3}/{n}")
    if result.options.balance:
        bal = [p for p in result.points if p.speed_m_per_s is not None]
        speeds = ", ".join(f"{p.speed_m_per_s:.3f}" for p in bal)
        lines.append(f"  balanced at {len(bal)}/{n} points (stabilizer on); planned m/s: "
                     f"{speeds or '-'}")
    errors = [p.index for p in result.points if p.error is not None]
    if errors:
        lines.append(f"  could not synthesize at points {errors}")
    if not names:
        lines.append("  no point could be validated")
    lines.append(f"wrote {', '.join(str(out_dir / f) for f in OUTPUTS)}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Parse the grid, run the sweep, write the files."""
    from tqdm import tqdm

    from fpca_robot.sweep.run import SweepOptions, parse_grid, run_sweep

    grid = parse_grid(args.grid, n_axes=args.axes, extent=args.extent)
    cycles = args.cycles
    if cycles is None:
        cycles = 2
        if args.balance:
            from fpca_robot.balance import balance_config
            from fpca_robot.robot import load_robot

            cycles = balance_config(load_robot(args.robot)).cycles
    options = SweepOptions(method=args.method, solver=args.solver, time_scale=args.time_scale,
                           respect_limits=args.respect_limits, metric=args.metric,
                           physics=not args.no_physics, cycles=cycles, fps=args.fps,
                           duration=args.duration, balance=args.balance,
                           torque_scale=args.torque_scale or args.balance,
                           stabilizer=args.stabilizer or args.balance)
    out_dir = Path(args.output)
    if out_dir.exists() and not out_dir.is_dir():
        from fpca_robot.sweep.run import SweepError

        raise SweepError(f"output {out_dir}: exists and is not a folder")
    n = len(grid.points())
    with tqdm(total=n, desc="sweep", unit="point", disable=None, leave=False,
              file=sys.stderr) as bar:
        result = run_sweep(args.model, args.robot, grid, options, jobs=args.jobs,
                           progress=bar.update, scheduler=args.scheduler, dask=args.dask)
    report = sweep_json(result, args.model)
    _write_outputs(result, out_dir, report)
    if args.json:
        print(json.dumps(report, indent=2, allow_nan=False))
    else:
        print(_summary(result, out_dir))
    return 0


def register(subparsers: Any) -> None:
    """Add the ``sweep`` subcommand."""
    from fpca_robot.cli.robot_synth import METRICS

    p = subparsers.add_parser(
        "sweep", help="synthesize and validate motions on a grid of coefficients (Fig. 6)",
        description="Sample a grid over the first eigen-motion coefficients (in standard "
        "deviations), synthesize a motion at every point, retarget it to the robot (human "
        "models) and validate it in MuJoCo, in parallel; write a table, a JSON report and "
        "a figure of which checks pass where in the coefficient plane.",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    # Values such as "-2:2:5" and "-1.5:1.5:4" are grid specifications, not options.
    p._negative_number_matcher = re.compile(r"^-\.?\d")
    p.add_argument("model", metavar="MODEL.npz",
                   help="a model from 'fpca-robot fit' or 'fpca-robot robot-fit'")
    p.add_argument("--robot", default="op3",
                   help="robot .toml file, or a name in configs/ (default: op3)")
    p.add_argument("--grid", default="4x3", metavar="SPEC",
                   help="grid in sd units: 4x3, 5, -2:2:5 or -2:2:5,-1:1:3 (default 4x3)")
    p.add_argument("--axes", type=int, default=2, metavar="K",
                   help="coefficients swept by a single-axis SPEC (default 2)")
    p.add_argument("--extent", type=float, default=2.0, metavar="E",
                   help="half-width in sd of axes given as a count (default 2)")
    p.add_argument("-j", "--jobs", type=int, default=None, metavar="N",
                   help="worker processes (default: the number of CPUs; 1: no workers)")
    p.add_argument("--dask", action="store_true",
                   help="run the points on a local Dask cluster of --jobs workers (the "
                   "executor of 'batch') instead of a process pool")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", default=None,
                   help="run the points on this existing Dask cluster")
    p.add_argument("--no-physics", action="store_true", help="skip physics playback")
    p.add_argument("--method", choices=("map", "ik"), default="ik",
                   help="retargeting method of human models (default: ik)")
    p.add_argument("--solver", choices=("batch", "mink"), default="batch",
                   help="IK solver (default: batch)")
    p.add_argument("--time-scale", action="store_true",
                   help="slow retargeted motions so the velocity limits hold")
    p.add_argument("--respect-limits", action="store_true",
                   help="robot models: nearest coefficients inside the limits (a QP)")
    p.add_argument("--metric", choices=METRICS, default="l2",
                   help="distance of --respect-limits (default l2)")
    p.add_argument("--cycles", type=int, default=None, metavar="N",
                   help="cycles synthesized per point (periodic models; default 2, with "
                   "--balance the [balance] table's cycles)")
    p.add_argument("--balance", action="store_true",
                   help="re-plan every point's walk for balance (as 'retarget --balance'); "
                   "implies --stabilizer and --torque-scale")
    p.add_argument("--torque-scale", action="store_true",
                   help="slow the retargeted (human models) or balanced motion until the "
                   "joint torques fit the torque limits")
    p.add_argument("--stabilizer", action="store_true",
                   help="physics playback with the closed-loop stabilizer")
    p.add_argument("--fps", type=float, default=30.0, help="frame rate (default 30)")
    p.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                   help="seconds per cycle (default: the model's for the coefficients)")
    p.add_argument("-o", "--output", required=True, metavar="DIR",
                   help="folder for sweep.csv, sweep.json and sweep.png")
    p.add_argument("--json", action="store_true", help="also print the JSON report")
    p.set_defaults(func=run)
