"""Motion I/O timings on the shared Bandai clips: parsing, forward kinematics, cycles.

Run from the repository: ``python benchmarks/bench_bvh.py [MOCAP_DIR]``. Prints the best of
several repeats for each step over all 46 clips, and the parser against a per-line
``float()`` parser and ``numpy.loadtxt`` on the same MOTION blocks.
"""

from __future__ import annotations

import io
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
from _timing import best as best_of

from fpca_robot.motion.bvh import read_bvh
from fpca_robot.motion.cycles import find_gait_cycles
from fpca_robot.motion.kinematics import joint_positions

REPEATS = 5


def best(fn: Callable[[], object], repeats: int = REPEATS) -> float:
    """Shortest wall time [s] of ``repeats`` calls."""
    return best_of(fn, repeats)


def motion_block(data: bytes) -> bytes:
    start = data.index(b"Frame Time")
    return data[data.index(b"\n", start) + 1:]


def per_line(block: bytes) -> np.ndarray:
    return np.array([[float(v) for v in line.split()] for line in block.splitlines()
                     if line.strip()])


def main() -> None:
    root = Path(sys.argv[1]) if len(sys.argv) > 1 else \
        Path(__file__).resolve().parents[2] / "shared" / "mocap"
    files = sorted((root / "bandai_dataset2").glob("*.bvh"))
    if not files:
        sys.exit(f"no Bandai clips under {root}")
    blocks = [motion_block(p.read_bytes()) for p in files]
    n_values = sum(len(b.split()) for b in blocks)
    motions = [read_bvh(p) for p in files]
    frames = sum(m.n_frames for m in motions)
    t_read = best(lambda: [read_bvh(p) for p in files])
    t_line = best(lambda: [per_line(b) for b in blocks], 3)
    t_loadtxt = best(lambda: [np.loadtxt(io.BytesIO(b)) for b in blocks], 3)
    t_fk = best(lambda: [joint_positions(m) for m in motions])
    t_cyc = best(lambda: [find_gait_cycles(m, f) for m in motions for f in ("left", "right")])
    print(f"{len(files)} clips, {frames} frames, {n_values} values")
    print(f"read_bvh (whole files)          {t_read * 1e3:8.1f} ms")
    print(f"  per-line float() parser        {t_line * 1e3:8.1f} ms "
          f"(data only; read_bvh is {t_line / t_read:.1f}x faster)")
    print(f"  numpy.loadtxt                  {t_loadtxt * 1e3:8.1f} ms "
          f"(data only; read_bvh is {t_loadtxt / t_read:.1f}x faster)")
    print(f"forward kinematics, all frames   {t_fk * 1e3:8.1f} ms "
          f"({frames / t_fk / 1e3:.0f} k frames/s)")
    print(f"gait cycles, both feet           {t_cyc * 1e3:8.1f} ms")


if __name__ == "__main__":
    main()
