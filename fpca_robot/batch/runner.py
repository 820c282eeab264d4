"""A batch: every clip retargeted and validated on Dask, results streamed into SQLite.

The client reads each clip, hashes it, skips it when the database already has a result
for its content and the options (unless ``force``), and submits the rest, a bounded
window at a time (twice the cluster's threads), so a library of any size is never all in
memory. Results come back with :func:`distributed.as_completed` and are committed one by
one as they arrive: an interrupted batch loses no finished clip, and a rerun does only
the missing ones. A clip that cannot be read, or whose task failed (its workers died
repeatedly), is an ``error`` row; the batch goes on.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
import uuid
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from fpca_robot.batch.options import BatchError, BatchOptions, sha256_hex
from fpca_robot.batch.robot_bundle import RobotBundle, bundle_robot
from fpca_robot.batch.store import STATUSES, ResultStore
from fpca_robot.batch.task import error_record, run_clip

__all__ = ["BatchSummary", "Progress", "run_batch"]

Progress = Callable[[str], None]
"""Called once per clip with ``"passed"``, ``"failed"``, ``"error"`` or ``"skipped"``."""

_Todo = tuple[str, str, bytes]  # clip path, clip SHA-256, bytes


@dataclass
class BatchSummary:
    """What a batch did (the ``--json`` summary).

    Attributes:
        total: clips named.
        done: clips run now (passed + failed + errors).
        skipped: clips that already had a result (or repeated another clip's content).
        passed: clips run now whose every hard check passed.
        failed: clips run now with a failed hard check.
        errors: clips run now that could not be read, retargeted or validated.
        seconds: wall time of the batch [s].
        db: the results database.
        robot: the robot's name.
        options_sha256: the options' digest.
        workers: worker threads of the cluster (0 when nothing needed running).
    """

    total: int
    done: int
    skipped: int
    passed: int
    failed: int
    errors: int
    seconds: float
    db: str
    robot: str
    options_sha256: str
    workers: int = 0

    def to_json(self) -> dict[str, Any]:
        """The summary as a JSON-ready dict."""
        return asdict(self)


def _clips(paths: Sequence[str | os.PathLike[str]], done: set[str], opt_sha: str,
           robot: str, record: Callable[[dict[str, Any]], None],
           skip: Callable[[], None]) -> Iterator[_Todo]:
    """The clips to run: unreadable ones recorded as errors, done ones skipped."""
    seen: set[str] = set()
    for p in paths:
        path = os.fspath(p)
        try:
            data = Path(path).read_bytes()
        except OSError as exc:
            key = f"unreadable:{path}"
            if key in done or key in seen:
                skip()
            else:
                seen.add(key)
                record(error_record(path, key, opt_sha, f"{path}: cannot read: "
                                    f"{exc.strerror or exc}", robot=robot, worker="client"))
            continue
        sha = sha256_hex(data)
        if sha in done or sha in seen:
            skip()
            continue
        seen.add(sha)
        yield path, sha, data


def _cluster_threads(client: Any) -> int:
    return int(sum(client.nthreads().values()))


def _stream(client: Any, todo: Iterator[_Todo], bundle: RobotBundle, options: BatchOptions,
            opt_sha: str, record: Callable[[dict[str, Any]], None]) -> None:
    """Submit the clips a window at a time and record each result as it arrives."""
    from distributed import as_completed
    from distributed.scheduler import KilledWorker

    futures: dict[Any, tuple[str, str]] = {}
    ready = as_completed()

    def submit_next() -> bool:
        item = next(todo, None)
        if item is None:
            return False
        path, sha, data = item
        fut = client.submit(run_clip, path, data, bundle, options, pure=False,
                            key=f"fpca-clip-{sha[:16]}-{uuid.uuid4().hex[:8]}")
        futures[fut] = (path, sha)
        ready.add(fut)
        return True

    window = max(2, 2 * _cluster_threads(client))
    try:
        for _ in range(window):
            if not submit_next():
                break
        for n, fut in enumerate(ready, start=1):
            path, sha = futures.pop(fut)
            try:
                rec = fut.result()
            except KilledWorker as exc:
                rec = error_record(path, sha, opt_sha, f"{path}: every worker that ran it "
                                   f"died ({exc})", robot=bundle.name, worker="client")
            except Exception as exc:  # a task that failed outside run_clip's own guard
                rec = error_record(path, sha, opt_sha, f"{path}: {type(exc).__name__}: "
                                   f"{exc}", robot=bundle.name, worker="client")
            fut.release()
            record(rec)
            if n % 64 == 0:  # the cluster may have grown or shrunk
                window = max(2, 2 * _cluster_threads(client))
            while len(futures) < window and submit_next():
                pass
    finally:
        for fut in futures:
            fut.cancel()


def run_batch(paths: Sequence[str | os.PathLike[str]], robot: str | os.PathLike[str],
              db: str | os.PathLike[str], options: BatchOptions | None = None, *,
              scheduler: str | None = None, workers: int | None = None,
              force: bool = False, retry_errors: bool = False,
              progress: Progress | None = None, client: Any = None) -> BatchSummary:
    """Retarget and validate every clip; write each result to ``db``.

    Args:
        paths: the BVH files, in order.
        robot: robot ``.toml`` file or name.
        db: the results database (created when missing).
        options: retarget and validation options.
        scheduler: an existing Dask scheduler's address; ``None``: a local cluster.
        workers: worker processes of the local cluster (default: the CPUs).
        force: redo every clip, replacing its result.
        retry_errors: redo the clips whose result is an error.
        progress: called once per clip with its status (see :data:`Progress`).
        client: a :class:`distributed.Client` to use instead of ``scheduler``/``workers``.

    Returns:
        The summary. No cluster is started when every clip is done already.

    Raises:
        BatchError: no clips, a bad database, or a scheduler that does not answer.
        ConfigError: the robot description is invalid.
    """
    from fpca_robot.batch.executor import open_client

    if not paths:
        raise BatchError("no clips to run")
    options = options or BatchOptions()
    start = time.perf_counter()
    bundle = bundle_robot(robot)
    opt_sha = options.digest(bundle.digest)
    opts_json = json.dumps(options.as_dict(), sort_keys=True)
    counts: Counter[str] = Counter()
    threads = 0
    with ResultStore(db) as store:
        existing = store.done_keys(opt_sha)
        keep = () if force else (("passed", "failed") if retry_errors else STATUSES)
        done = store.done_keys(opt_sha, keep) if keep else set()

        def record(rec: dict[str, Any]) -> None:
            rec["options"] = opts_json
            store.put(rec, replace=rec["clip_sha256"] in existing)
            counts[rec["status"]] += 1
            if progress is not None:
                progress(rec["status"])

        def skip() -> None:
            counts["skipped"] += 1
            if progress is not None:
                progress("skipped")

        todo = _clips(paths, done, opt_sha, bundle.name, record, skip)
        first = next(todo, None)
        if first is not None:
            todo = _chain(first, todo)
            with (contextlib.nullcontext(client) if client is not None
                  else open_client(scheduler, workers)) as c:
                threads = _cluster_threads(c)
                _stream(c, todo, bundle, options, opt_sha, record)
    n_done = counts["passed"] + counts["failed"] + counts["error"]
    return BatchSummary(total=len(paths), done=n_done, skipped=counts["skipped"],
                        passed=counts["passed"], failed=counts["failed"],
                        errors=counts["error"], seconds=time.perf_counter() - start,
                        db=os.fspath(db), robot=bundle.name, options_sha256=opt_sha,
                        workers=threads)


def _chain(first: _Todo, rest: Iterator[_Todo]) -> Iterator[_Todo]:
    yield first
    yield from rest
