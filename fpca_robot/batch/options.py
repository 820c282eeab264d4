"""What a batch does to each clip, and the digests that make a batch resumable.

A result is identified by the SHA-256 of the clip's bytes and the SHA-256 of the options
(:meth:`BatchOptions.digest`), which covers the retarget and validation options and the
robot description's own digest (its TOML and MJCF bytes): change any of them and the clip
is done again.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from typing import Any

from fpca_robot.errors import FpcaRobotError

__all__ = ["METHODS", "SOLVERS", "BatchError", "BatchOptions", "sha256_hex"]

METHODS = ("map", "ik")
SOLVERS = ("batch", "mink")


class BatchError(FpcaRobotError, ValueError):
    """A batch cannot run: bad options, a results database that is not one, no clips."""


def sha256_hex(data: bytes) -> str:
    """The SHA-256 of ``data`` as 64 lowercase hexadecimal digits."""
    return hashlib.sha256(data).hexdigest()


@dataclass(frozen=True)
class BatchOptions:
    """How every clip is retargeted and validated (those of ``retarget`` and ``validate``).

    Attributes:
        method: retargeting method, ``"map"`` or ``"ik"``.
        solver: IK solver, ``"batch"`` or ``"mink"``.
        time_scale: slow the motion so the velocity limits hold.
        smooth: limit accelerations by smoothing.
        torque_scale: slow further until the joint torques fit (implies ``time_scale``).
        periodic: every clip is one gait cycle.
        physics: run the physics playback of the validation.
    """

    method: str = "ik"
    solver: str = "batch"
    time_scale: bool = False
    smooth: bool = False
    torque_scale: bool = False
    periodic: bool = False
    physics: bool = True

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise BatchError(f"method {self.method!r}: expected one of {', '.join(METHODS)}")
        if self.solver not in SOLVERS:
            raise BatchError(f"solver {self.solver!r}: expected one of {', '.join(SOLVERS)}")

    def as_dict(self) -> dict[str, Any]:
        """The options as a JSON-ready dict (field name to value)."""
        return asdict(self)

    def digest(self, robot_digest: str) -> str:
        """``options_sha256``: SHA-256 of these options and the robot's digest.

        Args:
            robot_digest: :attr:`fpca_robot.batch.robot_bundle.RobotBundle.digest`.
        """
        text = json.dumps({"options": self.as_dict(), "robot": robot_digest},
                          sort_keys=True, separators=(",", ":"))
        return sha256_hex(text.encode("utf-8"))
