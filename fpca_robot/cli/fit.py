"""``fpca-robot fit``, ``info`` and ``synth``: fit a motion model, show it, synthesize.

``synth`` is split into argument definition (:func:`add_synth_arguments`), coefficient
and motion synthesis (:func:`synthesize`) and output (:func:`write_synth_output`, with
writers chosen by file suffix in :data:`SYNTH_WRITERS`), so other commands or options can
reuse or extend each step.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fpca_robot.cli.clips import add_clip_options
from fpca_robot.cli.common import BASIS_KINDS, expand_folders, parse_floats

__all__ = ["SYNTH_WRITERS", "SynthResult", "add_synth_arguments", "register", "synthesize",
           "write_synth_output"]

_FIT_EPILOG = """\
examples:
  fpca-robot fit walks/*.bvh -o walk.npz               cycles already cut, Fourier basis
  fpca-robot fit long_walks/ --cycles -o walk.npz      cut the gait cycles first
  fpca-robot fit kicks/*.bvh --basis bspline -o kick.npz   non-periodic motions
  fpca-robot fit clips/ --pose-energy 0.99 --no-dtw -o m.npz

A folder argument stands for the .bvh files in it. Periodic clips (Fourier basis) are
cycles cut so that the frame after the last would be the first again (--cycles does this).
Unusable clips (unreadable, other skeleton, no gait cycle...) are skipped, listed (--strict).
"""

_INFO_EPILOG = """\
examples:
  fpca-robot info walk.npz           clips, pose PCA and the eigen-motion energy table
  fpca-robot info walk.npz --json    the same for scripts (keys: n_clips, n_frames_total,
                                     pose_dims, pose_energy, eigenvalues, energy,
                                     cumulative_energy, n_components, ...)
"""

_SYNTH_EPILOG = """\
examples:
  fpca-robot synth walk.npz --coef 1.5,-0.5 -o new.bvh
  fpca-robot synth walk.npz --coef=-2,0,1 --duration 1.2 --fps 60 --cycles 3 -o new.bvh
  fpca-robot synth gaits.npz --from walk_normal_003 --to run_normal_002 --cycles 6 -o w2r.bvh
  fpca-robot synth walk.npz --key-pose 0.25:pose.bvh@12 --key-pose 0.75:0.8,-0.2 -o k.bvh
  fpca-robot synth robot_walk.npz --coef 2,-1 --robot op3 --respect-limits -o walk.npz

--coef: the first coefficients (eigen-motion weights); the others are 0. Start a negative
  list with '=' (--coef=-2,1) so it is not read as an option.
--from/--to: a training clip (its name, file name or stem, a part of it matching several
  cycles (their mean), or its index in 'info'), a BVH file of the model's skeleton
  (projected onto the eigen-motions), or a coefficient vector such as 0.2,-0.1. The
  coefficients and the cycle duration move smoothly from one to the other over --cycles
  cycles; the curve stays continuous at every join of cycles.
--key-pose T:POSE (repeatable): the motion passes through POSE at normalised time T in
  [0, 1] (least squares when the poses ask more than the eigen-motions can give). POSE is
    FILE.bvh@FRAME  frame FRAME (default 0) of a clip of the model's skeleton
    FILE.npy        a feature vector (length n_features) or reduced coordinates
    v1,v2,...       reduced coordinates of the first pose dims (see 'info')
--robot/--respect-limits: with a robot model from 'robot-fit', write a robot trajectory
  (.npz) whose coefficients are the nearest ones keeping every sample inside the limits.
--duration: seconds per cycle (periodic models) or of the clip; default predicted from
  the coefficients.
"""


def register(subparsers: Any) -> None:
    """Add the ``fit``, ``info`` and ``synth`` subcommands."""
    fit = subparsers.add_parser(
        "fit", help="fit a functional-PCA model on example clips",
        description="Fit a functional-PCA motion model on BVH clips of one skeleton: "
        "continuous rotation features, DTW alignment, resampling, pose PCA, basis fit and "
        "functional PCA. Writes one .npz holding all that synthesis needs.",
        epilog=_FIT_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    fit.add_argument("clips", nargs="+", metavar="CLIP", help="BVH files or folders of them")
    fit.add_argument("-o", "--output", required=True, metavar="MODEL.npz",
                     help="model file to write")
    fit.add_argument("--basis", choices=BASIS_KINDS, default="fourier",
                     help="fourier for cycles (periodic), bspline otherwise (default fourier)")
    fit.add_argument("--n-basis", type=int, default=21, metavar="K",
                     help="basis functions per curve (odd for fourier; default 21)")
    fit.add_argument("--samples", type=int, default=100, metavar="S",
                     help="frames per clip after alignment (default 100)")
    dims = fit.add_mutually_exclusive_group()
    dims.add_argument("--pose-dims", type=int, default=15, metavar="D",
                      help="pose PCA dimensions (default 15)")
    dims.add_argument("--pose-energy", type=float, metavar="F",
                      help="keep the fewest pose dims holding this energy fraction")
    fit.add_argument("--beta", type=float, default=0.95, metavar="B",
                     help="energy fraction choosing the eigen-motion count (default 0.95)")
    fit.add_argument("--no-dtw", action="store_true", help="linear time normalisation only")
    fit.add_argument("--dtw-window", type=float, metavar="W",
                     help="Sakoe-Chiba band, fraction of the samples (default none)")
    fit.add_argument("--smoothing", type=float, default=0.0, metavar="L",
                     help="roughness penalty of the basis fits (default 0)")
    fit.add_argument("--cycles", action="store_true",
                     help="cut the gait cycles of every clip and fit on them")
    add_clip_options(fit)
    fit.add_argument("--json", action="store_true", help="print the model summary as JSON")
    fit.set_defaults(func=run_fit)

    info = subparsers.add_parser(
        "info", help="show a model's clips and eigen-motion energies",
        description="Describe a model file: training clips, pose PCA, basis and the "
        "energy of every eigen-motion.", epilog=_INFO_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    info.add_argument("model", metavar="MODEL.npz")
    info.add_argument("--json", action="store_true", help="machine-readable output")
    info.set_defaults(func=run_info)

    synth = subparsers.add_parser(
        "synth", help="synthesize a motion from a model",
        description="Synthesize a new motion from a model: from coefficients, as a "
        "transition between two clips, or through key poses; writes a BVH file.",
        epilog=_SYNTH_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_synth_arguments(synth)
    from fpca_robot.cli.robot_synth import add_robot_options

    add_robot_options(synth)
    synth.set_defaults(func=run_synth)


def add_synth_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``synth`` arguments (model, one source of coefficients, timing, output)."""
    parser.add_argument("model", metavar="MODEL.npz")
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--coef", metavar="A,B,...", help="eigen-motion coefficients")
    src.add_argument("--from", dest="from_clip", metavar="CLIP",
                     help="transition start: a training clip or a BVH file")
    src.add_argument("--key-pose", action="append", metavar="T:POSE",
                     help="pass through POSE at normalised time T (repeatable)")
    parser.add_argument("--to", dest="to_clip", metavar="CLIP",
                        help="transition end (with --from)")
    parser.add_argument("--cycles", type=int, default=None, metavar="N",
                        help="cycles to synthesize (transitions: default 4; else 1)")
    parser.add_argument("--duration", type=float, metavar="SECONDS",
                        help="seconds per cycle (or of the clip)")
    parser.add_argument("--fps", type=float, default=30.0, help="frame rate (default 30)")
    parser.add_argument("-o", "--output", required=True, metavar="OUT.bvh",
                        help="file to write")
    parser.add_argument("--json", action="store_true", help="print a JSON report")


def _clip_paths(items: list[str]) -> list[Path]:
    from fpca_robot.errors import FitError

    return expand_folders(items, ".bvh", lambda p: FitError(f"{p}: folder holds no .bvh files"))


def run_fit(args: argparse.Namespace) -> int:
    """Load the clips (with a progress bar, skipping those it cannot use), fit, save."""
    from fpca_robot.cli.clips import print_skipped, usable_fit_clips
    from fpca_robot.model.motion_file import save_model
    from fpca_robot.model.motion_model import MotionModel

    motions, skipped = usable_fit_clips(_clip_paths(args.clips), args)
    model = MotionModel.fit(motions, basis=args.basis, n_basis=args.n_basis,
                            n_samples=args.samples,
                            pose_dims=None if args.pose_energy is not None else args.pose_dims,
                            pose_energy=args.pose_energy, beta=args.beta, dtw=not args.no_dtw,
                            dtw_window=args.dtw_window, smoothing=args.smoothing,
                            cycles=args.cycles)
    save_model(model, args.output)
    info = {**model.info(), "files_used": len(motions), "skipped": skipped}
    print_skipped(skipped, sys.stderr if args.json else sys.stdout)
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        print(f"fit {info['n_clips']} clips of {len(motions)} files ({info['n_frames_total']} "
              "frames): "
              f"{info['pose_dims']} pose dims ({100 * info['pose_energy']:.1f} % of pose "
              f"energy), {info['n_components']} eigen-motions ("
              f"{100 * info['cumulative_energy'][info['n_components'] - 1]:.1f} %); "
              f"wrote {args.output}")
    return 0


def info_table(info: dict[str, Any]) -> str:
    """The human-readable ``info`` report."""
    lines = [
        f"clips: {info['n_clips']} ({info['n_frames_total']} frames), reference "
        f"{info['reference_clip']}",
        f"features: {info['n_features']} ({len(info['feature_joints'])} joints x 3 rotation "
        "vector components)",
        f"alignment: {'DTW' if info['dtw'] else 'linear'}, {info['n_samples']} samples, "
        f"{'periodic' if info['periodic'] else 'non-periodic'}",
        f"pose PCA: {info['pose_dims']} dims, {100 * info['pose_energy']:.2f} % of pose "
        "energy",
        f"basis: {info['basis']}, {info['n_basis']} functions",
        f"eigen-motions kept: {info['n_components']}",
        f"mean forward speed: {info['mean_speed_m_per_s']:.2f} m/s",
        "",
        f"{'#':>3}  {'eigenvalue':>12}  {'energy %':>9}  {'cumulative %':>12}",
    ]
    rows = list(zip(info["eigenvalues"], info["energy"], info["cumulative_energy"],
                    strict=True))
    shown = min(len(rows), max(info["n_components"] + 3, 10))
    for i, (ev, en, cu) in enumerate(rows[:shown]):
        mark = " *" if i < info["n_components"] else ""
        lines.append(f"{i + 1:>3}  {ev:>12.5g}  {100 * en:>9.2f}  {100 * cu:>12.2f}{mark}")
    more = f"; {len(rows) - shown} smaller ones not shown (see --json)" if shown < len(rows) \
        else ""
    lines.append(f"(* kept{more})")
    return "\n".join(lines)


def run_info(args: argparse.Namespace) -> int:
    """Print a model's summary."""
    from fpca_robot.model.motion_file import load_model

    info = load_model(args.model).info()
    print(json.dumps(info, indent=2) if args.json else info_table(info))
    return 0


@dataclass
class SynthResult:
    """A synthesized motion and what made it.

    Attributes:
        motion: the motion (BVH-writable).
        report: JSON-ready description (mode, coefficients, frames, fps, duration...).
        synthesizer: the :class:`~fpca_robot.model.synthesis.Synthesizer` used (for extensions
            that retarget or constrain further).
    """

    motion: Any
    report: dict[str, Any] = field(default_factory=dict)
    synthesizer: Any = None


def _clip_alpha(syn: Any, ref: str) -> tuple[Any, float, str]:
    """Scores, duration [s] and label of a training clip or a BVH file.

    ``ref`` is a comma-separated coefficient vector, a training clip's index, its name,
    file name or stem, or a part of its name; when several training units match (the
    cycles of one clip), their mean scores and duration are used.
    """
    from fpca_robot.errors import SynthesisError
    from fpca_robot.motion.bvh import read_bvh

    model = syn.model
    names = model.clip_names
    if "," in ref:
        alpha = syn.full_alpha(parse_floats(ref, "coefficients"))
        return alpha, syn.duration(alpha), f"coefficients {ref}"
    if ref.isdigit() and int(ref) < len(names):
        i = int(ref)
        return model.scores[i], float(model.durations[i]), names[i]
    exact = [i for i, n in enumerate(names) if ref in (n, Path(n).name, Path(n).stem)]
    matches = exact or [i for i, n in enumerate(names) if ref in Path(n).name]
    if matches:
        label = names[matches[0]] if len(matches) == 1 else f"{ref} ({len(matches)} clips)"
        return (model.scores[matches].mean(axis=0), float(model.durations[matches].mean()),
                label)
    if Path(ref).suffix.lower() == ".bvh":
        motion = read_bvh(ref)
        scores, _ = model.project(motion)
        return scores, float(motion.duration), ref
    shown = ", ".join(Path(n).name for n in names[:3]) + (", ..." if len(names) > 3 else "")
    raise SynthesisError(f"clip {ref!r} is neither a training clip of the model ({shown}) "
                         "nor a .bvh file")


def _key_pose(syn: Any, text: str) -> Any:
    import numpy as np

    from fpca_robot.errors import SynthesisError
    from fpca_robot.model.synthesis import KeyPose
    from fpca_robot.motion.bvh import read_bvh

    t_text, sep, pose_text = text.partition(":")
    if not sep or not pose_text:
        raise SynthesisError(f"key pose {text!r}: expected T:POSE, e.g. 0.5:pose.bvh@10 or "
                             "0.5:1.2,-0.4")
    try:
        t = float(t_text)
    except ValueError:
        raise SynthesisError(f"key pose {text!r}: time {t_text!r} is not a number") from None
    if not 0.0 <= t <= 1.0:
        raise SynthesisError(f"key pose {text!r}: time {t} is outside [0, 1]")
    file_part, _, frame_text = pose_text.partition("@")
    if file_part.lower().endswith(".bvh"):
        try:
            frame = int(frame_text) if frame_text else 0
        except ValueError:
            raise SynthesisError(f"key pose {text!r}: frame {frame_text!r} is not an "
                                 "integer") from None
        motion = read_bvh(file_part)
        if not 0 <= frame < motion.n_frames:
            raise SynthesisError(f"key pose {text!r}: frame {frame} is outside 0.."
                                 f"{motion.n_frames - 1} of {file_part}")
        try:
            feats = syn.model.spec.transform(motion).features
        except Exception as exc:  # FitError: another skeleton
            raise SynthesisError(f"key pose {text!r}: {exc}") from exc
        return syn.key_pose_from_features(t, feats[frame])
    if file_part.lower().endswith(".npy"):
        try:
            vec = np.load(file_part, allow_pickle=False).astype(np.float64).ravel()
        except (OSError, ValueError) as exc:
            raise SynthesisError(f"key pose {text!r}: cannot read {file_part}: {exc}") from exc
        if vec.shape[0] == syn.model.spec.n_features:
            return syn.key_pose_from_features(t, vec)
        return KeyPose(t, vec)
    return KeyPose(t, np.asarray(parse_floats(pose_text, f"key pose {text!r}:")))


def synthesize(args: argparse.Namespace) -> SynthResult:
    """Coefficients from the chosen source, then the motion (nothing is written)."""
    import numpy as np

    from fpca_robot.errors import SynthesisError
    from fpca_robot.model.motion_file import load_model
    from fpca_robot.model.synthesis import Synthesizer

    syn = Synthesizer(load_model(args.model))
    report: dict[str, Any] = {"model": args.model, "fps": args.fps}
    if args.to_clip is not None and args.from_clip is None:
        raise SynthesisError("--to needs --from")
    if args.from_clip is not None:
        if args.to_clip is None:
            raise SynthesisError("--from needs --to")
        a0, d0, n0 = _clip_alpha(syn, args.from_clip)
        a1, d1, n1 = _clip_alpha(syn, args.to_clip)
        if args.duration is not None:
            d0 = d1 = args.duration
        n = 4 if args.cycles is None else args.cycles
        tau, alpha = syn.transition(a0, a1, n, args.fps, d0, d1)
        motion = syn.motion_from_frames(tau, alpha, args.fps, name=f"{n0} -> {n1}")
        report.update(mode="transition", from_clip=n0, to_clip=n1, cycles=n,
                      alpha_from=[float(v) for v in a0], alpha_to=[float(v) for v in a1])
    else:
        if args.coef is not None:
            alpha = np.asarray(parse_floats(args.coef, "--coef"))
            report.update(mode="coefficients")
        else:
            keys = [_key_pose(syn, k) for k in args.key_pose]
            alpha, resid = syn.alpha_from_key_poses(keys)
            report.update(mode="key poses", key_pose_residual=resid,
                          key_times=[k.time for k in keys])
        cycles = 1 if args.cycles is None else args.cycles
        motion = syn.motion(alpha, duration=args.duration, fps=args.fps, cycles=cycles,
                            name="synthesized")
        report.update(alpha=[float(v) for v in syn.full_alpha(alpha)], cycles=cycles)
    report.update(frames=motion.n_frames, duration_s=motion.duration)
    return SynthResult(motion=motion, report=report, synthesizer=syn)


def _write_bvh(args: argparse.Namespace, result: SynthResult) -> None:
    from fpca_robot.motion.bvh import write_bvh

    write_bvh(result.motion, args.output)


SYNTH_WRITERS: dict[str, Callable[[argparse.Namespace, SynthResult], None]] = {
    ".bvh": _write_bvh,
}
"""Output writers of ``synth`` by file suffix; another option set (e.g. a robot
trajectory ``.npz``) registers its writer here and may read its own ``args`` fields."""


def _writer(args: argparse.Namespace) -> Callable[[argparse.Namespace, SynthResult], None]:
    from fpca_robot.errors import SynthesisError

    suffix = Path(args.output).suffix.lower()
    if suffix not in SYNTH_WRITERS:
        raise SynthesisError(f"output {args.output}: expected a file ending in "
                             f"{' or '.join(sorted(SYNTH_WRITERS))}")
    return SYNTH_WRITERS[suffix]


def write_synth_output(args: argparse.Namespace, result: SynthResult) -> None:
    """Write the synthesized result to ``args.output`` (writer chosen by suffix)."""
    _writer(args)(args, result)
    result.report["output"] = args.output


def run_synth(args: argparse.Namespace) -> int:
    """Synthesize and write (a robot trajectory with ``--robot`` / ``--respect-limits``)."""
    from fpca_robot.cli.robot_synth import run_robot_synth, wants_robot

    if wants_robot(args):
        return run_robot_synth(args)
    _writer(args)  # refuse an unknown output type before any work
    result = synthesize(args)
    write_synth_output(args, result)
    rep = result.report
    if args.json:
        print(json.dumps(rep, indent=2))
    else:
        extra = (f", key-pose residual {rep['key_pose_residual']:.3g}"
                 if "key_pose_residual" in rep else "")
        print(f"synth ({rep['mode']}): wrote {args.output}, {rep['frames']} frames at "
              f"{rep['fps']:g} fps ({rep['duration_s']:.2f} s){extra}")
    return 0
