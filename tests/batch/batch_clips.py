"""Clips and helpers shared by the batch tests."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def write_clips(folder: Path) -> list[Path]:
    """Three built-in one-cycle clips (walk, jog, shuffle) as BVH files."""
    from fpca_robot.demo.family import write_family

    return write_family(folder, families=("walk", "jog", "shuffle"), clips_per_family=1)


def write_broken(folder: Path, source: Path) -> Path:
    """A BVH file cut short in its MOTION section."""
    path = folder / "broken.bvh"
    path.write_bytes(source.read_bytes()[:3000])
    return path


def worker_env() -> dict[str, str]:
    """Environment of scheduler and worker processes: this checkout's code first."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(
        os.pathsep)
    return env


class LoopbackCluster:
    """A ``dask scheduler`` and N ``dask worker`` processes (no nanny) on 127.0.0.1."""

    def __init__(self, folder: Path, n_workers: int):
        self.file = folder / "scheduler.json"
        self.procs: list[subprocess.Popen[bytes]] = []
        env = worker_env()
        log = open(folder / "cluster.log", "wb")
        self.log = log
        self.procs.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
             "--port", "0", "--no-dashboard", "--scheduler-file", str(self.file)],
            env=env, stdout=log, stderr=log))
        deadline = time.monotonic() + 60
        while not self.file.is_file() or not self.file.read_text().strip():
            if time.monotonic() > deadline or self.procs[0].poll() is not None:
                self.stop()
                raise RuntimeError(f"scheduler did not start; see {folder / 'cluster.log'}")
            time.sleep(0.1)
        for i in range(n_workers):
            self.procs.append(subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file",
                 str(self.file), "--nthreads", "1", "--no-nanny", "--no-dashboard", "--host",
                 "127.0.0.1", "--name", f"w{i}"], env=env, stdout=log, stderr=log))
        from distributed import Client

        self.client = Client(scheduler_file=str(self.file), timeout=60)
        self.client.wait_for_workers(n_workers, timeout=60)
        self.address = str(self.client.scheduler.address)

    def stop(self) -> None:
        """Close the client, end every process this cluster started, by its pid."""
        client = getattr(self, "client", None)
        if client is not None:
            client.close()
        for proc in reversed(self.procs):
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in self.procs:
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=15)
        self.log.close()
