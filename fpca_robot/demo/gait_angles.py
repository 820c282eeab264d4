"""Joint angles of one gait cycle of the built-in skeleton, from the normative curves.

:class:`GaitStyle` holds a clip's variation (cadence, stride, ranges, trunk lean, pelvis and
arm motion, step width, event timing); :func:`cycle_angles` builds the ZXY Euler angles of
every joint at given gait phases from :mod:`fpca_robot.demo.gait_norms`: hip, knee and ankle in
the sagittal plane, pelvic tilt, obliquity and rotation, hip ab/adduction, trunk lean and
counter-rotation with a level head, arm swing opposite to the legs; the right side is the
left side half a cycle later, mirrored. :func:`toe_angles` then keeps the toes flat on the
ground from heel-off to toe-off.

Sign conventions (Y up, X left, Z forward): hip and shoulder flexion and elbow flexion are
negative X rotations (the distal end moves forward), knee flexion a positive one, ankle
and toe dorsiflexion negative; left hip adduction is a negative Z rotation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fpca_robot.demo.gait_norms import FAMILIES, SAGITTAL_FOURIER, fourier_curve
from fpca_robot.demo.skeleton import builtin_skeleton

__all__ = ["GaitStyle", "cycle_angles", "toe_angles"]

FloatArray = NDArray[np.float64]

_SOFT_LIMIT_START, _SOFT_LIMIT = 80.0, 89.0  # [deg] knee and elbow flexion
_TOE_RELEASE = 0.12  # [cycles] after toe-off over which the toes return to neutral


@dataclass(frozen=True)
class GaitStyle:
    """Per-clip variation of a gait: factors (1 = nominal) and offsets [deg].

    Attributes:
        cadence: cycle rate factor (the cycle lasts ``cycle_s / cadence``).
        stride: hip range factor (about the curve's mean).
        knee: knee range factor (above its minimum).
        ankle: ankle angle factor.
        pelvis: pelvic tilt oscillation, obliquity and rotation factor.
        arm: arm and elbow swing factor.
        lean: trunk lean offset [deg].
        elbow: mean elbow flexion offset [deg].
        width: hip adduction offset [deg] (narrower steps when positive).
        head: head pitch offset [deg].
        timing: amplitude of the event time warp (see :meth:`phase`).
    """

    cadence: float = 1.0
    stride: float = 1.0
    knee: float = 1.0
    ankle: float = 1.0
    pelvis: float = 1.0
    arm: float = 1.0
    lean: float = 0.0
    elbow: float = 0.0
    width: float = 0.0
    head: float = 0.0
    timing: float = 0.0

    @classmethod
    def draw(cls, rng: np.random.Generator, variation: float, timing: float) -> GaitStyle:
        """Draw a style; ``variation`` scales every deviation from nominal (0 = none).

        ``timing`` is the family's largest time-warp amplitude.
        """
        u = rng.uniform(-1.0, 1.0, size=11) * variation
        return cls(cadence=1.0 + 0.06 * u[0], stride=1.0 + 0.10 * u[1],
                   knee=1.0 + 0.06 * u[2], ankle=1.0 + 0.15 * u[3], pelvis=1.0 + 0.25 * u[4],
                   arm=1.0 + 0.30 * u[5], lean=2.0 * u[6], elbow=6.0 * u[7],
                   width=1.0 * u[8], head=3.0 * u[9], timing=timing * u[10])

    def phase(self, n: int) -> FloatArray:
        """Gait phase of the left side at each of ``n`` frames of a cycle, shape (n,).

        A monotone time warp ``phi + timing sin(4 pi phi) / (4 pi)`` that keeps both heel
        strikes (phase 0 and 0.5) in place and shifts the events between them.
        """
        phi = np.arange(n, dtype=np.float64) / n
        return phi + self.timing * np.sin(4.0 * np.pi * phi) / (4.0 * np.pi)


def _below_right_angle(angle: FloatArray) -> FloatArray:
    """Softly limit a flexion angle [deg] below 89 deg (identity up to 80 deg).

    The middle angle of a ZXY Euler triple, the X (flexion) axis, lies in [-90, 90] deg; a
    knee or elbow bent further would be written to BVH as a flipped triple.
    """
    over = np.maximum(angle - _SOFT_LIMIT_START, 0.0)
    span = _SOFT_LIMIT - _SOFT_LIMIT_START
    return np.where(angle > _SOFT_LIMIT_START, _SOFT_LIMIT_START + span * np.tanh(over / span),
                    angle)


def _leg_and_arm(family: str, style: GaitStyle, phi: FloatArray) -> dict[str, FloatArray]:
    """Left-side joint angles at phase ``phi``: ``{role: (N, 3) [deg] as (z, x, y)}``."""
    fam = FAMILIES[family]
    curves = SAGITTAL_FOURIER[family]
    hip = fourier_curve(curves["hip"], phi)
    hip = curves["hip"][0] + style.stride * (hip - curves["hip"][0])
    knee = fourier_curve(curves["knee"], phi)
    knee_min = float(np.min(fourier_curve(curves["knee"], np.linspace(0, 1, 200))))
    knee = _below_right_angle(knee_min + style.knee * (knee - knee_min))
    ankle = style.ankle * fourier_curve(curves["ankle"], phi)
    adduction = (fam.hip_adduction + style.width
                 + fam.hip_adduction_amp * np.cos(2 * np.pi * (phi - 0.15)))
    arm_phase = np.cos(2 * np.pi * (phi - 0.5))  # the arm swings with the opposite leg
    shoulder = fam.shoulder_flexion + style.arm * fam.shoulder_amp * arm_phase
    elbow = _below_right_angle(fam.elbow_flexion + style.elbow
                               + style.arm * fam.elbow_amp * arm_phase)
    zero = np.zeros_like(phi)
    # Flexion moves a leg or arm segment forward: a negative X rotation, except the knee.
    return {
        "UpLeg": np.stack([-adduction, -hip, zero], axis=-1),
        "Leg": np.stack([zero, knee, zero], axis=-1),
        "Foot": np.stack([zero, -ankle, zero], axis=-1),
        "Shoulder": np.stack([zero, zero, zero], axis=-1),
        "Arm": np.stack([np.full_like(phi, 6.0), -shoulder, zero], axis=-1),
        "ForeArm": np.stack([zero, -elbow, zero], axis=-1),
    }


def cycle_angles(family: str, style: GaitStyle, phi: FloatArray) -> FloatArray:
    """ZXY Euler angles [deg] of every joint at left-foot phases ``phi``, shape (n, J, 3).

    ``phi`` covers one cycle with an even count n, its second half the first plus 0.5;
    the toes are left at 0.
    """
    fam = FAMILIES[family]
    names = builtin_skeleton().names
    n = phi.size
    angles = np.zeros((n, len(names), 3))
    pel = style.pelvis
    tilt_osc = pel * fam.pelvis_tilt_amp * np.cos(4 * np.pi * (phi - 0.45))
    tilt = fam.pelvis_tilt + tilt_osc
    obliquity = pel * fam.pelvis_obliquity_amp * np.cos(2 * np.pi * (phi - 0.12))
    rotation = -pel * fam.pelvis_rotation_amp * np.cos(2 * np.pi * phi)
    lean = fam.trunk_lean + style.lean
    spine_x = 0.5 * lean - fam.pelvis_tilt - 0.6 * tilt_osc
    chest_x = 0.5 * lean + 0.2 * tilt_osc
    neck_x = -0.3 * lean + np.zeros_like(phi)
    head_x = style.head - (tilt + spine_x + chest_x + neck_x)
    yaw = {"Spine": -0.8 * rotation, "Chest": -0.8 * rotation, "Neck": 0.3 * rotation}
    yaw["Head"] = -(rotation + yaw["Spine"] + yaw["Chest"] + yaw["Neck"])
    midline = {
        "Hips": (obliquity, tilt, rotation),
        "Spine": (-0.6 * obliquity, spine_x, yaw["Spine"]),
        "Chest": (-0.3 * obliquity, chest_x, yaw["Chest"]),
        "Neck": (-0.1 * obliquity, neck_x, yaw["Neck"]),
        "Head": (np.zeros_like(phi), head_x, yaw["Head"]),
    }
    for name, (z, x, y) in midline.items():
        angles[:, names.index(name)] = np.stack([z, x, y], axis=-1)
    left = _leg_and_arm(family, style, phi)
    half = n // 2
    for role, values in left.items():
        angles[:, names.index("Left" + role)] = values
        mirrored = np.roll(values, -half, axis=0) * np.array([-1.0, 1.0, -1.0])
        angles[:, names.index("Right" + role)] = mirrored
    return angles


def toe_angles(angles: FloatArray, glob_r: FloatArray, phases: FloatArray,
                stance: float) -> FloatArray:
    """Toe extension keeping the toes flat from heel-off to toe-off; angles updated."""
    names = builtin_skeleton().names
    out = angles.copy()
    for foot, side in enumerate(("Left", "Right")):
        foot_z = glob_r[:, names.index(side + "Foot"), :, 2]
        pitch = np.degrees(np.arcsin(np.clip(foot_z[:, 1], -1.0, 1.0)))  # toe up > 0
        phi = phases[:, foot]
        release = np.clip((phi - stance) / _TOE_RELEASE, 0.0, 1.0)
        window = np.where(phi < stance, 1.0, np.cos(0.5 * np.pi * release) ** 2)
        out[:, names.index(side + "Toe"), 1] = np.clip(pitch, -60.0, 0.0) * window
    return out
