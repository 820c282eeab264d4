"""Fuzzing model files (``info`` and ``synth``): mutated bytes and hostile values.

Same promises as :mod:`test_fuzz_inputs`: exit status 2 (or 0 for a mutation that left a
valid model), one error line, no traceback, the destination untouched, no temporary file.
"""

from __future__ import annotations

import io
import tempfile
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tests_fuzz_models_seed import model_file

from fpca_robot.cli import main

DEST_TEXT = "destination before the run\n"


@pytest.fixture(scope="module")
def model_bytes(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    return model_file(tmp_path_factory.mktemp("model")).read_bytes()


def check_model(data: bytes, *, must_fail: bool) -> str:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        model = folder / "m.npz"
        model.write_bytes(data)
        dest = folder / "new.bvh"
        dest.write_text(DEST_TEXT)
        messages = []
        for argv in (["info", str(model), "--json"],
                     ["synth", str(model), "--coef", "0.5", "--duration", "1", "-o",
                      str(dest)]):
            out, err = io.StringIO(), io.StringIO()
            with redirect_stdout(out), redirect_stderr(err):
                code = main(argv)
            errors = [line for line in err.getvalue().splitlines() if ": error: " in line]
            assert code in ((2,) if must_fail else (0, 2)), (argv[0], code, err.getvalue())
            if code == 2:
                assert len(errors) == 1, err.getvalue()
                assert dest.read_text() == DEST_TEXT
                messages.append(errors[0])
        assert sorted(p.name for p in folder.iterdir()) == ["m.npz", "new.bvh"]
        return " | ".join(messages)


def test_the_seed_model_is_valid(model_bytes: bytes) -> None:
    assert check_model(model_bytes, must_fail=False) == ""


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                 HealthCheck.data_too_large])
@given(edits=st.lists(st.tuples(st.floats(0.0, 1.0, exclude_max=True), st.integers(0, 255)),
                      min_size=1, max_size=10),
       cut=st.one_of(st.none(), st.floats(0.0, 1.0)))
def test_mutated_models(model_bytes: bytes, edits: list[tuple[float, int]],
                        cut: float | None) -> None:
    buf = bytearray(model_bytes)
    for where, value in edits:
        buf[int(where * len(buf))] = value
    if cut is not None:
        buf = buf[:int(cut * len(buf))]
    check_model(bytes(buf), must_fail=False)


def _with(model_bytes: bytes, **changes: object) -> bytes:
    with np.load(io.BytesIO(model_bytes)) as data:
        arrays = {k: data[k] for k in data.files}
    for key, change in changes.items():
        arrays[key] = change(arrays[key]) if callable(change) else change  # type: ignore[assignment]
    buf = io.BytesIO()
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    return buf.getvalue()


@pytest.mark.parametrize("case", ["nan eigenvalue", "negative eigenvalue", "clip_fps 0"])
def test_hostile_model_values_are_refused(model_bytes: bytes, case: str) -> None:
    with np.load(io.BytesIO(model_bytes)) as data:
        files = data.files
    if case == "clip_fps 0":
        key = next(k for k in files if "fps" in k)
        data = _with(model_bytes, **{key: lambda a: a * 0})
    else:
        key = next(k for k in files if "eigenvalue" in k)
        bad = np.nan if case == "nan eigenvalue" else -1.0

        def poison(a: np.ndarray) -> np.ndarray:
            a = a.astype(float).copy()
            a.reshape(-1)[0] = bad
            return a

        data = _with(model_bytes, **{key: poison})
    message = check_model(data, must_fail=True)
    assert "m.npz" in message, message
