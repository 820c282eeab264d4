"""Exception types of the motion side.

Every failure the project can diagnose is raised as a subclass of :class:`FpcaRobotError`,
so a caller (and the command line, which turns them into one-line messages with exit
status 2) can catch them all. Each subclass also inherits the built-in exception it
refines, so ``except ValueError`` keeps working for callers that expect it.
"""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "FitError",
    "FpcaRobotError",
    "InfeasibleMotionError",
    "ModelFileError",
    "MotionFormatError",
    "OutputError",
    "RetargetError",
    "SynthesisError",
    "TrajectoryFileError",
]


class FpcaRobotError(Exception):
    """Root of every error raised by :mod:`fpca_robot`."""


class MotionFormatError(FpcaRobotError, ValueError):
    """A motion file (BVH) is malformed.

    Attributes:
        path: the file, or ``None`` for in-memory text.
        line: 1-based line number where the problem was found, or ``None``.
    """

    def __init__(self, message: str, path: str | None = None, line: int | None = None):
        where = ""
        if path is not None:
            where = f"{path}:{line}: " if line is not None else f"{path}: "
        super().__init__(f"{where}{message}")
        self.path = path
        self.line = line


class FitError(FpcaRobotError, ValueError):
    """The example clips cannot be fitted (empty set, mixed skeletons, too few frames...)."""


class SynthesisError(FpcaRobotError, ValueError):
    """A synthesis request is malformed (wrong number of coefficients, bad times...)."""


class InfeasibleMotionError(SynthesisError):
    """No coefficients satisfy the robot's limits.

    Attributes:
        joint: name of the joint whose limit cannot be met, if known.
        time: time [s] or phase at which it cannot be met, if known.
    """

    def __init__(self, message: str, joint: str | None = None, time: float | None = None):
        super().__init__(message)
        self.joint = joint
        self.time = time


class ModelFileError(FpcaRobotError, ValueError):
    """A model file is missing, corrupt or not an fpca-robot model."""


class TrajectoryFileError(FpcaRobotError, ValueError):
    """A robot trajectory file is missing, corrupt or inconsistent."""


class ConfigError(FpcaRobotError, ValueError):
    """A robot configuration is invalid; the message names the file, table and key."""


class RetargetError(FpcaRobotError, ValueError):
    """A motion cannot be retargeted onto the robot (unknown skeleton, unmapped joints...)."""


class OutputError(FpcaRobotError, ValueError):
    """An output cannot be written where asked; the message names the path.

    The path is an input of the run, a directory, a device or FIFO, on a read-only file
    system or a full disk.
    """
