"""``fpca-robot demo``: the whole pipeline on the built-in gait data, files in ``out/``."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import FrameType
from typing import Any

from fpca_robot.cli.common import int_at_least
from hw.stream_types import StopReason

__all__ = ["format_summary", "register", "run_demo_command"]

_INTERRUPTIONS = tuple(r.value for r in StopReason if r.interruption)

_EPILOG = """\
steps: generate the built-in gait family (shuffle, walk, jog, upstairs, downstairs) ->
fit the FPCA model -> draw its figures -> synthesize a walk-to-jog transition and a stair
step by key pose -> retarget both to the robot (slowed where the velocity and torque
limits need it) -> validate them in MuJoCo -> render videos -> stream them at 125 Hz
through the real dynamixel_sdk into the servo twin (emulated servos moving the simulated
robot).

files in the output folder:
  model.npz                          the motion model ('fpca-robot info model.npz')
  spectrum.png, eigenfunctions.png, coefficient_plane.png   its figures
  walk_to_jog.bvh, stair_step.bvh, walk.bvh   the synthesized human motions
  walk_to_jog.npz, stair_step.npz, walk.npz   the robot trajectories (t, q, joint_names,
                                     root; the balanced walk's goal_offset)
  report.json                        validation: robot, passed, trajectories {name: the
                                     'validate --json' report}
  walk_to_jog.mp4, stair_step.mp4    kinematic replays (where offscreen rendering works)
  stats.json                         streaming: target, clock, rate_hz, robot,
                                     interrupted, trajectories {name: the 'play
                                     --stats-json' keys, servos_after, twin}
  summary.json                       what --json prints, written last when every step
                                     ran (keys: out_dir, files, steps, skipped,
                                     wall_time_s, data, model, synthesis, retarget,
                                     validation, stream)

The synthesized walk is retargeted with balance (--balance), validated with the
stabilizer and streamed on the free robot (no stand) with the stabilizer reading the
emulated IMU (OpenCR, ID 200) over the bus, always on the emulated clock (lockstep).
The walk-to-jog is not balanced: the jog has flight phases, which a quasi-static walk on
flat feet cannot have; a single key-pose stair step is not re-planned. A trajectory that
validation says would fall is streamed with the twin's torso on a stand.

examples:
  fpca-robot demo                    everything, into out/
  fpca-robot demo -o /tmp/demo --seed 3 --no-video
  fpca-robot demo --no-stream --json

Ctrl-C stops safely at any time: during streaming the servos ramp to a hold; every file
in the output folder is complete (each is written to a temporary name and renamed).
Exit status: 0 every step ran (the checks' verdicts and how each stream ended are in the
summary, report.json and stats.json), 2 bad input, 130 interrupted.
"""


def register(subparsers: Any) -> None:
    """Add the ``demo`` subcommand."""
    parser = subparsers.add_parser(
        "demo", help="run the whole pipeline on built-in data (files in out/)",
        description="The main job on built-in data: gait family -> FPCA model -> "
        "synthesized walk-to-jog and stair step -> retargeted to the OP3 -> validated in "
        "MuJoCo -> streamed at 125 Hz over an emulated Dynamixel bus into the servo twin.",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-o", "--output", default="out", metavar="DIR",
                        help="output folder (default: out)")
    parser.add_argument("--seed", type=int_at_least(0, "seed (an integer >= 0)"), default=0,
                        metavar="N",
                        help="seed of the built-in data's per-clip variation (default 0)")
    parser.add_argument("--robot", default="op3", metavar="CONFIG",
                        help="robot TOML or name (default op3)")
    parser.add_argument("--no-video", action="store_true", help="skip the videos")
    parser.add_argument("--no-stream", action="store_true", help="skip the streaming")
    parser.add_argument("--stream-clock", choices=("wall", "emulated"), default="wall",
                        help="wall: real time at the bus rate (default); emulated: the "
                        "bus and the physics on the emulated clock, as fast as possible")
    parser.add_argument("--json", action="store_true",
                        help="print the summary as JSON (the content of summary.json)")
    parser.set_defaults(func=run_demo_command)


@contextmanager
def _sigterm_interrupts() -> Iterator[None]:
    """SIGTERM raises KeyboardInterrupt outside streaming (the streamer has its own)."""
    def handler(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt("terminated")

    try:
        old = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


class _Progress:
    """tqdm over the steps (to stderr), with a postfix inside long steps."""

    def __init__(self, n_steps: int):
        from tqdm import tqdm

        self.bar = tqdm(total=n_steps, unit="step", file=sys.stderr, desc="demo",
                        bar_format="{desc}{n_fmt}/{total_fmt} steps |{bar}| "
                        "{elapsed} {postfix}", dynamic_ncols=True)
        self._last = ""
        self._shown = 0.0

    def started(self, step: Any) -> None:
        self.bar.set_description(step.label)
        self.bar.set_postfix_str("", refresh=True)

    def finished(self, step: Any, seconds: float) -> None:
        self.bar.set_postfix_str(f"{step.name} {seconds:.1f} s", refresh=False)
        self.bar.update(1)

    def tick(self, step: str, done: int, total: int) -> None:
        """Show ``done/total`` inside a step, redrawn at most twice a second (and at the end)."""
        text = f"{done}/{total}"
        if text != self._last:
            self._last = text
            now = time.monotonic()
            redraw = done == total or now - self._shown >= 0.5
            if redraw:
                self._shown = now
            self.bar.set_postfix_str(text, refresh=redraw)

    def close(self) -> None:
        self.bar.close()


@contextmanager
def _log_lines(command: str) -> Iterator[None]:
    """Warnings of the libraries (a late streaming cycle) as lines above the progress bar."""
    import logging

    from tqdm import tqdm

    class Handler(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            tqdm.write(f"fpca-robot {command}: {record.levelname.lower()}: "
                       f"{record.getMessage()}", file=sys.stderr)

    handler = Handler(logging.WARNING)
    root = logging.getLogger()
    root.addHandler(handler)
    try:
        yield
    finally:
        root.removeHandler(handler)


def _checks(validation: dict[str, Any]) -> list[str]:
    lines = []
    for name, v in validation.items():
        verdict = "PASSED" if v["passed"] else f"FAILED ({', '.join(v['hard_failures'])})"
        warn = f"; warnings: {', '.join(v['warnings'])}" if v["warnings"] else ""
        lines.append(f"    {name}: {verdict}{warn}")
        lines.append(f"      passed: {', '.join(v['checks_passed']) or '-'}")
    return lines


def format_summary(s: dict[str, Any]) -> str:
    """The short human-readable summary of a demo run."""
    out = Path(s["out_dir"])
    lines = [f"fpca-robot demo: finished in {s['wall_time_s']:.1f} s; files in {out}/"]
    if "data" in s:
        d = s["data"]
        lines.append(f"  data        {d['clips']} gait cycles of {len(d['families'])} families "
                     f"({', '.join(d['families'])}), {d['frames']} frames at {d['fps']:g} fps")
    if "model" in s:
        m = s["model"]
        lines.append(f"  model       {m['n_components']} eigen-motions hold "
                     f"{100 * m['energy_kept']:.1f} % of the energy ({m['pose_dims']} pose "
                     f"dims, {100 * m['pose_energy']:.1f} % of the pose variance)")
    if "synthesis" in s:
        w, k = s["synthesis"]["walk_to_jog"], s["synthesis"]["stair_step"]
        lines.append(f"  synthesis   walk_to_jog: {w['from_clip']} -> {w['to_clip']} over "
                     f"{w['cycles']} cycles ({w['duration_s']:.2f} s); stair_step: key pose "
                     f"of {k['key_clip']} at mid-stance (t' = {k['key_time']:.2f}), missed "
                     f"by at most {k['key_pose_max_miss_deg']:.1f} deg")
    if "retarget" in s:
        r = s["retarget"]
        parts = [f"{n}: {r[n]['duration_s']:.2f} s (slowed x{r[n]['time_scale']:.2f} for "
                 f"speed, x{r[n].get('torque_time_scale') or 1.0:.2f} more for torque)"
                 for n in r if n != "robot"]
        lines.append(f"  retarget    {r['robot']}: {'; '.join(parts)}")
        for n in r:
            bal = r[n].get("balance") if isinstance(r[n], dict) else None
            if isinstance(bal, dict):
                lines.append(f"    {n}: balanced, {bal['footfalls']} footfalls, ZMP margin "
                             f"{bal['zmp_margin_mm']:.1f} mm, stride x{bal['stride_scale']:.2f},"
                             f" {bal['speed_m_per_s']:.3f} m/s")
            elif bal:
                lines.append(f"    {n}: {bal} (flight in the replay: "
                             f"{r[n].get('flight_s', 0.0):.2f} s)")
    if "validation" in s:
        lines.append("  validation")
        lines += _checks(s["validation"])
    if "stream" in s:
        st = s["stream"]
        lines.append(f"  streaming   {st['rate_hz']:g} Hz into the "
                     f"{'servo twin' if st['target'] == 'twin' else 'emulated servos'} "
                     f"({st['clock']} clock)")
        for name, r in st.items():
            if isinstance(r, dict):
                fell = ""
                if r.get("harness"):
                    fell = ", robot on a stand (validation: it would fall)"
                elif "fell_at_s" in r:
                    fell = (f", robot fell at {r['fell_at_s']:.2f} s" if r["fell_at_s"]
                            is not None else ", robot stayed upright")
                if r.get("tracking_rmse_rad") is not None:
                    fell += f", joint RMSE {r['tracking_rmse_rad']:.3f} rad"
                if r.get("stabilizer"):
                    if r.get("clock") != st["clock"]:
                        fell += f", on the {r.get('clock')} clock (lockstep)"
                    fell += (f", free-standing with the stabilizer (IMU over the bus), "
                             f"{r.get('steps')} footfalls, {r.get('distance_m', 0.0):.2f} m")
                lines.append(f"    {name}: {r['stopped_reason']}, {r['cycles']} cycles at "
                             f"{r['rate_hz_achieved']:.1f} Hz, {r['overruns']} overruns, "
                             f"torque {r['final_torque']}{fell}")
                if r.get("stop_detail"):
                    lines.append(f"      stop: {r['stop_detail']}")
    for step, why in s.get("skipped", {}).items():
        lines.append(f"  not run     {step}: {why}")
    lines.append("  files       " + ", ".join(sorted(s["files"].values())))
    return "\n".join(lines)


def run_demo_command(args: argparse.Namespace) -> int:
    """Run the pipeline with a progress display and print the summary."""
    from fpca_robot.demo.pipeline import STEPS, DemoHooks, DemoInterrupted, DemoOptions, run_demo

    options = DemoOptions(out_dir=Path(args.output), seed=args.seed, robot=args.robot,
                          video=not args.no_video, stream=not args.no_stream,
                          stream_clock=args.stream_clock)
    options.check()
    steps = [s for s in STEPS if s.enabled(options)]
    progress = _Progress(len(steps))
    hooks = DemoHooks(step_started=progress.started, step_finished=progress.finished,
                      progress=progress.tick)
    try:
        with _sigterm_interrupts(), _log_lines("demo"):
            summary = run_demo(options, hooks)
    except DemoInterrupted as exc:
        progress.close()
        done = exc.summary
        stream = done.get("stream", {})
        torque = [f"{n}: torque {r['final_torque']}" for n, r in stream.items()
                  if isinstance(r, dict) and r.get("stopped_reason") in _INTERRUPTIONS]
        print(f"fpca-robot demo: interrupted during '{done.get('interrupted_in', '?')}'"
              + (f" ({'; '.join(torque)})" if torque else "")
              + f"; complete files in {options.out_dir}/: "
              + (", ".join(sorted(done["files"].values())) or "none"), file=sys.stderr)
        return 130
    finally:
        progress.close()
    print(json.dumps(summary, indent=2) if args.json else format_summary(summary))
    return 0
