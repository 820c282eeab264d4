"""The Dask executor of batches and sweeps: a local cluster, or an existing one.

By default a :class:`distributed.LocalCluster` of worker *processes* (one thread each, so
each clip's physics has a core and a GIL of its own) runs on this machine and is closed
with the client. ``scheduler="tcp://HOST:PORT"`` connects to a cluster started however
the user likes (``dask scheduler`` and ``dask worker``, dask-jobqueue, Kubernetes); it is
left running.

A worker that dies mid-task (killed, out of memory, a crash in native code) has its tasks
rerun on another worker by the scheduler; a task whose workers died
``distributed.scheduler.allowed-failures`` times (3 by default) fails with
``KilledWorker``, which the batch records as that clip's error.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator
from typing import Any

from fpca_robot.batch.options import BatchError

__all__ = ["dask_setup", "default_workers", "open_client"]


def default_workers() -> int:
    """The number of CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def dask_setup(worker: Any) -> None:
    """Preload of the local cluster's workers: Ctrl-C is the client's to handle.

    A terminal's Ctrl-C reaches every process of its group, the local workers too; the
    client then cancels the batch and closes the cluster, which ends them.
    """
    import signal

    with contextlib.suppress(ValueError):  # not the main thread: nothing to change
        signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def open_client(scheduler: str | None = None, workers: int | None = None, *,
                timeout_s: float = 30.0) -> Iterator[Any]:
    """A :class:`distributed.Client` for the duration of the block.

    Args:
        scheduler: address of an existing scheduler (``tcp://HOST:PORT``), or ``None`` for
            a local cluster.
        workers: worker processes of the local cluster (default: the CPUs); not allowed
            with ``scheduler`` (the cluster has its own).
        timeout_s: how long to wait for the scheduler to answer [s].

    Raises:
        BatchError: both ``scheduler`` and ``workers``, ``workers < 1``, or no scheduler
            answering at ``scheduler``.
    """
    from distributed import Client, LocalCluster

    if scheduler is not None and workers is not None:
        raise BatchError(f"--scheduler {scheduler} and --workers {workers}: the cluster "
                         "has its own workers; give one of them")
    if workers is not None and workers < 1:
        raise BatchError(f"workers {workers}: expected at least 1")
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=timeout_s)
        except (OSError, TimeoutError, ValueError) as exc:
            raise BatchError(f"scheduler {scheduler}: cannot connect ({exc})") from None
        try:
            yield client
        finally:
            client.close()
        return
    # The scheduler's HTTP server (health and metrics routes) on a free loopback port,
    # without the dashboard.
    cluster = LocalCluster(n_workers=workers or default_workers(), threads_per_worker=1,
                           processes=True, host="127.0.0.1", dashboard_address="127.0.0.1:0",
                           scheduler_kwargs={"dashboard": False}, silence_logs=logging.ERROR,
                           preload=[__name__])
    try:
        client = Client(cluster, timeout=timeout_s)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()
