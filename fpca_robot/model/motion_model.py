"""The motion model: example clips -> aligned, reduced, functional, principal components.

:meth:`MotionModel.fit` runs the method's pipeline (``../shared/design/method.md``):
features (:mod:`fpca_robot.model.features`), DTW alignment to the medoid clip
(:mod:`fpca_robot.fda.dtw`), resampling to ``s`` frames (:mod:`fpca_robot.fda.resample`),
pose PCA (:mod:`fpca_robot.fda.posepca`), a basis fit per reduced dimension
(:mod:`fpca_robot.fda.basis`) and multivariate functional PCA (:mod:`fpca_robot.fda.fpca`).
The fitted model holds only arrays, so it saves to an ``.npz`` without pickles
(:func:`fpca_robot.model.motion_file.save_model`; the file module knows the model, the
model not the file) and synthesizes without the clips (:mod:`fpca_robot.model.synthesis`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.errors import FitError
from fpca_robot.fda.basis import Basis
from fpca_robot.fda.pipeline import FittedCurves, check_samples, fit_curves, make_basis
from fpca_robot.fda.posepca import PosePCA
from fpca_robot.fda.resample import resample
from fpca_robot.fda.threads import blas_single_thread
from fpca_robot.model.features import ClipFeatures, FeatureSpec, up_forward_axes
from fpca_robot.model.options import MotionFitOptions
from fpca_robot.motion.motion import Motion

__all__ = ["MotionModel", "check_motions"]

FloatArray = NDArray[np.float64]


def check_motions(motions: Sequence[Motion], n_basis: int) -> None:
    """Validate a training set; every message names the offending clip.

    Raises:
        FitError: an empty list, an object that is not a :class:`Motion`, non-finite
            values, a clip of another skeleton than the first, or a clip with fewer frames
            than basis functions.
    """
    if len(motions) == 0:
        raise FitError("no clips to fit: the list of motions is empty")
    first = None
    for k, m in enumerate(motions):
        if not isinstance(m, Motion):
            raise FitError(f"clip {k}: a {type(m).__name__}, expected a Motion")
        for label, arr in (("rotations", m.rotations), ("translations", m.translations)):
            bad = ~np.isfinite(arr).reshape(arr.shape[0], -1).all(axis=1)
            if bad.any():
                raise FitError(f"{m.name}: {label} contain NaN or infinity at frame "
                               f"{int(np.argmax(bad))}")
        if first is None:
            first = m
        elif not m.skeleton.same_topology(first.skeleton):
            ours, theirs = set(first.skeleton.names), set(m.skeleton.names)
            diff = sorted(theirs ^ ours)[:4]
            raise FitError(f"{m.name}: another skeleton than {first.name}'s "
                           f"({m.skeleton.n_joints} joints vs {first.skeleton.n_joints}; "
                           f"joints not in both: {diff or 'same names, other parents'})")
        if m.n_frames < n_basis:
            raise FitError(f"{m.name}: {m.n_frames} frames, fewer than the {n_basis} basis "
                           "functions; use a longer clip or a smaller --n-basis")


@dataclass(eq=False)
class MotionModel(FittedCurves):
    """A fitted functional-PCA model of a family of motions.

    Attributes:
        spec: how motions become features (skeleton, feature joints, references).
        basis: the function basis on normalised time [0, 1].
        periodic: clips are cycles (Fourier basis): time 1 wraps to 0.
        n_samples: ``s``, samples per aligned clip.
        pose: the pose PCA (``U`` (D, d), mean pose, eigenvalues).
        mean_coef: basis coefficients of the mean curve in reduced space, shape (d, K).
        components_coef: eigenfunction coefficients, shape (m, d, K).
        eigenvalues: every nonzero FPCA eigenvalue, descending, shape (r,).
        scores: coefficients of the training clips, shape (N, m).
        reference: the DTW reference features on the ``s`` sample times, shape (s, D).
        reference_index: index of the reference clip.
        clip_names: names of the training clips, shape (N,).
        clip_frames: frames per clip, shape (N,).
        durations: clip durations [s], shape (N,): frames / fps for cycles (one period),
            (frames - 1) / fps from the first to the last frame otherwise.
        fps: clip frame rates [1/s], shape (N,).
        speeds: mean forward speed of each clip [skeleton units / s], shape (N,).
        root_profiles: per clip, the pelvis path minus its mean forward travel, on the
            ``s`` aligned sample times [skeleton units], shape (N, s, 3) (forward residual,
            up absolute, lateral in the heading-free frame).
        options: the fit options (DTW and its band, smoothing, beta, cycles).
    """

    spec: FeatureSpec
    basis: Basis
    periodic: bool
    n_samples: int
    pose: PosePCA
    mean_coef: FloatArray
    components_coef: FloatArray
    eigenvalues: FloatArray
    scores: FloatArray
    reference: FloatArray
    reference_index: int
    clip_names: list[str]
    clip_frames: NDArray[np.int64]
    durations: FloatArray
    fps: FloatArray
    speeds: FloatArray
    root_profiles: FloatArray
    options: MotionFitOptions = field(default_factory=MotionFitOptions)

    # -- fitting ------------------------------------------------------------------------

    @classmethod
    def fit(cls, motions: Sequence[Motion], *, basis: str = "fourier", n_basis: int = 21,
            n_samples: int = 100, pose_dims: int | None = 15, pose_energy: float | None = None,
            beta: float = 0.95, n_components: int | None = None, dtw: bool = True,
            dtw_window: float | None = None, smoothing: float = 0.0,
            cycles: bool = False) -> MotionModel:
        """Fit the model on example motions of one skeleton.

        Args:
            motions: the example clips (or long clips, with ``cycles=True``).
            basis: ``"fourier"`` (periodic clips: cycles) or ``"bspline"``.
            n_basis: number of basis functions ``K`` (odd for Fourier).
            n_samples: ``s``, samples per clip after alignment.
            pose_dims: pose PCA dimension ``d``; ignored when ``pose_energy`` is given.
            pose_energy: keep the fewest pose dims holding this energy fraction.
            beta: FPCA energy fraction choosing the number of components (eq. 11).
            n_components: a fixed number of components instead of ``beta``.
            dtw: align the clips to the medoid by DTW (else linear time normalisation).
            dtw_window: Sakoe-Chiba band half-width as a fraction of ``s``, or ``None``.
            smoothing: roughness-penalty weight of the basis fits.
            cycles: cut every clip into gait cycles
            (:func:`fpca_robot.motion.cycles.extract_cycles`)
                and fit on the cycles.

        Raises:
            FitError: bad input (see :func:`check_motions`), bad options, or too few clips.
        """
        options = MotionFitOptions(dtw=dtw, dtw_window=dtw_window, smoothing=smoothing,
                                   beta=beta, cycles=cycles)
        with blas_single_thread():
            return cls._fit(motions, options, basis=basis, n_basis=n_basis,
                            n_samples=n_samples, pose_dims=pose_dims,
                            pose_energy=pose_energy, n_components=n_components)

    @classmethod
    def _fit(cls, motions: Sequence[Motion], options: MotionFitOptions, *, basis: str,
             n_basis: int, n_samples: int, pose_dims: int | None,
             pose_energy: float | None, n_components: int | None) -> MotionModel:
        proto = make_basis(basis, n_basis)
        s = check_samples(n_samples, n_basis)
        try:
            clips = list(motions)
        except TypeError:
            raise FitError(f"motions {motions!r}: expected a sequence of Motion clips"
                           ) from None
        check_motions(clips, n_basis)
        if options.cycles:
            clips = _cut_cycles(clips, n_basis)
        if len(clips) < 2:
            raise FitError(f"{len(clips)} clip(s) to fit; the model needs at least 2")
        spec, feats = FeatureSpec.fit_transform(clips)
        periodic = basis == "fourier"
        fit = fit_curves([f.features for f in feats], proto, s, options, periodic=periodic,
                         pose=PosePCA(n_components=None if pose_energy is not None
                                      else pose_dims, energy=pose_energy),
                         n_components=n_components)
        assert fit.pose is not None
        speeds, profiles = _root_profiles(feats, fit.warps, periodic, spec.skeleton.up_axis)
        return cls(
            spec=spec, basis=proto, periodic=periodic, n_samples=s, pose=fit.pose,
            mean_coef=fit.fpca.mean_coef_, components_coef=fit.fpca.components_coef_,
            eigenvalues=fit.fpca.eigenvalues_, scores=fit.fpca.scores_,
            reference=fit.space.reference, reference_index=fit.reference_index,
            clip_names=[f.name for f in feats],
            clip_frames=np.asarray([f.features.shape[0] for f in feats], dtype=np.int64),
            durations=np.asarray([(f.features.shape[0] - (0 if periodic else 1)) / f.fps
                                  for f in feats]),
            fps=np.asarray([f.fps for f in feats]), speeds=speeds, root_profiles=profiles,
            options=options)

    # -- properties ---------------------------------------------------------------------

    @property
    def pose_dims(self) -> int:
        """Reduced pose dimension ``d``."""
        return int(self.pose.n_components_)

    def pose_map(self) -> tuple[FloatArray, FloatArray]:
        """The pose PCA's mean (D,) and directions ``U`` (D, d)."""
        return self.pose.mean_, self.pose.components_

    # -- projection ---------------------------------------------------------------------

    def align_features(self, features: ArrayLike) -> FloatArray:
        """Align a clip's features to the model's reference and resample them, (s, D)."""
        return self.curve_space.align(features)

    def project(self, motion: Motion) -> tuple[FloatArray, FloatArray]:
        """Coefficients of a new clip on the eigen-motions.

        Args:
            motion: a clip of the model's skeleton.

        Returns:
            ``(scores (m,), aligned features (s, D))``.
        """
        check_motions([motion], self.basis.n_basis)
        aligned = self.align_features(self.spec.transform(motion).features)
        return self.project_aligned(aligned), aligned

    def project_aligned(self, aligned: ArrayLike) -> FloatArray:
        """Scores (m,) of aligned, resampled features (s, D)."""
        return self.curve_space.project_aligned(aligned)

    def reconstruct(self, scores: ArrayLike, t: ArrayLike | None = None) -> FloatArray:
        """Features (S, D) of the curve ``mean + sum_i scores_i xi_i`` at times ``t``.

        ``scores`` may be shorter than ``m`` (the rest are 0); ``t`` defaults to the
        model's sample times.

        Raises:
            SynthesisError: more than ``m`` scores, or non-finite ones.
        """
        ef = self.eigenfunctions
        return self.pose.inverse_transform(ef.curve(ef.full_scores(scores),
                                                    self.times if t is None else t))

    # -- reports ------------------------------------------------------------------------

    def info(self) -> dict[str, Any]:
        """A summary with stable keys (the ``info --json`` report)."""
        energy = self.energy
        return {
            "n_clips": len(self.clip_names),
            "n_frames_total": int(self.clip_frames.sum()),
            "pose_dims": self.pose_dims,
            "pose_energy": float(self.pose.energy_),
            "eigenvalues": [float(v) for v in self.eigenvalues],
            "energy": [float(v) for v in energy],
            "cumulative_energy": [float(v) for v in np.cumsum(energy)],
            "n_components": self.n_components,
            "basis": self.basis.kind,
            "n_basis": self.basis.n_basis,
            "n_samples": self.n_samples,
            "periodic": self.periodic,
            "dtw": self.options.dtw,
            "n_features": self.spec.n_features,
            "feature_joints": [self.spec.skeleton.names[j] for j in self.spec.joints],
            "reference_clip": self.clip_names[self.reference_index],
            "clips": list(self.clip_names),
            "durations_s": [float(d) for d in self.durations],
            "mean_speed_m_per_s": float(self.speeds.mean() * self.spec.skeleton.unit_m),
        }


def _cut_cycles(clips: list[Motion], n_basis: int) -> list[Motion]:
    """Gait cycles of every clip.

    Each runs from a touch-down up to, not including, the same foot's next one (the
    periodic convention of :mod:`fpca_robot.fda.resample`).
    """
    from fpca_robot.motion.cycles import extract_cycles

    out: list[Motion] = []
    for m in clips:
        cut = extract_cycles(m)
        if not cut:
            raise FitError(f"{m.name}: no complete gait cycle found")
        out.extend(cut)
    short = [c for c in out if c.n_frames < n_basis]
    if short:
        raise FitError(f"{short[0].name}: cycle of {short[0].n_frames} frames, fewer than the "
                       f"{n_basis} basis functions; use a smaller --n-basis")
    return out


def _root_profiles(feats: list[ClipFeatures], warps: FloatArray, periodic: bool,
                   up_axis: str) -> tuple[FloatArray, FloatArray]:
    """Per clip: mean forward speed [units/s] and the aligned root residual (s, 3)."""
    up, fwd, left = up_forward_axes(up_axis)
    speeds, profiles = [], []
    for f, warp in zip(feats, warps, strict=True):
        root = f.root
        t = root.shape[0]
        # Travel over the clip's normalised duration (a cycle's period includes the step
        # from its last frame to the next cycle's first).
        travel = (root[-1, fwd] - root[0, fwd]) * (t / (t - 1) if periodic else 1.0)
        frac = np.arange(t) / (t if periodic else t - 1)
        resid = np.stack([root[:, fwd] - travel * frac, root[:, up], root[:, left]], axis=1)
        profiles.append(resample(resid, warp.shape[0], periodic=periodic, warp=warp))
        speeds.append(travel * f.fps / (t if periodic else t - 1))
    return np.asarray(speeds), np.stack(profiles)

