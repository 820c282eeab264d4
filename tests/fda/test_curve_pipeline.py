"""The shared curve pipeline (fda/pipeline.py) and the eigenfunction maths (fda/fpca.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fpca_robot.errors import FitError, SynthesisError
from fpca_robot.fda.fpca import FPCA, Eigenfunctions
from fpca_robot.fda.pipeline import CurveOptions, check_samples, fit_curves, make_basis
from fpca_robot.fda.posepca import PosePCA
from fpca_robot.fda.resample import resample, sample_times

GRID = np.arange(1024) / 1024  # exact quadrature for the low-order Fourier products here


def _curves(n: int = 6, seed: int = 0) -> list[np.ndarray]:
    """Periodic 3-D curves of different lengths and phases, shape (T_i, 3)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        t = np.arange(30 + 3 * i) / (30 + 3 * i)
        a, b = rng.normal(size=2)
        out.append(np.stack([np.sin(2 * np.pi * (t + 0.03 * i)) * (1 + 0.2 * a),
                             0.5 * np.cos(2 * np.pi * t) * b,
                             0.2 * np.sin(4 * np.pi * t) + 0.1 * a], axis=1))
    return out


@pytest.fixture(scope="module")
def fitted() -> tuple[object, list[np.ndarray]]:
    curves = _curves()
    fit = fit_curves(curves, make_basis("fourier", 9), 40, CurveOptions(dtw=True),
                     periodic=True, pose=PosePCA(n_components=2))
    return fit, curves


def test_options_are_validated_and_frozen() -> None:
    opts = CurveOptions(dtw=np.bool_(False), dtw_window=1, smoothing=0, beta=1)
    assert opts == CurveOptions(dtw=False, dtw_window=1.0, smoothing=0.0, beta=1.0)
    assert type(opts.dtw) is bool and type(opts.dtw_window) is float
    with pytest.raises(dataclasses.FrozenInstanceError):
        opts.beta = 0.5  # type: ignore[misc]
    for kwargs, match in (({"dtw": 1}, "option dtw 1: expected True or False"),
                          ({"dtw_window": True}, "option dtw_window True"),
                          ({"dtw_window": 1.01}, "option dtw_window 1.01"),
                          ({"smoothing": float("inf")}, "option smoothing inf"),
                          ({"beta": 0.0}, r"option beta 0.0: expected an energy fraction")):
        with pytest.raises(FitError, match=match):
            CurveOptions(**kwargs)  # type: ignore[arg-type]
    with pytest.raises(FitError, match=r"samples 5: expected an integer >= n_basis \(9\)"):
        check_samples(5, 9)
    with pytest.raises(FitError, match="samples True"):
        check_samples(True, 1)


def test_the_pipeline_matches_its_steps_done_by_hand() -> None:
    curves, basis = _curves(), make_basis("fourier", 9)
    fit = fit_curves(curves, basis, 40, CurveOptions(dtw=False), periodic=True, pose=None)
    linear = np.stack([resample(c, 40, periodic=True) for c in curves])
    np.testing.assert_array_equal(fit.aligned, linear)
    np.testing.assert_array_equal(fit.space.pose_components, np.eye(3))
    ref = FPCA().fit(basis.fit(sample_times(40, True), linear), basis)
    np.testing.assert_allclose(fit.fpca.scores_, ref.scores_, atol=1e-12)
    assert fit.pose is None and fit.pose_eigenvalues.shape == (0,)
    # The medoid is the resampled curve with the least summed distance to the others.
    sums = [sum(np.linalg.norm(a - b) for b in linear) for a in linear]
    assert fit.reference_index == int(np.argmin(sums))


def test_projecting_a_training_curve_gives_its_scores(fitted: tuple) -> None:
    fit, curves = fitted
    for i, c in enumerate(curves):
        scores, aligned = fit.space.project(c)
        np.testing.assert_allclose(aligned, fit.aligned[i], atol=1e-12)
        np.testing.assert_allclose(scores, fit.fpca.scores_[i], atol=1e-10)


def test_eigenfunctions_are_orthonormal_and_reconstruct(fitted: tuple) -> None:
    fit, _ = fitted
    ef: Eigenfunctions = fit.space.eigenfunctions
    xi = ef.components(GRID)  # (m, S, d)
    gram = np.einsum("asd,bsd->ab", xi, xi) / GRID.shape[0]
    np.testing.assert_allclose(gram, np.eye(ef.n_components), atol=1e-10)
    a = fit.fpca.scores_[2]
    curve = ef.curve(a, GRID)
    np.testing.assert_allclose(curve, ef.mean(GRID) + np.tensordot(a, xi, axes=1), atol=1e-12)
    np.testing.assert_allclose(ef.project(ef.coefficients(a)), a, atol=1e-10)
    per_time = ef.curve_per_time(np.tile(a, (GRID.shape[0], 1)), GRID)
    np.testing.assert_allclose(per_time, curve, atol=1e-12)
    # Derivatives: the mean's derivative by central differences.
    h = 1e-5
    num = (ef.mean(GRID[:8] + h) - ef.mean(GRID[:8] - h)) / (2 * h)
    np.testing.assert_allclose(ef.mean(GRID[:8], 1), num, atol=1e-5)
    u = np.array([[1.0, 0.0], [0.5, 2.0], [0.0, -1.0]])
    rows = ef.mapped_components(GRID[:5], u)  # (5 * 3, m)
    expected = (xi[:, :5] @ u.T).transpose(1, 2, 0).reshape(15, ef.n_components)
    np.testing.assert_allclose(rows, expected, atol=1e-12)
    assert np.allclose(fit.fpca.transform(ef.coefficients(a)), a, atol=1e-10)


def test_full_scores_pads_and_refuses(fitted: tuple) -> None:
    ef = fitted[0].space.eigenfunctions
    m = ef.n_components
    np.testing.assert_array_equal(ef.full_scores([0.5]), np.r_[0.5, np.zeros(m - 1)])
    with pytest.raises(SynthesisError, match=f"{m + 1} coefficients given; the model has {m}"):
        ef.full_scores(np.zeros(m + 1))
    with pytest.raises(SynthesisError, match="NaN or infinity"):
        ef.full_scores([np.inf])
    with pytest.raises(SynthesisError, match="coefficients 'ab': expected a vector of numbers"):
        ef.full_scores("ab")
