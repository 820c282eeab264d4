"""``fpca-robot plot``: the figures of a motion model as PNG files.

The curves come from the model file alone: the mean and the eigenfunctions are its basis
(:mod:`fpca_robot.fda.basis`) evaluated with its coefficients in the reduced pose space, the
clip coefficients are its scores (:mod:`fpca_robot.model.figures`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fpca_robot.cli.common import int_at_least
from fpca_robot.model.figures import FIGURES, write_model_figures

if TYPE_CHECKING:
    pass

__all__ = ["register", "run_plot"]

_EPILOG = """\
figures:
  spectrum.png           energy of each eigen-motion, cumulative energy and the beta line
                         (the paper's Fig. 5)
  eigenfunctions.png     mean +- 2 sqrt(lambda_i) xi_i(t) of the first eigen-motions, per
                         reduced pose dimension [rad] over the normalised cycle (Fig. 3)
  coefficient_plane.png  the training clips in the plane of the first two coefficients,
                         coloured by family (the clip name without its number), with a
                         4 x 3 grid of sample points (Fig. 6)

examples:
  fpca-robot plot model.npz -o figures/
  fpca-robot plot model.npz -o figures/ --dims 0,1,2,3 --components 4
  fpca-robot plot model.npz -o figures/ --json      the files written, for scripts
"""

def run_plot(args: argparse.Namespace) -> int:
    """Load the model and write its figures."""
    from fpca_robot.model.motion_file import load_model
    from fpca_robot.model.plots import PlotError

    dims = None
    if args.dims is not None:
        try:
            dims = [int(v) for v in args.dims.split(",") if v.strip()]
        except ValueError:
            raise PlotError(f"--dims {args.dims!r}: expected comma-separated integers, "
                            "e.g. 0,1,2") from None
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise PlotError(f"{out}: exists and is not a folder; -o takes the folder for the PNGs")
    model = load_model(args.model)
    written = write_model_figures(model, out, dims=dims, n_components=args.components)
    skipped = [k for k in FIGURES if k not in written]
    if args.json:
        print(json.dumps({"model": str(args.model), "output": str(out),
                          "files": {k: str(p) for k, p in written.items()},
                          "skipped": skipped}, indent=2))
    else:
        for key, path in written.items():
            print(f"{key:<18} {path}")
    for key in skipped:
        print(f"fpca-robot plot: warning: {key} left out: the model has "
              f"{model.n_components} eigen-motion (it needs 2; fit with a higher --beta)",
              file=sys.stderr)
    return 0


def register(subparsers: Any) -> None:
    """Add the ``plot`` subcommand."""
    parser = subparsers.add_parser(
        "plot", help="draw a model's spectrum, eigen-motions and coefficient plane",
        description="Draw the figures of a motion model as PNG files: the eigenvalue "
        "spectrum, the mean +- eigenfunction curves per reduced pose dimension, and the "
        "training clips in the plane of the first two coefficients.",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", metavar="MODEL.npz", help="a model written by 'fit'")
    parser.add_argument("-o", "--output", required=True, metavar="DIR",
                        help="folder for the PNG files (created if needed)")
    parser.add_argument("--dims", metavar="I,J,...",
                        help="reduced pose dims of the eigen-motion figure, 0-based "
                        "(default 0,1,2)")
    parser.add_argument("--components", type=int_at_least(1, "number of eigen-motions (>= 1)"),
                        default=3, metavar="N",
                        help="eigen-motions drawn in the eigen-motion figure (default 3)")
    parser.add_argument("--json", action="store_true",
                        help="print the files written as JSON (keys: model, output, files, "
                        "skipped)")
    parser.set_defaults(func=run_plot)
