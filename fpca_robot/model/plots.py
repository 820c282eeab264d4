"""Figures of a functional-PCA motion model, as PNG files (matplotlib, Agg).

The functions take plain arrays, not a model object, so they draw any FPCA result:

- :func:`plot_spectrum`: the eigenvalue spectrum as energy fractions with the cumulative
  energy and the ``beta`` line (the paper's Fig. 5);
- :func:`plot_eigenfunctions`: the mean curve and mean +- 2 sqrt(lambda_i) xi_i(t) of the
  first eigen-motions, per reduced dimension (Fig. 3);
- :func:`plot_coefficient_plane`: the clips in the plane of the first two coefficients,
  coloured by family, with a grid of sample points (Fig. 6).

Every PNG is written atomically (:func:`fpca_robot.fileio.atomic_path`); bad input raises
:class:`PlotError` before anything is written.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.errors import FpcaRobotError
from fpca_robot.fileio import atomic_path

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["PlotError", "plot_coefficient_plane", "plot_eigenfunctions", "plot_spectrum"]

FloatArray = NDArray[np.float64]
PathLike = str | os.PathLike[str]

_DPI = 110


class PlotError(FpcaRobotError, ValueError):
    """The arrays given to a plot function have the wrong shape or values."""


def _array(name: str, values: ArrayLike, ndim: int) -> FloatArray:
    """``values`` as a finite float array of ``ndim`` dimensions, else :class:`PlotError`."""
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise PlotError(f"{name}: not numeric ({exc})") from None
    if arr.ndim != ndim:
        raise PlotError(f"{name} has shape {arr.shape}, expected {ndim} dimensions")
    if not np.all(np.isfinite(arr)):
        raise PlotError(f"{name} contains NaN or infinity")
    return arr


def _save(fig: Figure, out_path: PathLike) -> Path:
    """Write ``fig`` as a PNG at ``out_path`` atomically; returns the path."""
    target = Path(out_path)
    with atomic_path(target) as tmp:
        fig.savefig(tmp, format="png", dpi=_DPI)
    return target


def _figure(width: float, height: float) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), layout="constrained")


def _energy(eigenvalues: FloatArray) -> FloatArray:
    """Energy fractions of non-negative eigenvalues (tiny negative round-off clipped)."""
    scale = float(np.max(np.abs(eigenvalues)))
    if np.any(eigenvalues < -1e-9 * max(scale, 1e-300)):
        bad = float(eigenvalues[np.argmin(eigenvalues)])
        raise PlotError(f"eigenvalues must be non-negative; got {bad:g}")
    lam = np.clip(eigenvalues, 0.0, None)
    total = float(lam.sum())
    if total <= 0:
        raise PlotError("eigenvalues sum to zero; there is no energy to plot")
    return lam / total


def plot_spectrum(eigenvalues: ArrayLike, out_path: PathLike, *, beta: float = 0.95,
                  max_components: int = 20, title: str = "Eigen-motion energy") -> Path:
    """Bar chart of the energy of each eigen-motion, its cumulative sum and the beta line.

    The number of components kept is the smallest ``m'`` whose cumulative energy exceeds
    ``beta`` (the paper's eq. 11); it is marked on the figure.

    Args:
        eigenvalues: FPCA eigenvalues, shape (m,), non-negative, not all zero.
        out_path: PNG file to write.
        beta: energy threshold in (0, 1].
        max_components: show at most this many components (>= 1).
        title: figure title.

    Returns:
        The path written.

    Raises:
        PlotError: for a bad shape, negative or non-finite values, or a bad ``beta``.
    """
    lam = _array("eigenvalues", eigenvalues, 1)
    if lam.size == 0:
        raise PlotError("eigenvalues is empty; expected at least one value")
    if not (np.isfinite(beta) and 0 < beta <= 1):
        raise PlotError(f"beta {beta!r}: expected a value in (0, 1]")
    if max_components < 1:
        raise PlotError(f"max_components {max_components}: expected >= 1")
    energy = _energy(lam)
    cumulative = np.cumsum(energy)
    kept = int(np.argmax(cumulative > beta - 1e-12)) + 1 if cumulative[-1] > beta - 1e-12 \
        else lam.size
    k = min(lam.size, max_components)
    idx = np.arange(1, k + 1)
    fig = _figure(7.0, 4.2)
    ax = fig.add_subplot()
    ax.bar(idx, 100 * energy[:k], color="tab:blue", label="energy of the eigen-motion")
    ax.plot(idx, 100 * cumulative[:k], "o-", color="tab:orange", label="cumulative energy")
    ax.axhline(100 * beta, color="tab:red", ls="--", lw=1, label=f"beta = {beta:g}")
    if kept <= k:
        ax.axvline(kept, color="gray", ls=":", lw=1)
        ax.annotate(f"m' = {kept} ({100 * cumulative[kept - 1]:.1f} %)",
                    (kept, 100 * cumulative[kept - 1]), textcoords="offset points",
                    xytext=(8, -16))
    for i in range(min(k, 5)):
        ax.annotate(f"{100 * energy[i]:.1f}", (idx[i], 100 * energy[i]), ha="center",
                    textcoords="offset points", xytext=(0, 3), fontsize=8)
    ax.set_xlabel("eigen-motion i")
    ax.set_ylabel("energy [%]")
    ax.set_xticks(idx)
    ax.set_ylim(0, 105)
    ax.set_title(title)
    ax.legend(loc="center right")
    ax.grid(alpha=0.3)
    return _save(fig, out_path)


def plot_eigenfunctions(t: ArrayLike, mean: ArrayLike, components: ArrayLike,
                        eigenvalues: ArrayLike, out_path: PathLike, *,
                        dims: Sequence[int] | None = None, n_components: int = 3,
                        dim_labels: Sequence[str] | None = None) -> Path:
    """Mean curve and mean +- 2 sqrt(lambda_i) xi_i(t) per eigen-motion and dimension.

    One row per eigen-motion, one column per chosen reduced dimension (Fig. 3).

    Args:
        t: sample times (normalised, e.g. [0, 1]), shape (S,), increasing.
        mean: mean curve at ``t``, shape (S, d).
        components: eigenfunctions at ``t``, shape (m, S, d).
        eigenvalues: FPCA eigenvalues, shape (r,) with r >= m, non-negative: the first m
            belong to ``components``; the energy fractions shown are relative to all r.
        out_path: PNG file to write.
        dims: which of the d dimensions to draw; default the first three.
        n_components: draw the first ``min(n_components, m)`` eigen-motions (>= 1).
        dim_labels: a label per dimension, length d (default ``dim 0``, ``dim 1``, ...).

    Returns:
        The path written.

    Raises:
        PlotError: for shapes that disagree, bad dims or non-finite values.
    """
    tt = _array("t", t, 1)
    mu = _array("mean", mean, 2)
    xi = _array("components", components, 3)
    lam = _array("eigenvalues", eigenvalues, 1)
    s, d = mu.shape
    if tt.size != s or s < 2:
        raise PlotError(f"t has {tt.size} samples and mean {s}; expected the same number, "
                        ">= 2")
    if np.any(np.diff(tt) <= 0):
        raise PlotError("t must be strictly increasing")
    if xi.shape[1:] != (s, d):
        raise PlotError(f"components have shape {xi.shape}, expected (m, {s}, {d}) to match "
                        f"mean {mu.shape}")
    if lam.size < xi.shape[0] or xi.shape[0] == 0:
        raise PlotError(f"{lam.size} eigenvalues for {xi.shape[0]} components; expected at "
                        "least one component and one eigenvalue each")
    energy = _energy(lam)
    chosen = list(range(min(d, 3))) if dims is None else [int(j) for j in dims]
    if not chosen or any(not 0 <= j < d for j in chosen):
        raise PlotError(f"dims {list(dims or [])}: expected indices in [0, {d - 1}]")
    if n_components < 1:
        raise PlotError(f"n_components {n_components}: expected >= 1")
    if dim_labels is not None and len(dim_labels) != d:
        raise PlotError(f"dim_labels has {len(dim_labels)} entries, expected {d}")
    labels = list(dim_labels) if dim_labels is not None else [f"dim {j}" for j in range(d)]
    rows = min(n_components, xi.shape[0])
    fig = _figure(3.2 * len(chosen) + 0.6, 2.4 * rows + 0.6)
    axes = np.asarray(fig.subplots(rows, len(chosen), sharex=True, squeeze=False))
    for i in range(rows):
        spread = 2.0 * np.sqrt(max(lam[i], 0.0)) * xi[i]
        for c, j in enumerate(chosen):
            ax = axes[i, c]
            ax.plot(tt, mu[:, j], color="black", lw=1.6, label="mean")
            ax.plot(tt, mu[:, j] + spread[:, j], color="tab:red", lw=1.2,
                    label="+2 sqrt(lambda) xi")
            ax.plot(tt, mu[:, j] - spread[:, j], color="tab:blue", lw=1.2,
                    label="-2 sqrt(lambda) xi")
            ax.grid(alpha=0.3)
            if i == 0:
                ax.set_title(labels[j])
            if c == 0:
                ax.set_ylabel(f"FPC {i + 1} ({100 * energy[i]:.1f} %)")
            if i == rows - 1:
                ax.set_xlabel("normalised time")
    handles, names = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside lower center", ncols=3, fontsize=8)
    fig.suptitle("Eigen-motions: mean +- 2 sqrt(lambda_i) xi_i(t)")
    return _save(fig, out_path)


def plot_coefficient_plane(scores: ArrayLike, labels: Sequence[str], grid: ArrayLike,
                           out_path: PathLike, *,
                           axis_labels: tuple[str, str] = ("alpha_1", "alpha_2"),
                           title: str = "Clips in the plane of the first two coefficients"
                           ) -> Path:
    """Scatter of the clips' first two coefficients, coloured by label, with sample points.

    Args:
        scores: coefficients of the clips on the first two eigen-motions, shape (N, 2).
        labels: a label (family) per clip, length N.
        grid: sample points in the same plane, shape (G, 2) (G may be 0); numbered on the
            figure in their order.
        out_path: PNG file to write.
        axis_labels: names of the two axes.
        title: figure title.

    Returns:
        The path written.

    Raises:
        PlotError: for bad shapes, a label count that differs from N, or non-finite values.
    """
    pts = _array("scores", scores, 2)
    if pts.shape[1:] != (2,) or pts.shape[0] == 0:
        raise PlotError(f"scores have shape {pts.shape}, expected (N, 2) with N >= 1")
    names = [str(x) for x in labels]
    if len(names) != pts.shape[0]:
        raise PlotError(f"{len(names)} labels for {pts.shape[0]} clips; expected one each")
    samples = _array("grid", np.reshape(grid, (-1, 2)) if np.size(grid) == 0 else grid, 2)
    if samples.shape[1:] != (2,):
        raise PlotError(f"grid has shape {samples.shape}, expected (G, 2)")
    fig = _figure(6.4, 5.4)
    ax = fig.add_subplot()
    order = list(dict.fromkeys(names))
    colours: Any = [f"C{i % 10}" for i in range(len(order))]
    for name, colour in zip(order, colours, strict=True):
        sel = np.array([n == name for n in names])
        ax.scatter(pts[sel, 0], pts[sel, 1], s=36, color=colour, label=name,
                   edgecolors="black", linewidths=0.4, zorder=3)
    if samples.shape[0]:
        ax.scatter(samples[:, 0], samples[:, 1], marker="x", s=40, color="black",
                   label="samples", zorder=4)
        for g, (x, y) in enumerate(samples):
            ax.annotate(str(g + 1), (x, y), textcoords="offset points", xytext=(4, 4),
                        fontsize=7)
    ax.axhline(0, color="gray", lw=0.6)
    ax.axvline(0, color="gray", lw=0.6)
    ax.set_xlabel(axis_labels[0])
    ax.set_ylabel(axis_labels[1])
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return _save(fig, out_path)
