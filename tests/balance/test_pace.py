"""Balance: footsteps from contacts, support phases and their pace, the ZMP's heel-to-toe travel."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fpca_robot.balance.footsteps import support_schedule
from fpca_robot.balance.pace import Pacer, phase_peaks
from fpca_robot.balance.plan import zmp_progression
from fpca_robot.errors import RetargetError

REPO = Path(__file__).resolve().parents[2]
FPS = 30.0
STEP = 0.3  # foot to foot [m], source scale


def _walk(n_steps: int = 6, ds: int = 3, ss: int = 10, blip: int | None = None
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stance (T, 2), ankle xy (T, 2, 2) and root xy (T, 2) of an alternating walk.

    It starts in double support with the left foot a step ahead; the right foot swings
    first. With ``blip`` = k, the k-th swing touches down for two frames 4 cm short of
    its footstep and lifts again for two frames (a contact detector's split).
    """
    st, pos = [], []
    u = {"l": STEP, "r": 0.0}
    swing = "r"
    for k in range(n_steps):
        for _ in range(ds):
            st.append((True, True))
            pos.append((u["l"], u["r"]))
        start = u[swing]
        for f in range(ss):
            x = start + 2 * STEP * (f + 1) / (ss + 1)
            down = blip == k and ss - 6 <= f < ss - 4
            if down:
                x = start + 2 * STEP - 0.04
            st.append((True, down) if swing == "r" else (down, True))
            pos.append((u["l"], x) if swing == "r" else (x, u["r"]))
        u[swing] = start + 2 * STEP
        swing = "l" if swing == "r" else "r"
    for _ in range(ds):
        st.append((True, True))
        pos.append((u["l"], u["r"]))
    stance = np.array(st, dtype=bool)
    xy = np.zeros((stance.shape[0], 2, 2))
    xy[:, 0, 0], xy[:, 1, 0] = np.array(pos)[:, 0], np.array(pos)[:, 1]
    xy[:, 0, 1], xy[:, 1, 1] = 0.05, -0.05
    root = xy.mean(axis=1)
    return stance, xy, root


def _schedule(stance: np.ndarray, xy: np.ndarray, root: np.ndarray, **kw: object) -> object:
    args = {"factor": 2.0, "stride_scale": 0.5, "step_width": 0.08, "settle": 0.3,
            "min_double_s": 0.12}
    args.update(kw)
    return support_schedule(stance, xy, root, np.array([1.0, 0.0]), FPS, **args)  # type: ignore[arg-type]


def test_a_brief_touch_down_mid_swing_is_no_step() -> None:
    clean = _schedule(*_walk())
    split = _schedule(*_walk(blip=2))
    # the split swing makes two short stances; they are merged into the foot's stance
    assert [len(s) for s in split.steps.values()] == [len(s) for s in clean.steps.values()]
    assert split.n_footfalls == clean.n_footfalls == 6


def test_the_walk_starts_and_stops_with_half_steps() -> None:
    sch = _schedule(*_walk())
    step = 0.5 * STEP  # the stride-scaled step
    first, second = sch.steps["r"], sch.steps["l"]
    # the right foot lifts first: it starts beside the left (the leading) foot and its first
    # swing is one step, the left's first swing two
    assert first[0].u == pytest.approx(second[0].u)
    assert first[1].u - first[0].u == pytest.approx(step, abs=1e-9)
    assert second[1].u - second[0].u == pytest.approx(2 * step, abs=1e-9)
    # it stops beside the trailing foot: the last swing is one step
    assert sch.steps["l"][-1].u == pytest.approx(sch.steps["r"][-1].u)
    last = {s: sch.steps[s][-1].t_on for s in "lr"}
    late = max(last, key=last.get)  # type: ignore[arg-type]
    assert sch.steps[late][-1].u - sch.steps[late][-2].u == pytest.approx(step, abs=1e-9)


def test_phase_factors_stretch_their_phase_only() -> None:
    data = _walk()
    base = _schedule(*data)
    n = base.n_phases
    assert n == 13  # double support, then swing and double support six times
    assert base.phase_factors == pytest.approx(np.full(n, 2.0))
    slow = np.ones(n)
    slow[3] = 2.0  # the second swing
    sch = _schedule(*data, phase_factors=slow)
    assert sch.phase_factors[3] == pytest.approx(4.0)
    # the second swing (the left foot's first) lasts twice as long, nothing else changes
    swing = sch.steps["l"][1].t_on - sch.steps["l"][0].t_off
    swing0 = base.steps["l"][1].t_on - base.steps["l"][0].t_off
    assert swing == pytest.approx(2 * swing0)
    assert sch.duration - base.duration == pytest.approx(swing0)
    # a time in that swing maps to its phase; the settles to the end phases
    mid = 0.5 * (sch.steps["l"][0].t_off + sch.steps["l"][1].t_on)
    assert list(sch.phase_at(np.array([0.0, mid, sch.duration]))) == [0, 3, n - 1]
    with pytest.raises(RetargetError, match="one per support phase"):
        _schedule(*data, phase_factors=np.ones(n - 1))
    with pytest.raises(RetargetError, match="positive"):
        _schedule(*data, phase_factors=-slow)


def test_phase_peaks_and_the_pacer_bisect() -> None:
    sch = _schedule(*_walk())
    t = np.linspace(0.0, sch.duration, 400)
    demand = np.where(sch.phase_at(t) == 1, 1.5, 0.5)
    peaks = phase_peaks(demand, t, sch)
    assert peaks[1] == pytest.approx(1.5) and np.all(peaks[2:] == pytest.approx(0.5))
    pacer = Pacer(peaks.shape[0])
    f = np.full(peaks.shape[0], 2.0)
    new = pacer.update(f, peaks)
    assert new[1] > 2.0 and np.all(new[2:] < 2.0) and np.all(new >= 1.0)
    # a phase too fast at 2 and fitting at 3: the next try lies between them
    g = f.copy()
    g[1] = 3.0
    peaks2 = peaks.copy()
    peaks2[1] = 0.9
    nxt = pacer.update(g, peaks2)
    assert nxt[1] == pytest.approx(np.sqrt(6.0))


def test_lag_offsets_lead_a_moving_servo_by_damping_over_stiffness() -> None:
    import mujoco

    from fpca_robot.balance.compliance import lag_offsets
    from fpca_robot.retarget.ik import load_fixed_base
    from fpca_robot.robot import load_robot

    robot = load_robot("op3")
    model = load_fixed_base(robot)
    names = list(robot.joint_names)
    n, fps, speed = 20, 50.0, 2.0
    q = np.zeros((n, len(names)))
    knee = names.index("l_knee")
    q[:, knee] = speed * np.arange(n) / fps
    off = lag_offsets(model, names, q, fps)
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "l_knee")
    act = next(a for a in range(model.nu) if model.actuator_trnid[a, 0] == jid)
    lag = float(model.dof_damping[model.jnt_dofadr[jid]]) / float(model.actuator_gainprm[act, 0])
    assert 0.03 < lag < 0.08  # about 50 ms on the OP3 (damping 1.084, kp 21.1)
    assert off[1:-1, knee] == pytest.approx(lag * speed)
    # still at the ends, and only the moving joint leads
    assert off[0, knee] == off[-1, knee] == 0.0
    assert not np.delete(off, knee, axis=1).any()


def test_zmp_travels_heel_to_toe_through_single_support() -> None:
    stance, _, _ = _walk(n_steps=3)
    shift = zmp_progression(stance, 0.06)
    left, right = shift["l"], shift["r"]
    single_l = stance[:, 0] & ~stance[:, 1]
    # through a single support it moves forward at an even pace, inside +-travel/2
    first = np.flatnonzero(single_l)
    x = left[first[0]:first[0] + 10]
    assert single_l[first[0]:first[0] + 10].all()
    assert np.all(np.diff(x) >= -1e-12) and x.max() <= 0.03 + 1e-12
    assert np.ptp(np.diff(x)[:5]) < 1e-9
    # standing square at the start and the end
    assert left[0] == right[0] == 0.0 and left[-1] == right[-1] == 0.0
    # a foot that landed ahead waits at its heel point until its single support
    k = int(np.flatnonzero(~stance[:, 1])[0]) + 12  # the right foot's first landing
    assert right[k] == pytest.approx(-0.03)
    assert not np.any(zmp_progression(stance, 0.0)["l"])


def test_torque_scaling_slows_a_walk_the_pacing_left_over_its_torque_limit(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """With weaker servos (torque margin 0.6) and the pacing aiming at torques 1.6x their
    limits, no paced walk fits: it is slowed uniformly on top until the torques fit, so
    the limit does not rest on the pacing converging."""
    import dataclasses

    from fpca_robot.balance import balance_config, pace
    from fpca_robot.balance.retarget import balanced_retarget
    from fpca_robot.demo.family import generate_clip
    from fpca_robot.retarget import retarget
    from fpca_robot.retarget.torque_scale import peak_torque
    from fpca_robot.robot import load_robot

    text = (REPO / "configs" / "op3.toml").read_text()
    assert "torque_margin = 0.8" in text
    path = tmp_path / "weak.toml"
    path.write_text(text.replace("torque_margin = 0.8", "torque_margin = 0.6"))
    monkeypatch.setattr(pace, "TORQUE_TARGET", 1.6)
    robot = load_robot(path)
    cfg = dataclasses.replace(balance_config(robot), cycles=2)
    motion = generate_clip("walk", seed=0, clip_index=0, n_cycles=1, fps=30.0)
    res = balanced_retarget(motion, robot, retarget(motion, robot, "ik", periodic=True),
                            periodic=True, torque_scale=True, config=cfg)
    assert res.corrections["pacing"]["peak_torque_ratio"] > 1.0
    scaling = res.corrections["torque_scaling"]
    assert scaling["within_limit"] and res.corrections["torque_time_scale"] > 1.0
    assert peak_torque(robot, res.trajectory).ratio <= 1.0
