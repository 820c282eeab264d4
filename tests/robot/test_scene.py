"""One compiled scene per robot description: shared models, one config check everywhere."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from fpca_robot.cli import main
from fpca_robot.demo.family import generate_clip
from fpca_robot.motion.bvh import write_bvh
from fpca_robot.robot import load_robot
from fpca_robot.robot.config_toml import CONFIG_DIR
from fpca_robot.robot.scene import compiled, robot_scene
from sim.errors import ModelMismatchError
from sim.model import ROBOT_XML, SCENE_XML


def test_each_variant_is_compiled_once_and_again_when_the_file_changes(tmp_path: Path) -> None:
    shutil.copy(ROBOT_XML, tmp_path / "robot.xml")
    scene = tmp_path / "scene.xml"
    shutil.copy(SCENE_XML, scene)
    first = compiled(scene)
    assert compiled(scene) is first
    fixed, stand = compiled(scene, "fixed_base"), compiled(scene, "stand")
    assert fixed is not first and stand is not first
    assert fixed.nq == first.nq - 7                      # the free joint removed
    assert stand.neq == first.neq + 1 and stand.nmocap == first.nmocap + 1
    stamp = scene.stat().st_mtime_ns
    scene.write_text(scene.read_text())
    os.utime(scene, ns=(stamp + 10**9, stamp + 10**9))
    assert compiled(scene) is not first


def test_the_scene_is_shared_by_validation_and_retargeting() -> None:
    robot = load_robot("op3")
    scene = robot_scene(robot)
    assert scene.scene is robot_scene(robot).scene
    assert scene.fixed_base is compiled(robot.mjcf_path, "fixed_base")


def _config_with_axis(tmp_path: Path) -> Path:
    text = (CONFIG_DIR / "op3.toml").read_text()
    start = text.index("[joints.r_knee]")
    axis = text.index("axis", start)
    end = text.index("\n", axis)
    text = text[:axis] + "axis = [1, 0, 0]" + text[end:]
    text = text.replace('"package://sim/', f'"{ROBOT_XML.parent}/')
    path = tmp_path / "axis.toml"
    path.write_text(text)
    return path


def test_an_axis_the_mjcf_disagrees_with_is_refused_by_every_command(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = _config_with_axis(tmp_path)
    with pytest.raises(ModelMismatchError, match="r_knee"):
        robot_scene(load_robot(config))
    clip = tmp_path / "walk.bvh"
    write_bvh(generate_clip("walk", seed=0, n_cycles=1, fps=30.0), clip)
    traj = tmp_path / "walk.npz"
    for argv in (["robot", str(config)],
                 ["retarget", str(clip), "--robot", str(config), "-o", str(traj)]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert "r_knee" in err and "axis" in err and "\n" not in err.strip()
        assert not traj.exists()
    assert main(["retarget", str(clip), "--robot", "op3", "-o", str(traj)]) == 0
    capsys.readouterr()
    assert main(["validate", str(traj), "--robot", str(config), "--no-physics"]) == 2
    err = capsys.readouterr().err
    assert "r_knee" in err and "axis" in err
    assert np.isfinite(load_robot("op3").velocity_limits()).all()
