"""Clips per second of ``fpca-robot batch`` with 1 and 2 Dask workers, against a plain loop.

The plain loop calls the pipeline directly in one process.

The clips are the built-in gait family (``--per-family`` clips of each of the five
families, one cycle each), plus the Bandai-Namco dataset-2 runs with ``--mocap``. Three
ways to do the same clips, alternated ``--repeat`` times so load from other jobs on a
shared machine falls on all alike:

- ``direct``: :func:`fpca_robot.batch.task.run_clip` in a loop in this process (read,
  retarget, validate; no database, no Dask);
- ``dask 1`` and ``dask 2``: :func:`fpca_robot.batch.runner.run_batch` on an already started
  local cluster of 1 or 2 worker processes whose modules are imported (a warm cluster),
  with ``force`` into a fresh database: hashing, sending bytes, scheduling, results back
  and one SQLite commit per clip included.

Then the machinery alone: ``--tiny`` clips of a few bytes, each an error record in well
under a millisecond of work, through the direct loop and through 1 worker (overhead per
clip = the difference; no retarget or physics to hide in).

Prints the median wall time, clips per second, the overhead per clip of one worker over
the direct loop (ms; ratio = direct / dask 1) and the scaling from 1 to 2 workers
(ratio = time with 1 / time with 2), with the load average. Cluster start-up (seconds,
once per batch) is printed apart.

    python benchmarks/bench_batch.py [--per-family 2] [--repeat 3] [--no-physics] [--mocap DIR]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

_PRELOAD = ("fpca_robot.batch.task", "fpca_robot.retarget", "fpca_robot.validation.validate",
            "sim.playback", "sim.checks", "sim.support", "sim.torques", "mujoco")


def _warm() -> int:
    import importlib

    for name in _PRELOAD:
        importlib.import_module(name)
    return os.getpid()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-family", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--no-physics", action="store_true")
    parser.add_argument("--tiny", type=int, default=100, help="clips of the overhead run")
    parser.add_argument("--mocap", type=Path, default=None,
                        help="also the Bandai dataset-2 runs of this mocap folder")
    args = parser.parse_args()

    from fpca_robot.batch.executor import open_client
    from fpca_robot.batch.options import BatchOptions
    from fpca_robot.batch.robot_bundle import bundle_robot
    from fpca_robot.batch.runner import run_batch
    from fpca_robot.batch.task import run_clip
    from fpca_robot.demo.family import write_family

    options = BatchOptions(physics=not args.no_physics)
    tmp = Path(tempfile.mkdtemp(prefix="bench-batch-"))
    paths = write_family(tmp / "clips", clips_per_family=args.per_family)
    if args.mocap is not None:
        paths += sorted((args.mocap / "bandai_dataset2").glob("*run_normal*.bvh"))
    n = len(paths)
    bundle = bundle_robot("op3")
    data = [p.read_bytes() for p in paths]
    _warm()
    run_clip(str(paths[0]), data[0], bundle, options)  # this process's imports and robot

    times: dict[str, list[float]] = {"direct": [], "dask 1": [], "dask 2": [],
                                     "tiny direct": [], "tiny dask 1": []}
    startup: dict[int, float] = {}
    clients = {}
    stack = []
    try:
        for w in (1, 2):
            t0 = time.perf_counter()
            cm = open_client(workers=w)
            clients[w] = cm.__enter__()
            stack.append(cm)
            clients[w].run(_warm)
            startup[w] = time.perf_counter() - t0
            run_batch(paths[:w], "op3", tmp / f"warm{w}.sqlite", options, client=clients[w])
        tiny = tmp / "tiny"
        tiny.mkdir()
        tiny_paths = []
        for i in range(args.tiny):
            tiny_paths.append(tiny / f"t{i:04d}.bvh")
            tiny_paths[-1].write_bytes(f"HIERARCHY {i}\n".encode())
        for r in range(args.repeat):
            t0 = time.perf_counter()
            for p in tiny_paths:
                run_clip(str(p), p.read_bytes(), bundle, options)
            times["tiny direct"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            run_batch(tiny_paths, "op3", tmp / f"tiny{r}.sqlite", options, client=clients[1])
            times["tiny dask 1"].append(time.perf_counter() - t0)
        for r in range(args.repeat):
            t0 = time.perf_counter()
            for p, d in zip(paths, data, strict=True):
                run_clip(str(p), d, bundle, options)
            times["direct"].append(time.perf_counter() - t0)
            for w in (1, 2):
                t0 = time.perf_counter()
                s = run_batch(paths, "op3", tmp / f"r{r}_{w}.sqlite", options,
                              client=clients[w], force=True)
                times[f"dask {w}"].append(time.perf_counter() - t0)
                assert s.done == n, s
    finally:
        for cm in reversed(stack):
            cm.__exit__(None, None, None)

    med = {k: statistics.median(v) for k, v in times.items()}
    load = os.getloadavg()
    print(f"{n} clips ({'physics' if options.physics else 'no physics'}), median of "
          f"{args.repeat}; load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; "
          f"{os.cpu_count()} CPUs")
    print(f"{'way':<12}{'wall [s]':>10}{'clips/s':>10}{'ms/clip':>10}")
    for k, v in med.items():
        m = args.tiny if k.startswith("tiny") else n
        print(f"{k:<12}{v:>10.2f}{m / v:>10.2f}{1000 * v / m:>10.1f}")
    overhead = 1000 * (med["dask 1"] - med["direct"]) / n
    print(f"overhead of 1 worker over direct: {overhead:+.1f} ms per clip "
          f"(ratio direct / dask 1 = {med['direct'] / med['dask 1']:.2f})")
    tiny_oh = 1000 * (med["tiny dask 1"] - med["tiny direct"]) / args.tiny
    print(f"machinery alone ({args.tiny} tiny clips): {tiny_oh:+.1f} ms per clip")
    print(f"scaling 1 -> 2 workers: x{med['dask 1'] / med['dask 2']:.2f} "
          f"(ratio time with 1 / time with 2)")
    print("cluster start-up with imports warmed: "
          + ", ".join(f"{w} worker(s) {s:.1f} s" for w, s in startup.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
