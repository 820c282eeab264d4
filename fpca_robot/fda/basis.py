"""Function bases on an interval: Fourier (periodic motions) and B-spline (non-periodic).

A curve is ``x(t) = Phi(t) c`` with ``Phi(t)`` the row of basis values at time ``t`` and
``c`` the coefficient vector (method eq. 2-4). Each basis gives its design matrix and
derivatives, the exact L2 Gram matrix ``W = integral Phi^T Phi``, the roughness penalty
``R = integral Phi^(r)T Phi^(r)`` and penalized least-squares fits. The Fourier basis is
the one of scikit-fda (constant, then ``sin``/``cos`` pairs, orthonormal when the period
equals the domain length), so results compare one to one.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.errors import FitError, ModelFileError
from fpca_robot.fda.lstsq import solve_coefficients

__all__ = ["Basis", "BSplineBasis", "FourierBasis"]

FloatArray = NDArray[np.float64]


def _check_domain(domain: ArrayLike) -> tuple[float, float]:
    lo_hi = np.asarray(domain, dtype=np.float64)
    if lo_hi.shape != (2,) or not np.all(np.isfinite(lo_hi)) or not lo_hi[0] < lo_hi[1]:
        raise FitError(f"basis domain {domain!r} is not a finite interval (lo, hi) with lo < hi")
    return float(lo_hi[0]), float(lo_hi[1])


def _check_derivative(derivative: int) -> int:
    if isinstance(derivative, bool) or not isinstance(derivative, (int, np.integer)) \
            or derivative < 0:
        raise FitError(f"derivative order {derivative!r} is not an integer >= 0")
    return int(derivative)


class Basis:
    """A finite basis ``phi_1 ... phi_K`` of functions on ``domain``.

    Subclasses implement :meth:`evaluate`, :meth:`_penalty` (the integral of products of
    ``r``-th derivatives) and :meth:`_params`; the base class gives the Gram matrix,
    fitting, equality and (de)serialisation. Instances are immutable.

    Attributes:
        kind: the name stored in files (``"fourier"`` or ``"bspline"``).
        n_basis: number of basis functions ``K``.
        domain: the interval ``(lo, hi)`` of the time variable.
    """

    kind: ClassVar[str] = ""

    def __init__(self, n_basis: int, domain: ArrayLike) -> None:
        if isinstance(n_basis, bool) or not isinstance(n_basis, (int, np.integer)) \
                or n_basis < 1:
            raise FitError(f"n_basis {n_basis!r} is not an integer >= 1")
        self._n_basis = int(n_basis)
        self._domain = _check_domain(domain)
        self._cache: dict[int, FloatArray] = {}

    @property
    def n_basis(self) -> int:
        """Number of basis functions ``K``."""
        return self._n_basis

    @property
    def domain(self) -> tuple[float, float]:
        """The interval ``(lo, hi)`` of the time variable."""
        return self._domain

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """Design matrix ``Phi`` (or its derivative) at times ``t``.

        Args:
            t: times in the domain, shape (S,).
            derivative: order of the derivative (0 for the functions themselves).

        Returns:
            ``Phi[s, k] = phi_k^(derivative)(t[s])``, shape (S, K).
        """
        raise NotImplementedError

    def _penalty(self, derivative: int) -> FloatArray:
        raise NotImplementedError

    def _params(self) -> dict[str, Any]:
        raise NotImplementedError

    def gram(self) -> FloatArray:
        """The L2 inner products ``W[j, k] = integral phi_j phi_k dt`` (exact), shape (K, K)."""
        return self.penalty(0)

    def penalty(self, derivative: int = 2) -> FloatArray:
        """Roughness matrix ``R[j, k] = integral phi_j^(r) phi_k^(r) dt`` (exact), shape (K, K).

        Args:
            derivative: the order ``r``; ``x^T R x`` is the integral of the squared
                ``r``-th derivative of the curve with coefficients ``x``.
        """
        r = _check_derivative(derivative)
        if r not in self._cache:
            mat = self._penalty(r)
            mat = 0.5 * (mat + mat.T)
            mat.setflags(write=False)
            self._cache[r] = mat
        return self._cache[r]

    def _check_times(self, t: ArrayLike) -> FloatArray:
        times = np.asarray(t, dtype=np.float64)
        if times.ndim != 1:
            raise FitError(f"sample times have shape {times.shape}; expected (S,)")
        if not np.all(np.isfinite(times)):
            bad = int(np.flatnonzero(~np.isfinite(times))[0])
            raise FitError(f"sample time {bad} is {times[bad]}; expected a finite number")
        return times

    def fit(self, t: ArrayLike, x: ArrayLike, smoothing: float = 0.0,
            penalty_derivative: int = 2) -> FloatArray:
        """Penalized least-squares coefficients ``(Phi^T Phi + lambda R)^-1 Phi^T x``.

        Without smoothing the least-squares problem is solved through a QR of ``Phi``
        (no squared condition number); all curves share one factorisation.

        Args:
            t: sample times in the domain, shape (S,).
            x: sampled values, shape (S,), (S, d) or (N, S, d) (N curves of d dimensions).
            smoothing: ``lambda >= 0``, weight of the roughness penalty.
            penalty_derivative: the order of the derivative the penalty integrates.

        Returns:
            coefficients, shape (K,), (d, K) or (N, d, K) for the three input shapes.

        Raises:
            FitError: fewer samples than basis functions, samples that do not determine
                the coefficients, shapes that disagree, or values that are not finite.
        """
        times = self._check_times(t)
        values = np.asarray(x, dtype=np.float64)
        n_s, k = times.shape[0], self.n_basis
        if values.ndim not in (1, 2, 3) or values.shape[-2 if values.ndim > 1 else 0] != n_s:
            raise FitError(f"values have shape {values.shape}; expected ({n_s},), ({n_s}, d) "
                           f"or (N, {n_s}, d) for {n_s} sample times")
        if n_s < k:
            raise FitError(f"{n_s} samples cannot determine {k} basis coefficients; "
                           f"need at least {k} samples (or fewer basis functions)")
        if not np.all(np.isfinite(values)):
            idx = tuple(int(i) for i in np.argwhere(~np.isfinite(values))[0])
            raise FitError(f"value at index {idx} is {values[idx]}; expected a finite number")
        if not (np.isfinite(smoothing) and smoothing >= 0.0):
            raise FitError(f"smoothing {smoothing!r} is not a finite number >= 0")
        penalty = self.penalty(penalty_derivative) if smoothing != 0.0 else None
        return solve_coefficients(self.evaluate(times), values, smoothing, penalty)

    def to_dict(self) -> dict[str, NDArray[Any]]:
        """The basis as plain arrays (numbers and a string), for an ``.npz`` file."""
        out: dict[str, NDArray[Any]] = {"kind": np.asarray(self.kind)}
        for key, value in self._params().items():
            out[key] = np.asarray(value)
        return out

    @staticmethod
    def from_dict(data: dict[str, Any]) -> Basis:
        """Rebuild a basis written by :meth:`to_dict` (also from a loaded ``.npz``).

        Raises:
            ModelFileError: the kind is unknown or a field is missing or malformed.
        """
        try:
            kind = str(np.asarray(data["kind"]).item())
        except (KeyError, ValueError, TypeError) as exc:
            raise ModelFileError(f"basis description has no valid 'kind' field ({exc})") from exc
        classes: dict[str, type[Basis]] = {"fourier": FourierBasis, "bspline": BSplineBasis}
        if kind not in classes:
            raise ModelFileError(f"basis kind {kind!r} is unknown; expected one of "
                                 f"{sorted(classes)}")
        cls = classes[kind]
        try:
            return cls._from_params(data)
        except KeyError as exc:
            raise ModelFileError(f"{kind} basis description lacks field {exc}") from exc
        except (FitError, ValueError, TypeError) as exc:
            raise ModelFileError(f"{kind} basis description is invalid: {exc}") from exc

    @classmethod
    def _from_params(cls, data: dict[str, Any]) -> Basis:
        raise NotImplementedError

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Basis) or other.kind != self.kind:
            return False
        mine, theirs = self._params(), other._params()
        return all(np.array_equal(np.asarray(mine[k]), np.asarray(theirs[k])) for k in mine)

    def __hash__(self) -> int:
        return hash((self.kind, self.n_basis, self.domain))

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={np.asarray(v).tolist()!r}" for k, v in self._params().items())
        return f"{type(self).__name__}({params})"


class FourierBasis(Basis):
    """Fourier basis: ``1/sqrt(T)``, then ``sin(w n t), cos(w n t)`` over ``sqrt(T/2)``.

    ``w = 2 pi / T`` with ``T`` the period. With the period equal to the domain length
    the basis is orthonormal and every curve is periodic: the first and last pose of a
    cycle join continuously (with all derivatives).

    Args:
        n_basis: number of functions ``K``, odd (the constant and ``(K - 1) / 2`` pairs).
        period: the period ``T`` [same unit as ``t``].
        domain: the interval ``(lo, hi)`` of ``t``.
    """

    kind: ClassVar[str] = "fourier"

    def __init__(self, n_basis: int, period: float = 1.0,
                 domain: ArrayLike = (0.0, 1.0)) -> None:
        super().__init__(n_basis, domain)
        if self.n_basis % 2 != 1:
            raise FitError(f"Fourier n_basis {n_basis} is even; expected an odd number "
                           "(the constant plus sin/cos pairs)")
        if not (np.isfinite(period) and period > 0):
            raise FitError(f"Fourier period {period!r} is not a finite number > 0")
        self._period = float(period)
        harmonic = (np.arange(self.n_basis) + 1) // 2
        self._omega = 2.0 * np.pi / self._period * harmonic
        self._is_sin = (np.arange(self.n_basis) % 2 == 1)
        scale = np.full(self.n_basis, 1.0 / np.sqrt(self._period / 2.0))
        scale[0] = 1.0 / np.sqrt(self._period)
        self._scale = scale

    @property
    def period(self) -> float:
        """The period ``T``."""
        return self._period

    @property
    def periodic(self) -> bool:
        """True when the period equals the domain length (curves close up smoothly)."""
        lo, hi = self.domain
        return bool(np.isclose(self._period, hi - lo, rtol=1e-12, atol=0.0))

    def _amplitude_phase(self, derivative: int) -> tuple[FloatArray, FloatArray]:
        """Write ``phi_k^(r)(t) = a_k cos(w_k t + p_k)``; returns ``(a, p)``."""
        amp = self._scale * self._omega ** derivative
        phase = derivative * np.pi / 2.0 - np.where(self._is_sin, np.pi / 2.0, 0.0)
        return amp, phase

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """Design matrix at times ``t``, shape (S, K); see :meth:`Basis.evaluate`."""
        r = _check_derivative(derivative)
        times = self._check_times(t)
        arg = times[:, None] * self._omega[None, :]
        # d^r/dt^r of sin/cos cycles with period 4 in r: pick the function and sign exactly.
        shift = (r + np.where(self._is_sin, 3, 0)) % 4
        sin_part = np.sin(arg)
        cos_part = np.cos(arg)
        val = np.where(shift % 2 == 0, cos_part, sin_part)
        sign = np.where((shift == 1) | (shift == 2), -1.0, 1.0)
        out: FloatArray = val * (sign * self._scale * self._omega ** r)[None, :]
        if r == 0:
            out[:, 0] = self._scale[0]
        return out

    def _penalty(self, derivative: int) -> FloatArray:
        if self.periodic:
            # Whole periods: orthonormal functions, derivatives scale by w^r.
            return np.diag(self._omega ** (2 * derivative))
        lo, hi = self.domain
        amp, phase = self._amplitude_phase(derivative)
        w = self._omega
        # cos(a)cos(b) = [cos(a - b) + cos(a + b)] / 2, each integrated in closed form.
        total = np.zeros((self.n_basis, self.n_basis))
        for freq, ph in ((w[:, None] - w[None, :], phase[:, None] - phase[None, :]),
                         (w[:, None] + w[None, :], phase[:, None] + phase[None, :])):
            zero = freq == 0.0
            safe = np.where(zero, 1.0, freq)
            integral = np.where(zero, (hi - lo) * np.cos(ph),
                                (np.sin(safe * hi + ph) - np.sin(safe * lo + ph)) / safe)
            total += 0.5 * integral
        out: FloatArray = total * amp[:, None] * amp[None, :]
        return out

    def _params(self) -> dict[str, Any]:
        return {"n_basis": self.n_basis, "period": self._period,
                "domain": np.asarray(self.domain)}

    @classmethod
    def _from_params(cls, data: dict[str, Any]) -> Basis:
        return cls(int(np.asarray(data["n_basis"]).item()),
                   period=float(np.asarray(data["period"]).item()),
                   domain=np.asarray(data["domain"], dtype=np.float64))


class BSplineBasis(Basis):
    """B-spline basis of a given order (4 = cubic) on breakpoints spanning the domain.

    The breakpoints ("knots") include both ends of the domain; the ends are repeated
    ``order`` times internally, so ``n_basis = len(knots) + order - 2`` (scikit-fda's
    convention). Without ``knots``, the breakpoints are uniform.

    Args:
        n_basis: number of functions ``K`` (>= ``order``).
        order: spline order (degree + 1).
        domain: the interval ``(lo, hi)`` of ``t``.
        knots: breakpoints, strictly increasing, from ``lo`` to ``hi``, shape
            (K - order + 2,), or ``None`` for uniform ones.
    """

    kind: ClassVar[str] = "bspline"

    def __init__(self, n_basis: int, order: int = 4, domain: ArrayLike = (0.0, 1.0),
                 knots: ArrayLike | None = None) -> None:
        super().__init__(n_basis, domain)
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
            raise FitError(f"B-spline order {order!r} is not an integer >= 1")
        self._order = int(order)
        if self.n_basis < self._order:
            raise FitError(f"B-spline n_basis {self.n_basis} is below the order "
                           f"{self._order}; expected n_basis >= order")
        lo, hi = self.domain
        n_break = self.n_basis - self._order + 2
        if knots is None:
            brk = np.linspace(lo, hi, n_break)
        else:
            brk = np.asarray(knots, dtype=np.float64)
            if brk.shape != (n_break,):
                raise FitError(f"B-spline knots have shape {brk.shape}; expected ({n_break},) "
                               f"for n_basis {self.n_basis} and order {self._order}")
            if not np.all(np.isfinite(brk)) or np.any(np.diff(brk) <= 0):
                raise FitError("B-spline knots must be finite and strictly increasing")
            if brk[0] != lo or brk[-1] != hi:
                raise FitError(f"B-spline knots run from {brk[0]} to {brk[-1]}; expected "
                               f"the domain ends {lo} and {hi}")
        self._knots = brk
        self._knots.setflags(write=False)
        self._full_knots = np.concatenate(
            [np.full(self._order - 1, lo), brk, np.full(self._order - 1, hi)])
        from scipy.interpolate import BSpline  # imported here: only B-splines need it

        self._spline = BSpline(self._full_knots, np.eye(self.n_basis), self._order - 1,
                               extrapolate=True)

    @property
    def order(self) -> int:
        """Spline order (degree + 1)."""
        return self._order

    @property
    def knots(self) -> FloatArray:
        """Breakpoints including the domain ends, shape (K - order + 2,)."""
        return self._knots

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """Design matrix at times ``t``, shape (S, K); see :meth:`Basis.evaluate`.

        Raises:
            FitError: a time lies outside the domain.
        """
        r = _check_derivative(derivative)
        times = self._check_times(t)
        lo, hi = self.domain
        tol = 1e-12 * (hi - lo)
        outside = (times < lo - tol) | (times > hi + tol)
        if np.any(outside):
            bad = int(np.flatnonzero(outside)[0])
            raise FitError(f"time {bad} is {times[bad]}, outside the B-spline domain "
                           f"[{lo}, {hi}]")
        times = np.clip(times, lo, hi)
        if r >= self._order:
            return np.zeros((times.shape[0], self.n_basis))
        return np.asarray(self._spline(times, nu=r), dtype=np.float64).reshape(-1, self.n_basis)

    def _penalty(self, derivative: int) -> FloatArray:
        if derivative >= self._order:
            return np.zeros((self.n_basis, self.n_basis))
        # Products of two degree-(order-1-r) pieces: `order` Gauss points per interval
        # integrate them exactly.
        nodes, weights = np.polynomial.legendre.leggauss(self._order)
        left, right = self._knots[:-1], self._knots[1:]
        half = 0.5 * (right - left)
        pts = (0.5 * (left + right))[:, None] + half[:, None] * nodes[None, :]
        wts = (half[:, None] * weights[None, :]).ravel()
        phi = self.evaluate(pts.ravel(), derivative)
        out: FloatArray = (phi * wts[:, None]).T @ phi
        return out

    def _params(self) -> dict[str, Any]:
        return {"n_basis": self.n_basis, "order": self._order,
                "domain": np.asarray(self.domain), "knots": self._knots}

    @classmethod
    def _from_params(cls, data: dict[str, Any]) -> Basis:
        return cls(int(np.asarray(data["n_basis"]).item()),
                   order=int(np.asarray(data["order"]).item()),
                   domain=np.asarray(data["domain"], dtype=np.float64),
                   knots=np.asarray(data["knots"], dtype=np.float64))
