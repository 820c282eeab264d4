"""Retargeting quality on the validation's clips: penetration, collisions, accelerations.

For each clip (the built-in walk, jog, shuffle and upstairs families, three cycles each at
60 fps, and the Bandai ``walk_normal_001``), retargets with ``--method ik --time-scale``
(or without time scaling) and
validates on the robot's scene, printing per clip: floor penetration [mm], self-collision
depth [mm] (and the geoms), peak acceleration [rad/s^2] (and the joint), peak torque
[N m], how long physics playback stays upright [s] of the clip's duration, and, for the
one-cycle version of each built-in clip, the wrap jump (largest ``|q[0] - q[T-1]|`` over
the largest step inside the cycle; about 1 for a cycle that closes smoothly).

Options select the retargeting flags (``--smooth``, ``--no-clearance``, ...), so the same
script measures before and after.

Usage: python benchmarks/retarget_quality.py [--smooth] [--no-time-scale] [--legacy] [--json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from fpca_robot.demo.family import generate_clip
from fpca_robot.motion.bvh import read_bvh
from fpca_robot.motion.motion import Motion
from fpca_robot.retarget import retarget
from fpca_robot.robot import load_robot
from fpca_robot.robot.config import RobotConfig
from fpca_robot.validation.validate import validate_trajectory

FAMILIES = ("walk", "jog", "shuffle", "upstairs")
BANDAI = "bandai_dataset2/dataset-2_walk_normal_001.bvh"


def _check(report: dict[str, Any], name: str) -> dict[str, Any]:
    return next(c for c in report["checks"] if c["name"] == name)


def _row(label: str, motion: Motion, robot: RobotConfig, opts: dict[str, Any],
         scale: bool) -> dict[str, Any]:
    start = time.perf_counter()
    result = retarget(motion, robot, "ik", time_scale=scale, **opts)
    took = time.perf_counter() - start
    report = validate_trajectory(robot, result.trajectory, where=label).to_json()
    acc = _check(report, "acceleration_limit")
    col = _check(report, "self_collision")
    up = _check(report, "physics_upright")
    torque = _check(report, "joint_torque")
    return {
        "clip": label,
        "penetration_mm": _check(report, "floor_penetration")["value"],
        "self_collision_mm": col["value"],
        "collision_detail": col["detail"],
        "peak_acc": acc["value"],
        "acc_detail": acc["detail"],
        "peak_torque_nm": torque["value"],
        "upright_s": up["value"],
        "duration_s": up["threshold"],
        "skating_mm": _check(report, "foot_skating")["value"],
        "foot_error_median_mm": result.foot_error_mm()["median"],
        "time_scale": result.report.time_scale,
        "retarget_s": took,
    }


def _wrap_jump(motion: Motion, robot: RobotConfig, opts: dict[str, Any], scale: bool) -> float:
    q = retarget(motion, robot, "ik", time_scale=scale, **opts).trajectory.q
    steps = np.abs(np.diff(q, axis=0)).max(axis=0)
    wrap = np.abs(q[0] - q[-1])
    return float((wrap / np.maximum(steps, 1e-9)).max())


def main() -> None:
    here = Path(__file__).resolve().parents[1]
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--mocap", type=Path, default=here.parent / "shared" / "mocap")
    parser.add_argument("--smooth", action="store_true", help="retarget with smooth=True")
    parser.add_argument("--no-clearance", action="store_true",
                        help="retarget with clearance=False")
    parser.add_argument("--no-ground", action="store_true", help="retarget with ground=False")
    parser.add_argument("--legacy", action="store_true",
                        help="call retarget with no new options (the code before them)")
    parser.add_argument("--no-time-scale", action="store_true",
                        help="retarget without --time-scale (velocity rate limiting only)")
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    args = parser.parse_args()
    robot = load_robot("op3")
    opts: dict[str, Any] = {} if args.legacy else {
        "smooth": args.smooth, "clearance": not args.no_clearance, "ground": not args.no_ground}
    clips: list[tuple[str, Motion]] = [
        (f, generate_clip(f, seed=0, n_cycles=3, fps=60.0)) for f in FAMILIES]
    bandai = args.mocap / BANDAI
    if bandai.exists():
        clips.append(("bandai walk_normal_001", read_bvh(bandai)))
    scale = not args.no_time_scale
    rows = [_row(label, m, robot, opts, scale) for label, m in clips]
    wraps = {}
    for f in FAMILIES:
        one = generate_clip(f, seed=0, n_cycles=1, fps=60.0)
        wraps[f] = {"open": _wrap_jump(one, robot, opts, scale)}
        if not args.legacy:
            wraps[f]["periodic"] = _wrap_jump(one, robot, {**opts, "periodic": True}, scale)
    if args.json:
        print(json.dumps({"options": opts, "rows": rows, "wrap_jump": wraps}, indent=2))
        return
    print(f"retarget ik{' --time-scale' if scale else ''}, options "
          f"{opts or 'none (legacy call)'}")
    head = (f"{'clip':<24}{'pen mm':>8}{'coll mm':>9}{'acc':>8}{'torque':>8}{'upright':>14}"
            f"{'skate':>7}{'foot mm':>8}{'slow':>6}")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['clip']:<24}{r['penetration_mm']:>8.2f}{r['self_collision_mm']:>9.2f}"
              f"{r['peak_acc']:>8.1f}{r['peak_torque_nm']:>8.2f}"
              f"{r['upright_s']:>7.2f}/{r['duration_s']:<5.2f}s{r['skating_mm']:>7.1f}"
              f"{r['foot_error_median_mm']:>8.2f}{r['time_scale']:>6.2f}")
    print()
    for r in rows:
        print(f"{r['clip']}: {r['acc_detail']}; collision {r['collision_detail']}")
    print()
    for f, w in wraps.items():
        print(f"wrap jump {f} (one cycle): " + ", ".join(f"{k} {v:.2f}" for k, v in w.items()))


if __name__ == "__main__":
    main()
