"""Model figures: PNG files of sensible size, atomic, clear errors for bad shapes."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from fpca_robot.model.plots import (
    PlotError,
    plot_coefficient_plane,
    plot_eigenfunctions,
    plot_spectrum,
)

EIGENVALUES = np.array([6.4, 2.5, 0.6, 0.3, 0.1, 0.05])
T = np.linspace(0.0, 1.0, 50)
MEAN = np.stack([np.sin(2 * np.pi * T), np.cos(2 * np.pi * T), T], axis=1)  # (50, 3)
COMPONENTS = np.stack([np.stack([np.cos(2 * np.pi * (k + 1) * T)] * 3, axis=1)
                       for k in range(4)])  # (4, 50, 3)


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    width, height = struct.unpack(">II", data[16:24])
    return width, height


def assert_sensible_png(path: Path) -> None:
    width, height = png_size(path)
    assert 400 <= width <= 3000 and 300 <= height <= 3000
    assert path.stat().st_size > 10_000  # a drawn figure, not an empty canvas
    assert not list(path.parent.glob(".*.part*")), "temporary file left behind"


def test_spectrum_png(tmp_path: Path) -> None:
    out = plot_spectrum(EIGENVALUES, tmp_path / "fig5" / "spectrum.png", beta=0.95)
    assert out == tmp_path / "fig5" / "spectrum.png"
    assert_sensible_png(out)


def test_eigenfunctions_png(tmp_path: Path) -> None:
    out = plot_eigenfunctions(T, MEAN, COMPONENTS, EIGENVALUES, tmp_path / "fig3.png",
                              dims=[0, 2], n_components=3, dim_labels=["a", "b", "c"])
    assert_sensible_png(out)
    one = plot_eigenfunctions(T, MEAN, COMPONENTS[:1], EIGENVALUES[:1], tmp_path / "one.png")
    width3, height3 = png_size(out)
    width1, height1 = png_size(one)
    assert height3 > height1  # one row per eigen-motion


def test_coefficient_plane_png(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    scores = rng.normal(size=(19, 2))
    labels = ["walk"] * 5 + ["jog"] * 4 + ["shuffle"] * 4 + ["upstairs"] * 3 + ["down"] * 3
    grid = np.stack(np.meshgrid(np.linspace(-2, 2, 4), np.linspace(-1, 1, 3)), -1)
    out = plot_coefficient_plane(scores, labels, grid.reshape(-1, 2), tmp_path / "fig6.png")
    assert_sensible_png(out)
    assert_sensible_png(plot_coefficient_plane(scores, labels, [], tmp_path / "nogrid.png"))


@pytest.mark.parametrize("call, match", [
    (lambda p: plot_spectrum(np.ones((2, 2)), p), r"eigenvalues has shape \(2, 2\)"),
    (lambda p: plot_spectrum([], p), "empty"),
    (lambda p: plot_spectrum([1.0, -0.5], p), "non-negative"),
    (lambda p: plot_spectrum([1.0, np.nan], p), "NaN"),
    (lambda p: plot_spectrum([0.0, 0.0], p), "sum to zero"),
    (lambda p: plot_spectrum([1.0], p, beta=1.5), "beta 1.5"),
    (lambda p: plot_eigenfunctions(T[:-1], MEAN, COMPONENTS, EIGENVALUES, p),
     "t has 49 samples and mean 50"),
    (lambda p: plot_eigenfunctions(T, MEAN, COMPONENTS[:, :, :2], EIGENVALUES, p),
     r"components have shape \(4, 50, 2\), expected \(m, 50, 3\)"),
    (lambda p: plot_eigenfunctions(T, MEAN, COMPONENTS, EIGENVALUES[:2], p),
     "2 eigenvalues for 4 components"),
    (lambda p: plot_eigenfunctions(T, MEAN, COMPONENTS, EIGENVALUES, p, dims=[3]),
     r"dims \[3\]: expected indices in \[0, 2\]"),
    (lambda p: plot_eigenfunctions(T[::-1], MEAN, COMPONENTS, EIGENVALUES, p),
     "strictly increasing"),
    (lambda p: plot_coefficient_plane(np.zeros((3, 3)), ["a"] * 3, [], p),
     r"scores have shape \(3, 3\), expected \(N, 2\)"),
    (lambda p: plot_coefficient_plane(np.zeros((3, 2)), ["a"] * 2, [], p),
     "2 labels for 3 clips"),
    (lambda p: plot_coefficient_plane(np.zeros((3, 2)), ["a"] * 3, np.zeros((2, 3)), p),
     r"grid has shape \(2, 3\)"),
])
def test_bad_shapes_raise_clear_errors_and_write_nothing(tmp_path: Path, call: object,
                                                         match: str) -> None:
    out = tmp_path / "fig.png"
    with pytest.raises(PlotError, match=match):
        call(out)  # type: ignore[operator]
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_failed_plot_keeps_the_previous_file(tmp_path: Path) -> None:
    out = plot_spectrum(EIGENVALUES, tmp_path / "spectrum.png")
    before = out.read_bytes()
    with pytest.raises(PlotError):
        plot_spectrum([np.inf], out)
    assert out.read_bytes() == before


def test_a_failure_while_writing_leaves_no_partial_file(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    from matplotlib.figure import Figure

    out = plot_spectrum(EIGENVALUES, tmp_path / "spectrum.png")
    before = out.read_bytes()

    def broken_savefig(self: Figure, fname: Path, **kwargs: object) -> None:
        Path(fname).write_bytes(b"\x89PNG partial")
        raise OSError("disk full")

    monkeypatch.setattr(Figure, "savefig", broken_savefig)
    with pytest.raises(OSError, match="disk full"):
        plot_spectrum(EIGENVALUES[:3], out)
    assert out.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["spectrum.png"]
