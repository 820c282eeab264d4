"""Huge but finite BVH values: every command that reads a BVH refuses them in one line.

Offsets and channel values of 1e308 once reached the kinematics (numpy overflow warnings,
"SVD did not converge", a root error of "nan cm/m"). The reader now bounds them
(``MAX_OFFSET``, ``MAX_POSITION``, ``MAX_ROTATION_DEG``) and names the file, line, joint,
field, value and bound. Values inside the bounds, however large, must still end in a
result or one error line: no traceback, no numpy warning, no NaN in the output. Commands:
skeleton, cycles, fit, retarget, root and synth --from/--to (batch reads clips the same
way).
"""

from __future__ import annotations

import io
import re
import warnings
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest

from fpca_robot.cli import main
from fpca_robot.demo.family import generate_clip
from fpca_robot.motion.bvh import MAX_POSITION, MAX_ROTATION_DEG, format_bvh
from fpca_robot.motion.bvh_hierarchy import MAX_OFFSET

MODEL = Path(__file__).resolve().parents[1] / "model" / "data" / "motion_model_v1.npz"
CLIP = format_bvh(generate_clip("walk", seed=0, fps=30.0, n_cycles=2)).splitlines()
MOTION = CLIP.index("MOTION")


def _with(line: int, column: int, value: str) -> str:
    """The clip with the ``column``-th number of line ``line`` (0-based) replaced."""
    lines = list(CLIP)
    words = lines[line].split()
    first = 1 if words[0] == "OFFSET" else 0
    words[first + column] = value
    indent = lines[line][:len(lines[line]) - len(lines[line].lstrip())]
    lines[line] = indent + " ".join(words)
    return "\n".join(lines) + "\n"


def _first(prefix: str) -> int:
    return next(k for k, line in enumerate(CLIP) if line.strip().startswith(prefix))


FRAME = MOTION + 3 + 5  # line index of frame 5
# case -> (clip text, its line number, what the one error line must hold)
HUGE = {
    "root offset": (_with(_first("OFFSET"), 0, "1e308"), _first("OFFSET") + 1,
                    r"OFFSET X of Hips: 1e\+?308 is beyond \+-1e\+06; expected a bone offset"),
    "bone offset": (_with(_first("OFFSET") + 4, 1, "-1e300"), _first("OFFSET") + 5,
                    r"OFFSET Y of Spine: -1e\+?300 is beyond \+-1e\+06"),
    "end site offset": (_with(_first("End Site") + 2, 2, "1e308"), _first("End Site") + 3,
                        r"OFFSET Z of End Site of \w+: 1e\+?308 is beyond"),
    "position channel": (_with(FRAME, 1, "1e308"), FRAME + 1,
                         r"frame 5, joint 'Hips', channel Yposition: 1e\+308 is beyond "
                         r"\+-1e\+07; expected a position"),
    "rotation channel": (_with(FRAME, 7, "-1e308"), FRAME + 1,
                         r"frame 5, joint 'Spine', channel Xrotation: -1e\+308 is beyond "
                         r"\+-1e\+06; expected an angle in degrees"),
}
LARGE = {  # inside the bounds
    "offset at the bound": _with(_first("OFFSET") + 4, 1, f"{MAX_OFFSET:g}"),
    "position at the bound": _with(FRAME, 0, f"{MAX_POSITION:g}"),
    "rotation at the bound": _with(FRAME, 7, f"{MAX_ROTATION_DEG:g}"),
}


def _commands(clip: Path, out: Path) -> dict[str, list[str]]:
    return {
        "skeleton": ["skeleton", str(clip)],
        "cycles": ["cycles", str(clip), "-o", str(out / "cycles")],
        "fit": ["fit", str(clip), str(clip), "-o", str(out / "model.npz")],
        "retarget": ["retarget", str(clip), "--robot", "op3", "-o", str(out / "t.npz")],
        "root": ["root", str(clip)],
        "synth": ["synth", str(MODEL), "--from", str(clip), "--to", str(clip), "-o",
                  str(out / "s.bvh")],
    }


COMMANDS = sorted(_commands(Path("x"), Path("y")))


def _run(argv: list[str]) -> tuple[int, str, str]:
    """Run one command; any warning (numpy overflow, invalid value) fails the test."""
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err), warnings.catch_warnings():
        warnings.simplefilter("error")
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("case", sorted(HUGE))
def test_huge_values_are_refused_naming_file_joint_field_value(case: str, command: str,
                                                               tmp_path: Path) -> None:
    text, line, pattern = HUGE[case]
    clip = tmp_path / "clip.bvh"
    clip.write_text(text)
    code, out, err = _run(_commands(clip, tmp_path)[command])
    errors = [line for line in err.splitlines() if ": error: " in line]
    assert code == 2 and len(errors) == 1 and "Traceback" not in err, err
    # "FILE:LINE: ..." or, for fit's summary of its clips, "clip.bvh: line LINE: ..."
    where = rf"(error: {re.escape(str(clip))}:{line}: |clip\.bvh: line {line}: )"
    assert re.search(where + pattern, errors[0]), errors[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.bvh"]


@pytest.mark.parametrize("command", ["root", "skeleton", "retarget"])
@pytest.mark.parametrize("case", sorted(LARGE))
def test_large_values_inside_the_bounds_end_cleanly(case: str, command: str,
                                                    tmp_path: Path) -> None:
    clip = tmp_path / "clip.bvh"
    clip.write_text(LARGE[case])
    code, out, err = _run(_commands(clip, tmp_path)[command])
    errors = [line for line in err.splitlines() if ": error: " in line]
    assert "Traceback" not in err and code in (0, 2), err
    assert len(errors) == (1 if code == 2 else 0), err
    assert not re.search(r"\bnan\b", out + err, re.IGNORECASE), out + err
