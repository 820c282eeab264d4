"""Check values of the validation test cases (standing and the deliberately bad ones).

Run from the repository: ``python benchmarks/validate_cases.py``. Builds the trajectories
of ``tests/validation_cases.py`` (standing 2 s; head past its limit; a one-sample head jump;
the root path 3 cm into the floor; legs crossed by the hips; a forward lean that tips the
robot), validates each on configs/op3.toml and prints one row per check, plus the physics
speed of each playback. With trajectory files as arguments
(``python benchmarks/validate_cases.py /tmp/va/walk_000.npz ...``) it validates those
instead, one column per file, and adds the joint-damping share of the peak torque and the
root wrench the stance feet could not supply.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import validation_cases as cases  # noqa: E402

from fpca_robot.robot.config import load_robot  # noqa: E402
from fpca_robot.robot.trajectory import Trajectory, load_trajectory  # noqa: E402
from fpca_robot.validation.validate import validate_trajectory  # noqa: E402


def main(files: list[str]) -> None:
    robot = load_robot("op3")
    reports = {}
    if files:
        for f in files:
            report = validate_trajectory(robot, load_trajectory(f), where=f)
            reports[Path(f).stem] = report.to_json()
    else:
        for name, build in cases.BUILDERS.items():
            case = build(robot)
            traj = Trajectory(case["t"], case["q"], tuple(case["joint_names"]),
                              float(case["fps"]), case.get("root_pos"),
                              case.get("root_quat"))
            reports[name] = validate_trajectory(robot, traj, where=name).to_json()
    names = list(reports)
    print(f"{'check':<22}" + "".join(f"{n:>15}" for n in names))
    for i, check in enumerate(reports[names[0]]["checks"]):
        row = f"{check['name']:<22}"
        for n in names:
            c = reports[n]["checks"][i]
            mark = "" if c["passed"] else ("!" if c["hard"] else "~")
            row += f"{c['value']:>14.4g}{mark or ' '}"
        print(row + f"   {check['op']} {check['threshold']:.4g} {check['unit']}")
    print("(! hard check failed, ~ soft check failed)")
    for n in names:
        torque = next(c for c in reports[n]["checks"] if c["name"] == "joint_torque")
        wrench = reports[n]["unsupported_root_wrench"]
        print(f"{n}: {torque['detail']}; unsupported root wrench {wrench['max_force_n']:.1f} N, "
              f"{wrench['max_moment_nm']:.2f} N m")
    for n in names:
        p = reports[n]["physics"]
        print(f"{n}: physics {p['sim_time_s']:.2f} s in {p['wall_time_s']:.3f} s = "
              f"{p['realtime_factor']:.0f}x real time; fell_at_s {reports[n]['fell_at_s']}; "
              f"hard failures {reports[n]['hard_failures']}")


if __name__ == "__main__":
    main(sys.argv[1:])
