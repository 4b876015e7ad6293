"""Fused one-grasp-per-thread backends of the quality kernel: CUDA (``backend="cuda"``) and C++ (``"c"``).

``epa_kernel.cu`` holds the algorithm of ``hull.py`` (the same seed simplex, support queries, stopping
rule, tolerances and certified bracket) as one sequential function per grasp, so that a grasp's polytope
stays in its own thread's memory for the whole run instead of going through memory at every step of a
batched XLA loop.  Its beneath–beyond insertion keeps facet adjacency (horizon by neighbours, new facets
linked by rotating about 3-faces) instead of sorting ridge keys, and derives each new normal from the two
facets at its horizon ridge.  Every facet carries a bound on its plane's misfit at its vertices (rounding
that compounds over generations of such normals); a new plane whose bound is too loose is measured
against the ridge's vertices, and recomputed from them if it misses.  Grasps whose friction cones' forces
all lie in one open half-space are answered (not force closure) before any polytope is built.
One capacity (the largest tier of ``capacity_tiers``) serves every grasp: a thread only ever scans the
facet slots its own polytope has used.

* ``"cuda"``: compiled at first use by NVRTC through CuPy (``pip install cupy-cuda12x`` or
  ``cupy-cuda13x``; an NVIDIA GPU).  Exact cones run the warp driver: one grasp per warp of 32
  threads, whose lanes share each insertion's loops over a polytope kept in a per-warp scratch area of
  global memory (80 KB for m = 3; every resident warp gets one).  k-edge cones, whose polytopes are
  small, run the thread driver: one grasp per thread, the polytope in local memory (about 84 KB for
  m = 3, 166 to 169 KB for m = 4 and 5), which the driver reserves for every resident thread.  The
  batch is streamed (``_run_cuda``): launches of up to 2^16 to 2^19 grasps alternate between two CUDA streams,
  so that copies, checks, the float64 redo and the unpacking of one launch overlap the next one's
  kernel.  Points and normals already on the GPU (the CUDA array interface) are read in place.  In a
  process where JAX has preallocated most of the GPU, set ``XLA_PYTHON_CLIENT_PREALLOCATE=false``.
* ``"c"``: compiled at first use by the system C++ compiler (``$CXX``, else ``c++``/``g++``/``clang++``),
  OpenMP threads over grasps when the compiler has OpenMP.  The shared library is cached under
  ``$PATCHTREE_CACHE/native`` (default ``~/.cache/patchtree-jax/native``), keyed by a hash of source
  and flags; a load renews its file time, so the cache's size limit (``_cache``) keeps builds in use.

Both return host arrays: the fields of ``hull.HullResult``, and the work done per
grasp (``work_facets_scanned``: facet slots tested for visibility; ``work_facets_made``;
``work_planes_checked``: new planes measured against their vertices), which the benchmarks turn into an
operation count.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from patchtree_jax.errors import ParameterError

SOURCE = Path(__file__).with_name("epa_kernel.cu")
BACKENDS = ("jax", "c", "cuda")
# CUDA launch: threads per block, the resident blocks per multiprocessor asked of the compiler
# (__launch_bounds__; more blocks cap the registers), and the driver: "thread" (one grasp per thread),
# "persistent" (threads take grasps from a counter) or "warp" (one grasp per warp of 32 threads, the
# polytope in global memory shared by the lanes; persistent warps).  PATCHTREE_CUDA_LAUNCH="128,2",
# "128,2,persistent" or "128,4,warp" overrides both defaults (tuning).
# Defaults, from experiments/tune_cuda.py on an H100 (BENCHMARKS.md): exact cones run the warp driver,
# 4.7x the thread driver for m = 3 and 6.3x for m = 5 (their large polytopes are where sharing the
# scans pays); k-edge cones, whose polytopes are small, keep the thread driver (the warp one ran m = 4,
# k = 8 at 0.92x).  (128, 4): 128 registers a thread, 512 resident threads a multiprocessor.
_CUDA_LAUNCH = {"exact": (128, 4, "warp"), "edges": (128, 4, "thread")}
_CUDA_DRIVERS = ("thread", "persistent", "warp")


def _cuda_launch(cone: str | int = "exact") -> tuple[int, int, str]:
    text = os.environ.get("PATCHTREE_CUDA_LAUNCH")
    if not text:
        return _CUDA_LAUNCH["exact" if cone == "exact" else "edges"]
    parts = text.split(",")
    ok = len(parts) in (2, 3) and all(p.strip().isdigit() for p in parts[:2])
    if not ok or (len(parts) == 3 and parts[2] not in _CUDA_DRIVERS[1:]):
        raise ParameterError(
            f'PATCHTREE_CUDA_LAUNCH must be "BLOCK,MIN_BLOCKS[,persistent|warp]", not {text!r}'
        )
    block, min_blocks = int(parts[0]), int(parts[1])
    driver = parts[2] if len(parts) == 3 else "thread"
    if driver == "warp" and block % 32:
        raise ParameterError(f"PATCHTREE_CUDA_LAUNCH: the warp driver needs whole warps, not {block} threads")
    return block, min_blocks, driver


def _warp_scratch_bytes(m: int, cone: str | int, dtype: np.dtype) -> int:
    """Bytes of one warp's polytope for the warp driver: ``scratch_layout`` of ``epa_kernel.cu`` (each
    array rounded up to 8 bytes), for the capacities of ``_defines``."""
    from patchtree_jax.grasp.quality import capacity_tiers

    caps = capacity_tiers(m, cone)[-1]
    f, h, r = caps.facets, caps.horizon, np.dtype(dtype).itemsize
    sizes = [8 * f, r * 6 * f, r * f, r * f, r * f, r * 6 * 64, r * 6 * h, r * h, r * h]
    sizes += [2 * 6 * f, 2 * h, 2 * h, 2 * h, 2 * 5 * h, 2 * caps.visible, 6 * f, f, h, h, 5 * h]
    return sum(-(-n // 8) * 8 for n in sizes)


_HOST_CHUNK = 1 << 16
#: The kernels' sentinel for no upper bound (``(real)3.0e38`` in epa_kernel.cu).
_NO_BOUND = 3.0e38

# The output flags of the kernel (ints[:, 0]) that evaluate_native returns as bool fields.
_FLAG_BITS = (("force_closure", 1), ("converged", 2), ("overflow", 4))
# CUDA launches: grasps a launch once the stream pipeline is full, the power of two nearest an eighth
# of the batch within these bounds (PATCHTREE_CUDA_CHUNK overrides; a number at least the batch gives
# one launch), and of the first launch, whose copy no kernel hides.  Measured on H100s (BENCHMARKS.md,
# eighth session): at 10^6 grasps 2^17 a launch was best (2^16 0.98x, 2^18 0.95x), at 10^7 2^19
# (2^18 0.99x, 2^17 0.96x).
_CUDA_CHUNK_RANGE = (1 << 16, 1 << 19)
_CUDA_FIRST_CHUNK = 1 << 15


# The overflow redo's build (``redo_overflowed``): the largest tier's capacities times this.  Measured on
# the grasps of 20,000 of bench_quality's that outgrew the largest tier (float64): 4x converges 143 of 145
# for m = 3, 520 of 528 for m = 4 and 1,454 of 1,475 for m = 5, as many as 8x (144, 520, 1,454); the
# largest polytopes had 3,984, 7,845 and 5,926 facets.
OVERFLOW_CAPACITY_SCALE = 4


def _defines(m: int, cone: str | int, dtype: np.dtype, capacity_scale: int = 1) -> list[str]:
    from patchtree_jax.grasp.quality import capacity_tiers

    caps = capacity_tiers(m, cone)[-1]
    caps = type(caps)(*(int(c) * int(capacity_scale) for c in caps))
    per_disk = 4 if cone == "exact" else int(cone)
    real = "double" if dtype == np.float64 else "float"
    info = np.finfo(dtype)
    return [
        f"-DPT_REAL={real}",
        f"-DPT_EPS={float(info.eps)!r}",
        f"-DPT_TINY={float(info.tiny)!r}",
        f"-DPT_M={m}",
        f"-DPT_POOL={m * per_disk}",
        f"-DPT_FACETS={caps.facets}",
        f"-DPT_VISIBLE={caps.visible}",
        f"-DPT_HORIZON={caps.horizon}",
    ]


def _edge_angles(cone: str | int, dtype: np.dtype) -> np.ndarray:
    """``[per_disk, 2]`` cos, sin of the angles ``2 pi j / per_disk`` of the points each disk puts in the
    kernel's pool: the k cone edges of DESIGN.md, or 4 seed points per disk for exact cones."""
    per_disk = 4 if cone == "exact" else int(cone)
    theta = 2.0 * np.pi * np.arange(per_disk) / per_disk
    return np.ascontiguousarray(np.stack([np.cos(theta), np.sin(theta)], -1), dtype)


def _cache_dir() -> Path:
    from patchtree_jax._cache import cache_root

    return cache_root() / "native"


def _find_compiler() -> str | None:
    for name in (os.environ.get("CXX"), "c++", "g++", "clang++"):
        if name and shutil.which(name):
            return name
    return None


def compiler_available() -> bool:
    """Whether ``backend="c"`` can build here: ``$CXX``, else ``c++``/``g++``/``clang++``, on PATH."""
    return _find_compiler() is not None


def _compiler() -> str:
    name = _find_compiler()
    if name is None:
        raise ParameterError('backend="c" needs a C++ compiler on PATH (set CXX, or install g++)')
    return name


def _host_isa_flags(cpuinfo: str | None = None) -> list[str]:
    """Instruction-set options of the host build.  Every x86-64 CPU since 2008 has popcnt, which the
    rotation walks use; AVX2 (8 floats a vector instead of 4: the loops over pool points and facet
    slots, 1.03 to 1.06 times the speed, same bits) only where this CPU lists it in /proc/cpuinfo
    (``cpuinfo``: that file's text), so that a library in a cache shared by several machines is never
    loaded by one that lacks what it was built for (the options are part of the cache key)."""
    if platform.machine() not in ("x86_64", "AMD64"):
        return []
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:
            cpuinfo = ""
    flags = next((line.split(":", 1)[1].split() for line in cpuinfo.splitlines()
                  if line.startswith("flags")), [])  # fmt: skip
    return ["-mpopcnt", "-mavx2"] if "avx2" in flags else ["-mpopcnt"]


@functools.lru_cache(maxsize=32)
def _host_library(defines: tuple[str, ...]) -> ctypes.CDLL:
    """Compile (once, cached on disk) and load the host build of the kernel for these defines."""
    cxx = _compiler()
    # -fno-math-errno lets sqrt compile to one instruction (same results); -ffp-contract=off keeps
    # a * b + c two roundings on every CPU (the same bits with or without fused multiply-adds).
    base = [cxx, "-x", "c++", "-std=c++17", "-O3", "-fno-math-errno", "-ffp-contract=off"]
    base += ["-shared", "-fPIC", *defines, *_host_isa_flags()]
    source = SOURCE.read_bytes()
    for openmp in (["-fopenmp"], []):  # OpenMP when the compiler has it, else one thread
        flags = base + openmp
        digest = hashlib.sha256(source + " ".join(flags).encode()).hexdigest()[:20]
        lib = _cache_dir() / f"epa-{digest}.so"
        if not lib.exists():
            lib.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(suffix=".so", dir=lib.parent)
            os.close(fd)
            proc = subprocess.run([*flags, str(SOURCE), "-o", tmp], capture_output=True, text=True)
            if proc.returncode != 0:
                os.unlink(tmp)
                if openmp:
                    continue
                last = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
                raise ParameterError(f"{SOURCE.name}: the C++ compiler {cxx} failed: {last}")
            os.replace(tmp, lib)  # atomic: a concurrent build leaves one whole library
        dll = ctypes.CDLL(str(lib))
        dll.epa_quality_host.restype = None
        try:
            os.utime(lib)  # recently used: the last to go when the cache is pruned
        except OSError:
            pass
        return dll
    raise AssertionError("unreachable")


def _cupy():
    """CuPy, or a ParameterError saying how to get it."""
    try:
        import cupy
    except ImportError as err:
        raise ParameterError(
            'backend="cuda" needs CuPy and an NVIDIA GPU (pip install cupy-cuda12x or cupy-cuda13x)'
        ) from err
    return cupy


@functools.lru_cache(maxsize=32)
def _cuda_function(defines: tuple[str, ...], name: str = "epa_quality", carveout: int | None = None,
                   device: int = 0):  # fmt: skip
    """The compiled kernel ``name`` for these defines, loaded on GPU ``device`` (the current one);
    ``carveout``: the share of a multiprocessor's L1/shared memory to ask for shared memory, in percent
    (a hint: the driver takes the next supported size up; the rest is L1), or the driver's choice."""
    cupy = _cupy()
    # PATCHTREE_NVRTC_FLAGS: extra NVRTC options, e.g. "--fmad=false" (no contraction into fused
    # multiply-adds: the two drivers then give the same bits; experiments/gpu_fmad_call.sh).
    extra = tuple(os.environ.get("PATCHTREE_NVRTC_FLAGS", "").split())
    module = cupy.RawModule(code=SOURCE.read_text(), options=("-std=c++17", *defines, *extra))
    fn = module.get_function(name)
    if carveout is not None:
        fn.preferred_shared_memory_carveout = carveout
    return fn


def _cuda_carveout() -> int | None:
    """``$PATCHTREE_CUDA_CARVEOUT`` (tuning): the shared-memory carve-out in percent, else None."""
    text = os.environ.get("PATCHTREE_CUDA_CARVEOUT", "").strip()
    if not text:
        return None
    if not text.isdigit() or int(text) > 100:
        raise ParameterError(f"PATCHTREE_CUDA_CARVEOUT must be a percentage from 0 to 100, not {text!r}")
    return int(text)


def _resident_blocks(fn, block: int, shared_per_sm: int = 228 * 1024) -> int:
    """Blocks of ``block`` threads that fit on one multiprocessor at once, from the compiled kernel's
    registers a thread (65,536 registers and 2,048 threads a multiprocessor on every GPU since Volta;
    allocated in units of 8 a thread) and its static shared memory a block (the warp driver's setups;
    ``shared_per_sm`` bytes a multiprocessor, of which 1 KiB a block is reserved)."""
    regs = -(-max(1, int(getattr(fn, "num_regs", 0) or 255)) // 8) * 8
    blocks = min(2048, 65536 // regs) // block
    shared = int(getattr(fn, "shared_size_bytes", 0) or 0)
    if shared:
        blocks = min(blocks, shared_per_sm // (shared + 1024))
    return max(1, blocks)


@dataclass(frozen=True)
class _Call:
    """What a kernel pass computes, besides the grasps and the precision."""

    cone: str | int
    tol: float
    max_iter: int
    sign_only: bool
    backend: str
    driver: str = "thread"  # backend "c" only: "warp" runs the CUDA warp driver emulated on one lane
    capacity_scale: int = 1  # backend "c" only: the largest tier's capacities times this


def evaluate_native(
    points: np.ndarray,
    normals: np.ndarray,
    mu: np.ndarray,
    rho: np.ndarray,
    *,
    cone: str | int,
    tol: float,
    max_iter: int,
    sign_only: bool,
    backend: str,
    dtype: np.dtype,
    timings: dict | None = None,
    redo_float64: bool = True,
    emulate_warp: bool = False,
    check_values: bool = False,
    chunk: int | None = None,
) -> dict:
    """Kernel outputs (host arrays ``[B]``, the fields of ``HullResult``) of validated inputs
    ``points, normals [B, m, 3]`` (host arrays; for ``"cuda"`` also CuPy arrays), ``mu, rho [B]`` (host),
    with the C++ (``"c"``) or CUDA (``"cuda"``) build.
    ``timings``, if given, receives ``kernel_s``: the kernel's own seconds (CUDA events on the GPU; no
    transfers), and for CUDA the compiled kernel's ``registers`` and ``local_bytes`` per thread.

    In float32, a grasp that rounding left unresolved (flag bit 3: its polytope became inconsistent, a
    rotation walk finding no horizon crossing, a force-closure verdict its certificate cannot keep, a
    polytope rounding broke before the iteration budget ran out, or its seed simplex came out
    rank-deficient with a bound above the floor, as on wrench sets thin across their torques) is computed
    again in float64 when ``redo_float64``, and its bracket rounded outward to float32 (``redone_float64``
    marks them).  That happens to 0.15 to 0.2 % (m = 3) and 6.4 to 6.5 % (m = 5) of the benchmark's
    exact-cone grasps, and most of them then converge.  A grasp that stopped on a capacity is not
    (``redo_overflowed`` is its redo).

    ``emulate_warp`` (``backend="c"``): run the CUDA warp driver's code on the host instead, its lanes
    emulated by one (tests of that driver on machines without a GPU; slower than the thread driver).
    ``check_values``: check here that points and normals are finite and the normals nonzero
    (``quality.check_values``); for ``backend="cuda"`` on the GPU, after the transfer, instead of a host
    pass over the batch (what ``evaluate`` asks).
    ``chunk`` (``backend="cuda"``): grasps a launch once the stream pipeline is full (``_run_cuda``;
    default ``$PATCHTREE_CUDA_CHUNK``, else 2^16 to 2^19 by batch size); at least the batch: one
    launch, the kernel alone in
    ``timings``."""
    call = _Call(cone, tol, max_iter, sign_only, backend, "warp" if emulate_warp else "thread")
    grasps = (points, normals, mu, rho)
    t0 = time.perf_counter()
    if backend == "cuda":  # the float64 redo and the flags' unpacking run inside the stream of launches
        lower, upper, ints, redone, bools, guard = _run_cuda(*grasps, call, np.dtype(dtype), timings,
                                                             check_values, chunk, redo_float64)  # fmt: skip
        t1 = t2 = time.perf_counter()
    else:
        lower, upper, ints = _run(grasps, call, np.dtype(dtype), timings, check_values)
        t1 = time.perf_counter()
        redone = np.zeros(len(lower), bool)
        if redo_float64 and np.dtype(dtype) == np.float32:
            redone = _redo_in_float64(grasps, call, lower, upper, ints, timings)
        t2 = time.perf_counter()
        bools = {name: (ints[:, 0] & bit) != 0 for name, bit in _FLAG_BITS}
        guard = None
    # The kernels' "no upper bound" (3e38, as for an exactly flat pool) reads inf, as in the XLA kernel.
    upper[upper >= upper.dtype.type(_NO_BOUND)] = np.inf
    out = {
        "force_closure": bools["force_closure"],
        "quality": lower,
        "lower": lower,
        "upper": upper,
        "converged": bools["converged"],
        "iterations": ints[:, 1],
        "n_facets": ints[:, 2],
        "overflow": bools["overflow"],
        "max_visible": ints[:, 3],
        "max_horizon": ints[:, 4],
        "work_facets_scanned": ints[:, 5],
        "work_facets_made": ints[:, 6],
        "work_planes_checked": ints[:, 7],
        "redone_float64": redone,
    }
    if guard is not None:  # CUDA: what the precision guard needs, gathered during the launches
        out["guard_inputs"] = guard
    if timings is not None:  # host seconds of each phase (benchmarks)
        timings.update(run_s=t1 - t0, redo_s=t2 - t1, unpack_s=time.perf_counter() - t2)
    return out


def _float64_rows(rows, points, normals, mu, rho, call: _Call, dtype) -> tuple[np.ndarray, ...]:
    """The host build's float64 pass over the grasps ``rows`` of validated inputs (host or CuPy
    arrays): their bracket rounded outward to ``dtype``, and the per-grasp integers ``[r, 8]``."""
    host = lambda a: np.asarray(a.get() if hasattr(a, "get") else a)  # noqa: E731  (CuPy: to the host)
    grasps = tuple(np.ascontiguousarray(host(a[rows]), np.float64) for a in (points, normals))
    grasps += tuple(np.ascontiguousarray(np.asarray(a)[rows], np.float64) for a in (mu, rho))
    lo64, up64, ints64 = _run(grasps, call, np.dtype(np.float64), None)
    lo, up = _round_outward(lo64, up64, np.dtype(dtype))
    return lo, up, ints64


def _write_rows(out: dict, rows: np.ndarray, lower, upper, force_closure, ints64) -> None:
    """Results of a float64 pass into ``out`` (the dict of ``evaluate``) at ``rows``, in place."""
    flags64 = ints64[:, 0]
    out["lower"][rows] = lower
    out["upper"][rows] = upper
    out["quality"][rows] = np.where(force_closure, lower, 0)
    out["force_closure"][rows] = force_closure
    out["converged"][rows] = (flags64 & 2) != 0
    out["overflow"][rows] = (flags64 & 4) != 0
    for name, col in (("iterations", 1), ("n_facets", 2), ("max_visible", 3), ("max_horizon", 4)):
        out[name][rows] = ints64[:, col]


def redo_overflowed(
    out: dict,
    points: np.ndarray,
    normals: np.ndarray,
    mu: np.ndarray,
    rho: np.ndarray,
    *,
    cone: str | int,
    tol: float,
    max_iter: int,
    sign_only: bool,
) -> np.ndarray:
    """Computes again, in float64 with the largest tier's capacities times ``OVERFLOW_CAPACITY_SCALE``
    (the host build), the grasps of a kernel pass that stopped on a capacity before their bracket
    closed, and writes their results into ``out`` (the dict of ``evaluate``, any backend) in place.
    ``points, normals [B, m, 3]``, ``mu, rho [B]``: the pass's validated inputs (host or CuPy arrays).

    Both brackets are certified, so each grasp keeps their intersection, rounded outward to the dtype
    of ``out``; force closure holds if either pass certified it.  Returns the mask ``[B]`` of grasps
    computed again (none, with a warning, where no C++ compiler is found).
    """
    redo = np.asarray(out["overflow"]) & ~np.asarray(out["converged"])
    if not redo.any():
        return redo
    if not compiler_available():
        warnings.warn(
            f"{int(redo.sum())} grasps outgrew the kernel's capacities and stay unconverged: their "
            "float64 redo with larger capacities needs a C++ compiler (set CXX, or install g++)",
            RuntimeWarning,
            stacklevel=3,
        )
        return np.zeros_like(redo)
    rows = np.flatnonzero(redo)
    call = _Call(cone, tol, max_iter, sign_only, "c", capacity_scale=OVERFLOW_CAPACITY_SCALE)
    lo_new, up_new, ints64 = _float64_rows(rows, points, normals, mu, rho, call, out["lower"].dtype)
    fc = out["force_closure"][rows] | ((ints64[:, 0] & 1) != 0)
    lower = np.maximum(out["lower"][rows], lo_new)
    upper = np.minimum(out["upper"][rows], up_new)
    _write_rows(out, rows, lower, upper, fc, ints64)
    return redo


def recompute_precision_limited(
    out: dict,
    limited: np.ndarray,
    points: np.ndarray,
    normals: np.ndarray,
    mu: np.ndarray,
    rho: np.ndarray,
    *,
    cone: str | int,
    tol: float,
    max_iter: int,
    sign_only: bool,
    float64_ok: np.ndarray,
) -> None:
    """Replaces in ``out`` (the dict of ``evaluate``, in place) the results of the grasps ``limited
    [B]`` that the pass's dtype could not resolve (``quality.wrench_floor_fraction``): by the host
    build's float64 pass where ``float64_ok [B]`` (its own floor is fine) and a C++ compiler is found,
    else by "nothing known" (lower 0, upper inf, not force closure, not converged), with a warning.
    Their first results are not kept: at that floor they are not certified."""
    rows = np.flatnonzero(limited & float64_ok) if out["lower"].dtype != np.float64 else np.zeros(0, int)
    done = np.zeros_like(limited)
    if rows.size and compiler_available():
        call = _Call(cone, tol, max_iter, sign_only, "c")
        lower, upper, ints64 = _float64_rows(rows, points, normals, mu, rho, call, out["lower"].dtype)
        _write_rows(out, rows, lower, upper, (ints64[:, 0] & 1) != 0, ints64)
        if "redone_float64" in out:
            out["redone_float64"][rows] = True
        done[rows] = True
    unknown = np.flatnonzero(limited & ~done)
    if unknown.size == 0:
        return
    warnings.warn(
        f"{unknown.size} grasps have torques too large against their forces for "
        f"{out['lower'].dtype} (|p x n| / rho far above 1: are the points and rho in the same units?) "
        "and score 0, unconverged"
        + ("" if out["lower"].dtype == np.float64 else
           "; enable jax_enable_x64 or install a C++ compiler (float64 pass) to evaluate them"),
        RuntimeWarning,
        stacklevel=3,
    )  # fmt: skip
    out["lower"][unknown] = 0
    out["upper"][unknown] = np.inf
    out["quality"][unknown] = 0
    out["force_closure"][unknown] = False
    out["converged"][unknown] = False


def _redo_in_float64(grasps, call: _Call, lower, upper, ints, timings: dict | None) -> np.ndarray:
    """Computes again in float64 the grasps of a float32 pass flagged unresolved (bit 3), writing
    their results into ``lower, upper [B]`` (rounded outward to float32) and ``ints [B, 8]`` in place.
    Returns the mask of grasps redone; none if the GPU has no memory for the float64 build (a warning)."""
    redone = (ints[:, 0] & 8) != 0
    if not redone.any():
        return redone
    extra: dict = {}
    try:
        lo64, up64, ints64 = _run(tuple(a[redone] for a in grasps), call, np.dtype(np.float64), extra)
    except Exception as err:  # the float64 build's larger stacks may not fit beside JAX
        if "OutOfMemory" not in type(err).__name__:
            raise
        warnings.warn(
            f"epa_kernel: no GPU memory for the float64 redo of {int(redone.sum())} grasps "
            "(they stay unconverged); set XLA_PYTHON_CLIENT_PREALLOCATE=false",
            RuntimeWarning,
            stacklevel=3,
        )
        return np.zeros_like(redone)
    _merge_redo(np.flatnonzero(redone), lo64, up64, ints64, lower, upper, ints, np.zeros_like(redone))
    if timings is not None:
        timings["kernel_s"] = timings.get("kernel_s", 0.0) + extra.get("kernel_s", 0.0)
    return redone


def _run(
    grasps: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    call: _Call,
    dtype: np.dtype,
    timings: dict | None,
    check_values: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One pass of the host kernel in ``dtype`` over ``grasps = (points, normals [B, m, 3], mu, rho
    [B])``: ``lower, upper [B]`` and the per-grasp integers ``[B, 8]`` (flags, iterations, n_facets,
    max_visible, max_horizon, scanned, made, checked).  The CUDA path is ``_run_cuda``."""
    points, normals, mu, rho = grasps
    cone, tol, max_iter, sign_only, backend = (
        call.cone, call.tol, call.max_iter, call.sign_only, call.backend
    )  # fmt: skip
    batch, m = points.shape[:2]
    dtype = np.dtype(dtype)
    defines = tuple(_defines(m, cone, dtype, call.capacity_scale))
    k_edges = 0 if cone == "exact" else int(cone)
    mu = np.ascontiguousarray(mu, dtype)
    rho = np.ascontiguousarray(rho, dtype)
    edge_cs = _edge_angles(cone, dtype)
    if backend == "c":
        if check_values:
            from patchtree_jax.grasp.quality import check_values as check

            check(points, normals)
        p = np.ascontiguousarray(points, dtype)
        n = np.ascontiguousarray(normals, dtype)
        warp = call.driver == "warp"
        lib = _host_library((*defines, "-DPT_WARP=1") if warp else defines)
        entry = lib.epa_quality_warp_host if warp else lib.epa_quality_host
        lower = np.empty(batch, dtype)
        upper = np.empty(batch, dtype)
        ints = np.empty((batch, 8), np.int32)
        ptr = lambda a: a.ctypes.data_as(ctypes.c_void_p)  # noqa: E731
        real_t = ctypes.c_double if dtype == np.float64 else ctypes.c_float
        t0 = time.perf_counter()
        # Chunks of 2^16 grasps: the call releases the GIL, and Ctrl-C is seen between chunks.
        for s0 in range(0, batch, _HOST_CHUNK):
            sl = slice(s0, min(batch, s0 + _HOST_CHUNK))
            entry(
                ptr(p[sl]), ptr(n[sl]), ptr(mu[sl]), ptr(rho[sl]), ptr(edge_cs), real_t(tol),
                ctypes.c_int(max_iter), ctypes.c_int(int(sign_only)), ctypes.c_int(k_edges),
                ctypes.c_longlong(sl.stop - s0),
                ptr(lower[sl]), ptr(upper[sl]), ptr(ints[sl]),
            )  # fmt: skip
        if timings is not None:
            timings["kernel_s"] = time.perf_counter() - t0
    else:
        raise ParameterError(f"backend must be one of {BACKENDS}, got {backend!r}")
    return lower, upper, ints


def _chunk_bounds(batch: int, chunk: int) -> list[tuple[int, int]]:
    """``[start, stop)`` of the CUDA launches over ``batch`` grasps: sizes doubling from
    ``_CUDA_FIRST_CHUNK`` up to ``chunk``, then ``chunk``, then halving back down where the batch has room
    (the first launch's copy to the GPU and the last one's fetch and float64 redo are the work no kernel
    hides, so both are small)."""
    if batch <= 0:
        return []
    size, ramp = max(1, min(chunk, _CUDA_FIRST_CHUNK)), []
    while size < chunk:
        ramp.append(size)
        size *= 2
    if batch >= 2 * sum(ramp) + chunk:
        middle = batch - 2 * sum(ramp)
        full, rest = divmod(middle, chunk)
        sizes = [*ramp, *[chunk] * full, *([rest] if rest else []), *ramp[::-1]]
    else:  # ramp up until the batch is used up
        sizes, left = [], batch
        for step in [*ramp, *[chunk] * (-(-batch // chunk))]:
            if left <= 0:
                break
            sizes.append(min(step, left))
            left -= sizes[-1]
    stops = np.cumsum(sizes).tolist()
    return list(zip([0, *stops[:-1]], stops, strict=True))


def _cuda_chunk(chunk: int | None, batch: int) -> int:
    """Grasps per launch: ``chunk``, else ``$PATCHTREE_CUDA_CHUNK``, else the power of two nearest
    ``batch / 8`` within ``_CUDA_CHUNK_RANGE``."""
    if chunk is None:
        text = os.environ.get("PATCHTREE_CUDA_CHUNK", "").strip()
        if text and not text.isdigit():
            raise ParameterError(f"PATCHTREE_CUDA_CHUNK must be a number of grasps, not {text!r}")
        low, high = _CUDA_CHUNK_RANGE
        chunk = int(text) if text else int(np.clip(2 ** round(np.log2(max(batch, 1) / 8)), low, high))
    if chunk < 1:
        raise ParameterError(f"chunk must be at least 1 grasp, got {chunk}")
    return int(chunk)


@dataclass
class _CudaKernel:
    """One compiled build of the kernel for a (cone, m, precision) and its launch geometry."""

    fn: object
    block: int
    driver: str
    dtype: np.dtype
    consts: tuple  # tol, max_iter, sign_only, k_edges, as the kernel takes them
    scratch_bytes: int = 0  # the warp driver's scratch a warp
    max_blocks: int | None = None  # persistent drivers: the blocks resident at once

    def grid(self, n: int) -> int:
        per_block = self.block // 32 if self.driver == "warp" else self.block
        return max(1, min(-(-n // per_block), self.max_blocks or n))

    def scratch(self, cupy, n: int):
        """The warp driver's scratch for a launch over up to ``n`` grasps (None for the others)."""
        if self.driver != "warp":
            return None
        return cupy.empty(self.grid(n) * (self.block // 32) * self.scratch_bytes, np.uint8)

    def launch(self, cupy, stream, p, n, mu, rho, edge, counter, scratch) -> tuple:
        """Runs the kernel over ``p, n [size, m, 3]``, ``mu, rho [size]`` (device arrays of its
        precision) on ``stream``; returns the device outputs ``lower, upper [size]``, ``ints [size, 8]``."""
        size = len(p)
        lower, upper = cupy.empty(size, self.dtype), cupy.empty(size, self.dtype)
        ints = cupy.empty((size, 8), np.int32)
        args = (p, n, mu, rho, edge, *self.consts, np.int64(size), lower, upper, ints, counter)
        if scratch is not None:
            args += (scratch,)
        self.fn((self.grid(size),), (self.block,), args, stream=stream)
        return lower, upper, ints


@functools.lru_cache(maxsize=8)
def _device_properties(device: int) -> dict:
    return _cupy().cuda.runtime.getDeviceProperties(device)  # slow (milliseconds): once a device


def _cuda_kernel(call: _Call, m: int, dtype: np.dtype) -> _CudaKernel:
    block, min_blocks, driver = _cuda_launch(call.cone)
    launch = (f"-DPT_BLOCK={block}", f"-DPT_MIN_BLOCKS={min_blocks}")
    scratch_bytes = 0
    if driver == "warp":
        scratch_bytes = _warp_scratch_bytes(m, call.cone, dtype)
        launch += ("-DPT_WARP=1", f"-DPT_SCRATCH={scratch_bytes}")
    else:
        launch += (f"-DPT_PERSISTENT={int(driver == 'persistent')}",)
    defines = (*_defines(m, call.cone, dtype), *launch)
    name = "epa_quality_warp" if driver == "warp" else "epa_quality"
    device = _cupy().cuda.Device().id
    fn = _cuda_function(defines, name, _cuda_carveout(), device)

    max_blocks = None
    if driver != "thread":  # persistent: as many blocks as can be resident at once, then loop
        props = _device_properties(device)
        shared_per_sm = int(props.get("sharedMemPerMultiprocessor", 228 * 1024))
        max_blocks = props["multiProcessorCount"] * _resident_blocks(fn, block, shared_per_sm)
    consts = (dtype.type(call.tol), np.int32(call.max_iter), np.int32(int(call.sign_only)),
              np.int32(0 if call.cone == "exact" else int(call.cone)))  # fmt: skip
    return _CudaKernel(fn, block, driver, dtype, consts, scratch_bytes, max_blocks)


def _run_cuda(points, normals, mu, rho, call: _Call, dtype: np.dtype, timings: dict | None,
              check_values: bool, chunk: int | None, redo_float64: bool):  # fmt: skip
    """The kernel on the GPU over validated inputs (``_run``'s), streamed: the batch goes in launches
    (``_chunk_bounds``) that alternate between two CUDA streams, so that one launch's copies (inputs
    in, outputs out), checks and float64 redo overlap the other's kernel, and a launch's last grasps
    share the GPU with the next launch's first.  Returns ``lower, upper [B]``, ``ints [B, 8]``, the
    mask ``[B]`` of grasps redone in float64, the flags of ``_FLAG_BITS`` as ``[B]`` bool arrays
    (unpacked on the host as each launch comes back, while the GPU runs the next) and the precision
    guard's inputs (``quality._guard_precision``), gathered on the way so that it makes no pass of its
    own over the batch: ``{"max_abs_coordinate": float`` (the largest |coordinate| of the points, taken
    on the GPU), ``"suspect": [S] int`` (the grasps whose bracket came back inverted,
    found as each launch comes back; lower > max(upper, 0): a bracket that is not force closure,
    lower clipped at 0 above a negative upper, is no suspect)``}``.

    Points and normals go over in their own precision (CuPy arrays, already on the GPU, are read where
    they are) and are checked (``check_values``: finite, normals nonzero) and cast on the GPU.  A grasp
    that fails the check is replaced there by a harmless one before the kernel sees it, and the
    ParameterError (the host check's message) comes once every launch is done: nothing is returned for
    such a batch.  With ``redo_float64`` (float32 only), the grasps of a launch flagged unresolved
    (bit 3) go again through the float64 build, on a third stream, as soon as the launch's outputs are
    back (``_merge_redo``); if the GPU has no memory for it, they keep their float32 results (a
    warning)."""
    m = points.shape[1]
    kern = _cuda_kernel(call, m, dtype)
    redo = redo_float64 and dtype == np.float32
    kern64 = _cuda_kernel(call, m, np.dtype(np.float64)) if redo else None
    from patchtree_jax.grasp import quality  # not at the top: quality imports this module

    cupy = _cupy()

    batch = len(points)
    bounds = _chunk_bounds(batch, _cuda_chunk(chunk, batch))
    largest = max((stop - start for start, stop in bounds), default=0)

    def to_gpu(a, dtype=None):  # host arrays are copied over; GPU ones (CuPy) stay, as views if they can
        if hasattr(a, "__cuda_array_interface__"):
            return cupy.ascontiguousarray(a, dtype)
        return cupy.asarray(np.ascontiguousarray(a, dtype))

    def upload(a, s0: int, s1: int, staged: np.ndarray | None, stream):
        """Launch rows ``a[s0:s1]`` on the GPU: through the slot's page-locked buffer (an asynchronous
        copy on ``stream``) where there is one, else as ``to_gpu``."""
        if staged is None:
            return to_gpu(a[s0:s1])
        buf = staged[: s1 - s0]
        np.copyto(buf, a[s0:s1])  # the buffer's last copy is done: fetch synchronised the stream
        dev = cupy.empty(buf.shape, buf.dtype)
        dev.set(buf, stream=stream)
        return dev

    lower = np.empty(batch, dtype)
    upper = np.empty(batch, dtype)
    ints = np.empty((batch, 8), np.int32)
    redone = np.zeros(batch, bool)
    bools = {name: np.empty(batch, bool) for name, _ in _FLAG_BITS}  # unpacked as launches come back
    *streams, redo_stream = _streams(cupy)
    counters = cupy.zeros(len(bounds), np.uint64)  # one zeroed grasp counter a launch
    edge_d = cupy.asarray(_edge_angles(call.cone, dtype))
    edge64 = cupy.asarray(_edge_angles(call.cone, np.dtype(np.float64))) if redo else None
    slots: list[dict] = []
    for stream in streams:
        with stream:  # one scratch area a warp of the largest launch's grid
            slots.append({"ok": cupy.ones((), bool), "pending": None,
                          "scratch": kern.scratch(cupy, largest),
                          "in": [_pinned(cupy, (largest, *a.shape[1:]), a.dtype)
                                 if isinstance(a, np.ndarray) and a.dtype in (np.float32, np.float64)
                                 else None for a in (points, normals)],
                          "out": [_pinned(cupy, (largest,), dtype), _pinned(cupy, (largest,), dtype),
                                  _pinned(cupy, (largest, 8), np.int32)]})  # fmt: skip
    marks = []  # (start, stop) events of every launch, for timings
    coordinate_max = []  # each launch's largest |coordinate|, on the GPU (read once, at the end)
    suspect = []  # each launch's inverted brackets, found on the host while the GPU runs the next
    redos: list[tuple] = []  # (grasps, device outputs) of the float64 launches
    no_memory = []

    def start_redo(s0: int, s1: int) -> None:  # the flagged grasps of a launch again, in float64
        idx = s0 + np.flatnonzero(ints[s0:s1, 0] & 8)
        if not idx.size or no_memory:
            return
        try:
            with redo_stream:
                dev = [to_gpu(a[idx], np.float64) for a in (points, normals, mu, rho)]
                out = kern64.launch(cupy, redo_stream, *dev, edge64, cupy.zeros(1, np.uint64),
                                    kern64.scratch(cupy, idx.size))  # fmt: skip
        except Exception as err:  # the float64 build's larger scratch may not fit beside JAX
            if "OutOfMemory" not in type(err).__name__:
                raise
            no_memory.append(idx.size)
            return
        redos.append((idx, out))

    def fetch(slot: dict, stream) -> None:  # the slot's pending outputs, into the host arrays
        if slot["pending"] is not None:
            s0, s1, *outputs = slot["pending"]
            targets = (lower[s0:s1], upper[s0:s1], ints[s0:s1])
            for dev, target, staged in zip(outputs, targets, slot["out"], strict=True):
                dev.get(stream=stream, out=target if staged is None else staged[: s1 - s0])
            stream.synchronize()
            for target, staged in zip(targets, slot["out"], strict=True):
                if staged is not None:
                    np.copyto(target, staged[: s1 - s0])
            slot["pending"] = None
            for name, bit in _FLAG_BITS:  # host work while the other stream's kernel runs
                np.not_equal(ints[s0:s1, 0] & bit, 0, out=bools[name][s0:s1])
            suspect.append(s0 + np.flatnonzero(lower[s0:s1] > np.maximum(upper[s0:s1], 0)))
            if redo:
                start_redo(s0, s1)

    t_loop = time.perf_counter()
    for i, (s0, s1) in enumerate(bounds):
        stream, slot = streams[i % 2], slots[i % 2]
        with stream:
            fetch(slot, stream)  # waits for this stream's previous launch; the other one keeps running
            p, n = (upload(a, s0, s1, staged, stream)
                    for a, staged in zip((points, normals), slot["in"], strict=True))  # fmt: skip
            if check_values:
                good = quality.good_grasps(p, n, cupy)
                slot["ok"] &= good.all()
                p = cupy.where(good[:, None, None], p, 0.0)  # bad grasps: coincident contacts
                n = cupy.where(good[:, None, None], n, 1.0)
            coordinate_max.append(cupy.abs(p).max())  # launches are never empty (_chunk_bounds)
            p, n = p.astype(dtype, copy=False), n.astype(dtype, copy=False)
            start, stop = cupy.cuda.Event(), cupy.cuda.Event()
            start.record(stream)
            mu_d, rho_d = to_gpu(mu[s0:s1], dtype), to_gpu(rho[s0:s1], dtype)  # a launch's share only
            out = kern.launch(cupy, stream, p, n, mu_d, rho_d, edge_d, counters[i : i + 1], slot["scratch"])
            stop.record(stream)
            marks.append((start, stop))
            slot["pending"] = (s0, s1, *out)
    for stream, slot in zip(streams, slots, strict=True):
        with stream:
            fetch(slot, stream)
    with redo_stream:
        for idx, (lo_d, up_d, ints_d) in redos:
            _merge_redo(idx, lo_d.get(), up_d.get(), ints_d.get(), lower, upper, ints, redone)
            for name, bit in _FLAG_BITS:
                bools[name][idx] = (ints[idx, 0] & bit) != 0
            suspect.append(idx[lower[idx] > np.maximum(upper[idx], 0)])
    t_done = time.perf_counter()
    if check_values and not all(bool(slot["ok"]) for slot in slots):
        quality.check_values(points, normals, cupy if hasattr(points, "__cuda_array_interface__") else np)
        raise ParameterError("points and normals must be finite, and every normal nonzero")
    if no_memory:
        warnings.warn(
            f"epa_kernel: no GPU memory for the float64 redo of {sum(no_memory)} grasps or more "
            "(they stay unconverged); set XLA_PYTHON_CLIENT_PREALLOCATE=false",
            RuntimeWarning,
            stacklevel=3,
        )
    if timings is not None:  # from the first launch's start to the last one's end, on the GPU
        if marks:
            marks[-1][1].synchronize()
        ends = [cupy.cuda.get_elapsed_time(marks[0][0], stop) for _, stop in marks]
        timings["kernel_s"] = max(ends, default=0.0) / 1e3
        timings["launches"] = len(bounds)
        timings["stream_s"] = t_done - t_loop  # host seconds from the first launch's copy to the last fetch
        timings["registers"] = getattr(kern.fn, "num_regs", None)
        timings["local_bytes"] = getattr(kern.fn, "local_size_bytes", None)
    guard = {
        "max_abs_coordinate": float(cupy.stack(coordinate_max).max()) if coordinate_max else 0.0,
        "suspect": np.unique(np.concatenate(suspect)) if suspect else np.zeros(0, np.intp),
    }
    return lower, upper, ints, redone, bools, guard


def _round_outward(lo64: np.ndarray, up64: np.ndarray, dtype: np.dtype) -> tuple[np.ndarray, np.ndarray]:
    """A float64 bracket ``lo64 <= d <= up64`` in ``dtype``, rounded outward so that it still holds d."""
    lo, up = lo64.astype(dtype), up64.astype(dtype)
    lo = np.where(lo > lo64, np.nextafter(lo, dtype.type(-np.inf)), lo)
    up = np.where(up < up64, np.nextafter(up, dtype.type(np.inf)), up)
    return lo, up


def _merge_redo(idx, lo64, up64, ints64, lower, upper, ints, redone) -> None:
    """Writes the float64 results ``lo64, up64, ints64`` of the grasps ``idx`` into the float32 outputs
    ``lower, upper [B]`` (rounded outward: the bracket still holds d) and ``ints [B, 8]``, and marks
    them in ``redone [B]``."""
    lower[idx], upper[idx] = _round_outward(lo64, up64, np.dtype(np.float32))
    ints[idx] = ints64
    redone[idx] = True


_STREAMS: dict = {}


def _pinned(cupy, shape: tuple, dtype) -> np.ndarray | None:
    """A page-locked host array of ``shape`` from CuPy's pinned pool, or None where none can be had.
    Copies between such memory and the GPU run asynchronously at the bus's speed; copies from pageable
    memory are staged by the driver on the calling thread.  On the twenty-fourth session's H200 the
    host's part of a streamed launch took longer than its kernel (9.0e6 grasps/s from host arrays,
    1.08e7 from arrays already on the GPU), and those copies are its largest part by bytes
    (BENCHMARKS.md)."""
    count = int(np.prod(shape))
    try:
        mem = cupy.cuda.alloc_pinned_memory(max(count, 1) * np.dtype(dtype).itemsize)
    except Exception:  # no page-locked memory (limits of the host or container): pageable copies
        return None
    return np.frombuffer(mem, dtype, count).reshape(shape)


def _streams(cupy) -> tuple:
    """The CUDA streams of the current device's launches (two that alternate, and one for the float64
    redos), made once: CuPy's memory pool keeps freed blocks per stream, so the same streams let every
    call reuse the last one's memory.  Blocking streams: ordered after work on the null stream (the
    zeroed counters)."""
    device = cupy.cuda.Device().id
    if device not in _STREAMS:
        _STREAMS[device] = (cupy.cuda.Stream(), cupy.cuda.Stream(), cupy.cuda.Stream())
    return _STREAMS[device]
