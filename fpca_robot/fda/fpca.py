"""Multivariate functional PCA of curves given by basis coefficients (method eq. 7-11).

``N`` curves of ``d`` dimensions each, ``x_n(t) = Phi(t) C_n^T`` with ``C_n`` of shape
(d, K), are analysed as one vector-valued sample (Ramsay & Silverman, *Functional Data
Analysis*, ch. 8): an eigenfunction ``xi(t)`` is ``d`` curves with stacked coefficients
``b`` (length ``d K``), and ``N^-1 C^T C W b = lambda b`` with ``W`` the block-diagonal Gram
matrix. With ``W = L L^T`` (Cholesky, one ``K x K`` block applied to every dimension)
the problem becomes the symmetric one of ``Y = C L``: its right singular vectors ``u``
give ``b = L^-T u`` and ``lambda = s^2 / N``. The singular triplets come from ``eigh`` of
the smaller cross product (``N x N`` at the paper's size) when that is accurate to
``1e-9``, and from an SVD of ``Y`` otherwise.

Signs: every eigenfunction's largest-magnitude coefficient is positive.

:class:`Eigenfunctions` is the fitted mean and eigenfunctions as coefficients, with the
maths every user of a fit needs (evaluation, reconstruction ``mean + sum_i a_i xi_i``,
projection of a curve's coefficients to scores); :class:`FPCA` and the motion models
call it rather than repeating the products.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.errors import FitError, SynthesisError
from fpca_robot.fda.basis import Basis
from fpca_robot.fda.checks import as_floats
from fpca_robot.fda.svd import principal_axes

__all__ = ["FPCA", "Eigenfunctions"]

FloatArray = NDArray[np.float64]


def _as_finite(x: ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(x, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        idx = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise FitError(f"{name} at index {idx} is {arr[idx]}; expected a finite number")
    return arr


@dataclass(frozen=True, eq=False)
class Eigenfunctions:
    """The mean curve and the eigenfunctions of a fit, as basis coefficients.

    A curve is ``x(t) = mean(t) + sum_i a_i xi_i(t)`` (eq. 12), ``d`` dimensions, with
    ``a`` the scores (shape (m,)).

    Attributes:
        basis: the basis of the coefficients (K functions).
        mean_coef: coefficients of the mean curve, shape (d, K).
        components_coef: coefficients of the eigenfunctions, shape (m, d, K).
    """

    basis: Basis
    mean_coef: FloatArray
    components_coef: FloatArray

    @property
    def n_components(self) -> int:
        """Number ``m`` of eigenfunctions."""
        return int(self.components_coef.shape[0])

    def full_scores(self, scores: ArrayLike) -> FloatArray:
        """Scores padded with zeros to length ``m``, shape (m,).

        Raises:
            SynthesisError: more than ``m`` scores, or non-finite ones.
        """
        a = as_floats(scores, "coefficients", SynthesisError,
                      expected="a vector of numbers").reshape(-1)
        m = self.n_components
        if a.shape[0] > m:
            raise SynthesisError(f"{a.shape[0]} coefficients given; the model has {m} "
                                 "eigen-motions")
        if not np.all(np.isfinite(a)):
            raise SynthesisError(f"coefficients {a.tolist()} contain NaN or infinity")
        out = np.zeros(m)
        out[:a.shape[0]] = a
        return out

    def mean(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """The mean curve (or a derivative) at times ``t`` (S,), shape (S, d)."""
        out: FloatArray = self.basis.evaluate(t, derivative) @ self.mean_coef.T
        return out

    def components(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """The eigenfunctions (or derivatives) at times ``t`` (S,), shape (m, S, d)."""
        phi = self.basis.evaluate(t, derivative)
        out: FloatArray = np.einsum("sk,mdk->msd", phi, self.components_coef)
        return out

    def mapped_components(self, t: ArrayLike, matrix: ArrayLike,
                          derivative: int = 0) -> FloatArray:
        """The eigenfunctions at times ``t`` mapped by ``x -> x A^T``, as rows.

        Args:
            t: times, shape (S,).
            matrix: ``A``, shape (J, d) (the pose directions of a model).
            derivative: order of the time derivative.

        Returns:
            shape (S * J, m): row ``s * J + j`` holds dimension ``j`` at ``t[s]`` of
            every mapped eigenfunction.
        """
        a = np.asarray(matrix, dtype=np.float64)
        m, k, j = self.n_components, self.basis.n_basis, a.shape[0]
        mapped = np.einsum("mdk,jd->kjm", self.components_coef, a)
        out: FloatArray = (self.basis.evaluate(t, derivative) @ mapped.reshape(k, j * m)
                           ).reshape(-1, m)
        return out

    def coefficients(self, scores: ArrayLike) -> FloatArray:
        """Coefficients of ``mean + sum_i scores_i xi_i``: (m,) -> (d, K), (N, m) -> (N, d, K)."""
        out: FloatArray = self.mean_coef + np.tensordot(np.asarray(scores, dtype=np.float64),
                                                        self.components_coef, axes=1)
        return out

    def curve(self, scores: ArrayLike, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """The curve of ``scores`` (shape (m,)) at times ``t`` (S,), shape (S, d)."""
        out: FloatArray = self.basis.evaluate(t, derivative) @ self.coefficients(scores).T
        return out

    def curve_per_time(self, scores: ArrayLike, t: ArrayLike) -> FloatArray:
        """The curve at times ``t`` (S,) with one score vector per time (S, m), shape (S, d)."""
        phi = self.basis.evaluate(t)
        comps = np.einsum("sk,mdk->smd", phi, self.components_coef)
        out: FloatArray = phi @ self.mean_coef.T + np.einsum(
            "sm,smd->sd", np.asarray(scores, dtype=np.float64), comps)
        return out

    def project(self, coef: ArrayLike) -> FloatArray:
        """Scores (L2 inner products with the eigenfunctions) of centred curves.

        Args:
            coef: coefficients, shape (d, K) or (N, d, K).

        Returns:
            scores, shape (m,) or (N, m).
        """
        c = np.asarray(coef, dtype=np.float64)
        single = c.ndim == 2
        c3 = c[None] if single else c
        n, d, k = c3.shape
        m = self.n_components
        weighted = ((c3 - self.mean_coef).reshape(n * d, k) @ self.basis.gram())
        scores: FloatArray = weighted.reshape(n, d * k) @ self.components_coef.reshape(
            m, d * k).T
        return scores[0] if single else scores


class FPCA:
    """Functional principal components of vector-valued curves, scikit-learn style.

    Args:
        n_components: number of eigenfunctions to keep, or ``None`` to choose it by
            ``beta``.
        beta: energy fraction; with ``n_components=None`` keep the smallest ``m`` whose
            cumulative energy exceeds it (eq. 11).
        centering: subtract the mean curve first (otherwise the mean is zero).
        regularization: weight ``lambda >= 0`` of the second-derivative roughness penalty
            of smoothed FPCA (Ramsay & Silverman sec. 9.3, as scikit-fda's
            ``L2Regularization``): the eigenfunctions maximise variance over
            ``||xi||^2 + lambda ||xi''||^2`` and are orthonormal in that inner product.
            With 0 they are L2-orthonormal.

    Attributes:
        basis_: the basis of the fitted coefficients.
        n_samples_: number of curves ``N``.
        n_dims_: number of dimensions ``d`` per curve.
        mean_coef_: coefficients of the mean curve, shape (d, K).
        components_coef_: coefficients of the eigenfunctions, shape (m, d, K).
        eigenvalues_: every nonzero eigenvalue ``lambda`` (descending), with the ``N^-1``
            covariance of eq. 9 (scikit-learn's ``explained_variance_`` divides by
            ``N - 1``), shape (r,).
        explained_energy_ratio_: ``eigenvalues_ / sum(eigenvalues_)``, shape (r,).
        cumulative_energy_: cumulative sum of the ratios, shape (r,).
        n_components_: the number ``m`` of kept eigenfunctions.
        scores_: coefficients of the training curves on the eigenfunctions, shape (N, m).
    """

    def __init__(self, *, n_components: int | None = None, beta: float = 0.95,
                 centering: bool = True, regularization: float = 0.0) -> None:
        self.n_components = n_components
        self.beta = beta
        self.centering = centering
        self.regularization = regularization

    def __repr__(self) -> str:
        return (f"FPCA(n_components={self.n_components!r}, beta={self.beta!r}, "
                f"centering={self.centering!r}, regularization={self.regularization!r})")

    def get_params(self) -> dict[str, Any]:
        """The constructor parameters, as scikit-learn's ``get_params``."""
        return {"n_components": self.n_components, "beta": self.beta,
                "centering": self.centering, "regularization": self.regularization}

    def _check_params(self) -> None:
        m = self.n_components
        if m is not None and (isinstance(m, bool) or not isinstance(m, (int, np.integer))
                              or m < 1):
            raise FitError(f"n_components {m!r} is not None or an integer >= 1")
        if not (isinstance(self.beta, (int, float)) and 0.0 < self.beta <= 1.0):
            raise FitError(f"beta {self.beta!r} is outside (0, 1]")
        lam = self.regularization
        if not (isinstance(lam, (int, float)) and np.isfinite(lam) and lam >= 0.0):
            raise FitError(f"regularization {lam!r} is not a finite number >= 0")

    def _check_coef(self, coef: ArrayLike, n_basis: int, n_dims: int | None) -> FloatArray:
        arr = np.asarray(coef, dtype=np.float64)
        if arr.ndim != 3:
            raise FitError(f"coefficients have shape {arr.shape}; expected (N, d, K) for N "
                           "curves of d dimensions on K basis functions")
        if arr.shape[2] != n_basis:
            raise FitError(f"coefficients have {arr.shape[2]} basis coefficients per "
                           f"dimension (shape {arr.shape}); the basis has {n_basis}")
        if n_dims is not None and arr.shape[1] != n_dims:
            raise FitError(f"coefficients have {arr.shape[1]} dimensions (shape "
                           f"{arr.shape}); the model was fitted on {n_dims}")
        return _as_finite(arr, "coefficient")

    def fit(self, coef: ArrayLike, basis: Basis) -> FPCA:
        """Fit mean, eigenvalues and eigenfunctions.

        Args:
            coef: basis coefficients of N curves with d dimensions, shape (N, d, K).
            basis: the basis of the coefficients (K functions).

        Returns:
            ``self``.

        Raises:
            FitError: fewer than 2 curves, shapes that disagree with the basis, values
                that are not finite, curves without variation, or more components asked
                than the data have.
        """
        self._check_params()
        if not isinstance(basis, Basis):
            raise FitError(f"basis is a {type(basis).__name__}; expected a fpca_robot Basis")
        c = self._check_coef(coef, basis.n_basis, None)
        n, d, k = c.shape
        if n < 2:
            raise FitError(f"{n} curve(s) given; functional PCA needs at least 2")
        if d < 1:
            raise FitError(f"coefficients have shape {c.shape}; expected d >= 1 dimensions")
        gram = basis.gram()
        lam = float(self.regularization)
        mean = c.mean(axis=0) if self.centering else np.zeros((d, k))
        centred = (c - mean).reshape(n * d, k)
        metric = gram if lam == 0.0 else gram + lam * basis.penalty(2)
        diag = np.diag(metric)
        if np.count_nonzero(metric - np.diag(diag)) == 0:  # periodic Fourier: no coupling
            chol, chol_inv = np.diag(np.sqrt(diag)), np.diag(1.0 / np.sqrt(diag))
        else:
            chol = np.linalg.cholesky(metric)
            chol_inv = np.linalg.inv(chol)
        # Y = C W L^-T; without regularization W L^-T is L itself.
        right = chol if lam == 0.0 else gram @ chol_inv.T
        y = (centred @ right).reshape(n, d * k)
        # Rounding-level singular values (the one centring removes, or all of them for
        # identical curves) are zeros.
        scale = float(np.linalg.norm(c)) * float(np.linalg.norm(right))
        scores, sing, vt = principal_axes(y, scale, n_zero=int(bool(self.centering)))
        rank = sing.shape[0]
        if rank == 0:
            raise FitError(f"the {n} curves are identical (no variation to analyse)")
        eig = sing ** 2 / n
        comps = (vt.reshape(rank * d, k) @ chol_inv).reshape(rank, d * k)
        # Deterministic signs: each eigenfunction's largest-magnitude coefficient > 0.
        pivot = comps[np.arange(rank), np.argmax(np.abs(comps), axis=1)]
        sign = np.where(pivot < 0, -1.0, 1.0)
        comps *= sign[:, None]
        scores *= sign[None, :]
        ratio = eig / eig.sum()
        cum = np.cumsum(ratio)
        if self.n_components is None:
            m = min(int(np.searchsorted(cum, float(self.beta), side="right")) + 1, rank)
        else:
            m = int(self.n_components)
            if m > rank:
                raise FitError(f"n_components {m} exceeds the {rank} nonzero eigenvalue(s) "
                               f"of {n} curves; ask for at most {rank}")
        self.basis_ = basis
        self.n_samples_ = n
        self.n_dims_ = d
        self.mean_coef_: FloatArray = mean
        self.components_coef_: FloatArray = comps[:m].reshape(m, d, k)
        self.eigenvalues_: FloatArray = eig
        self.explained_energy_ratio_: FloatArray = ratio
        self.cumulative_energy_: FloatArray = cum
        self.n_components_ = m
        self.scores_: FloatArray = np.ascontiguousarray(scores[:, :m])
        self.eigenfunctions_ = Eigenfunctions(basis, mean, self.components_coef_)
        return self

    def fit_transform(self, coef: ArrayLike, basis: Basis) -> FloatArray:
        """Fit and return the training scores, shape (N, m)."""
        return self.fit(coef, basis).scores_

    def fit_samples(self, t: ArrayLike, x: ArrayLike, basis: Basis,
                    smoothing: float = 0.0) -> FPCA:
        """Fit sampled curves: least-squares basis fit (:meth:`Basis.fit`), then :meth:`fit`.

        Args:
            t: sample times in the basis domain, shape (S,).
            x: N curves of d dimensions sampled at ``t``, shape (N, S, d).
            basis: the basis to represent the curves in.
            smoothing: roughness-penalty weight of the per-curve fit.
        """
        values = np.asarray(x, dtype=np.float64)
        if values.ndim != 3:
            raise FitError(f"samples have shape {values.shape}; expected (N, S, d)")
        return self.fit(basis.fit(t, values, smoothing=smoothing), basis)

    def _check_fitted(self) -> None:
        if not hasattr(self, "components_coef_"):
            raise FitError("this FPCA is not fitted yet; call fit() first")

    def transform(self, coef: ArrayLike) -> FloatArray:
        """Scores (L2 inner products with the eigenfunctions) of curves.

        Args:
            coef: coefficients in the fitted basis, shape (N, d, K) or (d, K).

        Returns:
            scores, shape (N, m) or (m,).
        """
        self._check_fitted()
        arr = np.asarray(coef, dtype=np.float64)
        single = arr.ndim == 2
        c = self._check_coef(arr[None] if single else arr, self.basis_.n_basis, self.n_dims_)
        scores = self.eigenfunctions_.project(c)
        return scores[0] if single else scores

    def inverse_transform(self, scores: ArrayLike) -> FloatArray:
        """Coefficients of the curves ``mean + sum_i scores_i xi_i`` (eq. 12).

        Args:
            scores: shape (N, m) or (m,).

        Returns:
            coefficients, shape (N, d, K) or (d, K).
        """
        self._check_fitted()
        s = _as_finite(scores, "score")
        m = self.n_components_
        if s.ndim not in (1, 2) or s.shape[-1] != m:
            raise FitError(f"scores have shape {s.shape}; expected (N, {m}) or ({m},)")
        return self.eigenfunctions_.coefficients(s)

    def evaluate_mean(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """The mean curve (or a derivative) at times ``t``, shape (S, d)."""
        self._check_fitted()
        return self.eigenfunctions_.mean(t, derivative)

    def evaluate_components(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """The kept eigenfunctions (or derivatives) at times ``t``, shape (m, S, d)."""
        self._check_fitted()
        return self.eigenfunctions_.components(t, derivative)
