"""Speed of limit-aware synthesis: the QP per synthesized robot trajectory.

The robot model is fitted on the built-in demo walks (six cycles, retargeted onto the OP3
with the map method and time scaling). For a 100-frame and a 1000-frame cycle (the
training mean duration, at 100 / duration and 1000 / duration fps) it times
:func:`fpca_robot.model.limits_qp.respect_limits` (constraint build, the feasibility test and,
when needed, daqp on a working set of rows) for requests drawn with
``|alpha_i| <= 5 sqrt(lambda_i)`` that the limits move, and for one already inside them
(the mean motion, 30 % slower); the peer is quadprog (Goldfarb-Idnani, dense) on every
row of the same constraints.
Times are CPU time per call (median; the cores are shared, so wall time would also count
the other processes). Run: ``python benchmarks/bench_synthesis_limits.py``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

import numpy as np
import quadprog
from threadpoolctl import threadpool_limits

from fpca_robot.demo.family import generate_family
from fpca_robot.errors import InfeasibleMotionError
from fpca_robot.model.limit_constraints import build_constraints
from fpca_robot.model.limits_qp import respect_limits
from fpca_robot.model.robot_model import RobotMotionModel
from fpca_robot.retarget import retarget
from fpca_robot.robot import load_robot


def cpu_median(fn: Callable[[], object], repeats: int) -> float:
    """Median CPU time [s] of ``fn`` over ``repeats`` calls (after one warm-up)."""
    fn()
    times = []
    for _ in range(repeats):
        t = time.process_time()
        fn()
        times.append(time.process_time() - t)
    return float(np.median(times))


def walk_model() -> RobotMotionModel:
    """The robot model of the six retargeted demo walks (4 eigen-motions)."""
    robot = load_robot("op3")
    clips = generate_family(families=("walk",), clips_per_family=6)
    trajs = [retarget(m, robot, "map", time_scale=True).trajectory for m in clips]
    return RobotMotionModel.fit_trajectories(trajs, n_components=4)


def _quadprog_full(model: RobotMotionModel, request: np.ndarray, duration: float, fps: float,
                   lo: np.ndarray, hi: np.ndarray, vel: np.ndarray) -> np.ndarray:
    cons = build_constraints(model, duration, lo, hi, vel, fps=fps)
    a = np.vstack([cons.a, -cons.a])
    b = np.concatenate([cons.lower - cons.offset, cons.offset - cons.upper])
    m = request.shape[0]
    return np.asarray(quadprog.solve_qp(np.eye(m), request, a.T.copy(), b, 0)[0])


def bench_respect_limits(model: RobotMotionModel, frames: int, n_requests: int = 15,
                         repeats: int = 5, seed: int = 0) -> dict[str, float]:
    """Median CPU times [s] of limit-aware synthesis for a ``frames``-frame cycle.

    Returns:
        ``qp`` (requests the limits move), ``feasible`` (a request already inside),
        ``quadprog`` (the peer on the full rows), ``synth`` (the unconstrained
        trajectory), and the counts ``moved``, ``infeasible``, ``rows``.
    """
    robot = load_robot("op3")
    lo, hi = robot.position_limits()
    vel = robot.velocity_limits()
    duration = model.mean_duration
    fps = frames / duration
    rng = np.random.default_rng(seed)
    moved: list[np.ndarray] = []
    infeasible = 0
    while len(moved) < n_requests:
        request = 5.0 * model.stddevs * rng.uniform(-1.0, 1.0, model.n_components)
        try:
            _, rep = respect_limits(model, request, duration, lo, hi, vel, fps=fps)
        except InfeasibleMotionError:
            infeasible += 1
            continue
        if rep.changed:
            moved.append(request)
    qp = [cpu_median(lambda r=r: respect_limits(model, r, duration, lo, hi, vel, fps=fps),
                     repeats) for r in moved]
    peer = [cpu_median(lambda r=r: _quadprog_full(model, r, duration, fps, lo, hi, vel),
                       max(1, repeats // 2)) for r in moved[:5]]
    # The mean motion, 30 % slower (same frame count), is inside the limits.
    zero = np.zeros(model.n_components)
    slow = 1.3 * duration
    _, rep = respect_limits(model, zero, slow, lo, hi, vel, fps=frames / slow)
    assert not rep.changed
    return {
        "qp": float(np.median(qp)),
        "feasible": cpu_median(lambda: respect_limits(model, zero, slow, lo, hi, vel,
                                                      fps=frames / slow), repeats * 3),
        "quadprog": float(np.median(peer)),
        "synth": cpu_median(lambda: model.synthesize(zero, duration=duration, fps=fps),
                            repeats * 3),
        "moved": float(len(moved)), "infeasible": float(infeasible),
        "rows": float(rep.n_constraints),
    }


def main() -> int:
    model = walk_model()
    print(f"robot model: {len(model.clip_names)} walk cycles, {model.n_joints} joints, "
          f"{model.n_components} eigen-motions, cycle {model.mean_duration:.3f} s")
    print(f"{'frames':>7} {'rows':>7} {'QP (moved)':>11} {'feasible':>9} {'quadprog':>9} "
          f"{'ratio':>6} {'synth':>8}")
    with threadpool_limits(limits=1, user_api="blas"):
        for frames in (100, 1000):
            r = bench_respect_limits(model, frames)
            print(f"{frames:>7} {int(r['rows']):>7} {r['qp'] * 1e3:>9.2f}ms "
                  f"{r['feasible'] * 1e3:>7.2f}ms {r['quadprog'] * 1e3:>7.2f}ms "
                  f"{r['quadprog'] / r['qp']:>5.1f}x {r['synth'] * 1e3:>6.3f}ms"
                  f"   ({int(r['moved'])} moved requests, {int(r['infeasible'])} infeasible "
                  "skipped)")
    print("QP (moved): respect_limits when the request must move (build + daqp on a working "
          "set);\nfeasible: a request already inside (build + check); quadprog: the peer on "
          "all rows;\nratio: quadprog / QP; synth: the unconstrained trajectory.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
