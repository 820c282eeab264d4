"""Live commands: one per line, ``T_S KEY=VALUE ...``.

``T_S`` is the time [s] since the walk began (the end of the safe start) at which the
command takes effect; keys:

- ``coef=a1,a2,...``: raw coefficients (as ``synth --coef``; missing ones are 0);
- ``clip=NAME``: a training clip's coefficients;
- ``cadence=F``: the gait's pace, a factor on the phase rate in
  [:data:`CADENCE_MIN`, :data:`CADENCE_MAX`] (1: the model's cycle);
- ``stop``: stop safely (ramp to a hold).

Blank lines and ``#`` comments are ignored. From standard input ``T_S`` may be left out
(the command applies at once). A bad line raises :class:`CommandError` naming the source,
the line and what was expected; the session refuses it and goes on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from fpca_robot.errors import FpcaRobotError

__all__ = ["CADENCE_MAX", "CADENCE_MIN", "Command", "CommandError", "parse_command",
           "read_commands"]

CADENCE_MIN = 0.7
"""Slowest cadence: 0.7 x the model's phase rate."""
CADENCE_MAX = 1.4
"""Fastest cadence: 1.4 x the model's phase rate (two cadences are at most 2x apart, which
bounds the joint speed through a cadence blend: see :mod:`fpca_robot.live.synth`)."""


class CommandError(FpcaRobotError, ValueError):
    """A live command that cannot be understood or applied."""


@dataclass(frozen=True)
class Command:
    """One parsed command.

    Attributes:
        t_s: when it applies [s] since the walk began (``None``: at once).
        kind: ``"coef"``, ``"clip"``, ``"cadence"`` or ``"stop"``.
        coef: the raw coefficients (``"coef"``), else empty.
        clip: the clip name (``"clip"``), else ``""``.
        text: the line as given.
        cadence: the phase-rate factor (``"cadence"``), else 1.
    """

    t_s: float | None
    kind: str
    coef: tuple[float, ...] = ()
    clip: str = ""
    text: str = ""
    cadence: float = 1.0


def _number(token: str, what: str, where: str) -> float:
    try:
        value = float(token)
    except ValueError:
        raise CommandError(f"{where}: {what} {token!r} is not a number") from None
    if not math.isfinite(value):
        raise CommandError(f"{where}: {what} {token!r} is not finite")
    return value


def parse_command(line: str, where: str = "command", *,
                  time_optional: bool = False) -> Command | None:
    """Parse one line; ``None`` for a blank or comment line.

    Args:
        line: the text.
        where: the source and line for messages (e.g. ``"cmds.txt line 3"``).
        time_optional: the leading ``T_S`` may be left out (standard input).

    Raises:
        CommandError: a bad time, an unknown key, a malformed value, no action or two.
    """
    text = line.split("#", 1)[0].strip()
    if not text:
        return None
    tokens = text.split()
    t_s: float | None = None
    first = tokens[0]
    if "=" not in first and first.lower() != "stop":
        t_s = _number(first, "time", where)
        if t_s < 0:
            raise CommandError(f"{where}: time {first} s is negative; expected T_S >= 0")
        tokens = tokens[1:]
    elif not time_optional:
        raise CommandError(f"{where}: {line.strip()!r} does not start with a time; expected "
                           "'T_S coef=a1,a2,...', 'T_S clip=NAME', 'T_S cadence=F' or "
                           "'T_S stop'")
    actions: list[Command] = []
    for tok in tokens:
        key, eq, value = tok.partition("=")
        key = key.lower()
        if key == "stop" and not eq:
            actions.append(Command(t_s, "stop", text=text))
        elif key == "coef" and eq:
            parts = [p for p in value.split(",") if p.strip()]
            if not parts:
                raise CommandError(f"{where}: coef= has no values; expected coef=a1,a2,...")
            coef = tuple(_number(p, "coefficient", where) for p in parts)
            actions.append(Command(t_s, "coef", coef=coef, text=text))
        elif key == "clip" and eq and value:
            actions.append(Command(t_s, "clip", clip=value, text=text))
        elif key == "cadence" and eq:
            pace = _number(value, "cadence", where)
            if not CADENCE_MIN <= pace <= CADENCE_MAX:
                raise CommandError(f"{where}: cadence {value} is outside [{CADENCE_MIN}, "
                                   f"{CADENCE_MAX}] (a factor on the model's phase rate)")
            actions.append(Command(t_s, "cadence", text=text, cadence=pace))
        else:
            raise CommandError(f"{where}: {tok!r} is not a command; expected coef=a1,a2,..., "
                               "clip=NAME, cadence=F or stop")
    if len(actions) != 1:
        raise CommandError(f"{where}: {len(actions)} actions in {text!r}; expected exactly one "
                           "of coef=..., clip=NAME, cadence=F, stop")
    return actions[0]


def read_commands(path: str | Path, errors: list[tuple[str, str]] | None = None
                  ) -> list[Command]:
    """Every command of a file, in time order (stable for equal times).

    Args:
        path: the command file.
        errors: when given, a bad line is appended to it as ``(line text, message)``
            instead of raising (a session refuses it and goes on).

    Raises:
        CommandError: an unreadable file, or a bad line (naming the file and line) when
            ``errors`` is ``None``.
    """
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise CommandError(f"{path}: cannot read the commands: {exc}") from None
    out = []
    for i, line in enumerate(lines, start=1):
        try:
            cmd = parse_command(line, f"{path} line {i}")
        except CommandError as exc:
            if errors is None:
                raise
            errors.append((line.strip(), str(exc)))
            continue
        if cmd is not None:
            out.append(cmd)
    return sorted(out, key=lambda c: c.t_s if c.t_s is not None else 0.0)
