"""Root translation from foot contacts: stance feet do not slide, flights are ballistic.

Array-only. The input is, per frame, the contact points of each foot (for example heel
and toe) *relative to the pelvis* in a world-oriented frame (the pelvis orientation
applied, its translation removed), in metres, and per foot whether it is in stance. The
pelvis orientation, hence the heading, is already in those points; only the translation
is estimated.

- **Stance.** A foot's contact point is the lowest of its points (chosen softly if asked;
  heights optionally first lowered by each point's height above the sole). The contact
  point stays where it touched down: the root moves by minus the contact point's motion
  relative to the pelvis. With both feet in stance the two feet's answers are blended,
  weighted by their stance confidence, which ramps up after touch-down and down before
  lift-off and is lower for the foot whose contact point is higher (still landing, or
  rolling off its toe).
- **Rolling.** Given each foot's orientation, a stance foot rolls instead of pivoting on
  a fixed point: its contact point's joint advances by its height above the sole times
  the foot's turn (:mod:`fpca_robot.motion.rolling`), as the hub of a wheel does. A heel joint
  rolling on the heel at touch-down and a toe joint rolling over the ball of the foot at push-off
  move forward in the world although no sole point slides; pinning the joint instead
  shortens every step.
- **Ground.** Each footfall sets the local ground height under that foot (the contact
  point's height at touch-down), so stairs need no calibration; the root's vertical
  position is the stance foot's ground plus the pelvis height over its contact point.
- **Flight.** Without a foot in stance the root follows a ballistic path: horizontal
  velocity constant (the mean stance velocity just before take-off and just after
  landing: a push-off step alone overshoots, a landing step alone falls short), vertical
  under gravity with the take-off vertical velocity solved so that the path lands at the
  landing height at the landing frame; the path is continuous at take-off and at
  landing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.errors import FpcaRobotError
from fpca_robot.motion.contacts import runs
from fpca_robot.motion.rolling import rolling_steps
from fpca_robot.motion.root_spikes import spike_steps

__all__ = [
    "Flight",
    "RootEstimate",
    "RootInputError",
    "RootParams",
    "estimate_root",
    "lowest_point_root",
    "sole_offsets",
    "stance_confidence",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class RootInputError(FpcaRobotError, ValueError):
    """Foot points, stance flags or estimator parameters are malformed."""


@dataclass(frozen=True)
class RootParams:
    """Parameters of the root estimator.

    Attributes:
        gravity: gravitational acceleration of the flight phases [m/s^2].
        contact_softness: temperature of the soft choice of a foot's lowest point [m];
            0 picks the lowest point outright.
        load_softness: with both feet in stance, a foot whose contact point is this much
            higher (relative to the pelvis) than the other's has its confidence divided
            by e [m]: the foot flat on the ground carries the load, one rolling off its toe
            or still landing less; 0 ignores the heights.
        confidence_ramp_s: a stance foot's confidence rises from touch-down and falls
            towards lift-off over this time [s]; 0 gives every stance frame full weight.
        takeoff_window_s: a flight's horizontal velocity is the mean root velocity over
            this much stance before take-off and this much after landing (one side only
            for a flight at an end of the clip) [s].
    """

    gravity: float = 9.81
    contact_softness: float = 0.0
    load_softness: float = 0.005
    confidence_ramp_s: float = 0.1
    takeoff_window_s: float = 0.03

    def __post_init__(self) -> None:
        for key, value in vars(self).items():
            if not (np.isfinite(value) and value >= 0):
                raise RootInputError(f"root parameter {key} = {value!r}: expected a "
                                     "non-negative number")


class Flight(NamedTuple):
    """One flight phase of a :class:`RootEstimate`.

    Attributes:
        takeoff: last frame with a foot in stance before the flight (the path starts there).
        landing: first frame with a foot in stance after it, or ``T - 1`` when the clip ends
            in flight (the path ends there).
        velocity: velocity of the flight path at take-off [m/s], shape (3,), in the
            input's axes; its horizontal part (the mean stance velocity next to the
            flight) holds through the flight.
        landed: whether the flight ends with a landing inside the clip.
    """

    takeoff: int
    landing: int
    velocity: FloatArray
    landed: bool


class RootEstimate(NamedTuple):
    """Result of :func:`estimate_root`.

    Attributes:
        root: root (pelvis) positions [m], shape (T, 3).
        weights: per frame, each foot's share of the support, shape (T, F); rows sum to 1
            in support frames and are 0 in flight.
        contact: per frame, each foot's contact point relative to the pelvis [m],
            shape (T, F, 3).
        ground: per frame, the local ground height under each foot's current (or last)
            stance [m], shape (T, F); NaN before the foot's first stance.
        support: per frame, whether some foot carries the root, shape (T,).
        footfalls: ``(frame, foot, ground height [m])`` of every touch-down, in frame order.
        flights: the flight phases.
        spikes: per frame step, whether a stance step jumped away from its neighbours and
            took their median velocity (``spike_floor``), shape (T-1,).
    """

    root: FloatArray
    weights: FloatArray
    contact: FloatArray
    ground: FloatArray
    support: BoolArray
    footfalls: list[tuple[int, int, float]]
    flights: list[Flight]
    spikes: BoolArray | None = None


def _check_inputs(points: ArrayLike, stance: ArrayLike, fps: float,
                  up: int) -> tuple[FloatArray, BoolArray]:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim == 3:
        p = p[:, :, None, :]
    if p.ndim != 4 or p.shape[-1] != 3 or p.shape[1] < 1 or p.shape[2] < 1:
        raise RootInputError(f"foot points have shape {p.shape}, expected (T, feet, points, 3)")
    s = np.asarray(stance)
    if s.shape != p.shape[:2]:
        raise RootInputError(f"stance flags have shape {s.shape}, expected {p.shape[:2]} "
                             "(T, feet) to match the foot points")
    if s.dtype != np.bool_ and not np.all((s == 0) | (s == 1)):
        raise RootInputError("stance flags must be booleans (or 0/1)")
    if not np.all(np.isfinite(p)):
        bad = int(np.argmax(~np.isfinite(p).reshape(p.shape[0], -1).all(axis=1)))
        raise RootInputError(f"foot points contain NaN or infinity at frame {bad}")
    if not (np.isfinite(fps) and fps > 0):
        raise RootInputError(f"frame rate {fps!r}: expected a positive number")
    if up not in (0, 1, 2):
        raise RootInputError(f"up axis index {up!r}: expected 0, 1 or 2")
    if p.shape[0] < 2:
        raise RootInputError(f"{p.shape[0]} frame(s): the root needs at least 2")
    if not s.any():
        raise RootInputError("no foot is in stance in any frame: nothing to pin the root to")
    return p, s.astype(bool)


def stance_confidence(stance: ArrayLike, ramp_frames: float) -> FloatArray:
    """Per frame, how much a stance foot is trusted, in (0, 1], and 0 in swing.

    Inside each stance phase the confidence rises linearly from touch-down and falls
    linearly towards lift-off over ``ramp_frames`` frames; a phase that touches an end of
    the clip is not ramped at that end.

    Args:
        stance: stance flags, shape (T,) or (T, F).
        ramp_frames: ramp length [frames]; 0 or less for no ramp.

    Returns:
        Confidences, the shape of ``stance``.
    """
    s = np.asarray(stance, dtype=bool)
    flat = s.reshape(s.shape[0], -1)
    out = np.zeros(flat.shape)
    n = flat.shape[0]
    for k in range(flat.shape[1]):
        for a, b, on in runs(flat[:, k]):
            if not on:
                continue
            if ramp_frames <= 0:
                out[a:b, k] = 1.0
                continue
            t = np.arange(a, b, dtype=np.float64)
            rise = np.inf if a == 0 else (t - a + 1) / ramp_frames
            fall = np.inf if b == n else (b - t) / ramp_frames
            out[a:b, k] = np.minimum(1.0, np.minimum(rise, fall))
    return out.reshape(s.shape)


def sole_offsets(points: ArrayLike, stance: ArrayLike, up: int = 1) -> FloatArray:
    """Height of each foot point above its foot's sole [m], measured in stance.

    The median, over a foot's stance frames, of each point's height above the foot's
    lowest point; a point on the sole gets 0, an ankle joint its height over the sole.

    Args:
        points: foot points relative to the pelvis [m], shape (T, F, P, 3).
        stance: stance flags, shape (T, F).
        up: index of the vertical axis.

    Returns:
        Offsets [m], shape (F, P).
    """
    p = np.asarray(points, dtype=np.float64)
    s = np.asarray(stance, dtype=bool)
    h = p[..., up]
    out = np.zeros(h.shape[1:])
    for f in range(h.shape[1]):
        rows = h[s[:, f], f] if s[:, f].any() else h[:, f]
        out[f] = np.median(rows - rows.min(axis=1, keepdims=True), axis=0)
    return out


def _contact_weights(h: FloatArray, softness: float) -> FloatArray:
    """Soft choice of the lowest point per foot: weights over axis -1 summing to 1."""
    low = h.min(axis=-1, keepdims=True)
    if softness <= 0:
        w = (h == low).astype(np.float64)
    else:
        w = np.exp(-(h - low) / softness)
    return np.asarray(w / w.sum(axis=-1, keepdims=True), dtype=np.float64)


def _mean_velocity(steps: FloatArray, frames: list[int], fps: float) -> FloatArray:
    if not frames:
        return np.zeros(3)
    return np.asarray(steps[frames].mean(axis=0) * fps, dtype=np.float64)


def estimate_root(points: ArrayLike, stance: ArrayLike, fps: float, *, up: int = 1,
                  initial: ArrayLike | None = None, params: RootParams | None = None,
                  offsets: ArrayLike | None = None, confidence: ArrayLike | None = None,
                  landing_ground: ArrayLike | None = None,
                  rotations: ArrayLike | None = None,
                  spike_floor: float | None = None) -> RootEstimate:
    """Root translation that keeps stance feet still, ballistic in flight.

    Args:
        points: contact points of each foot relative to the pelvis, world-oriented [m],
            shape (T, F, P, 3) (F feet, P points per foot, e.g. heel and toe), or
            (T, F, 3) for one point per foot.
        stance: per frame and foot, whether the foot is on the ground, shape (T, F).
        fps: frame rate [1/s].
        up: index of the vertical axis in the points.
        initial: root position at frame 0 [m], shape (3,); default: horizontally at the
            origin, vertically so that the lowest foot point is at height 0.
        params: estimator parameters; defaults when ``None``.
        offsets: height of each point above its foot's sole [m], shape (F, P), subtracted
            before the lowest point is chosen (:func:`sole_offsets` measures them); zero
            (points on the sole) when ``None``.
        confidence: stance confidence per frame and foot, shape (T, F), used where the foot
            is in stance; from :func:`stance_confidence` when ``None``. Either way it is
            then lowered for the higher foot (``params.load_softness``).
        landing_ground: measured ground height under each foot [m], shape (T, F), read at
            landings after a flight (NaN where unknown); without it a flight lands on the
            ground it took off from.
        rotations: orientation (local to world axes) of each foot, shape (T, F, 3, 3).
            When given, a stance foot rolls: its contact point moves in the world by the
            foot's turn about the sole below it, the point's offset (``offsets``) being
            its height above the sole; without it (or with zero offsets) the contact point
            is pinned.
        spike_floor: when given [m/s], a stance step that jumps away from its neighbours
            (:func:`fpca_robot.motion.root_spikes.spike_steps` with this floor speed) takes
            their median horizontal velocity instead.

    Returns:
        The root path and its diagnostics (:class:`RootEstimate`).

    Raises:
        RootInputError: malformed shapes, NaN points, bad rate or parameters, or no stance.
    """
    prm = params or RootParams()
    p, s = _check_inputs(points, stance, fps, up)
    n, n_feet = s.shape
    horiz = [k for k in range(3) if k != up]
    off = np.zeros(p.shape[1:3]) if offsets is None else np.asarray(offsets, dtype=np.float64)
    if off.shape != p.shape[1:3]:
        raise RootInputError(f"sole offsets have shape {off.shape}, expected {p.shape[1:3]}")
    rot = None
    if rotations is not None:
        rot = np.asarray(rotations, dtype=np.float64)
        if rot.shape != (*s.shape, 3, 3) or not np.all(np.isfinite(rot)):
            raise RootInputError(f"foot rotations must be finite with shape "
                                 f"{(*s.shape, 3, 3)}, got shape {rot.shape}")
    if confidence is None:
        conf = stance_confidence(s, prm.confidence_ramp_s * fps)
    else:
        conf = np.asarray(confidence, dtype=np.float64)
        if conf.shape != s.shape or not np.all(np.isfinite(conf)) or np.any(conf < 0):
            raise RootInputError(f"stance confidence must be finite and >= 0 with shape "
                                 f"{s.shape}, got shape {conf.shape}")
    land_g = None
    if landing_ground is not None:
        land_g = np.asarray(landing_ground, dtype=np.float64)
        if land_g.shape != s.shape:
            raise RootInputError(f"landing ground has shape {land_g.shape}, expected {s.shape}")

    sole_h = p[..., up] - off                                   # (T, F, P)
    w_pt = _contact_weights(sole_h, prm.contact_softness)       # (T, F, P)
    contact = np.einsum("tfp,tfpc->tfc", w_pt, p)               # (T, F, 3)
    contact_h = np.einsum("tfp,tfp->tf", w_pt, sole_h)          # sole height rel. pelvis
    base = np.where(s, np.maximum(conf, 1e-6), 0.0)
    # Step t (frame t -> t+1) of each foot: minus the motion of its contact point, the
    # point weights taken at the mean of both frames.
    w_mid = 0.5 * (w_pt[1:] + w_pt[:-1])
    foot_step = -np.einsum("tfp,tfpc->tfc", w_mid, np.diff(p, axis=0))
    if rot is not None:
        foot_step += rolling_steps(rot, np.einsum("tfp,fp->tf", w_mid, off), up)
    kept = s[1:] & s[:-1]                                       # (T-1, F) feet kept down
    supported: BoolArray = np.asarray(kept.any(axis=1), dtype=bool)
    step = np.zeros((n - 1, 3))
    step[supported] = (np.einsum("tf,tfc->tc", kept[supported], foot_step[supported])
                       / kept[supported].sum(axis=1, keepdims=True))   # provisional

    spikes, calm = (np.zeros(n - 1, dtype=bool), step) if spike_floor is None else \
        spike_steps(step, supported, fps, spike_floor, up=up)
    step[spikes] = calm[spikes]
    root = np.zeros((n, 3))
    ground = np.full((n, n_feet), np.nan)
    weights = np.zeros((n, n_feet))
    footfalls: list[tuple[int, int, float]] = []
    flights: list[Flight] = []
    window = max(1, int(round(prm.takeoff_window_s * fps)))

    lowest0 = float(np.min(np.where(s[0], contact_h[0], np.inf))) if s[0].any() \
        else float(contact_h[0].min())
    if initial is None:
        root[0, up] = -lowest0
    else:
        init = np.asarray(initial, dtype=np.float64).reshape(-1)
        if init.shape != (3,) or not np.all(np.isfinite(init)):
            raise RootInputError(f"initial root position {init.tolist()}: expected 3 "
                                 "finite numbers")
        root[0] = init
    current = np.where(s[0], root[0, up] + contact_h[0], np.nan)   # ground under each foot
    last_ground = root[0, up] + lowest0

    def load(t: int, feet: BoolArray) -> FloatArray:
        """Confidence of ``feet`` at frame ``t`` (the ramp, lowered for the higher foot)."""
        c = np.where(feet, base[t], 0.0)
        if prm.load_softness > 0 and feet.sum() > 1:
            above = np.where(feet, contact_h[t], 0.0)
            above = above - above[feet].min()
            c = np.where(feet, np.maximum(c * np.exp(-above / prm.load_softness), 1e-12), 0.0)
        return np.asarray(c, dtype=np.float64)

    def vertical(t: int, c: FloatArray, feet: BoolArray) -> float:
        """Root height at frame ``t`` from the grounds of ``feet``, weighted by ``c``."""
        wt = c[feet] / c[feet].sum()
        return float(np.sum(wt * (current[feet] - contact_h[t, feet])))

    conf_t = load(0, s[0])
    if s[0].any():
        weights[0] = conf_t / conf_t.sum()
    ground[0] = current
    t = 1
    while t < n:
        if supported[t - 1]:
            old = kept[t - 1]
            c_old = load(t, old)
            pair = np.where(old, np.minimum(conf_t, c_old), 0.0)
            step[t - 1] = pair @ foot_step[t - 1] / pair.sum()
            if spikes[t - 1]:
                step[t - 1, horiz] = calm[t - 1, horiz]
            root[t, horiz] = root[t - 1, horiz] + step[t - 1, horiz]
            y_pred = vertical(t, c_old, old)
            for f in np.flatnonzero(s[t] & ~old):
                current[f] = y_pred + contact_h[t, f]
                footfalls.append((t, int(f), float(current[f])))
            conf_t = load(t, s[t])
            root[t, up] = vertical(t, conf_t, s[t])
            weights[t] = conf_t / conf_t.sum()
            last_ground = float(np.mean(current[s[t]]))
            ground[t] = current
            t += 1
            continue
        # Flight: steps t-1 .. landing-1 carry no foot; frames a .. landing are ballistic.
        a = t - 1
        landing = t
        while landing < n - 1 and not supported[landing]:
            landing += 1
        landed = bool(s[landing].any())
        before = [k for k in range(a - 1, max(a - 1 - window, -1), -1) if supported[k]]
        after = [k for k in range(landing, min(landing + window, n - 1)) if supported[k]]
        vel = _mean_velocity(step, before + after, fps)
        dur = (landing - a) / fps
        tau = (np.arange(a, landing + 1) - a) / fps
        root[a:landing + 1, horiz] = root[a, horiz] + np.outer(tau, vel[horiz])
        y0 = root[a, up]
        if landed:
            g_land = np.full(n_feet, last_ground)
            if land_g is not None:
                g_land = np.where(np.isfinite(land_g[landing]), land_g[landing], g_land)
            for f in np.flatnonzero(s[landing]):
                current[f] = g_land[f]
                footfalls.append((landing, int(f), float(current[f])))
            conf_t = load(landing, s[landing])
            y1 = vertical(landing, conf_t, s[landing])
            vel[up] = (y1 - y0 + 0.5 * prm.gravity * dur * dur) / dur
            weights[landing] = conf_t / conf_t.sum()
        root[a:landing + 1, up] = y0 + vel[up] * tau - 0.5 * prm.gravity * tau * tau
        ground[a + 1:landing + 1] = current
        flights.append(Flight(a, landing, vel, landed))
        t = landing + 1
    return RootEstimate(root, weights, contact, ground, np.asarray(s.any(axis=1)), footfalls,
                        flights, spikes)


def lowest_point_root(points: ArrayLike, *, up: int = 1,
                      initial: ArrayLike | None = None) -> FloatArray:
    """Baseline without a contact model: the lowest foot point of each frame stays still.

    From frame to frame the root moves by minus the displacement, relative to the pelvis,
    of the point that was lowest (of all feet and points); there are no stance phases and
    no flights.

    Args:
        points: foot points relative to the pelvis [m], shape (T, F, P, 3) or (T, F, 3).
        up: index of the vertical axis.
        initial: root position at frame 0 [m], shape (3,); the origin when ``None``.

    Returns:
        Root positions [m], shape (T, 3).
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim < 3 or p.shape[-1] != 3 or not np.all(np.isfinite(p)):
        raise RootInputError(f"foot points have shape {p.shape} (or non-finite values), "
                             "expected finite (T, feet, points, 3)")
    flat = p.reshape(p.shape[0], -1, 3)
    low = np.argmin(flat[:-1, :, up], axis=1)
    rows = np.arange(flat.shape[0] - 1)
    steps = -(flat[1:][rows, low] - flat[:-1][rows, low])
    start = np.zeros(3) if initial is None else np.asarray(initial, dtype=np.float64).reshape(3)
    return np.asarray(np.concatenate([start[None], start + np.cumsum(steps, axis=0)]),
                      dtype=np.float64)
