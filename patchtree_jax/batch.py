"""Dataset runs: plan (and optionally shake-test) every mesh of a folder, one JSON line per object.

The run is resumable: results are appended to a JSON-lines file, one object per line,
flushed and fsynced as each object finishes, so a crash loses at most the objects in
flight. On restart, objects that already have a line are skipped (failed and timed-out
ones too, unless ``retry_failed``; an object's last line decides); a torn last line left by a crash
is dropped, while a damaged line before it is refused, leaving the file as it is. Every line
records the options that shape its result; resuming with other options is refused, so that one
file never mixes results of different settings.

Objects fan out over local worker processes (``spawn``, since JAX does not survive
``fork``) or, with ``ray_address``, over a Ray cluster. A failure of one object is
recorded in its line (``status: "error"``) and never stops the run.

With a per-object time limit (``time_limit``), an object that runs past it is recorded
as ``status: "timeout"`` (with ``time_limit`` and the seconds it ran) and the run goes
on. Locally, the worker process running it is terminated (SIGTERM, then SIGKILL),
reaped, and replaced by a fresh one, so nothing keeps computing in the background. On
Ray the task is cancelled with ``ray.cancel(force=True)``, which kills the Ray worker
process running it; Ray starts a new worker for the next task. See ``run_batch`` for
how the limit is measured in each case.

SIGTERM and SIGINT stop the run (``BatchInterrupted``): the local workers are terminated and
reaped (Ray tasks cancelled), the object in flight gets no line, and a line being written is
finished first, so the results file holds whole lines only and the next run resumes from it.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import multiprocessing as mp
import multiprocessing.connection as mp_connection
import os
import signal
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from patchtree_jax._io import check_writable_folder
from patchtree_jax.errors import ParameterError, PatchTreeError
from patchtree_jax.mesh.creases import CREASE_MARGIN_M
from patchtree_jax.plan_options import FEATURE_SCALE_M, check_devices, check_plan_params

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")

#: Seconds a terminated worker gets to exit on SIGTERM before it is killed with SIGKILL.
TERMINATE_GRACE_S = 5.0
#: Workers that die in a row before they are ready (an import failure, say) before the run gives up.
MAX_START_FAILURES = 3

ProcessFn = Callable[[str, str, "BatchOptions"], dict[str, Any]]


class BatchInterrupted(KeyboardInterrupt):
    """A batch run stopped by SIGTERM or SIGINT, after its workers were stopped.

    ``signum`` is the signal; ``summary`` (a ``BatchSummary``) counts the objects recorded before it.
    A ``KeyboardInterrupt``, so that code which turns exceptions into error records lets it through.
    """

    def __init__(self, signum: int) -> None:
        self.signum = signum
        self.name = signal.Signals(signum).name
        self.summary: BatchSummary | None = None
        super().__init__(self.name)


class _Interrupts:
    """While a run is on, SIGTERM and SIGINT raise ``BatchInterrupted`` in this (the main) thread, once.

    The exception unwinds through the ``finally`` blocks that stop the workers; a signal that comes
    while a line is appended or a worker started (``deferred``) is raised right after that, so no line
    is torn and no worker is started without being known. Handlers a caller set are left alone, as is
    everything outside the main thread (where Python allows no handlers).
    """

    SIGNALS = (signal.SIGTERM, signal.SIGINT)

    def __init__(self) -> None:
        self.previous: dict[int, Any] = {}
        self.pending: int | None = None
        self.deferring = False
        self.raised = False

    def __enter__(self) -> _Interrupts:
        if threading.current_thread() is threading.main_thread():
            for signum in self.SIGNALS:
                if signal.getsignal(signum) in (signal.SIG_DFL, signal.default_int_handler):
                    self.previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc_info: object) -> None:
        for signum, handler in self.previous.items():
            signal.signal(signum, handler)

    def _handle(self, signum: int, frame: object) -> None:
        if self.raised:
            return  # already stopping: let the workers be stopped
        if self.deferring:
            self.pending = signum
            return
        self.raised = True
        raise BatchInterrupted(signum)

    @contextlib.contextmanager
    def deferred(self) -> Iterator[None]:
        """Hold a signal back until the block is done (blocks do not nest)."""
        self.deferring = True
        try:
            yield
        finally:
            self.deferring = False
        if self.pending is not None and not self.raised:
            self.raised = True
            raise BatchInterrupted(self.pending)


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
    feature_scale: float | None = FEATURE_SCALE_M
    refine: str | None = "auto"
    exclude_creases: bool = True
    crease_margin: float = CREASE_MARGIN_M
    gauss_frame: str = "principal"
    seed: int = 0
    devices: int | None = None
    leaf_budget: int | None = None
    kernel: str = "jax"
    hand_candidates: int = 256


#: Options that lines of older versions do not record, with the behaviour those versions had.
OPTIONS_BEFORE_RECORDED = {
    "exclude_creases": False,
    "crease_margin": 0.0,
    "gauss_frame": "file",
    "refine": "auto",
}


def result_options(options: BatchOptions) -> dict[str, Any]:
    """The options that change an object's result, as recorded in its line (not the kernel or devices,
    which compute the same certified brackets)."""
    return {k: v for k, v in asdict(options).items() if k not in ("kernel", "devices")}


def discover_meshes(folder: str | os.PathLike[str], *, recursive: bool = False) -> list[Path]:
    """Mesh files in ``folder`` (by suffix), sorted by path for a stable order."""
    root = Path(folder)
    if not root.is_dir():
        raise ParameterError(f"{root}: {'not a folder' if root.exists() else 'no such folder'}")
    pattern = "**/*" if recursive else "*"
    return sorted(p for p in root.glob(pattern) if p.is_file() and p.suffix.lower() in MESH_SUFFIXES)


def object_key(path: Path, root: Path) -> str:
    """The key identifying an object in the results file: its path relative to the folder."""
    return path.relative_to(root).as_posix()


def read_done(out_path: Path) -> dict[str, dict[str, Any]]:
    """Records already in ``out_path`` by object key, the last line of an object deciding its state.

    Only the final line may be damaged: a crash while appending leaves it torn, so a final line that
    does not parse is cut off (and a complete final record missing its newline gets one). Any other
    line that does not parse, or is not a record (a JSON object with ``"object"``), is refused with a
    ``ParameterError`` naming the file and the line, and the file is left as it is: dropping that line,
    or what follows it, would lose results. Blank lines are ignored.
    """
    if not out_path.exists():
        return {}
    raw = out_path.read_bytes()
    pieces = raw.split(b"\n")  # the last piece is what follows the final newline (b"" if there is none)
    starts = list(itertools.accumulate((len(piece) + 1 for piece in pieces), initial=0))
    lines = [(number, piece, starts[number - 1]) for number, piece in enumerate(pieces, 1) if piece.strip()]
    done: dict[str, dict[str, Any]] = {}
    for index, (number, text, start) in enumerate(lines):
        try:
            record = json.loads(text)
        except ValueError as error:  # JSONDecodeError, or UnicodeDecodeError on bytes that are not UTF-8
            if index == len(lines) - 1:  # torn by a crash while it was written: cut off, run again
                with open(out_path, "r+b") as handle:
                    handle.truncate(start)
                return done
            reason = error.msg if isinstance(error, json.JSONDecodeError) else "not UTF-8"
            raise ParameterError(
                f"{out_path}: line {number} is not valid JSON ({reason}); only a torn last line is "
                "repaired, so fix or delete that line, or write to another --out"
            ) from error
        if not (isinstance(record, dict) and "object" in record):
            raise ParameterError(
                f'{out_path}: line {number} is not a batch record (a JSON object with "object"); '
                "not a results file of patchtree batch? Write to another --out"
            )
        done[str(record["object"])] = record
    if raw and not raw.endswith(b"\n"):
        with open(out_path, "ab") as handle:  # the final record is whole, but its newline was not written
            handle.write(b"\n")
    return done


def _hand_hint(options: BatchOptions) -> str:
    """What to change when no planned grasp is feasible for the Shadow Hand, given the hand planned with."""
    if options.hand == "shadow":
        return (
            f"(none of the best {options.hand_candidates} force-closure candidates is reachable by the "
            "Shadow Hand: more with --hand-candidates)"
        )
    return "(use --hand shadow)"


def process_object(path: str, key: str, options: BatchOptions) -> dict[str, Any]:
    """Plan (and optionally shake) one object; never raises: failures become an error record."""
    started = time.perf_counter()
    record: dict[str, Any] = {"object": key, "path": path}
    try:
        from patchtree_jax.mesh import load_mesh
        from patchtree_jax.search import plan

        mesh = load_mesh(
            path, scale=options.scale, feature_scale=options.feature_scale, refine=options.refine
        )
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
            exclude_creases=options.exclude_creases,
            crease_margin=options.crease_margin,
            gauss_frame=options.gauss_frame,
            kernel=options.kernel,
            hand_candidates=options.hand_candidates,
            **extra,
        )
        record["plan"] = result.to_json()
        if options.shake:
            if result.hand is None or not result.hand.feasible:
                raise PatchTreeError(
                    f"{path}: no grasp feasible for the Shadow Hand to shake {_hand_hint(options)}"
                )
            from patchtree_jax.sim import GraspToTest, ProtocolConfig, plan_and_simulate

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
            )  # the grasp is given: exclude_creases shaped it above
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


def timeout_record(key: str, path: str | None, time_limit: float, seconds: float, how: str) -> dict[str, Any]:
    """The line of an object that ran past the time limit (``how``: what was done to its worker)."""
    record: dict[str, Any] = {"object": key}
    if path is not None:
        record["path"] = path
    record["status"] = "timeout"
    record["time_limit"] = time_limit
    record["error"] = f"ran past the time limit of {time_limit:g} s; {how}"
    record["seconds"] = round(seconds, 3)
    return record


_PROGRAMS_SETTING = "patchtree_programs_folder"  # not a JAX option: the stored programs' folder (_programs)


def _jax_cache_settings() -> dict[str, Any]:
    """This process's persistent-compilation-cache settings and stored-programs folder, for spawned
    workers to reuse.

    Workers are fresh interpreters: settings made with ``jax.config.update`` (the CLI's cache, see
    ``patchtree_jax._jax_config``) are not inherited, unlike environment variables.
    """
    jax = sys.modules.get("jax")
    if jax is None:
        return {}
    folder = jax.config.jax_compilation_cache_dir
    if not folder:
        return {}
    from patchtree_jax import _programs

    programs = _programs.folder()
    return {
        "jax_compilation_cache_dir": folder,
        "jax_persistent_cache_min_compile_time_secs": jax.config.jax_persistent_cache_min_compile_time_secs,
        **({_PROGRAMS_SETTING: str(programs)} if programs is not None else {}),
    }


def _run_one(process_fn: ProcessFn, path: str, key: str, options: BatchOptions) -> dict[str, Any]:
    """``process_fn``'s record of one object; an exception (process_object never raises, a substitute
    might) becomes an error record, as a failure of one object never stops the run."""
    try:
        return process_fn(path, key, options)
    except Exception as error:
        return {"object": key, "path": path, "status": "error", "error": f"internal: {error!r}"}


def _worker_main(conn: Any, process_fn: ProcessFn, jax_settings: dict[str, Any]) -> None:
    """A local worker: import the planner, say ready, then run one object per message."""
    # A terminal's Ctrl-C reaches the whole process group: the parent, not each worker, decides what
    # happens (it terminates the workers), so a worker does not die with a traceback of its own.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        if jax_settings:
            import jax

            from patchtree_jax import _programs

            for name, value in jax_settings.items():
                if name == _PROGRAMS_SETTING:
                    _programs.set_folder(value)
                else:
                    jax.config.update(name, value)
        if process_fn is process_object:  # imported before "ready", so not charged to an object
            import patchtree_jax.mesh  # noqa: F401
            import patchtree_jax.search  # noqa: F401
    except Exception:  # an import problem shows up, with its message, in every object's record
        pass
    conn.send(("ready", os.getpid()))
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return  # the parent went away
        if job is None:
            return
        path, key, options = job
        conn.send(("done", _run_one(process_fn, path, key, options)))


class _LocalWorker:
    """One spawned worker process, its pipe, and the object it is running (if any)."""

    def __init__(self, context: Any, process_fn: ProcessFn, jax_settings: dict[str, Any]) -> None:
        parent_end, child_end = context.Pipe()
        self.process = context.Process(
            target=_worker_main, args=(child_end, process_fn, jax_settings), name="patchtree-batch-worker"
        )
        self.process.start()
        child_end.close()
        self.conn = parent_end
        self.ready = False
        self.job: tuple[str, str] | None = None
        self.started = 0.0

    def dispatch(self, job: tuple[str, str], options: BatchOptions) -> None:
        self.conn.send((job[0], job[1], options))
        self.job = job
        self.started = time.monotonic()

    def stop(self, grace: float = TERMINATE_GRACE_S) -> None:
        """Terminate the process (SIGTERM, then SIGKILL after ``grace`` seconds) and reap it."""
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(grace)
            if self.process.is_alive():
                self.process.kill()
        self.process.join()
        self.conn.close()

    def close(self) -> None:
        """Ask an idle worker to exit, then make sure it did."""
        try:
            self.conn.send(None)
        except OSError:
            pass
        self.process.join(TERMINATE_GRACE_S)
        self.stop()


def _stop_all(pool: list[_LocalWorker], grace: float) -> None:
    """Terminate every worker at once (SIGTERM), kill those still alive after ``grace`` s, reap them."""
    for worker in pool:
        if worker.process.is_alive():
            worker.process.terminate()
    deadline = time.monotonic() + grace
    for worker in pool:
        worker.process.join(max(0.0, deadline - time.monotonic()))
    for worker in pool:
        worker.stop(grace=0.0)


def _run_local(
    jobs: list[tuple[str, str]],
    options: BatchOptions,
    workers: int,
    sink: Callable[[dict[str, Any]], None],
    time_limit: float | None = None,
    process_fn: ProcessFn | None = None,
    deferred: Callable[[], contextlib.AbstractContextManager[None]] = contextlib.nullcontext,
) -> None:
    """Run ``jobs`` (path, key) in ``workers`` spawned processes; one record per job goes to ``sink``.

    With ``time_limit``, a worker whose object runs longer (timed from when the object is handed to
    an already started worker, so interpreter start and imports are not charged) is terminated and
    replaced. Without a limit and with one worker, objects run in this process. However this ends
    (an exception, ``BatchInterrupted`` included), every worker is terminated and reaped; workers
    are started inside ``deferred()``, which holds signals back.
    """
    process_fn = process_fn or process_object
    if workers <= 1 and time_limit is None:
        for path, key in jobs:
            sink(_run_one(process_fn, path, key, options))
        return
    if not jobs:
        return
    context = mp.get_context("spawn")
    jax_settings = _jax_cache_settings()
    pending = deque(jobs)
    pool: list[_LocalWorker] = []
    start_failures = 0

    def start() -> None:
        with deferred():
            pool.append(_LocalWorker(context, process_fn, jax_settings))

    def replace(worker: _LocalWorker) -> None:
        pool.remove(worker)
        if len(pool) < min(workers, len(pending) + sum(w.job is not None for w in pool)):
            start()

    try:
        for _ in range(min(max(workers, 1), len(jobs))):
            start()
        while pool:
            for worker in pool:
                if worker.ready and worker.job is None and pending:
                    worker.dispatch(pending.popleft(), options)
            # Idle workers with nothing left to do exit now rather than at the end of the run.
            for worker in [w for w in pool if w.ready and w.job is None and not pending]:
                worker.close()
                pool.remove(worker)
            if not pool:
                break
            wait_s = None
            if time_limit is not None:
                deadlines = [w.started + time_limit for w in pool if w.job is not None]
                if deadlines:
                    wait_s = max(0.0, min(deadlines) - time.monotonic())
            handles = [w.conn for w in pool] + [w.process.sentinel for w in pool]
            mp_connection.wait(handles, timeout=wait_s)
            for worker in list(pool):
                message = None
                try:
                    if worker.conn.poll():
                        message = worker.conn.recv()
                except (EOFError, OSError):
                    message = None
                if message is not None:
                    kind, payload = message
                    if kind == "ready":
                        worker.ready = True
                        start_failures = 0
                    else:
                        worker.job = None
                        sink(payload)
                    continue
                now = time.monotonic()
                if (
                    time_limit is not None
                    and worker.job is not None
                    and now - worker.started >= time_limit
                    and worker.process.is_alive()
                ):
                    path, key = worker.job
                    elapsed = now - worker.started
                    worker.stop()
                    sink(timeout_record(key, path, time_limit, elapsed, "its worker process was stopped"))
                    worker.job = None
                    replace(worker)
                elif not worker.process.is_alive():
                    code = worker.process.exitcode
                    worker.stop()
                    if worker.job is not None:
                        path, key = worker.job
                        sink(
                            {
                                "object": key,
                                "path": path,
                                "status": "error",
                                "error": f"worker died (exit code {code}): killed, or out of memory?",
                                "seconds": round(time.monotonic() - worker.started, 3),
                            }
                        )
                        worker.job = None
                    elif not worker.ready:
                        start_failures += 1
                        if start_failures >= MAX_START_FAILURES:
                            raise PatchTreeError(
                                f"batch worker processes exit before they start (exit code {code})"
                            )
                    replace(worker)
    finally:
        _stop_all(pool, grace=1.0)


def _ray_slots(ray: Any) -> int:
    """How many one-CPU tasks the cluster runs at once (at least 1)."""
    try:
        return max(1, int(ray.cluster_resources().get("CPU", 1)))
    except Exception:
        return 1


def _run_ray(
    jobs: list[tuple[str, str]],
    options: BatchOptions,
    address: str,
    sink: Callable[[dict[str, Any]], None],
    ray_init_kwargs: dict[str, Any] | None = None,
    time_limit: float | None = None,
    process_fn: ProcessFn | None = None,
) -> None:
    """Run ``jobs`` as Ray tasks; with ``time_limit``, cancel (force-kill) tasks that run past it.

    Ray does not tell the driver when a queued task starts, so with a time limit the driver keeps
    at most as many tasks in flight as the cluster has CPUs and times each from its submission: a
    task then starts at once unless other jobs hold the cluster's CPUs, in which case its wait
    counts against the limit. Without a limit every object is submitted at once.
    """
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
    pending: dict[Any, tuple[str, str, float]] = {}
    try:
        remote = ray.remote(process_fn or process_object)
        queue = deque(jobs)
        window = _ray_slots(ray) if time_limit is not None else len(jobs)
        while queue or pending:
            while queue and len(pending) < window:
                path, key = queue.popleft()
                pending[remote.remote(path, key, options)] = (path, key, time.monotonic())
            wait_s = None
            if time_limit is not None:
                wait_s = max(0.0, min(t for _, _, t in pending.values()) + time_limit - time.monotonic())
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=wait_s)
            for ref in ready:
                path, key, _ = pending.pop(ref)
                try:
                    sink(ray.get(ref))
                except Exception as error:  # the task's worker died
                    sink({"object": key, "status": "error", "error": f"ray task failed: {error}"})
            if time_limit is None:
                continue
            now = time.monotonic()
            for ref, (path, key, submitted) in list(pending.items()):
                if now - submitted < time_limit:
                    continue
                del pending[ref]
                ray.cancel(ref, force=True)  # kills the worker process running the task
                sink(
                    timeout_record(
                        key, path, time_limit, now - submitted, "its Ray task was cancelled (force=True)"
                    )
                )
    except BaseException:  # an interrupt, say: tasks of a cluster this run did not start would go on
        for ref in pending:
            with contextlib.suppress(Exception):
                ray.cancel(ref, force=True)
        raise
    finally:
        if started_here:
            ray.shutdown()


@dataclass(frozen=True)
class BatchSummary:
    """What a batch run did: counts of objects by outcome (``failed`` includes ``timed_out``), and the
    keys of the objects that failed or timed out in this run (``failed_objects``, sorted). ``skipped``
    counts the objects of the folder already recorded (whatever their status), which did not run."""

    total: int
    skipped: int
    ok: int
    failed: int
    timed_out: int
    failed_objects: tuple[str, ...]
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
    time_limit: float | None = None,
    progress: bool = False,
    ray_init_kwargs: dict[str, Any] | None = None,
    process_fn: ProcessFn | None = None,
) -> BatchSummary:
    """Process every mesh in ``folder``, appending one JSON line per object to ``out``.

    Args:
        folder: folder of mesh files (suffixes in ``MESH_SUFFIXES``).
        out: JSON-lines results file; existing lines mark objects as done (resume).
        options: per-object planning options.
        workers: local worker processes (default: ``min(cpu_count, objects)``; 1 runs in this
            process, or in one child process when there is a time limit). Not with ``ray_address``.
        ray_address: a Ray cluster address (``"auto"``, ``"ray://host:10001"``) or ``"local"`` to
            start a local Ray instance; objects then run as Ray tasks instead of local processes.
        retry_failed: rerun objects whose recorded status is not "ok" ("error" or "timeout").
        time_limit: seconds one object may run (``None``, the default: no limit). An object past
            it gets a ``status: "timeout"`` line and its worker is stopped: locally the worker
            process is terminated and replaced (the limit is timed from when the object is handed
            to a started worker, so it includes that worker's JIT compilation of the kernels on its
            first object, but not the interpreter start or imports); on Ray the task is cancelled
            with ``ray.cancel(force=True)``, which kills its worker process (timed from submission,
            with no more tasks in flight than the cluster has CPUs; see ``_run_ray``). There is no
            default limit because the time an object needs varies a hundredfold with the mesh, the
            leaf budget and the machine (20 s to over 20 minutes for the meshes of BENCHMARKS.md on
            a 2-core CPU), so any fixed default would fail good objects on slow machines; set one
            from a trial run when a dataset may hold pathological meshes.
        process_fn: what runs per object (default ``process_object``): a picklable function
            ``(path, key, options) -> record`` (tests substitute slow ones).

    Raises:
        BatchInterrupted: on SIGTERM or SIGINT (when called from the main thread, and unless the
            caller set its own handler for that signal), once every worker is stopped; its
            ``summary`` counts what was recorded, and the file holds whole lines only.
    """
    options = options or BatchOptions()
    check_plan_params(options.fingers, options.mu, options.hand, options.cone)  # before anything is written
    check_devices(options.devices, options.kernel)
    if options.shake and options.hand != "shadow":
        raise ParameterError(
            "the shake test needs the Shadow Hand's grasp: use hand='shadow' (--hand shadow)"
        )
    if time_limit is not None and not (math.isfinite(time_limit) and time_limit > 0):
        raise ParameterError(f"time limit must be a positive number of seconds, not {time_limit}")
    if workers is not None and not (isinstance(workers, int) and workers >= 1):
        raise ParameterError(f"workers must be a positive number of processes, not {workers!r}")
    if ray_address and workers is not None:
        raise ParameterError(
            "workers and ray_address (--workers and --ray) exclude each other: workers are local "
            "processes, while on Ray the cluster's CPUs decide how many objects run at once"
        )
    root = Path(folder)
    meshes = discover_meshes(root, recursive=recursive)
    if not meshes:
        nested = [] if recursive else discover_meshes(root, recursive=True)
        if nested:  # the meshes are there, one level or more down: say how to reach them
            folders = len({p.parent for p in nested})
            raise ParameterError(
                f"{root}: no mesh files in the folder itself, but {len(nested)} in {folders} subfolder"
                f"{'s' if folders > 1 else ''}: pass --recursive (recursive=True) to include them"
            )
        raise ParameterError(f"{root}: no mesh files ({', '.join(MESH_SUFFIXES)})")
    out_path = Path(out)
    if not out_path.parent.is_dir():
        raise ParameterError(f"{out_path}: output folder {out_path.parent} does not exist")
    if out_path.is_dir():
        raise ParameterError(f"{out_path}: is a folder; give a results file name")
    try:  # the results are appended as objects finish: refuse an output that cannot be written now
        if out_path.exists():
            open(out_path, "ab").close()
        else:
            check_writable_folder(out_path.parent, out_path)
    except OSError as error:
        raise ParameterError(f"{out_path}: cannot be written ({error.strerror or error})") from error
    done = read_done(out_path)
    if retry_failed:
        done = {k: v for k, v in done.items() if v.get("status") == "ok"}
    settings = result_options(options)
    for key, record in done.items():
        recorded = record.get("options")
        if isinstance(recorded, dict):
            recorded = {**OPTIONS_BEFORE_RECORDED, **recorded}
        if isinstance(recorded, dict) and recorded != settings:
            changed = ", ".join(
                f"{name} {recorded.get(name)!r} -> {value!r}"
                for name, value in settings.items()
                if recorded.get(name) != value
            )
            raise ParameterError(
                f"{out_path}: {key} was recorded with other options ({changed}); resuming would mix "
                "results, so write to another --out (or rerun with the recorded options)"
            )
    jobs = [(str(p), object_key(p, root)) for p in meshes if object_key(p, root) not in done]
    counts = {"ok": 0, "error": 0, "timeout": 0}
    failed_objects: list[str] = []
    started = time.perf_counter()

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), desc="objects", unit="obj", leave=False)

    interrupts = _Interrupts()

    def sink(record: dict[str, Any]) -> None:
        record.setdefault("options", settings)
        with interrupts.deferred():  # a signal waits until the line is whole
            _append(out_path, record)
            status = record.get("status")
            counts[status if status in ("ok", "timeout") else "error"] += 1
            if status != "ok":
                failed_objects.append(str(record.get("object")))
        if bar is not None:
            bar.update(1)
            bar.set_postfix(ok=counts["ok"], failed=counts["error"], timeout=counts["timeout"])

    def summary() -> BatchSummary:
        return BatchSummary(
            total=len(meshes),
            skipped=len(meshes) - len(jobs),
            ok=counts["ok"],
            failed=counts["error"] + counts["timeout"],
            timed_out=counts["timeout"],
            failed_objects=tuple(sorted(failed_objects)),
            out=str(out_path),
            seconds=round(time.perf_counter() - started, 3),
        )

    try:
        with interrupts:
            if ray_address:
                _run_ray(jobs, options, ray_address, sink, ray_init_kwargs, time_limit, process_fn)
            else:
                n_workers = workers if workers is not None else min(os.cpu_count() or 1, max(len(jobs), 1))
                _run_local(jobs, options, n_workers, sink, time_limit, process_fn, interrupts.deferred)
    except BatchInterrupted as interrupted:
        interrupted.summary = summary()
        raise
    finally:
        if bar is not None:
            bar.close()
    return summary()


def summary_dict(summary: BatchSummary) -> dict[str, Any]:
    """The summary as JSON types (``failed_objects`` a list)."""
    return {**asdict(summary), "failed_objects": list(summary.failed_objects)}
