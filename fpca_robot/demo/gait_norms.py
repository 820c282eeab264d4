"""Normative human gait kinematics, as data: the curves the built-in demo family is made of.

Angles are in degrees over one gait cycle, the phase ``phi`` in [0, 1) starting at the
initial contact (heel strike) of the limb. Sagittal angles are positive in flexion (hip,
knee) and dorsiflexion (ankle); the hip angle is the thigh relative to the pelvis, the knee
the shank relative to the thigh, the ankle the foot relative to the shank (0 at a right
angle between shank and foot).

Sources:

- Winter, D. A. (1991). *The Biomechanics and Motor Control of Human Gait: Normal, Elderly
  and Pathological*, 2nd ed. University of Waterloo Press: hip, knee and ankle sagittal
  angles of natural-cadence walking (ensemble averages of adults).
- Perry, J., Burnfield, J. M. (2010). *Gait Analysis: Normal and Pathological Function*,
  2nd ed. SLACK: timing of the gait phases (stance about 60 % of the cycle) and the peaks
  (hip about +30 deg at initial contact to -10 deg in terminal stance, knee 5 deg at contact,
  about 18 deg loading flexion and about 60 deg in swing; ankle about -7 / +10 / -15 deg).
- Kadaba, M. P., Ramakrishnan, H. K., Wootten, M. E. (1990). Measurement of lower extremity
  kinematics during level walking. *J. Orthop. Res.* 8(3), 383-392: pelvic tilt (about 10
  deg anterior, +-2 deg twice a cycle), obliquity (+-4 deg) and rotation (+-5 deg), hip
  ab/adduction.
- Murray, M. P., Sepic, S. B., Barnard, E. J. (1967). Patterns of sagittal rotation of the
  upper limbs in walking. *Phys. Ther.* 47(4), 272-284: shoulder and elbow swing, opposite
  to the legs.
- Winter, D. A., Patla, A. E., Frank, J. S., Walt, S. E. (1990). Biomechanical walking
  pattern changes in the fit and healthy elderly. *Phys. Ther.* 70(6), 340-347: shorter
  steps, smaller joint ranges and lower foot clearance (the ``shuffle`` family).
- Novacheck, T. F. (1998). The biomechanics of running. *Gait & Posture* 7(1), 77-95:
  jogging curves (stance about 40 % of the cycle, knee about 40 deg in stance and 90 deg
  in swing, hip 35-45 deg flexion, more anterior pelvic tilt and trunk lean).
- McFadyen, B. J., Winter, D. A. (1988). An integrated biomechanical analysis of normal
  stair ascent and descent. *J. Biomech.* 21(9), 733-744; Riener, R., Rabuffetti, M.,
  Frigo, C. (2002). Stair ascent and descent at different inclinations. *Gait & Posture*
  15(1), 32-44: stair curves (ascent hip about 60 deg and knee about 60 deg at contact,
  knee about 90 deg in swing; descent knee about 90 deg at toe-off), 0.17 m risers.

The coefficients in :data:`SAGITTAL_FOURIER` are least-squares fits of
:data:`HARMONICS` harmonics to key points of those curves (the peak values and their timing
as the sources give them), not to digitised tables: they reproduce the shape and ranges of
the normative curves, not any one subject. The other per-family figures (pelvis, trunk,
arms, cadence, stance fraction) are in :data:`FAMILIES`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "FAMILIES",
    "FAMILY_NAMES",
    "HARMONICS",
    "SAGITTAL_FOURIER",
    "GaitFamily",
    "fourier_curve",
]

FloatArray = NDArray[np.float64]

HARMONICS = 6
"""Number of harmonics K of every curve in :data:`SAGITTAL_FOURIER`."""

FAMILY_NAMES: tuple[str, ...] = ("shuffle", "walk", "jog", "upstairs", "downstairs")
"""The five families of the paper's experiment, in its order."""

# Fourier coefficients [deg] of the sagittal angle curves, per family and joint, laid out as
# (a0, a1, b1, a2, b2, ..., a6, b6):
#   angle(phi) = a0 + sum_k a_k cos(2 pi k phi) + b_k sin(2 pi k phi),  phi in [0, 1).
SAGITTAL_FOURIER: dict[str, dict[str, tuple[float, ...]]] = {
    "shuffle": {
        "hip": (12.07, 10.86, -0.15, -1.57, -2.38, -1.01, 0.34, -0.20, 0.07, -0.14, 0.05, 0.00,
                0.04),
        "knee": (19.38, 0.05, -17.21, -10.31, 1.21, -2.12, 2.89, -0.71, 0.65, -0.21, 0.23, -0.09,
                 -0.06),
        "ankle": (3.47, 0.17, -0.16, -0.88, -4.97, -2.32, 0.92, 1.25, 0.19, -0.11, -0.56, 0.09,
                  0.28),
    },
    "walk": {
        "hip": (16.47, 19.85, -1.81, -4.85, -3.50, -0.47, 1.56, -0.80, -0.37, -0.28, 0.46, 0.19,
                -0.07),
        "knee": (23.74, -2.79, -20.98, -14.40, 7.74, -1.47, 4.01, -0.34, 1.18, 0.42, 0.32, 0.21,
                 -0.25),
        "ankle": (0.84, -0.87, 3.68, 0.46, -7.54, -3.37, 1.09, 2.36, -0.45, -0.58, -0.99, 0.50,
                  0.52),
    },
    "jog": {
        "hip": (21.72, 18.97, -13.53, -4.09, 1.94, -1.18, -0.58, -0.13, 0.17, -0.29, 0.12, 0.03,
                -0.00),
        "knee": (45.00, -5.88, -26.35, -15.44, 12.11, -3.13, 1.03, -0.79, 0.44, -1.10, -0.10,
                 -0.13, -0.09),
        "ankle": (2.57, 10.49, 0.98, -8.46, 5.91, -2.06, -3.90, 0.74, 0.64, -0.77, -0.52, 0.44,
                  -0.24),
    },
    "upstairs": {
        "hip": (35.17, 28.08, 2.79, -0.64, -5.35, -1.62, -0.48, -0.36, -0.00, -0.50, -0.05,
                -0.21, 0.19),
        "knee": (45.70, 30.20, -19.46, -13.19, -4.92, -2.09, 6.92, 2.38, 0.03, -1.02, -0.65,
                 -0.23, 0.67),
        "ankle": (4.74, 11.57, 4.98, -0.58, -5.08, -3.95, 1.71, -0.17, 0.64, -0.71, -0.35,
                  -0.57, 0.11),
    },
    "downstairs": {
        "hip": (17.77, -1.99, -14.43, -2.93, 0.14, -0.93, 0.80, 0.23, 0.19, -0.01, -0.13, -0.05,
                -0.09),
        "knee": (51.36, -26.79, -24.90, -6.95, 5.17, -0.78, 3.09, -0.81, 0.30, -0.92, 0.01, -0.51,
                 -0.06),
        "ankle": (4.18, -14.46, 6.89, 0.24, 2.62, -2.44, 0.49, -0.51, 0.53, -0.81, -0.42, -0.54,
                  0.18),
    },
}


@dataclass(frozen=True)
class GaitFamily:
    """Nominal figures of one gait family, besides its sagittal leg curves.

    Attributes:
        name: the family name, a key of :data:`SAGITTAL_FOURIER`.
        cycle_s: duration of one gait cycle (two steps) [s].
        stance_fraction: fraction of the cycle a foot is on the ground; below 0.5 the
            gait has flight phases (running).
        pelvis_tilt: mean anterior pelvic tilt [deg].
        pelvis_tilt_amp: amplitude of the tilt oscillation, twice per cycle [deg].
        pelvis_obliquity_amp: amplitude of the pelvic obliquity (stance side up) [deg].
        pelvis_rotation_amp: amplitude of the pelvic rotation (swing side forward) [deg].
        trunk_lean: forward lean of the trunk (thorax) from vertical [deg].
        hip_adduction: mean hip adduction (narrows the step width) [deg].
        hip_adduction_amp: amplitude of hip ab/adduction, adducted in loading [deg].
        shoulder_flexion: mean shoulder flexion (arm forward of the trunk) [deg].
        shoulder_amp: amplitude of the arm swing [deg].
        elbow_flexion: mean elbow flexion [deg].
        elbow_amp: amplitude of the elbow swing [deg].
        step_rise: vertical rise of each step [m]: 0 on level ground, + up stairs.
        timing_variation: largest per-clip shift of the gait events between heel strikes
            (a time warp, in units of ``1 / (4 pi)`` of a cycle).
        even_progress: exponent of the re-timing that evens out the pelvis's forward
            progression over the cycle (0: none; see :mod:`fpca_robot.demo.family`).
    """

    name: str
    cycle_s: float
    stance_fraction: float
    pelvis_tilt: float
    pelvis_tilt_amp: float
    pelvis_obliquity_amp: float
    pelvis_rotation_amp: float
    trunk_lean: float
    hip_adduction: float
    hip_adduction_amp: float
    shoulder_flexion: float
    shoulder_amp: float
    elbow_flexion: float
    elbow_amp: float
    step_rise: float = 0.0
    timing_variation: float = 0.2
    even_progress: float = 0.0


# Cadences: walk about 111 steps/min and shuffle 96 (Winter 1991, 1990), jog about 169
# (Novacheck 1998), stairs 85-95 (McFadyen & Winter 1988). Stance fractions from the same.
FAMILIES: dict[str, GaitFamily] = {
    "shuffle": GaitFamily("shuffle", cycle_s=1.25, stance_fraction=0.66, pelvis_tilt=10.0,
                          pelvis_tilt_amp=1.5, pelvis_obliquity_amp=2.5,
                          pelvis_rotation_amp=3.0, trunk_lean=6.0, hip_adduction=3.0,
                          hip_adduction_amp=2.5, shoulder_flexion=2.0, shoulder_amp=6.0,
                          elbow_flexion=25.0, elbow_amp=4.0, even_progress=0.25),
    "walk": GaitFamily("walk", cycle_s=1.08, stance_fraction=0.61, pelvis_tilt=10.0,
                       pelvis_tilt_amp=2.0, pelvis_obliquity_amp=4.0,
                       pelvis_rotation_amp=5.0, trunk_lean=3.0, hip_adduction=3.0,
                       hip_adduction_amp=4.0, shoulder_flexion=-4.0, shoulder_amp=14.0,
                       elbow_flexion=20.0, elbow_amp=8.0, even_progress=0.5),
    "jog": GaitFamily("jog", cycle_s=0.71, stance_fraction=0.40, pelvis_tilt=14.0,
                      pelvis_tilt_amp=3.0, pelvis_obliquity_amp=6.0,
                      pelvis_rotation_amp=7.0, trunk_lean=8.0, hip_adduction=4.0,
                      hip_adduction_amp=5.0, shoulder_flexion=0.0, shoulder_amp=25.0,
                      elbow_flexion=80.0, elbow_amp=12.0, timing_variation=0.05,
                      even_progress=0.5),
    "upstairs": GaitFamily("upstairs", cycle_s=1.40, stance_fraction=0.64, pelvis_tilt=12.0,
                           pelvis_tilt_amp=3.0, pelvis_obliquity_amp=5.0,
                           pelvis_rotation_amp=4.0, trunk_lean=10.0, hip_adduction=3.0,
                           hip_adduction_amp=4.0, shoulder_flexion=-2.0, shoulder_amp=8.0,
                           elbow_flexion=20.0, elbow_amp=5.0, step_rise=0.17),
    "downstairs": GaitFamily("downstairs", cycle_s=1.30, stance_fraction=0.62,
                             pelvis_tilt=8.0, pelvis_tilt_amp=2.0,
                             pelvis_obliquity_amp=5.0, pelvis_rotation_amp=4.0,
                             trunk_lean=2.0, hip_adduction=3.0, hip_adduction_amp=4.0,
                             shoulder_flexion=0.0, shoulder_amp=8.0, elbow_flexion=20.0,
                             elbow_amp=5.0, step_rise=-0.17),
}


def fourier_curve(coefficients: ArrayLike, phase: ArrayLike) -> FloatArray:
    """Evaluate a Fourier series laid out as ``(a0, a1, b1, ..., aK, bK)``.

    Args:
        coefficients: the series coefficients [deg], shape (2K + 1,).
        phase: gait phase in cycles, any shape (periodic with period 1).

    Returns:
        The curve's values [deg], the shape of ``phase``.

    Raises:
        ValueError: if the coefficient vector does not have odd length.
    """
    c = np.asarray(coefficients, dtype=np.float64)
    if c.ndim != 1 or c.size % 2 != 1:
        raise ValueError(f"Fourier coefficients have shape {c.shape}, expected (2K + 1,)")
    phi = np.asarray(phase, dtype=np.float64)
    out = np.full(phi.shape, c[0])
    for k in range(1, (c.size - 1) // 2 + 1):
        arg = 2.0 * np.pi * k * phi
        out = out + c[2 * k - 1] * np.cos(arg) + c[2 * k] * np.sin(arg)
    return out
