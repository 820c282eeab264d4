"""Benchmarks of the FPCA motion model, printed as one table of times and ratios.

Each measurement is one function returning :class:`Row` entries; ``MEASUREMENTS`` lists
them in print order. Times are medians over repeated runs (each run averages a batch of
calls), on the wall clock and the CPU clock (:mod:`_timing`), interpreter start-up and
imports excluded; the load average frames the table (the cores are shared). The ratio is
above 1 when we win: peer time / ours, or budget / ours, on wall time.

1. **FPCA step against scikit-fda**, at the paper's size (19 curves x 15 reduced
   dimensions, 21 Fourier functions, from 100 samples per curve), against scikit-fda's
   vector-valued FPCA (``FDataBasis`` on a ``VectorValuedBasis``) on identical basis
   coefficients, both asked for every nonzero component (the spectrum is what the energy
   criterion needs). Batches of ours and the peer's alternate and the ratio is the median
   of the per-pair ratios, so load from other processes hits both alike. BLAS threading
   changes the peer's time a lot at this size (thread start-up per call), so one pair
   runs with BLAS on one thread, as :meth:`fpca_robot.model.motion_model.MotionModel.fit` runs it
   (``threadpoolctl``); the Fourier least-squares fit of the same samples is timed both
   ways too.
2. **Whole fit** of the 46 clips of ``../shared/mocap/bandai_dataset2``: parsing every
   file (:func:`fpca_robot.motion.bvh.read_bvh`) and :meth:`MotionModel.fit` with its defaults,
   against a budget of 1 s; the parse and fit parts on their own lines
   (``benchmarks/bench_model.py`` breaks the fit down further).
3. **Synthesis** from the fitted model's :class:`fpca_robot.model.synthesis.Synthesizer`: one
   100-frame clip in feature space (eq. 12 and the back-projection to joint rotation
   vectors) against a budget of 0.1 ms, and in reduced space; per frame against 1 us
   (the same budget over 100 frames); one frame at an arbitrary phase against the OP3's
   8 ms control cycle; and, for scale, a first plan and a BVH-writable ``Motion``.

Parts 2 and 3 need ``../shared/mocap`` and are left out (with a note) without it.

Run: ``python benchmarks/bench_fpca.py [--repeat R] [--json]``.
"""

from __future__ import annotations

import functools
import sys
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
from _timing import Row, Timing, budget_row, measure, paired, pipeline, run
from threadpoolctl import threadpool_limits  # type: ignore[import-untyped]

from fpca_robot.fda.basis import FourierBasis
from fpca_robot.fda.fpca import FPCA
from fpca_robot.model.motion_model import MotionModel
from fpca_robot.model.synthesis import Synthesizer
from fpca_robot.motion.bvh import read_bvh
from fpca_robot.motion.motion import Motion

__all__ = ["MEASUREMENTS", "Row", "bandai_paths", "main"]

N_CURVES, N_DIMS, N_SAMPLES, N_BASIS = 19, 15, 100, 21
BANDAI = Path(__file__).resolve().parents[2] / "shared" / "mocap" / "bandai_dataset2"
FIT_BUDGET_S = 1.0
SYNTH_FRAMES = 100
SYNTH_BUDGET_S = 1e-4
CONTROL_CYCLE_S = 8e-3


def paper_size_samples(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Smooth periodic motion-like curves: times (S,) and values (N, S, d)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, N_SAMPLES)
    harmonics = np.arange(1, 6)
    amp = rng.standard_normal((N_CURVES, N_DIMS, harmonics.size)) / harmonics
    phase = rng.uniform(0, 2 * np.pi, (N_CURVES, N_DIMS, harmonics.size))
    arg = 2 * np.pi * harmonics[None, None, :, None] * t + phase[..., None]
    x = np.einsum("ndh,ndhs->nsd", amp, np.sin(arg))
    return t, x + 0.01 * rng.standard_normal(x.shape)


def bench_fpca_step(repeat: int) -> list[Row]:
    """FPCA fit (and fit + scores) on identical coefficients: ours vs scikit-fda."""
    from skfda.preprocessing import dim_reduction
    from skfda.representation.basis import FDataBasis, VectorValuedBasis
    from skfda.representation.basis import FourierBasis as SkFourier

    t, x = paper_size_samples()
    coef = FourierBasis(N_BASIS).fit(t, x)  # (N, d, K)
    m = N_CURVES - 1
    data = FDataBasis(VectorValuedBasis([SkFourier((0, 1), n_basis=N_BASIS)] * N_DIMS),
                      coef.reshape(N_CURVES, N_DIMS * N_BASIS))
    cached = FourierBasis(N_BASIS)

    def ours_fresh_basis() -> object:
        return FPCA(n_components=m).fit(coef, FourierBasis(N_BASIS)).scores_

    def ours_cached_basis() -> object:
        return FPCA(n_components=m).fit(coef, cached).scores_

    def peer_fit() -> object:
        return dim_reduction.FPCA(n_components=m).fit(data)

    def peer_fit_transform() -> object:
        return dim_reduction.FPCA(n_components=m).fit_transform(data)

    ours = FPCA(n_components=m).fit(coef, cached)
    peer = dim_reduction.FPCA(n_components=m).fit(data)
    rel = np.max(np.abs(ours.eigenvalues_ / (peer.explained_variance_ * (m / N_CURVES)) - 1))
    if rel > 1e-8:
        raise RuntimeError(f"eigenvalues disagree with scikit-fda (relative {rel:.2e})")

    size = f"{N_CURVES}x{N_DIMS}x{N_BASIS}"
    cases = [
        (f"FPCA fit {size} (new basis, scores incl.)", ours_fresh_basis, "scikit-fda fit",
         peer_fit, None),
        (f"FPCA fit {size} (new basis, scores incl.)", ours_fresh_basis,
         "scikit-fda fit+transform", peer_fit_transform, None),
        (f"FPCA fit {size} (cached Gram, scores incl.)", ours_cached_basis, "scikit-fda fit",
         peer_fit, None),
        (f"FPCA fit {size} (cached Gram, 1 BLAS thread)", ours_cached_basis,
         "scikit-fda fit, 1 BLAS thread", peer_fit, 1),
    ]
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name, ours_fn, peer_name, peer_fn, threads in cases:
            with threadpool_limits(limits=threads, user_api="blas"):
                t_ours, t_peer, ratio = paired(ours_fn, peer_fn, repeat)
            rows.append(Row(name, t_ours.wall_s, t_ours.cpu_s, peer_name, t_peer.wall_s,
                            ratio))
    return rows


def bench_basis_fit(repeat: int) -> list[Row]:
    """Least-squares Fourier fit of the 19 x 100 x 15 samples, BLAS as it is and on 1 thread."""
    t, x = paper_size_samples()
    basis = FourierBasis(N_BASIS)
    rows = []
    for threads, label in ((None, ""), (1, ", 1 BLAS thread")):
        with threadpool_limits(limits=threads, user_api="blas"):
            took = measure(lambda: basis.fit(t, x), repeat)
        rows.append(Row(f"basis fit {N_CURVES}x{N_SAMPLES}x{N_DIMS} -> K={N_BASIS}{label}",
                        took.wall_s, took.cpu_s))
    return rows


def bandai_paths() -> list[Path]:
    """The Bandai dataset-2 clips, sorted; empty when ``../shared/mocap`` is absent."""
    return sorted(BANDAI.glob("*.bvh"))


def _parse(paths: list[Path]) -> list[Motion]:
    return [read_bvh(p) for p in paths]


def bench_whole_fit(repeat: int) -> list[Row]:
    """Parse the 46 Bandai clips and fit the model (default options), against 1 s."""
    paths = bandai_paths()
    if not paths:
        print(f"whole fit left out: no clips in {BANDAI}", file=sys.stderr)
        return []
    took = pipeline([("parse", _parse), ("fit", MotionModel.fit)], repeat, first=paths)
    frames = sum(m.n_frames for m in _bandai_model_and_clips()[1])
    return [
        budget_row(f"whole fit: {len(paths)} Bandai clips ({frames} frames), parse + fit",
                   took["total"], FIT_BUDGET_S),
        Row("  of it: parse (read_bvh)", took["parse"].wall_s, took["parse"].cpu_s),
        Row("  of it: MotionModel.fit", took["fit"].wall_s, took["fit"].cpu_s),
    ]


@functools.lru_cache(maxsize=1)
def _bandai_model_and_clips() -> tuple[MotionModel, list[Motion]]:
    clips = _parse(bandai_paths())
    return MotionModel.fit(clips), clips


def bench_synthesis(repeat: int) -> list[Row]:
    """Synthesis from the Bandai model: per 100-frame clip and per frame, against budgets."""
    if not bandai_paths():
        print(f"synthesis left out: no clips in {BANDAI}", file=sys.stderr)
        return []
    model = _bandai_model_and_clips()[0]
    syn = Synthesizer(model)
    alpha = model.scores[0]
    n = SYNTH_FRAMES
    size = f"m={model.n_components}, d={model.pose_dims}, D={model.spec.n_features}"
    feat = measure(lambda: syn.features(alpha, n), repeat)
    red = measure(lambda: syn.reduced(alpha, n), repeat)
    one = measure(lambda: syn.features_at(alpha, [0.37]), repeat)
    plan = measure(lambda: Synthesizer(model).plan(n), repeat)
    motion = measure(lambda: syn.motion(alpha, duration=n / 30.0, fps=30.0), repeat)
    per_frame = Timing(feat.wall_s / n, feat.cpu_s / n)
    return [
        budget_row(f"synthesis, {n} frames, feature space ({size})", feat, SYNTH_BUDGET_S),
        budget_row(f"synthesis, {n} frames, reduced space", red, SYNTH_BUDGET_S),
        budget_row(f"synthesis per frame ({n} frames / {n})", per_frame,
                   SYNTH_BUDGET_S / n),
        budget_row("one frame at any phase (budget: the 8 ms cycle)", one,
                   CONTROL_CYCLE_S),
        Row(f"new Synthesizer + plan for {n} frames", plan.wall_s, plan.cpu_s),
        Row(f"Motion of {n} frames (rotation matrices, root path)", motion.wall_s,
            motion.cpu_s),
    ]


MEASUREMENTS: list[Callable[[int], list[Row]]] = [bench_fpca_step, bench_basis_fit,
                                                  bench_whole_fit, bench_synthesis]


def main(argv: list[str] | None = None) -> int:
    """Run every measurement and print the table (or JSON)."""
    return run(MEASUREMENTS, (__doc__ or "").splitlines()[0], argv)


if __name__ == "__main__":
    raise SystemExit(main())
