"""The FPCA model of robot joint trajectories: fit, linear synthesis, time scale, files, CLI.

Training data: the built-in demo walks (six one-cycle clips of varied style) retargeted
onto the OP3 with the map method and time scaling (so every cycle is inside the limits
without rate limiting and closes smoothly).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fpca_robot.cli import main
from fpca_robot.demo.family import generate_family
from fpca_robot.errors import FitError, ModelFileError, SynthesisError
from fpca_robot.model.robot_file import load_robot_model, save_robot_model
from fpca_robot.model.robot_model import RobotMotionModel, clip_duration
from fpca_robot.retarget import retarget
from fpca_robot.robot import load_robot
from fpca_robot.robot.trajectory import Trajectory, load_trajectory, save_trajectory


@pytest.fixture(scope="module")
def walks() -> list[Trajectory]:
    robot = load_robot("op3")
    clips = generate_family(families=("walk",), clips_per_family=6)
    return [retarget(m, robot, "map", time_scale=True).trajectory for m in clips]


@pytest.fixture(scope="module")
def model(walks: list[Trajectory]) -> RobotMotionModel:
    return RobotMotionModel.fit_trajectories(walks, n_components=4)


@pytest.fixture(scope="module")
def pose_model(walks: list[Trajectory]) -> RobotMotionModel:
    return RobotMotionModel.fit_trajectories(walks, n_components=3, pose_dims=6, dtw=True)


GRID = np.arange(2048) / 2048  # exact quadrature for trigonometric polynomials of degree < 1024


def _l2(q: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(q ** 2, axis=1))))


def test_fit_shapes_and_durations(model: RobotMotionModel, walks: list[Trajectory]) -> None:
    assert model.joint_names == walks[0].joint_names
    assert model.periodic and model.basis.kind == "fourier"
    assert model.n_components == 4
    assert model.components_coef.shape == (4, 20, model.basis.n_basis)
    assert model.scores.shape == (6, 4)
    np.testing.assert_allclose(model.durations, [tr.n_frames / tr.fps for tr in walks])
    assert np.all(np.diff(model.eigenvalues) <= 0)
    assert model.info()["mean_duration_s"] == pytest.approx(np.mean(model.durations))


@pytest.mark.parametrize("which", ["model", "pose_model"])
@settings(max_examples=25, deadline=None)
@given(a=st.lists(st.floats(-1, 1), min_size=4, max_size=4),
       b=st.lists(st.floats(-1, 1), min_size=4, max_size=4))
def test_coefficient_distance_is_l2_distance_of_joint_curves(
        which: str, a: list[float], b: list[float], request: pytest.FixtureRequest) -> None:
    m: RobotMotionModel = request.getfixturevalue(which)
    x, y = np.asarray(a[:m.n_components]), np.asarray(b[:m.n_components])
    diff = m.joint_curves(x, GRID) - m.joint_curves(y, GRID)
    assert _l2(diff) == pytest.approx(np.linalg.norm(x - y), rel=1e-9, abs=1e-12)


def test_curve_is_affine_in_coefficients(pose_model: RobotMotionModel) -> None:
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=3), rng.normal(size=3)
    q0 = pose_model.joint_curves(np.zeros(3), GRID)
    lhs = pose_model.joint_curves(a + 2 * b, GRID) - q0
    rhs = (pose_model.joint_curves(a, GRID) - q0) + 2 * (pose_model.joint_curves(b, GRID) - q0)
    np.testing.assert_allclose(lhs, rhs, atol=1e-12)
    offset, comps = pose_model.linear_map(GRID)
    np.testing.assert_allclose(offset, q0, atol=1e-14)
    assert comps.shape == (3, GRID.size, 20)


def test_velocity_time_scale(model: RobotMotionModel) -> None:
    alpha = model.stddevs * np.array([1.0, -0.5, 0.3, 0.0])
    duration, fps = 1.3, 2000.0
    traj = model.synthesize(alpha, duration=duration, fps=fps)
    assert traj.n_frames == round(duration * fps)
    central = (traj.q[2:] - traj.q[:-2]) * fps / 2
    _, tau = model.frame_times(duration, fps)
    analytic = model.joint_curves(alpha, tau[1:-1], derivative=1) / duration
    np.testing.assert_allclose(central, analytic, atol=2e-5 * np.abs(analytic).max())


def test_frame_times(model: RobotMotionModel) -> None:
    t, tau = model.frame_times(1.5, 30.0, cycles=2)
    assert t.shape == (90,)
    np.testing.assert_allclose(t, np.arange(90) / 30.0)
    np.testing.assert_allclose(tau[:45], tau[45:], atol=1e-12)
    with pytest.raises(SynthesisError, match="duration"):
        model.frame_times(-1.0, 30.0)
    with pytest.raises(SynthesisError, match="cycles"):
        model.frame_times(1.0, 30.0, cycles=0)


def test_projection_recovers_training_scores(model: RobotMotionModel,
                                             walks: list[Trajectory]) -> None:
    for k, tr in enumerate(walks):
        np.testing.assert_allclose(model.project(tr.q), model.scores[k], atol=1e-10)


def test_training_clip_is_reconstructed(model: RobotMotionModel, walks: list[Trajectory]) -> None:
    tr = walks[2]
    syn = model.synthesize(model.scores[2], duration=model.durations[2], fps=tr.fps)
    assert syn.n_frames == tr.n_frames
    assert np.abs(syn.q - tr.q).max() < 0.05  # 4 eigen-motions hold > 99 % of the energy


def test_bspline_model_non_periodic(walks: list[Trajectory]) -> None:
    m = RobotMotionModel.fit_trajectories(walks, basis="bspline", n_basis=12, n_components=2)
    assert not m.periodic
    np.testing.assert_allclose(m.durations, [clip_duration(t.n_frames, t.fps, False)
                                             for t in walks])
    traj = m.synthesize([0.1], duration=1.0, fps=50)
    assert traj.n_frames == 51
    with pytest.raises(SynthesisError, match="non-periodic"):
        m.frame_times(1.0, 50, cycles=2)


def test_fit_errors(walks: list[Trajectory]) -> None:
    names = walks[0].joint_names
    with pytest.raises(FitError, match="at least 2"):
        RobotMotionModel.fit([walks[0].q], names, [1.0])
    with pytest.raises(FitError, match=r"clip_001.*shape"):
        RobotMotionModel.fit([walks[0].q, walks[1].q[:, :5]], names, [1.0, 1.0])
    bad = walks[1].q.copy()
    bad[7, 3] = np.nan
    with pytest.raises(FitError, match="clip_001.*frame 7"):
        RobotMotionModel.fit([walks[0].q, bad], names, [1.0, 1.0])
    with pytest.raises(FitError, match="durations"):
        RobotMotionModel.fit([walks[0].q, walks[1].q], names, [1.0, -2.0])
    other = Trajectory.from_samples(walks[1].q[:, ::-1], names[::-1], walks[1].fps)
    with pytest.raises(FitError, match="differ"):
        RobotMotionModel.fit_trajectories([walks[0], other])


def test_synthesis_errors(model: RobotMotionModel) -> None:
    with pytest.raises(SynthesisError, match="5 coefficients"):
        model.full_alpha(np.ones(5))
    with pytest.raises(SynthesisError, match="NaN"):
        model.full_alpha([np.nan])


# -- files ------------------------------------------------------------------------------


def test_save_load_round_trip(pose_model: RobotMotionModel, tmp_path: Path) -> None:
    path = tmp_path / "robot_model.npz"
    save_robot_model(pose_model, path)
    back = load_robot_model(path)
    assert back.joint_names == pose_model.joint_names
    assert back.basis == pose_model.basis
    assert back.clip_names == pose_model.clip_names
    assert back.options == pose_model.options
    for field in ("pose_mean", "pose_components", "mean_coef", "components_coef",
                  "eigenvalues", "scores", "reference", "durations", "clip_frames"):
        assert np.array_equal(getattr(back, field), getattr(pose_model, field)), field
    alpha = pose_model.stddevs
    assert np.array_equal(back.synthesize(alpha).q, pose_model.synthesize(alpha).q)
    with np.load(path, allow_pickle=False) as data:  # no object arrays anywhere
        assert all(data[k].dtype != object for k in data.files)
        assert str(data["format"]) == "fpca-robot-robot-model"


def _rewrite(src: Path, dst: Path, **changes: object) -> None:
    with np.load(src, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    for key, value in changes.items():
        if value is None:
            del arrays[key]
        else:
            arrays[key] = np.asarray(value)
    np.savez(dst, **arrays)


def test_foreign_and_corrupt_files(model: RobotMotionModel, walks: list[Trajectory],
                                   tmp_path: Path) -> None:
    good = tmp_path / "m.npz"
    save_robot_model(model, good)
    traj = tmp_path / "traj.npz"
    save_trajectory(traj, walks[0])
    with pytest.raises(ModelFileError, match=r"traj\.npz: not an fpca-robot robot model"):
        load_robot_model(traj)
    human = tmp_path / "human.npz"
    np.savez(human, format=np.asarray("fpca-robot-model"), version=np.asarray(1))
    with pytest.raises(ModelFileError, match="human-motion model.*robot-fit"):
        load_robot_model(human)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"PK\x03\x04 not a zip at all")
    with pytest.raises(ModelFileError, match="junk.npz: not a readable"):
        load_robot_model(junk)
    cut = tmp_path / "cut.npz"
    cut.write_bytes(good.read_bytes()[:300])
    with pytest.raises(ModelFileError, match="cut.npz"):
        load_robot_model(cut)
    with pytest.raises(ModelFileError, match="no such model file"):
        load_robot_model(tmp_path / "missing.npz")
    cases = {
        "lacks field 'fpca_scores'": {"fpca_scores": None},
        "version 7": {"version": 7},
        "fpca_mean_coef contains NaN": {"fpca_mean_coef": np.full_like(model.mean_coef,
                                                                       np.nan)},
        "fpca_scores has shape": {"fpca_scores": model.scores[:, :2]},
        "joint_names repeats": {"joint_names": np.asarray(["a"] * 20)},
    }
    for k, (message, change) in enumerate(cases.items()):
        bad = tmp_path / f"bad{k}.npz"
        _rewrite(good, bad, **change)
        with pytest.raises(ModelFileError, match=message):
            load_robot_model(bad)


# -- command line -----------------------------------------------------------------------


def test_robot_fit_command(walks: list[Trajectory], tmp_path: Path,
                           capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "cycles"
    for k, tr in enumerate(walks):
        save_trajectory(folder / f"walk_{k:03d}.npz", tr)
    out = tmp_path / "walk_robot.npz"
    assert main(["robot-fit", str(folder), "--robot", "op3", "--components", "3",
                 "-o", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["n_clips"] == 6 and info["n_components"] == 3
    assert info["clips"][0] == "walk_000" and len(info["stddevs"]) == 3
    assert load_robot_model(out).n_components == 3
    # A trajectory of other joints: one-line error, exit 2, no model written.
    odd = tmp_path / "odd.npz"
    save_trajectory(odd, Trajectory.from_samples(walks[0].q[:, :3], ("a", "b", "c"), 60.0))
    out2 = tmp_path / "never.npz"
    assert main(["robot-fit", str(odd), str(folder / "walk_000.npz"), "-o", str(out2)]) == 2
    err = capsys.readouterr().err
    assert "robot-fit: error:" in err and "differ" in err
    assert not out2.exists()


def test_robot_synth_command_writes_trajectory(model: RobotMotionModel, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "m.npz"
    save_robot_model(model, path)
    out = tmp_path / "traj.npz"
    assert main(["robot-synth", str(path), "--clip", "clip_001", "--fps", "50", "--cycles",
                 "2", "-o", str(out), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    traj = load_trajectory(out)
    assert rep["mode"] == "clip clip_001" and rep["frames"] == traj.n_frames
    assert traj.joint_names == model.joint_names and traj.fps == 50.0
    np.testing.assert_allclose(rep["alpha"], model.scores[1])
    expected = model.synthesize(model.scores[1], fps=50, cycles=2)
    assert np.array_equal(traj.q, expected.q)


def test_malformed_inputs_raise_the_package_errors(model: RobotMotionModel) -> None:
    q = [np.zeros((20, 2)), np.ones((20, 2))]
    with pytest.raises(FitError, match=r"durations \['x', 'x'\]: expected one positive number"):
        RobotMotionModel.fit(q, ["a", "b"], ["x", "x"])
    with pytest.raises(FitError, match=r"clip_000: joint angles .*expected \(T, 2\) numbers"):
        RobotMotionModel.fit([[[0.0, 1.0], [1.0]]] * 2, ["a", "b"], [1.0, 1.0])
    with pytest.raises(FitError, match="option dtw_window 1.5"):
        RobotMotionModel.fit(q, ["a", "b"], [1.0, 1.0], dtw=True, dtw_window=1.5)
    with pytest.raises(SynthesisError, match="normalised times .*'a'"):
        model.linear_map(["a"])
    with pytest.raises(SynthesisError, match="clip .*expected joint angles"):
        model.project([["a"] * model.n_joints] * 10)
    with pytest.raises(SynthesisError, match="fps 'fast' is not a positive number"):
        model.synthesize([0.0], fps="fast")  # type: ignore[arg-type]
    with pytest.raises(SynthesisError, match="gives 3e\\+301 frame\\(s\\); expected 2 to"):
        model.frame_times(1e300, 30.0)
