"""Resampling of clips onto ``s`` uniform times of the normalised interval [0, 1].

Two time conventions, used the same way everywhere in the model:

- **non-periodic** (a clip with a start and an end): ``T`` frames sit at ``i / (T - 1)``,
  both ends included; the ``s`` output samples sit at ``j / (s - 1)``.
- **periodic** (a cycle, cut so that the frame after the last would be the first again):
  ``T`` frames sit at ``i / T``; the ``s`` output samples sit at ``j / s``, and time 1 is
  time 0 again. Interpolation wraps around, so the join of a cycle stays smooth.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline

from fpca_robot.errors import FitError

__all__ = ["frame_times", "resample", "resample_at", "sample_times"]

FloatArray = NDArray[np.float64]


def sample_times(s: int, periodic: bool = False) -> FloatArray:
    """The ``s`` uniform normalised times of a resampled clip.

    Args:
        s: number of samples (>= 2).
        periodic: cycle convention (``j / s``) instead of ``j / (s - 1)``.

    Returns:
        times in [0, 1], shape (s,).
    """
    if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 2:
        raise FitError(f"sample count {s!r} is not an integer >= 2")
    if periodic:
        return np.arange(s, dtype=np.float64) / s
    return np.linspace(0.0, 1.0, int(s))


def frame_times(n_frames: int, periodic: bool = False) -> FloatArray:
    """Normalised times of the ``n_frames`` frames of a clip (see the module conventions)."""
    return sample_times(n_frames, periodic)


def resample_at(x: ArrayLike, t_in: ArrayLike, t_out: ArrayLike, *, periodic: bool = False,
                kind: str = "cubic") -> FloatArray:
    """Interpolate samples ``x`` taken at ``t_in`` at the times ``t_out``.

    Args:
        x: samples, shape (T, D).
        t_in: their normalised times, strictly increasing, shape (T,); for a periodic
            clip in [0, 1), for a non-periodic one from 0 to 1.
        t_out: wanted normalised times, shape (S,); periodic times wrap modulo 1,
            non-periodic ones are clipped to [t_in[0], t_in[-1]].
        periodic: treat the clip as one period of length 1.
        kind: ``"cubic"`` (C2 spline, periodic end conditions for cycles) or ``"linear"``.

    Returns:
        interpolated samples, shape (S, D).

    Raises:
        FitError: shapes disagree, times are not increasing, too few frames, or an
            unknown ``kind``.
    """
    data = np.asarray(x, dtype=np.float64)
    tin = np.asarray(t_in, dtype=np.float64)
    tout = np.asarray(t_out, dtype=np.float64)
    if data.ndim != 2 or tin.shape != (data.shape[0],) or tout.ndim != 1:
        raise FitError(f"resample: samples {data.shape}, times {tin.shape} and {tout.shape} "
                       "disagree; expected (T, D), (T,) and (S,)")
    if data.shape[0] < 2:
        raise FitError(f"resample: {data.shape[0]} frame(s); need at least 2")
    if np.any(np.diff(tin) <= 0):
        raise FitError("resample: input times must be strictly increasing")
    if kind not in ("cubic", "linear"):
        raise FitError(f"resample: kind {kind!r} is unknown; expected 'cubic' or 'linear'")
    if periodic:
        knots = np.concatenate([tin, [tin[0] + 1.0]])
        values = np.concatenate([data, data[:1]], axis=0)
        query = tin[0] + np.mod(tout - tin[0], 1.0)
    else:
        knots, values = tin, data
        query = np.clip(tout, tin[0], tin[-1])
    if kind == "linear" or knots.shape[0] < 4:
        return _linear(knots, values, query)
    spline = CubicSpline(knots, values, axis=0,
                         bc_type="periodic" if periodic else "not-a-knot")
    out: FloatArray = spline(query)
    return out


def _linear(knots: FloatArray, values: FloatArray, query: FloatArray) -> FloatArray:
    idx = np.clip(np.searchsorted(knots, query, side="right") - 1, 0, knots.shape[0] - 2)
    w = ((query - knots[idx]) / (knots[idx + 1] - knots[idx]))[:, None]
    out: FloatArray = (1.0 - w) * values[idx] + w * values[idx + 1]
    return out


def _uniform(data: FloatArray, t_out: FloatArray, periodic: bool, cubic: bool) -> FloatArray:
    """Interpolate frames on the uniform grid of :func:`frame_times` at ``t_out``.

    Cubic is Catmull-Rom (the local C1 cubic Hermite interpolant with central-difference
    tangents): no linear system to solve, so it costs a few array operations per clip.
    """
    n = data.shape[0]
    if periodic:
        pos = np.mod(t_out, 1.0) * n
        i1 = np.minimum(np.floor(pos).astype(np.int64), n - 1)
        frac = (pos - i1)[:, None]
        i0, i2, i3 = (i1 - 1) % n, (i1 + 1) % n, (i1 + 2) % n
        p0, p1, p2, p3 = data[i0], data[i1], data[i2], data[i3]
    else:
        pos = np.clip(t_out, 0.0, 1.0) * (n - 1)
        i1 = np.clip(np.floor(pos).astype(np.int64), 0, n - 2)
        frac = (pos - i1)[:, None]
        p1, p2 = data[i1], data[i1 + 1]
        # Reflect the end points so the end tangents are one-sided differences.
        p0 = np.where((i1 == 0)[:, None], 2.0 * p1 - p2, data[np.maximum(i1 - 1, 0)])
        p3 = np.where((i1 + 2 > n - 1)[:, None], 2.0 * p2 - p1, data[np.minimum(i1 + 2, n - 1)])
    if not cubic:
        out: FloatArray = p1 + frac * (p2 - p1)
        return out
    f2 = frac * frac
    f3 = f2 * frac
    out = 0.5 * ((2.0 * p1) + (p2 - p0) * frac + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * f2
                 + (3.0 * p1 - p0 - p2 * 3.0 + p3) * f3)
    return out


def resample(x: ArrayLike, s: int, *, periodic: bool = False, kind: str = "cubic",
             warp: ArrayLike | None = None) -> FloatArray:
    """Resample a clip to ``s`` uniform normalised times, optionally through a time warp.

    Args:
        x: the clip, shape (T, D) (or (T,) for one channel).
        s: number of output samples (>= 2).
        periodic: cycle convention (see the module docstring).
        kind: ``"cubic"`` (Catmull-Rom) or ``"linear"`` interpolation.
        warp: optional clip times ``h(u_j)`` to read at each output sample ``u_j``
            (normalised, shape (s,)), e.g. from :func:`fpca_robot.fda.dtw.align`; without
            it the clip is read at ``u_j`` (linear time normalisation).

    Returns:
        the resampled clip, shape (s, D) (or (s,) for a 1-D input).
    """
    data = np.asarray(x, dtype=np.float64)
    flat = data.ndim == 1
    if flat:
        data = data[:, None]
    if data.ndim != 2:
        raise FitError(f"resample: clip has shape {data.shape}; expected (T, D)")
    if data.shape[0] < 2:
        raise FitError(f"resample: {data.shape[0]} frame(s); need at least 2")
    t_out = sample_times(s, periodic) if warp is None else np.asarray(warp, dtype=np.float64)
    if t_out.shape != (s,):
        raise FitError(f"resample: warp has shape {t_out.shape}; expected ({s},)")
    if kind not in ("cubic", "linear"):
        raise FitError(f"resample: kind {kind!r} is unknown; expected 'cubic' or 'linear'")
    out = _uniform(data, t_out, periodic, cubic=kind == "cubic")
    return out[:, 0] if flat else out
