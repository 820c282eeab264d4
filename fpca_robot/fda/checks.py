"""Input conversion that fails with the project's own errors, never numpy's.

``np.asarray(x, dtype=float)`` raises a bare ``ValueError`` or ``TypeError`` ("could not
convert string to float", "inhomogeneous shape") from deep inside numpy; the models and the
synthesizer convert their inputs here instead, so a bad value is reported as a
:class:`~fpca_robot.errors.FitError` or :class:`~fpca_robot.errors.SynthesisError` that
names the input and what was expected.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.errors import FpcaRobotError

__all__ = ["as_floats", "positive_number"]

FloatArray = NDArray[np.float64]


def as_floats(value: ArrayLike, what: str, error: type[FpcaRobotError], *,
              expected: str = "numbers") -> FloatArray:
    """``value`` as a float64 array.

    Args:
        value: the input (a number, a sequence or an array).
        what: the input's name for the message (``"coefficients"``, ``"clip_003"``...).
        error: the exception type to raise.
        expected: what the input should be, for the message.

    Raises:
        error: the value is not numeric or is ragged.
    """
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        shown = " ".join(repr(value).split())
        shown = shown if len(shown) <= 60 else shown[:57] + "..."
        raise error(f"{what} {shown}: expected {expected} ({exc})") from None


def positive_number(value: object, what: str, error: type[FpcaRobotError]) -> float:
    """``value`` as a finite float ``> 0``.

    Raises:
        error: a bool, a non-number, or a number that is not finite and positive.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer,
                                                                     np.floating)):
        raise error(f"{what} {value!r} is not a positive number")
    out = float(value)
    if not (np.isfinite(out) and out > 0):
        raise error(f"{what} {value!r} is not a positive number")
    return out
