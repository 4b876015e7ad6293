"""Throughput of the batched Ferrari–Canny kernel beside the per-grasp SciPy/Qhull loop (same run).

Prints grasps per second for m = 3, 4, 5 contacts at batch sizes 10^2 .. 10^6 (as memory allows), exact
cones and k = 8 edges, the Qhull loop on the 8-edge wrench set (how GraspIt!, Dex-Net and DexGraspBench
compute the measure: ConvexHull, then the least facet offset) on a few hundred grasps, the ratio, the mean
number of support queries per grasp, and the arithmetic floor: FLOPs per grasp of the fixed-shape work the
kernel executes (per iteration: visibility test over the facet capacity, Gram–Schmidt normals of the new
facet capacity, ridge-key sort, support query) times the measured iterations, over the device's peak rate;
for the fused kernels (``--backends c,cuda``) the FLOPs of the work they report doing (``flops_fused``).

    python experiments/bench_quality.py [--quick] [--out FILE] [--devices N] [--max-batch B] [--repeats 3]
                                        [--backends jax,c,cuda]

Grasps: contacts on an ellipsoid (semi-axes 5, 4, 3 cm), half uniformly random, half spread around the
body (mostly force closure), mu = 0.5.  Runs unchanged on a CUDA machine (backend from
``jax.default_backend()``; peak 67 TFLOP/s FP32 non-tensor for an H100).
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import platform
import sys
import time

import jax
import numpy as np
from scipy.spatial import ConvexHull, QhullError

from patchtree_jax.grasp.quality import capacity_tiers, evaluate

AXES = np.array([0.05, 0.04, 0.03])
RHO = float(np.sqrt(2.0 * np.sum(AXES**2) / 15.0))
MU = 0.5


class Printed:
    """A table's lines, printed as they come (``emit(text)``) and written to a file at the end (``save``)."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def __call__(self, text: str = "") -> None:
        print(text, flush=True)
        self.lines.append(text)

    def save(self, path: str | None) -> None:
        if path:
            from patchtree_jax._io import atomic_output

            with atomic_output(path) as tmp:
                tmp.write_text("\n".join(self.lines) + "\n")


def make_grasps(rng: np.random.Generator, batch: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    half = batch // 2
    d1 = rng.normal(size=(half, m, 3))
    ang = 2 * np.pi * (np.arange(m) / m + rng.uniform(-0.12, 0.12, (batch - half, m)))
    d2 = np.stack([np.cos(ang), np.sin(ang), rng.uniform(-0.5, 0.5, (batch - half, m))], -1)
    d = np.concatenate([d1, d2])
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    p = d * AXES
    n = p / AXES**2
    return p, n / np.linalg.norm(n, axis=-1, keepdims=True)


def qhull_quality(
    p: np.ndarray, n: np.ndarray, k: int = 8, mu: float = MU, on_error: float = 0.0, rho: float = RHO
) -> float:
    """Per-grasp reference loop body: k-edge wrenches, Qhull, least facet offset (``on_error`` when
    Qhull fails); ``p, n [m, 3]`` in the centre-of-mass frame, unit normals, torque scale ``rho``."""
    a = np.where((np.abs(n[:, 0]) >= 0.9)[:, None], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0])
    s = np.cross(n, a)
    s /= np.linalg.norm(s, axis=-1, keepdims=True)
    t = np.cross(n, s)
    th = 2 * np.pi * np.arange(k) / k
    f = n[:, None] + mu * (np.cos(th)[:, None] * s[:, None] + np.sin(th)[:, None] * t[:, None])
    w = np.concatenate([f, np.cross(p[:, None], f) / rho], -1).reshape(-1, 6)
    try:
        off = -ConvexHull(w).equations[:, -1]
    except QhullError:
        return on_error
    return max(float(off.min()), 0.0)


def flops_per_iteration(m: int, cone: str | int) -> float:
    """FLOPs of one fixed-shape iteration at the first capacity tier (what every lane executes)."""
    caps = capacity_tiers(m, cone)[0]
    visibility = caps.facets * 12 + caps.facets * 2  # dot + compare/cumsum
    normals = caps.horizon * 560  # Gram-Schmidt of 5 rows in R^6 + null vector + re-projection
    keys = 6 * caps.visible
    sort = keys * math.log2(keys) * 2
    support = m * 40 if cone == "exact" else m * int(cone) * 12
    return visibility + normals + sort + support


def flops_fused(out: dict, m: int, cone: str | int) -> float:
    """Mean FLOPs per grasp of the fused kernels (``backend="c"``/``"cuda"``), from the work they count:
    per facet slot scanned, the visibility test and the nearest-facet comparison (15); per facet made,
    the pencil normal of the two facets at its ridge, its length, misfit bound, normalisation, offset and
    orientation (68); per plane measured against its vertices (when the misfit bound is too loose), the
    re-normalisation, offset, 5-vertex misfit and orientation (107); per support query as for the XLA
    kernel; the quick half-space test (pairs and triples of normals, 12 per contact and 15 each); and
    the 7-facet simplex.  Integer work (rotation walks, adjacency) is not counted."""
    support = m * 40 if cone == "exact" else m * int(cone) * 12
    per_grasp = (
        15 * out["work_facets_scanned"]
        + 68 * out["work_facets_made"]
        + 107 * out["work_planes_checked"]
        + support * out["iterations"]
    )
    quick = (math.comb(m, 2) + math.comb(m, 3)) * (12 * m + 15)
    return float(per_grasp.mean()) + quick + 8 * 560  # + the 7-facet simplex


def peak_flops(backend: str) -> tuple[float, str]:
    if backend == "gpu":
        return 67e12, "H100 FP32 non-tensor 67 TFLOP/s (assumed card)"
    cores = os.cpu_count() or 1
    ghz = 3.0
    return cores * 2 * 8 * 2 * ghz * 1e9, f"{cores} cores x AVX2 2 FMA x 8 f32 x {ghz} GHz (assumed)"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="m = 3 only, batches up to 10^4")
    ap.add_argument("--out", default=None, help="also write the table to this file")
    ap.add_argument("--devices", type=int, default=None, help="shard batches over N devices")
    ap.add_argument("--max-batch", type=int, default=None, help="largest batch (default 10^6; 10^4 quick)")
    ap.add_argument("--qhull-grasps", type=int, default=300)
    ap.add_argument(
        "--repeats", type=int, default=3, help="timed runs of each row and of the Qhull loop (best counts)"
    )
    ap.add_argument("--ms", default=None, help="finger counts, e.g. 3,4,5 (default 3,4,5; 3 quick)")
    ap.add_argument("--cones", default="exact,8", help="cones, e.g. exact,8")
    ap.add_argument(
        "--backends", default="jax", help="kernels to time: jax (XLA), c (fused C++), cuda (fused CUDA)"
    )
    args = ap.parse_args(argv)

    backend = jax.default_backend()
    peak, peak_note = peak_flops(backend)
    max_batch = args.max_batch or (10**4 if args.quick else 10**6)
    ms = tuple(int(x) for x in args.ms.split(",")) if args.ms else ((3,) if args.quick else (3, 4, 5))
    cones = [c if c == "exact" else int(c) for c in args.cones.split(",")]
    backends = args.backends.split(",")
    emit = Printed()
    emit(f"# bench_quality  backend={backend}  devices={jax.devices()[: args.devices or 1]}")
    emit(f"# jax {jax.__version__}  python {platform.python_version()}  host cpus {os.cpu_count()}")
    emit(f"# peak for the floor: {peak_note}")
    emit(f"# grasps on an ellipsoid, mu={MU}, rho={RHO:.4f} m, tol=1e-4 relative, float32")
    header = (
        f"{'backend':>7} {'m':>2} {'cone':>5} {'batch':>8} {'grasps/s':>11} {'qhull/s':>8} {'ratio':>8} "
        f"{'iters':>6} "
        f"{'fc%':>5} {'conv%':>6} {'MFLOP/g':>8} {'floor g/s':>11} {'of floor':>8}"
    )
    emit(header)
    rng = np.random.default_rng(0)
    for m in ms:
        pq, nq = make_grasps(rng, args.qhull_grasps, m)
        qhull_s = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            for i in range(len(pq)):
                qhull_quality(pq[i], nq[i])
            qhull_s.append(time.perf_counter() - t0)
        qhull_rate = len(pq) / min(qhull_s)
        for backend, cone in itertools.product(backends, cones):
            batch = 100
            while batch <= max_batch:
                p, n = make_grasps(rng, batch, m)
                kw = dict(mu=MU, rho=RHO, cone=cone, devices=args.devices, backend=backend)
                # Compile every bucket size this batch needs (tiers, compaction) outside the timing.
                evaluate(p, n, **kw)
                times = []
                for _ in range(args.repeats):
                    t0 = time.perf_counter()
                    out = evaluate(p, n, **kw)
                    times.append(time.perf_counter() - t0)
                rate = batch / min(times)
                iters = float(out["iterations"].mean())
                if backend == "jax":
                    mflop = (iters * flops_per_iteration(m, cone) + 8 * 560) / 1e6
                else:
                    mflop = flops_fused(out, m, cone) / 1e6
                floor_rate = peak / (mflop * 1e6)
                emit(
                    f"{backend:>7} {m:>2} {cone!s:>5} {batch:>8} {rate:>11.0f} {qhull_rate:>8.0f} "
                    f"{rate / qhull_rate:>8.1f} "
                    f"{iters:>6.2f} {100 * out['force_closure'].mean():>5.1f} "
                    f"{100 * out['converged'].mean():>6.2f} {mflop:>8.3f} {floor_rate:>11.3g} "
                    f"{rate / floor_rate:>8.2%}"
                )
                batch *= 10
    emit(f"# rates: the best of {args.repeats} timed runs, for the kernel rows and the Qhull loop alike;")
    emit("# ratio = kernel grasps/s over the per-grasp Qhull loop (k = 8 wrench set) on this machine;")
    emit("# 'of floor' = measured rate over the arithmetic-floor rate (peak / FLOPs per grasp).")
    emit.save(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
