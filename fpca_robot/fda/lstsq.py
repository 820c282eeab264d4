"""The least-squares solve of a basis fit (:meth:`fpca_robot.fda.basis.Basis.fit`).

Kept apart from the bases: it works on the design matrix alone.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from fpca_robot.errors import FitError

__all__ = ["solve_coefficients"]

FloatArray = NDArray[np.float64]


def solve_coefficients(phi: FloatArray, values: FloatArray, smoothing: float,
                       penalty: FloatArray | None) -> FloatArray:
    """Penalized least-squares coefficients ``(Phi^T Phi + lambda R)^-1 Phi^T x``.

    Without smoothing the problem is solved through a QR of ``Phi`` (no squared
    condition number); all curves share one factorisation.

    Args:
        phi: the design matrix at the sample times, shape (S, K).
        values: checked samples, shape (S,), (S, d) or (N, S, d).
        smoothing: ``lambda >= 0``, weight of the roughness penalty.
        penalty: the roughness matrix ``R`` (K, K); needed when ``smoothing > 0``.

    Returns:
        coefficients, shape (K,), (d, K) or (N, d, K) for the three input shapes.

    Raises:
        FitError: samples that do not determine the coefficients.
    """
    n_s, k = phi.shape
    # Samples on the last axis group: (S, M) with M = N * d.
    if values.ndim == 1:
        rhs = values[:, None]
    elif values.ndim == 2:
        rhs = values
    else:
        rhs = values.transpose(1, 0, 2).reshape(n_s, -1)
    if smoothing == 0.0:
        q, r = np.linalg.qr(phi)
        sv = np.linalg.svd(r, compute_uv=False)
        rank = int(np.count_nonzero(sv > sv[0] * n_s * np.finfo(np.float64).eps))
        if rank < k:
            raise FitError(f"the {n_s} sample times determine only {rank} of {k} basis "
                           "coefficients (repeated times?); use distinct times or "
                           "fewer basis functions")
        coef = scipy.linalg.solve_triangular(r, q.T @ rhs, check_finite=False)
    else:
        assert penalty is not None
        normal = phi.T @ phi + smoothing * penalty
        try:
            coef = scipy.linalg.solve(normal, phi.T @ rhs, assume_a="pos")
        except (np.linalg.LinAlgError, scipy.linalg.LinAlgError) as exc:
            raise FitError(f"penalized normal equations are singular ({exc}); use "
                           "distinct sample times or fewer basis functions") from exc
    if values.ndim == 1:
        return np.ascontiguousarray(coef[:, 0])
    if values.ndim == 2:
        return np.ascontiguousarray(coef.T)
    n, d = values.shape[0], values.shape[2]
    return np.ascontiguousarray(coef.reshape(k, n, d).transpose(1, 2, 0))
