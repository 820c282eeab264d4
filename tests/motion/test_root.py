from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fpca_robot.cli import main
from fpca_robot.motion.bvh import read_bvh
from fpca_robot.motion.contacts import ContactInputError, detect_foot_contacts
from fpca_robot.motion.relative_contacts import (
    guessed_path,
    pelvis_relative_contacts,
    refine_contacts,
    travel_velocity,
)
from fpca_robot.motion.rolling import rolling_steps, rotation_increments
from fpca_robot.motion.root import (
    RootInputError,
    RootParams,
    estimate_root,
    lowest_point_root,
    sole_offsets,
    stance_confidence,
)
from fpca_robot.motion.root_estimate import (
    CONTACT_SOURCES,
    HUMAN_ROLL_RADIUS_M,
    ROOT_CONTACT_PARAMS,
    estimate_motion_root,
    human_foot_points,
    human_foot_rotations,
    motion_with_root,
    root_metrics,
)
from fpca_robot.robot.root_estimate import (
    estimate_trajectory_root,
    robot_foot_points,
    trajectory_with_root,
)
from fpca_robot.robot.trajectory import Trajectory, load_trajectory, save_trajectory

G = 9.81
FOOT = 0.2  # heel-to-toe length [m]


class Gait:
    """A constructed gait, Y up, walking along +Z: feet, stance flags and the true root."""

    def __init__(self, feet: np.ndarray, stance: np.ndarray, root: np.ndarray, fps: float,
                 footfalls: list[list[int]]):
        self.feet = feet  # (T, 2, 2, 3) world heel/toe points
        self.stance = stance  # (T, 2)
        self.root = root  # (T, 3)
        self.fps = fps
        self.footfalls = footfalls  # per foot, touch-down frames inside the clip

    @property
    def rel(self) -> np.ndarray:
        return self.feet - self.root[:, None, None, :]


def _gait(n: int, cycle: int, stance_len: int, stride: float, *, fps: float = 100.0,
          rise: float = 0.0, clearance: float = 0.1) -> tuple[np.ndarray, np.ndarray,
                                                              list[list[int]], list[float]]:
    """Feet (T, 2, 2, 3) and stance (T, 2) for alternating footsteps.

    Foot f (0 left, 1 right) is in stance on frames ``[o + k cycle, o + k cycle +
    stance_len)`` with ``o = f cycle / 2``; footstep j (in time order, both feet) is at
    ``z = j stride / 2`` and height ``j rise``. Swing moves linearly in z on an arc.
    """
    half = cycle // 2
    feet = np.zeros((n, 2, 2, 3))
    stance = np.zeros((n, 2), dtype=bool)
    falls: list[list[int]] = [[], []]
    levels: list[float] = []
    for f in range(2):
        steps = [(f * half + k * cycle, j) for k, j in
                 zip(range(-2, n // cycle + 3), range(-4 + f, 10**6, 2), strict=False)]
        x = 0.1 if f == 0 else -0.1
        for (a, j), (a2, j2) in zip(steps[:-1], steps[1:], strict=False):
            b = a + stance_len
            z0, z1 = j * stride / 2, j2 * stride / 2
            h0, h1 = j * rise, j2 * rise
            for t in range(max(a, 0), min(a2, n)):
                if t < b:
                    z, y = z0, h0
                    stance[t, f] = True
                else:
                    u = (t - b + 1) / (a2 - b + 1)
                    z = z0 + (z1 - z0) * u
                    y = h0 + (h1 - h0) * u + clearance * np.sin(np.pi * u)
                feet[t, f, 0] = (x, y, z)
                feet[t, f, 1] = (x, y, z + FOOT)
            if 0 < a < n:
                falls[f].append(a)
                levels.append(h0)
    return feet, stance, falls, levels


def constructed_walk(*, rise: float = 0.0) -> Gait:
    """A walk at 100 fps: 1 s cycles, 60 % stance, double support; stairs if ``rise``."""
    n, cycle, fps = 400, 100, 100.0
    feet, stance, falls, _ = _gait(n, cycle, 60, 1.2, rise=rise)
    t = np.arange(n)
    v = 1.2 / cycle  # [m/frame]
    root = np.stack([0.04 * np.sin(2 * np.pi * t / cycle),
                     0.9 + 0.02 * np.cos(4 * np.pi * t / cycle) + rise * t / (cycle / 2),
                     v * t + 0.03 * np.sin(4 * np.pi * t / cycle)], axis=1)
    return Gait(feet, stance, root, fps, falls)


def constructed_run() -> Gait:
    """A run at 100 fps: 0.7 s cycles, 25 stance frames per foot, flight between."""
    n, cycle, s_len, fps = 350, 70, 25, 100.0
    stride = 2.8
    feet, stance, falls, _ = _gait(n, cycle, s_len, stride, clearance=0.2)
    v = stride / cycle  # constant horizontal speed [m/frame]
    t = np.arange(n)
    y_to = 0.9
    y = np.full(n, y_to)
    support = stance.any(axis=1)
    for f in range(2):
        for a in range(f * cycle // 2 - cycle, n, cycle):
            s = np.arange(max(a, 0), min(a + s_len, n))
            y[s] = y_to - 0.05 * np.sin(np.pi * (s - a) / (s_len - 1))
    # ballistic arcs between the last stance frame and the landing frame
    for a in range(n - 1):
        if support[a] and not support[a + 1]:
            b = a + 1
            while b < n and not support[b]:
                b += 1
            dur = (b - a) / fps
            tau = (np.arange(a, min(b + 1, n)) - a) / fps
            y[a:min(b + 1, n)] = y_to + 0.5 * G * dur * tau - 0.5 * G * tau ** 2
    root = np.stack([np.zeros(n), y, v * t], axis=1)
    return Gait(feet, stance, root, fps, falls)


def test_walk_reproduces_the_root_exactly() -> None:
    g = constructed_walk()
    est = estimate_root(g.rel, g.stance, g.fps, initial=g.root[0])
    np.testing.assert_allclose(est.root, g.root, atol=1e-9)
    assert est.flights == []
    # stance feet do not move in the world
    world = est.root[:, None, None, :] + g.rel
    for f in range(2):
        s = g.stance[:, f]
        steady = s[1:] & s[:-1]
        moved = np.linalg.norm(np.diff(world[:, f, 0], axis=0), axis=1)[steady]
        assert moved.max() < 1e-9


def test_default_start_puts_the_lowest_foot_on_the_floor() -> None:
    g = constructed_walk()
    est = estimate_root(g.rel, g.stance, g.fps)
    expected = g.root - g.root[0] * np.array([1.0, 0.0, 1.0])
    np.testing.assert_allclose(est.root, expected, atol=1e-9)
    np.testing.assert_allclose(est.ground[np.isfinite(est.ground)], 0.0, atol=1e-9)


def test_run_flights_are_ballistic_and_continuous() -> None:
    g = constructed_run()
    est = estimate_root(g.rel, g.stance, g.fps, initial=g.root[0])
    assert len(est.flights) >= 8
    last = est.flights[-1]
    assert not last.landed and last.landing == g.stance.shape[0] - 1  # ends in the air
    np.testing.assert_allclose(est.root[:last.takeoff + 1], g.root[:last.takeoff + 1],
                               atol=1e-9)
    # the unfinished flight at the end keeps the take-off velocity under gravity
    tail = est.root[last.takeoff:]
    acc = np.diff(tail[:, 1], n=2) * g.fps ** 2
    np.testing.assert_allclose(acc, -G, atol=1e-6)
    dt = 1.0 / g.fps
    for fl in est.flights:
        if not fl.landed:
            continue
        arc = est.root[fl.takeoff:fl.landing + 1]
        acc = np.diff(arc, n=2, axis=0) / dt ** 2
        np.testing.assert_allclose(acc[:, 1], -G, atol=1e-6)
        np.testing.assert_allclose(acc[:, [0, 2]], 0.0, atol=1e-6)
        # continuous at take-off and landing: the arc starts and ends where the stance
        # phases put the root, and its steps there match the stance steps
        v_in = est.root[fl.takeoff] - est.root[fl.takeoff - 1]
        v_arc = arc[1] - arc[0]
        np.testing.assert_allclose(v_arc[[0, 2]], v_in[[0, 2]], atol=1e-9)
        assert abs(v_arc[1] - v_in[1]) < 0.05  # [m/frame] no jump in height


def test_run_with_a_wrong_landing_height_is_still_continuous() -> None:
    g = constructed_run()
    ground = np.full(g.stance.shape, np.nan)
    fl_frame = next(f for f in g.footfalls[1] if f > 100)
    ground[fl_frame, 1] = 0.1  # a landing on a 10 cm platform
    est = estimate_root(g.rel, g.stance, g.fps, initial=g.root[0], landing_ground=ground)
    flight = next(f for f in est.flights if f.landing == fl_frame)
    assert est.ground[fl_frame, 1] == pytest.approx(0.1)
    # the arc lands 10 cm higher, exactly at the landing frame, and stays there
    assert est.root[fl_frame, 1] - g.root[fl_frame, 1] == pytest.approx(0.1, abs=1e-9)
    assert est.root[flight.takeoff, 1] == pytest.approx(g.root[flight.takeoff, 1], abs=1e-9)
    np.testing.assert_allclose(est.root[fl_frame:fl_frame + 20, 1] - 0.1,
                               g.root[fl_frame:fl_frame + 20, 1], atol=1e-9)


def test_stairs_each_footfall_sets_the_ground() -> None:
    rise = 0.15
    g = constructed_walk(rise=rise)
    est = estimate_root(g.rel, g.stance, g.fps, initial=g.root[0])
    np.testing.assert_allclose(est.root, g.root, atol=1e-9)
    heights = sorted(h for _, _, h in est.footfalls)
    steps = np.round(np.array(heights) / rise, 6)
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)
    assert heights[-1] - heights[0] == pytest.approx(rise * (len(heights) - 1), abs=1e-6)


@pytest.mark.parametrize("make", [constructed_walk, constructed_run,
                                  lambda: constructed_walk(rise=0.15)],
                         ids=["walk", "run", "stairs"])
def test_detected_contacts_recover_footfalls_and_root(make: Callable[[], Gait]) -> None:
    g = make()
    stance = np.stack([detect_foot_contacts(g.feet[:, f, 0], g.feet[:, f, 1], g.fps,
                                            params=ROOT_CONTACT_PARAMS).stance
                       for f in range(2)], axis=1)
    for f in range(2):
        found = [int(i) + 1 for i in np.flatnonzero(~stance[:-1, f] & stance[1:, f])]
        assert len(found) == len(g.footfalls[f])
        assert all(abs(a - b) <= 1 for a, b in zip(found, g.footfalls[f], strict=True))
    est = estimate_root(g.rel, stance, g.fps, initial=g.root[0])
    m = root_metrics(est.root, g.root, up=1)
    assert m["max_root_error_m"] < 0.02
    assert m["root_error_m_per_m"] < 0.005


@pytest.mark.parametrize("make", [constructed_walk, constructed_run,
                                  lambda: constructed_walk(rise=0.15)],
                         ids=["walk", "run", "stairs"])
def test_pelvis_relative_contacts_need_no_root(make: Callable[[], Gait]) -> None:
    g = make()
    stance = pelvis_relative_contacts(g.rel, g.fps)
    for f in range(2):
        found = [int(i) + 1 for i in np.flatnonzero(~stance[:-1, f] & stance[1:, f])]
        assert len(found) == len(g.footfalls[f])
        assert all(abs(a - b) <= 1 for a, b in zip(found, g.footfalls[f], strict=True))
    est = estimate_root(g.rel, stance, g.fps, initial=g.root[0])
    again = refine_contacts(g.rel, est.root, g.fps)
    assert (again != stance).mean() < 0.01
    m = root_metrics(estimate_root(g.rel, again, g.fps, initial=g.root[0]).root, g.root, 1)
    assert m["root_error_m_per_m"] < 0.005 and m["max_root_error_m"] < 0.02
    # the travel velocity follows the body along +Z, and the guessed path has no height
    v = travel_velocity(g.rel, g.fps)
    true_speed = np.diff(g.root[:, 2]).mean() * g.fps
    assert 1.0 < np.median(v[:, 2]) / true_speed < 1.4  # an upper envelope
    np.testing.assert_allclose(guessed_path(g.rel, g.fps)[:, 1], 0.0)


def test_pelvis_relative_contacts_reject_bad_input() -> None:
    rel = np.zeros((10, 2, 2, 3))
    with pytest.raises(ContactInputError, match="expected \\(T >= 2, feet, points"):
        pelvis_relative_contacts(rel[:, :, :1], 30.0)
    bad = rel.copy()
    bad[4, 1, 0, 2] = np.nan
    with pytest.raises(ContactInputError, match="NaN or infinity at frame 4"):
        pelvis_relative_contacts(bad, 30.0)
    with pytest.raises(ContactInputError, match="frame rate"):
        pelvis_relative_contacts(rel, 0.0)
    with pytest.raises(ContactInputError, match="root path must be finite"):
        refine_contacts(rel, np.zeros((9, 3)), 30.0)
    # feet that do not move relative to the pelvis stand: both in stance throughout
    assert pelvis_relative_contacts(rel, 30.0).all()


def test_double_support_blend_favours_the_confident_lower_foot() -> None:
    n = 20
    rel = np.zeros((n, 2, 1, 3))
    rel[:, :, 0, 1] = -0.9
    rel[:, 1, 0, 1] = -0.9 + 0.01  # right foot 1 cm higher
    rel[:, 1, 0, 2] = -0.001 * np.arange(n)  # and sliding: it asks the root to move
    stance = np.ones((n, 2), dtype=bool)
    est = estimate_root(rel, stance, 30.0, params=RootParams(confidence_ramp_s=0.0))
    share = np.exp(-0.01 / RootParams().load_softness)
    np.testing.assert_allclose(est.weights[:, 1], share / (1 + share))
    np.testing.assert_allclose(np.diff(est.root[:, 2]), 0.001 * share / (1 + share))
    flat = estimate_root(rel, stance, 30.0, params=RootParams(confidence_ramp_s=0.0,
                                                                load_softness=0.0))
    np.testing.assert_allclose(np.diff(flat.root[:, 2]), 0.0005)


def _pitch(angle: np.ndarray) -> np.ndarray:
    """Rotations about +X (a foot pitching heel-up while walking along +Z), (T, 3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros((len(angle), 3, 3))
    out[:, 0, 0] = 1.0
    out[:, 1, 1], out[:, 1, 2], out[:, 2, 1], out[:, 2, 2] = c, -s, s, c
    return out


def rolling_stance(radius: float = 0.04, n: int = 30) -> tuple[np.ndarray, np.ndarray,
                                                                np.ndarray, np.ndarray]:
    """One foot rolling over the ball of the foot, the other in swing, Y up, along +Z.

    The toe joint is the hub of a wheel of ``radius`` [m] touching the floor; the foot
    pitches heel-up by 0.6 rad, so the joint advances ``radius * 0.6`` while no point of
    the sole slides. The ankle sits 0.13 m behind and 0.08 m above the toe joint (in the
    foot frame; the foot starts slightly pitched, so the toe joint is its lowest point).

    Returns:
        ``(rel, stance, rotations, root)``: points relative to the root (T, 2, 2, 3),
        stance (T, 2), foot orientations (T, 2, 3, 3), the true root (T, 3).
    """
    theta = np.linspace(0.05, 0.65, n)
    rot = _pitch(theta)
    toe = np.stack([np.full(n, 0.1), np.full(n, radius), radius * theta], axis=1)
    ankle = toe + np.einsum("tij,j->ti", rot, [0.0, 0.08, -0.13])
    t = np.arange(n)
    root = np.stack([0.02 * np.sin(t / 5), 0.9 + 0.01 * np.cos(t / 4), 0.035 * t], axis=1)
    world = np.zeros((n, 2, 2, 3))
    world[:, 0, 0], world[:, 0, 1] = ankle, toe
    world[:, 1] = world[:, 0] + np.array([-0.2, 0.3, 0.0])  # the other foot, in the air
    world[:, 1, :, 2] += 0.05 * t[:, None]
    stance = np.zeros((n, 2), dtype=bool)
    stance[:, 0] = True
    return world - root[:, None, None, :], stance, np.stack([rot, rot], axis=1), root


def test_rolling_increments_match_scipy() -> None:
    from scipy.spatial.transform import Rotation
    rng = np.random.default_rng(3)
    rots = Rotation.random(50, random_state=rng).as_matrix()
    ours = rotation_increments(rots)
    ref = (Rotation.from_matrix(rots[1:]) * Rotation.from_matrix(rots[:-1]).inv()).as_rotvec()
    np.testing.assert_allclose(ours, ref, atol=1e-9)
    # a wheel of radius 0.05 turning by 0.2 rad about +X advances 0.01 along +Z
    steps = rolling_steps(_pitch(np.array([0.0, 0.2]))[:, None], np.array([[0.05]]), up=1)
    np.testing.assert_allclose(steps[0, 0], [0.0, 0.0, 0.01], atol=1e-12)


def test_a_rolling_foot_moves_the_root_exactly() -> None:
    radius = 0.04
    rel, stance, rot, root = rolling_stance(radius)
    off = np.array([[0.08 + radius, radius], [0.08 + radius, radius]])
    est = estimate_root(rel, stance, 30.0, initial=root[0], offsets=off, rotations=rot)
    np.testing.assert_allclose(est.root, root, atol=1e-9)
    # pinning the toe joint instead falls short by exactly the rolled distance
    pinned = estimate_root(rel, stance, 30.0, initial=root[0], offsets=off)
    np.testing.assert_allclose(root[-1, 2] - pinned.root[-1, 2], radius * 0.6, atol=1e-9)
    # joints on the sole (zero offsets) do not roll: the rotations change nothing
    flat = estimate_root(rel, stance, 30.0, initial=root[0], rotations=rot)
    np.testing.assert_allclose(flat.root, pinned.root - (pinned.root[0] - flat.root[0]),
                               atol=1e-9)
    with pytest.raises(RootInputError, match="foot rotations must be finite"):
        estimate_root(rel, stance, 30.0, offsets=off, rotations=rot[:, :1])


def test_flight_velocity_is_the_mean_of_take_off_and_landing() -> None:
    n, fps = 20, 30.0
    v1, v2 = 0.10, 0.14  # root speed [m/frame] before take-off and after landing
    z = np.concatenate([v1 * np.arange(6), v1 * 5 + 0.12 * np.arange(1, 5),
                        v1 * 5 + 0.48 + v2 * np.arange(1, 11)])
    root = np.stack([np.zeros(n), np.full(n, 0.9), z], axis=1)
    stance = np.zeros((n, 1), dtype=bool)
    stance[:6] = stance[10:] = True
    world = np.zeros((n, 1, 1, 3))
    world[10:, 0, 0, 2] = z[10] + 0.3  # the foot lands ahead of the root
    world[4:10, 0, 0, 1] = 0.2  # and is in the air in between
    est = estimate_root(world - root[:, None, None, :], stance, fps, initial=root[0],
                        params=RootParams(takeoff_window_s=1 / fps))
    (flight,) = est.flights
    assert (flight.takeoff, flight.landing) == (5, 10)
    assert flight.velocity[2] == pytest.approx(0.5 * (v1 + v2) * fps)
    np.testing.assert_allclose(np.diff(est.root[5:11, 2]), 0.5 * (v1 + v2), atol=1e-12)


def test_foot_rotations_carry_the_toe_offset(bandai_dir: Path) -> None:
    for up in ("Y", "Z"):
        motion = read_bvh(bandai_dir / "dataset-2_walk_normal_002.bvh", up_axis=up)
        world, _ = human_foot_points(motion)
        rot = human_foot_rotations(motion)
        sk = motion.skeleton
        for f, side in enumerate("LR"):
            # the toe joint's offset in the foot's frame (file axes, every frame's own)
            local = motion.translations[:, sk.index(f"Toes_{side}")] * sk.unit_m
            toe = world[:, f, 0] + np.einsum("tij,tj->ti", rot[:, f], local)
            np.testing.assert_allclose(toe, world[:, f, 1], atol=1e-9)


def test_sole_offsets_and_their_use() -> None:
    g = constructed_walk()
    rel = g.rel.copy()
    rel[:, :, 0, 1] += 0.08  # the heel point is an ankle joint, 8 cm above the sole
    off = sole_offsets(rel, g.stance)
    np.testing.assert_allclose(off, [[0.08, 0.0], [0.08, 0.0]], atol=1e-9)
    est = estimate_root(rel, g.stance, g.fps, initial=g.root[0], offsets=off)
    np.testing.assert_allclose(est.root, g.root, atol=1e-9)
    with pytest.raises(RootInputError, match="sole offsets have shape"):
        estimate_root(rel, g.stance, g.fps, offsets=np.zeros(3))


def test_stance_confidence_ramps_inside_stance_only() -> None:
    s = np.array([0, 1, 1, 1, 1, 1, 0, 1, 1], dtype=bool)
    c = stance_confidence(s, 2.0)
    np.testing.assert_allclose(c, [0, 0.5, 1, 1, 1, 0.5, 0, 0.5, 1])


def test_lowest_point_baseline_pins_the_lowest_point() -> None:
    rel = np.zeros((3, 2, 1, 3))
    rel[:, 0, 0] = [(0, -0.9, 0.0), (0, -0.9, -0.1), (0, -0.8, -0.3)]
    rel[:, 1, 0] = [(0, -0.85, 0.0), (0, -0.95, 0.5), (0, -0.9, 0.2)]
    base = lowest_point_root(rel, initial=(1.0, 0.9, 2.0))
    # frame 0 -> 1: left is lowest, moved -0.1; frame 1 -> 2: right is lowest, moved -0.3
    np.testing.assert_allclose(base, [(1.0, 0.9, 2.0), (1.0, 0.9, 2.1), (1.0, 0.85, 2.4)])


@pytest.mark.parametrize("bad, message", [
    (dict(points=np.zeros((10, 2, 3, 2))), "expected \\(T, feet, points, 3\\)"),
    (dict(stance=np.ones((9, 2), dtype=bool)), "stance flags have shape"),
    (dict(stance=np.zeros((10, 2), dtype=bool)), "no foot is in stance"),
    (dict(fps=0.0), "frame rate"),
    (dict(points=np.full((10, 2, 2, 3), np.nan)), "NaN or infinity at frame 0"),
    (dict(up=3), "up axis"),
])
def test_bad_input_is_named(bad: dict[str, Any], message: str) -> None:
    args = dict(points=np.zeros((10, 2, 2, 3)), stance=np.ones((10, 2), dtype=bool),
                fps=30.0, up=1)
    args.update(bad)
    with pytest.raises(RootInputError, match=message):
        estimate_root(args["points"], args["stance"], args["fps"], up=args["up"])
    with pytest.raises(RootInputError, match="root parameter gravity"):
        RootParams(gravity=-1.0)


# --- real clips ---------------------------------------------------------------------

def _error(path: Path, roll_radius: float | None = HUMAN_ROLL_RADIUS_M,
           contacts: str = "pelvis-relative") -> float:
    result = estimate_motion_root(read_bvh(path), roll_radius=roll_radius,
                                  contacts=contacts)  # type: ignore[arg-type]
    return float(result.metrics()["root_error_m_per_m"])


def _baseline(path: Path) -> float:
    world, pelvis = human_foot_points(read_bvh(path))
    base = lowest_point_root(world - pelvis[:, None, None, :], initial=pelvis[0])
    return float(root_metrics(base, pelvis, 1)["root_error_m_per_m"])


@pytest.mark.parametrize("clip", ["001", "004", "007"])
def test_bandai_runs_under_8_cm_per_m(bandai_dir: Path, clip: str) -> None:
    path = bandai_dir / f"dataset-2_run_normal_{clip}.bvh"
    err = _error(path)
    assert err < 0.04  # 0.4-1.5 cm/m on the ten Bandai runs, contacts without the root
    assert err < _baseline(path) / 5  # the baseline has no flight phases
    # contacts detected along the true root: 0.3-1.0 cm/m
    assert _error(path, contacts="input root") < 0.02


@pytest.mark.parametrize("clip", ["001", "007", "012", "020"])
def test_bandai_normal_walks_under_1_cm_per_m(bandai_dir: Path, clip: str) -> None:
    # Pinning the lowest foot joint falls about 2 % of the distance short (the joints
    # travel while their feet roll: 0.8-1.5 cm/m); rolling feet measure 0.05-0.16 cm/m on
    # the 24 normal walks.
    path = bandai_dir / f"dataset-2_walk_normal_{clip}.bvh"
    err = _error(path)
    assert err < 0.005  # 0.05-0.16 cm/m on the 24 walks; 0.06-0.19 with the true root
    assert err < _error(path, roll_radius=None) / 3
    assert err < _baseline(path) / 3


@pytest.mark.parametrize("clip", ["walk_elderly_001", "walk_exhausted_001"])
def test_bandai_slow_walks_under_1_cm_per_m(bandai_dir: Path, clip: str) -> None:
    assert _error(bandai_dir / f"dataset-2_{clip}.bvh") < 0.005


def test_bad_roll_radius_is_named(bandai_dir: Path) -> None:
    motion = read_bvh(bandai_dir / "dataset-2_walk_normal_001.bvh")
    with pytest.raises(RootInputError, match="roll radius -0.01"):
        estimate_motion_root(motion, roll_radius=-0.01)


def test_builtin_skeleton_pins_its_joints_by_default() -> None:
    from fpca_robot.demo.family import generate_clip
    motion = generate_clip("walk", seed=0, n_cycles=3)
    default = estimate_motion_root(motion)
    np.testing.assert_allclose(default.root, estimate_motion_root(motion,
                                                                  roll_radius=None).root)
    # 2.7 cm/m: the demo walk nearly stops in double support, which the travel-speed
    # envelope does not follow; 0.2 cm/m with contacts along the true root
    assert default.metrics()["root_error_m_per_m"] < 0.04
    assert estimate_motion_root(motion, contacts="input root").metrics()[
        "root_error_m_per_m"] < 0.01


def test_default_estimate_ignores_the_input_root(bandai_dir: Path) -> None:
    motion = read_bvh(bandai_dir / "dataset-2_run_normal_002.bvh")
    _, pelvis = human_foot_points(motion)
    t = np.linspace(0.0, 1.0, len(pelvis))[:, None]
    # a mean-travel root, as a synthesizer writes: a straight line at constant speed
    other = pelvis[0] + t * (pelvis[-1] - pelvis[0]) + [0.0, 0.3, 0.0]
    first = estimate_motion_root(motion)
    second = estimate_motion_root(motion_with_root(motion, other))
    np.testing.assert_array_equal(first.stance, second.stance)
    np.testing.assert_allclose(second.root - second.root[0], first.root - first.root[0],
                               atol=1e-6)
    assert first.metrics()["contacts_from"] == "pelvis-relative"
    # with contacts along the input root, the distorted root changes the contacts
    truth = estimate_motion_root(motion_with_root(motion, other), contacts="input root")
    assert truth.metrics()["contacts_from"] == "input root"
    assert (truth.stance != first.stance).any()


def test_bad_contact_source_is_named(bandai_dir: Path) -> None:
    motion = read_bvh(bandai_dir / "dataset-2_walk_normal_001.bvh")
    assert CONTACT_SOURCES == ("pelvis-relative", "input root", "baseline")
    with pytest.raises(RootInputError, match="contact source 'truth'"):
        estimate_motion_root(motion, contacts="truth")  # type: ignore[arg-type]


def test_cmu_walk(cmu_dir: Path) -> None:
    result = estimate_motion_root(read_bvh(cmu_dir / "131_01.bvh"))
    m = result.metrics()
    assert m["root_error_m_per_m"] < 0.03  # 1.8 cm/m; 1.3 with contacts along the root
    assert 0.4 < m["stance_fraction"]["left"] < 0.95


def test_motion_with_root_moves_the_pelvis(bandai_dir: Path) -> None:
    motion = read_bvh(bandai_dir / "dataset-2_run_normal_002.bvh")
    result = estimate_motion_root(motion)
    moved = motion_with_root(motion, result.root)
    _, pelvis = human_foot_points(moved)
    np.testing.assert_allclose(pelvis, result.root, atol=1e-9)
    again = estimate_motion_root(moved).metrics()
    assert again["root_error_m_per_m"] < 0.002  # its stance feet no longer slide


# --- robot trajectories ---------------------------------------------------------------

@pytest.fixture(scope="module")
def op3_model() -> Any:
    from fpca_robot.robot import load_robot
    from sim.model import load_model
    return load_model(load_robot("op3").mjcf_path)


def _standing(op3_model: Any, n: int = 30) -> Trajectory:
    from sim.model import hinge_joint_names
    names = hinge_joint_names(op3_model)
    pos = np.tile([0.3, -0.2, 0.25], (n, 1))
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    return Trajectory.from_samples(np.zeros((n, len(names))), names, 30.0, pos, quat)


def test_robot_sites_are_relative_to_the_pelvis(op3_model: Any) -> None:
    from sim.model import pelvis_height_on_floor
    traj = _standing(op3_model)
    rel = robot_foot_points(traj, op3_model)
    assert rel.shape == (30, 2, 2, 3)
    assert rel[0, 0, 0, 1] > 0 > rel[0, 1, 0, 1]  # left foot on +Y, right on -Y
    assert rel[0, 0, 1, 0] > rel[0, 0, 0, 0]  # toe ahead of heel (+X)
    height = pelvis_height_on_floor(op3_model, {})
    assert -rel[0, :, :, 2].min() == pytest.approx(height, abs=0.005)


def test_robot_standing_root_stays(op3_model: Any) -> None:
    traj = _standing(op3_model)
    result = estimate_trajectory_root(traj, op3_model)
    np.testing.assert_allclose(result.root, traj.root_pos, atol=1e-9)
    m = result.metrics()
    assert m["root_error_m_per_m"] is None and m["max_root_error_m"] == pytest.approx(0.0)
    assert m["stance_fraction"] == {"left": 1.0, "right": 1.0}
    assert m["flight_frames"] == 0
    out = trajectory_with_root(traj, result.root + 1.0)
    np.testing.assert_allclose(out.root_pos, traj.root_pos + 1.0)


def test_robot_without_root_pos_starts_on_the_floor(op3_model: Any) -> None:
    from sim.model import pelvis_height_on_floor
    stand = _standing(op3_model)
    traj = Trajectory(stand.t, stand.q, stand.joint_names, stand.fps, None, stand.root_quat)
    result = estimate_trajectory_root(traj, op3_model)
    assert result.metrics()["root_error_m_per_m"] is None
    assert result.metrics()["contacts_from"] == "pelvis-relative"
    with pytest.raises(RootInputError, match="has no root path"):
        estimate_trajectory_root(traj, op3_model, contacts="input root")
    base = estimate_trajectory_root(traj, op3_model, contacts="baseline")
    np.testing.assert_allclose(base.root, result.root, atol=1e-9)
    np.testing.assert_allclose(result.root[:, :2], 0.0, atol=1e-9)
    np.testing.assert_allclose(result.root[:, 2], pelvis_height_on_floor(op3_model, {}),
                               atol=0.005)


# --- command line -----------------------------------------------------------------------

def test_cli_json_on_a_clip(bandai_dir: Path, tmp_path: Path,
                            capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "fixed.bvh"
    clip = bandai_dir / "dataset-2_run_normal_003.bvh"
    assert main(["root", str(clip), "--json", "-o", str(out)]) == 0
    report = json.loads(capsys.readouterr().out)
    for key in ("root_error_m_per_m", "max_root_error_m", "stance_fraction",
                "flight_frames"):
        assert key in report
    assert 0 < report["root_error_m_per_m"] < 0.08
    assert report["flight_frames"] > 10
    assert set(report["stance_fraction"]) == {"left", "right"}
    feet = report["feet"]
    assert set(feet) == {"left", "right"}
    for foot in feet.values():
        n = foot["stance_phases"]
        assert n >= 2 and len(foot["confidence"]) == len(foot["touchdowns"]) == n
        assert all(0.0 <= c <= 1.0 for c in foot["confidence"])
        inner = [t for t in foot["touchdowns"] if t is not None]
        assert inner == sorted(inner)
        # each sub-frame touch-down lies in the frame step before a footfall frame
        side = "left" if foot is feet["left"] else "right"
        for t, frame in zip(inner, report["footfalls"][side], strict=False):
            assert frame - 1 <= t <= frame
    # every flight took off from one foot or both
    assert feet["left"]["flights"] + feet["right"]["flights"] >= report["flights"] - 1
    amb = report["contact_ambiguity"]
    assert 0 <= amb["frames"] <= report["frames"] and 0.0 <= amb["fraction"] <= 1.0
    assert amb["root_m"] >= 0.0
    fixed = read_bvh(out)
    assert fixed.n_frames == report["frames"]


def test_cli_trajectory(op3_model: Any, tmp_path: Path,
                        capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "stand.npz"
    save_trajectory(src, _standing(op3_model))
    out = tmp_path / "out.npz"
    assert main(["root", str(src), "--robot", "op3", "-o", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["kind"] == "trajectory" and report["flight_frames"] == 0
    np.testing.assert_allclose(load_trajectory(out).root_pos, _standing(op3_model).root_pos,
                               atol=1e-9)


@pytest.mark.parametrize("name, text", [
    ("broken.bvh", "HIERARCHY\nROOT Hips\n{\n"),
    ("clip.txt", "not a motion"),
    ("traj.npz", "not an archive"),
])
def test_cli_bad_input_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                               name: str, text: str) -> None:
    path = tmp_path / name
    path.write_text(text)
    out = tmp_path / ("out" + Path(name).suffix)
    assert main(["root", str(path), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("fpca-robot root: error:") and err.count("\n") == 1
    assert "Traceback" not in err
    assert not out.exists()


def test_cli_missing_file_and_wrong_output(tmp_path: Path, bandai_dir: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["root", str(tmp_path / "nope.bvh")]) == 2
    clip = bandai_dir / "dataset-2_walk_normal_001.bvh"
    assert main(["root", str(clip), "-o", str(tmp_path / "x.npz")]) == 2
    assert not (tmp_path / "x.npz").exists()
    assert "expected a .bvh file" in capsys.readouterr().err


def test_cli_help_teaches(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["root", "--help"])
    text = capsys.readouterr().out
    assert "examples:" in text and "root_error_m_per_m" in text


def test_motion_with_root_in_a_z_up_file_frame(bandai_dir: Path) -> None:
    motion = read_bvh(bandai_dir / "dataset-2_walk_normal_002.bvh", up_axis="Z")
    _, pelvis = human_foot_points(motion)
    target = pelvis + np.array([0.5, -0.2, 1.5]) * np.linspace(0, 1, len(pelvis))[:, None]
    _, moved = human_foot_points(motion_with_root(motion, target))
    np.testing.assert_allclose(moved, target, atol=1e-9)
