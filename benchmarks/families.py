"""How the first two eigen-motion coefficients separate gait families (Bandai dataset 2).

Fits one model on the gait cycles (left touch-down to left touch-down) of the 24 normal
walks, 10 normal runs and 6 elderly walks together (default options: DTW, 100 samples, 15
pose dims, 21 Fourier functions), then reports, per family, the mean and range of the
first two coefficients, and for each pair of families the best linear separation in that
plane: a linear SVM (squared hinge loss with a large penalty, minimised by BFGS on
standardised coefficients), giving the number of cycles on the wrong side of the line and
the margin (distance in coefficient units from the line to the nearest cycle, 0 when any
cycle is on the wrong side). Optionally plots the plane (``--plot out.png``).

Run: ``python benchmarks/families.py [--plot plane.png]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from fpca_robot.model.motion_model import MotionModel
from fpca_robot.motion.bvh import read_bvh

BANDAI = Path(__file__).resolve().parents[1].parent / "shared" / "mocap" / "bandai_dataset2"
FAMILIES = {"walk": "dataset-2_walk_normal_*.bvh", "run": "dataset-2_run_normal_*.bvh",
            "elderly": "dataset-2_walk_elderly_*.bvh"}


def linear_separation(a: np.ndarray, b: np.ndarray) -> tuple[float, int]:
    """Margin and misclassified count of the best separating line between two point sets."""
    x = np.vstack([a, b])
    y = np.r_[np.ones(len(a)), -np.ones(len(b))]
    scale = x.std(axis=0)
    xs = x / scale

    def objective(p: np.ndarray) -> float:
        w, c = p[:2], p[2]
        hinge = np.maximum(0.0, 1.0 - y * (xs @ w + c))
        return float(0.5 * w @ w + 1e3 * np.sum(hinge ** 2))

    res = minimize(objective, np.r_[1.0, 0.0, 0.0], method="BFGS")
    w, c = res.x[:2], res.x[2]
    side = y * (xs @ w + c)
    wrong = int(np.sum(side <= 0))
    # Margin in the original (unscaled) coefficient units.
    w_orig = w / scale
    dist = (x @ w_orig + c) * y / np.linalg.norm(w_orig)
    return (float(dist.min()) if wrong == 0 else 0.0), wrong


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plot", type=Path, help="write the coefficient plane as a PNG")
    args = parser.parse_args()
    t0 = time.perf_counter()
    clips, family_of = [], []
    for fam, pattern in FAMILIES.items():
        paths = sorted(BANDAI.glob(pattern))
        if not paths:
            print(f"no {fam} clips ({pattern}) in {BANDAI}", file=sys.stderr)
            return 2
        clips += [read_bvh(p) for p in paths]
        family_of += [fam] * len(paths)
    model = MotionModel.fit(clips, cycles=True)
    elapsed = time.perf_counter() - t0
    names = model.clip_names
    fam = np.array([next(f for f, pat in FAMILIES.items()
                         if Path(n.split("[")[0]).match(pat)) for n in names])
    sc = model.scores[:, :2]
    energy = model.energy
    print(f"{len(names)} cycles from {len(clips)} clips, fitted in {elapsed:.1f} s; "
          f"energy of the first five eigen-motions "
          + " / ".join(f"{100 * e:.1f}" for e in energy[:5]) + " %")
    print(f"\n{'family':<9}{'cycles':>7}{'a1 mean':>10}{'a1 range':>20}{'a2 mean':>10}"
          f"{'a2 range':>20}{'speed m/s':>11}")
    for f in FAMILIES:
        s = sc[fam == f]
        v = model.speeds[fam == f] * model.spec.skeleton.unit_m
        print(f"{f:<9}{len(s):>7}{s[:, 0].mean():>10.3f}"
              f"{f'[{s[:, 0].min():.3f}, {s[:, 0].max():.3f}]':>20}{s[:, 1].mean():>10.3f}"
              f"{f'[{s[:, 1].min():.3f}, {s[:, 1].max():.3f}]':>20}{v.mean():>11.2f}")
    print("\nlinear separation in the (a1, a2) plane (soft-margin SVM):")
    fams = list(FAMILIES)
    for i in range(len(fams)):
        for j in range(i + 1, len(fams)):
            margin, wrong = linear_separation(sc[fam == fams[i]], sc[fam == fams[j]])
            print(f"  {fams[i]:>8} vs {fams[j]:<8}: {wrong} cycle(s) on the wrong side, "
                  f"margin {margin:.3f}")
    if args.plot is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 5))
        for f, marker in zip(FAMILIES, "o^s", strict=True):
            s = sc[fam == f]
            ax.scatter(s[:, 0], s[:, 1], marker=marker, label=f"{f} ({len(s)})", alpha=0.7)
        ax.set_xlabel("coefficient 1")
        ax.set_ylabel("coefficient 2")
        ax.legend()
        ax.set_title("Bandai gait cycles on the first two eigen-motions")
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"\nwrote {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
