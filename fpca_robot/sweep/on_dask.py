"""Sweep points on the batch executor: a local Dask cluster or an existing one.

The same work as the process pool of :mod:`fpca_robot.sweep.run`: each point is
:func:`~fpca_robot.sweep.point.evaluate_point` with one BLAS thread, on a setup loaded
once per worker process. Like a batch's clips, the model file's bytes and the robot
description (:class:`~fpca_robot.batch.robot_bundle.RobotBundle`) travel with each task, so
the workers need no shared file system; results come back as they finish and are put in
point order, so the outputs are those of the pool.
"""

from __future__ import annotations

import os
import tempfile
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fpca_robot.batch.options import sha256_hex
from fpca_robot.batch.robot_bundle import RobotBundle, load_bundle
from fpca_robot.sweep.point import PointResult, SweepOptions, SweepSetup, evaluate_point, load_setup

__all__ = ["run_points_on_dask"]

FloatArray = NDArray[np.float64]

_SETUP: dict[tuple[str, str, SweepOptions], SweepSetup] = {}


def _setup(model: bytes, suffix: str, robot: RobotBundle, options: SweepOptions) -> SweepSetup:
    """The worker's setup for this model, robot and options (loaded once per process)."""
    key = (sha256_hex(model), robot.digest, options)
    if key not in _SETUP:
        fd, name = tempfile.mkstemp(prefix="fpca-robot-sweep-", suffix=suffix)
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(model)
            setup = load_setup(name, load_bundle(robot), options)
        finally:
            os.unlink(name)
        _SETUP.clear()
        _SETUP[key] = setup
    return _SETUP[key]


def _point(model: bytes, suffix: str, robot: RobotBundle, options: SweepOptions, index: int,
           sd: FloatArray) -> PointResult:
    from fpca_robot.fda.threads import blas_single_thread

    with blas_single_thread():
        return evaluate_point(_setup(model, suffix, robot, options), options, index, sd)


def run_points_on_dask(client: Any, model_path: str, robot: RobotBundle,
                       options: SweepOptions, pts: FloatArray,
                       progress: Callable[[int], None] | None) -> list[PointResult]:
    """Evaluate every point on the cluster of ``client``.

    Args:
        client: a :class:`distributed.Client`.
        model_path: the model file (read here, sent to the workers).
        robot: the robot description.
        options: the sweep options.
        pts: the points in standard deviations, shape (P, k).
        progress: called with 1 after each point.

    Returns:
        The results in point order.

    Raises:
        The first error of a point (after cancelling the rest), as the pool does.
    """
    from distributed import as_completed

    model = Path(model_path).read_bytes()
    suffix = Path(model_path).suffix
    token = uuid.uuid4().hex[:12]
    futures = {client.submit(_point, model, suffix, robot, options, i, pts[i], pure=False,
                             key=f"fpca-sweep-point-{i}-{token}"): i
               for i in range(pts.shape[0])}
    results: dict[int, PointResult] = {}
    try:
        for fut in as_completed(futures):
            results[futures[fut]] = fut.result()
            if progress is not None:
                progress(1)
    finally:
        for fut in futures:
            fut.cancel()
    return [results[i] for i in range(pts.shape[0])]
