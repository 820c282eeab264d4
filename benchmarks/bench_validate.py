"""Validation timings on the OP3 model: physics playback, kinematics, inverse dynamics, render.

Run from the repository: ``python benchmarks/bench_validate.py [TRAJ.npz]``. Without a
file it times a 10 s standing trajectory at 30 fps. Prints the best of several repeats:
physics playback against real time, kinematic replay (with collision detection) and
inverse dynamics per frame against the frame period, and offscreen rendering per frame
(640x480 and 320x240, with and without shadows) against a 30 fps frame period. Rendering
uses whatever OpenGL MuJoCo gets here (EGL; on a machine without a GPU, Mesa's llvmpipe).
"""

from __future__ import annotations

import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
from _timing import best as best_of

from fpca_robot.robot import load_robot
from fpca_robot.robot.scene import prepare
from fpca_robot.robot.trajectory import Trajectory, load_trajectory
from fpca_robot.validation.stance import foot_stance
from sim import kinematics, playback, render, torques

REPEATS = 3


def best(fn: Callable[[], object], repeats: int = REPEATS) -> float:
    """Shortest wall time [s] of ``repeats`` calls."""
    return best_of(fn, repeats)


def main() -> None:
    robot = load_robot("op3")
    if len(sys.argv) > 1:
        traj = load_trajectory(sys.argv[1])
        label = sys.argv[1]
    else:
        traj = Trajectory.from_samples(np.tile(robot.standing_q(), (301, 1)),
                                       robot.joint_names, 30.0)
        label = "standing, 10 s at 30 fps"
    prep = prepare(robot, traj)
    n = prep.t.size
    duration = float(prep.t[-1] - prep.t[0])
    period = duration / max(n - 1, 1)
    print(f"trajectory: {label}: {n} frames, {duration:.2f} s")

    results: list[playback.PlaybackResult] = []

    def physics() -> None:
        results.append(playback.play(prep.model, prep.t, prep.q, prep.joint_names,
                                     root_pos0=prep.root_pos[0], root_quat0=prep.root_quat[0],
                                     stop_on_fall=False))

    wall = best(physics)
    sim_s = results[-1].sim_time_s
    steps = max(sim_s / prep.model.opt.timestep, 1.0)
    print(f"physics playback: {sim_s:.2f} s simulated in {wall:.3f} s = "
          f"{sim_s / wall:.1f}x real time ({wall / steps * 1e6:.0f} us per "
          f"{prep.model.opt.timestep * 1000:g} ms step)")

    rep = kinematics.replay(prep.model, prep.qpos, contacts=True)
    kin = best(lambda: kinematics.replay(prep.model, prep.qpos, contacts=True))
    print(f"kinematic replay + contacts: {kin / n * 1e6:.0f} us per frame "
          f"({period / (kin / n):.0f}x faster than the {period * 1000:.1f} ms frame period)")
    stance = foot_stance(rep, prep.t)
    inv = best(lambda: torques.joint_torques(prep.model, prep.qpos, prep.t, prep.joint_names,
                                             stance=stance))
    print(f"inverse dynamics: {inv / n * 1e6:.0f} us per frame "
          f"({period / (inv / n):.0f}x faster than the frame period)")

    frames = min(n, 30)
    out = Path(tempfile.mkdtemp()) / "bench.mp4"
    stats = render.render_video(prep.model, prep.qpos[:frames], prep.t[:frames], out,
                                stance=stance[:frames])
    print(f"render_video 640x480 mp4 (render + H.264 encode): "
          f"{stats.seconds_per_frame * 1000:.1f} ms per frame")
    out.unlink()
    for width, height in ((640, 480), (320, 240)):
        for shadows in (False, True):
            with render.FrameRenderer(prep.model, width, height, shadows=shadows) as fr:
                fr.render(prep.qpos[0], stance[0])

                def draw(fr: render.FrameRenderer = fr) -> None:
                    for k in range(frames):
                        fr.render(prep.qpos[k], stance[k])

                per = best(draw) / frames
            print(f"render {width}x{height}{' shadows' if shadows else ''}: "
                  f"{per * 1000:.1f} ms per frame ({(1 / 30) / per:.2f}x a 30 fps frame "
                  "period)")


if __name__ == "__main__":
    main()
