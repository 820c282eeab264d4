"""Per-cycle goals from a robot motion model, steered by coefficient targets.

Each control cycle :meth:`LiveSynth.goal` evaluates the model at one normalised time, the
gait phase ``u / cycle_s`` (modulo 1) of the walk time ``u`` [s], with the coefficients of
the running :class:`~fpca_robot.live.blend.Blend`. The model's synthesis is linear in its
basis functions, ``q(tau) = phi(tau) (B_0 + B alpha)``; :class:`FrameEvaluator` takes
``B_0`` and ``B`` once from the model's own :meth:`RobotMotionModel.linear_rows` at ``K``
phases where the basis matrix is invertible, so a cycle costs one row of the model's
basis (:meth:`Basis.evaluate` at one time) and two small products: microseconds, equal
to :meth:`RobotMotionModel.joint_curves` to rounding. The phase runs on through every
change.

A target (``coef=`` or ``clip=``) is made feasible once, when it is set, by the
limit-aware synthesis (:func:`fpca_robot.model.limits_qp.respect_limits`: the nearest
coefficients whose cycle keeps every joint inside its position limits and inside a
fraction ``velocity_margin`` of its velocity limit, at ``n_check`` phases); the rest of
the velocity limit is headroom for the blend's own rate ``A(phase) alpha'(t)``. The blend
then reaches it within ``blend_s`` (at most one gait cycle). An optional per-cycle
``correction(u, goal) -> goal`` is applied last. The streamer's safety guard still limits
every goal it sends. With a ``support`` (:class:`~fpca_robot.live.support.PhaseSupport`)
each target's foot-load table is computed when it is prepared, and :meth:`LiveSynth.shares`
gives the balance stabilizer each foot's share at the present phase, mixed through blends
(:class:`~fpca_robot.live.support.SupportBlend`).

**Cadence.** ``cadence=F`` scales the phase rate: the phase is the integral of
``F(t) / cycle_s`` (trapezoid per cycle, so it runs on continuously), ``F`` blended by the
same quintic ramp as the coefficients, started with them: a cadence command re-solves the
limit QP for the last requested coefficients at the new pace (the velocity limits bind at
``cycle_s / F``), and both ramps run together. From rest both follow one minimum-jerk
``s(t)``; each joint's speed ``F(t) |dq/dphase(alpha(t))| / cycle_s`` then stays within
``(1 + r)^2 / (4 r)`` of the margin-limited speed (``r`` the ratio of the two cadences,
at most 2 in [0.7, 1.4]: 1.125, so 90 % of the limit with the default 0.8 margin), the rest
being headroom for the blend's own rate. A blend lasts ``blend_cycles`` of the shortest
gait cycle it spans (``cycle_s / max(F_now, F_target)``), so a change is reached within
one gait cycle at any pace.

The compute figures are per cycle: ``compute_us_*`` the control thread's CPU time
(``time.thread_time``: the loop's own work, not the time other processes held the core),
``compute_wall_us_*`` the wall time including any preemption.

Units: angles [rad], velocities [rad/s], times [s].
"""

from __future__ import annotations

import queue
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.errors import SynthesisError
from fpca_robot.live.blend import Blend
from fpca_robot.live.commands import Command, CommandError
from fpca_robot.live.support import PhaseSupport, SupportBlend
from fpca_robot.model.robot_model import RobotMotionModel

__all__ = ["FrameEvaluator", "LiveSynth", "Prepared"]

FloatArray = NDArray[np.float64]
Correction = Callable[[float, FloatArray], FloatArray]


class FrameEvaluator:
    """One synthesized frame of a periodic model at any phase (module docstring).

    Args:
        model: a periodic robot motion model.

    Raises:
        SynthesisError: the basis matrix at the ``K`` uniform phases is singular.
    """

    def __init__(self, model: RobotMotionModel) -> None:
        k = model.basis.n_basis
        tau = np.arange(k) / k
        phi = model.basis.evaluate(tau)
        if np.linalg.cond(phi) > 1e8:
            raise SynthesisError("the model's basis is singular at uniform phases")
        offset, rows = model.linear_rows(tau)
        self.model = model
        self.b0: FloatArray = np.asarray(np.linalg.solve(phi, offset), np.float64)  # (K, J)
        j, m = model.n_joints, model.n_components
        self.b: FloatArray = np.asarray(np.linalg.solve(phi, rows.reshape(k, j * m)),
                                        np.float64)  # (K, J * m)
        self._shape = (j, m)
        self._tau = np.zeros(1)

    def frame(self, alpha: FloatArray, phase: float) -> FloatArray:
        """Joint angles [rad], shape (J,), at normalised time ``phase`` in [0, 1)."""
        self._tau[0] = phase
        phi = self.model.basis.evaluate(self._tau)[0]
        out: FloatArray = phi @ self.b0 + (phi @ self.b).reshape(self._shape) @ alpha
        return out


@dataclass(frozen=True)
class Prepared:
    """A command ready to apply: its feasible coefficients solved.

    Attributes:
        command: the parsed command.
        source: where it came from (``"file"``, ``"stdin"``, ``"web"``, ...).
        requested: the requested coefficients, shape (m,) (empty for ``stop``).
        alpha: the feasible coefficients, shape (m,) (empty for ``stop``).
        changed: the limits moved the request.
        solve_us: time of the limit QP [us].
        received_s: ``time.monotonic()`` when the command was received.
        support: the target's foot-load table, shape (P, 2), when the synth has a support.
        cadence: the pace the coefficients were made feasible for.
    """

    command: Command
    source: str
    requested: FloatArray
    alpha: FloatArray
    changed: bool
    solve_us: float
    received_s: float = 0.0
    support: FloatArray | None = None
    cadence: float = 1.0


class LiveSynth:
    """The live goal source (module docstring).

    Args:
        model: a periodic robot motion model (its joints are the goals' columns).
        q_min / q_max: position limits [rad], shape (J,), in the model's joint order.
        qdot_max: velocity limits [rad/s], shape (J,).
        cycle_s: gait cycle [s]; default the model's mean clip duration.
        blend_cycles: blend time as a fraction of the cycle, in (0, 1].
        velocity_margin: fraction of the velocity limits the targets keep, in (0, 1].
        n_check: phases per cycle at which the limits are checked.
        initial: the starting coefficients (made feasible); default the mean (zeros).
        correction: ``(u, goal) -> goal`` applied to every goal (e.g. a stabilizer).
        on_stop: called when a ``stop`` command applies.
        support: foot loads per phase for the stabilizer (:meth:`shares`); ``None``: none.

    Raises:
        SynthesisError: a non-periodic model, bad settings, or infeasible initial
            coefficients.
    """

    def __init__(self, model: RobotMotionModel, q_min: ArrayLike, q_max: ArrayLike,
                 qdot_max: ArrayLike, *, cycle_s: float | None = None,
                 blend_cycles: float = 0.75, velocity_margin: float = 0.8,
                 n_check: int = 200, initial: ArrayLike | None = None,
                 correction: Correction | None = None,
                 on_stop: Callable[[], None] | None = None,
                 support: PhaseSupport | None = None) -> None:
        if not model.periodic:
            raise SynthesisError("live synthesis needs a periodic (Fourier) robot model of "
                                 "gait cycles; this one is fitted with a B-spline basis")
        self.model = model
        self.cycle_s = float(model.mean_duration if cycle_s is None else cycle_s)
        if not (np.isfinite(self.cycle_s) and self.cycle_s > 0):
            raise SynthesisError(f"cycle {cycle_s!r} s is not a positive number")
        if not 0.0 < blend_cycles <= 1.0:
            raise SynthesisError(f"blend {blend_cycles!r} cycles must be in (0, 1]")
        if not 0.0 < velocity_margin <= 1.0:
            raise SynthesisError(f"velocity margin {velocity_margin!r} must be in (0, 1]")
        self.blend_cycles = float(blend_cycles)
        self.blend_s = blend_cycles * self.cycle_s
        self.q_min = np.asarray(q_min, dtype=np.float64).reshape(-1)
        self.q_max = np.asarray(q_max, dtype=np.float64).reshape(-1)
        self.qdot_max = np.asarray(qdot_max, dtype=np.float64).reshape(-1)
        self.velocity_margin = float(velocity_margin)
        self.n_check = int(n_check)
        self.correction, self.on_stop = correction, on_stop
        first = np.zeros(model.n_components) if initial is None else \
            np.asarray(initial, dtype=np.float64)
        start = self.feasible(first)
        self.blend = Blend(start[0])
        self.pace = Blend([1.0])
        # the state after every command prepared so far (commands apply in that order)
        self._plan_requested, self._plan_cadence = model.full_alpha(first), 1.0
        self._cycles, self._u_at, self._pace_at = 0.0, 0.0, 1.0
        self.support = support
        self.loads = None if support is None else \
            SupportBlend(support.table(model, start[0]), start[0])
        self.evaluator = FrameEvaluator(model)
        self.pending: list[Prepared] = []
        self.inbox: queue.SimpleQueue[Prepared] = queue.SimpleQueue()
        self.records: list[dict[str, Any]] = []
        self.compute_s: list[float] = []
        self.compute_wall_s: list[float] = []
        self.min_margin_rad = np.inf
        self.last_margin_rad = 0.0
        self.cycle_starts: list[float] = []
        self.outside_limits = 0
        self.last_u = 0.0
        self.last_phase = 0.0
        self.last_goal: FloatArray | None = None
        self.stopped = False

    # -- targets ----------------------------------------------------------------------

    def feasible(self, requested: ArrayLike, cadence: float = 1.0) -> tuple[FloatArray, bool]:
        """The nearest coefficients inside the limits at ``cadence``, and whether they moved.

        Raises:
            SynthesisError: bad coefficients; InfeasibleMotionError: none fit the limits.
        """
        from fpca_robot.model.limits_qp import respect_limits

        alpha, report = respect_limits(self.model, requested, self.cycle_s / cadence, self.q_min,
                                       self.q_max, self.qdot_max * self.velocity_margin,
                                       n_check=self.n_check)
        return alpha, report.changed

    def prepare(self, cmd: Command, source: str = "file") -> Prepared:
        """Resolve a command's coefficients and solve its limit QP (off the control loop).

        Raises:
            CommandError: an unknown clip, too many or bad coefficients, or none inside
                the limits (the message says which).
        """
        received = time.monotonic()
        empty = np.zeros(0)
        if cmd.kind == "stop":
            return Prepared(cmd, source, empty, empty, False, 0.0, received)
        model = self.model
        cadence = self._plan_cadence
        if cmd.kind == "cadence":
            requested, cadence = self._plan_requested.copy(), float(cmd.cadence)
        elif cmd.kind == "clip":
            if cmd.clip not in model.clip_names:
                raise CommandError(f"clip {cmd.clip!r} is not one of the model's clips "
                                   f"({', '.join(model.clip_names)})")
            requested = model.scores[model.clip_names.index(cmd.clip)].copy()
        else:
            try:
                requested = model.full_alpha(cmd.coef)
            except SynthesisError as exc:
                raise CommandError(f"{cmd.text!r}: {exc}") from None
        t0 = time.perf_counter()
        try:
            alpha, changed = self.feasible(requested, cadence)
        except SynthesisError as exc:
            raise CommandError(f"{cmd.text!r}: {exc}") from None
        solve_us = (time.perf_counter() - t0) * 1e6
        self._plan_requested, self._plan_cadence = requested, cadence
        table = None if self.support is None else self.support.table(model, alpha)
        return Prepared(cmd, source, requested, alpha, changed, solve_us, received, table,
                        cadence)

    def schedule(self, prepared: Prepared) -> None:
        """Queue a prepared command (thread-safe; applied at its time or at once)."""
        self.inbox.put(prepared)

    def refuse(self, cmd: Command | None, text: str, reason: str, source: str) -> None:
        """Record a refused command."""
        self.records.append({"t_s": None if cmd is None else cmd.t_s, "text": text,
                             "source": source, "coef": None if cmd is None else
                             (list(cmd.coef) if cmd.kind == "coef" else cmd.clip or cmd.kind),
                             "applied_t_s": None, "reached_t_s": None, "coef_applied": None,
                             "refused": True, "reason": reason})

    def _apply(self, p: Prepared, u: float) -> None:
        cmd = p.command
        entry: dict[str, Any] = {"t_s": cmd.t_s if cmd.t_s is not None else u,
                                 "text": cmd.text, "source": p.source, "applied_t_s": u,
                                 "refused": False, "reason": ""}
        if cmd.t_s is None:  # applied at once: from its arrival to the first goal it moves
            entry["latency_ms"] = (time.monotonic() - p.received_s) * 1e3
        if cmd.kind == "stop":
            entry.update(coef="stop", coef_applied=None, reached_t_s=u)
            self.records.append(entry)
            self.stopped = True
            if self.on_stop is not None:
                self.on_stop()
            return
        if self.loads is not None and p.support is not None:
            self.loads.start(self.blend.alpha(u), p.alpha, p.support)
        pace = p.cadence if cmd.kind == "cadence" else float(self.pace.target[0])
        fastest = max(float(self.pace.alpha(u)[0]), pace)
        duration = self.blend_cycles * self.cycle_s / fastest
        self.blend.start(u, p.alpha, duration)
        if cmd.kind == "cadence":
            self.pace.start(u, [pace], duration)
        entry.update(coef=[float(v) for v in p.requested],
                     coef_applied=[float(v) for v in p.alpha], limited=p.changed,
                     reached_t_s=self.blend.end_s, clip=cmd.clip or None,
                     solve_us=p.solve_us, cadence=pace)
        self.records.append(entry)

    # -- the per-cycle goal -----------------------------------------------------------

    def phase(self, u: float) -> float:
        """Gait phase in [0, 1) at walk time ``u`` [s] (on from the last goal's, by the pace).

        Without cadence changes it is ``u / cycle_s`` modulo 1.
        """
        return self._advance(u) % 1.0

    def _advance(self, u: float) -> float:
        pace = float(self.pace.alpha(u)[0])
        return self._cycles + 0.5 * (pace + self._pace_at) * (u - self._u_at) / self.cycle_s

    def first_goal(self) -> FloatArray:
        """The goal at walk time 0 with the initial coefficients (no side effects)."""
        out: FloatArray = self.model.joint_curves(self.blend.alpha(0.0), (0.0,))[0]
        return out

    def goal(self, u: float) -> FloatArray:
        """The goal [rad], shape (J,), at walk time ``u`` [s] (one control cycle's work)."""
        t0, c0 = time.perf_counter(), time.thread_time()
        while True:
            try:
                p = self.inbox.get_nowait()
            except queue.Empty:
                break
            self.pending.append(p)
            self.pending.sort(key=lambda x: -np.inf if x.command.t_s is None
                              else x.command.t_s)
        while self.pending and (self.pending[0].command.t_s is None
                                or self.pending[0].command.t_s <= u + 1e-9):
            self._apply(self.pending.pop(0), u)
        cycles = self._advance(u)
        self._cycles, self._u_at = cycles, u
        self._pace_at = float(self.pace.alpha(u)[0])
        phase = cycles % 1.0
        q = self.evaluator.frame(self.blend.alpha(u), phase)
        if self.correction is not None:
            q = np.asarray(self.correction(u, q), dtype=np.float64)
        margin = float(np.min(np.minimum(q - self.q_min, self.q_max - q)))
        if margin < 0.0:
            self.outside_limits += 1
        self.min_margin_rad = min(self.min_margin_rad, margin)
        self.last_margin_rad = margin
        self.cycle_starts.append(time.monotonic())
        self.last_u, self.last_phase, self.last_goal = u, phase, q
        self.compute_s.append(time.thread_time() - c0)
        self.compute_wall_s.append(time.perf_counter() - t0)
        return q

    def shares(self, u: float | None) -> FloatArray:
        """Each foot's share (left, right) of the load at walk time ``u`` [s], shape (2,).

        Equal shares before the walk (``None``) or without a support. Call it after
        :meth:`goal` for the same ``u`` (it reads the phase of that goal).
        """
        if u is None or self.loads is None:
            return np.full(2, 0.5)
        return self.loads.shares(self.blend.alpha(u), self.last_phase)

    def add_compute(self, cpu_s: float, wall_s: float) -> None:
        """Count work done for the last goal outside :meth:`goal` (the stabilizer) [s]."""
        if self.compute_s:
            self.compute_s[-1] += cpu_s
            self.compute_wall_s[-1] += wall_s

    def stats(self) -> dict[str, Any]:
        """The synthesis figures of the session (JSON-ready)."""
        c = np.asarray(self.compute_s) * 1e6
        w = np.asarray(self.compute_wall_s) * 1e6

        def pct(x: FloatArray, p: float) -> float:
            return float(np.percentile(x, p)) if x.size else 0.0

        return {"compute_us_p50": pct(c, 50), "compute_us_p99": pct(c, 99),
                "compute_us_max": float(c.max()) if c.size else 0.0,
                "compute_wall_us_p50": pct(w, 50), "compute_wall_us_p99": pct(w, 99),
                "cycle_s": self.cycle_s, "blend_s": self.blend_s,
                "cadence": float(self.pace.target[0]),
                "velocity_margin": self.velocity_margin,
                "goals_outside_limits": self.outside_limits,
                "min_limit_margin_rad": float(self.min_margin_rad)
                if np.isfinite(self.min_margin_rad) else None,
                "commands": sorted(self.records, key=lambda r: (r["t_s"] is None,
                                                                r["t_s"] or 0.0))}
