"""Multi-dimensional dynamic time warping (DTW) of clips to a reference clip.

The optimal warping path between two feature sequences comes from dtaidistance's compiled
C routine ``dtw_cc.warping_path_ndim`` (reached through
``dtaidistance.dtw_ndim.warping_path(..., use_c=True)``): in dtaidistance 2.x the ndim
``warping_path``, ``distance_fast`` and ``distance_matrix_fast`` run in C, while
``warping_paths`` with ``use_c=False`` and ``distance`` (default ``use_c=False``) are pure
Python. numba is not a dependency of the project, and its compile time on first use (about
a second) would cost more than the whole fit; a plain numpy/Python implementation
(:func:`dtw_path_reference`) remains as the fallback where the C extension is missing and
as the test oracle.

The cost of a cell is the squared Euclidean distance between two poses; the DTW distance
is the square root of the summed cost along the path (dtaidistance's convention). A path
becomes a time warp ``h`` (reference time -> clip time) that is smooth and strictly
increasing rather than a staircase: the clip index is averaged per reference index, its
deviation from the identity is smoothed by a Gaussian (so the identity warp stays exact),
a running maximum keeps it non-decreasing, a small share of the identity is blended in
(strict monotonicity) and the ends are pinned. The Sakoe-Chiba window here means
``|i - j| <= window``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import gaussian_filter1d

from fpca_robot.errors import FitError
from fpca_robot.fda.resample import resample, sample_times

__all__ = ["Alignment", "align", "dtw_path", "dtw_path_reference", "medoid", "path_to_warp"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

try:  # pragma: no branch - the extension ships with dtaidistance wheels
    from dtaidistance import dtw as _dtw
    from dtaidistance import dtw_ndim as _dtw_ndim

    HAVE_C = bool(_dtw.try_import_c(verbose=False))
except ImportError:  # pragma: no cover
    HAVE_C = False


def _window_samples(window: float | None, n: int) -> int | None:
    """A Sakoe-Chiba half-width [samples] from a fraction of the sequence length."""
    if window is None:
        return None
    if not (np.isfinite(window) and 0.0 < window <= 1.0):
        raise FitError(f"DTW window {window!r} is not a fraction in (0, 1]")
    return max(1, int(np.ceil(window * n)))


def _check_pair(a: ArrayLike, b: ArrayLike) -> tuple[FloatArray, FloatArray]:
    x = np.ascontiguousarray(a, dtype=np.float64)
    y = np.ascontiguousarray(b, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    if y.ndim == 1:
        y = y[:, None]
    if x.ndim != 2 or y.ndim != 2 or x.shape[1] != y.shape[1] or min(len(x), len(y)) < 1:
        raise FitError(f"DTW needs two sequences (T, D) with the same D; got {x.shape} and "
                       f"{y.shape}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise FitError("DTW: sequences contain NaN or infinity")
    return x, y


def dtw_path(a: ArrayLike, b: ArrayLike, *, window: int | None = None,
             use_c: bool = True) -> tuple[IntArray, float]:
    """Optimal DTW warping path between two multi-dimensional sequences.

    Args:
        a: first sequence, shape (Ta, D).
        b: second sequence, shape (Tb, D).
        window: Sakoe-Chiba band half-width [samples]: ``|i - j| <= window`` (it must be at
            least ``|Ta - Tb|``); ``None`` for no band.
        use_c: use the compiled dtaidistance routine when available.

    Returns:
        ``(path, distance)``: index pairs ``(i, j)`` from ``(0, 0)`` to ``(Ta-1, Tb-1)``,
        shape (P, 2), and the DTW distance.
    """
    x, y = _check_pair(a, b)
    if window is not None and window < abs(len(x) - len(y)):
        raise FitError(f"DTW window {window} is narrower than the length difference "
                       f"{abs(len(x) - len(y))}")
    if use_c and HAVE_C:
        # dtaidistance's window w allows |i - j| <= w - 1.
        kwargs = {} if window is None else {"window": int(window) + 1}
        path, dist = _dtw_ndim.warping_path(x, y, use_c=True, include_distance=True, **kwargs)
        return np.asarray(path, dtype=np.int64).reshape(-1, 2), float(dist)
    return dtw_path_reference(x, y, window=window)


def dtw_path_reference(a: ArrayLike, b: ArrayLike, *,
                       window: int | None = None) -> tuple[IntArray, float]:
    """The same as :func:`dtw_path` in numpy and Python (fallback and test oracle)."""
    x, y = _check_pair(a, b)
    n, m = len(x), len(y)
    cost = np.sum((x[:, None, :] - y[None, :, :]) ** 2, axis=2)
    if window is not None:
        rows, cols = np.indices((n, m))
        cost = np.where(np.abs(rows - cols) <= window, cost, np.inf)
    acc = np.full((n + 1, m + 1), np.inf)
    acc[0, 0] = 0.0
    for i in range(1, n + 1):
        row, prev = acc[i], acc[i - 1]
        c = cost[i - 1]
        for j in range(1, m + 1):
            row[j] = c[j - 1] + min(prev[j - 1], prev[j], row[j - 1])
    i, j = n, m
    path = [(n - 1, m - 1)]
    while (i, j) != (1, 1):
        steps = ((acc[i - 1, j - 1], i - 1, j - 1), (acc[i - 1, j], i - 1, j),
                 (acc[i, j - 1], i, j - 1))
        _, i, j = min(steps, key=lambda s: s[0])
        path.append((i - 1, j - 1))
    return np.asarray(path[::-1], dtype=np.int64), float(np.sqrt(acc[n, m]))


def path_to_warp(path: ArrayLike, n_clip: int, n_ref: int, *, periodic: bool = False,
                 sigma: float | None = None, identity_share: float = 0.02) -> FloatArray:
    """Turn a warping path into a smooth, strictly increasing time warp.

    Args:
        path: index pairs ``(i, j)`` (clip sample ``i`` matches reference sample ``j``),
            shape (P, 2), covering every ``j`` in ``0 .. n_ref - 1``.
        n_clip: number of clip samples the path indexes.
        n_ref: number of reference samples.
        periodic: sample times follow the cycle convention of :mod:`fpca_robot.fda.resample`.
        sigma: Gaussian smoothing width [reference samples]; default ``n_ref / 50``
            (at least 1).
        identity_share: share of the identity warp blended in (> 0 makes ``h``
            strictly increasing).

    Returns:
        ``h(u_j)``: the clip's normalised time at each reference sample time ``u_j``,
        shape (n_ref,), with ``h(u_0) = 0`` and ``h(u_last) = u_last``.
    """
    p = np.asarray(path, dtype=np.int64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) == 0:
        raise FitError(f"warping path has shape {p.shape}; expected (P, 2)")
    counts = np.bincount(p[:, 1], minlength=n_ref).astype(np.float64)
    if counts.shape[0] != n_ref or np.any(counts == 0):
        raise FitError("warping path does not visit every reference sample")
    mean_i = np.bincount(p[:, 1], weights=p[:, 0].astype(np.float64), minlength=n_ref) / counts
    t_clip = sample_times(n_clip, periodic) if n_clip >= 2 else np.zeros(1)
    u = sample_times(n_ref, periodic)
    step = (t_clip[1] - t_clip[0]) if n_clip >= 2 else 0.0
    h = mean_i * step
    width = max(1.0, n_ref / 50.0) if sigma is None else float(sigma)
    if width > 0:
        # Smooth the deviation from the identity: the identity warp stays exact.
        h = u + gaussian_filter1d(h - u, width, mode="nearest")
        h = np.maximum.accumulate(h)
    h = (1.0 - identity_share) * h + identity_share * u
    # Pin the ends: h(u_0) = u_0 = 0 and h(u_last) = u_last, affinely (keeps monotonicity).
    span = h[-1] - h[0]
    if span <= 0:
        return u.copy()
    out: FloatArray = (h - h[0]) / span * u[-1]
    return out


@dataclass(frozen=True)
class Alignment:
    """The DTW alignment of one clip to the reference.

    Attributes:
        warp: ``h(u_j)``, the clip's normalised time at each of the ``s`` reference sample
            times, shape (s,).
        aligned: the clip resampled through the warp onto the reference time base,
            shape (s, D).
        distance: DTW distance between the linearly normalised clip and the reference.
    """

    warp: FloatArray
    aligned: FloatArray
    distance: float


def align(clip: ArrayLike, reference: ArrayLike, s: int, *, periodic: bool = False,
          window: float | None = None, use_c: bool = True,
          normalised: ArrayLike | None = None) -> Alignment:
    """Align one clip to a reference by DTW and resample it onto ``s`` reference times.

    Both sequences are first brought to ``s`` samples by linear time normalisation (so
    the DTW cost is the same for every clip), the optimal path is found, turned into a
    smooth monotone warp, and the original clip is resampled through the warp.

    Args:
        clip: features of the clip, shape (T, D).
        reference: the reference, already resampled to ``s`` samples, shape (s, D).
        s: number of samples of the aligned clip.
        periodic: cycle convention (see :mod:`fpca_robot.fda.resample`).
        window: Sakoe-Chiba band half-width as a fraction of ``s``, or ``None``.
        use_c: use the compiled DTW.
        normalised: the clip already brought to ``s`` samples by time normalisation,
            shape (s, D), if the caller has it.

    Returns:
        the :class:`Alignment`.
    """
    x = np.asarray(clip, dtype=np.float64)
    ref = np.asarray(reference, dtype=np.float64)
    if ref.shape != (s, x.shape[1] if x.ndim == 2 else -1):
        raise FitError(f"DTW reference has shape {ref.shape}; expected ({s}, D) with the "
                       f"clip's D")
    linear = resample(x, s, periodic=periodic) if normalised is None else \
        np.asarray(normalised, dtype=np.float64)
    if linear.shape != ref.shape:
        raise FitError(f"normalised clip has shape {linear.shape}; expected {ref.shape}")
    path, dist = dtw_path(linear, ref, window=_window_samples(window, s), use_c=use_c)
    warp = path_to_warp(path, s, s, periodic=periodic)
    return Alignment(warp=warp, aligned=resample(x, s, periodic=periodic, warp=warp),
                     distance=dist)


def medoid(clips: Sequence[ArrayLike]) -> int:
    """Index of the medoid clip: least summed Euclidean distance to the others.

    Args:
        clips: clips resampled to the same shape (s, D) each.

    Returns:
        the index of the medoid.
    """
    if len(clips) == 0:
        raise FitError("medoid of an empty set of clips")
    flat = np.stack([np.asarray(c, dtype=np.float64).ravel() for c in clips])
    sq = np.sum(flat ** 2, axis=1)
    dist = sq[:, None] + sq[None, :] - 2.0 * flat @ flat.T
    return int(np.argmin(np.sum(np.sqrt(np.clip(dist, 0.0, None)), axis=1)))
