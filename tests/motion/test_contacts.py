from __future__ import annotations

import numpy as np
import pytest

from fpca_robot.motion.contacts import (
    ContactInputError,
    ContactParams,
    detect_foot_contacts,
    point_contact,
    runs,
)


def point_path(n: int, stances: list[tuple[int, int]], stride: float, clearance: float,
               *, start: float = 0.0, lateral: float = 0.0, base: float = 0.0,
               slowdown: float = 0.3) -> np.ndarray:
    """A foot point (T, 3), Y up, walking along +Z.

    Still during each stance ``[a, b)``; in swing it travels ``stride`` forward on an arc
    of height ``clearance``, slowing to ``1 - slowdown`` of its mean speed at the ends.
    """
    z = np.empty(n)
    y = np.full(n, base)
    pos = start
    edges = [(a, b) for a, b in stances]
    prev_end = None
    for k, (a, b) in enumerate(edges):
        if k == 0 and a > 0:  # swing into the first stance
            s = (np.arange(0, a) - (-1)) / (a + 1)
            z[:a] = pos - stride * (1 - (s - slowdown * np.sin(2 * np.pi * s) / (2 * np.pi)))
            y[:a] = base + clearance * np.sin(np.pi * s)
        if prev_end is not None:
            t = np.arange(prev_end, a)
            s = (t - (prev_end - 1)) / (a - (prev_end - 1))
            z[prev_end:a] = pos + stride * (s - slowdown * np.sin(2 * np.pi * s) / (2 * np.pi))
            y[prev_end:a] = base + clearance * np.sin(np.pi * s)
            pos += stride
        z[a:b] = pos
        prev_end = b
    if prev_end is not None and prev_end < n:
        t = np.arange(prev_end, n)
        s = (t - (prev_end - 1)) / (n - prev_end + 8)
        z[prev_end:] = pos + stride * (s - slowdown * np.sin(2 * np.pi * s) / (2 * np.pi))
        y[prev_end:] = base + clearance * np.sin(np.pi * s)
    return np.stack([np.full(n, lateral), y, z], axis=1)


def foot(n: int, stances: list[tuple[int, int]], stride: float, clearance: float,
         base: float = 0.0, **kw: float) -> tuple[np.ndarray, np.ndarray]:
    """Heel and toe: the heel strikes first and lifts first (foot roll)."""
    heel = point_path(n, [(a, b - 3) for a, b in stances], stride, clearance,
                      base=base + 0.08, **kw)
    toe = point_path(n, [(a + 2, b) for a, b in stances], stride, clearance * 0.7,
                     start=0.15, base=base + 0.03, **kw)
    return heel, toe


def gait(n: int, period: int, stance: int, first: int) -> list[tuple[int, int]]:
    """Stance intervals ``[a, b)`` every ``period`` frames; the one before ``first`` is
    clipped at frame 0, so every swing has its normal length."""
    return [(max(a, 0), min(a + stance, n)) for a in range(first - period, n, period)
            if a + stance > 0]


def assert_footfalls(found: list[int], stances: list[tuple[int, int]]) -> None:
    expected = [a for a, _ in stances if a > 0]
    assert len(found) == len(expected), (found, expected)
    assert np.max(np.abs(np.array(found) - np.array(expected))) <= 1, (found, expected)


@pytest.mark.parametrize(("name", "fps", "period", "stance", "stride", "clearance"), [
    ("walk", 30.0, 33, 20, 1.3, 0.15),
    ("walk_120fps", 120.0, 132, 80, 1.3, 0.15),
    ("shuffle", 30.0, 32, 22, 0.5, 0.05),
    ("run", 30.0, 23, 7, 2.4, 0.35),
])
def test_constructed_gaits_recover_footfalls(name: str, fps: float, period: int, stance: int,
                                             stride: float, clearance: float) -> None:
    n = 6 * period
    left = gait(n, period, stance, first=5)
    right = gait(n, period, stance, first=5 + period // 2)
    res_l = detect_foot_contacts(*foot(n, left, stride, clearance, base=0.37), fps)
    res_r = detect_foot_contacts(*foot(n, right, stride, clearance, base=0.37, lateral=-0.2),
                                 fps)
    assert_footfalls(res_l.footfalls, left)
    assert_footfalls(res_r.footfalls, right)
    truth = np.zeros(n, bool)
    for a, b in left:
        truth[a:b] = True
    # touch-downs are sharp; a slow lift-off can lag by up to two frames
    assert np.mean(res_l.stance != truth) < 0.08
    flight = ~(res_l.stance | res_r.stance)
    if name == "run":
        # 23-frame cycle, 7-frame stances: two flight phases of ~4 frames per cycle.
        flights = [r for r in runs(flight) if r[2] and 0 < r[0] and r[1] < n]
        assert len(flights) >= 8
        assert all(2 <= b - a <= 6 for a, b, _ in flights)
    else:
        assert not flight[period:-period].any()


def test_z_up_and_a_sloped_floor() -> None:
    n, period = 200, 33
    stances = gait(n, period, 20, first=8)
    heel, toe = foot(n, stances, 1.3, 0.15)
    slope = 0.04 * heel[:, 2]  # the floor rises 4 cm per metre walked
    heel[:, 1] += slope
    toe[:, 1] += 0.04 * toe[:, 2]
    # express in a Z-up frame: (x, y, z) -> (x, -z, y)
    to_z = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    res = detect_foot_contacts(heel @ to_z.T, toe @ to_z.T, 30.0, up=2)
    assert_footfalls(res.footfalls, stances)


def test_hysteresis_keeps_noisy_stances_whole() -> None:
    rng = np.random.default_rng(3)
    n, period = 6 * 132, 132
    stances = gait(n, period, 80, first=20)
    heel, toe = foot(n, stances, 1.3, 0.15)
    heel += rng.normal(0, 0.0007, heel.shape)
    toe += rng.normal(0, 0.0007, toe.shape)
    res = detect_foot_contacts(heel, toe, 120.0)
    assert_footfalls(res.footfalls, stances)
    stance_runs = [r for r in runs(res.stance) if r[2]]
    assert len(stance_runs) == len(stances)


def test_point_contact_hysteresis_thresholds() -> None:
    # a still point that rises slowly: contact until it passes height_off, not height_on
    h = np.concatenate([np.zeros(10), np.linspace(0, 0.1, 41)])
    p = np.stack([np.zeros_like(h), h, np.zeros_like(h)], axis=1)
    prm = ContactParams(height_on=0.02, height_off=0.05, speed_on=1.0, speed_off=2.0)
    c = point_contact(p, 30.0, params=prm, ground=0.0)
    assert c[: 10 + 20].all()  # up to 5 cm
    assert not c[10 + 21:].any()


def test_a_foot_held_in_the_air_is_not_a_contact() -> None:
    n = 150
    stances = [(0, 40), (110, 150)]
    heel, toe = foot(n, stances, 0.0, 0.3)
    # between the stances the foot rises, holds still 30 cm up for 30 frames, comes down
    lift = np.concatenate([np.linspace(0, 0.3, 8), np.full(54, 0.3), np.linspace(0.3, 0, 9)])
    heel[39:110, 1] = 0.08 + lift
    toe[39:110, 1] = 0.03 + lift
    res = detect_foot_contacts(heel, toe, 30.0)
    assert not res.stance[45:105].any()
    assert_footfalls(res.footfalls, stances)


@pytest.mark.parametrize(("heel", "toe", "fps", "fragment"), [
    (np.zeros((10, 2)), np.zeros((10, 3)), 30.0, "shape (10, 2)"),
    (np.zeros((10, 3)), np.zeros((9, 3)), 30.0, "expected the same"),
    (np.full((10, 3), np.nan), np.zeros((10, 3)), 30.0, "NaN"),
    (np.zeros((10, 3)), np.zeros((10, 3)), 0.0, "frame rate"),
])
def test_bad_input(heel: np.ndarray, toe: np.ndarray, fps: float, fragment: str) -> None:
    with pytest.raises(ContactInputError, match=fragment.replace("(", r"\(").replace(")", r"\)")):
        detect_foot_contacts(heel, toe, fps)


def test_bad_params() -> None:
    with pytest.raises(ContactInputError, match="hysteresis reversed"):
        ContactParams(height_on=0.05, height_off=0.01)
    with pytest.raises(ContactInputError, match="speed_on"):
        ContactParams(speed_on=-1.0)
    with pytest.raises(ValueError):
        detect_foot_contacts(np.zeros((5, 3)), np.zeros((5, 3)), 30.0, up=3)
