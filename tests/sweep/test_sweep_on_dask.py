"""A sweep on the batch executor (a local Dask cluster) gives the pool's outputs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fpca_robot.cli import main

pytestmark = pytest.mark.timeout(240)


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from fpca_robot.demo.family import generate_family
    from fpca_robot.model.motion_file import save_model
    from fpca_robot.model.motion_model import MotionModel

    path = tmp_path_factory.mktemp("sweep_dask_model") / "model.npz"
    clips = generate_family(families=("walk", "jog"), clips_per_family=3, seed=2)
    save_model(MotionModel.fit(clips, n_components=2), path)
    return path


def test_dask_sweep_writes_the_tables_of_the_in_process_sweep(model: Path,
                                                              tmp_path: Path) -> None:
    common = ["sweep", str(model), "--grid", "2x2", "--no-physics", "--method", "map",
              "--cycles", "1"]
    assert main([*common, "--jobs", "1", "-o", str(tmp_path / "one")]) == 0
    assert main([*common, "--dask", "--jobs", "2", "-o", str(tmp_path / "dask")]) == 0
    one, dask = tmp_path / "one", tmp_path / "dask"
    assert (one / "sweep.csv").read_bytes() == (dask / "sweep.csv").read_bytes()
    a = json.loads((one / "sweep.json").read_text())
    b = json.loads((dask / "sweep.json").read_text())
    assert (a.pop("jobs"), b.pop("jobs")) == (1, 2)
    a.pop("wall_time_s")
    b.pop("wall_time_s")
    assert a == b
