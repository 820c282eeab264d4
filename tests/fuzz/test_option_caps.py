"""Numbers on the command line that would exhaust memory or time are refused up front."""

from __future__ import annotations

import io
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest
from tests_fuzz_models_seed import model_file

from fpca_robot.cli import build_parser, main
from fpca_robot.errors import SynthesisError
from fpca_robot.model.synthesis import MAX_FRAMES, _check_frames


@pytest.mark.parametrize("fps", ["1e9", "0", "nan"])
def test_absurd_video_rates_are_refused(fps: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["render", "t.npz", "-o", "x.mp4", "--fps", fps])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "--fps" in err and "Traceback" not in err


def test_the_frame_cap() -> None:
    _check_frames(MAX_FRAMES)
    with pytest.raises(SynthesisError, match="at most 1000000"):
        _check_frames(MAX_FRAMES + 1)


@pytest.mark.parametrize("extra", [["--duration", "1e9"], ["--fps", "1e9"],
                                   ["--cycles", "100000000"]])
def test_synth_of_a_billion_frames_is_one_line(extra: list[str], tmp_path: Path) -> None:
    model = model_file(tmp_path)
    out = tmp_path / "x.bvh"
    err = io.StringIO()
    with redirect_stdout(io.StringIO()), redirect_stderr(err):
        code = main(["synth", str(model), "--coef", "0.5", *extra, "-o", str(out)])
    lines = [line for line in err.getvalue().splitlines() if ": error: " in line]
    assert code == 2 and len(lines) == 1 and "frames asked" in lines[0], err.getvalue()
    assert not out.exists()
