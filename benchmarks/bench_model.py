"""Where the whole fit of the 46 Bandai clips spends its time: parsing and the fit's stages.

``benchmarks/bench_fpca.py`` measures the whole fit against its 1 s budget; this script
breaks it down, on the wall clock and the CPU clock (:mod:`_timing`), medians over
``--repeat`` runs, with the load average (the cores are shared).

1. **Parsing** (:func:`fpca_robot.motion.bvh.read_bvh` on every clip), then its parts on the same
   bytes: reading the files, the HIERARCHY
   (:func:`fpca_robot.motion.bvh_hierarchy.parse_hierarchy`), the MOTION numbers (``numpy.loadtxt``,
   as ``bvh.py`` reads them), Euler angles to rotation matrices
   (:func:`fpca_robot.motion.rotations.euler_to_matrix`) and the unit and up-axis guess
   (:func:`fpca_robot.motion.bvh_guess.guess_unit_and_up`). Two changes the parser could make are
   timed against what it does now: the MOTION numbers read by pandas' C reader with a one-space
   separator (the values checked equal to ``loadtxt``'s; only where pandas is installed), and the
   HIERARCHY parsed once for clips that share it.
2. **The fit's stages** as :meth:`fpca_robot.model.motion_model.MotionModel.fit` runs them with its
   defaults, one after the other on the parsed clips, with BLAS on one thread as the fit
   sets it: input checks, features, linear resampling to 100 samples, the medoid, DTW
   alignment to it, pose PCA to 15 dims, the Fourier fit (21 functions), FPCA. Then the
   whole ``MotionModel.fit``, which also computes the root paths and assembles the model
   (timed apart from the stages, so under a changing load the two totals can differ by
   more than that work).

Run: ``python benchmarks/bench_model.py [--repeat R] [--json]``.
"""

from __future__ import annotations

import io
import re
import sys
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
from _timing import Row, Timing, measure, paired, pipeline, run
from bench_fpca import BANDAI, bandai_paths
from threadpoolctl import threadpool_limits  # type: ignore[import-untyped]

from fpca_robot.fda.dtw import align, medoid
from fpca_robot.fda.fpca import FPCA
from fpca_robot.fda.pipeline import make_basis
from fpca_robot.fda.posepca import PosePCA
from fpca_robot.fda.resample import resample, sample_times
from fpca_robot.model.features import FeatureSpec
from fpca_robot.model.motion_model import MotionModel, check_motions
from fpca_robot.motion.bvh import read_bvh
from fpca_robot.motion.bvh_guess import guess_unit_and_up
from fpca_robot.motion.bvh_hierarchy import parse_hierarchy
from fpca_robot.motion.rotations import euler_to_matrix

N_SAMPLES, N_BASIS, POSE_DIMS = 100, 21, 15
_MOTION = re.compile(rb"^[ \t]*MOTION[ \t\r]*$", re.MULTILINE)


def _split(data: bytes) -> tuple[str, bytes]:
    """A BVH file's HIERARCHY text and its frame lines (after ``Frame Time:``)."""
    match = _MOTION.search(data)
    if match is None:
        raise ValueError("no MOTION section")
    start = data.index(b"Frame Time", match.end())
    return data[:match.start()].decode(), data[data.index(b"\n", start) + 1:]


def _loadtxt(block: bytes) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return np.loadtxt(io.BytesIO(block), dtype=np.float64, comments=None, ndmin=2)


def _row(name: str, took: Timing) -> Row:
    return Row(name, took.wall_s, took.cpu_s)


def _pandas_rows(blocks: list[bytes], repeat: int) -> list[Row]:
    """The pandas C reader on the frame lines against ``numpy.loadtxt``, values checked."""
    try:
        import pandas as pd  # type: ignore[import-untyped]
    except ImportError:
        print("pandas alternative left out: pandas is not installed", file=sys.stderr)
        return []

    def read(block: bytes) -> np.ndarray:
        frame = pd.read_csv(io.BytesIO(block), sep=" ", header=None, dtype=np.float64,
                            engine="c")
        return frame.to_numpy()

    for block in blocks:
        if not np.array_equal(read(block), _loadtxt(block)):
            raise RuntimeError("pandas and numpy.loadtxt read different values")
    ours, peer, ratio = paired(lambda: [read(b) for b in blocks],
                               lambda: [_loadtxt(b) for b in blocks], repeat)
    return [Row("    instead: pandas.read_csv(sep=' ', engine='c')", ours.wall_s, ours.cpu_s,
                "numpy.loadtxt (now)", peer.wall_s, ratio)]


def bench_parse(repeat: int) -> list[Row]:
    """read_bvh on the 46 clips, its parts, and two faster ways for two of them."""
    paths = bandai_paths()
    if not paths:
        print(f"parsing left out: no clips in {BANDAI}", file=sys.stderr)
        return []
    datas = [p.read_bytes() for p in paths]
    heads, blocks = zip(*(_split(d) for d in datas), strict=True)
    clips = [read_bvh(p) for p in paths]
    angles = [np.rad2deg(np.random.default_rng(0).uniform(-np.pi, np.pi,
                                                         (m.n_frames, m.skeleton.n_joints, 3)))
              for m in clips]
    orders = {o for m in clips for o in m.skeleton.rotation_orders}
    if len(orders) != 1:
        raise RuntimeError(f"expected one rotation order in the clips, found {orders}")
    order = orders.pop()

    def hierarchy_once() -> object:
        cache: dict[str, object] = {}
        for h in heads:
            if h not in cache:
                cache[h] = parse_hierarchy(h, "clip")
        return [cache[h] for h in heads]

    rows = [
        _row(f"parse {len(paths)} clips (read_bvh)",
             measure(lambda: [read_bvh(p) for p in paths], repeat)),
        _row("  read the files", measure(lambda: [p.read_bytes() for p in paths], repeat)),
        _row("  HIERARCHY (parse_hierarchy)",
             measure(lambda: [parse_hierarchy(h, "clip") for h in heads], repeat)),
        _row("    instead: once per distinct HIERARCHY", measure(hierarchy_once, repeat)),
        _row("  MOTION numbers (numpy.loadtxt)",
             measure(lambda: [_loadtxt(b) for b in blocks], repeat)),
        *_pandas_rows(list(blocks), repeat),
        _row(f"  Euler {order} -> matrices (euler_to_matrix)",
             measure(lambda: [euler_to_matrix(a, order) for a in angles], repeat)),
        _row("  unit and up axis (guess_unit_and_up)",
             measure(lambda: [guess_unit_and_up(m) for m in clips], repeat)),
    ]
    return rows


def _fit_stages() -> list[tuple[str, Callable[[Any], Any]]]:
    """The stages of MotionModel.fit with its defaults, each fed the previous result."""
    basis = make_basis("fourier", N_BASIS)
    u = sample_times(N_SAMPLES, True)

    def check(clips: Any) -> Any:
        check_motions(clips, N_BASIS)
        return clips

    def features(clips: Any) -> Any:
        return [f.features for f in FeatureSpec.fit_transform(clips)[1]]

    def linear(x: Any) -> Any:
        return x, np.stack([resample(a, N_SAMPLES, periodic=True) for a in x])

    def reference(state: Any) -> Any:
        x, lin = state
        return x, lin, lin[medoid(list(lin))]

    def dtw(state: Any) -> Any:
        x, lin, ref = state
        return np.stack([align(a, ref, N_SAMPLES, periodic=True, normalised=b).aligned
                         for a, b in zip(x, lin, strict=True)])

    def pose_pca(aligned: Any) -> Any:
        n, s, dim = aligned.shape
        return PosePCA(n_components=POSE_DIMS).fit(aligned.reshape(n * s, dim)).transform(aligned)

    def basis_fit(reduced: Any) -> Any:
        return basis.fit(u, reduced, 0.0)

    def fpca(coef: Any) -> Any:
        return FPCA(beta=0.95).fit(coef, basis)

    return [("input checks", check), ("features (FeatureSpec.fit_transform)", features),
            (f"linear resampling to {N_SAMPLES}", linear), ("medoid reference", reference),
            ("DTW alignment to the medoid", dtw), (f"pose PCA to {POSE_DIMS} dims", pose_pca),
            (f"Fourier fit, K={N_BASIS}", basis_fit), ("FPCA (beta 0.95)", fpca)]


def bench_fit_stages(repeat: int) -> list[Row]:
    """The fit's stages on the parsed clips, then the whole fit."""
    paths = bandai_paths()
    if not paths:
        print(f"fit stages left out: no clips in {BANDAI}", file=sys.stderr)
        return []
    clips = [read_bvh(p) for p in paths]
    stages = _fit_stages()
    with threadpool_limits(limits=1, user_api="blas"):
        took = pipeline(stages, repeat, first=clips)
    whole = measure(lambda: MotionModel.fit(clips), repeat)
    return [
        _row(f"MotionModel.fit, {len(clips)} parsed clips", whole),
        *[_row(f"  {name}", took[name]) for name, _ in stages],
        _row("  sum of the stages (the fit less root paths and assembly)", took["total"]),
    ]


MEASUREMENTS: list[Callable[[int], list[Row]]] = [bench_parse, bench_fit_stages]


def main(argv: list[str] | None = None) -> int:
    """Run every measurement and print the table (or JSON)."""
    return run(MEASUREMENTS, (__doc__ or "").splitlines()[0], argv)


if __name__ == "__main__":
    raise SystemExit(main())
