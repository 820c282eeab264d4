"""Leave-one-out accuracy of the motion model on the 24 Bandai normal walks.

What is measured, per held-out unit:

1. Cut the gait cycles of every walk (:func:`fpca_robot.motion.cycles.extract_cycles`: from a left
   touch-down up to, not including, the next: the periodic convention).
2. Fit the model (features, DTW to the medoid or linear time normalisation, ``s = 100``
   samples, 15 pose dims, 21 Fourier functions) on the other units.
3. Turn the held-out cycle into features with the training spec, align it to the training
   reference (DTW) or normalise it linearly (no DTW), resample to 100 frames: the truth.
4. Project it onto the first k eigen-motions (k = 1, 3, 5), reconstruct, back-project to
   features: the reconstruction.
5. RMSE in degrees over every frame and channel, for two channel sets:
   ``rotvec`` - the features (each joint's rotation vector relative to its reference,
   pelvis heading-free in the world), and ``euler`` - each joint's BVH Euler angles (order
   ZXY of the file) recomputed from both, differences wrapped to [-180, 180).

The energy spectrum is printed for both alignments, and, to show what continuous rotations
buy, for the same cycles with the file's Euler channels as features (wrapped as read, or
unwrapped per clip, which leaves 360 deg offsets between clips).

Two protocols: ``one-per-clip`` (the middle complete cycle of each walk: 24 units, leave
one out) and ``by-clip`` (all cycles of every walk; each fold leaves out all cycles of one
walk: 24 folds). Run: ``python benchmarks/accuracy_loo.py [--quick]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from fpca_robot.fda.pipeline import CurveOptions, fit_curves, make_basis
from fpca_robot.fda.posepca import PosePCA
from fpca_robot.model.features import FeatureSpec
from fpca_robot.model.motion_model import MotionModel
from fpca_robot.motion.bvh import read_bvh
from fpca_robot.motion.cycles import extract_cycles
from fpca_robot.motion.motion import Motion
from fpca_robot.motion.rotations import matrix_to_euler

BANDAI = Path(__file__).resolve().parents[1].parent / "shared" / "mocap" / "bandai_dataset2"
KS = (1, 3, 5)


def cycles_of(paths: list[Path]) -> list[list[Motion]]:
    out = []
    for p in paths:
        out.append(extract_cycles(read_bvh(p)))
    return out


def euler_of(model: MotionModel, feats: np.ndarray) -> np.ndarray:
    mats = model.spec.joint_rotations(feats)
    orders = [model.spec.skeleton.rotation_orders[j] for j in model.spec.joints]
    return np.stack([matrix_to_euler(mats[:, k], o) for k, o in enumerate(orders)], axis=1)


def errors(model: MotionModel, held: list[Motion]) -> dict[str, np.ndarray]:
    """Squared errors per k for the rotvec and euler channel sets, summed, and counts."""
    out = {f"{kind}{k}": np.zeros(2) for kind in ("rotvec", "euler") for k in KS}
    for clip in held:
        scores, truth = model.project(clip)
        truth_e = euler_of(model, truth)
        for k in KS:
            rec = model.reconstruct(scores[:k])
            d = np.degrees(rec - truth)
            out[f"rotvec{k}"] += (np.sum(d ** 2), d.size)
            de = (euler_of(model, rec) - truth_e + 180.0) % 360.0 - 180.0
            out[f"euler{k}"] += (np.sum(de ** 2), de.size)
    return out


def loo(units: list[list[Motion]], dtw: bool) -> dict[str, float]:
    total = {f"{kind}{k}": np.zeros(2) for kind in ("rotvec", "euler") for k in KS}
    for i in range(len(units)):
        train = [c for j, u in enumerate(units) if j != i for c in u]
        model = MotionModel.fit(train, n_components=max(KS), dtw=dtw)
        for key, val in errors(model, units[i]).items():
            total[key] += val
    return {k: float(np.sqrt(v[0] / v[1])) for k, v in total.items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one-per-clip protocol only")
    args = parser.parse_args()
    paths = sorted(BANDAI.glob("dataset-2_walk_normal_*.bvh"))
    if len(paths) != 24:
        print(f"expected 24 normal walks in {BANDAI}, found {len(paths)}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    per_clip = cycles_of(paths)
    middle = [[u[len(u) // 2]] for u in per_clip]
    print(f"{sum(len(u) for u in per_clip)} cycles from 24 walks "
          f"({time.perf_counter() - t0:.1f} s to cut)")
    print("\nenergy of the first five eigen-motions (all 24 walks):")
    for label, units in (("one-per-clip", middle), ("all cycles", per_clip)):
        for dtw in (False, True):
            full = MotionModel.fit([c for u in units for c in u], dtw=dtw)
            energy = full.energy[:5]
            print(f"  {label:<13}{'DTW' if dtw else 'linear':<7}"
                  + " / ".join(f"{100 * e:4.1f}" for e in energy)
                  + f" %  (sum {100 * energy.sum():.1f} %; 15 pose dims hold "
                  f"{100 * full.pose.energy_:.1f} % of the pose energy)")
    print("\nthe same (one-per-clip) with the file's Euler channels as features instead of "
          "rotation vectors:")
    cycles = [u[0] for u in middle]
    spec, clips = FeatureSpec.fit_transform(cycles)
    euler = []
    for clip in clips:
        rot, _ = spec.to_frames(clip.features)  # heading removed, then the BVH channels
        eul = np.stack([matrix_to_euler(rot[:, j], spec.skeleton.rotation_orders[j])
                        for j in spec.joints], axis=1)
        euler.append(np.radians(eul.reshape(len(eul), -1)))
    for label, feats in (("wrapped (as in the file)", euler),
                         ("unwrapped per clip", [np.unwrap(e, axis=0) for e in euler])):
        for dtw in (False, True):
            fpca = fit_curves(feats, make_basis("fourier", 21), 100, CurveOptions(dtw=dtw),
                              periodic=True, pose=PosePCA(n_components=15)).fpca
            print(f"  {label:<25}{'DTW' if dtw else 'linear':<7}"
                  + " / ".join(f"{100 * e:4.1f}" for e in fpca.explained_energy_ratio_[:5])
                  + " %")
    protocols = [("one-per-clip", middle)] + ([] if args.quick else [("by-clip", per_clip)])
    print(f"\n{'protocol':<14}{'align':<8}{'channels':<10}" + "".join(f"{'k=' + str(k):>8}"
                                                                 for k in KS))
    for label, units in protocols:
        for dtw in (False, True):
            t1 = time.perf_counter()
            res = loo(units, dtw)
            for kind in ("rotvec", "euler"):
                print(f"{label:<14}{'DTW' if dtw else 'linear':<8}{kind:<10}"
                      + "".join(f"{res[kind + str(k)]:8.2f}" for k in KS))
            print(f"{'':<14}({time.perf_counter() - t1:.1f} s)")
    print("\nRMSE in degrees over all aligned, resampled frames (100 per cycle) and channels "
          "of the held-out cycles.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
