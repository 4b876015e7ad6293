"""`patchtree batch`: one JSON line per object, failures recorded, resumable, torn lines repaired, Ray,
per-object time limits."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from patchtree_jax.batch import BatchOptions, read_done, result_options, run_batch
from patchtree_jax.errors import ParameterError
from patchtree_jax.mesh import asset_path

sys.path.insert(0, str(Path(__file__).parent))
from batch_stand_ins import hang_if_slow, report_caches  # noqa: E402  (workers import them by this name)
from conftest import requires_cxx  # noqa: E402

# A coarse tree (at most 30 leaves) keeps each plan to a few hundred kernel evaluations.
FAST = BatchOptions(fingers=3, leaf_budget=30)
#: The tests that plan pebble.ply with FAST run one after another on one pytest-xdist worker: the later
#: ones' batch workers load the first one's compiled programs from the shared compilation cache, instead
#: of two workers compiling the same programs at once (85 s each, cold, on a 2-core CPU).
plans_pebble = pytest.mark.xdist_group("plans-pebble")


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


@pytest.fixture
def slow_folder(tmp_path: Path) -> Path:
    data = tmp_path / "fake"
    data.mkdir()
    for name in ("a_slow", "b_fast", "c_fast"):
        (data / f"{name}.ply").write_text("not read: hang_if_slow stands in for the planner\n")
    return data


def _gone(pid: int, wait_s: float = 0.0) -> bool:
    """Whether no process has this id (waiting up to wait_s for it to go)."""
    deadline = time.monotonic() + wait_s
    while True:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.1)


@plans_pebble
def test_batch_records_each_object_and_resumes(folder: Path, tmp_path: Path) -> None:
    out = tmp_path / "results.jsonl"
    summary = run_batch(folder, out, FAST, workers=1)
    assert (summary.total, summary.skipped, summary.ok, summary.failed) == (2, 0, 1, 1)
    assert summary.failed_objects == ("broken.obj",)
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
    assert (again.skipped, again.ok, again.failed, again.failed_objects) == (2, 0, 0, ())
    assert len(_lines(out)) == 2


@requires_cxx
@plans_pebble
def test_batch_kernel_option_reaches_the_planner(folder: Path, tmp_path: Path) -> None:
    """``kernel="c"`` plans with the fused C++ kernel (recorded in params) and finds the XLA kernel's
    grasp: the same contacts, the quality within the kernels' float32 tolerance."""
    from dataclasses import replace

    plans = {}
    for kernel in ("jax", "c"):
        out = tmp_path / f"{kernel}.jsonl"
        # devices=1 (--devices 1) reaches the planner's evaluator too: it once stopped every object with
        # a TypeError, plan() having no such argument
        devices = 1 if kernel == "jax" else None
        run_batch(folder, out, replace(FAST, kernel=kernel, devices=devices), workers=1)
        record = {r["object"]: r for r in _lines(out)}["pebble.ply"]
        assert record["status"] == "ok", record.get("error")
        plans[kernel] = record["plan"]
        assert plans[kernel]["params"]["kernel"] == kernel
    jax_plan, c_plan = plans["jax"], plans["c"]
    assert [c["vertex"] for c in c_plan["contacts"]] == [c["vertex"] for c in jax_plan["contacts"]]
    assert c_plan["quality_gstar"] == pytest.approx(jax_plan["quality_gstar"], rel=1e-3)


@plans_pebble
def test_torn_last_line_is_dropped_and_redone(folder: Path, tmp_path: Path) -> None:
    out = tmp_path / "results.jsonl"
    out.write_text('{"object": "broken.obj", "status": "error", "error": "x"}\n{"object": "pebble.ply", "sta')
    done = read_done(out)
    assert set(done) == {"broken.obj"}
    assert out.read_text().endswith("\n")  # the torn tail was cut off
    summary = run_batch(folder, out, FAST, workers=1)
    assert (summary.skipped, summary.ok) == (1, 1)
    assert [r["object"] for r in _lines(out)] == ["broken.obj", "pebble.ply"]


def test_torn_last_line_of_stand_ins_is_cut_and_the_object_redone(slow_folder: Path, tmp_path: Path) -> None:
    out = tmp_path / "torn.jsonl"
    kept = '{"object": "a_slow.ply", "status": "timeout"}\n{"object": "b_fast.ply", "status": "ok"}\n'
    out.write_text(kept + '{"object": "c_fast.ply", "sta')
    summary = run_batch(slow_folder, out, workers=1, process_fn=hang_if_slow)
    assert (summary.total, summary.skipped, summary.ok, summary.failed) == (3, 2, 1, 0)
    assert out.read_text().startswith(kept)  # the two whole lines are kept byte for byte
    assert [(r["object"], r["status"]) for r in _lines(out)] == [
        ("a_slow.ply", "timeout"),
        ("b_fast.ply", "ok"),
        ("c_fast.ply", "ok"),
    ]


def test_whole_last_line_without_its_newline_is_kept(slow_folder: Path, tmp_path: Path) -> None:
    out = tmp_path / "no_newline.jsonl"
    out.write_text('{"object": "a_slow.ply", "status": "timeout"}\n{"object": "b_fast.ply", "status": "ok"}')
    summary = run_batch(slow_folder, out, workers=1, process_fn=hang_if_slow)
    assert (summary.skipped, summary.ok) == (2, 1)  # only c_fast ran; b_fast's line was not dropped
    assert [r["object"] for r in _lines(out)] == ["a_slow.ply", "b_fast.ply", "c_fast.ply"]


@pytest.mark.parametrize(
    ("damaged", "message"),
    [
        ('{"object": "b_fast.ply", "sta', "line 2 is not valid JSON"),
        ("[1, 2]", "line 2 is not a batch record"),
    ],
)
def test_damaged_line_before_the_last_is_refused_and_the_file_left_alone(
    slow_folder: Path, tmp_path: Path, damaged: str, message: str
) -> None:
    out = tmp_path / "damaged.jsonl"
    out.write_text(
        '{"object": "a_slow.ply", "status": "timeout"}\n'
        + damaged
        + '\n{"object": "c_fast.ply", "status": "ok"}\n'
    )
    before = out.read_bytes()
    with pytest.raises(ParameterError, match=message):
        run_batch(slow_folder, out, workers=1, process_fn=hang_if_slow)
    assert out.read_bytes() == before
    with pytest.raises(ParameterError, match=message):
        read_done(out)
    assert out.read_bytes() == before


def test_cli_refuses_a_damaged_middle_line_in_one_line(slow_folder: Path, tmp_path: Path) -> None:
    out = tmp_path / "damaged.jsonl"
    out.write_bytes(
        b'{"object": "a_slow.ply", "status": "ok"}\n\xff\xfe\n{"object": "b_fast.ply", "status": "ok"}\n'
    )
    before = out.read_bytes()
    cmd = [sys.executable, "-m", "patchtree_jax.cli", "batch", str(slow_folder), "--out", str(out), "--json"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stdout == ""
    (line,) = done.stderr.strip().splitlines()
    assert f"{out}: line 2 is not valid JSON" in line
    assert out.read_bytes() == before


def test_last_line_of_an_object_decides_what_retry_failed_reruns(slow_folder: Path, tmp_path: Path) -> None:
    out = tmp_path / "retried.jsonl"
    out.write_text(
        '{"object": "a_slow.ply", "status": "timeout"}\n'  # failed, then retried and ok: done
        '{"object": "b_fast.ply", "status": "ok"}\n'
        '{"object": "a_slow.ply", "status": "ok"}\n'
        '{"object": "c_fast.ply", "status": "ok"}\n'
        '{"object": "c_fast.ply", "status": "error", "error": "x"}\n'  # last says failed: rerun
    )
    assert {k: r["status"] for k, r in read_done(out).items()} == {
        "a_slow.ply": "ok",
        "b_fast.ply": "ok",
        "c_fast.ply": "error",
    }
    summary = run_batch(slow_folder, out, workers=1, retry_failed=True, process_fn=hang_if_slow)
    assert (summary.skipped, summary.ok, summary.failed) == (2, 1, 0)  # a_slow (would hang) did not run
    assert [r["object"] for r in _lines(out)][-1] == "c_fast.ply" and _lines(out)[-1]["status"] == "ok"


@plans_pebble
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
        "--leaf-budget",
        "30",  # as FAST: the default tree takes minutes per object on a loaded 2-core CPU
    ]
    done = subprocess.run([*cmd, "--json"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert (summary["ok"], summary["failed"], summary["failed_objects"]) == (1, 1, ["broken.obj"])
    missing = subprocess.run(
        [sys.executable, "-m", "patchtree_jax.cli", "batch", str(tmp_path / "nope"), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert missing.returncode != 0
    assert len(missing.stderr.strip().splitlines()) == 1 and "nope" in missing.stderr


@pytest.mark.slow  # a local Ray instance: 90 s of a cold CI run (pytest -m slow)
@pytest.mark.xdist_group("ray")  # one local Ray instance at a time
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


@pytest.mark.parametrize("workers", [1, 2])
def test_time_limit_records_a_timeout_stops_the_worker_and_goes_on(
    slow_folder: Path, tmp_path: Path, workers: int
) -> None:
    out = tmp_path / "limited.jsonl"
    summary = run_batch(slow_folder, out, workers=workers, time_limit=1.0, process_fn=hang_if_slow)
    assert (summary.total, summary.ok, summary.failed, summary.timed_out) == (3, 2, 1, 1)
    assert summary.failed_objects == ("a_slow.ply",)
    records = {r["object"]: r for r in _lines(out)}
    assert set(records) == {"a_slow.ply", "b_fast.ply", "c_fast.ply"}
    slow = records["a_slow.ply"]
    assert slow["status"] == "timeout" and slow["time_limit"] == 1.0
    assert "time limit" in slow["error"] and slow["seconds"] >= 1.0
    assert records["b_fast.ply"]["status"] == records["c_fast.ply"]["status"] == "ok"
    # The hung worker was terminated and reaped: no process is left sleeping in the background.
    hung = int((slow_folder / "a_slow.pid").read_text())
    assert _gone(hung)
    if workers == 1:  # the objects after the timeout ran in a fresh worker
        assert records["b_fast.ply"]["pid"] != hung


def _stand_in_batch(*args: str) -> subprocess.CompletedProcess:
    """``patchtree batch ARGS`` with hang_if_slow standing in for the planner."""
    script = Path(__file__).with_name("batch_stand_ins.py")
    env = {**os.environ, "PATCHTREE_JAX_CACHE": "off"}  # no JAX import in the parent or the workers
    return subprocess.run(
        [sys.executable, str(script), *args], capture_output=True, text=True, env=env, timeout=120
    )


@pytest.mark.parametrize("workers", [1, 2])
def test_summary_counts_and_names_the_failed_objects(tmp_path: Path, workers: int) -> None:
    data = tmp_path / "objects"
    data.mkdir()
    for name in ("a_fast", "b_bad", "c_fast", "d_fast", "e_bad"):
        (data / f"{name}.ply").write_text("not read: hang_if_slow stands in for the planner\n")
    out = tmp_path / "summary.jsonl"
    out.write_text('{"object": "d_fast.ply", "status": "ok"}\n{"object": "e_bad.ply", "status": "error"}\n')
    first = _stand_in_batch(str(data), "--out", str(out), "--workers", str(workers), "--json")
    assert first.returncode == 0, first.stderr
    summary = json.loads(first.stdout)  # stdout is the JSON object only, the progress goes to stderr
    assert "objects:" in first.stderr and "3/3" in first.stderr
    assert {k: summary[k] for k in ("total", "skipped", "ok", "failed", "timed_out", "failed_objects")} == {
        "total": 5,
        "skipped": 2,  # d_fast and e_bad, recorded before
        "ok": 2,
        "failed": 1,
        "timed_out": 0,
        "failed_objects": ["b_bad.ply"],  # not e_bad, which did not run
    }
    bad = {r["object"]: r for r in _lines(out)}["b_bad.ply"]
    assert bad["status"] == "error" and "b_bad.ply is bad" in bad["error"]
    retried = _stand_in_batch(str(data), "--out", str(out), "--workers", str(workers), "--retry-failed")
    assert retried.returncode == 0, retried.stderr
    human = dict(line.split(": ", 1) for line in retried.stdout.strip().splitlines())
    assert (human["skipped"], human["ok"], human["failed"]) == ("3", "0", "2")
    assert human["failed_objects"] == "['b_bad.ply', 'e_bad.ply']"
    quiet = _stand_in_batch(str(data), "--out", str(out), "--workers", str(workers), "--json", "--quiet")
    assert quiet.returncode == 0 and quiet.stderr == ""
    assert json.loads(quiet.stdout)["skipped"] == 5


def _pid_in(path: Path, wait_s: float) -> int:
    """The process id a stand-in wrote to ``path``, waiting up to wait_s for it."""
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        if path.exists() and path.read_text().strip():
            return int(path.read_text())
        time.sleep(0.1)
    raise AssertionError(f"no process id in {path} after {wait_s} s")


@pytest.mark.parametrize(
    ("signum", "workers"), [(signal.SIGTERM, 2), (signal.SIGINT, 2), (signal.SIGTERM, 1)]
)
def test_a_signal_stops_the_workers_and_leaves_whole_lines(tmp_path: Path, signum: int, workers: int) -> None:
    """SIGTERM or SIGINT to the command (only: not to its process group) terminates and reaps its
    hung workers, exits 128 + the signal with one line, and leaves the finished object's line whole."""
    data = tmp_path / "objects"
    data.mkdir()
    for name in ("a_fast", "b_slow", "c_slow"):
        (data / f"{name}.ply").write_text("not read: hang_if_slow stands in for the planner\n")
    out = tmp_path / "signalled.jsonl"
    script = Path(__file__).with_name("batch_stand_ins.py")
    command = [
        sys.executable,
        str(script),
        str(data),
        "--out",
        str(out),
        "--workers",
        str(workers),
        "--quiet",
    ]
    env = {**os.environ, "PATCHTREE_JAX_CACHE": "off"}  # no JAX import in the parent or the workers
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        hung = [_pid_in(data / f"{name}.pid", 60.0) for name in ("b_slow", "c_slow")[:workers]]
        proc.send_signal(signum)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 128 + signum, stderr
    (line,) = stderr.strip().splitlines()
    assert signal.Signals(signum).name in line and str(out) in line and "1 ok" in line
    assert stdout == ""
    if workers > 1:
        assert proc.pid not in hung
        for pid in hung:
            assert _gone(pid, wait_s=5.0), f"worker {pid} outlived the batch command"
    assert out.read_text().endswith("\n")
    assert [(r["object"], r["status"]) for r in _lines(out)] == [("a_fast.ply", "ok")]


def test_resume_treats_a_timeout_as_done_unless_retry_failed(slow_folder: Path, tmp_path: Path) -> None:
    out = tmp_path / "resume.jsonl"
    out.write_text(
        '{"object": "a_slow.ply", "status": "timeout", "time_limit": 1.0, "error": "x"}\n'
        '{"object": "b_fast.ply", "status": "ok"}\n'
    )
    again = run_batch(slow_folder, out, workers=1, time_limit=1.0, process_fn=hang_if_slow)
    assert (again.skipped, again.ok, again.timed_out) == (2, 1, 0)  # only c_fast ran
    retried = run_batch(
        slow_folder, out, workers=1, time_limit=1.0, retry_failed=True, process_fn=hang_if_slow
    )
    assert (retried.skipped, retried.ok, retried.timed_out) == (2, 0, 1)  # a_slow ran again
    assert [r["object"] for r in _lines(out)] == ["a_slow.ply", "b_fast.ply", "c_fast.ply", "a_slow.ply"]


def test_time_limit_must_be_positive(slow_folder: Path, tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="time limit"):
        run_batch(slow_folder, tmp_path / "x.jsonl", time_limit=0.0, process_fn=hang_if_slow)
    assert not (tmp_path / "x.jsonl").exists()


def test_cli_time_limit_on_real_meshes(folder: Path, tmp_path: Path) -> None:
    """A limit far below what planning takes: every object is a timeout line, the run still ends."""
    out = tmp_path / "cli_limited.jsonl"
    cmd = [sys.executable, "-m", "patchtree_jax.cli", "batch", str(folder), "--out", str(out)]
    done = subprocess.run(
        [*cmd, "--workers", "1", "--time-limit", "0.01", "--json"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["total"] == 2 and summary["timed_out"] >= 1
    records = {r["object"]: r for r in _lines(out)}
    assert records["pebble.ply"]["status"] == "timeout"
    assert records["pebble.ply"]["time_limit"] == 0.01
    bad = subprocess.run([*cmd, "--time-limit", "0"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2
    assert len(bad.stderr.strip().splitlines()) == 1 and "--time-limit" in bad.stderr


@pytest.mark.slow  # a local Ray instance (pytest -m slow)
@pytest.mark.xdist_group("ray")  # one local Ray instance at a time
def test_ray_time_limit_cancels_the_task(slow_folder: Path, tmp_path: Path) -> None:
    pytest.importorskip("ray", reason="the optional 'ray' extra is not installed")
    out = tmp_path / "ray_limited.jsonl"
    summary = run_batch(
        slow_folder,
        out,
        ray_address="local",
        time_limit=10.0,  # timed from submission: it includes starting a Ray worker
        process_fn=hang_if_slow,
        ray_init_kwargs={
            "num_cpus": 1,
            "include_dashboard": False,
            "log_to_driver": False,
            # Ray's workers import batch_stand_ins by name to run hang_if_slow.
            "runtime_env": {"env_vars": {"PYTHONPATH": str(Path(__file__).parent)}},
        },
    )
    assert (summary.ok, summary.timed_out) == (2, 1)
    records = {r["object"]: r for r in _lines(out)}
    assert records["a_slow.ply"]["status"] == "timeout" and records["a_slow.ply"]["time_limit"] == 10.0
    hung = int((slow_folder / "a_slow.pid").read_text())
    assert records["b_fast.ply"]["pid"] != hung  # the next objects ran in another Ray worker
    # ray.cancel(force=True) killed the worker process; Ray reaps it asynchronously.
    assert _gone(hung, wait_s=30.0)


@pytest.mark.parametrize(
    ("hand", "hint", "not_hint"),
    [("shadow", "--hand-candidates", "--hand shadow"), ("none", "(use --hand shadow)", "--hand-candidates")],
)
def test_no_feasible_hand_hint_follows_the_hand_planned_with(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, hand: str, hint: str, not_hint: str
) -> None:
    """A plan without a feasible hand grasp cannot be shaken: the error says to use the Shadow Hand
    only when the plan did not, and otherwise to check more candidates."""
    import patchtree_jax.mesh
    import patchtree_jax.search
    from patchtree_jax.batch import process_object

    solution = None if hand == "none" else type("Hand", (), {"feasible": False})()

    class NoHandPlan:
        hand = solution

        def to_json(self) -> dict:
            return {}

    monkeypatch.setattr(patchtree_jax.mesh, "load_mesh", lambda path, **kwargs: None)
    monkeypatch.setattr(patchtree_jax.search, "plan", lambda mesh, **kwargs: NoHandPlan())
    options = BatchOptions(hand=hand, shake=True, hand_candidates=64)
    record = process_object(str(tmp_path / "x.ply"), "x.ply", options)
    assert record["status"] == "error" and "no grasp feasible for the Shadow Hand" in record["error"]
    assert hint in record["error"] and not_hint not in record["error"]
    if hand == "shadow":
        assert "best 64 force-closure candidates" in record["error"]


def test_bad_options_are_refused_before_anything_is_written(slow_folder: Path, tmp_path: Path) -> None:
    out = tmp_path / "bad.jsonl"
    for options, message in (
        (BatchOptions(fingers=7), "fingers must be 3, 4 or 5"),
        (BatchOptions(mu=0.0), "mu must be a positive"),
        (BatchOptions(cone=2), "cone must be"),
        (BatchOptions(shake=True), "needs the Shadow Hand"),  # hand="none" has no grasp to shake
        (BatchOptions(devices=0), "devices must be a positive"),
        (BatchOptions(devices=2, kernel="c"), "XLA kernels' batches only"),
    ):
        with pytest.raises(ParameterError, match=message):
            run_batch(slow_folder, out, options, workers=1, process_fn=hang_if_slow)
    with pytest.raises(ParameterError, match="workers"):
        run_batch(slow_folder, out, workers=0, process_fn=hang_if_slow)
    assert not out.exists()


def test_ray_with_explicit_workers_is_refused_in_one_line(slow_folder: Path, tmp_path: Path) -> None:
    out = tmp_path / "ray_workers.jsonl"
    with pytest.raises(ParameterError, match="exclude each other"):
        run_batch(slow_folder, out, workers=2, ray_address="local", process_fn=hang_if_slow)
    done = _stand_in_batch(str(slow_folder), "--out", str(out), "--ray", "local", "--workers", "2")
    assert done.returncode == 2
    (line,) = done.stderr.strip().splitlines()
    assert "--workers and --ray" in line
    assert not out.exists()


def test_resuming_with_other_options_is_refused(slow_folder: Path, tmp_path: Path) -> None:
    out = tmp_path / "mixed.jsonl"
    out.write_text('{"object": "b_fast.ply", "status": "ok"}\n')  # an older line, without options
    first = run_batch(
        slow_folder, out, BatchOptions(mu=0.7), workers=1, time_limit=1.0, process_fn=hang_if_slow
    )
    assert (first.skipped, first.ok) == (1, 1)
    assert _lines(out)[-1]["options"]["mu"] == 0.7
    before = out.read_bytes()
    with pytest.raises(ParameterError, match=r"other options \(mu 0.7 -> 0.5\)"):
        run_batch(slow_folder, out, BatchOptions(), workers=1, time_limit=1.0, process_fn=hang_if_slow)
    assert out.read_bytes() == before
    # The same options resume; only the other kernel or devices is no reason to refuse.
    again = run_batch(
        slow_folder, out, BatchOptions(mu=0.7, kernel="c"), workers=1, time_limit=1.0, process_fn=hang_if_slow
    )
    assert again.skipped == 3


def test_lines_from_before_recorded_options_resume_only_with_the_old_behaviour(slow_folder, tmp_path) -> None:
    # lines of the twelfth session record none of exclude_creases, crease_margin, gauss_frame
    out = tmp_path / "old.jsonl"
    new_keys = ("exclude_creases", "crease_margin", "gauss_frame")
    old = {k: v for k, v in result_options(BatchOptions()).items() if k not in new_keys}
    out.write_text(json.dumps({"object": "b_fast.ply", "status": "ok", "options": old}) + "\n")
    changed = r"exclude_creases False -> True, crease_margin 0.0 -> 0.002, gauss_frame 'file' -> 'principal'"
    with pytest.raises(ParameterError, match=changed):
        run_batch(slow_folder, out, BatchOptions(), workers=1, time_limit=1.0, process_fn=hang_if_slow)
    kept = BatchOptions(exclude_creases=False, crease_margin=0.0, gauss_frame="file")
    resumed = run_batch(slow_folder, out, kept, workers=1, time_limit=1.0, process_fn=hang_if_slow)
    assert resumed.skipped == 1


def test_workers_get_the_compilation_cache_and_the_stored_programs(tmp_path: Path) -> None:
    """Spawned workers inherit no ``jax.config`` setting: the batch hands them the CLI's compilation
    cache and stored-programs folder (``enable_cache``), so they do not trace every program again."""
    import jax

    from patchtree_jax import _programs

    data = tmp_path / "objects"
    data.mkdir()
    for name in ("a", "b"):
        (data / f"{name}.ply").write_text("not read\n")
    before = (jax.config.jax_compilation_cache_dir, _programs.folder())
    try:
        jax.config.update("jax_compilation_cache_dir", str(tmp_path / "jax"))
        _programs.set_folder(tmp_path / "jax" / "programs")
        run_batch(data, tmp_path / "out.jsonl", workers=2, process_fn=report_caches)
    finally:
        jax.config.update("jax_compilation_cache_dir", before[0])
        _programs.set_folder(before[1])
    records = _lines(tmp_path / "out.jsonl")
    assert len(records) == 2
    assert {(r["jax_cache"], r["programs"]) for r in records} == {
        (str(tmp_path / "jax"), str(tmp_path / "jax" / "programs"))
    }
