"""``fpca-robot robot``: the table, the JSON, and one-line errors with exit status 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from fpca_robot.cli import main
from fpca_robot.robot.config_toml import CONFIG_DIR
from sim.model import ROBOT_XML


def test_table_lists_every_joint(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["robot"]) == 0
    out = capsys.readouterr().out
    assert "robot op3" in out and "model check: ok" in out
    assert "2000000 bit/s" in out and "125 Hz" in out
    line = next(x for x in out.splitlines() if x.startswith("l_knee"))
    assert line.split()[:5] == ["l_knee", "14", "XM430-W350", "-0.314", "2.199"]


def test_json_has_stable_keys(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["robot", str(CONFIG_DIR / "op3.toml"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert {"robot", "config", "mjcf", "scene", "bus", "joints", "maps", "model_check",
            "total_mass_kg"} <= set(doc)
    assert doc["model_check"] == "ok" and 3.0 < doc["total_mass_kg"] < 3.5
    assert [j["id"] for j in doc["joints"]] == list(range(1, 21))
    assert doc["joints"][12]["name"] == "r_knee" and doc["joints"][12]["max_rad"] == 0.314


def _config_with_mjcf(tmp_path: Path, mjcf_text: str) -> Path:
    (tmp_path / "robot.xml").write_text(mjcf_text)
    text = (CONFIG_DIR / "op3.toml").read_text()
    text = text.replace('mjcf = "package://sim/robot.xml"', 'mjcf = "robot.xml"')
    text = text.replace('scene = "package://sim/scene.xml"\n', "")
    path = tmp_path / "robot.toml"
    path.write_text(text)
    return path


def test_mismatching_mjcf_is_a_one_line_error(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    text = ROBOT_XML.read_text().replace('range="-2.199 0.314"', 'range="-2.0 0.314"')
    assert main(["robot", str(_config_with_mjcf(tmp_path, text))]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    err = captured.err.strip()
    assert "\n" not in err and err.startswith("fpca-robot robot: error:")
    assert "joint r_knee range [-2, 0.314] in the model, expected [-2.199, 0.314]" in err


def test_missing_actuator_is_reported(tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    text = ROBOT_XML.read_text().replace('<position class="op3" name="l_el" joint="l_el"/>', "")
    assert main(["robot", str(_config_with_mjcf(tmp_path, text))]) == 2
    assert "no actuator named after joint(s) l_el" in capsys.readouterr().err


def test_bad_config_exits_2_without_traceback(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text((CONFIG_DIR / "op3.toml").read_text().replace("id = 14\n", "id = 13\n"))
    out = subprocess.run([sys.executable, "-m", "fpca_robot", "robot", str(path)],
                         capture_output=True, text=True)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr and len(out.stderr.strip().splitlines()) == 1
    assert "[joints.l_knee] id: 13 is already the id of joint r_knee" in out.stderr


def test_help_teaches() -> None:
    out = subprocess.run([sys.executable, "-m", "fpca_robot", "robot", "--help"],
                         capture_output=True, text=True, check=True).stdout
    assert "examples:" in out and "--json" in out and "configs/template.toml" in out
