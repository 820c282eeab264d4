"""The validation report: every check of a trajectory, typed, with its JSON form.

:func:`~fpca_robot.validation.validate.validate_trajectory` returns a
:class:`ValidationReport`; :meth:`ValidationReport.to_json` gives the stable keys that
``validate --json`` writes (documented in the README) and :func:`format_report` the table
the command prints.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from types import MappingProxyType
from typing import Any

from fpca_robot.errors import FpcaRobotError
from sim.checks import CheckResult

__all__ = ["Thresholds", "ValidationReport", "format_report"]


@dataclass(frozen=True)
class Thresholds:
    """Thresholds of the checks that the config does not set.

    Attributes:
        penetration_mm: floor penetration tolerated [mm].
        self_collision_mm: interpenetration of robot geoms tolerated [mm].
        skating_mm: horizontal slip of a stance foot per step [mm].
        zmp_fraction: fraction of supported frames whose ZMP must be inside the support.
        zmp_outside_mm: worst ZMP distance outside the support polygon [mm].
        tracking_rmse_rad: physics tracking RMSE [rad].
        tilt_warn_deg: torso tilt that draws a warning [deg].
        fall_tilt_deg: torso tilt that counts as a fall [deg].
        fall_height_fraction: pelvis height, as a fraction of standing, that is a fall.
    """

    penetration_mm: float = 5.0
    self_collision_mm: float = 1.0
    skating_mm: float = 10.0
    zmp_fraction: float = 0.95
    zmp_outside_mm: float = 20.0
    tracking_rmse_rad: float = 0.1
    tilt_warn_deg: float = 20.0
    fall_tilt_deg: float = 45.0
    fall_height_fraction: float = 0.5



def _frozen(mapping: Mapping[str, Any] | None) -> Mapping[str, Any] | None:
    return None if mapping is None else MappingProxyType(dict(mapping))


@dataclass(frozen=True)
class ValidationReport:
    """Every check of one trajectory on one robot.

    Attributes:
        robot: the robot's name.
        trajectory: how the trajectory is named (its file).
        frames: samples of the trajectory.
        fps: its sample rate [1/s].
        duration_s: its duration [s].
        root_source: ``"trajectory"`` (its own root path) or ``"floor-fit"``.
        checks: the checks in the order they ran.
        thresholds: the thresholds not given by the config.
        peak_torque_nm: largest inverse-dynamics torque per joint [N m].
        stall_torque_nm: stall torque per joint [N m].
        unsupported_force_n: largest root force the stance soles could not supply [N].
        unsupported_moment_nm: largest root moment they could not supply [N m].
        physics: physics-playback figures (``upright_s``, ``steps``, ``distance_m``...),
            ``None`` without physics.
        perturbation: the perturbed-model playbacks (``validate --perturb``), or ``None``.
        terrain: the terrain validated on (``validate --terrain``: ``mode``, ``kind``
            ``"flat"`` or ``"stairs"``, ``rises_m``, ``runs_m``...), or ``None``.
    """

    robot: str
    trajectory: str
    frames: int
    fps: float
    duration_s: float
    root_source: str
    checks: tuple[CheckResult, ...]
    thresholds: Thresholds = field(default_factory=Thresholds)
    peak_torque_nm: Mapping[str, float] = field(default_factory=dict)
    stall_torque_nm: Mapping[str, float] = field(default_factory=dict)
    unsupported_force_n: float = 0.0
    unsupported_moment_nm: float = 0.0
    physics: Mapping[str, Any] | None = None
    perturbation: Mapping[str, Any] | None = None
    terrain: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "checks", tuple(self.checks))
        object.__setattr__(self, "peak_torque_nm", _frozen(self.peak_torque_nm))
        object.__setattr__(self, "stall_torque_nm", _frozen(self.stall_torque_nm))
        object.__setattr__(self, "physics", _frozen(self.physics))
        object.__setattr__(self, "perturbation", _frozen(self.perturbation))
        object.__setattr__(self, "terrain", _frozen(self.terrain))

    @property
    def passed(self) -> bool:
        """Whether every hard check passed."""
        return not self.hard_failures

    @property
    def hard_failures(self) -> list[str]:
        """Names of the hard checks that failed."""
        return [c.name for c in self.checks if c.hard and not c.passed]

    @property
    def warnings(self) -> list[str]:
        """Names of the soft checks that failed."""
        return [c.name for c in self.checks if not c.hard and not c.passed]

    @property
    def fell_at_s(self) -> float | None:
        """When the robot fell in physics [s]; ``None`` if it stayed up or without physics."""
        if self.physics is None:
            return None
        value = self.physics.get("fell_at_s")
        return None if value is None else float(value)

    def check(self, name: str) -> CheckResult:
        """The check called ``name``.

        Raises:
            FpcaRobotError: no such check in the report (the message lists those there).
        """
        for c in self.checks:
            if c.name == name:
                return c
        raise FpcaRobotError(f"no check {name!r} in the report; it has "
                             f"{', '.join(c.name for c in self.checks)}")

    def with_perturbation(self, perturbation: Mapping[str, Any]) -> ValidationReport:
        """The report with the perturbed-model playbacks added."""
        return replace(self, perturbation=perturbation)

    def to_json(self) -> dict[str, Any]:
        """The JSON form (``validate --json``): stable keys, documented in the README."""
        out: dict[str, Any] = {
            "robot": self.robot,
            "trajectory": self.trajectory,
            "frames": self.frames,
            "fps": self.fps,
            "duration_s": self.duration_s,
            "root_source": self.root_source,
            "checks": [c.as_dict() for c in self.checks],
            "passed": self.passed,
            "hard_failures": self.hard_failures,
            "warnings": self.warnings,
            "fell_at_s": self.fell_at_s,
            "physics": None if self.physics is None else dict(self.physics),
            "peak_torque_nm": dict(self.peak_torque_nm),
            "stall_torque_nm": dict(self.stall_torque_nm),
            "unsupported_root_wrench": {"max_force_n": self.unsupported_force_n,
                                        "max_moment_nm": self.unsupported_moment_nm},
            "thresholds": asdict(self.thresholds),
        }
        if self.perturbation is not None:
            out["perturbation"] = dict(self.perturbation)
        if self.terrain is not None:
            out["terrain"] = dict(self.terrain)
        return out


def _num(x: float) -> str:
    if not math.isfinite(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.4g}"


def format_report(report: ValidationReport) -> str:
    """A readable table of a report."""
    lines = [f"{report.trajectory} on {report.robot}: {report.frames} frames at "
             f"{report.fps:g} fps ({report.duration_s:.2f} s), root path: "
             f"{report.root_source}", ""]
    head = f"{'check':<22}{'value':>11} {'':<2}{'threshold':>10} {'unit':<9}{'kind':<6}result"
    lines += [head, "-" * len(head)]
    for c in report.checks:
        verdict = "ok" if c.passed else ("FAIL" if c.hard else "warn")
        lines.append(f"{c.name:<22}{_num(c.value):>11} {c.op:<2}"
                     f"{_num(c.threshold):>10} {c.unit:<9}"
                     f"{'hard' if c.hard else 'soft':<6}{verdict}")
        if c.detail and (not c.passed or c.name in ("joint_torque", "physics_upright")):
            lines.append(f"{'':<4}{c.detail}")
    lines.append("")
    ter = report.terrain
    if ter is not None and ter.get("kind") == "stairs":
        rises = ", ".join(f"{1000 * r:+.0f}" for r in ter["rises_m"])
        runs = ", ".join(f"{1000 * r:.0f}" for r in ter["runs_m"])
        lines.append(f"terrain: stairs from the footfalls, {ter['treads']} treads, rises "
                     f"[{rises}] mm, runs [{runs}] mm")
    elif ter is not None:
        lines.append(f"terrain: flat ({ter['mode']}{': ' + ter['note'] if ter['note'] else ''})")
    phys = report.physics
    if phys is not None:
        lines.append(f"physics: {phys['sim_time_s']:.2f} s simulated in "
                     f"{phys['wall_time_s']:.2f} s ({phys['realtime_factor']:.0f}x real time)")
        if "steps" in phys:
            lines.append(f"  {'stabilizer on' if phys['stabilizer'] else 'open loop'}: "
                         f"upright {phys['upright_s']:.2f} of {phys['duration_s']:.2f} s "
                         f"({phys['cycles']} cycle(s) and a {phys['hold_s']:g} s hold), "
                         f"{phys['steps']} steps, {phys['distance_m']:.3f} of "
                         f"{phys['planned_distance_m']:.3f} m planned")
        stairs = phys.get("stairs")
        if stairs:
            lines.append(f"  stairs: {stairs['steps_climbed']} of {stairs['planned_steps']} "
                         f"steps climbed (tread {stairs['start_tread']} to "
                         f"{stairs['last_tread']})")
    pert = report.perturbation
    if pert:
        lines.append(f"perturbed models: {100 * pert['upright_fraction']:.0f} % of "
                     f"{pert['n']} stay up (seed {pert['seed']})")
    verdict = "PASSED" if report.passed else f"FAILED ({', '.join(report.hard_failures)})"
    warn = f"; warnings: {', '.join(report.warnings)}" if report.warnings else ""
    lines.append(f"result: {verdict}{warn}")
    return "\n".join(lines)
