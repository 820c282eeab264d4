"""Footsteps and the support schedule of a walk, from its foot contacts.

The retargeted walk's stance flags (per frame and foot) and ankle points on the floor give
one footstep per stance run of each foot. The walk is trimmed to start and end in double
support (both feet down), so the robot can start from standing and stop standing (feet
side by side: the first and the last swing are half steps); a
one-cycle (periodic) clip is first repeated. The footsteps are then re-placed for a small
robot walking on flat feet:

- along the walking direction (the heading from the first to the last root position, or
  the torso's facing where the walk does not travel) the stride is scaled about the first
  double support by ``stride_scale``;
- across it each foot is at a fixed half step width from the midline.

Times are put on the robot's timeline: each frame step of the human lasts ``factor / fps``
on the robot (times a further factor per support phase, ``phase_factors``, where the
pace is chosen phase by phase), except in double support, which lasts at least
``min_double_s`` (the ZMP passes from foot to foot in it); still double support of ``settle``
seconds is added at the start and the end.

Units: positions [m] (world, Z up), times [s].
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from fpca_robot.errors import RetargetError

__all__ = ["Footstep", "SupportSchedule", "stair_heights", "support_schedule"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

SIDES = ("l", "r")

MAX_GAP_S = 0.2
"""Longest stretch with neither foot detected down that still counts as walking [s]."""

MIN_STEP_M = 0.03
"""Shortest foot travel of a swing that counts as a step [m] (robot scale)."""

MIN_STEP_SHARE = 0.4
"""Shortest foot travel of a step as a share of the foot's median step (of its steps of at
least ``MIN_STEP_M``)."""


@dataclass(frozen=True)
class Footstep:
    """One stance of one foot.

    Attributes:
        side: ``"l"`` or ``"r"``.
        t_on: when the foot lands [s] (robot timeline).
        t_off: when it lifts [s].
        u: position of the ankle point along the heading [m].
        v: position across it (left positive) [m].
        z: height of the floor (the stair tread) the foot stands on [m].
    """

    side: str
    t_on: float
    t_off: float
    u: float
    v: float
    z: float = 0.0


@dataclass(frozen=True, eq=False)
class SupportSchedule:
    """The footsteps of a walk and the frame they are placed in.

    Attributes:
        steps: footsteps per side, ``{"l"|"r": [Footstep, ...]}`` in time order.
        origin: world point of ``u = v = 0`` [m], shape (2,).
        heading: unit walking direction in the world, shape (2,).
        duration: the whole schedule [s] (settle, walk, settle).
        factor: time scale from the human timeline.
        source_start: first source frame used.
        source_stop: one past the last source frame used.
        source_fps: the source's frame rate [1/s].
        settle: still double support at each end [s].
        stride_scale: the factor on the stride.
        rise: height change from each landing to the next on stairs [m] (0: level).
        frame_times: robot time of each kept source frame [s], shape (K,) (frame
            ``source_start + k``), increasing.
        phases: support phase of each kept frame step, shape (K - 1,): phase ``p`` is
            the ``p``-th run of steps with the same feet down (single or double support).
        phase_factors: the time scale of each phase, shape (P,) (``factor`` times the
            per-phase factors asked for); empty where the walk keeps one pace
            throughout (a climb), so there is nothing to pace phase by phase.
    """

    steps: dict[str, list[Footstep]]
    origin: FloatArray
    heading: FloatArray
    duration: float
    factor: float
    source_start: int
    source_stop: int
    source_fps: float
    settle: float
    stride_scale: float
    frame_times: FloatArray
    phases: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    phase_factors: FloatArray = field(default_factory=lambda: np.zeros(0))

    @property
    def mean_factor(self) -> float:
        """The walk's mean time scale: its robot time over its human time (settles out)."""
        if self.frame_times.shape[0] < 2:
            return self.factor
        human = (self.frame_times.shape[0] - 1) / self.source_fps
        return float((self.frame_times[-1] - self.frame_times[0]) / human)

    @property
    def n_phases(self) -> int:
        """Support phases (runs of frame steps with the same feet down)."""
        return int(self.phases.max()) + 1 if self.phases.size else 0

    def phase_at(self, t: FloatArray) -> NDArray[np.int64]:
        """The support phase at robot times ``t`` [s], shape (N,).

        The settle at each end counts to the first and the last phase.
        """
        if not self.phases.size:
            return np.zeros(np.shape(t), dtype=np.int64)
        k = np.floor(np.interp(t, self.frame_times,
                               np.arange(self.frame_times.shape[0], dtype=np.float64)))
        return np.asarray(self.phases[np.clip(k.astype(np.int64), 0,
                                              self.phases.shape[0] - 1)], dtype=np.int64)
    rise: float = 0.0

    @property
    def n_footfalls(self) -> int:
        """Landings after the first stance of each foot (the steps taken)."""
        return sum(max(len(s) - 1, 0) for s in self.steps.values())

    @property
    def planned_distance_m(self) -> float:
        """Travel of the feet's midpoint from the first to the last double support [m]."""
        first = np.mean([self.steps[s][0].u for s in SIDES])
        last = np.mean([self.steps[s][-1].u for s in SIDES])
        return float(last - first)

    def to_world(self, u: FloatArray, v: FloatArray) -> FloatArray:
        """World positions [m], shape (..., 2), of heading-frame coordinates."""
        h = self.heading
        n = np.array([-h[1], h[0]])
        return np.asarray(self.origin + np.multiply.outer(u, h) + np.multiply.outer(v, n),
                          dtype=np.float64)


def _runs(flags: BoolArray) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` of the True runs."""
    padded = np.concatenate([[False], flags, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def support_schedule(stance: BoolArray, ankle_xy: FloatArray, root_xy: FloatArray,
                     facing: FloatArray, fps: float, *, factor: float, stride_scale: float,
                     step_width: float, settle: float, periodic: bool = False,
                     cycles: int = 1, min_double_s: float = 0.0,
                     max_gap_s: float = MAX_GAP_S,
                     min_step_m: float = MIN_STEP_M,
                     min_step_share: float = MIN_STEP_SHARE,
                     phase_factors: Sequence[float] | FloatArray | None = None,
                     rise: float = 0.0) -> SupportSchedule:
    """Footsteps and support phases on the robot's timeline.

    Args:
        stance: stance flags (left, right), shape (T, 2).
        ankle_xy: the ankle points' floor positions [m], shape (T, 2, 2) (frame, foot, xy).
        root_xy: the root's floor positions [m], shape (T, 2).
        facing: the torso's forward direction at the first frame, shape (2,).
        fps: the source frame rate [1/s].
        factor: time scale (robot time per human time).
        stride_scale: factor on the stride along the heading.
        step_width: lateral distance between the ankle points [m].
        settle: still double support added at each end [s].
        periodic: the clip is one cycle; it is repeated ``cycles`` times.
        cycles: repeats of a periodic clip.
        min_double_s: shortest double support on the robot's timeline [s].
        max_gap_s: longest run of frames with neither foot down taken as a detection gap
            (both feet down) rather than a flight [s].
        min_step_m: a swing moving the foot less than this, or less than
            ``min_step_share`` of the median of the foot's steps of at least
            ``min_step_m``, is no step: the foot stays down [m].
        min_step_share: see ``min_step_m``.
        phase_factors: a further time scale per support phase (see
            :attr:`SupportSchedule.phases`), multiplying ``factor``, shape (P,); default
            1 everywhere. The phases do not depend on the pace, so the count is that of
            a schedule made without them.
        rise: stairs: every landing is this much higher than the one before [m]
            (negative: down); the feet start and stop where they stand, the leading foot
            of the first double support one rise above the trailing one (see
            :func:`stair_heights`). 0: level ground.

    Raises:
        RetargetError: no frame with both feet down (a run or jog has none), more than
            ``max_gap_s`` with neither (a flight phase) in the kept part, or
            ``phase_factors`` not one positive factor per phase.
    """
    st = np.asarray(stance, dtype=bool)
    pos = np.asarray(ankle_xy, dtype=np.float64)
    root = np.asarray(root_xy, dtype=np.float64)
    n = st.shape[0]
    if periodic and cycles > 1:
        shift = (root[-1] - root[0]) * n / max(n - 1, 1)
        st = np.tile(st, (cycles, 1))
        pos = np.concatenate([pos + c * shift for c in range(cycles)])
        root = np.concatenate([root + c * shift for c in range(cycles)])
    both: BoolArray = np.asarray(st.all(axis=1), dtype=bool)
    if not both.any():
        raise RetargetError("the walk has no double support (both feet down); a motion with "
                            "flight phases, such as a jog, cannot be balanced quasi-statically")
    start = int(np.argmax(both))
    stop = int(st.shape[0] - np.argmax(both[::-1]))
    st, pos, root = st[start:stop], pos[start:stop], root[start:stop]
    st = st.copy()
    gap = max(int(round(max_gap_s * fps)), 1)
    for a, b in _runs(~st.any(axis=1)):
        if b - a > gap:
            raise RetargetError(f"the walk has {b - a} frames ({(b - a) / fps:.2f} s) with "
                                f"neither foot down from source frame {start + a}; flight "
                                "phases cannot be balanced quasi-statically")
        # a short gap between one foot's lift and the other's landing is the contact
        # detector's, not a flight: both feet count as down there
        st[a:b] = True
    # a "swing" that ends where it began is a stance the detector split (the foot rolling
    # over heel and ball): the foot stays down
    for i in range(2):
        runs = _runs(st[:, i])
        pairs = list(zip(runs[:-1], runs[1:], strict=True))
        moved = [float(np.linalg.norm(np.median(pos[a2:b2, i], axis=0)
                                      - np.median(pos[a1:b1, i], axis=0)))
                 for (a1, b1), (a2, b2) in pairs]
        # the median step of the real steps: a foot that touches down briefly mid-swing
        # (a detector split) makes as many tiny "steps" as real ones
        real = [d for d in moved if d >= min_step_m]
        least = max(min_step_m, min_step_share * float(np.median(real))) if real else \
            min_step_m
        for ((_, b1), (a2, _)), d in zip(pairs, moved, strict=True):
            if d < least:
                st[b1:a2, i] = True
    # the support passes from one foot to the other through double support: where one
    # foot lifts in the frame the other lands, both count as down in that frame
    single = st.sum(axis=1) == 1
    switch = np.flatnonzero(single[:-1] & single[1:] & np.any(st[:-1] != st[1:], axis=1))
    st[switch] = True
    travel = root[-1] - root[0]
    norm = float(np.linalg.norm(travel))
    heading = travel / norm if norm > 0.05 else np.asarray(facing, dtype=np.float64)
    heading = heading / np.linalg.norm(heading)
    origin = 0.5 * (pos[0, 0] + pos[0, 1])
    last = st.shape[0] - 1
    change = np.flatnonzero(np.any(st[1:last] != st[:last - 1], axis=1)) + 1
    phases = np.zeros(last, dtype=np.int64)
    phases[change] = 1
    phases = np.cumsum(phases)
    n_phases = int(phases[-1]) + 1 if last else 0
    scale = np.ones(n_phases) if phase_factors is None else \
        np.asarray(phase_factors, dtype=np.float64)
    if scale.shape != (n_phases,) or not np.all(np.isfinite(scale)) or np.any(scale <= 0):
        raise RetargetError(f"phase factors: expected {n_phases} positive factors (one per "
                            f"support phase), got shape {scale.shape}")
    step = factor * scale[phases] / fps
    both = np.asarray(st.all(axis=1), dtype=bool)
    for a, b in _runs(both[:last]):
        if 0 < a and b < last:
            step[a:b] = np.maximum(step[a:b], min_double_s / (b - a))
    times = settle + np.concatenate([[0.0], np.cumsum(step)])
    steps: dict[str, list[Footstep]] = {}
    for i, side in enumerate(SIDES):
        sign = 1.0 if side == "l" else -1.0
        out = []
        for a, b in _runs(st[:, i]):
            p = np.median(pos[a:b, i], axis=0) - origin
            t_on = 0.0 if a == 0 else float(times[a])
            # a stance holds until the next frame: a double support of n frames lasts n
            # frame steps (at least min_double_s), not n - 1
            t_off = float(times[last]) + settle if b - 1 == last else float(times[b])
            out.append(Footstep(side, t_on, t_off, stride_scale * float(p @ heading),
                                sign * 0.5 * step_width))
        steps[side] = out
    if rise:
        steps = stair_heights(steps, rise)
    else:
        # the feet start and stop side by side: at the start where the foot that lifts last
        # stands (the leading one: the first swing is a half step), at the end where the
        # foot that landed first stands (the trailing one: the last swing is a half step)
        first = max(SIDES, key=lambda side: steps[side][0].t_off)
        final = min(SIDES, key=lambda side: steps[side][-1].t_on)
        for k, side_at in ((0, first), (-1, final)):
            u = steps[side_at][k].u
            for side in SIDES:
                s = steps[side][k]
                steps[side][k] = Footstep(side, s.t_on, s.t_off, u, s.v)
    return SupportSchedule(steps, origin, heading, float(times[last]) + settle, factor,
                           start, stop, fps, settle, stride_scale, times, phases,
                           factor * scale, rise)


def stair_heights(steps: dict[str, list[Footstep]], rise: float) -> dict[str, list[Footstep]]:
    """Footsteps with their tread heights, one rise per landing.

    The two stances at the start: the trailing foot (behind along the heading) at 0, the
    leading one at ``rise``; each later landing one ``rise`` above the landing before it.
    The first and the last double support are made as long as the median of the others
    (the trailing foot starts, the leading foot stops that far apart).
    """
    first = {s: steps[s][0] for s in SIDES}
    trail, lead = sorted(SIDES, key=lambda s: first[s].u)
    out = {s: list(steps[s]) for s in SIDES}
    out[trail][0] = replace(first[trail], z=0.0)
    out[lead][0] = replace(first[lead], z=rise)
    landings = sorted(((st.t_on, s, k) for s in SIDES for k, st in enumerate(steps[s])
                       if k > 0), key=lambda x: x[0])
    z = rise
    for _, side, k in landings:
        z += rise
        out[side][k] = replace(steps[side][k], z=z)
    # the first and the last double support as long as the others: the human's may start
    # and stop with the feet closer, which leaves no tread between them
    lengths = []
    for _, side, k in landings:
        other = out["r" if side == "l" else "l"]
        st = out[side][k]
        under = [o for o in other if o.t_on <= st.t_on + 1e-9 <= o.t_off + 2e-9]
        if under:
            lengths.append(abs(st.u - under[-1].u))
    if lengths:
        typical = float(np.median(lengths))
        if out[lead][0].u - out[trail][0].u < typical:
            out[trail][0] = replace(out[trail][0], u=out[lead][0].u - typical)
        last = {s: out[s][-1] for s in SIDES}
        end_lead, end_trail = sorted(SIDES, key=lambda s: -last[s].t_on)
        if len(out[end_lead]) > 1 and last[end_lead].u - last[end_trail].u < typical:
            out[end_lead][-1] = replace(last[end_lead], u=last[end_trail].u + typical)
    return out
