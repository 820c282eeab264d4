"""Contacts, sub-frame events and the root path of a constructed 30 fps sprint."""

from __future__ import annotations

import numpy as np
import pytest

from fpca_robot.motion.contact_phases import ambiguous_frames, stance_phases
from fpca_robot.motion.contact_scales import ScaleRules, contact_scales, leg_length
from fpca_robot.motion.contacts import ContactInputError, runs
from fpca_robot.motion.relative_contacts import (
    pelvis_relative_contacts,
    refine_contacts,
    smoothed_path,
    thresholds,
)
from fpca_robot.motion.root import estimate_root
from fpca_robot.motion.root_estimate import root_metrics

FPS = 30.0


def sprint(speed: float = 9.0, step_s: float = 0.22, contact_s: float = 0.09,
           duration_s: float = 2.4, offset_s: float = 0.013) -> tuple[
               np.ndarray, np.ndarray, list[list[float]], np.ndarray]:
    """A sprint sampled at 30 fps, Y up, along +Z, with known continuous-time contacts.

    Each foot is still on its toe (the heel 5 cm up) from touch-down ``td`` to lift-off
    ``td + contact_s``, under the root at mid-stance; the feet alternate every ``step_s``,
    so every step has a flight of ``step_s - contact_s`` (0.13 s, about four frames, a
    third of the time and more). In swing the foot goes to its next footprint on an arc,
    slowing to 70 % of its mean speed at both ends. Event times do not fall on frames.

    Returns:
        ``(rel, root, touchdowns, stance)``: foot points relative to the root (T, 2, 2, 3),
        the root (T, 3), per foot the true touch-down times [frames], true stance flags at
        frames (T, 2).
    """
    n = int(duration_s * FPS)
    t = np.arange(n) / FPS
    root = np.stack([0.02 * np.sin(2 * np.pi * t / (2 * step_s)),
                     0.95 + 0.03 * np.cos(2 * np.pi * t / step_s), speed * t], axis=1)
    toe = np.zeros((n, 2, 3))
    stance = np.zeros((n, 2), dtype=bool)
    tds: list[list[float]] = [[], []]
    for f in range(2):
        starts = np.arange(-3, int(duration_s / step_s) + 3) * step_s + offset_s
        starts = starts[f::2]
        toe[:, f, 0] = 0.1 if f == 0 else -0.1
        for a, b in zip(starts[:-1], starts[1:], strict=True):
            x0, x1 = speed * (a + contact_s / 2), speed * (b + contact_s / 2)
            on = (t >= a) & (t < a + contact_s)
            toe[on, f, 2] = x0
            stance[on, f] = True
            sw = (t >= a + contact_s) & (t < b)
            u = (t[sw] - a - contact_s) / (b - a - contact_s)
            toe[sw, f, 2] = x0 + (x1 - x0) * (u - 0.3 * np.sin(2 * np.pi * u) / (2 * np.pi))
            toe[sw, f, 1] = 0.35 * np.sin(np.pi * u)
            if 0 < a * FPS < n - 1:
                tds[f].append(a * FPS)
    feet = np.stack([toe + [0.0, 0.05, -0.2], toe], axis=2)
    return feet - root[:, None, None, :], root, tds, stance


def detect(rel: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pelvis-relative contacts, refined once, and the root estimated from them."""
    first = pelvis_relative_contacts(rel, FPS)
    est = estimate_root(rel, first, FPS)
    stance = refine_contacts(rel, est.root, FPS)
    return first, stance, estimate_root(rel, stance, FPS).root


def test_sprint_touchdowns_within_one_frame_and_flights() -> None:
    rel, root, tds, truth = sprint()
    first, stance, est = detect(rel)
    flight = ~truth.any(axis=1)
    assert flight.mean() > 1 / 3  # the sprint flies more than a third of the time
    for f in range(2):
        found = [a for a, _, on in runs(stance[:, f]) if on and a > 0]
        assert len(found) == len(tds[f]), (found, tds[f])
        assert np.max(np.abs(np.array(found) - np.array(tds[f]))) < 1.0
    # every flight phase of the truth is found, none invented
    found_fl = [r for r in runs(~stance.any(axis=1)) if r[2]]
    true_fl = [r for r in runs(flight) if r[2]]
    assert len(found_fl) == len(true_fl)
    # sub-frame touch-downs along the path the contacts were detected on
    th = thresholds(rel, FPS)
    path = smoothed_path(est, FPS)
    phases = stance_phases(rel + path[:, None, None, :], stance, FPS, th[0], th[1], first)
    for f in range(2):
        # from the second frame on (the first step has no step before it to compare)
        sub = [p.touchdown for p in phases if p.foot == f and p.touchdown is not None
               and p.start >= 2]
        err = np.abs(np.array(sub) - np.array([t for t in tds[f] if t > 1]))
        assert err.max() < 0.5 and np.median(err) < 0.3, err
        assert all(0.0 <= p.confidence <= 1.0 for p in phases)
    m = root_metrics(est, root, up=1)
    assert m["root_error_m_per_m"] < 0.02


@pytest.mark.parametrize("speed", [1.4, 3.5, 9.0])
def test_thresholds_follow_the_speed_and_the_leg(speed: float) -> None:
    rel, root, _, _ = sprint(speed=speed)
    v = np.full(len(root), speed)
    sc = contact_scales(rel, v, FPS)
    assert leg_length(rel) == pytest.approx(np.median(np.linalg.norm(rel[:, :, 0], axis=-1)
                                                       .max(axis=1)))
    floor = ScaleRules().froude_on * np.sqrt(9.81 * sc.leg_length_m)
    assert sc.params.speed_on == pytest.approx(floor)
    np.testing.assert_allclose(sc.speed_scale, max(1.0, ScaleRules().travel_on * speed / floor))
    # a taller body has proportionally higher height thresholds
    tall = contact_scales(rel * 1.2, v, FPS)
    assert tall.params.height_on == pytest.approx(1.2 * sc.params.height_on)
    # faster motion allows shorter stances, never below one frame
    assert sc.params.min_stance_s * FPS >= 1.0 - 1e-9
    assert contact_scales(rel, v * 3, FPS).params.min_stance_s <= sc.params.min_stance_s


def test_ambiguity_counts_disagreements_and_hysteresis_band() -> None:
    rel, root, _, truth = sprint()
    world = rel + root[:, None, None, :]
    th = thresholds(rel, FPS)
    base = ambiguous_frames(world, truth, FPS, th[0], th[1])
    other = truth.copy()
    other[10:13, 0] = ~other[10:13, 0]
    amb = ambiguous_frames(world, truth, FPS, th[0], th[1], other)
    assert amb[10:13, 0].all() and (amb & ~base).sum() == 3
    with pytest.raises(ContactInputError, match="second stance flags"):
        ambiguous_frames(world, truth, FPS, th[0], th[1], other[:, :1])
    with pytest.raises(ContactInputError, match="scale rule travel_on"):
        ScaleRules(travel_on=0.0)


def test_wider_hysteresis_does_not_stretch_stances() -> None:
    rel, _, _, truth = sprint()
    edges = []
    for hyst in (1.5, 1.8, 2.5):
        stance = pelvis_relative_contacts(rel, FPS, rules=ScaleRules(hysteresis=hyst))
        edges.append([(a, b) for f in range(2) for a, b, on in runs(stance[:, f])
                      if on and 1 < a and b < len(rel) - 1])   # phases inside the clip
    assert edges[0] == edges[1] == edges[2]
    # and the stances are no longer than the true ones (landing and push-off stay free)
    inner = sum(b - a for f in range(2) for a, b, on in runs(truth[:, f])
                if on and 1 < a and b < len(rel) - 1)
    assert sum(b - a for a, b in edges[2]) <= inner + 2
