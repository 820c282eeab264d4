"""An FPCA model of robot joint trajectories (retargeted clips on one joint list).

The same array pipeline as the human model (:mod:`fpca_robot.model.motion_model`), run on joint
angles [rad]: each trajectory (T_i, J) is resampled to ``s`` normalised times on [0, 1]
(:mod:`fpca_robot.fda.resample`), optionally aligned to the medoid by DTW
(:mod:`fpca_robot.fda.dtw`) and reduced by pose PCA (:mod:`fpca_robot.fda.posepca`), fitted on a
basis (Fourier for cycles) and analysed by functional PCA (:mod:`fpca_robot.fda.fpca`).

A synthesized joint curve is linear in the coefficients ``alpha`` (shape (m,)):

    q(tau) = pose_mean + (mean(tau) + sum_i alpha_i xi_i(tau)) U^T

with ``tau`` the normalised time, ``xi_i`` the eigenfunctions in reduced space (d dims) and
``U`` (J, d) the pose directions (the identity without pose PCA). :meth:`linear_map` gives
the offset and the per-coefficient curves of that affine map, or of its time derivative;
a motion of duration ``D`` [s] has joint velocity ``dq/dt = (dq/dtau) / D``. Because the
eigenfunctions are L2-orthonormal and ``U`` has orthonormal columns,
``||alpha - beta||`` is the L2 distance [rad] between the two joint curves over
normalised time.

The model file is an ``.npz`` of plain arrays (format ``"fpca-robot-robot-model"``), read
with ``allow_pickle=False``; see :mod:`fpca_robot.model.robot_file`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.errors import FitError, SynthesisError
from fpca_robot.fda.basis import Basis
from fpca_robot.fda.checks import as_floats, positive_number
from fpca_robot.fda.pipeline import FittedCurves, check_samples, fit_curves, make_basis
from fpca_robot.fda.posepca import PosePCA
from fpca_robot.model.options import RobotFitOptions
from fpca_robot.robot.trajectory import Trajectory

__all__ = ["RobotMotionModel", "clip_duration"]

_MAX_FRAMES = 1_000_000  # most frames one synthesis makes (as model.synthesis)

FloatArray = NDArray[np.float64]


def clip_duration(n_frames: int, fps: float, periodic: bool) -> float:
    """Duration [s] of a clip of ``n_frames`` at ``fps``.

    A cycle (periodic) lasts ``T / fps``: the frame after its last one is its first
    again. A clip with a start and an end lasts ``(T - 1) / fps``.
    """
    return (n_frames if periodic else n_frames - 1) / float(fps)


def _check_clips(clips: Sequence[ArrayLike], joint_names: Sequence[str],
                 durations: ArrayLike, names: Sequence[str], n_basis: int
                 ) -> tuple[list[FloatArray], FloatArray]:
    j = len(joint_names)
    if len(set(joint_names)) != j or j == 0:
        raise FitError(f"joint names {list(joint_names)} are empty or repeat a name")
    if len(clips) < 2:
        raise FitError(f"{len(clips)} trajectory(ies) to fit; the model needs at least 2")
    dur = as_floats(durations, "durations", FitError,
                    expected="one positive number per trajectory").reshape(-1)
    if dur.shape != (len(clips),) or not np.all(np.isfinite(dur) & (dur > 0)):
        raise FitError(f"durations {dur.tolist()} [s]: expected {len(clips)} positive "
                       "numbers, one per trajectory")
    out = []
    for name, clip in zip(names, clips, strict=True):
        q = as_floats(clip, f"{name}: joint angles", FitError, expected=f"(T, {j}) numbers")
        if q.ndim != 2 or q.shape[1] != j:
            raise FitError(f"{name}: joint angles have shape {q.shape}; expected (T, {j}) "
                           f"for joints {list(joint_names)}")
        if q.shape[0] < max(n_basis, 4):
            raise FitError(f"{name}: {q.shape[0]} frames, fewer than the {max(n_basis, 4)} "
                           "needed (basis functions); use a longer clip or a smaller "
                           "--n-basis")
        if not np.all(np.isfinite(q)):
            row = int(np.argmax(~np.isfinite(q).all(axis=1)))
            raise FitError(f"{name}: joint angles contain NaN or infinity at frame {row}")
        out.append(q)
    return out, dur


@dataclass(eq=False)
class RobotMotionModel(FittedCurves):
    """A fitted functional-PCA model of robot joint trajectories.

    Attributes:
        joint_names: robot joint of each curve dimension, shape (J,).
        basis: the function basis on normalised time [0, 1].
        periodic: the clips are cycles (Fourier basis): time 1 wraps to 0.
        n_samples: ``s``, samples per resampled clip.
        pose_mean: mean pose [rad], shape (J,) (zeros without pose PCA).
        pose_components: ``U``, orthonormal columns, shape (J, d) (identity without pose
            PCA).
        pose_eigenvalues: pose PCA variances [rad^2], shape (r,) (empty without it).
        mean_coef: basis coefficients of the mean curve in reduced space, shape (d, K).
        components_coef: eigenfunction coefficients, shape (m, d, K).
        eigenvalues: every nonzero FPCA eigenvalue [rad^2], descending, shape (r,).
        scores: coefficients of the training clips, shape (N, m).
        reference: the DTW reference on the ``s`` sample times [rad], shape (s, J).
        clip_names: names of the training clips, shape (N,).
        clip_frames: frames per clip, shape (N,).
        durations: clip durations [s], shape (N,).
        options: the fit options (DTW and its band, smoothing, beta, pose PCA).
    """

    joint_names: tuple[str, ...]
    basis: Basis
    periodic: bool
    n_samples: int
    pose_mean: FloatArray
    pose_components: FloatArray
    pose_eigenvalues: FloatArray
    mean_coef: FloatArray
    components_coef: FloatArray
    eigenvalues: FloatArray
    scores: FloatArray
    reference: FloatArray
    clip_names: tuple[str, ...]
    clip_frames: NDArray[np.int64]
    durations: FloatArray
    options: RobotFitOptions = field(default_factory=RobotFitOptions)

    # -- fitting ------------------------------------------------------------------------

    @classmethod
    def fit(cls, clips: Sequence[ArrayLike], joint_names: Sequence[str],
            durations: ArrayLike, *, names: Sequence[str] | None = None,
            basis: str = "fourier", n_basis: int = 15, n_samples: int = 100,
            pose_dims: int | None = None, pose_energy: float | None = None,
            beta: float = 0.95, n_components: int | None = None, dtw: bool = False,
            dtw_window: float | None = None, smoothing: float = 0.0) -> RobotMotionModel:
        """Fit the model on joint trajectories of one robot.

        Args:
            clips: joint angles [rad] of each clip, shape (T_i, J) each (cycles cut so
                that the frame after the last is the first again, for ``"fourier"``).
            joint_names: the J joint names, in column order.
            durations: duration [s] of each clip, shape (N,) (see :func:`clip_duration`).
            names: a name per clip (default ``clip_000``, ...).
            basis: ``"fourier"`` (periodic cycles) or ``"bspline"``.
            n_basis: number of basis functions ``K`` (odd for Fourier).
            n_samples: ``s``, samples per clip after resampling (>= ``n_basis``).
            pose_dims: pose PCA dimension ``d``, or ``None`` for no pose PCA (unless
                ``pose_energy`` is given).
            pose_energy: keep the fewest pose dims holding this energy fraction.
            beta: FPCA energy fraction choosing the number of components (eq. 11).
            n_components: a fixed number of components instead of ``beta``.
            dtw: align the clips to the medoid by DTW (else linear time normalisation).
            dtw_window: Sakoe-Chiba band half-width as a fraction of ``s``.
            smoothing: roughness-penalty weight of the basis fits.

        Raises:
            FitError: fewer than 2 clips, shapes that disagree with the joint list,
                non-finite values, clips shorter than the basis, or bad options.
        """
        use_pose = pose_dims is not None or pose_energy is not None
        options = RobotFitOptions(dtw=dtw, dtw_window=dtw_window, smoothing=smoothing,
                                  beta=beta, pose_pca=use_pose)
        proto = make_basis(basis, n_basis)
        periodic = basis == "fourier"
        s = check_samples(n_samples, n_basis)
        labels = list(names) if names is not None else [f"clip_{i:03d}" for i in
                                                          range(len(clips))]
        if len(labels) != len(clips):
            raise FitError(f"{len(labels)} names for {len(clips)} trajectories")
        qs, dur = _check_clips(clips, joint_names, durations, labels, n_basis)
        pose = PosePCA(n_components=None if pose_energy is not None else pose_dims,
                       energy=pose_energy) if use_pose else None
        fit = fit_curves(qs, proto, s, options, periodic=periodic, pose=pose,
                         n_components=n_components)
        space = fit.space
        return cls(
            joint_names=tuple(str(x) for x in joint_names), basis=proto, periodic=periodic,
            n_samples=s, pose_mean=space.pose_mean, pose_components=space.pose_components,
            pose_eigenvalues=fit.pose_eigenvalues, mean_coef=fit.fpca.mean_coef_,
            components_coef=fit.fpca.components_coef_, eigenvalues=fit.fpca.eigenvalues_,
            scores=fit.fpca.scores_, reference=space.reference, clip_names=tuple(labels),
            clip_frames=np.asarray([q.shape[0] for q in qs], dtype=np.int64), durations=dur,
            options=options)

    @classmethod
    def fit_trajectories(cls, trajectories: Sequence[Trajectory], *,
                         names: Sequence[str] | None = None, basis: str = "fourier",
                         **options: Any) -> RobotMotionModel:
        """Fit on :class:`~fpca_robot.robot.trajectory.Trajectory` objects (same joints, in order).

        Each trajectory's duration follows :func:`clip_duration` from its ``fps``; other
        keyword options are those of :meth:`fit`.

        Raises:
            FitError: the trajectories have different joint lists, or see :meth:`fit`.
        """
        if len(trajectories) == 0:
            raise FitError("no trajectories to fit")
        joints = trajectories[0].joint_names
        labels = list(names) if names is not None else [f"clip_{i:03d}" for i in
                                                          range(len(trajectories))]
        for label, tr in zip(labels, trajectories, strict=True):
            if tr.joint_names != joints:
                raise FitError(f"{label}: joints {list(tr.joint_names)} differ from the first "
                               f"trajectory's {list(joints)}")
        periodic = basis == "fourier"
        return cls.fit([tr.q for tr in trajectories], joints,
                       [clip_duration(tr.n_frames, tr.fps, periodic) for tr in trajectories],
                       names=labels, basis=basis, **options)

    # -- properties ---------------------------------------------------------------------

    @property
    def n_joints(self) -> int:
        """Number ``J`` of joints."""
        return len(self.joint_names)

    @property
    def stddevs(self) -> FloatArray:
        """Standard deviation ``sqrt(lambda_i)`` of each kept coefficient, shape (m,)."""
        out: FloatArray = np.sqrt(self.eigenvalues[:self.n_components])
        return out

    @property
    def mean_duration(self) -> float:
        """Mean duration [s] of the training clips (the default synthesis duration)."""
        return float(self.durations.mean())

    def pose_map(self) -> tuple[FloatArray, FloatArray]:
        """The pose mean (J,) and directions ``U`` (J, d) (identity without pose PCA)."""
        return self.pose_mean, self.pose_components

    # -- synthesis ----------------------------------------------------------------------

    def full_alpha(self, alpha: ArrayLike) -> FloatArray:
        """Coefficients padded with zeros to length ``m``, shape (m,).

        Raises:
            SynthesisError: more than ``m`` coefficients, or non-finite ones.
        """
        return self.eigenfunctions.full_scores(alpha)

    def _tau(self, tau: ArrayLike) -> FloatArray:
        t = as_floats(tau, "normalised times", SynthesisError).reshape(-1)
        if not np.all(np.isfinite(t)):
            raise SynthesisError("normalised times contain NaN or infinity")
        if self.periodic:
            out: FloatArray = np.mod(t, 1.0)
            return out
        if np.any((t < 0.0) | (t > 1.0)):
            raise SynthesisError(f"normalised times must lie in [0, 1] for a non-periodic "
                                 f"model; got [{t.min():.6g}, {t.max():.6g}]")
        return t

    def linear_map(self, tau: ArrayLike, derivative: int = 0) -> tuple[FloatArray, FloatArray]:
        """The affine map ``alpha -> q^(r)(tau)`` (derivative in normalised time).

        Args:
            tau: normalised times, shape (S,) (periodic models wrap them modulo 1).
            derivative: order ``r`` of the time derivative (0 for the angles).

        Returns:
            ``(offset, per_coefficient)``: ``q^(r)(tau) = offset + sum_i alpha_i
            per_coefficient[i]`` [rad per unit normalised time^r], shapes (S, J) and
            (m, S, J).
        """
        offset, rows = self.linear_rows(tau, derivative)
        s, j = offset.shape
        comps: FloatArray = rows.reshape(s, j, self.n_components).transpose(2, 0, 1)
        return offset, comps

    def linear_rows(self, tau: ArrayLike, derivative: int = 0) -> tuple[FloatArray, FloatArray]:
        """:meth:`linear_map` with the per-coefficient part as rows, for constraints.

        Returns:
            ``(offset (S, J), rows (S * J, m))``: row ``s * J + j`` maps ``alpha`` to
            joint ``j`` at time ``tau[s]``.
        """
        t = self._tau(tau)
        ef = self.eigenfunctions
        offset: FloatArray = ef.mean(t, derivative) @ self.pose_components.T
        if derivative == 0:
            offset = offset + self.pose_mean
        return offset, ef.mapped_components(t, self.pose_components, derivative)

    def joint_curves(self, alpha: ArrayLike, tau: ArrayLike, derivative: int = 0) -> FloatArray:
        """Joint angles [rad] (or their ``r``-th derivative in tau), shape (S, J)."""
        a = self.full_alpha(alpha)
        offset, comps = self.linear_map(tau, derivative)
        out: FloatArray = offset + np.tensordot(a, comps, axes=1)
        return out

    def frame_times(self, duration: float, fps: float, cycles: int = 1
                    ) -> tuple[FloatArray, FloatArray]:
        """Playback times ``t`` [s] and their normalised times ``tau``, shapes (T,).

        A periodic model plays ``cycles`` cycles of ``duration`` seconds each at ``fps``
        (``round(cycles * duration * fps)`` frames; ``tau = t / duration`` modulo 1);
        a non-periodic one plays once, ``round(duration * fps) + 1`` frames.

        Raises:
            SynthesisError: a non-positive duration, rate or cycle count, several cycles
                of a non-periodic model, or fewer than 2 frames.
        """
        duration = positive_number(duration, "duration", SynthesisError)
        fps = positive_number(fps, "fps", SynthesisError)
        if isinstance(cycles, bool) or not isinstance(cycles, (int, np.integer)) or cycles < 1:
            raise SynthesisError(f"cycles {cycles!r} is not an integer >= 1")
        if not self.periodic and cycles != 1:
            raise SynthesisError(f"{cycles} cycles asked of a non-periodic (B-spline) model; "
                                 "it plays once")
        n = int(round(cycles * duration * fps)) if self.periodic \
            else int(round(duration * fps)) + 1
        if not 2 <= n <= _MAX_FRAMES:
            raise SynthesisError(f"{duration:g} s at {fps:g} fps gives {n:.6g} frame(s); "
                                 f"expected 2 to {_MAX_FRAMES}")
        t = np.arange(n, dtype=np.float64) / float(fps)
        tau = np.mod(t / duration, 1.0) if self.periodic else np.minimum(t / duration, 1.0)
        return t, tau

    def synthesize(self, alpha: ArrayLike, *, duration: float | None = None,
                   fps: float = 30.0, cycles: int = 1) -> Trajectory:
        """The robot trajectory of coefficients ``alpha`` (no limits applied).

        Args:
            alpha: coefficients, shape (<= m,) (the rest are 0).
            duration: seconds per cycle (or of the clip); default the training mean.
            fps: frame rate [1/s].
            cycles: cycles to play (periodic models).
        """
        d = self.mean_duration if duration is None else float(duration)
        _, tau = self.frame_times(d, fps, cycles)
        return Trajectory.from_samples(self.joint_curves(alpha, tau), self.joint_names, fps)

    def project(self, q: ArrayLike) -> FloatArray:
        """Coefficients (m,) of a new clip of joint angles [rad], shape (T, J)."""
        x = as_floats(q, "clip", SynthesisError, expected="joint angles (T, J)")
        if x.ndim != 2 or x.shape[1] != self.n_joints or x.shape[0] < 4 \
                or not np.all(np.isfinite(x)):
            raise SynthesisError(f"clip has shape {x.shape} (or non-finite values); expected "
                                 f"finite joint angles (T >= 4, {self.n_joints})")
        return self.curve_space.project(x)[0]

    # -- reports and files --------------------------------------------------------------

    def info(self) -> dict[str, Any]:
        """A summary with stable keys (the ``robot-fit --json`` report)."""
        energy = self.energy
        return {
            "kind": "robot",
            "n_clips": len(self.clip_names),
            "n_frames_total": int(self.clip_frames.sum()),
            "joint_names": list(self.joint_names),
            "pose_dims": int(self.pose_components.shape[1]),
            "pose_pca": self.options.pose_pca,
            "n_components": self.n_components,
            "eigenvalues": [float(v) for v in self.eigenvalues],
            "energy": [float(v) for v in energy],
            "cumulative_energy": [float(v) for v in np.cumsum(energy)],
            "stddevs": [float(v) for v in self.stddevs],
            "basis": self.basis.kind,
            "n_basis": self.basis.n_basis,
            "n_samples": self.n_samples,
            "periodic": self.periodic,
            "dtw": self.options.dtw,
            "clips": list(self.clip_names),
            "durations_s": [float(d) for d in self.durations],
            "mean_duration_s": self.mean_duration,
        }
