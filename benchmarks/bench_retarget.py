"""Retargeting speed and foot-path accuracy on the shared Bandai normal walks.

Prints, for the map and ik methods, frames per second end to end (calibration, joint map,
IK, limits, root path; the BVH parse excluded) and the foot-path error (robot ankle point
vs the human ankle path relative to the hip, scaled by the leg-length ratio) as median and
max in mm. The ik solver is timed twice: the batched Levenberg-Marquardt (default) and
mink's QP per frame (daqp), warm-started frame to frame. Peer: GMR reports 35-70 frames/s
for its per-frame IK; the target here is >= 1,000 frames/s for ik.

Usage: python benchmarks/bench_retarget.py [--mocap ../shared/mocap] [--mink-clips 4]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from fpca_robot.motion.bvh import read_bvh
from fpca_robot.motion.motion import Motion
from fpca_robot.retarget import RetargetResult, retarget
from fpca_robot.retarget.ik import foot_errors, foot_targets, robot_legs, solve_ik
from fpca_robot.retarget.mapping import map_angles
from fpca_robot.robot import load_robot

GMR_FPS = (35.0, 70.0)
TARGET_IK_FPS = 1000.0
TARGET_MEDIAN_MM = 5.0


def _timed(fn: object, *args: object, **kwargs: object) -> tuple[RetargetResult, float]:
    start = time.perf_counter()
    out = fn(*args, **kwargs)  # type: ignore[operator]
    return out, time.perf_counter() - start


def main() -> None:
    here = Path(__file__).resolve().parents[1]
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--mocap", type=Path, default=here.parent / "shared" / "mocap")
    parser.add_argument("--mink-clips", type=int, default=4,
                        help="walks to time the mink solver on (it is slow)")
    parser.add_argument("--repeat", type=int, default=3, help="best of N timings per clip")
    args = parser.parse_args()
    clips = sorted((args.mocap / "bandai_dataset2").glob("dataset-2_walk_normal_*.bvh"))
    if not clips:
        raise SystemExit(f"no Bandai normal walks under {args.mocap}")
    robot = load_robot("op3")
    motions: list[Motion] = [read_bvh(p) for p in clips]
    frames = sum(m.n_frames for m in motions)
    print(f"{len(motions)} Bandai normal walks, {frames} frames at 30 fps")

    rows: dict[str, list[float]] = {"map": [], "ik": []}
    errors: dict[str, list[np.ndarray]] = {"map": [], "ik": [], "ik (time-scaled)": [],
                                           "map (time-scaled)": []}
    for motion in motions:
        for method in ("map", "ik"):
            best = np.inf
            for _ in range(args.repeat):
                result, dt = _timed(retarget, motion, robot, method)
                best = min(best, dt)
            rows[method].append(best)
            errors[method].append(result.foot_errors_m.ravel() * 1000)
            scaled = retarget(motion, robot, method, time_scale=True)
            errors[f"{method} (time-scaled)"].append(scaled.foot_errors_m.ravel() * 1000)

    solve_time = 0.0
    mink_time = 0.0
    mink_frames = 0
    mink_err: list[np.ndarray] = []
    for k, motion in enumerate(motions):
        q_map, calib = map_angles(motion, robot)
        legs = robot_legs(robot, calib)
        targets = foot_targets(motion, calib, legs)
        best = np.inf
        for _ in range(args.repeat):
            _, dt = _timed(solve_ik, q_map, legs, targets, "batch")
            best = min(best, dt)
        solve_time += best
        if k < args.mink_clips:
            q_mink, dt = _timed(solve_ik, q_map, legs, targets, "mink")
            mink_time += dt
            mink_frames += motion.n_frames
            mink_err.append(foot_errors(q_mink, legs, targets).ravel() * 1000)

    print("\nspeed (frames/s; GMR per-frame IK: 35-70)")
    for method in ("map", "ik"):
        fps = frames / sum(rows[method])
        print(f"  {method:<4} end to end       {fps:10.0f}   x{fps / GMR_FPS[1]:.0f}-"
              f"{fps / GMR_FPS[0]:.0f} GMR")
    ik_fps = frames / solve_time
    print(f"  ik   solve only (batch)  {ik_fps:10.0f}   target >= {TARGET_IK_FPS:.0f}: "
          f"{'met' if frames / sum(rows['ik']) >= TARGET_IK_FPS else 'NOT met'} end to end")
    if mink_frames:
        mfps = mink_frames / mink_time
        print(f"  ik   solve only (mink)   {mfps:10.0f}   on {args.mink_clips} clips "
              f"({mink_frames} frames); batch is x{ik_fps / mfps:.0f} faster")

    print("\nfoot-path error after scaling (mm, both feet, every frame)")
    for label, chunks in errors.items():
        e = np.concatenate(chunks)
        print(f"  {label:<18} median {np.median(e):7.3f}   p95 {np.percentile(e, 95):7.2f}"
              f"   max {e.max():7.2f}")
    if mink_err:
        e = np.concatenate(mink_err)
        print(f"  {'ik, mink solver':<18} median {np.median(e):7.3f}   p95 "
              f"{np.percentile(e, 95):7.2f}   max {e.max():7.2f}   (before limits)")
    ik_median = float(np.median(np.concatenate(errors["ik"])))
    print(f"\nik median {ik_median:.3f} mm: target < {TARGET_MEDIAN_MM:.0f} mm "
          f"{'met' if ik_median < TARGET_MEDIAN_MM else 'NOT met'}")


if __name__ == "__main__":
    main()
