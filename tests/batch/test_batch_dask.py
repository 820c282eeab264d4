"""Batches on Dask: a local cluster, an existing scheduler with two workers, a worker
killed mid-batch, a rerun that does nothing, a broken clip recorded as an error.

Every cluster listens on 127.0.0.1 only and is ended by the test that started it.
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from batch.batch_clips import LoopbackCluster, write_broken, write_clips

from fpca_robot.batch.options import BatchOptions, sha256_hex
from fpca_robot.batch.runner import run_batch
from fpca_robot.cli import main

pytestmark = pytest.mark.timeout(240)

FAST = BatchOptions(physics=False)


@pytest.fixture(scope="module")
def clips(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    return write_clips(tmp_path_factory.mktemp("clips"))


@pytest.fixture(scope="module")
def bandai_dir_or_none() -> Path | None:
    """The shared Bandai-Namco clips where present (the batch runs without them too)."""
    from conftest import MOCAP_DIR

    folder = MOCAP_DIR / "bandai_dataset2"
    return folder if (folder / "dataset-2_run_normal_001.bvh").is_file() else None


def _rows(db: Path) -> list[dict[str, object]]:
    con = sqlite3.connect(db)
    con.row_factory = sqlite3.Row
    rows = [dict(r) for r in con.execute("SELECT * FROM runs ORDER BY clip_path")]
    con.close()
    return rows


def test_local_cluster_batch_then_rerun_does_nothing(tmp_path: Path, clips: list[Path],
                                                     bandai_dir_or_none: Path | None,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    broken = write_broken(tmp_path, clips[0])
    paths = [*clips, broken, tmp_path / "missing.bvh"]
    if bandai_dir_or_none is not None:
        paths.append(bandai_dir_or_none / "dataset-2_run_normal_001.bvh")
    db = tmp_path / "results.sqlite"
    seen: list[str] = []
    summary = run_batch(paths, "op3", db, FAST, workers=2, progress=seen.append)
    n_good = len(paths) - 2
    assert summary.total == len(paths) and summary.done == len(paths)
    assert summary.errors == 2 and summary.passed + summary.failed == n_good
    assert summary.skipped == 0 and summary.workers == 2
    assert sorted(seen) == sorted(r["status"] for r in _rows(db))
    rows = {r["clip_path"]: r for r in _rows(db)}
    assert set(rows) == {str(p) for p in paths}
    assert rows[str(broken)]["status"] == "error"
    assert "truncated" in str(rows[str(broken)]["error"])
    assert "no such file" in str(rows[str(tmp_path / "missing.bvh")]["error"]).lower()
    for p in paths[:3]:
        row = rows[str(p)]
        assert row["clip_sha256"] == sha256_hex(p.read_bytes())
        assert str(row["worker"]).startswith("tcp://127.0.0.1:")
        assert json.loads(str(row["report"]))["frames"] == row["frames"]
    if bandai_dir_or_none is not None:
        assert rows[str(paths[-1])]["convention"] == "bandai"
    stamp = {r["clip_path"]: r["finished_at"] for r in _rows(db)}

    # The rerun: nothing to do, so no cluster is started and nothing is written.
    assert main(["batch", *map(str, paths), "--db", str(db), "--no-physics",
                 "--json", "-"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["done"] == 0 and again["skipped"] == len(paths) and again["workers"] == 0
    assert {r["clip_path"]: r["finished_at"] for r in _rows(db)} == stamp
    # A renamed copy is the same content: still nothing to do.
    copy = tmp_path / "renamed.bvh"
    copy.write_bytes(clips[1].read_bytes())
    assert run_batch([copy], "op3", db, FAST).done == 0

    out = tmp_path / "report.html"
    assert main(["report", str(db), "-o", str(out)]) == 0
    page = out.read_text()
    assert page.count('<tr data-status="error">') >= 2 and "data:image/png;base64," in page


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LoopbackCluster]:
    """A scheduler and two worker processes; the last test of the module kills one."""
    running = LoopbackCluster(tmp_path_factory.mktemp("cluster"), 2)
    try:
        yield running
    finally:
        running.stop()


def test_batch_on_a_scheduler_with_two_workers(tmp_path: Path, clips: list[Path],
                                               cluster: LoopbackCluster) -> None:
    workers = set(cluster.client.scheduler_info()["workers"])
    assert len(workers) == 2
    db = tmp_path / "results.sqlite"
    summary = run_batch(clips, "op3", db, FAST, scheduler=cluster.address)
    assert summary.done == len(clips) and summary.errors == 0 and summary.workers == 2
    rows = _rows(db)
    assert len(rows) == len(clips)
    assert {r["worker"] for r in rows} <= workers
    # Each worker that ran a clip computes with one BLAS thread from then on.
    from threadpoolctl import threadpool_info

    info = cluster.client.run(threadpool_info)
    for address in {str(r["worker"]) for r in rows}:
        blas = {int(i["num_threads"]) for i in info[address] if i["user_api"] == "blas"}
        assert blas == {1}, info[address]


def test_worker_killed_mid_batch_loses_no_clip_and_runs_none_twice(
        tmp_path: Path, clips: list[Path], cluster: LoopbackCluster) -> None:
    from fpca_robot.demo.family import write_family

    more = write_family(tmp_path / "more", families=("walk", "jog"), clips_per_family=2,
                        seed=7)
    paths = [*clips, *more]
    killed: dict[str, object] = {}
    pids = cluster.client.run(os.getpid)

    def kill_a_busy_worker(status: str) -> None:
        if killed:
            return
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            busy = {w: keys for w, keys in cluster.client.processing().items() if keys}
            if busy:
                address, keys = next(iter(busy.items()))
                os.kill(pids[address], signal.SIGKILL)
                killed.update(address=address, keys=list(keys))
                return
            time.sleep(0.02)

    db = tmp_path / "results.sqlite"
    summary = run_batch(paths, "op3", db, FAST, scheduler=cluster.address,
                        progress=kill_a_busy_worker)
    assert killed, "no worker was busy after the first result"
    assert summary.done == len(paths) and summary.errors == 0
    rows = _rows(db)
    assert len(rows) == len(paths) == len({r["clip_sha256"] for r in rows})
    by_sha = {str(r["clip_sha256"]): r for r in rows}
    # The clips the killed worker was running finished on the other one.
    lost = [sha for sha in by_sha if any(f"fpca-clip-{sha[:16]}-" in str(k)
                                         for k in killed["keys"])]  # type: ignore[attr-defined]
    assert lost
    for sha in lost:
        assert by_sha[sha]["worker"] != killed["address"]
        assert by_sha[sha]["status"] in ("passed", "failed")


def test_ctrl_c_exits_130_and_keeps_every_finished_clip(tmp_path: Path) -> None:
    import subprocess
    import sys

    from batch.batch_clips import worker_env

    from fpca_robot.demo.family import write_family

    write_family(tmp_path / "lib", clips_per_family=2)
    db = tmp_path / "results.sqlite"
    proc = subprocess.Popen(
        [sys.executable, "-m", "fpca_robot", "batch", str(tmp_path / "lib"), "--db", str(db),
         "--workers", "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=worker_env(),
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 150
        rows_before = 0
        while rows_before < 1:
            assert proc.poll() is None and time.monotonic() < deadline, "no clip finished"
            time.sleep(0.2)
            if db.is_file():
                try:
                    rows_before = len(_rows(db))
                except sqlite3.OperationalError:  # the table is being created
                    rows_before = 0
        os.killpg(proc.pid, signal.SIGINT)  # a terminal's Ctrl-C: the whole group
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    text = err.decode()
    assert proc.returncode == 130, text
    assert "interrupted" in text and "Traceback" not in text, text
    rows = _rows(db)
    assert rows_before <= len(rows) < 10
    assert all(r["status"] in ("passed", "failed") and r["report"] for r in rows)
