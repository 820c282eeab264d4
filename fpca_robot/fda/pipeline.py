"""The one curve-fitting pipeline of both motion models (method sections 2-3).

Curves ``x_n`` (T_n, D) of any length, human features or robot joint angles, are

1. resampled linearly to ``s`` normalised times (:mod:`fpca_robot.fda.resample`),
2. optionally aligned by DTW to the medoid of the resampled curves (:mod:`fpca_robot.fda.dtw`),
3. reduced by pose PCA to ``d`` dims, ``(x - mean) U`` (:mod:`fpca_robot.fda.posepca`;
   without it ``U`` is the identity and the mean zero),
4. fitted on a basis per reduced dimension (:mod:`fpca_robot.fda.basis`) and
5. analysed by multivariate functional PCA (:mod:`fpca_robot.fda.fpca`).

:func:`fit_curves` runs it (the human :class:`~fpca_robot.model.motion_model.MotionModel`
and the robot :class:`~fpca_robot.model.robot_model.RobotMotionModel` both call it);
:class:`CurveSpace` is the fitted, clip-free part that projects a new curve the same way.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.errors import FitError
from fpca_robot.fda.basis import Basis, BSplineBasis, FourierBasis
from fpca_robot.fda.checks import as_floats
from fpca_robot.fda.dtw import align, medoid
from fpca_robot.fda.fpca import FPCA, Eigenfunctions
from fpca_robot.fda.posepca import PosePCA
from fpca_robot.fda.resample import resample, sample_times

__all__ = ["CurveFit", "CurveOptions", "CurveSpace", "FittedCurves", "check_samples",
           "fit_curves", "make_basis"]

FloatArray = NDArray[np.float64]


def _is_bool(value: object) -> bool:
    return isinstance(value, (bool, np.bool_))


@dataclass(frozen=True)
class CurveOptions:
    """Options of the pipeline that a fitted model keeps (projection needs them).

    Attributes:
        dtw: align the curves to the medoid by DTW (else linear time normalisation).
        dtw_window: Sakoe-Chiba band half-width as a fraction of ``s`` in (0, 1], or
            ``None`` for no band.
        smoothing: roughness-penalty weight ``>= 0`` of the basis fits.
        beta: FPCA energy fraction in (0, 1] choosing the number of components (eq. 11).

    Subclasses (the models' options) may add yes/no fields (annotated ``bool``), which
    are checked the same way.

    Raises:
        FitError: a value of the wrong type or outside its range (named in the message).
    """

    dtw: bool = True
    dtw_window: float | None = None
    smoothing: float = 0.0
    beta: float = 0.95

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type == "bool":
                if not _is_bool(value):
                    raise FitError(f"option {f.name} {value!r}: expected True or False")
                object.__setattr__(self, f.name, bool(value))
        w = self.dtw_window
        if w is not None and (_is_bool(w) or not isinstance(w, (int, float, np.floating))
                              or not (np.isfinite(w) and 0.0 < w <= 1.0)):
            raise FitError(f"option dtw_window {w!r}: expected None or a fraction in (0, 1]")
        lam = self.smoothing
        if _is_bool(lam) or not isinstance(lam, (int, float, np.floating)) \
                or not (np.isfinite(lam) and lam >= 0.0):
            raise FitError(f"option smoothing {lam!r}: expected a finite number >= 0")
        b = self.beta
        if _is_bool(b) or not isinstance(b, (int, float, np.floating)) \
                or not 0.0 < b <= 1.0:
            raise FitError(f"option beta {b!r}: expected an energy fraction in (0, 1]")
        for name in ("dtw_window", "smoothing", "beta"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, float(value))


def make_basis(kind: str, n_basis: int) -> Basis:
    """The basis of a model on normalised time [0, 1] (Fourier: period 1).

    Raises:
        FitError: an unknown kind or an invalid size.
    """
    if kind == "fourier":
        return FourierBasis(n_basis, period=1.0, domain=(0.0, 1.0))
    if kind == "bspline":
        return BSplineBasis(n_basis, domain=(0.0, 1.0))
    raise FitError(f"basis {kind!r} is unknown; expected 'fourier' or 'bspline'")


def check_samples(n_samples: object, n_basis: int) -> int:
    """The sample count ``s`` of the resampled curves, checked against the basis size.

    Raises:
        FitError: not an integer, or fewer samples than basis functions.
    """
    if _is_bool(n_samples) or not isinstance(n_samples, (int, np.integer)) \
            or n_samples < n_basis:
        raise FitError(f"samples {n_samples!r}: expected an integer >= n_basis ({n_basis})")
    return int(n_samples)


@dataclass(frozen=True, eq=False)
class CurveSpace:
    """The fitted pipeline without its training curves: projects a new curve.

    Attributes:
        basis: the basis on normalised time [0, 1].
        periodic: the curves are cycles (time 1 wraps to 0).
        n_samples: ``s``, samples per resampled curve.
        reference: the DTW reference on the ``s`` sample times, shape (s, D).
        pose_mean: mean pose, shape (D,).
        pose_components: ``U``, orthonormal columns, shape (D, d).
        eigenfunctions: mean and eigenfunctions in reduced space (d dims).
        options: the fit options (DTW, band, smoothing).
    """

    basis: Basis
    periodic: bool
    n_samples: int
    reference: FloatArray
    pose_mean: FloatArray
    pose_components: FloatArray
    eigenfunctions: Eigenfunctions
    options: CurveOptions

    @property
    def times(self) -> FloatArray:
        """The ``s`` normalised sample times, shape (s,)."""
        return sample_times(self.n_samples, self.periodic)

    def warp(self, x: ArrayLike) -> FloatArray:
        """DTW warp (s,) of a curve (T, D) onto the reference (normalised clip times)."""
        return align(np.asarray(x, dtype=np.float64), self.reference, self.n_samples,
                     periodic=self.periodic, window=self.options.dtw_window).warp

    def align(self, x: ArrayLike) -> FloatArray:
        """A curve (T, D) aligned to the reference (or resampled), shape (s, D)."""
        arr = np.asarray(x, dtype=np.float64)
        if self.options.dtw:
            return align(arr, self.reference, self.n_samples, periodic=self.periodic,
                         window=self.options.dtw_window).aligned
        return resample(arr, self.n_samples, periodic=self.periodic)

    def reduce(self, poses: ArrayLike) -> FloatArray:
        """Reduced coordinates ``(x - mean) U``: shape (..., D) -> (..., d)."""
        out: FloatArray = (np.asarray(poses, dtype=np.float64) - self.pose_mean) \
            @ self.pose_components
        return out

    def project_aligned(self, aligned: ArrayLike) -> FloatArray:
        """Scores (m,) of an aligned, resampled curve (s, D).

        Raises:
            FitError: another shape, or values that are not finite numbers.
        """
        arr = as_floats(aligned, "aligned curve", FitError)
        want = (self.n_samples, self.pose_mean.shape[0])
        if arr.shape != want:
            raise FitError(f"aligned curve has shape {arr.shape}; expected {want} "
                           "(samples, dimensions of the model)")
        coef = self.basis.fit(self.times, self.reduce(arr), self.options.smoothing)
        return self.eigenfunctions.project(coef)

    def project(self, x: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Scores (m,) of a new curve (T, D) and the aligned curve (s, D)."""
        aligned = self.align(x)
        return self.project_aligned(aligned), aligned


class FittedCurves:
    """The views a fitted model shares, from the pipeline arrays it stores.

    A model class (a dataclass) mixes this in and has the attributes below, and
    :meth:`pose_map`.

    Attributes:
        basis: the basis on normalised time [0, 1].
        periodic: the curves are cycles.
        n_samples: ``s``, samples per resampled curve.
        reference: the DTW reference, shape (s, D).
        mean_coef: mean curve coefficients in reduced space, shape (d, K).
        components_coef: eigenfunction coefficients, shape (m, d, K).
        eigenvalues: every nonzero FPCA eigenvalue, descending, shape (r,).
        options: the fit options.
    """

    basis: Basis
    periodic: bool
    n_samples: int
    reference: FloatArray
    mean_coef: FloatArray
    components_coef: FloatArray
    eigenvalues: FloatArray
    options: CurveOptions

    def pose_map(self) -> tuple[FloatArray, FloatArray]:
        """The pose mean (D,) and directions ``U`` (D, d) of the model."""
        raise NotImplementedError

    @property
    def n_components(self) -> int:
        """Number ``m`` of kept eigen-motions."""
        return int(self.components_coef.shape[0])

    @property
    def energy(self) -> FloatArray:
        """Energy fraction of every FPCA eigenvalue, shape (r,)."""
        total = float(self.eigenvalues.sum())
        out: FloatArray = self.eigenvalues / total if total > 0 else self.eigenvalues * 0.0
        return out

    @property
    def times(self) -> FloatArray:
        """The ``s`` normalised sample times of the aligned curves, shape (s,)."""
        return sample_times(self.n_samples, self.periodic)

    @property
    def eigenfunctions(self) -> Eigenfunctions:
        """Mean and eigen-motions in reduced space (d dims)."""
        return Eigenfunctions(self.basis, self.mean_coef, self.components_coef)

    @property
    def curve_space(self) -> CurveSpace:
        """The fitted pipeline that projects new curves."""
        mean, comps = self.pose_map()
        return CurveSpace(basis=self.basis, periodic=self.periodic, n_samples=self.n_samples,
                          reference=self.reference, pose_mean=mean, pose_components=comps,
                          eigenfunctions=self.eigenfunctions, options=self.options)


@dataclass(frozen=True, eq=False)
class CurveFit:
    """What :func:`fit_curves` found.

    Attributes:
        space: the fitted pipeline (reference, pose map, eigenfunctions, options).
        aligned: the aligned training curves, shape (N, s, D).
        warps: normalised clip time of every aligned sample, shape (N, s).
        reference_index: index of the medoid (the DTW reference).
        pose: the fitted pose PCA, or ``None`` without one.
        pose_eigenvalues: pose PCA variances, shape (r,) (empty without pose PCA).
        fpca: the fitted functional PCA (eigenvalues, training scores).
    """

    space: CurveSpace
    aligned: FloatArray
    warps: FloatArray
    reference_index: int
    pose: PosePCA | None
    pose_eigenvalues: FloatArray
    fpca: FPCA


def fit_curves(curves: Sequence[FloatArray], basis: Basis, n_samples: int,
               options: CurveOptions, *, periodic: bool, pose: PosePCA | None,
               n_components: int | None = None) -> CurveFit:
    """Run the pipeline on curves of one kind (checked by the caller: finite, D equal).

    Args:
        curves: N curves, shape (T_n, D) each, T_n >= the basis size.
        basis: the basis on normalised time [0, 1].
        n_samples: ``s``, samples per resampled curve.
        options: DTW, band, smoothing and the FPCA energy fraction.
        periodic: the curves are cycles.
        pose: an unfitted pose PCA, or ``None`` to keep the D dimensions.
        n_components: a fixed number of FPCA components instead of ``options.beta``.

    Raises:
        FitError: from the steps (too few curves, more dims asked than the data has...).
    """
    s = int(n_samples)
    linear = np.stack([resample(x, s, periodic=periodic) for x in curves])
    ref_idx = medoid(list(linear))
    ref = linear[ref_idx]
    u = sample_times(s, periodic)
    if options.dtw:
        results = [align(x, ref, s, periodic=periodic, window=options.dtw_window,
                         normalised=lin) for x, lin in zip(curves, linear, strict=True)]
        aligned = np.stack([r.aligned for r in results])
        warps = np.stack([r.warp for r in results])
    else:
        aligned = linear
        warps = np.tile(u, (len(curves), 1))
    n, _, dim = aligned.shape
    if pose is None:
        mean, comps, eig = np.zeros(dim), np.eye(dim), np.zeros(0)
    else:
        pose.fit(aligned.reshape(n * s, dim))
        mean, comps, eig = pose.mean_, pose.components_, pose.eigenvalues_
    reduced = (aligned - mean) @ comps
    fpca = FPCA(n_components=n_components, beta=options.beta).fit(
        basis.fit(u, reduced, options.smoothing), basis)
    space = CurveSpace(basis=basis, periodic=periodic, n_samples=s, reference=ref,
                       pose_mean=mean, pose_components=comps,
                       eigenfunctions=fpca.eigenfunctions_, options=options)
    return CurveFit(space=space, aligned=aligned, warps=warps, reference_index=ref_idx,
                    pose=pose, pose_eigenvalues=eig, fpca=fpca)
