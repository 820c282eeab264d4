"""The main job as a library function: built-in gait data to servos, in small named steps.

:func:`run_demo` runs :data:`STEPS` in order on a :class:`DemoState`:

1. ``data``: the built-in gait family (:func:`fpca_robot.demo.family.generate_family`);
2. ``fit``: the functional-PCA model, written as ``model.npz``;
3. ``robot_model``: a robot model for ``fpca-robot live``, fitted on balanced, closed
   robot gait cycles of built-in walks (:mod:`fpca_robot.demo.robot_model`), written as
   ``robot_model.npz``;
4. ``plots``: ``spectrum.png``, ``eigenfunctions.png``, ``coefficient_plane.png``;
5. ``synthesize``: a walk-to-jog transition (the coefficients move from a walk clip's to a
   jog clip's over N cycles), a stair step by key pose (``alpha = pinv(Delta) p`` with
   ``p`` an upstairs clip's pose at the left foot's mid-stance) and a walk (a walk clip's
   coefficients, :data:`WALK_CYCLES` cycles), written as BVH;
6. ``retarget``: the walk with balance (``retarget --balance``: footsteps, ZMP preview
   CoM, flat feet), the other two as before (IK feet, slowed uniformly where the velocity
   and torque limits need it), written as trajectory ``.npz`` files. The summary says
   plainly why those two are not balanced: the jog has flight phases (no foot on the
   floor, which a quasi-static walk on flat feet cannot have), and the stair step needs
   stairs under it;
7. ``validate``: every check of :func:`fpca_robot.validation.validate.validate_trajectory`,
   written as ``report.json``; the balanced walk with the stabilizer;
8. ``video``: a kinematic replay of each trajectory as ``.mp4`` (where offscreen rendering
   works; otherwise the summary says why not);
9. ``stream``: each trajectory at the config's rate (125 Hz on the OP3) through the real
   ``dynamixel_sdk`` into the servo twin (emulated servos moving the MuJoCo robot), with
   a safe start and stop; the balanced walk on the free robot (no stand) with the
   stabilizer reading the emulated IMU over the bus; written as ``stats.json``.

Every file goes through :mod:`fpca_robot.fileio` (or the same temporary-then-rename scheme),
so an interruption never leaves a half-written file. Ctrl-C or SIGTERM during streaming
stops the servos safely (the streamer ramps to a hold, or switches torque off); the
statistics of the interrupted stream are still written, then :class:`DemoInterrupted`
(a :class:`KeyboardInterrupt`) propagates. When every step has run, ``summary.json`` (the
returned summary) is written last.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from fpca_robot.demo.state import (
    DemoError,
    DemoHooks,
    DemoInterrupted,
    DemoOptions,
    DemoState,
    Step,
)
from fpca_robot.fileio import json_ready

__all__ = ["STEPS", "DemoError", "DemoHooks", "DemoInterrupted", "DemoOptions", "DemoState",
           "Step", "run_demo"]

TRAJECTORIES = ("walk_to_jog", "stair_step", "walk")

WALK_CYCLES = 4
"""Cycles of the demo's balanced walk."""

NOT_BALANCED = {
    "walk_to_jog": "not balanced: the jog has flight phases (neither foot on the floor); a "
                   "quasi-static walk on flat feet cannot fly, so it is not feasible on the "
                   "free robot and is streamed with the torso on a stand",
    "stair_step": "not balanced: a single key-pose stair step is not re-planned (stair "
                  "cycles are, on their own stairs); validated on the terrain its own "
                  "footfalls give",
}
"""Why a demo motion is not retargeted with balance, said in the summary."""


# -- the steps --------------------------------------------------------------------------


def step_data(state: DemoState) -> None:
    """Generate the built-in gait family."""
    from fpca_robot.demo.family import ALL_FAMILIES, generate_family
    from fpca_robot.robot import load_robot

    opts = state.options
    state.robot = load_robot(opts.robot)
    state.motions = generate_family(clips_per_family=opts.clips_per_family, seed=opts.seed,
                                    fps=opts.fps)
    state.summary["data"] = {
        "families": list(ALL_FAMILIES), "clips": len(state.motions),
        "frames": int(sum(m.n_frames for m in state.motions)), "fps": opts.fps,
        "seed": opts.seed}


def step_fit(state: DemoState) -> None:
    """Fit the motion model and write ``model.npz``."""
    from fpca_robot.model.motion_file import save_model
    from fpca_robot.model.motion_model import MotionModel

    state.model = MotionModel.fit(state.motions)
    path = state.path("model.npz")
    save_model(state.model, path)
    state.wrote("model", path)
    info = state.model.info()
    state.summary["model"] = {
        k: info[k] for k in ("n_clips", "n_frames_total", "pose_dims", "pose_energy",
                             "n_components", "reference_clip")}
    state.summary["model"]["energy_kept"] = info["cumulative_energy"][info["n_components"] - 1]
    state.summary["model"]["energy"] = info["energy"][:5]


def step_robot_model(state: DemoState) -> None:
    """Fit the robot model for live use on balanced built-in walks; write ``robot_model.npz``."""
    from fpca_robot.demo.robot_model import fit_live_model
    from fpca_robot.errors import FitError
    from fpca_robot.model.robot_file import save_robot_model

    try:
        model, summary = fit_live_model(state.robot, seed=state.options.seed)
    except FitError as exc:
        state.skipped["robot_model"] = str(exc)
        return
    path = state.path("robot_model.npz")
    save_robot_model(model, path)
    state.wrote("robot_model", path)
    state.summary["robot_model"] = summary


def step_plots(state: DemoState) -> None:
    """The spectrum, eigenfunction and coefficient-plane figures."""
    from fpca_robot.model.figures import write_model_figures

    for key, path in write_model_figures(state.model, state.options.out_dir).items():
        state.wrote(key, path)


def _mid_stance_key(state: DemoState, clip_name: str) -> tuple[float, Any, int]:
    """Model time and feature vector of a clip's pose at the left foot's mid-stance.

    The frame is the one whose left-foot gait phase is nearest half the stance fraction;
    its model time is where the DTW warp of the clip onto the model's reference reaches
    that frame's normalised time.
    """
    from fpca_robot.demo.family import gait_phases
    from fpca_robot.demo.gait_norms import FAMILIES

    model, opts = state.model, state.options
    family, index = clip_name.rsplit("_", 1)
    motion = next(m for m in state.motions if m.name == clip_name)
    left = gait_phases(family, seed=opts.seed, clip_index=int(index), fps=opts.fps)[:, 0]
    target = 0.5 * FAMILIES[family].stance_fraction
    frame = int(np.argmin(np.abs((left - target + 0.5) % 1.0 - 0.5)))
    feats = model.spec.transform(motion).features
    warp = model.curve_space.warp(feats)
    key_time = float(np.interp(frame / motion.n_frames, np.maximum.accumulate(warp),
                               model.times))
    return key_time, feats[frame], frame


def step_synthesize(state: DemoState) -> None:
    """Walk-to-jog transition and stair step by key pose; write both as BVH."""
    from fpca_robot.model.synthesis import Synthesizer
    from fpca_robot.motion.bvh import write_bvh

    model, opts = state.model, state.options
    syn = Synthesizer(model)
    names = list(model.clip_names)
    iw, ij = names.index("walk_000"), names.index("jog_000")
    tau, alpha = syn.transition(model.scores[iw], model.scores[ij], opts.transition_cycles,
                                opts.fps, float(model.durations[iw]),
                                float(model.durations[ij]))
    w2j = syn.motion_from_frames(tau, alpha, opts.fps, name="walk_to_jog")
    key_time, key_feats, frame = _mid_stance_key(state, "upstairs_000")
    key = syn.key_pose_from_features(key_time, key_feats)
    a_key, residual = syn.alpha_from_key_poses([key])
    stair = syn.motion(a_key, fps=opts.fps, cycles=opts.stair_cycles, name="stair_step")
    miss = syn.features_at(a_key, np.array([key_time]))[0] - key_feats
    walk = syn.motion(model.scores[iw], fps=opts.fps, cycles=WALK_CYCLES, name="walk")
    state.synthesized = {"walk_to_jog": w2j, "stair_step": stair, "walk": walk}
    for name, motion in state.synthesized.items():
        path = state.path(f"{name}.bvh")
        write_bvh(motion, path)
        state.wrote(f"{name}_bvh", path)
    state.summary["synthesis"] = {
        "walk_to_jog": {"from_clip": "walk_000", "to_clip": "jog_000",
                        "cycles": opts.transition_cycles, "frames": w2j.n_frames,
                        "duration_s": w2j.duration,
                        "alpha_from": model.scores[iw], "alpha_to": model.scores[ij]},
        "stair_step": {"key_clip": "upstairs_000", "key_frame": frame,
                       "key_time": key_time, "alpha": a_key,
                       "key_pose_residual_reduced": residual,
                       "key_pose_max_miss_deg": float(np.degrees(np.abs(miss).max())),
                       "cycles": opts.stair_cycles, "frames": stair.n_frames,
                       "duration_s": stair.duration},
        "walk": {"clip": "walk_000", "alpha": model.scores[iw], "cycles": WALK_CYCLES,
                 "frames": walk.n_frames, "duration_s": walk.duration}}


def _flight_s(state: DemoState, traj: Any, name: str) -> float:
    """Time with neither foot on the floor in the trajectory's kinematic replay [s]."""
    from fpca_robot.robot.scene import prepare
    from fpca_robot.validation.stance import frames_stance

    prep = prepare(state.robot, traj, where=f"{name}.npz")
    stance = frames_stance(prep.model, prep.qpos, prep.t)
    if stance is None:
        return 0.0
    return float((~stance.any(axis=1)).sum() / prep.fps)


def step_retarget(state: DemoState) -> None:
    """Retarget onto the robot: the walk with balance, the others with IK and time scaling."""
    from fpca_robot.errors import RetargetError
    from fpca_robot.retarget import retarget
    from fpca_robot.robot.trajectory import save_trajectory

    out: dict[str, Any] = {}
    for name, motion in state.synthesized.items():
        balance: Any = NOT_BALANCED.get(name)
        result = None
        if balance is None:
            try:
                result = retarget(motion, state.robot, "ik", smooth=True, torque_scale=True,
                                  balance=True)
                info = result.corrections["balance"]
                balance = {k: info[k] for k in ("zmp_margin_mm", "stride_scale",
                                                "speed_m_per_s", "footfalls",
                                                "planned_distance_m")}
            except RetargetError as exc:
                balance = f"not balanced: {exc}"
        if result is None:
            result = retarget(motion, state.robot, method="ik", time_scale=True,
                              smooth=True, torque_scale=True)
        state.trajectories[name] = result.trajectory
        path = state.path(f"{name}.npz")
        save_trajectory(path, result.trajectory)
        state.wrote(f"{name}_trajectory", path)
        s = result.summary()
        out[name] = {k: s.get(k) for k in ("frames", "fps", "duration_s", "time_scale",
                                           "torque_time_scale", "foot_error_mm", "method")}
        out[name]["balanced"] = isinstance(balance, dict)
        out[name]["balance"] = balance
        out[name]["flight_s"] = _flight_s(state, result.trajectory, name)
    state.summary["retarget"] = {"robot": state.robot.name, **out}


def balanced(state: DemoState, name: str) -> bool:
    """Whether trajectory ``name`` was retargeted with balance (it walks on its own)."""
    return bool(state.summary.get("retarget", {}).get(name, {}).get("balanced"))


def step_validate(state: DemoState) -> None:
    """Validate every trajectory in MuJoCo; write ``report.json``."""
    from fpca_robot.validation.validate import validate_trajectory

    reports: dict[str, Any] = {}
    for name, traj in state.trajectories.items():
        done = [0]
        total = 2 * traj.n_frames

        def progress(n: int, done: list[int] = done, total: int = total) -> None:
            done[0] += n
            state.hooks.tick("validate", min(done[0], total), total)

        # the stair step is judged on stairs from its own footfalls, the level gaits on
        # the floor
        reports[name] = validate_trajectory(state.robot, traj, where=f"{name}.npz",
                                            progress=progress,
                                            stabilizer=balanced(state, name),
                                            terrain="auto" if name == "stair_step"
                                            else "flat").to_json()
    passed = all(r["passed"] for r in reports.values())
    state.write_json("report", "report.json",
                     {"robot": state.robot.name, "passed": passed, "trajectories": reports})
    state.summary["validation"] = {
        name: {"passed": r["passed"], "hard_failures": r["hard_failures"],
               "warnings": r["warnings"], "fell_at_s": r["fell_at_s"],
               "checks_passed": [c["name"] for c in r["checks"] if c["passed"]]}
        for name, r in reports.items()}


def step_video(state: DemoState) -> None:
    """Render each trajectory's kinematic replay as an ``.mp4`` where rendering works."""
    from fpca_robot.robot.scene import prepare

    try:
        from fpca_robot.fileio import atomic_path
        from fpca_robot.validation.stance import frames_stance
        from sim.render import RenderError, render_video
    except ImportError as exc:  # pragma: no cover - mujoco without rendering support
        state.skipped["video"] = f"rendering is unavailable: {exc}"
        return
    opts = state.options
    frames = [0]
    for name, traj in state.trajectories.items():
        prep = prepare(state.robot, traj, where=f"{name}.npz")
        total = int(round(prep.t[-1] * opts.video_fps)) + 1

        def progress(n: int, total: int = total) -> None:
            frames[0] += n
            state.hooks.tick("video", frames[0], total)

        try:
            with atomic_path(state.path(f"{name}.mp4")) as tmp:
                render_video(prep.model, prep.qpos, prep.t, tmp,
                             stance=frames_stance(prep.model, prep.qpos, prep.t),
                             fps=opts.video_fps, width=opts.video_size[0],
                             height=opts.video_size[1], progress=progress)
        except RenderError as exc:
            state.skipped["video"] = f"offscreen rendering does not work here: {exc}"
            return
        state.wrote(f"{name}_video", state.path(f"{name}.mp4"))
        frames[0] = 0


def step_stream(state: DemoState) -> None:
    """Stream every trajectory into the servo twin; write ``stats.json``."""
    from fpca_robot.demo.stream import stream_all

    stream_all(state)


STEPS: tuple[Step, ...] = (
    Step("data", "generating the gait family", step_data),
    Step("fit", "fitting the FPCA model", step_fit),
    Step("robot_model", "fitting the robot model for live use", step_robot_model),
    Step("plots", "drawing the figures", step_plots),
    Step("synthesize", "synthesizing walk-to-jog and stair step", step_synthesize),
    Step("retarget", "retargeting to the robot", step_retarget),
    Step("validate", "validating in MuJoCo", step_validate),
    Step("video", "rendering the videos", step_video, lambda o: o.video),
    Step("stream", "streaming to the servo twin", step_stream, lambda o: o.stream),
)


def run_demo(options: DemoOptions | None = None, hooks: DemoHooks | None = None,
             steps: tuple[Step, ...] = STEPS) -> dict[str, Any]:
    """Run the pipeline; return its summary (also written as ``summary.json``).

    Args:
        options: what to make (default :class:`DemoOptions`).
        hooks: progress callbacks and test hooks.
        steps: the steps to run, in order (default :data:`STEPS`).

    Returns:
        The summary: ``out_dir``, ``files`` (key -> path relative to ``out_dir``),
        ``steps`` (``[{name, seconds}]``), ``skipped`` (step -> reason), ``wall_time_s``,
        and one entry per step (``data``, ``model``, ``synthesis``, ``retarget``,
        ``validation``, ``stream``).

    Raises:
        DemoError: bad options.
        DemoInterrupted: Ctrl-C or SIGTERM; files already written are complete.
    """
    opts = options or DemoOptions()
    opts.check()
    state = DemoState(opts, hooks or DemoHooks())
    begin = time.perf_counter()
    timings: list[dict[str, Any]] = []
    state.summary.update(out_dir=str(opts.out_dir), files=state.files, steps=timings,
                         skipped=state.skipped)
    for step in steps:
        if not step.enabled(opts):
            state.skipped[step.name] = f"--no-{step.name} given"
            continue
        t0 = time.perf_counter()
        try:
            if state.hooks.step_started is not None:
                state.hooks.step_started(step)
            step.run(state)
        except KeyboardInterrupt as exc:
            state.summary["interrupted_in"] = step.name
            state.summary["wall_time_s"] = time.perf_counter() - begin
            raise DemoInterrupted(json_ready(state.summary)) from exc
        seconds = time.perf_counter() - t0
        timings.append({"name": step.name, "seconds": seconds})
        if state.hooks.step_finished is not None:
            state.hooks.step_finished(step, seconds)
    state.summary["wall_time_s"] = time.perf_counter() - begin
    state.files["summary"] = "summary.json"
    state.write_json("summary", "summary.json", state.summary)
    summary: dict[str, Any] = json_ready(state.summary)
    return summary
