"""Root translation of a human motion, rebuilt from its foot contacts.

The foot points (heel and toe of each foot) are taken relative to the pelvis, in a
world-oriented frame, so the input's own root translation plays no part in the estimate
(:func:`fpca_robot.motion.root.estimate_root`); where the input has one, it is the ground truth the
estimate is measured against. Stance phases are detected from the same pelvis-relative
points (:mod:`fpca_robot.motion.relative_contacts`: a stance foot moves backward relative to the
pelvis at the travel speed), then once more along the estimate, so the input's root path does
not reach the estimate through the contacts either; detecting them on the world paths
along the input's root (``contacts="input root"``) is kept for comparison.

- Human motions: the heel point is the ankle joint, the toe point the toe joint of the
  skeleton's naming convention (:mod:`fpca_robot.motion.skeletons`); positions in metres, Y up.
  The feet of mocap skeletons roll (:mod:`fpca_robot.motion.rolling`): each joint's height above the
  sole is its measured height above the foot's lowest joint in stance
  (:func:`fpca_robot.motion.root.sole_offsets`) plus :data:`HUMAN_ROLL_RADIUS_M`, and the ankle
  joint's orientation turns the foot (:data:`ROLL_RADII` per naming convention).
- Robot trajectories use the same estimate on the MuJoCo model's foot sites
  (:mod:`fpca_robot.robot.root_estimate`).

Contact thresholds are not fixed metres and metres per second: they follow the clip's
leg length, travel speed and frame rate (:mod:`fpca_robot.motion.contact_scales`), so the same rules
serve a 0.7 m/s shuffle and a 10 m/s sprint at 30 fps. Each stance phase is reported
with its sub-frame touch-down and lift-off and a confidence, and the frames where the
contacts stay ambiguous are counted, with how far apart the root paths from the first
and the final contacts are (:attr:`RootResult.ambiguity_root_m`).

Metrics (:func:`root_metrics`): ``root_error_m_per_m`` is the mean over frames of the
horizontal distance between the estimated and the true root, both starting at the true
first position, divided by the true root's horizontal path length; ``max_root_error_m``
is the largest such distance.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from fpca_robot.motion.contact_phases import StancePhase, ambiguous_frames, stance_phases
from fpca_robot.motion.contact_scales import GRAVITY, ScaleRules, contact_scales, leg_length
from fpca_robot.motion.contacts import ContactParams, detect_foot_contacts, runs
from fpca_robot.motion.kinematics import global_transforms, to_y_up_metres
from fpca_robot.motion.motion import Motion
from fpca_robot.motion.relative_contacts import (
    guessed_path,
    pelvis_relative_contacts,
    refine_contacts,
    smoothed_path,
    thresholds,
)
from fpca_robot.motion.roles import detect_roles
from fpca_robot.motion.root import (
    RootEstimate,
    RootInputError,
    RootParams,
    estimate_root,
    lowest_point_root,
    sole_offsets,
)

__all__ = [
    "CONTACT_SOURCES",
    "ContactSource",
    "HUMAN_ROLL_RADIUS_M",
    "ROLL_RADII",
    "ROOT_CONTACT_PARAMS",
    "RootResult",
    "WORLD_SCALE_RULES",
    "estimate_from_points",
    "estimate_motion_root",
    "human_foot_points",
    "human_foot_rotations",
    "motion_with_root",
    "root_metrics",
]

FloatArray = NDArray[np.float64]

ROOT_CONTACT_PARAMS = ContactParams(speed_on=0.3, speed_off=0.5)
"""Fixed contact thresholds on world foot paths of a walk: stricter speeds than the
detector's defaults, so that a foot still sliding at touch-down or pushing off is not yet
(no longer) pinned. The default is :data:`WORLD_SCALE_RULES` instead."""

WORLD_SCALE_RULES = ScaleRules(froude_on=0.1, travel_on=0.08)
"""Scaled thresholds (:mod:`fpca_robot.motion.contact_scales`) on world foot paths along a known
root: the stance foot is still there up to the mocap's noise and its roll, so the still speed
is about 0.6 times that along a guessed path (0.3 m/s for a 0.8 m leg walking)."""

HUMAN_ROLL_RADIUS_M = 0.03
"""Height of a human foot's lowest joint (the toe joint) above the sole when the foot is
flat [m]: the radius with which the ball of the foot rolls about that joint at push-off.
One value for every skeleton and gait. The Bandai skeleton's toe joint stands 4.25 cm
above its floor, and fitting the radius to each clip's double support (both feet must
give the same root) finds 3.2-5.3 cm (median 4.5); but the toes stay partly flat while
the heel rises, so the joint advances less than a wheel's hub would, and 3 cm follows the
mocap roots best on the Bandai walks and runs taken together
(``benchmarks/root_accuracy.py --sweep``). With the pelvis-relative contacts the walks
still do best at 3 cm (0.10 cm/m median on the normal walks), the runs at 4.5 (0.67
against 1.48 cm/m at 3); the walks' tighter bound keeps 3."""

ROLL_RADII: Mapping[str, float | None] = MappingProxyType({
    "bandai": HUMAN_ROLL_RADIUS_M, "cmu": HUMAN_ROLL_RADIUS_M, "builtin": None})
"""Default rolling radius [m] per naming convention (:mod:`fpca_robot.motion.skeletons`); ``None``
pins the lowest foot joint. The built-in demo skeleton's motions are posed by pinning
points of its sole (:mod:`fpca_robot.demo.gait_root`), so they are estimated the same way;
a convention not listed rolls with :data:`HUMAN_ROLL_RADIUS_M`."""

_FEET = ("left", "right")


@dataclass(frozen=True)
class RootResult:
    """A root estimate with its inputs and metrics.

    Attributes:
        estimate: the estimator's output (root path [m] in the project frame of the input:
            Y up for human motions, Z up for robot trajectories).
        points: world foot points along the estimated root [m], shape (T, 2, 2, 3).
        stance: stance flags per frame and foot (left, right), shape (T, 2).
        true_root: the input's own root path [m], shape (T, 3), or ``None``.
        up: index of the vertical axis.
        fps: frame rate [1/s].
        contacts_from: where the contacts were detected (:data:`ContactSource`):
            ``"pelvis-relative"``, ``"input root"`` or ``"baseline"``.
        phases: every stance phase with its sub-frame touch-down and lift-off and its
            confidence (:func:`fpca_robot.motion.contact_phases.stance_phases`).
        ambiguous: per frame and foot, whether the stance flag was ambiguous (only the
            hysteresis decided, or the two detection passes disagree), shape (T, 2).
        ambiguity_root_m: how far apart [m] (largest horizontal distance) the root paths
            from the first and the final contacts are: what the ambiguous contacts can
            cost; 0 for a single detection pass.
    """

    estimate: RootEstimate
    points: FloatArray
    stance: NDArray[np.bool_]
    true_root: FloatArray | None
    up: int
    fps: float
    contacts_from: str = "pelvis-relative"
    phases: tuple[StancePhase, ...] = ()
    ambiguous: NDArray[np.bool_] | None = None
    ambiguity_root_m: float = 0.0

    @property
    def root(self) -> FloatArray:
        """Estimated root path [m], shape (T, 3)."""
        return self.estimate.root

    def metrics(self) -> dict[str, Any]:
        """The JSON-ready summary: errors (``None`` without a true root), stance, flights."""
        out: dict[str, Any] = {"frames": int(self.stance.shape[0]), "fps": float(self.fps),
                               "contacts_from": self.contacts_from}
        if self.true_root is not None:
            out.update(root_metrics(self.root, self.true_root, self.up))
        else:
            out.update({"root_error_m_per_m": None, "max_root_error_m": None,
                        "path_length_m": None})
        out["stance_fraction"] = {name: float(self.stance[:, k].mean())
                                  for k, name in enumerate(_FEET)}
        out["flight_frames"] = int((~self.stance.any(axis=1)).sum())
        out["flights"] = sum(1 for _, _, on in runs(self.stance.any(axis=1)) if not on)
        out["footfalls"] = {name: [fr for fr, f, _ in self.estimate.footfalls if f == k]
                            for k, name in enumerate(_FEET)}
        out["feet"] = {name: self._foot_report(k) for k, name in enumerate(_FEET)}
        amb = (np.zeros(self.stance.shape, dtype=bool) if self.ambiguous is None
               else self.ambiguous)
        spikes = self.estimate.spikes
        out["contact_ambiguity"] = {"frames": int(amb.any(axis=1).sum()),
                                    "fraction": float(amb.any(axis=1).mean()),
                                    "root_m": float(self.ambiguity_root_m),
                                    "spike_steps": 0 if spikes is None else int(spikes.sum())}
        return out

    def _foot_report(self, foot: int) -> dict[str, Any]:
        """Stance phases, flights taken off from, sub-frame events and confidences."""
        mine = [p for p in self.phases if p.foot == foot]
        takeoffs = sum(1 for fl in self.estimate.flights
                       if self.stance[fl.takeoff, foot] and fl.takeoff > 0)
        return {"stance_phases": len(mine), "flights": takeoffs,
                "touchdowns": [None if p.touchdown is None else round(p.touchdown, 3)
                               for p in mine],
                "liftoffs": [None if p.liftoff is None else round(p.liftoff, 3)
                             for p in mine],
                "confidence": [round(p.confidence, 3) for p in mine],
                "ambiguous_frames": int(sum(p.ambiguous for p in mine))}


def root_metrics(estimate: FloatArray, truth: FloatArray, up: int) -> dict[str, Any]:
    """Horizontal error of a root path against the true one.

    Args:
        estimate: estimated root positions [m], shape (T, 3).
        truth: true root positions [m], shape (T, 3).
        up: index of the vertical axis (left out of the distances).

    Returns:
        ``{"root_error_m_per_m", "max_root_error_m", "path_length_m"}``; the first is
        ``None`` when the true root does not travel.
    """
    horiz = [k for k in range(3) if k != up]
    est = np.asarray(estimate, dtype=np.float64)
    tru = np.asarray(truth, dtype=np.float64)
    est = est - est[0] + tru[0]
    dist = np.linalg.norm((est - tru)[:, horiz], axis=1)
    length = float(np.linalg.norm(np.diff(tru[:, horiz], axis=0), axis=1).sum())
    return {"root_error_m_per_m": float(dist.mean() / length) if length > 1e-9 else None,
            "max_root_error_m": float(dist.max()),
            "path_length_m": length}


def human_foot_points(motion: Motion) -> tuple[FloatArray, FloatArray]:
    """World heel (ankle) and toe points and the pelvis path of a human motion.

    Args:
        motion: the motion; its skeleton must follow a known naming convention.

    Returns:
        ``(points, pelvis)``: points [m], Y up, shape (T, 2, 2, 3) (feet left, right;
        points heel, toe), and the pelvis positions [m], shape (T, 3).

    Raises:
        RetargetError: the skeleton matches no naming convention.
    """
    sk = motion.skeleton
    roles = detect_roles(sk, motion.name, motion)
    idx = [roles.index(r) for r in ("pelvis", "l_ankle", "l_toe", "r_ankle", "r_toe")]
    _, pos = global_transforms(motion)
    pts = to_y_up_metres(pos[:, idx], sk)
    return pts[:, 1:].reshape(-1, 2, 2, 3), pts[:, 0]


def human_foot_rotations(motion: Motion) -> FloatArray:
    """World orientation of each foot (the ankle joint's frame) in the project frame.

    Args:
        motion: the motion; its skeleton must follow a known naming convention.

    Returns:
        Rotation matrices (local to world, Y up), shape (T, 2, 3, 3) (feet left, right).

    Raises:
        RetargetError: the skeleton matches no naming convention.
    """
    sk = motion.skeleton
    roles = detect_roles(sk, motion.name, motion)
    rot, _ = global_transforms(motion)
    feet = rot[:, [roles.index("l_ankle"), roles.index("r_ankle")]]
    # Each column (a local axis in world coordinates) goes through the change of frame.
    cols = to_y_up_metres(np.swapaxes(feet, -1, -2), sk) / sk.unit_m
    return np.asarray(np.swapaxes(cols, -1, -2), dtype=np.float64)


ContactSource = Literal["pelvis-relative", "input root", "baseline"]
"""Where stance is detected: ``"pelvis-relative"`` from the feet's motion relative to the
pelvis alone (:mod:`fpca_robot.motion.relative_contacts`, then refined once along the estimate; the
default: the input's root path plays no part), ``"input root"`` on the world foot paths
along the input's own root path (the truth reaches the estimate through the contacts;
for comparison), ``"baseline"`` on the paths along the lowest-point baseline."""

CONTACT_SOURCES: tuple[str, ...] = ("pelvis-relative", "input root", "baseline")


def estimate_from_points(rel: FloatArray, initial: FloatArray, fps: float, up: int,
              true_root: FloatArray | None, params: RootParams | None,
              contact_params: ContactParams | None, contacts: str,
              rotations: FloatArray | None = None, roll_radius: float = 0.0,
              rules: ScaleRules | None = None, spikes: bool = True) -> RootResult:
    """Root estimate from foot points relative to the pelvis (human or robot).

    Args:
        rel: heel and toe points relative to the pelvis, world-oriented [m], shape
            (T, 2, 2, 3) (feet left, right; points heel, toe).
        initial: pelvis position of the first frame [m], shape (3,).
        fps: frame rate [1/s].
        up: index of the vertical axis (1 Y up, 2 Z up).
        true_root: the input's own pelvis path [m], shape (T, 3), or ``None``.
        params: estimator parameters; defaults when ``None``.
        contact_params: fixed contact thresholds; ``None`` scales them to the clip.
        contacts: where stance is detected (:data:`ContactSource`).
        rotations: foot orientations, shape (T, 2, 3, 3), for rolling feet; ``None`` pins.
        roll_radius: height of the lowest foot point above the sole [m] when rolling.
        rules: the scaling rules of the contact thresholds; the defaults when ``None``.
        spikes: replace stance steps that jump away from their neighbours (a capture's
            jerks, :mod:`fpca_robot.motion.root_spikes`); off for exact kinematics, whose
            pinned steps are the feet's own motion and must stay pinned.
    """
    if contacts not in CONTACT_SOURCES:
        raise RootInputError(f"contact source {contacts!r}: expected one of "
                             f"{', '.join(CONTACT_SOURCES)}")

    # a stance step no still foot gives is judged against the still speed of a standing body
    spike_floor = (rules or ScaleRules()).froude_on * np.sqrt(GRAVITY * leg_length(rel, up)) \
        if spikes else None

    def run(stance: NDArray[np.bool_]) -> RootEstimate:
        offsets = None if rotations is None else sole_offsets(rel, stance, up) + roll_radius
        return estimate_root(rel, stance, fps, up=up, initial=initial, params=params,
                             offsets=offsets, rotations=rotations, spike_floor=spike_floor)

    def detect(path: FloatArray, cp: ContactParams | None
               ) -> tuple[NDArray[np.bool_], tuple[ContactParams, FloatArray | None]]:
        world = rel + path[:, None, None, :]
        scale = None
        if cp is None:
            horiz = [k for k in range(3) if k != up]
            speed = np.linalg.norm(np.gradient(path[:, horiz], axis=0), axis=1) * fps
            sc = contact_scales(rel, speed, fps, up=up, rules=WORLD_SCALE_RULES)
            cp, scale = sc.params, sc.speed_scale
        return np.stack([detect_foot_contacts(world[:, f, 0], world[:, f, 1], fps, up=up,
                                              params=cp, speed_scale=scale).stance
                         for f in range(2)], axis=1), (cp, scale)

    first: NDArray[np.bool_] | None = None
    ambiguity = 0.0
    if contacts == "pelvis-relative":
        stance = pelvis_relative_contacts(rel, fps, up=up, params=contact_params,
                                          rules=rules)
        th = thresholds(rel, fps, up=up, params=contact_params, rules=rules)
        path = guessed_path(rel, fps, up=up)
        if stance.any():
            first = stance
            first_root = run(first).root
            path = smoothed_path(first_root, fps, up=up)
            stance = refine_contacts(rel, first_root, fps, up=up, params=contact_params,
                                     rules=rules)
    elif contacts == "input root":
        if true_root is None:
            raise RootInputError("contacts from the input root asked for, but the input "
                                 "has no root path")
        path = true_root
        stance, th = detect(path, contact_params)
    else:
        path = lowest_point_root(rel, up=up)
        path[:, up] -= rel[0, ..., up].min()
        stance, th = detect(path, contact_params)
    est = run(stance)
    world = rel + path[:, None, None, :]
    if first is not None:
        horiz = [k for k in range(3) if k != up]
        ambiguity = float(np.linalg.norm((first_root - est.root)[:, horiz], axis=1).max())
    phases = tuple(stance_phases(world, stance, fps, th[0], th[1], first))
    amb = ambiguous_frames(world, stance, fps, th[0], th[1], first)
    return RootResult(est, rel + est.root[:, None, None, :], stance, true_root, up, fps,
                      contacts, phases, amb, ambiguity)


def estimate_motion_root(motion: Motion, *, params: RootParams | None = None,
                         contact_params: ContactParams | None = None,
                         roll_radius: float | Literal["convention"] | None = "convention",
                         contacts: ContactSource = "pelvis-relative",
                         contact_rules: ScaleRules | None = None) -> RootResult:
    """Rebuild a human motion's root path from its foot contacts.

    Args:
        motion: the motion (its root path is the ground truth of the metrics).
        params: estimator parameters; defaults when ``None``.
        contact_params: fixed contact thresholds; when ``None`` they are scaled to the
            clip's leg length, speed and frame rate (:mod:`fpca_robot.motion.contact_scales`; on
            world paths with :data:`WORLD_SCALE_RULES`).
        roll_radius: height of the toe joint above the sole [m] (the feet roll, see
            :data:`HUMAN_ROLL_RADIUS_M`); ``None`` pins the lowest foot joint instead;
            ``"convention"`` takes the skeleton's default from :data:`ROLL_RADII`.
        contacts: where stance is detected (:data:`ContactSource`); by default from the
            feet's motion relative to the pelvis, so the motion's root path is not used.
        contact_rules: the dimensionless rules of the scaled pelvis-relative thresholds
            (:class:`fpca_robot.motion.contact_scales.ScaleRules`); defaults when ``None``.

    Returns:
        The estimate, in metres, Y up, starting at the motion's first pelvis position.

    Raises:
        RetargetError: unknown skeleton naming; ContactInputError or RootInputError for
            degenerate input (too few frames, no stance anywhere).
    """
    world, pelvis = human_foot_points(motion)
    rel = world - pelvis[:, None, None, :]
    if roll_radius == "convention":
        conv = detect_roles(motion.skeleton, motion.name, motion).convention
        roll_radius = ROLL_RADII.get(conv, HUMAN_ROLL_RADIUS_M)
    if roll_radius is None:
        return estimate_from_points(rel, pelvis[0], motion.fps, 1, pelvis, params, contact_params,
                         contacts, rules=contact_rules)
    if isinstance(roll_radius, str) or not (np.isfinite(roll_radius) and roll_radius >= 0):
        raise RootInputError(f"roll radius {roll_radius!r}: expected a non-negative number "
                             "of metres")
    return estimate_from_points(rel, pelvis[0], motion.fps, 1, pelvis, params, contact_params,
                     contacts, rotations=human_foot_rotations(motion), roll_radius=roll_radius,
                     rules=contact_rules)


def _file_frame(points_m: FloatArray, motion: Motion) -> FloatArray:
    """Points [m] in the project frame back in the motion's file frame and unit."""
    sk = motion.skeleton
    pts = np.asarray(points_m, dtype=np.float64)
    if sk.up_axis == "Z":
        pts = pts @ np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    return np.asarray(pts / sk.unit_m, dtype=np.float64)


def motion_with_root(motion: Motion, root: FloatArray, name: str | None = None) -> Motion:
    """The motion with its pelvis following ``root`` instead of its own path.

    The whole body is shifted per frame (through the root joint's translation) so that the
    pelvis lands on ``root``; rotations are unchanged.

    Args:
        motion: the motion.
        root: pelvis positions [m] in the project frame (Y up), shape (T, 3).
        name: name of the new motion; the old one when ``None``.
    """
    _, pelvis = human_foot_points(motion)
    root = np.asarray(root, dtype=np.float64)
    if root.shape != pelvis.shape:
        raise ValueError(f"root path has shape {root.shape}, expected {pelvis.shape}")
    shift = _file_frame(root - pelvis, motion)
    tr = motion.translations.copy()
    tr[:, 0] += shift
    return motion.with_frames(motion.rotations, tr, name=name)
