"""Pose dimension reduction: PCA over all poses of all resampled clips (method eq. 1).

Stack the ``m * s`` poses (rows of ``D`` feature values), centre them, and keep the first
``d`` principal directions ``U = [u_1 ... u_d]`` (shape (D, d)); a clip ``M`` (s, D)
becomes ``(M - mean) U`` (s, d) and goes back as ``M' U^T + mean``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.errors import FitError

__all__ = ["PosePCA"]

FloatArray = NDArray[np.float64]


class PosePCA:
    """Principal components of poses, chosen by count or by energy fraction.

    Args:
        n_components: number of directions ``d`` to keep, or ``None`` to choose by
            ``energy``.
        energy: keep the smallest ``d`` whose cumulative energy fraction reaches this
            value, in (0, 1]; used only when ``n_components`` is ``None``.

    Attributes:
        mean_: mean pose, shape (D,).
        components_: ``U``, orthonormal columns, shape (D, d); the sign of each column
            makes its largest-magnitude entry positive (deterministic).
        eigenvalues_: variance along every direction, shape (min(N, D),), decreasing
            (population variance: sum of squares over ``N``).
        energy_ratio_: ``eigenvalues_ / eigenvalues_.sum()``, shape (min(N, D),).
        n_components_: ``d``.
        energy_: fraction of the pose energy held by the ``d`` kept directions.
    """

    def __init__(self, *, n_components: int | None = 15, energy: float | None = None) -> None:
        if n_components is None and energy is None:
            raise FitError("pose PCA needs a dimension count or an energy fraction")
        if n_components is not None and (isinstance(n_components, bool) or
                                         not isinstance(n_components, (int, np.integer))
                                         or n_components < 1):
            raise FitError(f"pose dims {n_components!r} is not an integer >= 1")
        if n_components is None and energy is not None and not 0.0 < energy <= 1.0:
            raise FitError(f"pose energy {energy!r} is outside (0, 1]")
        self.n_components = n_components
        self.energy = energy

    def fit(self, poses: ArrayLike) -> PosePCA:
        """Fit on stacked poses.

        Args:
            poses: one pose per row, shape (N, D).

        Returns:
            self.

        Raises:
            FitError: fewer than 2 poses, non-finite values, or more directions asked
                for than the data has.
        """
        x = np.asarray(poses, dtype=np.float64)
        if x.ndim != 2 or x.shape[0] < 2:
            raise FitError(f"pose PCA needs poses of shape (N >= 2, D); got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise FitError("pose PCA: poses contain NaN or infinity")
        n, dim = x.shape
        rank = min(n, dim)
        if self.n_components is not None and self.n_components > rank:
            raise FitError(f"pose dims {self.n_components} exceed the {rank} available "
                           f"({n} poses of {dim} feature dimensions)")
        self.mean_ = x.mean(axis=0)
        centred = x - self.mean_
        # The D x D scatter matrix is small (D ~ 60): its eigendecomposition is faster
        # than an SVD of the N x D data.
        scatter = centred.T @ centred / n
        evals, evecs = np.linalg.eigh(scatter)
        order = np.argsort(evals)[::-1][:rank]
        evals = np.clip(evals[order], 0.0, None)
        evecs = evecs[:, order]
        total = float(evals.sum())
        ratio = evals / total if total > 0 else np.zeros_like(evals)
        if self.n_components is not None:
            d = int(self.n_components)
        else:
            assert self.energy is not None
            cum = np.cumsum(ratio)
            d = int(min(np.searchsorted(cum, self.energy - 1e-12) + 1, rank))
        u = evecs[:, :d]
        flip = np.sign(u[np.argmax(np.abs(u), axis=0), np.arange(d)])
        flip[flip == 0] = 1.0
        self.components_ = np.ascontiguousarray(u * flip)
        self.eigenvalues_ = evals
        self.energy_ratio_ = ratio
        self.n_components_ = d
        self.energy_ = float(ratio[:d].sum())
        return self

    def transform(self, poses: ArrayLike) -> FloatArray:
        """Reduced coordinates ``(x - mean) U``: shape (..., D) -> (..., d)."""
        out: FloatArray = (np.asarray(poses, dtype=np.float64) - self.mean_) @ self.components_
        return out

    def inverse_transform(self, reduced: ArrayLike) -> FloatArray:
        """Poses ``y U^T + mean``: shape (..., d) -> (..., D)."""
        out: FloatArray = np.asarray(reduced, dtype=np.float64) @ self.components_.T + self.mean_
        return out

    def to_dict(self) -> dict[str, FloatArray]:
        """The fitted state as plain arrays (keys without a prefix)."""
        return {"mean": self.mean_, "components": self.components_,
                "eigenvalues": self.eigenvalues_}

    @classmethod
    def from_arrays(cls, mean: ArrayLike, components: ArrayLike,
                    eigenvalues: ArrayLike) -> PosePCA:
        """Rebuild a fitted PCA from :meth:`to_dict` arrays.

        Raises:
            FitError: the shapes disagree.
        """
        mu = np.asarray(mean, dtype=np.float64)
        u = np.asarray(components, dtype=np.float64)
        ev = np.asarray(eigenvalues, dtype=np.float64)
        if mu.ndim != 1 or u.ndim != 2 or u.shape[0] != mu.shape[0] or ev.ndim != 1 \
                or ev.shape[0] < u.shape[1]:
            raise FitError(f"pose PCA arrays disagree: mean {mu.shape}, components "
                           f"{u.shape}, eigenvalues {ev.shape}")
        pca = cls(n_components=int(u.shape[1]))
        pca.mean_, pca.components_, pca.eigenvalues_ = mu, u, ev
        total = float(ev.sum())
        pca.energy_ratio_ = ev / total if total > 0 else np.zeros_like(ev)
        pca.n_components_ = int(u.shape[1])
        pca.energy_ = float(pca.energy_ratio_[:u.shape[1]].sum())
        return pca
