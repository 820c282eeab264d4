"""What the demo's steps share: options, hooks, the growing state and the step type."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fpca_robot.errors import FpcaRobotError
from fpca_robot.fileio import atomic_write, json_ready

if TYPE_CHECKING:
    from fpca_robot.model.motion_model import MotionModel
    from fpca_robot.motion.motion import Motion
    from fpca_robot.robot.config import RobotConfig
    from fpca_robot.robot.trajectory import Trajectory

__all__ = ["DemoError", "DemoHooks", "DemoInterrupted", "DemoOptions", "DemoState", "Step"]


class DemoError(FpcaRobotError, ValueError):
    """The demo's options are invalid (an output path that is a file, a bad count)."""


class DemoInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM stopped the demo; ``summary`` says what was done and written."""

    def __init__(self, summary: dict[str, Any]):
        super().__init__("interrupted")
        self.summary = summary


@dataclass(frozen=True)
class DemoOptions:
    """What the demo makes and how.

    Attributes:
        out_dir: output folder (created if needed).
        seed: seed of the built-in data's per-clip variation.
        video: render the videos.
        stream: stream to the emulated servos.
        robot: robot config (a TOML file or a name such as ``"op3"``).
        clips_per_family: clips of each of the five gait families.
        fps: frame rate of the data and of the synthesized motions [1/s].
        transition_cycles: cycles of the walk-to-jog transition.
        stair_cycles: cycles of the stair step.
        stream_clock: ``"wall"`` (real time at the bus rate) or ``"emulated"`` (the bus and
            the physics on the emulated clock: deterministic, as fast as the CPU allows).
        video_fps: video frame rate [1/s]; video_size: frame width, height [px].
    """

    out_dir: Path = Path("out")
    seed: int = 0
    video: bool = True
    stream: bool = True
    robot: str = "op3"
    clips_per_family: int = 4
    fps: float = 60.0
    transition_cycles: int = 4
    stair_cycles: int = 2
    stream_clock: str = "wall"
    video_fps: float = 25.0
    video_size: tuple[int, int] = (480, 360)

    def check(self) -> None:
        """Raise :class:`DemoError` naming the first bad option."""
        out = Path(self.out_dir)
        problems = [
            (out.exists() and not out.is_dir(), f"output {out}: exists and is not a folder"),
            (not (isinstance(self.seed, int) and self.seed >= 0),
             f"seed {self.seed!r}: expected an integer >= 0"),
            (self.stream_clock not in ("wall", "emulated"),
             f"stream clock {self.stream_clock!r}: expected 'wall' or 'emulated'"),
            (self.transition_cycles < 1 or self.stair_cycles < 1,
             f"cycles {self.transition_cycles}, {self.stair_cycles}: expected >= 1"),
        ]
        for bad, message in problems:
            if bad:
                raise DemoError(message)


@dataclass
class DemoHooks:
    """Callbacks of a run (the CLI's progress display; tests inject interrupts here).

    Attributes:
        step_started: called with each step before it runs.
        step_finished: called with each step and its wall time [s] after it ran.
        progress: called with ``(step name, done, total)`` inside long steps.
        stream_cycle: called with ``(trajectory name, cycle index)`` at the start of every
            streaming cycle; a ``KeyboardInterrupt`` raised here is a Ctrl-C.
    """

    step_started: Callable[[Step], None] | None = None
    step_finished: Callable[[Step, float], None] | None = None
    progress: Callable[[str, int, int], None] | None = None
    stream_cycle: Callable[[str, int], None] | None = None

    def tick(self, step: str, done: int, total: int) -> None:
        """Report progress inside a step."""
        if self.progress is not None:
            self.progress(step, done, total)


@dataclass
class DemoState:
    """What the steps have made so far; ``summary`` and ``files`` grow as they run."""

    options: DemoOptions
    hooks: DemoHooks
    robot_config: RobotConfig | None = None
    motions: list[Motion] = field(default_factory=list)
    motion_model: MotionModel | None = None
    synthesized: dict[str, Motion] = field(default_factory=dict)
    trajectories: dict[str, Trajectory] = field(default_factory=dict)
    files: dict[str, str] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)

    @property
    def robot(self) -> RobotConfig:
        """The robot (set by the ``data`` step)."""
        if self.robot_config is None:
            raise DemoError("no robot loaded yet: the 'data' step must run first")
        return self.robot_config

    @robot.setter
    def robot(self, value: RobotConfig) -> None:
        self.robot_config = value

    @property
    def model(self) -> MotionModel:
        """The fitted motion model (set by the ``fit`` step)."""
        if self.motion_model is None:
            raise DemoError("no model fitted yet: the 'fit' step must run first")
        return self.motion_model

    @model.setter
    def model(self, value: MotionModel) -> None:
        self.motion_model = value

    def path(self, name: str) -> Path:
        """``out_dir / name``."""
        return Path(self.options.out_dir) / name

    def wrote(self, key: str, path: Path) -> None:
        """Record a file written (its path relative to the output folder)."""
        self.files[key] = str(Path(path).relative_to(self.options.out_dir))

    def write_json(self, key: str, name: str, data: dict[str, Any]) -> None:
        """Write ``data`` as JSON atomically and record it."""
        path = self.path(name)
        with atomic_write(path) as fh:
            json.dump(json_ready(data), fh, indent=2)
            fh.write("\n")
        self.wrote(key, path)


@dataclass(frozen=True)
class Step:
    """One named step of the pipeline."""

    name: str
    label: str
    run: Callable[[DemoState], None]
    enabled: Callable[[DemoOptions], bool] = lambda options: True
