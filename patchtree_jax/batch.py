"""Dataset runs: plan (and optionally shake-test) every mesh of a folder, one JSON line per object.

The run is resumable: results are appended to a JSON-lines file, one object per line,
flushed and fsynced as each object finishes, so a crash loses at most the objects in
flight. On restart, objects that already have a line are skipped (failed ones too,
unless ``retry_failed``); a torn last line left by a crash is dropped.

Objects fan out over local worker processes (``spawn``, since JAX does not survive
``fork``) or, with ``ray_address``, over a Ray cluster. A failure of one object is
recorded in its line (``status: "error"``) and never stops the run.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import multiprocessing as mp
import os
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from patchtree_jax.errors import ParameterError, PatchTreeError

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")


@dataclass(frozen=True)
class BatchOptions:
    """What to do with each object (all picklable, sent to workers as is)."""

    fingers: int = 3
    mu: float = 0.5
    hand: str = "none"
    cone: str | int = "exact"
    shake: bool = False
    shake_quick: bool = True
    scale: float | None = None
    seed: int = 0
    devices: int | None = None
    leaf_budget: int | None = None


def discover_meshes(folder: str | os.PathLike[str], *, recursive: bool = False) -> list[Path]:
    """Mesh files in ``folder`` (by suffix), sorted by path for a stable order."""
    root = Path(folder)
    if not root.is_dir():
        raise ParameterError(f"{root}: not a folder")
    pattern = "**/*" if recursive else "*"
    return sorted(p for p in root.glob(pattern) if p.is_file() and p.suffix.lower() in MESH_SUFFIXES)


def object_key(path: Path, root: Path) -> str:
    """The key identifying an object in the results file: its path relative to the folder."""
    return path.relative_to(root).as_posix()


def read_done(out_path: Path) -> dict[str, dict[str, Any]]:
    """Records already in ``out_path`` by object key; repairs a torn last line left by a crash."""
    if not out_path.exists():
        return {}
    raw = out_path.read_bytes()
    done: dict[str, dict[str, Any]] = {}
    good_end = 0
    position = 0
    for line in raw.splitlines(keepends=True):
        position += len(line)
        if not line.endswith(b"\n"):
            break  # torn tail: the process died while writing it
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            break
        if isinstance(record, dict) and "object" in record:
            done[str(record["object"])] = record
        good_end = position
    if good_end != len(raw):
        with open(out_path, "r+b") as handle:
            handle.truncate(good_end)
    return done


def process_object(path: str, key: str, options: BatchOptions) -> dict[str, Any]:
    """Plan (and optionally shake) one object; never raises: failures become an error record."""
    started = time.perf_counter()
    record: dict[str, Any] = {"object": key, "path": path}
    try:
        from patchtree_jax.mesh import load_mesh
        from patchtree_jax.search import plan

        mesh = load_mesh(path, scale=options.scale)
        extra: dict[str, Any] = {}
        if options.devices is not None:
            extra["devices"] = options.devices
        if options.leaf_budget is not None:
            extra["leaf_budget"] = options.leaf_budget
        result = plan(
            mesh,
            fingers=options.fingers,
            mu=options.mu,
            hand=options.hand,
            cone=options.cone,
            seed=options.seed,
            **extra,
        )
        record["plan"] = result.to_json()
        if options.shake:
            from patchtree_jax.sim import GraspToTest, ProtocolConfig, plan_and_simulate

            if result.hand is None or not result.hand.feasible:
                raise PatchTreeError(
                    f"{path}: no grasp feasible for the Shadow Hand to shake (use --hand shadow)"
                )
            optimal = GraspToTest(
                "optimal",
                float(result.quality_gstar),
                result.contact_point,
                result.contact_normal,
                result.hand,
            )
            config = ProtocolConfig.quick() if options.shake_quick else ProtocolConfig()
            run, _ = plan_and_simulate(
                path, mu=options.mu, seed=options.seed, config=config, optimal=optimal, mesh=result.mesh
            )
            record["shake"] = run.result
        record["status"] = "ok"
    except PatchTreeError as error:
        record["status"] = "error"
        record["error"] = str(error)
    except Exception as error:  # an internal failure must not stop the dataset run
        record["status"] = "error"
        record["error"] = f"internal: {type(error).__name__}: {error}"
        record["traceback"] = traceback.format_exc(limit=8)
    record["seconds"] = round(time.perf_counter() - started, 3)
    return record


def _append(out_path: Path, record: dict[str, Any]) -> None:
    from patchtree_jax.cli import to_jsonable

    line = json.dumps(to_jsonable(record)) + "\n"
    with open(out_path, "a", encoding="utf-8") as handle:
        handle.write(line)
        handle.flush()
        os.fsync(handle.fileno())


def _run_local(
    jobs: list[tuple[str, str]], options: BatchOptions, workers: int, sink: Callable[[dict[str, Any]], None]
) -> None:
    if workers <= 1:
        for path, key in jobs:
            sink(process_object(path, key, options))
        return
    context = mp.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        futures = {pool.submit(process_object, path, key, options): key for path, key in jobs}
        for future in cf.as_completed(futures):
            try:
                sink(future.result())
            except Exception as error:  # a worker process died (killed, out of memory)
                sink({"object": futures[future], "status": "error", "error": f"worker died: {error}"})


def _run_ray(
    jobs: list[tuple[str, str]],
    options: BatchOptions,
    address: str,
    sink: Callable[[dict[str, Any]], None],
    ray_init_kwargs: dict[str, Any] | None = None,
) -> None:
    try:
        import ray
    except ImportError as error:
        raise ParameterError(
            "--ray needs the optional 'ray' extra: pip install 'patchtree-jax[ray]'"
        ) from error
    started_here = not ray.is_initialized()
    if started_here:
        kwargs = dict(ray_init_kwargs or {})
        if address != "local":
            kwargs["address"] = address
        ray.init(**kwargs)
    try:
        remote = ray.remote(process_object)
        pending = {remote.remote(path, key, options): key for path, key in jobs}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                key = pending.pop(ref)
                try:
                    sink(ray.get(ref))
                except Exception as error:  # the task's worker died
                    sink({"object": key, "status": "error", "error": f"ray task failed: {error}"})
    finally:
        if started_here:
            ray.shutdown()


@dataclass(frozen=True)
class BatchSummary:
    """What a batch run did: counts of objects by outcome."""

    total: int
    skipped: int
    ok: int
    failed: int
    out: str
    seconds: float


def run_batch(
    folder: str | os.PathLike[str],
    out: str | os.PathLike[str],
    options: BatchOptions | None = None,
    *,
    workers: int | None = None,
    ray_address: str | None = None,
    recursive: bool = False,
    retry_failed: bool = False,
    progress: bool = False,
    ray_init_kwargs: dict[str, Any] | None = None,
) -> BatchSummary:
    """Process every mesh in ``folder``, appending one JSON line per object to ``out``.

    Args:
        folder: folder of mesh files (suffixes in ``MESH_SUFFIXES``).
        out: JSON-lines results file; existing lines mark objects as done (resume).
        options: per-object planning options.
        workers: local worker processes (default: ``min(cpu_count, objects)``; 1 runs in this process).
        ray_address: a Ray cluster address (``"auto"``, ``"ray://host:10001"``) or ``"local"`` to
            start a local Ray instance; objects then run as Ray tasks instead of local processes.
        retry_failed: rerun objects whose recorded status is "error".
    """
    options = options or BatchOptions()
    root = Path(folder)
    meshes = discover_meshes(root, recursive=recursive)
    if not meshes:
        raise ParameterError(f"{root}: no mesh files ({', '.join(MESH_SUFFIXES)})")
    out_path = Path(out)
    if not out_path.parent.is_dir():
        raise ParameterError(f"{out_path}: output folder {out_path.parent} does not exist")
    done = read_done(out_path)
    if retry_failed:
        done = {k: v for k, v in done.items() if v.get("status") == "ok"}
    jobs = [(str(p), object_key(p, root)) for p in meshes if object_key(p, root) not in done]
    counts = {"ok": 0, "error": 0}
    started = time.perf_counter()

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), desc="objects", unit="obj", leave=False)

    def sink(record: dict[str, Any]) -> None:
        _append(out_path, record)
        counts["ok" if record.get("status") == "ok" else "error"] += 1
        if bar is not None:
            bar.update(1)
            bar.set_postfix(ok=counts["ok"], failed=counts["error"])

    try:
        if ray_address:
            _run_ray(jobs, options, ray_address, sink, ray_init_kwargs)
        else:
            n_workers = workers if workers is not None else min(os.cpu_count() or 1, max(len(jobs), 1))
            _run_local(jobs, options, n_workers, sink)
    finally:
        if bar is not None:
            bar.close()
    return BatchSummary(
        total=len(meshes),
        skipped=len(meshes) - len(jobs),
        ok=counts["ok"],
        failed=counts["error"],
        out=str(out_path),
        seconds=round(time.perf_counter() - started, 3),
    )


def summary_dict(summary: BatchSummary) -> dict[str, Any]:
    return asdict(summary)
