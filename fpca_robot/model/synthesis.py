"""Synthesis from a fitted :class:`~fpca_robot.model.motion_model.MotionModel` (method section 4-5).

A synthesized curve is ``x(t) = mean(t) + sum_i alpha_i xi_i(t)`` in reduced pose space,
``f(t) = x(t) U^T + pose mean`` in feature space (eq. 12, 14). Both are linear in
``alpha``, so :class:`Synthesizer` precomputes, per sample count, the mean and the
eigen-motions already evaluated on the basis and back-projected (:meth:`Synthesizer.plan`,
cached): a synthesis is then one small matrix product (the fast path returns arrays).
:meth:`Synthesizer.motion` builds a BVH-writable :class:`~fpca_robot.motion.motion.Motion` with a
root path. Coefficients come from the user, from key poses (eq. 13,
:meth:`Synthesizer.alpha_from_key_poses`) or from a transition between two coefficient
vectors over several cycles (:meth:`Synthesizer.transition`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.errors import FitError, SynthesisError
from fpca_robot.fda.checks import as_floats
from fpca_robot.fda.resample import resample, sample_times
from fpca_robot.model.features import up_forward_axes
from fpca_robot.model.motion_model import MotionModel
from fpca_robot.motion.motion import Motion

__all__ = ["KeyPose", "Plan", "Synthesizer", "smooth_ramp"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Plan:
    """Precomputed arrays for ``n`` samples at the times ``t``.

    Attributes:
        t: normalised times, shape (n,).
        mean_reduced: mean curve in reduced space, flattened, shape (n * d,).
        comps_reduced: eigen-motions in reduced space, shape (m, n * d).
        mean_features: mean curve in feature space (pose mean included), shape (n * D,).
        comps_features: eigen-motions in feature space, shape (m, n * D).
    """

    t: FloatArray
    mean_reduced: FloatArray
    comps_reduced: FloatArray
    mean_features: FloatArray
    comps_features: FloatArray


@dataclass(frozen=True)
class KeyPose:
    """A wanted pose at a normalised time.

    Attributes:
        time: normalised time in [0, 1] (periodic models wrap it).
        pose: the pose in reduced space, shape (k,): constrains the reduced dims ``dims``
            (default the first ``k``).
        dims: which reduced dims ``pose`` gives, or ``None`` for ``0 .. k - 1``.
    """

    time: float
    pose: FloatArray
    dims: tuple[int, ...] | None = None


def smooth_ramp(x: ArrayLike) -> FloatArray:
    """``3 x^2 - 2 x^3`` on [0, 1] (0 and 1 outside): a C1 ramp with zero end slopes."""
    c = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    out: FloatArray = c * c * (3.0 - 2.0 * c)
    return out


class Synthesizer:
    """Fast synthesis from a model; plans are cached per sample count.

    Args:
        model: the fitted model.
    """

    def __init__(self, model: MotionModel) -> None:
        self.model = model
        self._u = model.pose.components_  # (D, d)
        self._ef = model.eigenfunctions
        self._plans: dict[int, Plan] = {}
        scores = model.scores
        design = np.hstack([np.ones((scores.shape[0], 1)), scores])
        ridge = 1e-6 * np.trace(design.T @ design) * np.eye(design.shape[1])
        ridge[0, 0] = 0.0
        normal = design.T @ design + ridge
        self._speed_coef = np.linalg.solve(normal, design.T @ model.speeds)
        self._dur_coef = np.linalg.solve(normal, design.T @ model.durations)

    @property
    def n_components(self) -> int:
        """Number ``m`` of eigen-motions."""
        return self.model.n_components

    def plan(self, n: int) -> Plan:
        """The cached :class:`Plan` for ``n`` samples on the model's time convention."""
        plan = self._plans.get(n)
        if plan is None:
            plan = self._make_plan(sample_times(n, self.model.periodic))
            self._plans[n] = plan
        return plan

    def _make_plan(self, t: FloatArray) -> Plan:
        mod = self.model
        mean_red = self._ef.mean(t)  # (n, d)
        comps_red = self._ef.components(t)  # (m, n, d)
        mean_feat = mean_red @ self._u.T + mod.pose.mean_
        comps_feat = comps_red @ self._u.T
        m = mod.n_components
        return Plan(t=t, mean_reduced=mean_red.ravel(), comps_reduced=comps_red.reshape(m, -1),
                    mean_features=mean_feat.ravel(), comps_features=comps_feat.reshape(m, -1))

    def full_alpha(self, alpha: ArrayLike) -> FloatArray:
        """Coefficients padded with zeros to length m (checked: finite, at most m)."""
        return self._ef.full_scores(alpha)

    # -- fast paths (arrays) ------------------------------------------------------------

    def reduced(self, alpha: ArrayLike, n: int = 100) -> FloatArray:
        """Reduced-space curve (n, d) for coefficients ``alpha`` (length <= m, rest 0)."""
        p = self.plan(n)
        out: FloatArray = (p.mean_reduced + self.full_alpha(alpha) @ p.comps_reduced).reshape(n, -1)
        return out

    def features(self, alpha: ArrayLike, n: int = 100) -> FloatArray:
        """Feature-space curve (n, D): joint rotation vectors relative to the references."""
        p = self.plan(n)
        out: FloatArray = (p.mean_features + self.full_alpha(alpha) @ p.comps_features
                           ).reshape(n, -1)
        return out

    def features_at(self, alpha: ArrayLike, t: ArrayLike) -> FloatArray:
        """Feature-space curve (S, D) at arbitrary normalised times ``t`` (S,).

        ``alpha`` is (m,) or one row per time (S, m).
        """
        mod = self.model
        times = as_floats(t, "times", SynthesisError, expected="normalised times (S,)")
        a = as_floats(alpha, "coefficients", SynthesisError, expected="(m,) or (S, m)")
        if a.ndim > 2:
            raise SynthesisError(f"coefficients have shape {a.shape}; expected (m,) or "
                                 f"({times.shape[0]}, {self.n_components})")
        if times.ndim != 1 or not np.all(np.isfinite(times)):
            raise SynthesisError(f"times have shape {times.shape} or are not finite; "
                                 "expected finite normalised times (S,)")
        if a.ndim == 2 and (a.shape != (times.shape[0], self.n_components)
                            or not np.all(np.isfinite(a))):
            raise SynthesisError(f"per-time coefficients have shape {a.shape}; expected "
                                 f"({times.shape[0]}, {self.n_components}), finite")
        if mod.periodic:
            times = np.mod(times, 1.0)
        al = np.broadcast_to(self.full_alpha(a) if a.ndim <= 1 else a, (times.shape[0],
                                                                     self.n_components))
        reduced = self._ef.curve_per_time(al, np.clip(times, 0.0, 1.0))
        return mod.pose.inverse_transform(reduced)

    # -- coefficients from constraints --------------------------------------------------

    def key_pose_from_features(self, time: float, features: ArrayLike,
                               dims: Sequence[int] | None = None) -> KeyPose:
        """A :class:`KeyPose` from a feature vector (D,), projected to reduced space."""
        f = np.asarray(features, dtype=np.float64).ravel()
        dim = self.model.spec.n_features
        if f.shape != (dim,):
            raise SynthesisError(f"key pose has {f.shape[0]} feature values; the model has "
                                 f"{dim}")
        p = self.model.pose.transform(f)
        sel = tuple(range(p.shape[0])) if dims is None else tuple(int(d) for d in dims)
        return KeyPose(float(time), p[list(sel)], sel)

    def key_pose_from_rotations(self, time: float, rotations: ArrayLike) -> KeyPose:
        """A :class:`KeyPose` from local joint rotations (J, 3, 3), heading removed."""
        try:
            feats = self.model.spec.features_of_rotations(rotations)
        except FitError as exc:
            raise SynthesisError(f"key pose at {time}: {exc}") from exc
        return self.key_pose_from_features(time, feats)

    def alpha_from_key_poses(self, keys: Sequence[KeyPose],
                             base: ArrayLike | None = None) -> tuple[FloatArray, float]:
        """Coefficients whose curve passes through key poses (eq. 13).

        Solves ``min ||p - mean(t') - Delta alpha||`` stacked over the keys, with
        ``Delta = [xi_1(t') ... xi_m(t')]`` in reduced space: ``alpha = base +
        pinv(Delta) (p - mean(t') - Delta base)``, the minimum-norm change from ``base``
        (default 0); least squares when over-determined.

        Returns:
            ``(alpha (m,), residual)``: the RMS miss of the constraints in reduced space.
        """
        if len(keys) == 0:
            raise SynthesisError("no key poses given")
        mod = self.model
        d = mod.pose_dims
        rows, rhs = [], []
        for key in keys:
            if isinstance(key.time, (bool, np.bool_)) or not isinstance(
                    key.time, (int, float, np.integer, np.floating)) \
                    or not (np.isfinite(key.time) and 0.0 <= key.time <= 1.0):
                raise SynthesisError(f"key pose time {key.time!r} is outside [0, 1]")
            pose = as_floats(key.pose, f"key pose at {key.time}", SynthesisError).ravel()
            dims = tuple(range(pose.shape[0])) if key.dims is None else key.dims
            if len(dims) != pose.shape[0] or not dims or max(dims) >= d or min(dims) < 0:
                raise SynthesisError(f"key pose at {key.time}: {pose.shape[0]} values for "
                                     f"reduced dims {list(dims)}; the model has {d} dims")
            if not np.all(np.isfinite(pose)):
                raise SynthesisError(f"key pose at {key.time} contains NaN or infinity")
            at = np.asarray([key.time])
            delta = self._ef.components(at)[:, 0, :].T  # (d, m)
            mean = self._ef.mean(at)[0]
            rows.append(delta[list(dims)])
            rhs.append(pose - mean[list(dims)])
        a_mat, b_vec = np.vstack(rows), np.concatenate(rhs)
        a0 = np.zeros(self.n_components) if base is None else self.full_alpha(base)
        step = np.linalg.pinv(a_mat) @ (b_vec - a_mat @ a0)
        alpha = a0 + step
        resid = a_mat @ alpha - b_vec
        return alpha, float(np.sqrt(np.mean(resid ** 2)))

    # -- timing, root path and Motion ---------------------------------------------------

    def speed(self, alpha: ArrayLike) -> float:
        """Forward speed [skeleton units/s] for coefficients.

        A ridge regression of the training clips' speeds on their scores, clamped to
        [0, 1.5 x the fastest].
        """
        a = self.full_alpha(alpha)
        v = float(self._speed_coef[0] + self._speed_coef[1:] @ a)
        return float(np.clip(v, 0.0, 1.5 * max(float(self.model.speeds.max()), 0.0)))

    def duration(self, alpha: ArrayLike) -> float:
        """Clip (cycle) duration [s] for coefficients.

        A ridge regression on the scores, clamped to the training range.
        """
        a = self.full_alpha(alpha)
        dur = float(self._dur_coef[0] + self._dur_coef[1:] @ a)
        return float(np.clip(dur, self.model.durations.min(), self.model.durations.max()))

    def transition(self, alpha_from: ArrayLike, alpha_to: ArrayLike, n_cycles: int, fps: float,
                   duration_from: float, duration_to: float, ramp: str = "smooth",
                   ) -> tuple[FloatArray, FloatArray]:
        """Per-frame phase and coefficients of a transition over ``n_cycles`` cycles.

        The coefficients move from ``alpha_from`` to ``alpha_to`` over the whole
        concatenated time (a smooth or linear ramp of the phase ``tau`` in [0, N]); the
        cycle duration moves the same way. The periodic basis is evaluated at
        ``tau mod 1`` per cycle, so the curve is continuous at every join.

        Returns:
            ``(tau (F,), alpha (F, m))``.
        """
        if not self.model.periodic:
            raise SynthesisError("transitions over cycles need a periodic (Fourier) model")
        if isinstance(n_cycles, bool) or not isinstance(n_cycles, (int, np.integer)) \
                or n_cycles < 1:
            raise SynthesisError(f"cycles {n_cycles!r}: expected an integer >= 1")
        _check_rate(fps, "frame rate")
        for label, dur in (("from", duration_from), ("to", duration_to)):
            _check_rate(dur, f"cycle duration ({label})")
        _check_frames(int(n_cycles) * max(duration_from, duration_to) * fps)
        a0, a1 = self.full_alpha(alpha_from), self.full_alpha(alpha_to)
        shape = smooth_ramp if ramp == "smooth" else (lambda x: np.clip(x, 0.0, 1.0))
        taus = [0.0]
        while True:
            w = float(shape(taus[-1] / n_cycles))
            nxt = taus[-1] + 1.0 / (fps * ((1 - w) * duration_from + w * duration_to))
            if nxt >= n_cycles - 1e-9:
                break
            taus.append(nxt)
        tau = np.asarray(taus)
        weight = shape(tau / n_cycles)[:, None]
        return tau, (1.0 - weight) * a0 + weight * a1

    def root_path(self, tau: ArrayLike, speed: ArrayLike, fps: float) -> FloatArray:
        """Pelvis path (F, 3) in the heading-free frame [skeleton units].

        Forward: the integral of ``speed`` (per frame, units/s) over the frame times, plus
        the examples' mean within-cycle residual; up and lateral: the examples' mean
        profile at phase ``tau`` (mod 1 for periodic models).
        """
        mod = self.model
        up, fwd, left = up_forward_axes(mod.spec.skeleton.up_axis)
        t = as_floats(tau, "phases", SynthesisError, expected="phases (F,)")
        v = as_floats(speed, "speeds", SynthesisError, expected="speeds (F,) or one speed")
        if t.ndim != 1 or v.shape not in ((), t.shape):
            raise SynthesisError(f"phases {t.shape} and speeds {v.shape}: expected (F,) and "
                                 "(F,) or one speed")
        v = np.broadcast_to(v, t.shape)
        profile = mod.root_profiles.mean(axis=0)  # (s, 3): forward residual, up, lateral
        phase = np.mod(t, 1.0) if mod.periodic else np.clip(t, 0.0, 1.0)
        prof = resample(profile, t.shape[0], periodic=mod.periodic, warp=phase)
        dist = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) / fps)])
        root = np.zeros((t.shape[0], 3))
        root[:, fwd] = dist + prof[:, 0] - prof[0, 0]
        root[:, up] = prof[:, 1]
        root[:, left] = prof[:, 2]
        return root

    def motion(self, alpha: ArrayLike, *, duration: float | None = None, fps: float = 30.0,
               cycles: int = 1, name: str = "<synthesized>") -> Motion:
        """A :class:`Motion` for fixed coefficients.

        The root travels at the examples' speed for these coefficients (:meth:`speed`)
        when the duration is the examples' (:meth:`duration`); another duration scales the
        path with it, keeping the distance per cycle (the stride) and so the speed times
        the duration.

        Args:
            alpha: coefficients (length <= m).
            duration: duration of one cycle (or of the clip) [s]; default from the
                examples (regression on the scores).
            fps: frame rate [1/s].
            cycles: repeat a periodic model's cycle this many times.
            name: the motion's name.
        """
        a = self.full_alpha(alpha)
        dur = self.duration(a) if duration is None else duration
        _check_rate(dur, "duration")
        _check_rate(fps, "frame rate")
        if isinstance(cycles, bool) or not isinstance(cycles, (int, np.integer)) or cycles < 1:
            raise SynthesisError(f"cycles {cycles!r}: expected an integer >= 1")
        if cycles != 1 and not self.model.periodic:
            raise SynthesisError("repeating cycles needs a periodic (Fourier) model")
        _check_frames(dur * fps * int(cycles))
        per = max(2, int(round(dur * fps)))
        if self.model.periodic:
            tau = np.arange(per * int(cycles)) / per
        else:
            tau = np.linspace(0.0, 1.0, per + 1)
        feats = self.features_at(a, tau)
        real = per / fps  # the cycle duration the frames give
        root = self.root_path(tau, self.speed(a) * self.duration(a) / real, fps)
        return self.model.spec.to_motion(feats, fps, root, name=name)

    def motion_from_frames(self, tau: ArrayLike, alpha: ArrayLike, fps: float,
                           name: str = "<synthesized>") -> Motion:
        """A :class:`Motion` from per-frame phases (F,) and coefficients (F, m).

        The cycle duration at each frame is ``1 / (fps dtau/dt)``; the root speed is the
        examples' for the frame's coefficients, scaled as in :meth:`motion`.
        """
        _check_rate(fps, "frame rate")
        t = np.asarray(tau, dtype=np.float64)
        a = np.asarray(alpha, dtype=np.float64)
        if t.ndim != 1 or t.shape[0] < 2 or a.shape != (t.shape[0], self.n_components) \
                or np.any(np.diff(t) <= 0):
            raise SynthesisError(f"phases {t.shape} and coefficients {a.shape}: expected "
                                 f"(F,) increasing, F >= 2, and (F, {self.n_components})")
        feats = self.features_at(a, t)
        real = 1.0 / (fps * np.gradient(t))
        speed = np.asarray([self.speed(row) * self.duration(row) for row in a]) / real
        return self.model.spec.to_motion(feats, fps, self.root_path(t, speed, fps), name=name)


MAX_FRAMES = 1_000_000
"""Most frames one synthesis makes (an hour at 250 fps); more is refused before allocating."""


def _check_frames(frames: float) -> None:
    if frames > MAX_FRAMES:
        raise SynthesisError(f"{frames:.3g} frames asked (duration x frame rate x cycles); at "
                             f"most {MAX_FRAMES} are made")


def _check_rate(value: float, label: str) -> None:
    if not (isinstance(value, (int, float, np.floating)) and np.isfinite(value) and value > 0):
        raise SynthesisError(f"{label} {value!r}: expected a positive number")
