"""The built-in demo data: a deterministic human gait family on a BVH skeleton.

Five families, as in the paper's experiment: ``shuffle`` (small steps), ``walk``, ``jog``,
``upstairs`` and ``downstairs``. A clip is one or more identical gait cycles (left heel
strike to the next) of a 21-joint skeleton in the "builtin" naming convention (metres,
Y up, X left, Z forward, ZXY rotation order, ``Hips`` with 6 channels and the others with
3, End Sites on the head, hands and toes; thigh 0.43 m, shank 0.42 m, foot 0.20 m, pelvis
width 0.18 m, standing hip height 0.93 m, rest pose standing with the arms hanging down).

The joint angles (:mod:`fpca_robot.demo.gait_angles`) come from the normative curves of
:mod:`fpca_robot.demo.gait_norms` (hip, knee, ankle in the sagittal plane; pelvic tilt,
obliquity and rotation; hip ab/adduction; trunk lean and counter-rotation; arm swing
opposite to the legs); the right side is the left side half a cycle later, mirrored. Each
clip varies, from its seed, the cadence, the stride (hip range), the knee and ankle
ranges, the trunk lean, the pelvis and arm motion, the step width and the timing of the
gait events.

The root (``Hips``) translation is not drawn but derived from contact
(:mod:`fpca_robot.demo.gait_root`): the loaded stance foot's contact point (the lowest of its
heel, ball and toe-tip sole points, :data:`~fpca_robot.demo.skeleton.SOLE_POINTS`) is held
still and on the ground (level ground at height 0, or the current stair step), which gives
the forward speed (stride / cycle time), the vertical bob and, on stairs, the rise of each
step. Without a foot on the ground (the flight phases of the jog) the root follows a
ballistic arc. Leg kinematics alone make the pelvis surge as the heel rises; for the
level families the cycle is re-timed (a monotone warp of the phase, keeping both heel
strikes in place) so that the pelvis speed varies about as much as in real walks
(:attr:`~fpca_robot.demo.gait_norms.GaitFamily.even_progress`); the angle curves keep their
values, only their timing within the cycle moves a little (see :func:`gait_phases` for
the phase of every frame). The clips start at a left heel strike, at the origin, heading
along +Z. The same ``(family, seed, clip_index)`` always gives bit-identical frames.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from fpca_robot.demo.gait_angles import GaitStyle, cycle_angles, toe_angles
from fpca_robot.demo.gait_norms import FAMILIES, FAMILY_NAMES
from fpca_robot.demo.gait_root import root_from_contacts
from fpca_robot.demo.skeleton import builtin_skeleton, sole_points
from fpca_robot.errors import FpcaRobotError
from fpca_robot.motion.kinematics import global_transforms
from fpca_robot.motion.motion import Motion
from fpca_robot.motion.rotations import euler_to_matrix

__all__ = [
    "ALL_FAMILIES",
    "DemoDataError",
    "builtin_skeleton",
    "gait_phases",
    "generate_clip",
    "generate_family",
    "write_family",
    "write_motions",
]

FloatArray = NDArray[np.float64]

ALL_FAMILIES: tuple[str, ...] = FAMILY_NAMES


class DemoDataError(FpcaRobotError, ValueError):
    """A demo-data request is invalid (unknown family, bad count or frame rate)."""


def _check_family(family: str) -> None:
    if family not in FAMILIES:
        raise DemoDataError(f"unknown gait family {family!r}; expected one of "
                            f"{', '.join(ALL_FAMILIES)}")


def _frames_per_cycle(family: str, style: GaitStyle, fps: float) -> int:
    """Even number of frames of one cycle (so the right side is an exact half-cycle shift)."""
    n = 2 * int(round(FAMILIES[family].cycle_s / style.cadence * fps / 2.0))
    if n < 8:
        raise DemoDataError(f"frame rate {fps} fps gives {n} frames per {family} cycle; "
                            "expected at least 8 (use a higher --fps)")
    return n


def _forward(angles: FloatArray, fps: float) -> tuple[FloatArray, FloatArray]:
    """Global rotations (n, J, 3, 3) and positions (n, J, 3) [m] with the root at 0."""
    skel = builtin_skeleton()
    rot = euler_to_matrix(angles, "ZXY")
    tr = np.broadcast_to(skel.offsets, angles.shape).copy()
    return global_transforms(Motion(skel, rot, tr, fps, name="<demo>"))


def _foot_phases(left: FloatArray) -> FloatArray:
    """Gait phase of the left and the right foot at each frame, shape (n, 2)."""
    return np.stack([left, np.roll(left, left.size // 2)], axis=1)


def _cycle(family: str, style: GaitStyle, phi: FloatArray,
           fps: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """One cycle at left-foot phases ``phi``.

    Returns:
        Angles (n, J, 3) [deg], foot phases (n, 2), root positions (n, 3) [m] and the
        travel per cycle (3,) [m].
    """
    stance = FAMILIES[family].stance_fraction
    angles = cycle_angles(family, style, phi)
    glob_r, _ = _forward(angles, fps)
    phases = _foot_phases(phi)
    angles = toe_angles(angles, glob_r, phases, stance)
    glob_r, glob_p = _forward(angles, fps)
    root, travel = root_from_contacts(sole_points(glob_r, glob_p), phases, stance, 1.0 / fps,
                                      stairs=FAMILIES[family].step_rise != 0)
    return angles, phases, root, travel


def _even_progress(phi: FloatArray, forward: FloatArray, stride: float,
                   exponent: float) -> FloatArray:
    """Phases at which the forward progression per frame is more even.

    The leg kinematics alone move the pelvis forward unevenly (fast as the heel rises,
    slow in loading); re-timing the cycle with ``dt ~ (dz / dphi) ** exponent`` per phase
    step evens it out (with 0.5, a walk's pelvis speed varies by about +-30 % over the
    cycle, as in real walks).

    Args:
        phi: left-foot phases of the frames, shape (n,), n even, increasing from 0.
        forward: root forward position at those frames [m], shape (n,).
        stride: forward travel per cycle [m].
        exponent: strength of the re-timing (0: ``phi`` unchanged).

    Returns:
        New phases, shape (n,), with the same half-cycle symmetry.
    """
    n = phi.size
    knots = np.append(phi, phi[0] + 1.0)
    dphi = np.diff(knots)
    rate = np.diff(np.append(forward, forward[0] + stride)) / dphi
    mean_rate = max(float(np.mean(rate)), 1e-9)
    step_time = np.maximum(rate, 0.4 * mean_rate) ** exponent * dphi
    t = np.concatenate([[0.0], np.cumsum(step_time)]) / step_time.sum()
    half = np.interp(np.arange(n // 2) / n, t, knots)
    return np.concatenate([half, half + 0.5])


def _clip_style(family: str, seed: int, clip_index: int, n_cycles: int, fps: float,
                variation: float) -> GaitStyle:
    """Validate a clip request and draw its style."""
    _check_family(family)
    for label, value, low in (("seed", seed, 0), ("clip_index", clip_index, 0),
                              ("n_cycles", n_cycles, 1)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            raise DemoDataError(f"{label} {value!r}: expected an integer >= {low}")
    if not (isinstance(fps, (int, float, np.number)) and np.isfinite(fps) and 0 < fps <= 1000):
        raise DemoDataError(f"fps {fps!r}: expected a frame rate in (0, 1000]")
    if not (isinstance(variation, (int, float, np.number)) and np.isfinite(variation)
            and 0 <= variation <= 2):
        raise DemoDataError(f"variation {variation!r}: expected a value in [0, 2]")
    rng = np.random.default_rng([int(seed), ALL_FAMILIES.index(family), int(clip_index)])
    return GaitStyle.draw(rng, variation, FAMILIES[family].timing_variation)


def _clip_phase(family: str, style: GaitStyle, fps: float) -> FloatArray:
    """Left-foot phase of each frame of a clip's cycle, shape (n,)."""
    phi = style.phase(_frames_per_cycle(family, style, fps))
    exponent = FAMILIES[family].even_progress
    if exponent == 0:
        return phi
    _, _, root, travel = _cycle(family, style, phi, fps)
    return _even_progress(phi, root[:, 2], float(travel[2]), exponent)


def generate_clip(family: str, *, seed: int, clip_index: int = 0, n_cycles: int = 1,
                  fps: float = 60.0, variation: float = 1.0,
                  name: str | None = None) -> Motion:
    """One clip of a gait family: ``n_cycles`` identical cycles from a left heel strike.

    Args:
        family: one of :data:`ALL_FAMILIES`.
        seed: random seed (non-negative); with ``family`` and ``clip_index`` it fixes the
            clip bit for bit.
        clip_index: index of the clip within its family (another draw of the same seed).
        n_cycles: number of gait cycles (>= 1).
        fps: frame rate [frames/s]; one cycle has an even number of frames (>= 8).
        variation: scale of the per-clip variation in [0, 2] (0 gives the nominal gait).
        name: the motion's name; default ``f"{family}_{clip_index:03d}"``.

    Returns:
        The motion on :func:`~fpca_robot.demo.skeleton.builtin_skeleton`, with
        ``n_cycles * frames_per_cycle`` frames; frame ``n_cycles * frames_per_cycle`` (not
        included) would equal frame 0 but for the root's travel.

    Raises:
        DemoDataError: for an unknown family, a bad seed, count, frame rate or variation.
    """
    style = _clip_style(family, seed, clip_index, n_cycles, fps, variation)
    angles, _, root, travel = _cycle(family, style, _clip_phase(family, style, fps), fps)
    n = angles.shape[0]
    skel = builtin_skeleton()
    rot = np.tile(euler_to_matrix(angles, "ZXY"), (n_cycles, 1, 1, 1))
    tr = np.tile(skel.offsets, (n * n_cycles, 1, 1))
    cycle = np.repeat(np.arange(n_cycles), n)[:, None]
    tr[:, 0] = np.tile(root, (n_cycles, 1)) + cycle * travel
    label = name if name is not None else f"{family}_{clip_index:03d}"
    return Motion(skel, rot, tr, float(fps), name=label)


def gait_phases(family: str, *, seed: int, clip_index: int = 0, n_cycles: int = 1,
                fps: float = 60.0, variation: float = 1.0) -> FloatArray:
    """Gait phase of each foot at each frame of the clip :func:`generate_clip` makes.

    A foot is in stance while its phase is below the family's
    :attr:`~fpca_robot.demo.gait_norms.GaitFamily.stance_fraction`; phase 0 is its heel strike.

    Args:
        family: see :func:`generate_clip`.
        seed: see :func:`generate_clip`.
        clip_index: see :func:`generate_clip`.
        n_cycles: see :func:`generate_clip`.
        fps: see :func:`generate_clip`.
        variation: see :func:`generate_clip`.

    Returns:
        Phases in [0, 1), shape (T, 2): left foot, right foot.
    """
    style = _clip_style(family, seed, clip_index, n_cycles, fps, variation)
    return np.tile(_foot_phases(_clip_phase(family, style, fps)), (n_cycles, 1))


def _check_families(families: Sequence[str]) -> tuple[str, ...]:
    fams = tuple(families)
    if not fams:
        raise DemoDataError("no gait family given; expected one or more of "
                            f"{', '.join(ALL_FAMILIES)}")
    for fam in fams:
        _check_family(fam)
    dup = sorted({f for f in fams if fams.count(f) > 1})
    if dup:
        raise DemoDataError(f"gait families listed twice: {', '.join(dup)}")
    return fams


def generate_family(*, families: Sequence[str] = ALL_FAMILIES, clips_per_family: int = 4,
                    seed: int = 0, n_cycles: int = 1, fps: float = 60.0,
                    variation: float = 1.0) -> list[Motion]:
    """Clips of several gait families, named ``walk_000``, ``walk_001``, ...

    The default, 4 one-cycle clips of each of the five families, is 20 cycles of about
    1,400 frames at 60 fps (the paper's experiment used 19 cycles, 1,831 frames).

    Args:
        families: family names, each once, from :data:`ALL_FAMILIES`.
        clips_per_family: clips of each family (>= 1).
        seed: random seed (non-negative) of the whole set.
        n_cycles: gait cycles per clip (>= 1).
        fps: frame rate [frames/s].
        variation: scale of the per-clip variation (0: every clip nominal).

    Returns:
        The motions, family by family in the order given.

    Raises:
        DemoDataError: for an unknown or repeated family or a bad count.
    """
    fams = _check_families(families)
    if isinstance(clips_per_family, bool) or not isinstance(clips_per_family, (int, np.integer)) \
            or not 1 <= clips_per_family <= 1000:
        raise DemoDataError(f"clips_per_family {clips_per_family!r}: expected an integer "
                            "in [1, 1000]")
    return [generate_clip(fam, seed=seed, clip_index=i, n_cycles=n_cycles, fps=fps,
                          variation=variation)
            for fam in fams for i in range(clips_per_family)]


def write_motions(directory: str | Path, motions: Iterable[Motion]) -> list[Path]:
    """Write motions as BVH files ``<directory>/<motion.name>.bvh``, all or none.

    The files appear together when the last one is written (:func:`fpca_robot.fileset.
    atomic_folder`); the folder is created if needed. If one write fails, ``directory``
    is left as it was (files it held of the same names included) and the error propagates.

    Args:
        directory: output folder.
        motions: the motions (their names must be usable as file names).

    Returns:
        The paths written, in order.

    Raises:
        DemoDataError: if ``directory`` exists and is not a folder.
    """
    from fpca_robot.fileset import atomic_folder
    from fpca_robot.motion.bvh import write_bvh

    out = Path(directory)
    if out.exists() and not out.is_dir():
        raise DemoDataError(f"{out}: exists and is not a folder")
    paths: list[Path] = []
    with atomic_folder(out) as files:
        for motion in motions:
            write_bvh(motion, files.path(f"{motion.name}.bvh"))
            paths.append(files.final(f"{motion.name}.bvh"))
    return paths


def write_family(directory: str | Path, *, families: Sequence[str] = ALL_FAMILIES,
                 clips_per_family: int = 4, seed: int = 0, n_cycles: int = 1,
                 fps: float = 60.0, variation: float = 1.0) -> list[Path]:
    """Write :func:`generate_family` clips as BVH files ``<directory>/<name>.bvh``.

    All clips are generated before the first file is written; see :func:`write_motions`.

    Args:
        directory: output folder.
        families: see :func:`generate_family`.
        clips_per_family: see :func:`generate_family`.
        seed: see :func:`generate_family`.
        n_cycles: see :func:`generate_family`.
        fps: see :func:`generate_family`.
        variation: see :func:`generate_family`.

    Returns:
        The paths written, in the order of the clips.
    """
    motions = generate_family(families=families, clips_per_family=clips_per_family,
                              seed=seed, n_cycles=n_cycles, fps=fps, variation=variation)
    return write_motions(directory, motions)
