"""The coefficient blend: a quintic ramp from the present state to a target at rest.

A new target ``alpha_1`` set at time ``t_0`` while the coefficients are at ``alpha_0`` and
moving at ``v_0`` with acceleration ``a_0`` (a blend still running) is reached over ``T``
seconds by the quintic polynomial per coefficient with those six boundary values (start:
``alpha_0, v_0, a_0``; end: ``alpha_1, 0, 0``). From rest it is the minimum-jerk ramp
``alpha_0 + (alpha_1 - alpha_0) s(u)``, ``s(u) = 10u^3 - 15u^4 + 6u^5``, which stays on the
segment between the two (both feasible, so every blended motion keeps the position limits
at the check times: the limits are linear in the coefficients). The coefficients are
continuous in value, first and second derivative, so the joint goals
``q = offset(phase) + A(phase) alpha(t)`` are continuous in position, velocity and
acceleration: a target never makes a jump.

Units: times [s], coefficients as the model's (rad in its L2 metric).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Blend"]

FloatArray = NDArray[np.float64]


class Blend:
    """Coefficients over time: held, or on a quintic ramp to a target.

    Args:
        alpha: the initial coefficients, shape (m,).
    """

    def __init__(self, alpha: ArrayLike) -> None:
        self.target: FloatArray = np.array(alpha, dtype=np.float64).reshape(-1)
        self._t0 = 0.0
        self._duration = 0.0
        self._poly = np.zeros((6, self.target.shape[0]))
        self._poly[0] = self.target

    @property
    def end_s(self) -> float:
        """When the running ramp reaches its target [s] (the start time when held)."""
        return self._t0 + self._duration

    def state(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Coefficients, their rate [1/s] and acceleration [1/s^2] at ``t``, shapes (m,)."""
        if t >= self.end_s or self._duration <= 0.0:
            zero = np.zeros_like(self.target)
            return self.target.copy(), zero, zero.copy()
        x = max(t - self._t0, 0.0)
        c = self._poly
        pos = c[0] + x * (c[1] + x * (c[2] + x * (c[3] + x * (c[4] + x * c[5]))))
        vel = c[1] + x * (2 * c[2] + x * (3 * c[3] + x * (4 * c[4] + x * 5 * c[5])))
        acc = 2 * c[2] + x * (6 * c[3] + x * (12 * c[4] + x * 20 * c[5]))
        return pos, vel, acc

    def alpha(self, t: float) -> FloatArray:
        """Coefficients at ``t`` [s], shape (m,) (the value of :meth:`state`, cheaper)."""
        if t >= self.end_s or self._duration <= 0.0:
            return self.target
        x = max(t - self._t0, 0.0)
        c = self._poly
        out: FloatArray = c[0] + x * (c[1] + x * (c[2] + x * (c[3] + x * (c[4] + x * c[5]))))
        return out

    def start(self, t: float, target: ArrayLike, duration: float) -> None:
        """Ramp from the state at ``t`` to ``target`` (at rest) over ``duration`` [s].

        Raises:
            ValueError: a target of another length, non-finite, or a non-positive duration.
        """
        goal = np.asarray(target, dtype=np.float64).reshape(-1)
        if goal.shape != self.target.shape or not np.all(np.isfinite(goal)):
            raise ValueError(f"blend target {goal.tolist()}: expected "
                             f"{self.target.shape[0]} finite coefficients")
        if not duration > 0.0:
            raise ValueError(f"blend duration {duration} s must be positive")
        p0, v0, a0 = self.state(t)
        d = float(duration)
        # Quintic Hermite: end conditions alpha_1, 0, 0 at x = d.
        h = goal - p0 - v0 * d - 0.5 * a0 * d * d
        hv = -v0 - a0 * d
        ha = -a0
        c3 = (10 * h - 4 * hv * d + 0.5 * ha * d * d) / d ** 3
        c4 = (-15 * h + 7 * hv * d - ha * d * d) / d ** 4
        c5 = (6 * h - 3 * hv * d + 0.5 * ha * d * d) / d ** 5
        self._poly = np.stack([p0, v0, 0.5 * a0, c3, c4, c5])
        self._t0, self._duration = float(t), d
        self.target = goal.copy()
