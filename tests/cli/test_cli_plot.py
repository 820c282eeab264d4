"""``fpca-robot plot``: three PNGs from a model file; curves from its basis; bad input."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest

from fpca_robot.cli import main
from fpca_robot.model.figures import FIGURES, family_label, model_curves, sample_grid
from fpca_robot.model.motion_file import load_model, save_model
from fpca_robot.model.motion_model import MotionModel

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def model_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from fpca_robot.demo.family import generate_family

    path = tmp_path_factory.mktemp("plot") / "model.npz"
    save_model(MotionModel.fit(generate_family(clips_per_family=2, seed=4)), path)
    return path


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    return int(width), int(height)


def test_plot_writes_the_three_figures(model_path: Path, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "figs"
    assert main(["plot", str(model_path), "-o", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report) == {"model", "output", "files", "skipped"}
    assert report["skipped"] == []
    assert sorted(p.name for p in out.iterdir()) == sorted(FIGURES.values())
    for name in FIGURES.values():
        width, height = png_size(out / name)
        assert width >= 400 and height >= 300


def test_dims_choose_the_columns_of_the_eigenfunction_figure(model_path: Path,
                                                             tmp_path: Path) -> None:
    assert main(["plot", str(model_path), "-o", str(tmp_path / "a"), "--dims", "0"]) == 0
    assert main(["plot", str(model_path), "-o", str(tmp_path / "b"),
                 "--dims", "0,1,2,3"]) == 0
    narrow = png_size(tmp_path / "a" / FIGURES["eigenfunctions"])[0]
    wide = png_size(tmp_path / "b" / FIGURES["eigenfunctions"])[0]
    assert wide > 2.5 * narrow


def test_curves_come_from_the_basis_and_coefficients(model_path: Path) -> None:
    model = load_model(model_path)
    t, mean, comps = model_curves(model, n=101)
    assert mean.shape == (101, model.pose_dims)
    assert comps.shape == (model.n_components, 101, model.pose_dims)
    # the mean curve is the model's reconstruction with zero coefficients, in reduced space
    np.testing.assert_allclose(mean, model.pose.transform(model.reconstruct([], t)),
                               atol=1e-10)
    # mean + eigenfunction 1 is the reconstruction with alpha_1 = 1
    np.testing.assert_allclose(mean + comps[0],
                               model.pose.transform(model.reconstruct([1.0], t)), atol=1e-10)
    # eigenfunctions are orthonormal in L2 over the normalised cycle
    gram = np.einsum("isd,jsd->ij", comps[:, :-1], comps[:, :-1]) / 100.0
    np.testing.assert_allclose(gram, np.eye(model.n_components), atol=1e-6)


def test_family_labels() -> None:
    assert family_label("walk_003") == "walk"
    assert family_label("dataset-2_run_normal_001") == "run_normal"
    assert family_label("/data/dataset-2_walk_elderly_012.bvh") == "walk_elderly"
    assert family_label("walk_long_002[30:95]") == "walk_long"
    assert family_label("upstairs") == "upstairs"


def test_sample_grid_spans_the_clips() -> None:
    scores = np.array([[-1.0, -2.0], [3.0, 2.0], [0.0, 0.0]])
    grid = sample_grid(scores)
    assert grid.shape == (12, 2)
    assert grid[:, 0].min() > -1.0 and grid[:, 0].max() < 3.0
    assert grid[:, 1].min() > -2.0 and grid[:, 1].max() < 2.0


@pytest.mark.parametrize("extra, message", [
    (["--dims", "0,99"], "dims"),
    (["--dims", "a,b"], "comma-separated integers"),
])
def test_bad_dims_exit_2_and_write_nothing(model_path: Path, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str],
                                           extra: list[str], message: str) -> None:
    out = tmp_path / "figs"
    assert main(["plot", str(model_path), "-o", str(out), *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists() or list(out.iterdir()) == []


def test_bad_model_files_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plot", str(tmp_path / "missing.npz"), "-o", str(tmp_path / "f")]) == 2
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"PK\x03\x04 not really a zip")
    assert main(["plot", str(corrupt), "-o", str(tmp_path / "f")]) == 2
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, x=np.arange(3))
    assert main(["plot", str(foreign), "-o", str(tmp_path / "f")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 3 and "Traceback" not in err
    assert not (tmp_path / "f").exists()


def test_output_that_is_a_file_exits_2(model_path: Path, tmp_path: Path) -> None:
    taken = tmp_path / "taken.png"
    taken.write_text("x")
    assert main(["plot", str(model_path), "-o", str(taken)]) == 2
    assert taken.read_text() == "x"


def test_help_teaches(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["plot", "--help"])
    text = capsys.readouterr().out
    assert "Fig. 5" in text and "examples:" in text and "--dims" in text
