"""Batched rollouts of the hand–object scene: MuJoCo C (``mujoco.rollout``, threads) or MJX (vmap + scan).

Both backends integrate the same model from the same initial ``qpos`` with the same constant
set-points ``ctrl`` and the same disturbance (``disturbance.applied_wrenches`` as ``xfrc_applied``,
evaluated at each step's time), and return the sensor readings every ``record_every`` steps. The
run proceeds in chunks of records; between chunks ``stop(trace) -> [B] bool`` may end it early
once every rollout is decided (all slipped, dropped...).

MJX batches are sharded over ``devices`` with ``jax.sharding`` (a 1-D ``Mesh`` over the batch axis
and ``NamedSharding``); each rollout is computed independently, so the results do not depend on the
number of devices. The batch is padded to a multiple of the device count (repeating the last
rollout) and the padding dropped from the output.
"""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from patchtree_jax._mjx import import_mjx
from patchtree_jax.errors import SimulationError
from patchtree_jax.sim.disturbance import Disturbance, applied_wrenches
from patchtree_jax.sim.scene import SimScene

BACKENDS = ("auto", "mjx", "mujoco")


@dataclass(frozen=True)
class Trace:
    """Recorded sensor readings of a batch of rollouts.

    Attributes:
        time: ``[T]`` s, time of each record (state before the record's last step).
        sensordata: ``[B, T, nsensordata]`` (float64).
        backend: "mujoco" or "mjx".
        steps: simulated steps per rollout.
    """

    time: np.ndarray
    sensordata: np.ndarray
    backend: str
    steps: int


def resolve_backend(backend: str) -> str:
    """``auto`` -> ``mjx`` when JAX sees a GPU, else ``mujoco``."""
    if backend not in BACKENDS:
        raise SimulationError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    if backend != "auto":
        return backend
    try:
        import jax

        return "mjx" if jax.default_backend() == "gpu" else "mujoco"
    except Exception:  # pragma: no cover - jax is a dependency
        return "mujoco"


def _validate(scene: SimScene, qpos: np.ndarray, ctrl: np.ndarray, disturbance: Disturbance) -> None:
    model = scene.model
    if qpos.ndim != 2 or qpos.shape[1] != model.nq:
        raise SimulationError(f"qpos must be [B, {model.nq}], got {qpos.shape}")
    if ctrl.shape != (qpos.shape[0], model.nu):
        raise SimulationError(f"ctrl must be [B, {model.nu}], got {ctrl.shape}")
    if disturbance.batch != qpos.shape[0]:
        raise SimulationError(f"disturbance batch {disturbance.batch} != {qpos.shape[0]} rollouts")
    if not np.all(np.isfinite(qpos)) or not np.all(np.isfinite(ctrl)):
        raise SimulationError("initial qpos and ctrl must be finite")


def rollout(
    scene: SimScene,
    qpos: np.ndarray,
    ctrl: np.ndarray,
    disturbance: Disturbance,
    *,
    duration: float,
    record_every: int = 5,
    records_per_chunk: int = 50,
    backend: str = "auto",
    devices: int | None = None,
    threads: int | None = None,
    stop: Callable[[Trace], np.ndarray] | None = None,
    progress: bool = False,
) -> Trace:
    """Simulate B rollouts for ``duration`` seconds (or until ``stop`` says all are decided).

    Args:
        scene: the compiled scene.
        qpos: ``[B, nq]`` initial configurations (zero velocity).
        ctrl: ``[B, nu]`` constant position set-points.
        disturbance: per-rollout disturbance parameters (B rollouts).
        duration: s, rounded up to whole chunks; record_every: steps between records;
            records_per_chunk: records per chunk.
        backend: "mjx", "mujoco" or "auto".
        devices: MJX only, number of devices to shard the batch over (default: 1).
        threads: MuJoCo C only, threads of ``mujoco.rollout`` (default: all cores).
        stop: called after every chunk with the trace so far; the run ends when all entries are True.
        progress: tqdm bar on stderr.
    """
    qpos = np.asarray(qpos, dtype=np.float64)
    ctrl = np.asarray(ctrl, dtype=np.float64)
    _validate(scene, qpos, ctrl, disturbance)
    backend = resolve_backend(backend)
    n_records = max(1, int(round(duration / (scene.timestep * record_every))))
    records_per_chunk = min(records_per_chunk, n_records)
    # whole chunks only: one compiled MJX function serves the whole run (may overshoot by < 1 chunk)
    n_records = -(-n_records // records_per_chunk) * records_per_chunk
    runner = _MjxRunner(scene, devices) if backend == "mjx" else _CRunner(scene, threads)
    state = runner.init(qpos, ctrl, disturbance)
    times: list[np.ndarray] = []
    chunks: list[np.ndarray] = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=n_records, desc=f"rollouts ({backend}, B={qpos.shape[0]})", unit="rec", file=sys.stderr
        )
    done = 0
    try:
        while done < n_records:
            count = min(records_per_chunk, n_records - done)
            state, t, sensors = runner.run(state, count, record_every)
            times.append(t)
            chunks.append(sensors)
            done += count
            if bar is not None:
                bar.update(count)
            if stop is not None:
                partial = Trace(
                    np.concatenate(times), np.concatenate(chunks, axis=1), backend, done * record_every
                )
                if np.all(stop(partial)):
                    break
    finally:
        if bar is not None:
            bar.close()
    sensordata = np.concatenate(chunks, axis=1)
    if not np.all(np.isfinite(sensordata)):
        raise SimulationError("the simulation diverged (non-finite sensor readings)")
    return Trace(np.concatenate(times), sensordata, backend, done * record_every)


class _CRunner:
    """MuJoCo C through ``mujoco.rollout`` (one MjData per thread)."""

    def __init__(self, scene: SimScene, threads: int | None):
        from mujoco import rollout as mj_rollout

        self.scene = scene
        self.model = scene.model
        self.mj_rollout = mj_rollout
        n = threads or os.cpu_count() or 1
        self.datas = [mujoco.MjData(self.model) for _ in range(max(1, n))]
        self.spec_state = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.spec_ctrl = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED
        self.body_mass = scene.body_mass

    def init(self, qpos, ctrl, disturbance):
        data = self.datas[0]
        size = mujoco.mj_stateSize(self.model, self.spec_state)
        states = np.zeros((qpos.shape[0], size))
        for i in range(qpos.shape[0]):
            mujoco.mj_resetData(self.model, data)
            data.qpos[:] = qpos[i]
            mujoco.mj_getState(self.model, data, states[i], self.spec_state)
        self.ctrl = ctrl
        self.params = disturbance.as_dict()
        return {"state": states, "step": 0}

    def run(self, state, count, every):
        n_steps = count * every
        model = self.model
        batch = self.ctrl.shape[0]
        step0 = state["step"]
        time = (step0 + np.arange(n_steps)) * model.opt.timestep  # time before each step
        xfrc = np.stack(
            [
                applied_wrenches(
                    self.params, np.full(batch, t), self.body_mass, self.scene.object_body
                ).reshape(batch, -1)
                for t in time
            ],
            axis=1,
        )  # [B, n, nbody*6]
        control = np.concatenate(
            [np.broadcast_to(self.ctrl[:, None, :], (batch, n_steps, model.nu)), xfrc], axis=2
        )
        states, sensors = self.mj_rollout.rollout(
            model, self.datas, state["state"], control, control_spec=self.spec_ctrl, nstep=n_steps
        )
        picks = np.arange(every - 1, n_steps, every)
        return (
            {"state": states[:, -1, :].copy(), "step": step0 + n_steps},
            time[picks],
            np.asarray(sensors[:, picks, :], dtype=np.float64),
        )


@functools.lru_cache(maxsize=32)
def _mjx_chunk_fn(count: int, every: int, object_body: int, n_dev: int):
    """Jitted ``(mx, body_mass, data[B], params[B]) -> (data, (time [B, count], sensordata [B, count, n]))``.

    ``count`` records of ``every`` steps each; vmapped over the batch, sharded over ``n_dev``
    devices. The model is an argument, so one compiled function serves every call on the same
    model structure (jit re-traces for a different one).
    """
    import jax
    import jax.numpy as jnp
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    mjx = import_mjx()
    mesh = Mesh(np.array(jax.devices()[:n_dev]), ("batch",))
    batch_sharding = NamedSharding(mesh, PartitionSpec("batch"))

    def one(mx, body_mass, d, params):
        def step(d, _):
            single = {k: v[None] for k, v in params.items()}
            xfrc = applied_wrenches(single, d.time[None], body_mass, object_body, xp=jnp)[0]
            return mjx.step(mx, d.replace(xfrc_applied=xfrc)), None

        def record(d, _):
            t = d.time
            d, _ = jax.lax.scan(step, d, None, length=every)
            return d, (t + (every - 1) * mx.opt.timestep, d.sensordata)

        return jax.lax.scan(record, d, None, length=count)

    return jax.jit(jax.vmap(one, in_axes=(None, None, 0, 0)), out_shardings=(batch_sharding, batch_sharding))


class _MjxRunner:
    """MJX: ``vmap`` over rollouts, ``lax.scan`` over steps, batch sharded over devices."""

    def __init__(self, scene: SimScene, devices: int | None):
        import jax
        import jax.numpy as jnp
        from jax.sharding import Mesh, NamedSharding, PartitionSpec

        mjx = import_mjx()
        self.jax, self.jnp, self.mjx = jax, jnp, mjx
        self.scene = scene
        n_dev = int(devices or 1)
        available = jax.devices()
        if n_dev < 1 or n_dev > len(available):
            raise SimulationError(f"{n_dev} devices requested, JAX sees {len(available)}")
        self.n_dev = n_dev
        self.mesh = Mesh(np.array(available[:n_dev]), ("batch",))
        self.batch_sharding = NamedSharding(self.mesh, PartitionSpec("batch"))
        self.replicated = NamedSharding(self.mesh, PartitionSpec())
        try:
            self.mx = jax.device_put(mjx.put_model(scene.model), self.replicated)
        except NotImplementedError as exc:
            raise SimulationError(f"the scene uses a feature MJX does not support: {exc}") from exc
        self.body_mass = jax.device_put(
            np.asarray(scene.body_mass, dtype=jnp.zeros(()).dtype), self.replicated
        )

    def _shard(self, array):
        return self.jax.device_put(array, self.batch_sharding)

    def init(self, qpos, ctrl, disturbance):
        jax, jnp, mjx = self.jax, self.jnp, self.mjx
        batch = qpos.shape[0]
        padded = -(-batch // self.n_dev) * self.n_dev
        index = np.minimum(np.arange(padded), batch - 1)
        self.batch = batch
        dtype = jnp.zeros(()).dtype  # float32, or float64 under jax_enable_x64
        params = {k: self._shard(np.asarray(v[index], dtype=dtype)) for k, v in disturbance.as_dict().items()}
        ctrl_j = self._shard(np.asarray(ctrl[index], dtype=dtype))
        qpos_j = self._shard(np.asarray(qpos[index], dtype=dtype))

        def make(q, u):
            d = mjx.make_data(self.mx)
            return d.replace(qpos=q, ctrl=u)

        data = jax.jit(jax.vmap(make), out_shardings=self.batch_sharding)(qpos_j, ctrl_j)
        return {"data": data, "params": params}

    def run(self, state, count, every):
        fn = _mjx_chunk_fn(count, every, self.scene.object_body, self.n_dev)
        data, (times, sensors) = fn(self.mx, self.body_mass, state["data"], state["params"])
        sensors = np.asarray(sensors, dtype=np.float64)[: self.batch]
        times = np.asarray(times, dtype=np.float64)[0]
        return {"data": data, "params": state["params"]}, times, sensors
