"""The figures of a motion model: spectrum, eigen-motions and the coefficient plane.

The curves come from the model alone: the mean and the eigenfunctions are its basis
(:mod:`fpca_robot.fda.basis`) evaluated with its coefficients in the reduced pose space, the
clip coefficients are its scores. :func:`write_model_figures` is what ``fpca-robot plot``
and the demo call; :func:`family_label` names a clip's family for the legend.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from fpca_robot.model.motion_model import MotionModel

__all__ = ["FIGURES", "family_label", "model_curves", "sample_grid", "write_model_figures"]

FIGURES: dict[str, str] = {
    "spectrum": "spectrum.png",
    "eigenfunctions": "eigenfunctions.png",
    "coefficient_plane": "coefficient_plane.png",
}
"""Figure key -> file name inside the output folder."""

_DATASET_PREFIX = re.compile(r"^dataset-\d+_")
_SLICE_SUFFIX = re.compile(r"\[\d*:\d*\]$")
_INDEX_SUFFIX = re.compile(r"_\d+$")

FloatArray = NDArray[np.float64]


def family_label(name: str) -> str:
    """The family of a clip from its name: ``walk_003`` -> ``walk``.

    The folder, a ``.bvh`` suffix, a cycle slice (``[12:80]``), a trailing ``_<number>``
    and a ``dataset-<n>_`` prefix are dropped: ``dataset-2_run_normal_001`` ->
    ``run_normal``.
    """
    stem = Path(str(name).replace("\\", "/")).name
    stem = _SLICE_SUFFIX.sub("", stem)
    if stem.lower().endswith(".bvh"):
        stem = stem[:-4]
    stem = _INDEX_SUFFIX.sub("", stem)
    stem = _DATASET_PREFIX.sub("", stem)
    return stem or str(name)


def model_curves(model: MotionModel, n: int = 201) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Mean and eigenfunctions of a model in reduced pose space on ``n`` times.

    Args:
        model: the fitted model.
        n: number of times on [0, 1] (both ends included).

    Returns:
        ``(t (n,), mean (n, d) [rad], eigenfunctions (m, n, d))``: the basis evaluated
        at ``t`` times the mean coefficients (d, K) and the component coefficients
        (m, d, K).
    """
    t = np.linspace(0.0, 1.0, n)
    ef = model.eigenfunctions
    return t, ef.mean(t), ef.components(t)


def sample_grid(scores: FloatArray, nx: int = 4, ny: int = 3) -> FloatArray:
    """A ``nx`` x ``ny`` grid of points spanning the clips' first two coefficients.

    Args:
        scores: clip coefficients on the first two eigen-motions, shape (N, 2).
        nx: points along alpha_1.
        ny: points along alpha_2.

    Returns:
        The grid points, shape (nx * ny, 2), row by row from the top left.
    """
    lo, hi = scores.min(axis=0), scores.max(axis=0)
    pad = 0.1 * np.maximum(hi - lo, 1e-9)
    xs = np.linspace(lo[0] + pad[0], hi[0] - pad[0], nx)
    ys = np.linspace(hi[1] - pad[1], lo[1] + pad[1], ny)
    return np.array([(x, y) for y in ys for x in xs], dtype=np.float64)


def write_model_figures(model: MotionModel, out_dir: str | Path, *,
                        dims: list[int] | None = None,
                        n_components: int = 3) -> dict[str, Path]:
    """Write the model's figures into ``out_dir``, all or none (:mod:`fpca_robot.fileset`).

    Args:
        model: the fitted model.
        out_dir: folder for the PNGs (created if needed).
        dims: reduced pose dims drawn in the eigenfunction figure (0-based; default the
            first three).
        n_components: eigen-motions drawn in the eigenfunction figure (>= 1).

    Returns:
        Figure key (see :data:`FIGURES`) -> path written. The coefficient plane is left
        out of a model with a single eigen-motion.

    Raises:
        PlotError: bad ``dims`` or ``n_components`` (nothing is written then).
    """
    from fpca_robot.fileset import atomic_folder
    from fpca_robot.model.plots import (
        PlotError,
        plot_coefficient_plane,
        plot_eigenfunctions,
        plot_spectrum,
    )

    d = model.pose_dims
    chosen = list(range(min(d, 3))) if dims is None else [int(j) for j in dims]
    if not chosen or any(not 0 <= j < d for j in chosen):
        raise PlotError(f"--dims {','.join(map(str, chosen))}: the model has {d} reduced pose "
                        f"dims; expected indices in 0..{d - 1}")
    if n_components < 1:
        raise PlotError(f"--components {n_components}: expected >= 1")
    out = Path(out_dir)
    t, mean, comps = model_curves(model)
    pose_energy = np.asarray(model.pose.energy_ratio_, dtype=np.float64)
    labels = [f"pose dim {j} [rad], {100 * float(pose_energy[j]):.0f} % var."
              for j in range(d)]
    beta = model.options.beta
    staged: dict[str, Path] = {}
    with atomic_folder(out) as files:
        staged["spectrum"] = plot_spectrum(
            model.eigenvalues, files.path(FIGURES["spectrum"]), beta=beta,
            title=f"Eigen-motion energy ({len(model.clip_names)} clips, "
                  f"{model.n_components} kept at beta = {beta:g})")
        staged["eigenfunctions"] = plot_eigenfunctions(
            t, mean, comps, model.eigenvalues, files.path(FIGURES["eigenfunctions"]),
            dims=chosen, n_components=n_components, dim_labels=labels)
        if model.n_components >= 2:
            scores = np.asarray(model.scores[:, :2], dtype=np.float64)
            staged["coefficient_plane"] = plot_coefficient_plane(
                scores, [family_label(n) for n in model.clip_names], sample_grid(scores),
                files.path(FIGURES["coefficient_plane"]),
                axis_labels=(f"alpha_1, coefficient of eigen-motion 1 [rad] "
                             f"({100 * float(model.energy[0]):.0f} % energy)",
                             f"alpha_2, coefficient of eigen-motion 2 [rad] "
                             f"({100 * float(model.energy[1]):.0f} % energy)"))
    return {key: files.final(path.name) for key, path in staged.items()}
