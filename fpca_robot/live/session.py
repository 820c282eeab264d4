"""A live session on a bus: the streamer's safe start, guard and stop around a LiveSynth.

:func:`run_live` streams :meth:`LiveSynth.goal` through
:meth:`hw.streamer.Streamer.run_source` (absolute deadlines, the safety guard on every
goal, the safe start from the present pose and the safe stop on Ctrl-C, SIGTERM and
faults); a ``stop`` command or the end of ``duration`` ramps to a hold. Commands from a
file are prepared (their limit QP solved) before the stream starts; lines from a text
stream (standard input) are parsed and prepared on a reader thread, so the control loop
only starts blends. A bad line is refused with a message and the robot goes on.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Iterable
from typing import Any, TextIO

from fpca_robot.live.commands import Command, CommandError, parse_command
from fpca_robot.live.synth import LiveSynth
from hw.stream_types import StopReason

__all__ = ["prepare_commands", "read_stream", "run_live"]


def prepare_commands(synth: LiveSynth, commands: Iterable[Command], source: str = "file",
                     say: Callable[[str], None] | None = None) -> int:
    """Prepare and queue commands; refused ones are recorded and said. Returns the refused."""
    refused = 0
    for cmd in commands:
        try:
            synth.schedule(synth.prepare(cmd, source))
        except CommandError as exc:
            refused += 1
            synth.refuse(cmd, cmd.text, str(exc), source)
            if say is not None:
                say(f"refused: {exc}; the robot goes on")
    return refused


def read_stream(synth: LiveSynth, stream: TextIO, source: str = "stdin",
                say: Callable[[str], None] | None = None) -> threading.Thread:
    """Start a daemon thread that reads commands from ``stream`` until its end."""

    def reader() -> None:
        for i, line in enumerate(stream, start=1):
            where = f"{source} line {i}"
            try:
                cmd = parse_command(line, where, time_optional=True)
                if cmd is None:
                    continue
                synth.schedule(synth.prepare(cmd, source))
                if say is not None:
                    say(f"accepted: {cmd.text}")
            except CommandError as exc:
                synth.refuse(None, line.strip(), str(exc), source)
                if say is not None:
                    say(f"refused: {exc}; the robot goes on")

    thread = threading.Thread(target=reader, name=f"live-{source}", daemon=True)
    thread.start()
    return thread


def run_live(streamer: Any, synth: LiveSynth, duration: float | None = None
             ) -> dict[str, Any]:
    """Stream the live goals until ``duration`` [s] of walking, a stop or a fault.

    Args:
        streamer: a :class:`hw.streamer.Streamer` over the model's joints (in its order).
        synth: the goal source; its ``on_stop`` is set to stop the streamer.
        duration: walk time [s] after the safe start; ``None``: until a stop.

    Returns:
        The streamer's statistics with the synthesis figures
        (:meth:`LiveSynth.stats`) merged in; ``stopped_reason`` is ``duration``,
        ``stop_command`` or what the streamer reports.
    """
    end = math.inf if duration is None else float(duration)
    synth.on_stop = lambda: streamer.request_stop(StopReason.STOP_COMMAND)

    def source(u: float) -> Any:
        if u >= end and not synth.stopped:
            synth.stopped = True
            streamer.request_stop(StopReason.DURATION)
        return synth.goal(u)

    stats = streamer.run_source(synth.first_goal(), source, math.inf)
    report: dict[str, Any] = stats.to_dict()
    report.update(synth.stats())
    return report
