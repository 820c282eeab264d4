"""Huge but finite numbers in a model file are refused in one line naming the field.

A model whose mean, scores or offsets hold 1e308 once leaked numpy overflow warnings and
ended in "synthesized: rotations contain NaN" (no file named), or wrote a BVH with 1e308
offsets. Every float field of both model kinds (``fit``'s and ``robot-fit``'s) is tried.
"""

from __future__ import annotations

import io
import warnings
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pytest

from fpca_robot.cli import main

DATA = Path(__file__).resolve().parents[1] / "model" / "data"
MODELS = {"motion": DATA / "motion_model_v1.npz", "robot": DATA / "robot_model_v1.npz"}


def _float_fields(kind: str) -> list[tuple[str, str]]:
    with np.load(MODELS[kind]) as data:
        return [(kind, k) for k in data.files if data[k].dtype.kind == "f" and data[k].size]


CASES = _float_fields("motion") + _float_fields("robot")


def _run(argv: list[str]) -> tuple[int, list[str], str]:
    err = io.StringIO()
    with redirect_stdout(io.StringIO()), redirect_stderr(err), warnings.catch_warnings():
        warnings.simplefilter("error")
        code = main(argv)
    return code, [line for line in err.getvalue().splitlines() if ": error: " in line], \
        err.getvalue()


@pytest.mark.parametrize(("kind", "field"), CASES, ids=[f"{k}-{f}" for k, f in CASES])
def test_a_huge_value_in_any_field_is_refused(kind: str, field: str, tmp_path: Path) -> None:
    with np.load(MODELS[kind]) as data:
        arrays = {k: data[k] for k in data.files}
    value = np.array(arrays[field], dtype=np.float64, copy=True)
    value.flat[-1] = -1e300
    arrays[field] = value
    path = tmp_path / "model.npz"
    np.savez(path, **arrays)
    out = tmp_path / "out.bvh"
    synth = ["synth", str(path), "--coef", "0.5", "-o", str(out)] if kind == "motion" else \
        ["robot-synth", str(path), "--coef", "0.5", "-o", str(tmp_path / "out.npz")]
    for argv in (["info", str(path)], synth):
        code, errors, err = _run(argv)
        assert code == 2 and len(errors) == 1 and "Traceback" not in err, err
        index = np.unravel_index(value.size - 1, value.shape) if value.ndim else ()
        where = f"[{', '.join(str(int(i)) for i in index)}]" if value.ndim else ""
        assert f"{path}: field {field}{where} is -1e+300, beyond +-1e+06" in errors[0], errors
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.npz"]
