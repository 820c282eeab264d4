"""Singular triplets of a data matrix for functional PCA (:mod:`fpca_robot.fda.fpca`).

:func:`principal_axes` takes the fast route, the symmetric eigenproblem of the smaller
cross product, when it is accurate to ``1e-9`` and an SVD (:func:`thin_svd`) otherwise.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["principal_axes", "thin_svd"]

FloatArray = NDArray[np.float64]

_EPS = float(np.finfo(np.float64).eps)
_RESOLVED = 1e-6  # eigenvalue / largest above which the cross-product route is accurate


def thin_svd(y: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Thin SVD ``y = U diag(s) V^T`` of a wide or tall matrix, shape (n, p).

    A wide matrix (few curves, many coefficients) is first reduced by a QR of its
    transpose, ``y^T = Q R``, so that the SVD runs on the small square ``R^T``.
    """
    n, p = y.shape
    if n >= p:
        u, s, vt = np.linalg.svd(y, full_matrices=False)
        return u, s, vt
    q, r = np.linalg.qr(y.T)
    u, s, vt_small = np.linalg.svd(r.T)
    return u, s, vt_small @ q.T


def principal_axes(y: FloatArray, scale: float,
                    n_zero: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Nonzero singular triplets of ``y`` (shape (n, p)): ``(scores, s, V^T)``, s descending.

    ``scores = U diag(s)``. The fast route is the symmetric eigenproblem of the smaller
    cross product (``y y^T`` or ``y^T y``). Its eigenvalues carry an absolute error of
    about ``eps s_1^2``, so it is taken only when every eigenvalue is either resolved
    (above ``1e-6 s_1^2``: relative error below ``1e-9``) or a rounding-level zero, with
    no more zeros than the structure implies (``n_zero``: 1 after centring ``n <= p``
    curves). Otherwise the SVD decides, singular values below ``max(n, p) eps scale``
    counting as zeros (``scale`` bounds the norm of the data before centring).
    """
    n, p = y.shape
    wide = n <= p
    vals, vecs = np.linalg.eigh(y @ y.T if wide else y.T @ y)
    vals, vecs = vals[::-1], vecs[:, ::-1]
    top = float(vals[0])
    sv_zero = max(n, p) * _EPS * max(scale, 0.0)
    if top > sv_zero ** 2:
        resolved = vals > _RESOLVED * top
        zero = np.abs(vals) <= 100.0 * max(n, p) * _EPS * top
        if np.all(resolved | zero) and np.count_nonzero(zero) <= (n_zero if wide else 0):
            r = int(np.count_nonzero(resolved))
            sing = np.sqrt(vals[:r])
            if wide:
                return vecs[:, :r] * sing, sing, (vecs[:, :r].T @ y) / sing[:, None]
            return y @ vecs[:, :r], sing, np.ascontiguousarray(vecs[:, :r].T)
    left, sing, vt = thin_svd(y)
    rank = int(np.count_nonzero(sing > max(n, p) * _EPS * max(float(sing[0]), scale)))
    return left[:, :rank] * sing[:rank], sing[:rank], vt[:rank]
