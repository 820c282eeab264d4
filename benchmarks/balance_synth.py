"""Synthesized walks, balanced, in physics: the issue's second target, case by case.

A model of the 24 Bandai-Namco normal walks (``fpca-robot fit --cycles`` on
``../shared/mocap/bandai_dataset2/dataset-2_walk_normal_*.bvh``: each complete gait cycle
one example) synthesizes (``fpca-robot synth``) six walks:

- one cycle each at the mean and at +-1.5 sqrt(lambda) on the first and on the second
  component (the other coefficients 0), repeated by the ``[balance]`` table's ``cycles``
  (``retarget --periodic``);
- a walk-to-walk transition over six cycles (``synth --from A --to B --cycles 6``), from
  the clip lowest on the first component to the clip highest on it (each clip's mean over
  its cycles), retargeted as one non-periodic walk.

Each is retargeted with ``--balance --torque-scale`` and validated as
``benchmarks/balance_walks.py`` does (all checks with the stabilizer, then physics open
loop). Printed per case: upright time against the whole duration (motion and 2 s hold),
footfalls made in physics, distance along the planned heading over the plan's, speed,
whether every hard check passed, and the open-loop upright time and footfalls; then the
targets met (issue 9: with the stabilizer, hard checks pass, upright the whole duration,
>= 8 steps, >= 10 s, >= 80 % of the planned distance at >= 0.08 m/s).

Run: ``python benchmarks/balance_synth.py [--mocap ../shared/mocap] [--jobs 2]
[--cases mean,c1+,...] [--json out.json] [--keep DIR]``. Several minutes a case on two
loaded cores (planning with torque scaling dominates).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from balance_walks import TARGET_DISTANCE, TARGET_SECONDS, TARGET_SPEED, TARGET_STEPS, _one

SD = 1.5
CASES = ("mean", "c1+", "c1-", "c2+", "c2-", "transition")
TRANSITION_CYCLES = 6


def _cli(*args: str) -> str:
    """Run ``fpca-robot ARGS`` (this interpreter, this checkout); its standard output."""
    done = subprocess.run([sys.executable, "-m", "fpca_robot", *args], check=True,
                          capture_output=True, text=True)
    return done.stdout


def _clip_stem(name: str) -> str:
    """``.../dataset-2_walk_normal_003.bvh[49:81]`` -> ``walk_normal_003``."""
    return Path(name.split("[")[0]).stem.replace("dataset-2_", "")


def prepare(mocap: Path, work: Path, cases: tuple[str, ...]) -> dict[str, Any]:
    """Fit the model and synthesize the cases' BVH files; what was made, per case."""
    from fpca_robot.model.motion_file import load_model

    clips = sorted(str(p) for p in (mocap / "bandai_dataset2").glob(
        "dataset-2_walk_normal_*.bvh"))
    if len(clips) != 24:
        raise SystemExit(f"expected the 24 normal walks in {mocap / 'bandai_dataset2'}, "
                         f"found {len(clips)}")
    model_path = work / "walk_normal.npz"
    fit = json.loads(_cli("fit", *clips, "--cycles", "-o", str(model_path), "--json"))
    model = load_model(model_path)
    std = np.sqrt(np.clip(model.eigenvalues[:2], 0.0, None))
    out: dict[str, Any] = {"model": {"clips": len(clips), "cycles": fit["n_clips"],
                                     "components": fit["n_components"],
                                     "sqrt_lambda": std.tolist()}, "cases": {}}
    for case in cases:
        path = work / f"{case}.bvh"
        if case == "transition":
            stems = [_clip_stem(n) for n in model.clip_names]
            names = sorted(set(stems))
            mean1 = {s: float(np.mean([model.scores[i, 0] for i, t in enumerate(stems)
                                       if t == s])) for s in names}
            lo, hi = min(mean1, key=mean1.__getitem__), max(mean1, key=mean1.__getitem__)
            _cli("synth", str(model_path), "--from", lo, "--to", hi, "--cycles",
                 str(TRANSITION_CYCLES), "-o", str(path))
            out["cases"][case] = {"bvh": str(path), "periodic": False,
                                  "from": lo, "to": hi, "cycles": TRANSITION_CYCLES,
                                  "from_score_1": mean1[lo], "to_score_1": mean1[hi]}
            continue
        coef = np.zeros(2)
        if case != "mean":
            coef[int(case[1]) - 1] = (SD if case[2] == "+" else -SD) * std[int(case[1]) - 1]
        _cli("synth", str(model_path), f"--coef={coef[0]:.10g},{coef[1]:.10g}", "--cycles",
             "1", "-o", str(path))
        out["cases"][case] = {"bvh": str(path), "periodic": True, "coef": coef.tolist()}
    return out


def run_case(case: str, info: dict[str, Any]) -> dict[str, Any]:
    """Retarget with balance, validate with the stabilizer and open loop (one case)."""
    from fpca_robot.motion.bvh import read_bvh
    from fpca_robot.robot import load_robot

    start = time.perf_counter()
    row = _one(case, read_bvh(info["bvh"]), bool(info["periodic"]), load_robot("op3"))
    row["wall_s"] = time.perf_counter() - start
    return row


def _table(rows: list[dict[str, Any]]) -> str:
    head = (f"{'case':<11} {'upright/duration s':>19} {'steps':>5} {'distance':>9} "
            f"{'speed m/s':>9} {'hard':>5} | {'open loop s':>13} {'steps':>5} | plan")
    lines = [head, "-" * len(head)]
    for r in rows:
        if "error" in r:
            lines.append(f"{r['clip']:<11} NOT BALANCED: {r['error']}")
            continue
        c, o = r["closed"], r["open"]
        ratio = c["distance_m"] / c["planned_distance_m"] if c["planned_distance_m"] else 0.0
        lines.append(
            f"{r['clip']:<11} {c['upright_s']:>8.1f} / {c['duration_s']:<8.1f} "
            f"{c['steps']:>5d} {100 * ratio:>8.1f}% {c['speed_m_per_s']:>9.3f} "
            f"{'pass' if not r['hard_failures'] else ','.join(r['hard_failures']):>5} | "
            f"{o['upright_s']:>5.1f} / {o['duration_s']:<5.1f} {o['steps']:>5d} | "
            f"pace x{r['pace']:.2f} torque x{r['torque']:.2f} stride x{r['stride']:.2f}, "
            f"ZMP margin {r['zmp_margin_mm']:.1f} mm, {r['plan_speed']:.3f} m/s planned, "
            f"{r['wall_s']:.0f} s")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Fit, synthesize, balance and validate the cases; print the table and targets."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mocap", type=Path, default=Path("../shared/mocap"))
    ap.add_argument("--jobs", type=int, default=1, help="cases run in parallel")
    ap.add_argument("--cases", default=",".join(CASES),
                    help=f"comma-separated subset of {','.join(CASES)}")
    ap.add_argument("--keep", type=Path, default=None,
                    help="write the model and the synthesized BVH files here")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    cases = tuple(c for c in args.cases.split(",") if c)
    unknown = [c for c in cases if c not in CASES]
    if unknown:
        ap.error(f"unknown cases {unknown}; expected some of {', '.join(CASES)}")
    if not (args.mocap / "bandai_dataset2").is_dir():
        print(f"no Bandai-Namco clips in {args.mocap}; nothing to measure")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        work = args.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        made = prepare(args.mocap, work, cases)
        m = made["model"]
        print(f"model: {m['cycles']} gait cycles of {m['clips']} normal walks, "
              f"{m['components']} components, sqrt(lambda_1,2) = "
              + ", ".join(f"{v:.4f}" for v in m["sqrt_lambda"]), flush=True)
        for case, info in made["cases"].items():
            what = (f"{info['from']} -> {info['to']}, {info['cycles']} cycles"
                    if case == "transition" else "coef " + ", ".join(
                        f"{v:+.4f}" for v in info["coef"]) + " (one cycle, repeated)")
            print(f"  {case:<11} {what}", flush=True)
        if args.jobs > 1:
            with ProcessPoolExecutor(args.jobs) as pool:
                futures = [pool.submit(run_case, c, made["cases"][c]) for c in cases]
                rows = [f.result() for f in futures]
        else:
            rows = [run_case(c, made["cases"][c]) for c in cases]
    print()
    print(_table(rows))
    done = [r for r in rows if "targets" in r]
    print(f"\n{len(done)} of {len(rows)} cases balanced; targets met (with the stabilizer: "
          f">= {TARGET_STEPS} steps, >= {TARGET_SECONDS:g} s, >= "
          f"{100 * TARGET_DISTANCE:.0f} % of the planned distance, >= {TARGET_SPEED} m/s):")
    for key in ("hard_checks", "upright_whole", "steps", "seconds", "distance", "speed",
                "open_loop_steps"):
        print(f"  {key:<16} {sum(r['targets'][key] for r in done)} / {len(done)}")
    if args.json:
        args.json.write_text(json.dumps({**made, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
