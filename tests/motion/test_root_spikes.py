"""Stance steps that jump: flagged, replaced by their neighbours' median, never on smooth motion."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_sprint_contacts import FPS, sprint

from fpca_robot.motion.bvh import read_bvh
from fpca_robot.motion.root import estimate_root
from fpca_robot.motion.root_estimate import estimate_motion_root, root_metrics
from fpca_robot.motion.root_spikes import RootStepError, spike_steps


def _steps(speed: np.ndarray) -> np.ndarray:
    """Steps along +Z at the given speeds [m/s], a small bob in Y."""
    steps = np.zeros((len(speed), 3))
    steps[:, 2] = speed / FPS
    steps[:, 1] = 0.01 * np.sin(np.arange(len(speed)))
    return steps


def test_one_backward_jump_is_flagged_and_replaced() -> None:
    steps = _steps(np.full(60, 0.6))
    steps[30, 2] = -3.0 / FPS                      # a foot "in stance" swinging forward
    flags, calm = spike_steps(steps, np.ones(60, dtype=bool), FPS, 0.5)
    assert np.flatnonzero(flags).tolist() == [30]
    assert calm[30, 2] == pytest.approx(0.6 / FPS)
    assert calm[30, 1] == steps[30, 1]             # the vertical is kept
    np.testing.assert_array_equal(calm[~flags], steps[~flags])
    # unsupported steps are neither judged nor used as neighbours
    sup = np.ones(60, dtype=bool)
    sup[30] = False
    assert not spike_steps(steps, sup, FPS, 0.5)[0].any()


def test_smooth_sprint_acceleration_and_wobble_are_not_spikes() -> None:
    t = np.arange(90) / FPS
    speed = 8.0 * np.minimum(1.0, t / 1.5) * (1 + 0.3 * np.sin(2 * np.pi * t / 0.22))
    flags, _ = spike_steps(_steps(speed), np.ones(90, dtype=bool), FPS, 0.5)
    assert not flags.any()
    # a standing body: motion under the floor speed is no departure
    still = _steps(0.3 * np.sin(np.arange(60)))
    assert not spike_steps(still, np.ones(60, dtype=bool), FPS, 0.5)[0].any()


def test_a_foot_that_glides_in_stance_costs_less_with_the_spike_rule() -> None:
    """One foot, walking at 0.6 m/s; in one frame of a stance it glides 0.2 m forward."""
    n = 60
    root = np.zeros((n, 3))
    root[:, 1] = 0.9
    root[:, 2] = 0.6 * np.arange(n) / FPS
    foot = np.zeros((n, 3))
    foot[:, 2] = np.round(root[:, 2] / 0.6) * 0.6          # a new footprint every 0.6 m
    glide = np.zeros(n)
    glide[31:] = 0.2                                        # step 30 -> 31: 6 m/s
    foot[:, 2] += glide
    points = (foot - root)[:, None, :]
    stance = np.ones((n, 1), dtype=bool)
    stance[np.flatnonzero(np.diff(foot[:, 2]) > 0.5) + 1] = False   # a step to each footprint
    plain = root_metrics(estimate_root(points, stance, FPS).root, root, up=1)
    calm = root_metrics(estimate_root(points, stance, FPS, spike_floor=0.5).root, root, up=1)
    assert plain["max_root_error_m"] > 0.15                  # the glide drags the root back
    assert calm["max_root_error_m"] < 0.1 * plain["max_root_error_m"]


def test_true_contacts_give_no_spikes() -> None:
    rel, _, _, truth = sprint()
    np.testing.assert_allclose(estimate_root(rel, truth, FPS, spike_floor=0.5).root,
                               estimate_root(rel, truth, FPS).root)


def test_bad_spike_input_is_named() -> None:
    steps = _steps(np.ones(10))
    with pytest.raises(RootStepError, match=r"root steps \(10, 3\) and support flags \(9,\)"):
        spike_steps(steps, np.ones(9, dtype=bool), FPS, 0.5)
    with pytest.raises(RootStepError, match="floor -1"):
        spike_steps(steps, np.ones(10, dtype=bool), FPS, -1.0)


def test_the_report_counts_the_replaced_steps(cmu_dir: Path, bandai_dir: Path) -> None:
    """The CMU clip whose feet glide has some; a Bandai walk has none."""
    cmu = estimate_motion_root(read_bvh(cmu_dir / "131_02.bvh")).metrics()
    assert cmu["contact_ambiguity"]["spike_steps"] > 0
    walk = estimate_motion_root(read_bvh(bandai_dir / "dataset-2_walk_normal_001.bvh"))
    assert walk.metrics()["contact_ambiguity"]["spike_steps"] == 0
