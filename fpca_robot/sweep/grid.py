"""Grids of a sweep: points in the plane (or space) of the first eigen-motion coefficients.

Every value is in units of the component's standard deviation ``sqrt(lambda_i)``; see
:func:`parse_grid` for the specification forms (``4x3``, ``5``, ``-2:2:5``,
``-2:2:5,-1:1:3``).
"""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fpca_robot.errors import FpcaRobotError

__all__ = ["Grid", "SweepError", "parse_grid"]

FloatArray = NDArray[np.float64]

_AXIS = re.compile(r"^\s*([-+]?[0-9.eE+-]+)\s*:\s*([-+]?[0-9.eE+-]+)\s*:\s*([0-9]+)\s*$")
_MAX_POINTS = 100_000


class SweepError(FpcaRobotError, ValueError):
    """A sweep request is malformed (grid specification, options, model and robot)."""


@dataclass(frozen=True)
class Grid:
    """A rectangular grid over the first ``k`` coefficients.

    Attributes:
        axes: per coefficient, its values in standard deviations, each shape (n_i,).
        spec: the specification the grid was parsed from.
    """

    axes: tuple[tuple[float, ...], ...]
    spec: str

    @property
    def k(self) -> int:
        """Number of swept coefficients."""
        return len(self.axes)

    @property
    def shape(self) -> tuple[int, ...]:
        """Points per axis."""
        return tuple(len(a) for a in self.axes)

    def points(self) -> FloatArray:
        """Every point in standard deviations, shape (G, k), first coefficient fastest."""
        rows = [p[::-1] for p in itertools.product(*self.axes[::-1])]
        return np.asarray(rows, dtype=np.float64).reshape(-1, self.k)


def _axis(text: str, extent: float, spec: str) -> tuple[float, ...]:
    """One axis: ``lo:hi:n`` or ``n`` (n points over [-extent, extent])."""
    text = text.strip()
    if text.isdigit():
        n = int(text)
        lo, hi = -extent, extent
    else:
        match = _AXIS.match(text)
        if match is None:
            raise SweepError(f"grid {spec!r}: axis {text!r} is not 'N' or 'LO:HI:N' "
                             "(e.g. 4x3, 5, -2:2:5 or -2:2:5,-1:1:3)")
        try:
            lo, hi = float(match.group(1)), float(match.group(2))
        except ValueError:
            raise SweepError(f"grid {spec!r}: axis {text!r}: LO and HI must be numbers") \
                from None
        n = int(match.group(3))
        if not (np.isfinite(lo) and np.isfinite(hi)) or hi < lo:
            raise SweepError(f"grid {spec!r}: axis {text!r}: expected finite LO <= HI")
    if n < 1:
        raise SweepError(f"grid {spec!r}: axis {text!r}: expected at least 1 point, got {n}")
    if n == 1:
        return (0.0,) if text.isdigit() else (0.5 * (lo + hi),)
    return tuple(float(v) for v in np.linspace(lo, hi, n))


def parse_grid(spec: str, *, n_axes: int = 2, extent: float = 2.0) -> Grid:
    """Parse a grid specification; values are in standard deviations ``sqrt(lambda_i)``.

    Forms:
        ``4x3`` (or ``4,3``): 4 points on the first coefficient and 3 on the second, each
        spread evenly over [-extent, extent] (the paper's 12 points with extent 2);
        ``5``: 5 points on each of the first ``n_axes`` coefficients over the extent;
        ``-2:2:5``: from -2 to 2 in 5 points on each of the first ``n_axes``;
        ``-2:2:5,-1:1:3``: one ``LO:HI:N`` (or ``N``) per coefficient.
        An axis of one point ``N = 1`` is 0 (or the middle of ``LO:HI``).

    Args:
        spec: the specification.
        n_axes: coefficients swept by a single-axis specification (>= 1).
        extent: half-width [sd] of ``N``-only axes (> 0).

    Raises:
        SweepError: a malformed specification, naming it and the expected forms.
    """
    if not np.isfinite(extent) or extent <= 0:
        raise SweepError(f"grid extent {extent!r}: expected a positive number of sd")
    if n_axes < 1:
        raise SweepError(f"grid axes {n_axes!r}: expected at least 1")
    text = spec.strip()
    if not text:
        raise SweepError("grid '': empty; expected e.g. 4x3, 5, -2:2:5 or -2:2:5,-1:1:3")
    if re.fullmatch(r"[0-9]+(\s*x\s*[0-9]+)+", text):
        parts = re.split(r"\s*x\s*", text)
    else:
        parts = text.split(",")
        if len(parts) == 1:
            parts = parts * n_axes
    axes = tuple(_axis(p, extent, spec) for p in parts)
    total = int(np.prod([len(a) for a in axes]))
    if total > _MAX_POINTS:
        raise SweepError(f"grid {spec!r}: {total} points; at most {_MAX_POINTS}")
    return Grid(axes, spec)
