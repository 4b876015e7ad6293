"""Batched force closure and Ferrari–Canny quality of many grasps (paper Section V-A, equation (1)).

``grasp_quality`` is the public entry point: it validates the input on the host, pads the batch to a
power-of-two bucket (so that repeated calls reuse compiled code), evaluates it in chunks, and runs the
per-grasp kernel of ``hull.py`` under ``vmap``.  Two host-side devices cut the work of a batch whose grasps
need very different numbers of iterations:

* lane compaction: the kernel is advanced a few support queries at a time; once three quarters of the
  lanes of a large bucket are finished, the unfinished ones are gathered into a smaller bucket (the
  per-lane arithmetic is the same; but XLA compiles each bucket size on its own, and on the CPU two sizes
  can round a few grasps differently in the last bits: measured up to 1.4e-5 in the quality of 75 of 300
  grasps between a 64- and a 512-grasp chunk; every bracket is certified either way);
* capacity tiers: every grasp starts with small capacities; a grasp whose polytope outgrows them moves,
  polytope and all, to the next tier (``hull_promote``); only when the largest tier overflows is a grasp
  reported ``converged = False``.

``devices=N`` splits every bucket into N equal pieces, one per device, each running the same compiled
one-device program with its own loop and compaction (asynchronous dispatch keeps the devices busy at
once).  An SPMD-partitioned program (``jax.sharding`` Mesh/NamedSharding) was tried first: XLA fuses it
differently, which changes float rounding (contracted multiply-adds), and the support-query path of a grasp
can then differ in the last bits from a one-device run; per-device dispatch gives bit-identical results.
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from patchtree_jax._programs import stored_jit
from patchtree_jax.errors import ParameterError
from patchtree_jax.grasp.hull import (
    MAX_VERTICES,
    Capacities,
    HullResult,
    HullState,
    _Problem,
    _State,
    hull_advance_batch,
    hull_init,
    hull_promote,
    hull_result,
)
from patchtree_jax.grasp.native import BACKENDS, _cupy, evaluate_native

DEFAULT_TOL = 1e-4
_STEP = 4  # support queries between compaction checks
_MIN_BUCKET = 16
_MIN_PROMOTED = 8  # lanes moved to a larger tier are few, and each costs much more per step
_MIN_COMPACT = 512  # smaller buckets run to the end without compaction


@dataclass(frozen=True)
class QualityInfo:
    """Per-grasp results ``[B]``: verdict, quality (the certified lower bound; 0 unless force closure),
    the bracket ``lower <= d <= upper`` (``upper <= 0``: certified not force closure; the kernels' quick
    exits report 0 or less there), whether the gap closed to the tolerance, and the number of support
    queries made (0 where a quick exit decided).  The bracket holds with the dtype's rounding counted:
    ``lower`` is the least over the final polytope's facets of what each certifies (its offset less its
    plane's misfit at its vertices), and both ends are widened by ``atol / 16``
    (``hull.rounding_allowance``); ``experiments/bracket_rounding.py`` checks float32 brackets against
    float64 values."""

    force_closure: np.ndarray
    quality: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray


def capacity_tiers(m: int, cone: str | int) -> tuple[Capacities, ...]:
    """Facet / visible / horizon capacities, smallest first.  Every grasp starts in the first tier; a grasp
    whose polytope outgrows it is moved, polytope and all, to the next (``hull_promote``) and continues
    there, so a grasp costs what its own polytope needs.  Measured on random grasps on an ellipsoid
    (mu = 0.5, float32, m = 3, exact cones): median 102 facets at the end, 90th percentile 296, 99th 781;
    most facets visible from one point 43 (90th percentile), new facets 84.  A grasp that outgrows the last
    tier keeps its certified bracket and is reported ``converged = False``."""
    small = m <= 3 if cone == "exact" else m * int(cone) <= 24
    if small:
        return Capacities(128, 24, 48), Capacities(384, 64, 128), Capacities(1024, 128, 256)
    return Capacities(256, 48, 96), Capacities(768, 96, 192), Capacities(2048, 256, 512)


def default_max_iter(m: int, cone: str | int) -> int:
    """Support-query budget: bounded by the vertex buffer (7 simplex vertices + one per query)."""
    if cone == "exact":
        return MAX_VERTICES - 8
    return min(MAX_VERTICES - 8, m * int(cone))


def _dtype():
    return jnp.float64 if jax.config.jax_enable_x64 else jnp.float32


def _bucket(n: int, multiple: int, minimum: int = _MIN_BUCKET) -> int:
    size = max(minimum, 1 << max(0, math.ceil(math.log2(max(n, 1)))))
    return int(math.ceil(size / multiple) * multiple)


_NODES = (HullState, _State, _Problem, HullResult)  # the NamedTuples the kernels take and return


@functools.lru_cache(maxsize=64)
def _kernels(cone: str | int, caps: Capacities, sign_only: bool):
    """Jitted batched init / advance / promote-to-``caps`` for one configuration (cached; their traced
    programs are kept between command-line runs, ``_programs``).  The advance returns the state and its
    ``HullResult``: the result is a few reductions over the facets, and one program fewer per batch size
    and tier is one fewer to compile, or to load in every later run."""
    init = jax.vmap(functools.partial(hull_init, cone=cone, caps=caps), in_axes=(0, 0, 0, 0, None))

    def advance(state, target):
        state = hull_advance_batch(state, target, cone=cone, caps=caps, sign_only=sign_only)
        return state, jax.vmap(hull_result)(state)

    promote = jax.vmap(functools.partial(hull_promote, facets=caps.facets))
    tag = f"{cone}/{tuple(caps)}/{sign_only}"
    # The advanced state replaces its input (the host code never reuses it): donate it, so that XLA
    # updates the polytopes in place instead of copying them in at every call.
    return (
        stored_jit(init, name=f"quality.init/{tag}", namedtuples=_NODES),
        stored_jit(advance, name=f"quality.advance/{tag}", donate_argnums=0, namedtuples=_NODES),
        stored_jit(promote, name=f"quality.promote/{tag}", namedtuples=_NODES),
    )


def _take_lanes(state, idx):
    """Lanes ``idx`` of a batched state (a pytree gather)."""
    return jax.tree.map(lambda x: x[idx], state)


_take = stored_jit(_take_lanes, name="quality.take", namedtuples=_NODES)


def _concat(states: list):
    return states[0] if len(states) == 1 else jax.tree.map(lambda *xs: jnp.concatenate(xs), *states)


def _empty_out(size: int, dtype) -> dict:
    kinds = {"force_closure": bool, "converged": bool, "overflow": bool}
    ints = ("iterations", "n_facets", "max_visible", "max_horizon")
    return {f: np.zeros(size, kinds.get(f, np.int32 if f in ints else dtype)) for f in HullResult._fields}


@dataclass
class _Job:
    """Lanes of one device at one capacity tier: their batched state, the output row of each lane, the
    support-query target reached so far, and the states of lanes parked for the next tier."""

    tier: int
    state: object
    lanes: np.ndarray
    target: int
    parked: list  # batched states of lanes to continue at the next tier, each padded to a bucket
    parked_lanes: list  # their output rows (as many as the lanes in use of each state)
    result: object = None  # the HullResult of the last advance of ``state``


def _padded(n: int) -> np.ndarray:
    """Indices ``[bucket(n)]`` of ``n`` lanes padded by repeating lane 0 (its copies compute the same)."""
    size = _bucket(n, 1, _MIN_PROMOTED)
    return np.concatenate([np.arange(n), np.zeros(size - n, np.int64)]).astype(np.int32)


def _run_bucket(points, normals, mu, rho, tol, max_iter, cone, tiers, sign_only, devices) -> dict:
    """Evaluate one padded bucket (host arrays) split into equal contiguous pieces, one per device in
    ``devices``; every piece runs the same compiled one-device programs (JAX dispatches the pieces
    asynchronously, so the devices work concurrently).  Each device advances its lanes ``_STEP`` support
    queries at a time; finished lanes are written out and dropped once enough of them are done (lane
    compaction), and lanes whose polytope outgrew the tier's capacities are parked and continue, with
    their polytope, at the next tier.  Returns host arrays of HullResult fields."""
    dtype = _dtype()
    size = points.shape[0]
    n_dev = len(devices)
    piece = size // n_dev
    out = _empty_out(size, dtype)
    queues: list[list[_Job]] = []
    for d, dev in enumerate(devices):
        sl = slice(d * piece, (d + 1) * piece)
        args = [jax.device_put(np.asarray(a[sl], dtype), dev) for a in (points, normals, mu, rho)]
        init = _kernels(cone, tiers[0], sign_only)[0]
        state = init(*args, jax.device_put(np.asarray(tol, dtype), dev))
        queues.append([_Job(0, state, np.arange(d * piece, (d + 1) * piece), 0, [], [])])

    def write(job: _Job, rows: np.ndarray) -> None:  # after an advance: job.result is the state's
        r = jax.tree.map(np.asarray, job.result)
        for f in HullResult._fields:
            out[f][job.lanes[rows]] = getattr(r, f)[rows]

    def park(job: _Job, rows: np.ndarray, device) -> None:
        # A bucket of lanes (the rows, then copies of the first): the gather's programs come in few sizes.
        if rows.size:
            idx = np.asarray(rows[_padded(rows.size)], np.int32)
            job.parked.append(_take(job.state, jax.device_put(idx, device)))
            job.parked_lanes.append(job.lanes[rows])

    while any(queues):
        for q in queues:  # dispatch every device's step before waiting on any
            if q:
                job = q[0]
                # Small buckets are never compacted: run them to the end in one call (no host syncs).
                step = _STEP if len(job.lanes) >= _MIN_COMPACT else max_iter
                job.target = min(job.target + step, max_iter)
                advance = _kernels(cone, tiers[job.tier], sign_only)[1]
                job.state, job.result = advance(job.state, np.int32(job.target))
        for d, q in enumerate(queues):
            if not q:
                continue
            job = q[0]
            done = np.asarray(job.state.poly.done)
            grow = np.asarray(job.state.poly.overflow) & (job.tier + 1 < len(tiers))
            if done.all() or job.target >= max_iter:
                write(job, np.flatnonzero(~grow))
                park(job, np.flatnonzero(grow), devices[d])
                q.pop(0)
                if job.parked:
                    lanes = np.concatenate(job.parked_lanes)
                    parked = _concat(job.parked)
                    # Where each parked lane sits in `parked` (every piece ends in padding).
                    used = [rows.size for rows in job.parked_lanes]
                    starts = np.cumsum([0] + [_padded(n).size for n in used])[:-1]
                    at = np.concatenate([s + np.arange(n) for s, n in zip(starts, used, strict=True)])
                    # A tier's per-lane memory grows with its capacities: at most piece / 4^tier lanes
                    # per job (the rest follow as further jobs of the same tier).
                    most = max(_MIN_PROMOTED, piece >> (2 * (job.tier + 1)))
                    for s0 in range(0, lanes.size, most):
                        part = np.arange(s0, min(lanes.size, s0 + most))
                        idx = part[_padded(part.size)]
                        state = _take(parked, jax.device_put(np.asarray(at[idx], np.int32), devices[d]))
                        state = _kernels(cone, tiers[job.tier + 1], sign_only)[2](state)
                        start = int(np.asarray(state.poly.iterations).min())
                        q.append(_Job(job.tier + 1, state, lanes[idx], start, [], []))
                continue
            new_size = _bucket(int((~done).sum()), 1)
            # Shrink by 4x or more, and only large buckets: few distinct compiled sizes.
            if len(job.lanes) >= _MIN_COMPACT and 4 * new_size <= len(job.lanes):
                write(job, np.flatnonzero(done & ~grow))
                park(job, np.flatnonzero(grow), devices[d])
                keep = np.flatnonzero(~done)
                idx = np.concatenate([keep, np.full(new_size - keep.size, keep[0])])
                job.state = _take(job.state, jax.device_put(np.asarray(idx, np.int32), devices[d]))
                job.lanes = job.lanes[idx]
    return out


# A normal shorter than this (squared length) counts as zero.
_ZERO_NORMAL_SQ = 1e-18

#: The kernels resolve wrenches to an absolute floor ``atol = 256 eps`` times the largest wrench norm
#: (``wrench.wrench_scale``), and a bracket within it counts as closed.  Where that floor exceeds this
#: fraction of 1 + mu, which bounds every grasp's quality, the grasp is computed in float64 instead: the
#: torques dwarf the unit normal forces (in float32, contacts more than about 6 rho from the centre; points
#: in millimetres with rho in metres).  So a float32 bracket is closed to within tol relative or 2e-4 (1 +
#: mu) absolute, the float32 accuracy the issue's Qhull test asks for (2e-4 + 1e-3 Q).  The planner's
#: grasps stay below |p| / rho = 5 (a floor of 1.6e-4 (1 + mu) at most).  It was 1e-3 before the
#: eighteenth session: contacts 1 m out with rho = 2.6 cm came back "converged" with a gap of 1.1e-3.
MAX_FLOOR_FRACTION = 2e-4


def wrench_floor_fraction(points, normals, mu, rho, dtype, xp=np):
    """``[B]``: a bound on the kernels' absolute floor in ``dtype`` over 1 + mu, ``256 eps scale / (1 +
    mu)``, where ``scale = max_i |c_i| + mu sqrt(1 + |p_i|^2 / rho^2)`` bounds the largest wrench norm
    (``|c_i|^2 = 1 + |p_i x n_i|^2 / rho^2``; a unit tangent force's torque is at most |p_i|), for
    ``points, normals [B, m, 3]`` (metres; normals nonzero), ``mu, rho [B]``, with the array module
    ``xp`` of points and normals.  Above ``MAX_FLOOR_FRACTION`` the grasp is precision-limited."""
    pp = xp.einsum("bmi,bmi->bm", points, points)
    pn = xp.einsum("bmi,bmi->bm", points, normals)
    nn = xp.einsum("bmi,bmi->bm", normals, normals)
    inv_rho2 = xp.asarray(1.0 / np.asarray(rho, np.float64) ** 2)[:, None]
    mu_b = xp.asarray(np.asarray(mu, np.float64))
    centre = xp.sqrt(1.0 + xp.maximum(pp - pn * pn / nn, 0.0) * inv_rho2)
    scale = (centre + mu_b[:, None] * xp.sqrt(1.0 + pp * inv_rho2)).max(axis=1)
    frac = 256.0 * float(np.finfo(dtype).eps) * scale / (1.0 + mu_b)
    return frac.get() if hasattr(frac, "get") else np.asarray(frac, np.float64)


def check_values(points, normals, xp=np) -> None:
    """ParameterError unless ``points, normals [B, m, 3]`` are finite and every normal is nonzero, with the
    array module ``xp`` of the arrays (NumPy; CuPy for ``backend="cuda"``, where the check runs on the
    GPU after the transfer instead of as a host pass over the batch)."""
    if not (bool(xp.isfinite(points).all()) and bool(xp.isfinite(normals).all())):
        raise ParameterError("points and normals must be finite (found NaN or inf)")
    lengths_sq = xp.einsum("bmi,bmi->bm", normals, normals)
    if bool((lengths_sq < _ZERO_NORMAL_SQ).any()):
        b, i = (int(v) for v in xp.argwhere(lengths_sq < _ZERO_NORMAL_SQ)[0])
        raise ParameterError(f"normal {i} of grasp {b} has zero length; normals must be nonzero")


def good_grasps(points, normals, xp=np):
    """``[B]`` bool: the grasps that pass ``check_values`` (points and normals ``[B, m, 3]`` finite,
    normals nonzero), with the array module ``xp``; ``backend="cuda"`` masks a launch's grasps with it
    on the GPU without stopping there."""
    finite = xp.isfinite(points).all(axis=(1, 2)) & xp.isfinite(normals).all(axis=(1, 2))
    lengths_sq = xp.einsum("bmi,bmi->bm", xp.nan_to_num(normals), xp.nan_to_num(normals))
    return finite & (lengths_sq >= _ZERO_NORMAL_SQ).all(axis=1)


def _on_gpu(a) -> bool:
    """Whether ``a`` is an array in GPU memory that CuPy can take without a copy (CUDA array interface:
    CuPy, PyTorch, Numba, a JAX array on one GPU)."""
    if not hasattr(type(a), "__cuda_array_interface__"):
        return False
    try:
        a.__cuda_array_interface__  # noqa: B018  (a JAX array on the CPU has the attribute, and raises)
    except Exception:
        return False
    return True


def _validate(points, normals, mu, rho, cone, tol, max_iter, devices, values: bool = True, xp=np):
    # Float inputs keep their precision here (no float64 copy of a large float32 batch); the kernels cast.
    # values=False leaves the elementwise checks (check_values) to the caller.  xp: the array module of
    # points and normals (CuPy: GPU arrays for backend="cuda", validated where they are).
    try:
        points = xp.asarray(points)
        normals = xp.asarray(normals)
    except TypeError as err:  # CuPy refuses an implicit copy to the host
        raise ParameterError(
            f'points and normals in GPU memory need backend="cuda" (or a copy to the host): {err}'
        ) from err
    if points.dtype.kind not in "fiub" or normals.dtype.kind not in "fiub":
        raise ParameterError(
            f"points and normals must be real numbers, got {points.dtype} and {normals.dtype}"
        )
    points = points if points.dtype.kind == "f" else points.astype(np.float64)
    normals = normals if normals.dtype.kind == "f" else normals.astype(np.float64)
    if points.ndim != 3 or points.shape[-1] != 3 or normals.shape != points.shape:
        raise ParameterError(
            f"points and normals must both be [B, m, 3] arrays, got {points.shape} and {normals.shape}"
        )
    m = points.shape[1]
    if not 2 <= m <= 8:
        raise ParameterError(f"the number of contacts m must be between 2 and 8, got {m}")
    if values:
        check_values(points, normals)
    batch = points.shape[0]
    # Checked before broadcasting: a scalar is one check, not B.  On the host: they are small.
    mu, rho = (_cupy().asnumpy(a) if _on_gpu(a) else a for a in (mu, rho))
    for name, a in (("mu", mu), ("rho", rho)):
        if np.ndim(a) > 1:
            raise ParameterError(f"{name} must be a scalar or a [B] array, got shape {np.shape(a)}")
        if np.asarray(a).dtype.kind not in "iuf":  # a string such as "0.5" (or True) is no number
            raise ParameterError(f"{name} must be a number or an array of numbers, got {a!r}")
    mu, rho = (np.asarray(a, np.float64) for a in (mu, rho))
    if not np.all(np.isfinite(mu)) or np.any(mu < 0):
        raise ParameterError("mu must be a finite non-negative scalar or [B] array")
    if not np.all(np.isfinite(rho)) or np.any(rho <= 0):
        raise ParameterError("rho must be a finite positive scalar or [B] array (metres)")
    for name, a in (("mu", mu), ("rho", rho)):
        if a.ndim == 1 and a.shape not in ((batch,), (1,)):
            raise ParameterError(f"{name} must be a scalar or a [B] array with B = {batch}, got {a.shape}")
    mu, rho = (np.broadcast_to(a, (batch,)) for a in (mu, rho))
    if cone != "exact":
        if isinstance(cone, bool) or not isinstance(cone, (int, np.integer)) or cone < 3:
            raise ParameterError(f'cone must be "exact" or an integer number of edges >= 3, got {cone!r}')
        cone = int(cone)
    if isinstance(tol, bool) or not isinstance(tol, (int, float, np.integer, np.floating)):
        raise ParameterError(f"tol must be a number in [0, 1), got {tol!r}")
    if not (np.isfinite(tol) and 0 <= tol < 1):
        raise ParameterError(
            f"tol must be in [0, 1), got {tol} (a relative gap of 1 or more closes every bracket at once, "
            "before it has certified anything)"
        )
    if max_iter is None:
        max_iter = default_max_iter(m, cone)
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)):
        raise ParameterError(f"max_iter must be an integer, got {max_iter!r}")
    if not 1 <= int(max_iter) <= MAX_VERTICES - 7:
        raise ParameterError(f"max_iter must be between 1 and {MAX_VERTICES - 7}, got {max_iter}")
    n_devices = 1 if devices is None else int(devices)
    if n_devices < 1:
        raise ParameterError(f"devices must be a positive number of JAX devices, got {devices}")
    check_device_count(n_devices)
    return points, normals, mu, rho, cone, float(tol), int(max_iter), n_devices


def check_device_count(devices: int) -> None:
    """``ParameterError`` if JAX has fewer than ``devices`` devices."""
    if devices > jax.device_count():
        raise ParameterError(f"devices={devices}: only {jax.device_count()} JAX devices are available")


def evaluate(
    points,
    normals,
    *,
    mu=0.5,
    rho=1.0,
    cone: str | int = "exact",
    tol: float = DEFAULT_TOL,
    max_iter: int | None = None,
    devices: int | None = None,
    sign_only: bool = False,
    chunk: int | None = None,
    backend: str = "jax",
    redo_overflow: bool = False,
) -> dict:
    """All per-grasp kernel outputs (host arrays ``[B]``, fields of ``HullResult``); see ``grasp_quality``."""
    on_gpu = backend == "cuda"  # the elementwise checks then run on the GPU (native.py)
    xp = np
    if on_gpu and (_on_gpu(points) or _on_gpu(normals)):  # GPU arrays stay there: no copy to the host
        xp = _cupy()
    points, normals, mu, rho, cone, tol, max_iter, n_devices = _validate(
        points, normals, mu, rho, cone, tol, max_iter, devices, values=not on_gpu, xp=xp
    )
    out = _run_kernels(points, normals, mu, rho, cone, tol, max_iter, n_devices, devices=devices,
                       sign_only=sign_only, chunk=chunk, backend=backend)  # fmt: skip
    _guard_precision(out, points, normals, mu, rho, cone=cone, tol=tol, max_iter=max_iter,
                     sign_only=sign_only, xp=xp)  # fmt: skip
    if redo_overflow:
        from patchtree_jax.grasp.native import redo_overflowed

        redo_overflowed(out, points, normals, mu, rho, cone=cone, tol=tol, max_iter=max_iter,
                        sign_only=sign_only)  # fmt: skip
    return out


def _guard_precision(out: dict, points, normals, mu, rho, *, cone, tol, max_iter, sign_only, xp) -> None:
    """Grasps the kernels' dtype cannot resolve (``wrench_floor_fraction`` above ``MAX_FLOOR_FRACTION``)
    are computed again in float64, or reported unknown (``native.recompute_precision_limited``); a
    bracket that came out inverted beyond the floor (``lower > upper + atol``) is not converged."""
    if len(out["lower"]) == 0:
        return
    from patchtree_jax.grasp.native import recompute_precision_limited

    dtype = out["lower"].dtype
    eps = float(np.finfo(dtype).eps)
    # The batch's worst case first, in one pass over the coordinates (|p|^2 <= 3 max|p_i|^2, and
    # sqrt(1 + |p|^2 / rho^2) bounds both terms of the scale): on the usual batches nothing is limited,
    # and every grasp gets that bound as its fraction. Otherwise the exact per-grasp fractions decide.
    # backend="cuda" hands over the largest coordinate (taken on the GPU) and the inverted brackets
    # (found as each launch came back), so that the guard adds no pass over a large batch to the stream.
    hints = out.pop("guard_inputs", None)
    frac: np.ndarray | float | None = None
    if xp is np or hints is not None:
        if hints is not None:
            coordinate = hints["max_abs_coordinate"]
        else:  # no temporary
            coordinate = max(float(points.max()), -float(points.min())) if points.size else 0.0
        rho = np.asarray(rho, np.float64)
        # a broadcast scalar (stride 0) is one value, not B to scan
        rho_least = float(rho.flat[0]) if rho.size and rho.strides == (0,) * rho.ndim else float(rho.min())
        bound = 256.0 * eps * math.sqrt(1.0 + 3.0 * coordinate**2 / rho_least**2)
        if bound <= MAX_FLOOR_FRACTION:
            frac = bound
    if frac is None:
        frac = wrench_floor_fraction(points, normals, mu, rho, dtype, xp)
        limited = frac > MAX_FLOOR_FRACTION
        if limited.any():
            hints = None  # recomputed brackets: look at them all again
            float64_ok = frac * (np.finfo(np.float64).eps / eps) <= MAX_FLOOR_FRACTION
            recompute_precision_limited(
                out, limited, points, normals, mu, rho, cone=cone, tol=tol, max_iter=max_iter,
                sign_only=sign_only, float64_ok=float64_ok,
            )  # fmt: skip
    # lower is clipped at 0 (upper <= 0: certified not force closure), so only a positive one can invert;
    # an inverted bracket has lower > max(upper, 0) in its own dtype too, so only those are looked at
    # closely (lower > upper alone would take in every grasp that is not force closure: half a batch).
    if hints is None:
        suspect = np.flatnonzero(out["lower"] > np.maximum(out["upper"], 0))
    else:
        suspect = hints["suspect"]
    if suspect.size:
        frac_s = frac[suspect] if isinstance(frac, np.ndarray) else frac
        mu_s = np.broadcast_to(np.asarray(mu, np.float64), out["lower"].shape)[suspect]
        lower, upper = out["lower"][suspect].astype(np.float64), out["upper"][suspect].astype(np.float64)
        inverted = suspect[lower > np.maximum(upper, 0) + frac_s * (1.0 + mu_s)]
        out["converged"][inverted] = False
        out["quality"][inverted] = np.minimum(out["quality"][inverted], np.maximum(out["upper"][inverted], 0))


def _run_kernels(
    points, normals, mu, rho, cone, tol, max_iter, n_devices, *, devices, sign_only, chunk, backend
) -> dict:
    """The kernels of ``backend`` on inputs ``_validate`` returned (``evaluate`` without the redo)."""
    on_gpu = backend == "cuda"
    if backend != "jax":
        if backend not in BACKENDS:
            raise ParameterError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
        if devices not in (None, 1):
            raise ParameterError(f'devices={devices} applies to backend="jax" only')
        return evaluate_native(
            points, normals, mu, rho, cone=cone, tol=tol, max_iter=max_iter, sign_only=sign_only,
            backend=backend, dtype=np.dtype(_dtype()), check_values=on_gpu,
        )  # fmt: skip
    batch, m = points.shape[:2]
    if chunk is None:
        # CPU: lanes of a 2048-grasp chunk keep their polytopes in cache (measured 1.7x faster than 16384)
        chunk = 1 << 11 if jax.default_backend() == "cpu" else 1 << 18
    chunk = _bucket(chunk, n_devices)
    dtype = _dtype()
    out = _empty_out(batch, dtype)
    devs = tuple(jax.devices()[:n_devices])
    tiers = capacity_tiers(m, cone)
    for start in range(0, batch, chunk):
        sel = np.arange(start, min(start + chunk, batch))
        size = _bucket(sel.size, n_devices)
        pad = np.concatenate([sel, np.full(size - sel.size, sel[0])])
        args = (points[pad], normals[pad], mu[pad], rho[pad])
        r = _run_bucket(*args, tol, max_iter, cone, tiers, sign_only, devs)
        for f in HullResult._fields:
            out[f][sel] = r[f][: sel.size]
    return out


def grasp_quality(
    points,
    normals,
    *,
    mu=0.5,
    rho=1.0,
    cone: str | int = "exact",
    tol: float = DEFAULT_TOL,
    max_iter: int | None = None,
    devices: int | None = None,
    return_info: bool = False,
    backend: str = "jax",
    redo_overflow: bool = False,
):
    """Force closure and Ferrari–Canny quality of a batch of grasps, with a certified bracket.

    ``points [B, m, 3]``: contact points in metres in the centre-of-mass frame, m = 2 to 8 contacts;
    ``normals [B, m, 3]``: outward normals (normalised here; zero or non-finite entries raise
    ``ParameterError``); ``mu``: friction coefficient (scalar or ``[B]``); ``rho``: torque scale in metres
    (torque is divided by it; scalar or ``[B]``); ``cone``: ``"exact"`` circular cones or ``k`` edges
    (DESIGN.md frame); ``tol`` (in [0, 1)): relative gap at which the bracket counts as closed,
    ``upper - lower <= tol * upper + atol``,
    where ``atol = 256 eps`` times the largest wrench norm is the floor the dtype resolves (about 3e-5
    (1 + mu) in float32 for contacts near the centre of mass, 6e-14 in float64; qualities near it have a
    larger relative gap; a grasp whose float32 floor would exceed 2e-4 (1 + mu), contacts beyond about
    6 rho, is computed in float64: ``MAX_FLOOR_FRACTION``); ``max_iter``: support queries per grasp;
    ``devices``: shard the batch over this many JAX devices; ``backend``: ``"jax"`` (the XLA kernel,
    default), ``"c"`` (the fused per-grasp C++ kernel, compiled at first use by the system compiler;
    OpenMP threads) or ``"cuda"`` (the same kernel on an NVIDIA GPU through CuPy) — same algorithm,
    tolerances and certified bracket (``native.py``).  With ``"cuda"``, points and normals already in
    GPU memory (CuPy, PyTorch, a JAX array on one GPU: anything with the CUDA array interface) are read
    where they are, without a copy to the host; the results come back as host arrays.
    ``redo_overflow``: grasps whose polytope outgrew the largest capacity tier before the bracket closed
    (``converged`` False; 1.5 %, 3.6 % and 8.6 % of the force-closure grasps among bench_quality's
    m = 3, 4, 5 exact-cone grasps, and more among well-balanced ones: the planner's best grasps, whose
    h(u) is nearly flat around its minimum) are computed again in float64 with 4x the capacities by the
    fused C++ kernel (``native.redo_overflowed``), which closes the bracket on nearly all of them; off
    by default, as it costs 5 to 17 % of the exact-cone throughput there.  The planner turns it on.

    Returns ``(force_closure [B] bool, quality [B])``; ``quality`` is the certified lower bound of
    ``d = min_{|u|=1} max_{w in W} u^T w`` (equation (1)), rounding included (``QualityInfo``), and 0
    unless force closure is certified, so a grasp is never scored above its true value.  ``converged``:
    the certified bracket is within ``tol * upper + 2 atol``.  With ``return_info=True`` returns a
    ``QualityInfo``.
    Float32 unless ``jax_enable_x64`` is on (then float64).
    """
    out = evaluate(
        points, normals, mu=mu, rho=rho, cone=cone, tol=tol, max_iter=max_iter, devices=devices,
        backend=backend, redo_overflow=redo_overflow,
    )  # fmt: skip
    if return_info:
        return QualityInfo(
            force_closure=out["force_closure"],
            quality=out["quality"],
            lower=out["lower"],
            upper=out["upper"],
            converged=out["converged"],
            iterations=out["iterations"],
        )
    _warn_unconverged(out["converged"], out["force_closure"], redo_overflow)
    return out["force_closure"], out["quality"]


def _warn_unconverged(converged, force_closure, redo_overflow: bool) -> None:
    """A caller that asked for no ``QualityInfo`` cannot see convergence: say how many stopped short.

    Their quality is the certified lower bound, below the value (an exact cone can then score below
    its inscribed k-edge pyramid), never above it.
    """
    open_bracket = np.asarray(force_closure, dtype=bool) & ~np.asarray(converged, dtype=bool)
    count = int(open_bracket.sum())
    if count:
        hint = "" if redo_overflow else "; redo_overflow=True computes them again in float64"
        warnings.warn(
            f"grasp_quality: {count} of {open_bracket.size} force-closure grasps did not close their "
            f"bracket (their quality is the certified lower bound, below the true value); "
            f"return_info=True gives the brackets{hint}; refine_bracket closes those of a few grasps "
            "without the kernels' capacities",
            RuntimeWarning,
            stacklevel=3,
        )


def force_closure(
    points,
    normals,
    *,
    mu=0.5,
    rho=1.0,
    cone: str | int = "exact",
    devices: int | None = None,
    backend: str = "jax",
    redo_overflow: bool = False,
):
    """Force-closure verdict ``[B] bool`` of a batch of grasps (``[B, m, 3]`` points and normals, as in
    ``grasp_quality``): the origin strictly inside CH(W), which is the paper's rank(G) = 6 and
    -w_c in int C.  The same inner-polytope iteration, stopped as soon as the sign is certified: an inner
    polytope containing the origin proves force closure, a support value ``h(u) <= 0`` disproves it.
    A grasp whose polytope outgrew the capacities first counts as not force closure, unless
    ``redo_overflow`` (as in ``grasp_quality``) decides it again."""
    out = evaluate(
        points, normals, mu=mu, rho=rho, cone=cone, tol=DEFAULT_TOL, devices=devices, sign_only=True,
        backend=backend, redo_overflow=redo_overflow,
    )  # fmt: skip
    return out["force_closure"]


def quality_kernel(
    points: jnp.ndarray,
    normals: jnp.ndarray,
    mu: jnp.ndarray | float,
    rho: jnp.ndarray | float,
    *,
    cone: str | int = "exact",
    tol: float = DEFAULT_TOL,
    max_iter: int | None = None,
    caps: Capacities | None = None,
) -> HullResult:
    """Traceable batched kernel (no host work): ``points, normals [B, m, 3]`` jax arrays, ``mu, rho``
    scalars or ``[B]``.  One capacity tier (the middle one by default), no compaction: use inside
    ``jax.jit`` (e.g. a planner's own jitted step); overflowing grasps come back with
    ``overflow = True`` and ``converged = False``.
    Invalid grasps (NaN, zero normals) give quality 0 and ``force_closure = False`` instead of an error."""
    m = points.shape[-2]
    caps = caps or capacity_tiers(m, cone)[1]
    max_iter = default_max_iter(m, cone) if max_iter is None else max_iter
    batch = points.shape[0]
    mu = jnp.broadcast_to(jnp.asarray(mu, points.dtype), (batch,))
    rho = jnp.broadcast_to(jnp.asarray(rho, points.dtype), (batch,))
    state = jax.vmap(functools.partial(hull_init, cone=cone, caps=caps), in_axes=(0, 0, 0, 0, None))(
        points, normals, mu, rho, jnp.asarray(tol, points.dtype)
    )
    state = hull_advance_batch(state, jnp.int32(max_iter), cone=cone, caps=caps)
    return jax.vmap(hull_result)(state)
