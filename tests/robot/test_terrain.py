"""Stairs from footfalls: treads, rises and runs, the scene with them, terrain under auto."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from fpca_robot.errors import ConfigError
from fpca_robot.robot import load_robot
from fpca_robot.robot.config import RobotConfig
from fpca_robot.robot.terrain import (
    EDGE_GAP_M,
    Footfall,
    Staircase,
    riser,
    staircase_from_footfalls,
    terrain_scene,
)
from fpca_robot.validation.terrain import choose_terrain, still_stance
from sim import playback
from sim.kinematics import FEET, Replay
from sim.model import pelvis_height_on_floor
from sim.terrain import terrain_geom_names

SOLE = (-0.06, 0.06)


@pytest.fixture(scope="module")
def robot() -> RobotConfig:
    return load_robot("op3")


def _falls(us: list[float], zs: list[float]) -> list[Footfall]:
    return [Footfall(u + SOLE[0], u + SOLE[1], z, k % 2) for k, (u, z) in
            enumerate(zip(us, zs, strict=True))]


def test_staircase_up_from_known_footfalls() -> None:
    # step over step: the first two feet on the floor side by side, then one tread per foot
    us = [0.0, 0.0, 0.10, 0.21, 0.30]
    zs = [0.0, 0.001, 0.03, 0.06, 0.09]
    st = staircase_from_footfalls(_falls(us, zs), (1.0, 2.0), (0.0, 2.0))
    np.testing.assert_allclose(st.heading, [0.0, 1.0])
    np.testing.assert_allclose(st.rises, [0.0295, 0.03, 0.03], atol=1e-9)
    # going up, each riser stands just in front of the toes of the foot below it
    np.testing.assert_allclose(st.edges, np.array([0.0, 0.10, 0.21]) + SOLE[1] + EDGE_GAP_M)
    np.testing.assert_allclose(st.runs, [0.10, 0.11])
    assert st.to_json()["kind"] == "stairs" and st.to_json()["treads"] == 4
    # heights under world points along the heading (origin (1, 2), heading +y)
    np.testing.assert_allclose(st.height_at([[1.0, 2.0], [1.0, 2.2], [5.0, 9.0]]),
                               [0.0005, 0.06, 0.09])


def test_staircase_down_and_flat() -> None:
    us = [0.0, 0.08, 0.16]
    st = staircase_from_footfalls(_falls(us, [0.0, -0.04, -0.08]), (0.0, 0.0), (1.0, 0.0))
    np.testing.assert_allclose(st.rises, [-0.04, -0.04])
    # going down, each riser stands just behind the heel of the foot below it
    np.testing.assert_allclose(st.edges, np.array([0.08, 0.16]) + SOLE[0] - EDGE_GAP_M)
    assert riser(0.0, 0.0, 0.08, -0.04, SOLE) == pytest.approx(st.edges[0])
    flat = staircase_from_footfalls(_falls(us, [0.0, 0.01, -0.004]), (0.0, 0.0), (1.0, 0.0))
    assert flat.flat and flat.rises.size == 0 and flat.to_json()["kind"] == "flat"


def test_staircase_errors() -> None:
    with pytest.raises(ConfigError, match="at least one footfall"):
        staircase_from_footfalls([], (0, 0), (1, 0))
    with pytest.raises(ConfigError, match="zero length"):
        staircase_from_footfalls(_falls([0.0], [0.0]), (0, 0), (0, 0))
    # a motion walking back down over the same steps has no single staircase
    with pytest.raises(ConfigError, match="do not follow one another"):
        staircase_from_footfalls(_falls([0.0, 0.1, 0.2, 0.1], [0.0, 0.05, 0.1, 0.05]),
                                 (0, 0), (1, 0))


def _walk_replay(heights: list[float], step: float = 0.09, fps: float = 50.0) -> Replay:
    """Feet stepping forward in turn (1 s stance, 0.5 s swing), each landing at a height."""
    n_per = int(fps)
    sw = int(fps / 2)
    frames = []
    pos = {0: np.array([0.0, 0.035, heights[0]]), 1: np.array([0.0, -0.035, heights[0]])}
    frames.extend([(pos[0].copy(), pos[1].copy())] * n_per)
    for k, z in enumerate(heights[1:]):
        foot = k % 2
        start = pos[foot].copy()
        end = np.array([start[0] + (step if k == 0 else 2 * step), start[1], z])
        for i in range(1, sw + 1):
            s = i / sw
            p = start + s * (end - start)
            p[2] += 0.04 * np.sin(np.pi * s)
            pos[foot] = p
            frames.append((pos[0].copy(), pos[1].copy()))
        frames.extend([(pos[0].copy(), pos[1].copy())] * n_per)
    pts = np.array(frames)                      # (T, 2, 3) sole centres
    sites: dict[str, np.ndarray] = {}
    corners: dict[str, np.ndarray] = {}
    offsets = np.array([[sx * 0.06, sy * 0.03, 0.0] for sx in (1, -1) for sy in (1, -1)])
    for i, foot in enumerate(FEET):
        c = pts[:, i]
        sites[foot.sole] = c
        sites[foot.heel] = c + [SOLE[0], 0, 0]
        sites[foot.toe] = c + [SOLE[1], 0, 0]
        corners[foot.geom] = c[:, None, :] + offsets[None]
    t = np.arange(pts.shape[0]) / fps
    qpos = np.zeros((t.size, 7))
    return Replay(qpos, sites, np.zeros((t.size, 3)), corners)


def test_auto_terrain_flat_walk_and_stairs() -> None:
    flat = _walk_replay([0.0] * 6)
    t = np.arange(flat.n_frames) / 50.0
    stance = still_stance(flat, t)
    assert stance[:45].all() and not stance.all()
    root = np.zeros((t.size, 3))
    root[:, 0] = np.linspace(0.0, 0.4, t.size)
    got = choose_terrain(flat, t, root, mode="auto", periodic=False, cycles=1,
                         heading=np.array([1.0, 0.0]))
    assert got.stairs is None and "flat floor" in got.note and got.footfalls == 7
    assert got.to_json()["kind"] == "flat"
    up = _walk_replay([0.0, 0.03, 0.06, 0.09, 0.12])
    t = np.arange(up.n_frames) / 50.0
    root = np.zeros((t.size, 3))
    root[:, 0] = np.linspace(0.0, 0.4, t.size)
    got = choose_terrain(up, t, root, mode="auto", periodic=False, cycles=1,
                         heading=np.array([1.0, 0.0]))
    assert got.stairs is not None
    np.testing.assert_allclose(got.stairs.rises, [0.03] * 4, atol=1e-9)
    np.testing.assert_allclose(got.stairs.runs, [0.09] * 3, atol=1e-9)
    assert choose_terrain(up, t, root, mode="flat", periodic=False, cycles=1,
                          heading=np.array([1.0, 0.0])).stairs is None
    with pytest.raises(ConfigError, match="expected one of auto, flat"):
        choose_terrain(up, t, root, mode="hills", periodic=False, cycles=1,
                       heading=np.array([1.0, 0.0]))


def test_stair_scene_compiles_and_the_robot_stands_on_the_first_step(
        robot: RobotConfig) -> None:
    stairs = Staircase(np.zeros(2), np.array([1.0, 0.0]), np.array([-0.1, 0.15]),
                       np.array([0.0, 0.03, 0.06]))
    assert robot.scene_path is not None
    model = terrain_scene(robot.scene_path, stairs)
    assert terrain_scene(robot.scene_path, stairs) is model          # cached
    names = terrain_geom_names(model)
    assert names == ("terrain_0", "terrain_1")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    tops = [float(data.geom_xpos[model.geom(n).id][2] + model.geom_size[model.geom(n).id][2])
            for n in names]
    np.testing.assert_allclose(tops, [0.03, 0.06], atol=1e-9)
    # the standing robot on the first step (x from -0.1 to 0.15 at 3 cm) stays up there
    stand = robot.standing_q()
    z = pelvis_height_on_floor(model, robot.standing_dict(), floor_z=0.03)
    t = np.arange(0.0, 1.5, 0.02)
    res = playback.play(model, t, np.tile(stand, (t.size, 1)), robot.joint_names,
                        root_pos0=(0.0, 0.0, 0.0), start_z=z + 1e-4,
                        ground=lambda xy: float(stairs.height_at(xy)),
                        standing_height=z - 0.03)
    assert not res.fell and res.max_tilt_deg < 3.0
    assert res.qpos[-1, 2] == pytest.approx(z, abs=0.01)
    assert res.foot_load[-1].sum() > 20.0                # standing on the tread, not falling
