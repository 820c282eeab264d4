"""Root estimation accuracy on the real clips, against each clip's own root.

For every Bandai clip (46) and CMU clip (3): ``root_error_m_per_m`` (mean horizontal
distance between estimated and true root, both starting at the true first position, per
metre of true horizontal path) and ``max_root_error_m`` of

- ``contact``: :func:`fpca_robot.motion.root_estimate.estimate_motion_root` (rolling stance feet,
  ballistic flights, per-footfall ground), with its defaults: contacts from the feet's
  motion relative to the pelvis (:mod:`fpca_robot.motion.relative_contacts`), no truth read;
- ``truth-c``: the same with the contacts detected on the world foot paths along the
  clip's own root (``contacts="input root"``): the truth reaches the estimate through
  the contacts, for comparison;
- ``pin``: the same with the lowest foot joint pinned instead of rolling
  (``roll_radius=None``);
- ``baseline``: the lowest foot point's displacement integrated, no contact model;
- ``floor``: a reference that reads the truth: at each frame, of the four foot joints,
  the one that moves least *in the true world motion* is pinned; what is left is how far
  the joints themselves travel while their feet roll (it means nothing for flights);
- ``r ds``: the rolling radius that makes both feet give the same root in double support
  (least squares over the double-support frames of the ``truth-c`` contacts), for comparison
  with :data:`fpca_robot.motion.root_estimate.HUMAN_ROLL_RADIUS_M`.

Then min / median / max per family. ``--sweep`` instead prints the family medians of
``contact`` for a range of rolling radii; ``--contacts`` prints the family min / median /
max of ``contact`` for a range of speed thresholds of the pelvis-relative contacts.

``--protocol`` is the held-out protocol of the scaled contact thresholds
(:class:`fpca_robot.motion.contact_scales.ScaleRules`): for each direction, the rules are chosen on
a grid by the *training* clips alone (the smallest worst error relative to each family's
target: walks 0.5 cm/m, runs 3, sprints 5; ties go to the rules nearest the defaults),
then every *held-out* clip is reported with the chosen rules, clip by clip, with its
family's worst against the target. Directions: normal walks -> the rest; elderly,
exhausted and runs -> normal walks and sprints; runs -> walks and sprints. The sprints
are built from the ten runs played 2, 2.5 and 3 times faster and resampled to 30 fps
(6-11 m/s, two or three frames of stance per foot); the CMU clips (120 fps) are also
resampled to 30 fps as they are and played twice as fast (walks, one hop; not sprints).

``--slide`` measures how far the stance feet slide in the capture itself, under each clip's
own root (it reads the truth: a property of the data, not of the estimate): per clip and
foot, over the stance phases of the contacts along the true root, the median and largest
net horizontal slide of the stiller foot joint (ankle or toe) over the middle 60 % of the
stance, as a speed too, and how far the pelvis travels meanwhile.

Usage: ``python benchmarks/root_accuracy.py [MOCAP] [--sweep | --contacts | --protocol |
--slide]``.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

import numpy as np

from fpca_robot.motion.bvh import read_bvh
from fpca_robot.motion.contact_scales import ScaleRules
from fpca_robot.motion.contacts import ContactParams, runs
from fpca_robot.motion.motion import Motion
from fpca_robot.motion.rolling import rolling_steps
from fpca_robot.motion.root import lowest_point_root, sole_offsets
from fpca_robot.motion.root_estimate import (
    HUMAN_ROLL_RADIUS_M,
    estimate_motion_root,
    human_foot_points,
    human_foot_rotations,
    root_metrics,
)
from fpca_robot.motion.rotations import matrix_to_quat, quat_to_matrix

DEFAULT_MOCAP = Path(__file__).resolve().parents[2] / "shared" / "mocap"


def _floor(world: np.ndarray, pelvis: np.ndarray) -> np.ndarray:
    rel = (world - pelvis[:, None, None, :]).reshape(len(pelvis), 4, 3)
    flat = world.reshape(len(pelvis), 4, 3)
    speed = np.linalg.norm(np.diff(flat[:, :, [0, 2]], axis=0), axis=2)
    pick = np.argmin(speed, axis=1)
    rows = np.arange(len(pick))
    steps = -(rel[1:][rows, pick] - rel[:-1][rows, pick])
    return np.concatenate([pelvis[:1], pelvis[0] + np.cumsum(steps, axis=0)])


def double_support_radius(motion: Motion, stance: np.ndarray) -> float:
    """Rolling radius [m] under which both stance feet imply the same root motion.

    Each foot's lowest joint (after the measured sole offsets) rolls with arm
    ``offset + r``; in double support the two feet's root steps must agree, which is
    linear in ``r``. NaN without double support.
    """
    world, pelvis = human_foot_points(motion)
    rel = world - pelvis[:, None, None, :]
    off = sole_offsets(rel, stance)
    rot = human_foot_rotations(motion)
    low = np.argmin(rel[..., 1] - off, axis=2)[:-1]                 # (T-1, F)
    t_idx, f_idx = np.indices(low.shape)
    move = -(rel[1:] - rel[:-1])[t_idx, f_idx, low]                 # (T-1, F, 3)
    unit = rolling_steps(rot, np.ones(low.shape), 1)                # per metre of arm
    fixed = move + unit * off[f_idx, low][..., None]
    both = stance[1:].all(axis=1) & stance[:-1].all(axis=1)
    if not both.any():
        return float("nan")
    a = (unit[:, 0] - unit[:, 1])[both][:, [0, 2]]
    b = (fixed[:, 0] - fixed[:, 1])[both][:, [0, 2]]
    return float(-(a * b).sum() / (a * a).sum())


def _min_median_max(col: np.ndarray) -> str:
    col = col[np.isfinite(col)]
    if not col.size:
        return f"{'-':>6}{'-':>7}{'-':>7}"
    return f"{col.min():6.2f}{np.median(col):7.2f}{col.max():7.2f}"


def _family(path: Path) -> str:
    name = path.stem
    if name.startswith("dataset-2_"):
        return name[len("dataset-2_"):].rsplit("_", 1)[0]
    return "cmu_" + name.split("_")[0]


def _table(clips: list[Path]) -> None:
    rows: dict[str, list[tuple[float, ...]]] = {}
    print(f"{'clip':<34}{'frames':>7}{'path m':>8} | {'contact cm/m':>12}{'max m':>7} | "
          f"{'truth-c cm/m':>12} | {'pin cm/m':>8} | {'baseline cm/m':>13}{'max m':>7} | "
          f"{'floor cm/m':>10} | {'r ds cm':>7} | {'flight':>6}{'truth-c':>8}")
    elapsed = 0.0
    for path in clips:
        motion = read_bvh(path)
        start = time.perf_counter()
        result = estimate_motion_root(motion)
        elapsed += time.perf_counter() - start
        m = result.metrics()
        truth_res = estimate_motion_root(motion, contacts="input root")
        truth_c = truth_res.metrics()
        pin = estimate_motion_root(motion, roll_radius=None).metrics()
        world, pelvis = human_foot_points(motion)
        base = root_metrics(lowest_point_root(world - pelvis[:, None, None, :],
                                              initial=pelvis[0]), pelvis, 1)
        floor = root_metrics(_floor(world, pelvis), pelvis, 1)
        vals = (100 * m["root_error_m_per_m"], m["max_root_error_m"],
                100 * pin["root_error_m_per_m"],
                100 * base["root_error_m_per_m"], base["max_root_error_m"],
                100 * floor["root_error_m_per_m"],
                100 * double_support_radius(motion, truth_res.stance),
                100 * truth_c["root_error_m_per_m"])
        rows.setdefault(_family(path), []).append(vals)
        print(f"{path.name:<34}{m['frames']:>7}{m['path_length_m']:>8.2f} | {vals[0]:>12.3f}"
              f"{vals[1]:>7.3f} | {vals[7]:>12.3f} | {vals[2]:>8.3f} | {vals[3]:>13.3f}"
              f"{vals[4]:>7.3f} | {vals[5]:>10.3f} | {vals[6]:>7.2f} | "
              f"{m['flight_frames']:>6}{truth_c['flight_frames']:>8}")
    print()
    print(f"per family, min / median / max (rolling radius {100 * HUMAN_ROLL_RADIUS_M:g} cm):")
    print(f"{'family':<16}{'n':>3} | {'contact cm/m':>20} | {'contact max m':>20} | "
          f"{'truth-c cm/m':>20} | {'pin cm/m':>20} | {'baseline cm/m':>20} | "
          f"{'floor cm/m':>20} | {'r ds cm':>20}")
    for fam, vals in rows.items():
        arr = np.array(vals)
        cols = " | ".join(_min_median_max(arr[:, c]) for c in (0, 1, 7, 2, 3, 5, 6))
        print(f"{fam:<16}{len(arr):>3} | {cols}")
    print(f"\nestimation time {elapsed:.2f} s for {len(clips)} clips "
          f"({1000 * elapsed / len(clips):.1f} ms per clip, FK and contacts included)")


def _sweep(clips: list[Path]) -> None:
    motions = [(_family(p), read_bvh(p)) for p in clips]
    fams = list(dict.fromkeys(f for f, _ in motions))
    print("median contact cm/m per family, by rolling radius")
    print(f"{'radius cm':>9} | " + " | ".join(f"{f:>14}" for f in fams))
    for radius in (None, 0.0, 0.01, 0.02, 0.025, 0.03, 0.035, 0.04, 0.045, 0.05):
        errs: dict[str, list[float]] = {f: [] for f in fams}
        for fam, motion in motions:
            m = estimate_motion_root(motion, roll_radius=radius).metrics()
            errs[fam].append(100 * m["root_error_m_per_m"])
        label = "pin" if radius is None else f"{100 * radius:g}"
        print(f"{label:>9} | " + " | ".join(f"{np.median(errs[f]):>14.3f}" for f in fams))


def _contact_sweep(clips: list[Path]) -> None:
    motions = [(_family(p), read_bvh(p)) for p in clips]
    fams = list(dict.fromkeys(f for f, _ in motions))
    print("pelvis-relative contacts: contact cm/m per family (min / median / max), "
          "by speed thresholds")
    print(f"{'on/off m/s':>10} | " + " | ".join(f"{f:>20}" for f in fams))
    for on, off in ((0.3, 0.5), (0.4, 0.7), (0.5, 0.8), (0.6, 0.9), (0.8, 1.2)):
        cp = ContactParams(speed_on=on, speed_off=off)
        errs: dict[str, list[float]] = {f: [] for f in fams}
        for fam, motion in motions:
            m = estimate_motion_root(motion, contact_params=cp).metrics()
            errs[fam].append(100 * m["root_error_m_per_m"])
        print(f"{on:>4g}/{off:<5g} | "
              + " | ".join(_min_median_max(np.array(errs[f])) for f in fams))


def played_faster(motion: Motion, factor: float, fps: float = 30.0) -> Motion:
    """The motion played ``factor`` times faster, resampled to ``fps``.

    Local rotations are interpolated as normalised quaternions (nearest sign), local
    translations linearly; the root travels the same path in ``1 / factor`` of the time.
    """
    n = motion.n_frames
    dur = (n - 1) / motion.fps / factor
    src = np.arange(int(np.floor(dur * fps + 1e-9)) + 1) / fps * factor * motion.fps
    i0 = np.clip(np.floor(src).astype(np.int64), 0, n - 2)
    w = (src - i0)[:, None, None]
    q = matrix_to_quat(motion.rotations)
    q0, q1 = q[i0], q[i0 + 1]
    sign = np.where(np.sum(q0 * q1, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    qq = (1 - w) * q0 + w * sign * q1
    qq /= np.linalg.norm(qq, axis=-1, keepdims=True)
    tr = (1 - w) * motion.translations[i0] + w * motion.translations[i0 + 1]
    return motion.with_frames(quat_to_matrix(qq), tr, fps=fps,
                              name=f"{Path(motion.name).stem} x{factor:g}")


TARGETS = {"walk": 0.5, "run": 3.0, "sprint": 5.0, "cmu": 0.5}
"""Worst error per kind of clip the protocol checks [cm/m]. The CMU clips (subject 131,
"Michael Jackson styled" start-walk-stop and hop) are walks whose feet slide in the
capture itself (``--slide``, per clip and foot: the stiller foot joint slides 0.6-2.3 cm
in the middle of a median stance, up to 1.6-7.7 cm, 8-28 % of the pelvis's travel
meanwhile, against 0.2-0.5 cm and 1-2 % on the Bandai walks; the reader's forward
kinematics match an independent one, ``tests/motion/test_cmu_fk_oracle.py``). Even the
contacts along their own root (``truth-c``) leave 1.3-7.1 cm/m, and pinning the slowest
true joint (``floor``) 1.8-5.2, so the walks' bound is out of reach of a no-slip model
there; they are reported against it all the same, each clip with those two references."""

GRID = {"froude_on": (0.13, 0.17, 0.22), "travel_on": (0.1, 0.15, 0.2),
        "hysteresis": (1.5, 1.8, 2.2)}
"""Rules the protocol chooses from (the others at their defaults)."""

DIRECTIONS: tuple[tuple[str, tuple[str, ...], tuple[str, ...]], ...] = (
    ("normal walks -> the rest", ("walk_normal",),
     ("walk_elderly", "walk_exhausted", "run_normal", "sprint", "cmu_131", "cmu_30fps")),
    ("elderly, exhausted, runs -> normal walks, sprints",
     ("walk_elderly", "walk_exhausted", "run_normal"),
     ("walk_normal", "sprint", "cmu_131", "cmu_30fps")),
    ("runs -> walks, sprints", ("run_normal",),
     ("walk_normal", "walk_elderly", "walk_exhausted", "sprint", "cmu_131", "cmu_30fps")),
)


def _kind(family: str) -> str:
    return family.split("_")[0]


def _protocol_clips(clips: list[Path]) -> dict[str, list[Motion]]:
    fams: dict[str, list[Motion]] = {}
    for path in clips:
        fams.setdefault(_family(path), []).append(read_bvh(path))
    fams["sprint"] = [played_faster(m, f) for m in fams.get("run_normal", [])
                      for f in (2.0, 2.5, 3.0)]
    fams["cmu_30fps"] = [played_faster(m, f) for m in fams.get("cmu_131", [])
                         for f in (1.0, 2.0)]
    return fams


def _errors(motions: list[Motion], rules: ScaleRules) -> list[tuple[float, float]]:
    """Per clip ``(cm/m, max m)``; an estimate that fails counts as infinitely wrong."""
    out = []
    for m in motions:
        try:
            r = estimate_motion_root(m, contact_rules=rules).metrics()
            out.append((100 * r["root_error_m_per_m"], r["max_root_error_m"]))
        except ValueError:
            out.append((float("inf"), float("inf")))
    return out


def _references(motion: Motion) -> str:
    """``truth-c`` and ``floor`` of a clip [cm/m]: what a no-slip model gets reading the truth."""
    truth_c = estimate_motion_root(motion, contacts="input root").metrics()
    world, pelvis = human_foot_points(motion)
    floor = root_metrics(_floor(world, pelvis), pelvis, 1)
    return (f"  (truth-c {100 * truth_c['root_error_m_per_m']:.2f}, "
            f"floor {100 * floor['root_error_m_per_m']:.2f})")


def _protocol(clips: list[Path]) -> None:
    fams = _protocol_clips(clips)
    refs: dict[int, str] = {}
    default = ScaleRules()
    grid = [dict(zip(GRID, vals, strict=True)) for vals in itertools.product(*GRID.values())]
    cache: dict[tuple[int, str], list[tuple[float, float]]] = {}

    def errs(k: int, fam: str) -> list[tuple[float, float]]:
        if (k, fam) not in cache:
            cache[(k, fam)] = _errors(fams[fam], ScaleRules(**grid[k]))
        return cache[(k, fam)]

    def nearness(k: int) -> float:
        return sum(abs(GRID[key].index(v) - GRID[key].index(getattr(default, key)))
                   for key, v in grid[k].items())

    short: list[str] = []
    for title, train, test in DIRECTIONS:
        fit = tuple(f for f in train if f in fams)

        def score(k: int, fit: tuple[str, ...] = fit) -> tuple[float, float]:
            worst = max(max(e for e, _ in errs(k, f)) / TARGETS[_kind(f)] for f in fit)
            return round(worst, 2), nearness(k)

        best = min(range(len(grid)), key=score)
        print(f"\n== {title}: chosen on {', '.join(fit)}: {grid[best]} "
              f"(train worst / target {score(best)[0]:.2f})")
        for fam in (f for f in test if f in fams):
            vals = errs(best, fam)
            for m, (e, mx) in zip(fams[fam], vals, strict=True):
                label = Path(m.name).name.removesuffix(".bvh")
                if fam.startswith("cmu") and id(m) not in refs:
                    refs[id(m)] = _references(m)
                print(f"  {fam:<15}{label:<36}{m.n_frames:>6}{e:>9.3f} cm/m"
                      f"{mx:>8.3f} m{refs.get(id(m), '')}")
            col = np.array([e for e, _ in vals])
            worst, target = float(col.max()), TARGETS[_kind(fam)]
            flag = "ok" if worst < target else "OVER TARGET"
            print(f"  {fam:<15}min / median / max {col.min():.3f} / {np.median(col):.3f} / "
                  f"{worst:.3f} cm/m (target < {target:g}) {flag}")
            if worst >= target:
                short.append(f"{title}: {fam} worst {worst:.2f} cm/m >= {target:g}")
    print("\nshortfalls: " + ("none" if not short else "; ".join(short)))


def _slide(clips: list[Path]) -> None:
    print("stance feet sliding under the true root (contacts along the true root; middle 60 %"
          " of each stance inside the clip, the stiller of ankle and toe)")
    print(f"{'clip':<34}{'foot':>5}{'stances':>8} | {'slide median cm':>15}{'max cm':>8} | "
          f"{'median m/s':>10} | {'pelvis cm':>9} | {'slide / pelvis':>14}")
    for path in clips:
        motion = read_bvh(path)
        stance = estimate_motion_root(motion, contacts="input root").stance
        world, pelvis = human_foot_points(motion)
        for f, foot in enumerate(("left", "right")):
            rows = []
            for a, b, on in runs(stance[:, f]):
                if not on or a == 0 or b == len(stance) or b - a < 0.15 * motion.fps:
                    continue
                i0, i1 = a + int(0.2 * (b - a)), a + int(0.8 * (b - a))
                slide = np.linalg.norm((world[i1, f] - world[i0, f])[:, [0, 2]], axis=1).min()
                travel = np.linalg.norm((pelvis[i1] - pelvis[i0])[[0, 2]])
                rows.append((slide, slide * motion.fps / max(i1 - i0, 1), travel))
            if not rows:
                continue
            arr = np.array(rows)
            ratio = np.median(arr[:, 0] / np.maximum(arr[:, 2], 1e-3))
            print(f"{path.name:<34}{foot:>5}{len(arr):>8} | {100 * np.median(arr[:, 0]):>15.2f}"
                  f"{100 * arr[:, 0].max():>8.2f} | {np.median(arr[:, 1]):>10.3f} | "
                  f"{100 * np.median(arr[:, 2]):>9.1f} | {ratio:>14.2f}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mocap", nargs="?", type=Path, default=DEFAULT_MOCAP)
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--sweep", action="store_true", help="sweep the rolling radius")
    group.add_argument("--contacts", action="store_true",
                       help="sweep the speed thresholds of the pelvis-relative contacts")
    group.add_argument("--protocol", action="store_true",
                       help="held-out protocol of the scaled contact rules, sprints included")
    group.add_argument("--slide", action="store_true",
                       help="how far the stance feet slide under each clip's own root")
    args = parser.parse_args()
    clips = sorted((args.mocap / "bandai_dataset2").glob("*.bvh")) + sorted(
        (args.mocap / "cmu_131").glob("*.bvh"))
    if not clips:
        print(f"no clips under {args.mocap}", file=sys.stderr)
        return 2
    (_sweep if args.sweep else _contact_sweep if args.contacts
     else _protocol if args.protocol else _slide if args.slide else _table)(clips)
    return 0


if __name__ == "__main__":
    sys.exit(main())
