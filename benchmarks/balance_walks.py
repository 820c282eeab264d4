"""Balanced walks in physics: the issue's targets, clip by clip.

Every walk (the 24 Bandai-Namco normal walks in ``../shared/mocap/bandai_dataset2`` and
the four built-in walks, one cycle each, repeated by the ``[balance]`` table's ``cycles``)
is retargeted with ``--balance --torque-scale`` and validated: all checks with the
stabilizer, then physics open loop. Per clip it prints the plan (the range of the support
phases' time scales, the torque factor, stride scale, ZMP margin), the hard checks that
failed, and for both playbacks the upright time against the whole duration (motion and
2 s hold), the footfalls made in physics, the distance along the planned heading against
the plan's, and the speed (that distance over the motion's duration, settle included).
The targets (issue 9): with the stabilizer, hard checks pass, upright the whole duration,
>= 8 steps, >= 10 s, >= 80 % of the planned distance at >= 0.08 m/s; open loop,
>= 8 steps upright on the built-in walks. ``--perturb N`` also plays a built-in walk of at
least 30 s (twenty cycles) on N perturbed models with the stabilizer.

Run: ``python benchmarks/balance_walks.py [--mocap ../shared/mocap] [--start I]
[--limit K] [--builtin-only | --bandai-only] [--perturb 20] [--json out.json]`` (``--start``
and ``--limit`` pick a slice of the clips, to run parts in parallel).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

from fpca_robot.balance import balance_config
from fpca_robot.balance.retarget import balanced_retarget
from fpca_robot.demo.family import generate_clip
from fpca_robot.errors import FpcaRobotError
from fpca_robot.motion.bvh import read_bvh
from fpca_robot.motion.motion import Motion
from fpca_robot.retarget import retarget
from fpca_robot.robot import load_robot
from fpca_robot.robot.scene import prepare
from fpca_robot.validation.report import Thresholds
from fpca_robot.validation.validate import (
    _physics,
    perturbation_report,
    validate_trajectory,
)

TARGET_STEPS = 8
TARGET_SECONDS = 10.0
TARGET_DISTANCE = 0.8
TARGET_SPEED = 0.08


def _clips(mocap: Path, builtin_only: bool, limit: int | None = None
           ) -> list[tuple[str, Motion, bool]]:
    out: list[tuple[str, Motion, bool]] = [
        (f"builtin walk_{i:03d}", generate_clip("walk", seed=0, clip_index=i, n_cycles=1,
                                                fps=30.0), True) for i in range(4)]
    folder = mocap / "bandai_dataset2"
    if not builtin_only and folder.is_dir():
        for path in sorted(folder.glob("dataset-2_walk_normal_*.bvh")):
            out.append((path.stem.replace("dataset-2_", ""), read_bvh(path), False))
    return out[:limit] if limit else out


def _one(name: str, motion: Motion, periodic: bool, robot: Any) -> dict[str, Any]:
    row: dict[str, Any] = {"clip": name}
    start = time.perf_counter()
    try:
        res = retarget(motion, robot, "ik", periodic=periodic, torque_scale=True, balance=True)
    except FpcaRobotError as exc:
        row["error"] = str(exc)
        return row
    row["plan_s"] = time.perf_counter() - start
    bal = res.corrections["balance"]
    traj = res.trajectory
    row.update(pace=bal["pace_factor"], phase_pace=bal["phase_pace"],
               pacing=res.corrections.get("pacing", {}),
               torque=res.corrections["torque_time_scale"],
               stride=bal["stride_scale"], zmp_margin_mm=bal["zmp_margin_mm"],
               plan_speed=bal["speed_m_per_s"], plan_steps=bal["footfalls"])
    report = validate_trajectory(robot, traj, stabilizer=True).to_json()
    closed = report["physics"]
    row["hard_failures"] = report["hard_failures"]
    row["closed"] = {k: closed[k] for k in ("upright_s", "duration_s", "steps", "distance_m",
                                             "planned_distance_m", "speed_m_per_s")}
    prep = prepare(robot, traj)
    open_loop, _ = _physics(robot, prep, Thresholds(), stabilizer=False, hold_s=2.0,
                            min_cycles=3)
    row["open"] = {k: open_loop[k] for k in ("upright_s", "duration_s", "steps",
                                              "distance_m", "planned_distance_m",
                                              "speed_m_per_s")}
    c = row["closed"]
    ratio = c["distance_m"] / c["planned_distance_m"] if c["planned_distance_m"] else 0.0
    row["targets"] = {
        "hard_checks": not report["hard_failures"],
        "upright_whole": c["upright_s"] >= c["duration_s"] - 1e-6,
        "steps": c["steps"] >= TARGET_STEPS,
        "seconds": c["duration_s"] >= TARGET_SECONDS,
        "distance": ratio >= TARGET_DISTANCE,
        "speed": c["speed_m_per_s"] >= TARGET_SPEED,
        "open_loop_steps": (row["open"]["steps"] >= TARGET_STEPS
                            and row["open"]["upright_s"] >= row["open"]["duration_s"] - 1e-6),
    }
    return row


def _line(r: dict[str, Any]) -> str:
    if "error" in r:
        return f"{r['clip']:<22} ERROR {r['error']}"
    c, o = r["closed"], r["open"]
    ratio = c["distance_m"] / c["planned_distance_m"] if c["planned_distance_m"] else 0.0
    o_ratio = o["distance_m"] / o["planned_distance_m"] if o["planned_distance_m"] else 0.0
    lo, hi = r["phase_pace"]
    return (f"{r['clip']:<22} pace x{lo:.2f}-{hi:.2f} torque x{r['torque']:.2f} stride "
            f"x{r['stride']:.2f} zmp {r['zmp_margin_mm']:5.1f} mm | closed "
            f"{c['upright_s']:5.1f}/{c['duration_s']:5.1f} s {c['steps']:2d} steps "
            f"{100 * ratio:5.1f} % {c['speed_m_per_s']:.3f} m/s "
            f"fail={','.join(r['hard_failures']) or '-'} | open {o['upright_s']:5.1f}/"
            f"{o['duration_s']:5.1f} s {o['steps']:2d} steps {100 * o_ratio:5.1f} % "
            f"{o['speed_m_per_s']:.3f} m/s | plan {r['plan_s']:.0f} s")


def main(argv: list[str] | None = None) -> int:
    """Run the walks (and perturbations), print per-clip lines and the target counts."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mocap", type=Path, default=Path("../shared/mocap"))
    ap.add_argument("--limit", type=int, default=None)
    ap.add_argument("--start", type=int, default=0, help="first clip (0: built-in walk_000)")
    ap.add_argument("--bandai-only", action="store_true")
    ap.add_argument("--builtin-only", action="store_true")
    ap.add_argument("--perturb", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    robot = load_robot("op3")
    rows = []
    clips = _clips(args.mocap, args.builtin_only, None)
    if args.bandai_only:
        clips = [c for c in clips if not c[2]]
    clips = clips[args.start:]
    clips = clips[:args.limit] if args.limit else clips
    for name, motion, periodic in clips:
        row = _one(name, motion, periodic, robot)
        rows.append(row)
        print(_line(row), flush=True)
    done = [r for r in rows if "targets" in r]
    print(f"\n{len(done)} of {len(rows)} clips balanced; targets met:")
    for key in ("hard_checks", "upright_whole", "steps", "seconds", "distance", "speed",
                "open_loop_steps"):
        print(f"  {key:<16} {sum(r['targets'][key] for r in done)} / {len(done)}")
    out: dict[str, Any] = {"clips": rows}
    if args.perturb:
        # twenty cycles of the built-in walk last more than 30 s at the balanced pace
        cfg = dataclasses.replace(balance_config(robot), cycles=20)
        motion = generate_clip("walk", seed=0, clip_index=0, n_cycles=1, fps=30.0)
        res = balanced_retarget(motion, robot, retarget(motion, robot, "ik", periodic=True),
                               periodic=True, torque_scale=True, config=cfg)
        pert = perturbation_report(robot, res.trajectory, args.perturb, seed=1,
                                   stabilizer=True)
        dur = pert["runs"][0]["duration_s"]
        print(f"\nperturbation: {args.perturb} models, {dur:.1f} s each (walk and hold), "
              f"stabilizer on: {100 * pert['upright_fraction']:.0f} % stay up")
        for run in pert["runs"]:
            print(f"  mass x{run['mass_total']:.2f} friction x{run['friction']:.2f} gain "
                  f"x{run['gain_min']:.2f}-{run['gain_max']:.2f} contact x{run['contact']:.2f}"
                  f": upright {run['upright_s']:.1f} s, {run['steps']} steps")
        out["perturbation"] = pert
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
