from __future__ import annotations

import numpy as np
import pytest

from fpca_robot.errors import FitError
from fpca_robot.fda.resample import frame_times, resample, resample_at, sample_times


def test_sample_times_conventions() -> None:
    assert np.allclose(sample_times(5), [0, 0.25, 0.5, 0.75, 1.0])
    assert np.allclose(sample_times(4, periodic=True), [0, 0.25, 0.5, 0.75])
    assert np.array_equal(frame_times(7, True), sample_times(7, True))


def test_linear_data_is_reproduced_exactly() -> None:
    x = np.stack([np.linspace(0, 3, 17), np.linspace(5, -1, 17)], axis=1)
    for kind in ("linear", "cubic"):
        y = resample(x, 40, kind=kind)
        u = sample_times(40)
        assert np.allclose(y, np.stack([3 * u, 5 - 6 * u], axis=1), atol=1e-12)


def test_periodic_resampling_wraps_and_is_accurate() -> None:
    t = frame_times(60, periodic=True)
    x = np.stack([np.sin(2 * np.pi * t), np.cos(4 * np.pi * t)], axis=1)
    y = resample(x, 100, periodic=True)
    u = sample_times(100, periodic=True)
    truth = np.stack([np.sin(2 * np.pi * u), np.cos(4 * np.pi * u)], axis=1)
    assert np.abs(y - truth).max() < 1e-3
    # A non-periodic reading of the same frames misses the wrap from the last to the first.
    wrapped = resample(x, 3, periodic=True, warp=np.array([0.0, 0.999, 0.5]))
    assert np.allclose(wrapped[1], x[0], atol=0.02)


def test_warp_identity_matches_plain_resampling() -> None:
    x = np.random.default_rng(0).normal(size=(33, 4))
    assert np.allclose(resample(x, 50, warp=sample_times(50)), resample(x, 50))
    assert np.allclose(resample(x, 50, periodic=True, warp=sample_times(50, True)),
                       resample(x, 50, periodic=True))


def test_interpolation_passes_through_frames() -> None:
    x = np.random.default_rng(1).normal(size=(21, 3))
    assert np.allclose(resample(x, 21), x, atol=1e-12)
    assert np.allclose(resample(x, 21, periodic=True), x, atol=1e-12)


def test_resample_at_matches_scipy_spline_on_smooth_data() -> None:
    t = np.linspace(0, 1, 30)
    x = np.exp(t)[:, None]
    out = resample_at(x, t, np.array([0.13, 0.5, 0.91]))
    assert np.allclose(out[:, 0], np.exp([0.13, 0.5, 0.91]), atol=1e-6)


@pytest.mark.parametrize("bad", [np.zeros((1, 3)), np.zeros((2, 3, 4))])
def test_bad_shapes_raise(bad: np.ndarray) -> None:
    with pytest.raises(FitError):
        resample(bad, 10)


def test_bad_arguments_raise() -> None:
    x = np.zeros((10, 2))
    with pytest.raises(FitError, match="sample count"):
        resample(x, 1)
    with pytest.raises(FitError, match="kind"):
        resample(x, 10, kind="quintic")
    with pytest.raises(FitError, match="warp"):
        resample(x, 10, warp=np.zeros(3))
    with pytest.raises(FitError, match="increasing"):
        resample_at(x, np.zeros(10), np.zeros(3))
