from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fpca_robot.errors import FitError
from fpca_robot.fda import dtw
from fpca_robot.fda.resample import resample, sample_times


def _curve(t: np.ndarray) -> np.ndarray:
    return np.stack([np.sin(2 * np.pi * t), np.cos(2 * np.pi * t), np.sin(4 * np.pi * t)],
                    axis=1)


def _path_cost(a: np.ndarray, b: np.ndarray, path: np.ndarray) -> float:
    return float(np.sqrt(np.sum((a[path[:, 0]] - b[path[:, 1]]) ** 2)))


def _check_path(path: np.ndarray, n: int, m: int) -> None:
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (n - 1, m - 1)
    steps = np.diff(path, axis=0)
    assert np.all((steps >= 0) & (steps <= 1)) and np.all(steps.sum(axis=1) >= 1)


def test_compiled_path_is_available() -> None:
    assert dtw.HAVE_C


@pytest.mark.parametrize("window", [None, 5])
def test_compiled_dtw_matches_reference(window: int | None) -> None:
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(40, 5)), rng.normal(size=(40, 5))
    pc, dc = dtw.dtw_path(a, b, window=window)
    pr, dr = dtw.dtw_path_reference(a, b, window=window)
    assert dc == pytest.approx(dr, rel=1e-10)
    _check_path(pc, 40, 40)
    _check_path(pr, 40, 40)
    assert _path_cost(a, b, pc) == pytest.approx(dc, rel=1e-10)
    assert _path_cost(a, b, pr) == pytest.approx(dr, rel=1e-10)
    if window is not None:
        assert np.all(np.abs(pc[:, 0] - pc[:, 1]) <= window)


def test_window_narrows_the_search() -> None:
    t = sample_times(60)
    a, b = _curve(t), _curve(t ** 2)
    _, free = dtw.dtw_path(a, b)
    _, banded = dtw.dtw_path(a, b, window=2)
    assert banded > free


def test_identical_sequences_give_the_identity_warp() -> None:
    x = _curve(sample_times(50))
    path, dist = dtw.dtw_path(x, x)
    assert dist == 0.0 and np.array_equal(path[:, 0], path[:, 1])
    assert np.allclose(dtw.path_to_warp(path, 50, 50), sample_times(50))


def test_alignment_recovers_a_known_time_warp() -> None:
    s = 100
    u = sample_times(s)
    ref = _curve(u)
    h = u + 0.08 * np.sin(np.pi * u)  # monotone, h(0)=0, h(1)=1
    clip_times = np.linspace(0, 1, 80)
    inv = np.interp(clip_times, h, u)  # clip(t) = ref(h^-1(t)) so clip(h(u)) = ref(u)
    clip = _curve(inv)
    result = dtw.align(clip, ref, s)
    assert np.abs(result.warp - h).max() < 0.02
    lin = resample(clip, s)
    assert np.abs(result.aligned - ref).max() < 0.5 * np.abs(lin - ref).max()
    assert np.all(np.diff(result.warp) > 0)


def test_warp_is_strictly_increasing_and_pinned_for_a_staircase_path() -> None:
    # A path where the clip stays still for long stretches (a staircase).
    path = np.array([(i // 3, i) for i in range(30)] + [(9, 30)], dtype=np.int64)
    h = dtw.path_to_warp(path, 10, 31)
    assert h[0] == 0.0 and h[-1] == pytest.approx(1.0)
    assert np.all(np.diff(h) > 0)
    hp = dtw.path_to_warp(path, 10, 31, periodic=True)
    assert hp[-1] == pytest.approx(30 / 31)


def test_medoid_picks_the_central_clip() -> None:
    base = np.zeros((10, 2))
    clips = [base + v for v in (0.0, 1.0, 2.0, 3.0, 10.0)]
    assert dtw.medoid(clips) == 2


def test_bad_input_raises() -> None:
    with pytest.raises(FitError, match="same D"):
        dtw.dtw_path(np.zeros((5, 2)), np.zeros((5, 3)))
    with pytest.raises(FitError, match="NaN"):
        dtw.dtw_path(np.full((5, 2), np.nan), np.zeros((5, 2)))
    with pytest.raises(FitError, match="window"):
        dtw.dtw_path(np.zeros((5, 2)), np.zeros((9, 2)), window=1)
    with pytest.raises(FitError, match="window"):
        dtw.align(np.zeros((20, 2)), np.zeros((10, 2)), 10, window=1.5)
    with pytest.raises(FitError):
        dtw.medoid([])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.sampled_from([(1, 1), (1, 0), (0, 1)]), min_size=5, max_size=80),
       st.booleans())
def test_any_path_gives_a_strictly_increasing_pinned_warp(steps: list[tuple[int, int]],
                                                          periodic: bool) -> None:
    path = np.cumsum(np.array([(0, 0)] + steps), axis=0)
    n_clip, n_ref = int(path[-1, 0]) + 1, int(path[-1, 1]) + 1
    if n_ref < 2:
        return
    h = dtw.path_to_warp(path, max(n_clip, 2), n_ref, periodic=periodic)
    u = sample_times(n_ref, periodic)
    assert h.shape == (n_ref,)
    assert h[0] == 0.0 and h[-1] == pytest.approx(u[-1])
    assert np.all(np.diff(h) > 0)
