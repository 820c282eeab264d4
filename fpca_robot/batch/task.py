"""One clip of a batch: its bytes and the robot description in, a result record out.

:func:`run_clip` is what a worker runs: it parses the BVH (the skeleton's naming and
units detected as ``fpca-robot retarget`` does), retargets it, validates the trajectory in
MuJoCo and returns a JSON-ready record of the columns of the ``runs`` table
(:data:`fpca_robot.batch.store.COLUMNS`). It never raises for a bad clip: any failure is a
record with status ``"error"`` and the message, so one clip cannot stop a batch. It runs
with one BLAS thread (the matrices are small; the worker's cores go to other clips).
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import time
from datetime import datetime, timezone
from typing import Any

import numpy as np

from fpca_robot.batch.options import BatchOptions, sha256_hex
from fpca_robot.batch.robot_bundle import RobotBundle, load_bundle

__all__ = ["error_record", "run_clip", "worker_name"]


def worker_name() -> str:
    """The Dask worker's address when run by one, else ``host:pid``."""
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"{socket.gethostname()}:{os.getpid()}"


_PROCESS_LIMIT: list[Any] = []


def _one_blas_thread() -> contextlib.AbstractContextManager[Any]:
    """One BLAS thread for a task.

    Set once for good in a Dask worker process (setting it costs about 10 ms, the loaded
    libraries being searched each time), around the task elsewhere.
    """
    from fpca_robot.fda.threads import blas_single_thread

    try:
        from distributed import get_worker

        get_worker()
    except (ImportError, ValueError):
        return blas_single_thread()
    if not _PROCESS_LIMIT:
        _PROCESS_LIMIT.append(blas_single_thread())  # kept: the limit stays in force
    return contextlib.nullcontext()


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def error_record(clip_path: str, clip_sha256: str, options_sha256: str, message: str, *,
                 robot: str = "", seconds: float = 0.0, worker: str = "") -> dict[str, Any]:
    """A record of status ``"error"`` (every value column empty).

    Args:
        clip_path: the clip as the client named it.
        clip_sha256: SHA-256 of its bytes.
        options_sha256: :meth:`BatchOptions.digest`.
        message: what went wrong.
        robot: the robot's name.
        seconds: time spent before the failure [s].
        worker: who ran it (default: this process).
    """
    from fpca_robot import __version__

    return {"clip_path": clip_path, "clip_sha256": clip_sha256,
            "options_sha256": options_sha256, "status": "error", "error": message,
            "report": None, "seconds": float(seconds), "worker": worker or worker_name(),
            "finished_at": _now(), "version": __version__, "robot": robot}


def _speed(traj: Any) -> float | None:
    """Mean horizontal speed of the robot's root over the trajectory [m/s]."""
    if traj.root_pos is None or traj.duration <= 0:
        return None
    root = np.asarray(traj.root_pos, dtype=np.float64)
    return float(np.linalg.norm(root[-1, :2] - root[0, :2]) / traj.duration)


def _run(clip_path: str, data: bytes, robot: RobotBundle,
         options: BatchOptions) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the report, the value columns) of one clip; raises on any failure."""
    from fpca_robot.fileio import json_ready
    from fpca_robot.motion.bvh import parse_bvh
    from fpca_robot.retarget import retarget
    from fpca_robot.validation.validate import validate_trajectory

    t0 = time.perf_counter()
    config = load_bundle(robot)
    motion = parse_bvh(data, clip_path)
    t1 = time.perf_counter()
    result = retarget(motion, config, options.method, time_scale=options.time_scale,
                      solver=options.solver, periodic=options.periodic, smooth=options.smooth,
                      torque_scale=options.torque_scale)
    t2 = time.perf_counter()
    report = validate_trajectory(config, result.trajectory, physics=options.physics,
                                 where=clip_path).to_json()
    t3 = time.perf_counter()
    retarget_summary = result.summary()
    report = json_ready({**report, "retarget": {
        k: retarget_summary[k] for k in ("method", "solver", "convention", "rest_pose",
                                         "scale", "foot_error_mm", "time_scale",
                                         "torque_time_scale", "max_velocity_ratio")
        if k in retarget_summary}})
    phys = report.get("physics") or {}
    traj = result.trajectory
    values = {
        "convention": result.calibration.convention,
        "source_frames": int(motion.n_frames), "source_fps": float(motion.fps),
        "frames": int(traj.n_frames), "duration_s": float(traj.duration),
        "time_scale": float(retarget_summary.get("time_scale", 1.0))
        * float(retarget_summary.get("torque_time_scale", 1.0)),
        "speed_m_s": _speed(traj),
        "n_hard_failed": len(report["hard_failures"]),
        "hard_failures": ",".join(report["hard_failures"]),
        "warnings": ",".join(report["warnings"]),
        "fell_at_s": report["fell_at_s"],
        "max_tilt_deg": phys.get("max_tilt_deg"),
        "tracking_rmse_rad": phys.get("tracking_rmse_rad"),
        "physics_seconds": phys.get("wall_time_s"),
        "read_seconds": t1 - t0, "retarget_seconds": t2 - t1, "validate_seconds": t3 - t2,
    }
    return report, values


def run_clip(clip_path: str, data: bytes, robot: RobotBundle,
             options: BatchOptions) -> dict[str, Any]:
    """Retarget and validate one clip.

    Args:
        clip_path: the clip's name on the client (messages and the ``clip_path`` column).
        data: the BVH file's bytes.
        robot: the robot description.
        options: the batch's options.

    Returns:
        The record: ``clip_path``, ``clip_sha256``, ``options_sha256``, ``status``
        (``"passed"``: every hard check passed, ``"failed"``, or ``"error"``), ``error``,
        ``report`` (the validation JSON text, with a ``retarget`` summary), ``seconds``
        (wall time of the task [s]), ``worker``, ``finished_at`` (ISO 8601, UTC),
        ``version``, ``robot`` and the value columns (:data:`~fpca_robot.batch.store.COLUMNS`).
    """
    from fpca_robot import __version__

    start = time.perf_counter()
    clip_sha = sha256_hex(data)
    opt_sha = options.digest(robot.digest)
    try:
        with _one_blas_thread():
            report, values = _run(clip_path, data, robot, options)
    except Exception as exc:  # a bad clip must not stop the batch
        message = str(exc) or type(exc).__name__
        if not message.startswith(clip_path):
            message = f"{clip_path}: {type(exc).__name__}: {message}"
        return error_record(clip_path, clip_sha, opt_sha, message, robot=robot.name,
                            seconds=time.perf_counter() - start)
    return {"clip_path": clip_path, "clip_sha256": clip_sha, "options_sha256": opt_sha,
            "status": "passed" if report["passed"] else "failed", "error": None,
            "report": json.dumps(report, allow_nan=False, separators=(",", ":")),
            "seconds": time.perf_counter() - start, "worker": worker_name(),
            "finished_at": _now(), "version": __version__, "robot": robot.name, **values}
