"""``fpca-robot demo`` from the command line: summary, JSON, bad input, Ctrl-C."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_pipeline import assert_no_partial_files, check_file

from fpca_robot.cli import build_parser, main


def test_demo_is_the_first_command_the_help_lists(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    commands = [line.split()[0] for line in text.split("positional arguments:")[1]
                .split("options:")[0].splitlines() if line[:4] == "    " and line[4] != " "]
    assert commands[0] == "demo"
    choices = build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    assert set(commands) == set(choices) and "plot" in commands


def test_help_teaches(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        main(["demo", "--help"])
    assert done.value.code == 0
    text = capsys.readouterr().out
    for word in ("report.json", "stats.json", "--no-video", "examples:", "130"):
        assert word in text


def test_json_summary_lists_valid_files(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    code = main(["demo", "-o", str(out), "--no-video", "--stream-clock", "emulated",
                 "--seed", "1", "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    summary = json.loads(captured.out)
    assert summary["data"]["seed"] == 1
    assert summary["stream"]["target"] == "twin"
    assert summary["stream"]["clock"] == "emulated"
    for rel in summary["files"].values():
        check_file(out, rel)
    assert_no_partial_files(out)
    assert "steps" in captured.err  # the progress bar went to standard error


def test_text_summary_says_what_was_made_and_checked(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]
                                                     ) -> None:
    out = tmp_path / "out"
    assert main(["demo", "-o", str(out), "--no-video", "--no-stream"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("fpca-robot demo: finished in")
    assert f"files in {out}/" in text
    for word in ("eigen-motions", "walk_to_jog", "stair_step", "validation", "passed:",
                 "not run     stream: --no-stream given", "model.npz", "report.json"):
        assert word in text
    assert not (out / "stats.json").exists()


def test_bad_input_exits_2_without_output(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "taken"
    target.write_text("not a folder")
    assert main(["demo", "-o", str(target)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a folder" in err and "Traceback" not in err
    with pytest.raises(SystemExit) as done:
        main(["demo", "--seed", "-3"])
    assert done.value.code == 2
    assert main(["demo", "-o", str(tmp_path / "o"), "--robot", str(tmp_path / "no.toml")]) == 2
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_sigint_during_streaming_exits_130_and_leaves_complete_files(tmp_path: Path) -> None:
    """A real Ctrl-C (SIGINT) to a demo streaming on the wall clock."""
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "fpca_robot", "demo", "-o", str(out),
                             "--no-video"], stderr=subprocess.PIPE, stdout=subprocess.PIPE,
                            env=env)
    assert proc.stderr is not None
    seen = b""
    deadline = time.monotonic() + 120
    os.set_blocking(proc.stderr.fileno(), False)
    streaming = re.compile(rb"streaming to the servo twin[^\r\n]*, ([0-9]+)/[0-9]+")
    while not any(int(k) >= 60 for k in streaming.findall(seen)):
        # until the first trajectory has streamed some cycles (the display redraws twice a
        # second): a Ctrl-C well inside the stream, however long the set-up took
        assert time.monotonic() < deadline and proc.poll() is None, seen.decode()[-2000:]
        seen += proc.stderr.read() or b""
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    try:
        rest_out, rest_err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    err = (seen + (rest_err or b"")).decode()
    assert proc.returncode == 130, err[-2000:]
    assert "interrupted during 'stream'" in err
    assert "torque on (holding)" in err
    assert "Traceback" not in err
    assert rest_out == b""  # no summary: the run did not finish
    assert_no_partial_files(out)
    stats = json.loads((out / "stats.json").read_text())
    assert stats["interrupted"] is True and stats["clock"] == "wall"
    rep = stats["trajectories"]["walk_to_jog"]
    assert rep["stopped_reason"] == "interrupted"
    assert rep["servos_after"]["torque_on"] == 20
    assert not (out / "summary.json").exists()
    for path in out.iterdir():
        check_file(out, path.name)
