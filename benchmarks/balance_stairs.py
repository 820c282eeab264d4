"""Balanced stair climbs in physics: the built-in upstairs and downstairs, on their own steps.

Each built-in stair cycle (``upstairs`` and ``downstairs``, clip 0 by default, one cycle
repeated by the ``[balance]`` table's ``cycles``) is retargeted with ``--balance
--torque-scale`` and validated with ``--terrain auto`` (stairs from the balanced
trajectory's own footfalls): every check with the stabilizer, then physics open loop. Per
clip it prints the plan (the motion's rise per step and the rise planned, the step
lengths, pace and torque factors), the terrain validated on (treads, rises, runs), the
hard checks that failed, and for both playbacks the upright time against the whole
duration, the steps climbed in physics (treads from the start to the farthest one a foot
stood on, loaded) against the staircase's, and where the robot fell (time, tilt, reason).
The target (issue 9, deliver 5): with the stabilizer, at least 4 steps climbed.

Run: ``python benchmarks/balance_stairs.py [--clips 0,1] [--json out.json]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from fpca_robot.balance.retarget import balanced_retarget
from fpca_robot.demo.family import generate_clip
from fpca_robot.errors import FpcaRobotError
from fpca_robot.retarget import retarget
from fpca_robot.robot import load_robot
from fpca_robot.robot.scene import prepare
from fpca_robot.validation.report import Thresholds
from fpca_robot.validation.validate import _physics, terrain_model, validate_trajectory

TARGET_STEPS = 4


def _playback(phys: dict[str, Any]) -> dict[str, Any]:
    stairs = phys.get("stairs") or {}
    return {"upright_s": phys["upright_s"], "duration_s": phys["duration_s"],
            "steps_climbed": stairs.get("steps_climbed"),
            "planned_steps": stairs.get("planned_steps"),
            "footfalls": phys["steps"], "fell_at_s": phys["fell_at_s"],
            "fall_reason": phys["fall_reason"], "max_tilt_deg": phys["max_tilt_deg"]}


def run_clip(family: str, index: int) -> dict[str, Any]:
    """Retarget, plan and validate one built-in stair clip (see the module docstring)."""
    robot = load_robot("op3")
    motion = generate_clip(family, seed=0, clip_index=index, n_cycles=1, fps=60.0)
    t0 = time.perf_counter()
    res = balanced_retarget(motion, robot, retarget(motion, robot, "ik", periodic=True),
                            periodic=True, torque_scale=True)
    plan_s = time.perf_counter() - t0
    info = res.corrections["balance"]
    report = validate_trajectory(robot, res.trajectory, stabilizer=True, terrain="auto")
    prep = prepare(robot, res.trajectory)
    model, choice = terrain_model(robot, prep, "auto")
    open_loop, _ = _physics(robot, prep, Thresholds(), stabilizer=False, hold_s=2.0,
                            min_cycles=3, model=model, stairs=choice.stairs)
    assert report.physics is not None and report.terrain is not None
    return {"clip": f"{family}_{index:03d}", "plan_s": plan_s, "stairs": info["stairs"],
            "pace_factor": info["pace_factor"],
            "torque_factor": res.corrections.get("torque_time_scale", 1.0),
            "duration_s": res.trajectory.t[-1],
            "terrain": {k: report.terrain[k] for k in ("kind", "treads", "rises_m",
                                                       "runs_m")},
            "hard_failures": report.hard_failures,
            "stabilizer": _playback(dict(report.physics)),
            "open_loop": _playback(open_loop)}


def _line(r: dict[str, Any]) -> str:
    st, ter = r["stairs"], r["terrain"]
    out = [f"{r['clip']}: rise {1000 * st['rise_m']:+.0f} mm ({100 * st['rise_share']:.0f} % "
           f"of the motion's {1000 * st['motion_rise_m']:+.0f}), steps "
           f"{1000 * st['step_length_m']['min']:.0f}-{1000 * st['step_length_m']['max']:.0f}"
           f" mm, pace x{r['pace_factor']:.1f} x{r['torque_factor']:.2f}, "
           f"{r['duration_s']:.1f} s, planned in {r['plan_s']:.0f} s",
           f"  terrain: {ter['kind']}, {ter['treads']} treads, rises "
           f"{[round(1000 * x) for x in ter['rises_m']]} mm, runs "
           f"{[round(1000 * x) for x in ter['runs_m']]} mm; hard failures: "
           f"{', '.join(r['hard_failures']) or 'none'}"]
    for key in ("stabilizer", "open_loop"):
        p = r[key]
        fell = (f"fell at {p['fell_at_s']:.2f} s ({p['fall_reason']})" if p["fell_at_s"]
                is not None else "upright")
        ok = "ok" if (p["steps_climbed"] or 0) >= TARGET_STEPS else "short"
        out.append(f"  {key:<10} upright {p['upright_s']:.1f} of {p['duration_s']:.1f} s, "
                   f"{p['steps_climbed']} of {p['planned_steps']} steps climbed [{ok}], "
                   f"{p['footfalls']} footfalls, {fell}")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; 0 when every clip climbs the target steps with the stabilizer."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", default="0", help="built-in clip indices, e.g. 0,1 (0)")
    ap.add_argument("--json", default=None, help="also write the results as JSON")
    args = ap.parse_args(argv)
    results = []
    for family in ("upstairs", "downstairs"):
        for index in (int(x) for x in args.clips.split(",")):
            try:
                r = run_clip(family, index)
            except FpcaRobotError as exc:
                print(f"{family}_{index:03d}: {exc}")
                results.append({"clip": f"{family}_{index:03d}", "error": str(exc)})
                continue
            print(_line(r), flush=True)
            results.append(r)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(results, fh, indent=2, default=float)
    good = all("error" not in r and (r["stabilizer"]["steps_climbed"] or 0) >= TARGET_STEPS
               for r in results)
    return 0 if good else 1


if __name__ == "__main__":
    sys.exit(main())
