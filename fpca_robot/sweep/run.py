"""Sweeps: synthesize and validate motions on a grid of eigen-motion coefficients.

The paper's Fig. 6 samples points on the plane of the first two coefficients and
synthesizes a motion at each. A sweep does that for the first ``k`` coefficients of a
model and judges every motion in MuJoCo
(:func:`fpca_robot.validation.validate.validate_trajectory`):

- a human-motion model (``fpca-robot fit``): synthesize a :class:`~fpca_robot.motion.motion.Motion`
  (:class:`~fpca_robot.model.synthesis.Synthesizer`), retarget it onto the robot
  (:func:`fpca_robot.retarget.retarget`, method and time scaling as options), validate;
- a robot model (``fpca-robot robot-fit``): synthesize the robot trajectory directly,
  optionally moved to the nearest coefficients inside the limits
  (:func:`fpca_robot.model.limits_qp.respect_limits`), validate.

Grid units: every grid value is in units of the component's standard deviation
``sqrt(lambda_i)``; the coefficient passed to synthesis is ``value * sqrt(lambda_i)``.
The coefficients after the ``k``-th are 0. Points are numbered from 0 with the first
coefficient varying fastest.

Points run in parallel worker processes (:class:`concurrent.futures.ProcessPoolExecutor`),
each loading the model and the robot once; every point is computed independently with
one BLAS thread, so the results do not depend on the number of jobs.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_EXCEPTION, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fpca_robot.sweep.grid import Grid, SweepError, parse_grid
from fpca_robot.sweep.point import (
    PointResult,
    SweepOptions,
    SweepSetup,
    evaluate_point,
    load_setup,
)

__all__ = ["Grid", "PointResult", "SweepError", "SweepOptions", "SweepResult", "SweepSetup",
           "default_jobs", "evaluate_point", "load_setup", "parse_grid", "run_sweep"]

FloatArray = NDArray[np.float64]
Progress = Callable[[int], None]


@dataclass
class SweepResult:
    """A finished sweep.

    Attributes:
        kind: ``"human"`` or ``"robot"``.
        grid: the grid.
        stddevs: ``sqrt(lambda_i)`` of every kept component, shape (m,).
        scores_sd: training clips' first ``k`` coefficients in sd, shape (N, k).
        clip_names: training clip names, shape (N,).
        points: the results, in point order.
        options: the options used.
        robot: the robot's name.
        wall_time_s: time the points took [s]; jobs: worker processes used.
        check_meta: the checks in report order (``name, threshold, unit, hard, op``).
    """

    kind: str
    grid: Grid
    stddevs: FloatArray
    scores_sd: FloatArray
    clip_names: list[str]
    points: list[PointResult]
    options: SweepOptions
    robot: str
    wall_time_s: float = 0.0
    jobs: int = 1
    check_meta: list[dict[str, Any]] = field(default_factory=list)


# -- worker processes ------------------------------------------------------------------

_WORKER: dict[tuple[str, str, SweepOptions], SweepSetup] = {}
_PRELOAD = ("mujoco", "fpca_robot.validation.validate", "fpca_robot.retarget",
            "fpca_robot.model.limits_qp",
            "sim.kinematics", "sim.support", "sim.checks", "sim.playback", "sim.torques",
            "sim.model")


def _init_worker(model_path: str, robot: str, options: SweepOptions) -> None:
    """Process initializer: ignore Ctrl-C (the parent handles it), one BLAS thread, load.

    A forked worker inherits the parent's loaded setup and does not load it again.
    """
    from threadpoolctl import threadpool_limits  # type: ignore[import-untyped]

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threadpool_limits(limits=1, user_api="blas")
    key = (model_path, robot, options)
    if key not in _WORKER:
        _WORKER.clear()
        _WORKER[key] = load_setup(model_path, robot, options)


def _worker_point(index: int, sd: FloatArray) -> PointResult:
    ((_, _, options), setup), = _WORKER.items()
    return evaluate_point(setup, options, index, sd)


@contextlib.contextmanager
def _one_blas_thread() -> Iterator[None]:
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield


def _context() -> Any:
    """Start method of the workers: fork where it is safe and cheap, else forkserver/spawn.

    Before forking, the modules every point needs are imported here once, so the workers
    inherit them (and the loaded setup) instead of importing MuJoCo, SciPy and the checks
    again. From Python 3.12 on, forking a process with threads (the progress bar has one)
    is deprecated, so the workers come from a fork server that preloads the same modules.
    """
    import importlib
    import sys

    methods = multiprocessing.get_all_start_methods()
    if "fork" in methods and sys.version_info < (3, 12):
        for name in _PRELOAD:
            importlib.import_module(name)
        return multiprocessing.get_context("fork")
    if "forkserver" in methods:  # pragma: no cover - Python >= 3.12
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(list(_PRELOAD))
        return ctx
    return multiprocessing.get_context("spawn")  # pragma: no cover - not POSIX


def default_jobs() -> int:
    """The number of CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _run_parallel(setup: SweepSetup, model_path: str, robot: str, options: SweepOptions,
                  pts: FloatArray, jobs: int, progress: Progress | None) -> list[PointResult]:
    results: dict[int, PointResult] = {}
    _WORKER.clear()
    _WORKER[(model_path, robot, options)] = setup
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=_context(),
                               initializer=_init_worker,
                               initargs=(model_path, robot, options))
    try:
        futures: dict[Future[PointResult], int] = {
            pool.submit(_worker_point, i, pts[i]): i for i in range(pts.shape[0])}
        pending: set[Future[PointResult]] = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_EXCEPTION)
            for fut in done:
                results[futures[fut]] = fut.result()
                if progress is not None:
                    progress(1)
    except BaseException:
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    finally:
        _WORKER.clear()
    pool.shutdown(wait=True)
    return [results[i] for i in range(pts.shape[0])]


def _run_on_dask(model_path: str, robot: str, options: SweepOptions, pts: FloatArray,
                 scheduler: str | None, workers: int | None,
                 progress: Progress | None) -> tuple[list[PointResult], int]:
    """The points on the batch executor, and the cluster's worker threads."""
    from fpca_robot.batch.executor import open_client
    from fpca_robot.batch.robot_bundle import bundle_robot
    from fpca_robot.sweep.on_dask import run_points_on_dask

    bundle = bundle_robot(robot)
    with open_client(scheduler, workers) as client:
        threads = int(sum(client.nthreads().values()))
        return run_points_on_dask(client, model_path, bundle, options, pts, progress), threads


def run_sweep(model_path: str, robot: str, grid: Grid, options: SweepOptions, *,
              jobs: int | None = None, progress: Progress | None = None,
              scheduler: str | None = None, dask: bool = False) -> SweepResult:
    """Evaluate every grid point.

    Args:
        model_path: a human-motion or robot model file.
        robot: robot ``.toml`` file or name.
        grid: the grid (its ``k`` at most the model's number of eigen-motions).
        options: synthesis and validation options.
        jobs: worker processes (default: the CPUs); 1 runs in this process.
        progress: called with 1 after each point.
        scheduler: run the points on this Dask scheduler's cluster
            (:mod:`fpca_robot.sweep.on_dask`); ``jobs`` is then the cluster's threads.
        dask: run the points on a local Dask cluster of ``jobs`` worker processes
            instead of the process pool.

    Raises:
        SweepError: more grid axes than eigen-motions, or ``jobs < 1``.
        ModelFileError, ConfigError, RetargetError, SimError: from loading and validation.
    """
    import time

    setup = load_setup(model_path, robot, options)
    m = setup.stddevs.shape[0]
    if grid.k > m:
        raise SweepError(f"grid {grid.spec!r} sweeps {grid.k} coefficients; the model "
                         f"{model_path} has {m} eigen-motions")
    n_jobs = default_jobs() if jobs is None else int(jobs)
    if n_jobs < 1:
        raise SweepError(f"jobs {jobs!r}: expected at least 1")
    pts = grid.points()
    n_jobs = min(n_jobs, pts.shape[0])
    start = time.perf_counter()
    if scheduler is not None or dask:
        out, n_jobs = _run_on_dask(model_path, robot, options, pts, scheduler,
                                   None if scheduler is not None else n_jobs, progress)
    elif n_jobs == 1:
        out = []
        with _one_blas_thread():
            for i in range(pts.shape[0]):
                out.append(evaluate_point(setup, options, i, pts[i]))
                if progress is not None:
                    progress(1)
    else:
        out = _run_parallel(setup, model_path, robot, options, pts, n_jobs, progress)
    wall = time.perf_counter() - start
    std = setup.stddevs
    scores = np.asarray(setup.model.scores, dtype=np.float64)[:, :grid.k]
    with np.errstate(divide="ignore", invalid="ignore"):
        scores_sd = np.where(std[:grid.k] > 0, scores / std[:grid.k], 0.0)
    meta = next(([{k: c[k] for k in ("name", "threshold", "unit", "hard", "op")}
                  for c in p.checks] for p in out if p.checks), [])
    return SweepResult(setup.kind, grid, std, scores_sd, [str(n) for n in
                       setup.model.clip_names], out, options, setup.robot.name, wall, n_jobs,
                       meta)
