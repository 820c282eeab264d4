"""A small fitted model for the fuzz tests (four built-in walk clips, a few seconds)."""

from __future__ import annotations

import io
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

from fpca_robot.cli import main
from fpca_robot.demo.family import generate_clip
from fpca_robot.motion.bvh import write_bvh

_CACHE: dict[str, bytes] = {}


def model_file(folder: Path) -> Path:
    """Write the model into ``folder`` (fitted once per process) and return its path."""
    out = folder / "walk.npz"
    if "model" not in _CACHE:
        clips = []
        for i in range(4):
            clips.append(folder / f"walk{i}.bvh")
            write_bvh(generate_clip("walk", seed=0, clip_index=i, fps=30.0), clips[-1])
        with redirect_stdout(io.StringIO()), redirect_stderr(io.StringIO()):
            assert main(["fit", *map(str, clips), "--n-basis", "7", "--samples", "30",
                         "--pose-dims", "4", "-o", str(out)]) == 0
        for clip in clips:
            clip.unlink()
        _CACHE["model"] = out.read_bytes()
    else:
        out.write_bytes(_CACHE["model"])
    return out
