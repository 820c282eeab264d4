"""The per-clip task, the robot bundle and the results store, in this process."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import pytest
from batch.batch_clips import write_broken, write_clips

from fpca_robot.batch.options import BatchError, BatchOptions, sha256_hex
from fpca_robot.batch.robot_bundle import bundle_robot, load_bundle
from fpca_robot.batch.store import NAMES, ResultStore, read_runs
from fpca_robot.batch.task import run_clip


@pytest.fixture(scope="module")
def clips(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    return write_clips(tmp_path_factory.mktemp("clips"))


@pytest.fixture(scope="module")
def bundle():  # type: ignore[no-untyped-def]
    return bundle_robot("op3")


def test_bundle_carries_the_mjcf_and_loads_from_its_own_folder(bundle) -> None:  # type: ignore[no-untyped-def]
    from fpca_robot.robot import load_robot

    names = [name for name, _ in bundle.files]
    assert bundle.mjcf in names and bundle.scene in names
    assert bundle.digest == bundle_robot("op3").digest
    config = load_bundle(bundle)
    original = load_robot("op3")
    assert config.mjcf.is_file() and config.scene is not None and config.scene.is_file()
    assert config.mjcf.parent != original.mjcf.parent  # written anew, not the client's
    assert config.mjcf.read_bytes() == original.mjcf.read_bytes()
    assert config.joint_names == original.joint_names
    assert load_bundle(bundle) is config  # once per process


def test_options_digest_follows_options_and_robot() -> None:
    a = BatchOptions().digest("r1")
    assert a == BatchOptions().digest("r1")
    assert a != BatchOptions(time_scale=True).digest("r1")
    assert a != BatchOptions().digest("r2")
    with pytest.raises(BatchError, match="method 'fk'"):
        BatchOptions(method="fk")


def test_run_clip_record(clips: list[Path], bundle) -> None:  # type: ignore[no-untyped-def]
    data = clips[0].read_bytes()
    rec = run_clip(str(clips[0]), data, bundle, BatchOptions(physics=False))
    assert set(rec) <= set(NAMES)
    assert rec["status"] in ("passed", "failed") and rec["error"] is None
    assert rec["clip_sha256"] == sha256_hex(data)
    assert rec["options_sha256"] == BatchOptions(physics=False).digest(bundle.digest)
    report = json.loads(rec["report"])
    assert report["passed"] == (rec["status"] == "passed")
    assert rec["hard_failures"] == ",".join(report["hard_failures"])
    assert rec["frames"] == report["frames"] and rec["convention"] == "builtin"
    assert rec["physics_seconds"] is None and report["physics"] is None
    assert rec["speed_m_s"] > 0 and rec["seconds"] > 0


def test_broken_clip_is_an_error_record(tmp_path: Path, clips: list[Path], bundle) -> None:  # type: ignore[no-untyped-def]
    broken = write_broken(tmp_path, clips[0])
    rec = run_clip(str(broken), broken.read_bytes(), bundle, BatchOptions(physics=False))
    assert rec["status"] == "error"
    assert rec["error"].startswith(f"{broken}:") and "truncated" in rec["error"]
    assert rec["report"] is None
    rec = run_clip("x.bvh", b"not a bvh at all", bundle, BatchOptions())
    assert rec["status"] == "error" and rec["error"].startswith("x.bvh")


def test_store_is_wal_and_refuses_a_second_result(tmp_path: Path) -> None:
    db = tmp_path / "r.sqlite"
    rec = {"clip_path": "a.bvh", "clip_sha256": "a" * 64, "options_sha256": "o" * 64,
           "status": "passed", "seconds": 1.5}
    with ResultStore(db) as store:
        store.put(rec)
        with pytest.raises(BatchError, match="second result for a.bvh"):
            store.put(rec)
        store.put({**rec, "status": "failed"}, replace=True)
        assert store.done_keys("o" * 64) == {"a" * 64}
        assert store.done_keys("o" * 64, ("passed",)) == set()
        with pytest.raises(BatchError, match="unknown columns"):
            store.put({**rec, "colour": 1})
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    con.close()
    (row,) = read_runs(db)
    assert row["status"] == "failed" and row["seconds"] == 1.5


def test_store_refuses_other_files(tmp_path: Path) -> None:
    text = tmp_path / "notes.sqlite"
    text.write_text("just some text, long enough to not be a database header " * 4)
    with pytest.raises(BatchError, match="not a results database"):
        ResultStore(text)
    with pytest.raises(BatchError, match="no such results database"):
        list(read_runs(tmp_path / "missing.sqlite"))


def test_readme_documents_every_column() -> None:
    from batch.batch_clips import REPO

    readme = (REPO / "README.md").read_text(encoding="utf-8")
    for name in NAMES:
        assert f"| `{name}` |" in readme, name
