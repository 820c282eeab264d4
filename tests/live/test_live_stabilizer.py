"""The balance stabilizer in a live session: foot loads per phase, corrections on the bus,
a lost IMU (emulated bus with the sub-controller, emulated clock)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from live_model import stepping_model

pytest.importorskip("mujoco")

from fpca_robot.cli import main  # noqa: E402
from fpca_robot.live.session import run_live  # noqa: E402
from fpca_robot.live.stabilize import LiveStabilizer  # noqa: E402
from fpca_robot.live.support import PhaseSupport, SupportBlend  # noqa: E402
from fpca_robot.live.synth import LiveSynth  # noqa: E402
from fpca_robot.model.robot_file import save_robot_model  # noqa: E402
from fpca_robot.robot import load_robot  # noqa: E402
from hw.bus import DynamixelBus  # noqa: E402
from hw.emulator import VirtualBus  # noqa: E402
from hw.imu import ImuReader, ImuSample  # noqa: E402
from hw.opencr import OpenCrEmulator  # noqa: E402
from hw.ports import EmulatedPortHandler  # noqa: E402
from hw.streamer import StreamConfig, Streamer  # noqa: E402
from hw.units import ServoGroup  # noqa: E402

MODEL, _ = stepping_model()
LIFTED = MODEL.scores[3]  # the clip whose feet lift highest
ROBOT = load_robot("op3")
RATE = 125.0


def _synth(support: PhaseSupport | None) -> LiveSynth:
    idx = [ROBOT.index(n) for n in MODEL.joint_names]
    lo, hi = ROBOT.position_limits()
    return LiveSynth(MODEL, lo[idx], hi[idx], ROBOT.velocity_limits()[idx], support=support,
                     initial=LIFTED)


def test_phase_support_follows_the_feet_and_blends() -> None:
    ps = PhaseSupport(ROBOT, MODEL.joint_names)
    alpha = LIFTED
    q = MODEL.joint_curves(alpha, ps.phases)
    height, weight = ps.heights(q)
    assert weight.shape == (ps.n_phases, 2) and np.allclose(weight.sum(axis=1), 1.0)
    assert weight.min() >= 0.0 and weight.max() <= 1.0
    assert np.allclose(height.min(axis=1), 0.0)  # the lower sole is on the floor
    # A foot clearly in the air carries nothing; the foot on the floor everything.
    up_l, up_r = height[:, 0] > ps.height_off, height[:, 1] > ps.height_off
    assert up_l.any() and up_r.any()  # the model's gait lifts each foot in turn
    assert np.allclose(weight[up_l], (0.0, 1.0)) and np.allclose(weight[up_r], (1.0, 0.0))
    # Both down: shared by the centre of mass, each share strictly inside (0, 1).
    both = (height <= ps.height_on).all(axis=1)
    if both.any():
        assert np.all((weight[both] > 0.0) & (weight[both] < 1.0))
    assert np.allclose(ps.table(MODEL, alpha), weight)
    # Through a blend the table moves from one motion's to the other's.
    low = MODEL.scores[1]
    other = ps.table(MODEL, low)
    assert np.abs(other - weight).max() > 0.3  # a lower lift: both feet down for longer
    mix = SupportBlend(weight, alpha)
    mix.start(alpha, low, other)
    assert np.allclose(mix.current(0.5 * (alpha + low)), 0.5 * (weight + other))
    assert np.allclose(mix.current(low), other)
    k = 17
    assert np.allclose(mix.shares(low, k / ps.n_phases), other[k])
    assert np.allclose(mix.shares(alpha, (k + 0.5) / ps.n_phases),
                       0.5 * (weight[k] + weight[k + 1]))


def _bus(tilt_rpy: tuple[float, float, float]) -> tuple[VirtualBus, OpenCrEmulator,
                                                         ServoGroup]:
    group = ServoGroup({s.name: s for s in ROBOT.servo_specs()}[n] for n in MODEL.joint_names)
    idx = [ROBOT.index(n) for n in MODEL.joint_names]
    standing = group.rad_to_ticks(np.clip(ROBOT.standing_q()[idx], group.min_rad,
                                          group.max_rad))
    vbus = VirtualBus(baud=2_000_000, wire_model=True)
    for spec, ticks in zip(group.specs, standing.tolist(), strict=True):
        vbus.add_servo(spec.servo_id, spec.model, present_position=int(ticks),
                       return_delay_time=0)
    board = OpenCrEmulator()
    vbus.add_device(board)
    board.set_imu((0.0, 0.0, 0.0), (0.0, 0.0, 9.80665), tilt_rpy)
    return vbus, board, group


def _run(synth: LiveSynth, vbus: VirtualBus, group: ServoGroup, seconds: float,
         on_cycle=None, max_tilt_deg: float | None = None  # type: ignore[no-untyped-def]
         ) -> tuple[dict, LiveStabilizer, list]:
    stab = LiveStabilizer(ROBOT, synth)
    seen: list[tuple[float | None, np.ndarray, np.ndarray, np.ndarray]] = []

    def correct(t: float | None, goal: np.ndarray, imu: ImuSample | None) -> np.ndarray:
        out = stab(t, goal, imu)
        seen.append((t, goal.copy(), out.copy(), synth.shares(t)))
        return out

    with DynamixelBus(EmulatedPortHandler(vbus), torque_off_on_close=False) as bus:
        streamer = Streamer(bus, group, config=StreamConfig(rate_hz=RATE,
                                                            max_tilt_deg=max_tilt_deg),
                            clock=vbus.now,
                            sleep=vbus.advance, handle_signals=False, imu=ImuReader(bus),
                            correct=correct, imu_required=True, on_cycle=on_cycle)
        report = run_live(streamer, synth, seconds)
    return report, stab, seen


def test_a_tilted_torso_moves_the_stance_legs_goals_on_the_servos() -> None:
    synth = _synth(PhaseSupport(ROBOT, MODEL.joint_names))
    vbus, _, group = _bus((0.0, 0.05, 0.0))  # leaning 0.05 rad forward
    report, stab, seen = _run(synth, vbus, group, 3.0)
    assert report["stopped_reason"] == "duration" and report["limit_violations_sent"] == 0
    walk = [(g, o, s) for t, g, o, s in seen if t is not None]
    assert len(walk) >= 3 * RATE
    names = list(MODEL.joint_names)
    la, ra = names.index("l_ank_pitch"), names.index("r_ank_pitch")
    corr = np.array([o - g for g, o, _ in walk])
    shares = np.array([s for _, _, s in walk])
    assert np.abs(corr[:, la]).max() > 1e-3 and np.abs(corr[:, ra]).max() > 1e-3
    # Each leg's correction follows its foot's load: none while that foot is in the air.
    left_up, right_up = shares[:, 0] < 1e-9, shares[:, 1] < 1e-9
    assert left_up.any() and right_up.any()
    assert np.allclose(corr[left_up, la], 0.0) and np.abs(corr[~left_up, la]).max() > 1e-3
    assert np.allclose(corr[right_up, ra], 0.0)
    ratio = corr[:, la] / np.where(shares[:, 0] > 0.2, shares[:, 0], np.nan)
    assert np.nanstd(ratio) < 1e-6 * max(1.0, float(np.nanmax(np.abs(ratio))))
    # The corrected goals reached the servos (the uncorrected ones would be other ticks).
    # Every cycle sends one goal after the hold written before the loop.
    sent = np.array([g for _, g in vbus.goal_history(group.specs[la].servo_id)])
    cycles = sent[1:1 + len(seen)]
    plain = group.rad_to_ticks(np.array([g for _, g, _, _ in seen]))[:, la]
    fixed = group.rad_to_ticks(np.array([o for _, _, o, _ in seen]))[:, la]
    assert cycles.shape == fixed.shape
    assert np.abs(cycles - fixed).max() <= 1 < np.abs(cycles - plain).max()
    summary = stab.summary()
    assert summary["fresh_imu_cycles"] >= 3 * RATE
    assert summary["foot_load"].startswith("phase support")
    assert summary["max_correction_rad"] == pytest.approx(np.abs(corr).max())


def test_upright_torso_no_correction_and_a_lost_imu_stops_to_a_hold() -> None:
    synth = _synth(None)
    vbus, board, group = _bus((0.0, 0.0, 0.0))

    def unplug(k: int) -> None:
        if k == 300:
            vbus.remove_servo(board.id)

    report, stab, seen = _run(synth, vbus, group, 10.0, unplug)
    assert report["stopped_reason"] == "imu_lost"
    assert report["final_torque"] == "on (holding)"
    assert all(np.allclose(o, g) for _, g, o, _ in seen)
    assert stab.summary()["foot_load"] == "equal"


def test_a_live_walk_whose_torso_tips_over_stops_as_fallen_torque_off() -> None:
    synth = _synth(PhaseSupport(ROBOT, MODEL.joint_names))
    vbus, board, group = _bus((0.0, 0.0, 0.0))

    def tip(k: int) -> None:
        if k == 200:
            board.set_imu((0.0, 0.0, 0.0), (0.0, 0.0, 9.80665), (0.0, 1.2, 0.0))  # 69 deg

    report, _, seen = _run(synth, vbus, group, 10.0, tip, max_tilt_deg=45.0)
    assert report["stopped_reason"] == "fallen"
    assert report["final_torque"].startswith("off")
    assert 200 <= len(seen) < 220  # stopped within a few cycles of the fall, not at 10 s


def test_cli_live_stabilizer_on_the_mock_bus(tmp_path: Path) -> None:
    model_path = tmp_path / "robot_model.npz"
    save_robot_model(MODEL, model_path)
    cmds = tmp_path / "cmds.txt"
    cmds.write_text("0.5 clip=clip_001\n")
    stats = tmp_path / "stats.json"
    code = main(["live", str(model_path), "--robot", "op3", "--mock", "--clock", "emulated",
                 "--duration", "2", "--stabilizer", "--commands", str(cmds), "--no-stdin",
                 "--stats-json", str(stats)])
    assert code == 0
    data = json.loads(stats.read_text())
    assert data["stopped_reason"] == "duration" and data["imu_failures"] == 0
    assert data["imu_reads"] >= 2 * RATE
    assert data["stabilizer"]["fresh_imu_cycles"] >= 2 * RATE
    assert data["stabilizer"]["foot_load"].startswith("phase support")
    assert data["commands"][0]["refused"] is False


def test_the_live_correction_is_the_stabilizers() -> None:
    from fpca_robot.balance.streaming import BusImu

    synth = _synth(None)
    stab = LiveStabilizer(ROBOT, synth)
    cols = [ROBOT.index(n) for n in MODEL.joint_names]
    rng = np.random.default_rng(3)
    for k in range(50):
        imu = ImuSample(rng.normal(0.0, 0.5, 3), np.array([0.0, 0.0, 9.8]),
                        rng.normal(0.0, 0.1 if k % 2 else 0.5, 3), 0.0)
        share = rng.uniform(0.0, 1.0)
        shares = np.array([share, 1.0 - share])
        ours = stab.correction(imu, shares)
        theirs = stab.stabilizer.correction(BusImu.from_sample(imu), shares)[cols]
        assert np.allclose(ours, theirs, atol=1e-12)
