"""`patchtree batch`: one JSON line per object, failures recorded, resumable, torn lines repaired, Ray."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from patchtree_jax.batch import BatchOptions, read_done, run_batch
from patchtree_jax.mesh import asset_path

# A coarse tree (at most 30 leaves) keeps each plan to a few hundred kernel evaluations.
FAST = BatchOptions(fingers=3, leaf_budget=30)


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    data = tmp_path / "objects"
    data.mkdir()
    shutil.copy(asset_path("pebble"), data / "pebble.ply")
    (data / "broken.obj").write_text("this is not a mesh\nv 1 2\nf 1 2 3 4 5\n")
    (data / "notes.txt").write_text("ignored: not a mesh suffix")
    return data


def _lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_batch_records_each_object_and_resumes(folder: Path, tmp_path: Path) -> None:
    out = tmp_path / "results.jsonl"
    summary = run_batch(folder, out, FAST, workers=1)
    assert (summary.total, summary.skipped, summary.ok, summary.failed) == (2, 0, 1, 1)
    records = {r["object"]: r for r in _lines(out)}
    assert set(records) == {"pebble.ply", "broken.obj"}
    assert records["broken.obj"]["status"] == "error"
    assert "broken.obj" in records["broken.obj"]["error"]
    good = records["pebble.ply"]
    assert good["status"] == "ok"
    assert len(good["plan"]["contacts"]) == 3
    assert good["plan"]["quality_gstar"] >= good["plan"]["quality_g0"] > 0

    # A second run skips everything already recorded, and adds nothing.
    again = run_batch(folder, out, FAST, workers=1)
    assert (again.skipped, again.ok, again.failed) == (2, 0, 0)
    assert len(_lines(out)) == 2


def test_torn_last_line_is_dropped_and_redone(folder: Path, tmp_path: Path) -> None:
    out = tmp_path / "results.jsonl"
    out.write_text('{"object": "broken.obj", "status": "error", "error": "x"}\n{"object": "pebble.ply", "sta')
    done = read_done(out)
    assert set(done) == {"broken.obj"}
    assert out.read_text().endswith("\n")  # the torn tail was cut off
    summary = run_batch(folder, out, FAST, workers=1)
    assert (summary.skipped, summary.ok) == (1, 1)
    assert [r["object"] for r in _lines(out)] == ["broken.obj", "pebble.ply"]


def test_cli_batch_json_and_bad_folder(folder: Path, tmp_path: Path) -> None:
    out = tmp_path / "cli.jsonl"
    cmd = [
        sys.executable,
        "-m",
        "patchtree_jax.cli",
        "batch",
        str(folder),
        "--out",
        str(out),
        "--workers",
        "1",
    ]
    done = subprocess.run([*cmd, "--json"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert (summary["ok"], summary["failed"]) == (1, 1)
    missing = subprocess.run(
        [sys.executable, "-m", "patchtree_jax.cli", "batch", str(tmp_path / "nope"), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert missing.returncode != 0
    assert len(missing.stderr.strip().splitlines()) == 1 and "nope" in missing.stderr


def test_batch_on_a_local_ray_instance(folder: Path, tmp_path: Path) -> None:
    pytest.importorskip("ray", reason="the optional 'ray' extra is not installed")
    (folder / "broken.obj").unlink()
    out = tmp_path / "ray.jsonl"
    summary = run_batch(
        folder,
        out,
        FAST,
        ray_address="local",
        ray_init_kwargs={"num_cpus": 1, "include_dashboard": False, "log_to_driver": False},
    )
    assert (summary.ok, summary.failed) == (1, 0)
    (record,) = _lines(out)
    assert record["status"] == "ok" and len(record["plan"]["contacts"]) == 3
