"""Stride dips: a sprint's stances found whatever the travel share of the thresholds."""

from __future__ import annotations

import numpy as np
import pytest
from test_sprint_contacts import FPS, sprint

from fpca_robot.motion.contact_scales import ScaleRules
from fpca_robot.motion.contacts import ContactInputError, runs
from fpca_robot.motion.relative_contacts import (
    guessed_path,
    pelvis_relative_contacts,
    thresholds,
)
from fpca_robot.motion.stride_dips import dip_speed_scales, stride_dips

OFF = 1e-9
"""A dip share so small that no dip counts: the detector's thresholds alone."""


def _phases(stance: np.ndarray, f: int) -> list[tuple[int, int]]:
    return [(a, b) for a, b, on in runs(stance[:, f]) if on]


def _sloppy_path(root: np.ndarray, share: float = 0.15, period_s: float = 0.88) -> np.ndarray:
    """The true root with its horizontal speed off by ``+-share`` over ``period_s``."""
    t = np.arange(len(root)) / FPS
    path = root.copy()
    path[:, 2] += share * 9.0 * period_s / (2 * np.pi) * np.sin(2 * np.pi * t / period_s)
    return path


def test_dips_fall_in_the_true_stances_one_per_stance() -> None:
    rel, root, _, truth = sprint()
    path = _sloppy_path(root)
    world = rel + path[:, None, None, :]
    th = thresholds(rel, FPS)
    speed = np.full(len(rel), 9.0)
    dips = stride_dips(world, rel, speed, FPS, th[0])
    for f in range(2):
        hits = np.flatnonzero(dips[:, f])
        near = np.zeros(len(rel), dtype=bool)
        for a, b in _phases(truth, f):
            near[max(a - 1, 0):b + 1] = True     # a dip may be the frame of the landing
            if 0 < a and b < len(rel):
                assert dips[a - 1:b + 1, f].any(), (f, a, b)
        assert near[hits].all(), (f, hits)
    # against a slower body the same foot speeds make fewer dips, none new
    slow = stride_dips(world, rel, np.full(len(rel), 1.0), FPS, th[0])
    assert not (slow & ~dips).any() and slow.sum() < dips.sum()


def test_dip_scales_only_raise_the_dip_frames() -> None:
    rel, root, _, _ = sprint()
    world = rel + _sloppy_path(root)[:, None, None, :]
    th = thresholds(rel, FPS, rules=ScaleRules(travel_on=0.05))
    speed = np.full(len(rel), 9.0)
    scales = dip_speed_scales(world, rel, speed, FPS, th[0], th[1])
    dips = stride_dips(world, rel, speed, FPS, th[0])
    base = np.repeat(np.asarray(th[1])[:, None], 2, axis=1)
    assert np.all(scales >= base)
    np.testing.assert_array_equal(scales[~dips], base[~dips])
    assert (scales > base).any()


def test_a_braking_sprint_keeps_every_stance_under_a_strict_travel_share() -> None:
    """The body's speed swings +-20 % within each step, the guessed path does not follow.

    With the still speed at 5 % of the travel speed the thresholds alone miss stances
    and fly too long; the dips find every stance, each touch-down within a frame.
    """
    rel, _, tds, truth = sprint()
    t = np.arange(len(rel)) / FPS
    surge = 0.2 * 9.0 * 0.22 / (2 * np.pi) * np.sin(2 * np.pi * (t / 0.22 + 0.5))
    rel = rel.copy()
    rel[..., 2] -= surge[:, None, None]          # the feet stay, the pelvis surges
    alone = pelvis_relative_contacts(rel, FPS, rules=ScaleRules(travel_on=0.05,
                                                                dip_fraction=OFF))
    found = pelvis_relative_contacts(rel, FPS, rules=ScaleRules(travel_on=0.05))
    inner = [(f, a, b) for f in range(2) for a, b in _phases(truth, f) if 0 < a and b < len(rel)]
    assert sum(not alone[a:b, f].any() for f, a, b in inner) > 0
    for f, a, b in inner:
        assert found[a:b, f].any(), (f, a, b)
    assert (found & ~truth).sum() <= 2
    for f in range(2):
        starts = [a for a, _ in _phases(found, f) if a > 0]
        assert len(starts) == len(tds[f])
        # each within one frame of the true first stance frame
        assert np.max(np.abs(np.array(starts) - np.ceil(tds[f]))) <= 1


def test_walks_are_left_to_the_thresholds() -> None:
    """Under Froude 1 the dips change nothing."""
    rel, _, _, _ = sprint(speed=1.4, step_s=0.55, contact_s=0.7)
    np.testing.assert_array_equal(
        pelvis_relative_contacts(rel, FPS),
        pelvis_relative_contacts(rel, FPS, rules=ScaleRules(dip_fraction=OFF)))


def test_bad_dip_input_is_named() -> None:
    rel, root, _, _ = sprint()
    world = rel + guessed_path(rel, FPS)[:, None, None, :]
    th = thresholds(rel, FPS)
    speed = np.full(len(rel), 9.0)
    with pytest.raises(ContactInputError, match="scale rule dip_fraction = 1.5"):
        ScaleRules(dip_fraction=1.5)
    with pytest.raises(ContactInputError, match="travel speed"):
        stride_dips(world, rel, speed[:-1], FPS, th[0])
    with pytest.raises(ContactInputError, match="dip fraction 0"):
        stride_dips(world, rel, speed, FPS, th[0], fraction=0.0)
    bad = world.copy()
    bad[3, 0, 0, 1] = np.nan
    with pytest.raises(ContactInputError, match="NaN"):
        stride_dips(bad, rel, speed, FPS, th[0])
