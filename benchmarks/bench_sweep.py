"""Wall time of a coefficient sweep with 1 and with N worker processes.

The model is fitted on the built-in demo family, as ``fpca-robot demo-data -o DIR &&
fpca-robot fit DIR/*.bvh -o m.npz`` does. Two measurements per job count, alternated so
that load from other jobs on a shared machine falls on both alike:

- ``points``: :func:`fpca_robot.sweep.run.run_sweep` in this process (the points only:
  synthesis, retargeting, validation, worker start-up), with the CPU time of this process
  and its workers (a parallel run that does not gain wall time while the CPU time stays
  the same was waiting for cores taken by other jobs);
- ``command``: the whole ``fpca-robot sweep`` command in a fresh interpreter (imports, model
  load, the points, the three output files).

Prints the median over ``--repeat`` runs on both clocks with the load average, and the
speed-up of N jobs over 1 (ratio = time with 1 job / time with N).

    python benchmarks/bench_sweep.py [--grid 4x3] [--jobs 2] [--repeat 5] [--no-physics]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _fit(folder: Path) -> Path:
    """``fpca-robot demo-data -o DIR && fpca-robot fit DIR/*.bvh -o m.npz``."""
    clips = folder / "dd"
    run = [sys.executable, "-m", "fpca_robot"]
    subprocess.run([*run, "demo-data", "-o", str(clips)], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    path = folder / "m.npz"
    subprocess.run([*run, "fit", *map(str, sorted(clips.glob("*.bvh"))), "-o", str(path)],
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return path


def _points(model: Path, grid: str, jobs: int, physics: bool) -> tuple[float, float]:
    from fpca_robot.sweep.run import SweepOptions, parse_grid, run_sweep

    def children() -> float:
        usage = resource.getrusage(resource.RUSAGE_CHILDREN)
        return usage.ru_utime + usage.ru_stime

    cpu, child = time.process_time(), children()
    result = run_sweep(str(model), "op3", parse_grid(grid), SweepOptions(physics=physics),
                       jobs=jobs)
    return result.wall_time_s, time.process_time() - cpu + children() - child


def _command(model: Path, grid: str, jobs: int, physics: bool, out: Path) -> float:
    cmd = [sys.executable, "-m", "fpca_robot", "sweep", str(model), "--grid", grid,
           "--jobs", str(jobs), "-o", str(out)] + ([] if physics else ["--no-physics"])
    start = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> int:
    """Run the benchmark and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", default="4x3")
    ap.add_argument("--jobs", type=int, default=2, help="the parallel job count (vs 1)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-physics", action="store_true")
    args = ap.parse_args()
    physics = not args.no_physics
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        model = _fit(folder)
        _points(model, args.grid, 1, physics)  # warm caches and imports
        walls: dict[str, dict[int, list[float]]] = {"points": {}, "command": {}}
        cpus: dict[int, list[float]] = {}
        for _ in range(args.repeat):
            for jobs in (1, args.jobs):
                wall, cpu = _points(model, args.grid, jobs, physics)
                walls["points"].setdefault(jobs, []).append(wall)
                cpus.setdefault(jobs, []).append(cpu)
                walls["command"].setdefault(jobs, []).append(
                    _command(model, args.grid, jobs, physics, folder / f"out{jobs}"))
    load = os.getloadavg()
    print(f"sweep {args.grid} on the demo-family model, robot op3, physics {physics}; "
          f"{os.cpu_count()} CPUs, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; "
          f"median of {args.repeat}")
    print(f"{'measure':<10}{'jobs':>5}{'wall [s]':>10}{'min [s]':>9}{'CPU, all processes [s]':>24}")
    for kind in ("points", "command"):
        for jobs in (1, args.jobs):
            w = walls[kind][jobs]
            cpu = f"{statistics.median(cpus[jobs]):.2f}" if kind == "points" else "-"
            print(f"{kind:<10}{jobs:>5}{statistics.median(w):>10.2f}{min(w):>9.2f}{cpu:>24}")
        ratio = statistics.median(walls[kind][1]) / statistics.median(walls[kind][args.jobs])
        print(f"{kind:<10} speed-up of {args.jobs} jobs over 1: {ratio:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
