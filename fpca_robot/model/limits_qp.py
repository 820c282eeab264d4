"""Limit-aware synthesis: the coefficients nearest a request whose motion is inside limits.

A :class:`~fpca_robot.model.robot_model.RobotMotionModel` synthesizes joint angles that are
affine in the coefficients ``alpha``, so the robot's position limits and velocity limits
(analytic, and finite-difference between playback frames) at the check times are linear
inequalities ``lower <= b + A alpha <= upper``; :mod:`fpca_robot.model.limit_constraints`
defines them and their check times. :func:`respect_limits` solves

    min_alpha ||D^-1 (alpha - alpha_req)||^2  subject to them

with ``D = I`` (metric ``"l2"``, the default) or ``D = diag(sqrt(lambda_i))`` (metric
``"mahalanobis"``). The default is Euclidean because the model's eigenfunctions are
L2-orthonormal and its pose map has orthonormal columns, so ``||alpha - alpha_req||`` is
the L2 distance [rad] between the delivered and the requested joint curves: the motion
changes as little as possible. The Mahalanobis metric instead moves high-variance
eigen-motions first, keeping the result typical of the training family.

The QP (m variables, two-sided rows) is solved by daqp, a dual active-set solver for
small dense QPs: exact active sets (no ADMM tolerance as in OSQP), native two-sided bounds
(half the rows quadprog needs) and a maintained C core. A request that already satisfies
every constraint is returned unchanged (the same values, bit for bit). When no
coefficients satisfy the limits, the relaxed problem (least squares of the violations,
each row scaled by its limit) gives the least-violating coefficients, and
:class:`~fpca_robot.errors.InfeasibleMotionError` names the joint and time of the row
that stays most violated there.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass
from typing import Any, NoReturn

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.errors import InfeasibleMotionError, SynthesisError
from fpca_robot.fda.threads import blas_single_thread
from fpca_robot.model.limit_constraints import KINDS, LimitConstraints, build_constraints
from fpca_robot.model.robot_model import RobotMotionModel

__all__ = ["METRICS", "LimitReport", "respect_limits"]

FloatArray = NDArray[np.float64]

METRICS = ("l2", "mahalanobis")
_MARGINS = (1e-9, 1e-7)  # the QP's bounds sit this far inside the limits [rad, rad/s]
_ACTIVE_TOL = 1e-6       # a row within this of its bound counts as active
_MAX_ROUNDS = 200        # working-set rounds of the QP


@dataclass(frozen=True, eq=False)
class LimitReport:
    """What :func:`respect_limits` did.

    Attributes:
        requested: the requested coefficients, shape (m,).
        alpha: the delivered coefficients, shape (m,).
        changed: whether the request had to move.
        metric: ``"l2"`` or ``"mahalanobis"``.
        distance: ``||D^-1 (alpha - requested)||`` in the metric (L2: [rad]).
        n_check: distinct check times; n_constraints: two-sided rows.
        requested_excess: per kind, the largest violation of the request (<= 0 when it
            is feasible) [rad or rad/s].
        active: per joint name, the kinds of constraint active at the solution and the
            first time [s] each is active.
        max_velocity_ratio: largest ``|qdot| / qdot_max`` over the checked rows at the
            solution.
        solve_time_s: time spent building and solving [s].
    """

    requested: FloatArray
    alpha: FloatArray
    changed: bool
    metric: str
    distance: float
    n_check: int
    n_constraints: int
    requested_excess: dict[str, float]
    active: dict[str, dict[str, float]]
    max_velocity_ratio: float
    solve_time_s: float

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dictionary (stable keys)."""
        return {"alpha_requested": [float(v) for v in self.requested],
                "alpha": [float(v) for v in self.alpha], "changed": self.changed,
                "metric": self.metric, "distance": self.distance, "n_check": self.n_check,
                "n_constraints": self.n_constraints,
                "requested_excess": dict(self.requested_excess),
                "active": {k: dict(v) for k, v in self.active.items()},
                "max_velocity_ratio": self.max_velocity_ratio,
                "solve_time_s": self.solve_time_s}


def _metric_scale(model: RobotMotionModel, metric: str) -> FloatArray:
    if metric == "l2":
        return np.ones(model.n_components)
    if metric == "mahalanobis":
        sd = model.stddevs
        if not np.all(sd > 0):
            raise SynthesisError("the Mahalanobis metric needs positive eigenvalues")
        return sd
    raise SynthesisError(f"metric {metric!r} is unknown; expected one of {', '.join(METRICS)}")


def _solve_qp(cons: LimitConstraints, beta_req: FloatArray, dscale: FloatArray
              ) -> FloatArray | None:
    """Solve the QP with daqp in ``beta = D^-1 alpha``; ``None`` when it has no solution.

    The QP is solved on a working set of rows (those the request violates, normalised to
    unit length for the solver), the rows the solution violates are added, and so on until
    the solution satisfies every row: its optimum is then that of the full problem (the
    full feasible set is a subset of the working set's), with a few hundred rows in the
    solver instead of tens of thousands. An infeasible working set means an infeasible
    problem.
    """
    import daqp

    a = cons.a * dscale if np.any(dscale != 1.0) else cons.a
    m = beta_req.shape[0]
    for margin in _MARGINS:
        up, lo = cons.upper - cons.offset - margin, cons.lower - cons.offset + margin
        v = a @ beta_req
        work = (v > up) | (v < lo)
        for _ in range(_MAX_ROUNDS):
            rows = np.flatnonzero(work)
            sub = a[rows]
            norm = np.linalg.norm(sub, axis=1)
            if np.any(norm <= 1e-12 * max(float(np.abs(a).max()), 1e-300)):
                return None  # a violated row that no coefficient moves
            x, _, flag, _ = daqp.solve(np.eye(m), -beta_req,
                                       np.ascontiguousarray(sub / norm[:, None]),
                                       up[rows] / norm, lo[rows] / norm,
                                       np.zeros(rows.shape[0], dtype=np.int32),
                                       primal_tol=1e-12, iter_limit=10_000)
            if flag != 1:
                return None
            beta = np.asarray(x, dtype=np.float64)
            v = a @ beta
            new = ((v > up) | (v < lo)) & ~work
            if not np.any(new):
                break
            work |= new
        alpha: FloatArray = beta * dscale
        if np.all(cons.excess(alpha) <= 0.0):
            return alpha
    return None


def _describe(cons: LimitConstraints, row: int, value: float) -> str:
    kind = KINDS[int(cons.kind[row])]
    if kind == "position":
        return (f"position {value:.4g} rad stays outside [{cons.lower[row]:.4g}, "
                f"{cons.upper[row]:.4g}]")
    label = "velocity" if kind == "velocity" else "frame-to-frame velocity"
    return f"{label} {abs(value):.4g} rad/s stays above the limit {cons.upper[row]:.4g} rad/s"


def _relaxed(cons: LimitConstraints, dscale: FloatArray, beta_req: FloatArray,
             iterations: int = 100) -> FloatArray:
    """Coefficients of the relaxed problem: least squares of the scaled violations.

    Minimises ``sum_k (excess_k / scale_k)^2 + eps ||beta - beta_req||^2`` (convex,
    piecewise quadratic) by Newton steps on the current violated set with backtracking;
    unlike the largest-violation LP its minimiser has no ties, so its most violated row
    is well defined.
    """
    a = cons.a * dscale / cons.scale[:, None]
    off, lo, hi = (x / cons.scale for x in (cons.offset, cons.lower, cons.upper))
    eps = 1e-10

    def cost(beta: FloatArray) -> tuple[float, FloatArray, FloatArray]:
        v = off + a @ beta
        target = np.clip(v, lo, hi)
        r = v - target
        return float(r @ r + eps * np.sum((beta - beta_req) ** 2)), v, target

    beta = beta_req.copy()
    f, v, target = cost(beta)
    for _ in range(iterations):
        rows = v != target
        if not np.any(rows):
            break
        ar = a[rows]
        lhs = ar.T @ ar + eps * np.eye(beta.shape[0])
        step = np.linalg.solve(lhs, ar.T @ (target[rows] - v[rows]) - eps * (beta - beta_req))
        for _ in range(30):
            f_new, v_new, t_new = cost(beta + step)
            if f_new < f:
                break
            step = 0.5 * step
        else:
            break
        converged = f - f_new <= 1e-14 * max(f, 1e-300)
        beta, f, v, target = beta + step, f_new, v_new, t_new
        if converged:
            break
    out: FloatArray = beta * dscale
    return out


def _raise_infeasible(cons: LimitConstraints, names: tuple[str, ...], dscale: FloatArray,
                      alpha_req: FloatArray, duration: float) -> NoReturn:
    """Solve the relaxed problem and raise naming its most violated row."""
    alpha = _relaxed(cons, dscale, alpha_req / dscale)
    excess = cons.excess(alpha) / cons.scale
    row = int(np.argmax(excess))
    if excess[row] <= 1e-9:
        raise SynthesisError("the limit QP failed although coefficients within the limits "
                             f"exist (largest scaled violation {excess[row]:.3g}); try another "
                             "--n-check or duration")
    name, t = names[int(cons.joint[row])], float(cons.time[row])
    what = _describe(cons, row, float(cons.values(alpha)[row]))
    hint = "" if cons.kind[row] == 0 else \
        f"; a cycle longer than {duration:.3g} s lowers every velocity"
    raise InfeasibleMotionError(
        f"no coefficients keep joint {name} inside its limits: at t = {t:.3f} s its {what} "
        f"at the least-violating coefficients (by {excess[row] * cons.scale[row]:.4g} "
        f"{'rad' if cons.kind[row] == 0 else 'rad/s'}){hint}", joint=name, time=t)


def _active(cons: LimitConstraints, alpha: FloatArray,
            names: tuple[str, ...]) -> dict[str, dict[str, float]]:
    near = cons.excess(alpha) > -_ACTIVE_TOL * cons.scale
    out: dict[str, dict[str, float]] = {}
    for row in np.flatnonzero(near):
        entry = out.setdefault(names[int(cons.joint[row])], {})
        kind = KINDS[int(cons.kind[row])]
        entry[kind] = min(entry.get(kind, np.inf), float(cons.time[row]))
    return out


def respect_limits(model: RobotMotionModel, alpha_requested: ArrayLike, duration: float,
                   q_min: ArrayLike, q_max: ArrayLike, qdot_max: ArrayLike, *,
                   n_check: int = 200, fps: float | None = None, cycles: int = 1,
                   metric: str = "l2") -> tuple[FloatArray, LimitReport]:
    """The coefficients nearest the request whose motion stays inside the limits.

    Args:
        model: the robot motion model.
        alpha_requested: requested coefficients, shape (<= m,) (the rest are 0).
        duration: seconds per cycle (or of the clip) [s].
        q_min: lower position limits [rad], shape (J,), in ``model.joint_names`` order.
        q_max: upper position limits [rad], shape (J,).
        qdot_max: velocity limits [rad/s], shape (J,).
        n_check: uniform check times over the normalised cycle.
        fps: playback rate [1/s]: its frames are checked too (recommended).
        cycles: cycles played (periodic models).
        metric: ``"l2"`` (Euclidean: the nearest joint curves) or ``"mahalanobis"``.

    Returns:
        ``(alpha (m,), report)``; when the request is already feasible, ``alpha`` holds
        exactly the requested values.

    Raises:
        InfeasibleMotionError: no coefficients satisfy the limits; ``.joint`` and
            ``.time`` [s] name the constraint that stays most violated.
        SynthesisError: bad limits, coefficients, duration, rate or metric.
    """
    with blas_single_thread():
        return _respect_limits(model, alpha_requested, duration, q_min, q_max, qdot_max,
                               n_check=n_check, fps=fps, cycles=cycles, metric=metric)


def _respect_limits(model: RobotMotionModel, alpha_requested: ArrayLike, duration: float,
                    q_min: ArrayLike, q_max: ArrayLike, qdot_max: ArrayLike, *,
                    n_check: int, fps: float | None, cycles: int,
                    metric: str) -> tuple[FloatArray, LimitReport]:
    start = _time.perf_counter()
    req = model.full_alpha(alpha_requested)
    dscale = _metric_scale(model, metric)
    cons = build_constraints(model, duration, q_min, q_max, qdot_max, n_check=n_check,
                             fps=fps, cycles=cycles)
    excess = cons.excess(req)
    req_excess = {KINDS[k]: float(excess[cons.kind == k].max(initial=-np.inf))
                  for k in range(len(KINDS)) if np.any(cons.kind == k)}
    if np.all(excess <= 0.0):
        alpha = req.copy()
    else:
        sol = _solve_qp(cons, req / dscale, dscale)
        if sol is None:
            _raise_infeasible(cons, model.joint_names, dscale, req, float(duration))
        alpha = sol
    vel = cons.kind > 0
    ratio = np.abs(cons.values(alpha)[vel]) / cons.upper[vel]
    report = LimitReport(
        requested=req, alpha=alpha, changed=bool(np.any(alpha != req)), metric=metric,
        distance=float(np.linalg.norm((alpha - req) / dscale)), n_check=cons.n_check,
        n_constraints=int(cons.a.shape[0]), requested_excess=req_excess,
        active=_active(cons, alpha, model.joint_names),
        max_velocity_ratio=float(ratio.max(initial=0.0)),
        solve_time_s=_time.perf_counter() - start)
    return alpha, report
