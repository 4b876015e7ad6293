"""What the k-edge friction pyramid costs in accuracy, and what matching the exact cone would cost Qhull.

The Ferrari–Canny measure the way GraspIt!, Dex-Net and DexGraspBench compute it (``bench_quality``'s
baseline) linearises each circular cone with k = 8 edges and takes the least facet offset of the Qhull
hull. This script measures, on force-closure grasps of ``bench_quality``'s draw, how far that value falls
below the exact-cone measure d, and how the error and the cost of the per-grasp Qhull loop grow with k,
beside this library's kernels (``backend="c"``, float32, the default tolerance 1e-4) in the same run:

- d: the exact-cone kernel in float64 at tol 1e-9 (its certified bracket), checked against Qhull's own
  inscribed and circumscribed pyramids (Q_16(mu) <= d <= Q_16(mu / cos(pi/16))) on every Qhull grasp;
- per k: the Qhull loop's grasps/s (as many grasps as ``--qhull-seconds`` allow, at least 3), the
  relative error (d - Q_k) / d over those grasps (median, 90th percentile, largest), the share that the
  pyramid calls not force closure (Q_k = 0 though d > 0), and Qhull failures;
- the kernels' grasps/s at ``--batch`` for exact cones and for each k, and their errors over the whole
  batch's force-closure grasps.

    python experiments/cone_accuracy.py [--m 3] [--ks 8,16,32,64,128] [--batch 10000] [--out FILE]
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time

import jax
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_quality import MU, RHO, Printed, make_grasps, qhull_quality  # noqa: E402

from patchtree_jax.grasp.quality import evaluate  # noqa: E402


def kernel_rate(p: np.ndarray, n: np.ndarray, cone: str | int, repeats: int) -> tuple[float, dict]:
    """Best-of-``repeats`` grasps/s of the fused C++ kernel (float32) and its last output."""
    kw = dict(mu=MU, rho=RHO, cone=cone, backend="c")
    out = evaluate(p, n, **kw)  # builds and loads the library outside the timing
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = evaluate(p, n, **kw)
        best = min(best, time.perf_counter() - t0)
    return len(p) / best, out


def error_stats(d: np.ndarray, q: np.ndarray) -> str:
    """Median, 90th percentile and largest of (d - q) / d, and the share with q = 0."""
    rel = (d - q) / d
    return (f"{np.median(rel):>9.2e} {np.percentile(rel, 90):>9.2e} {rel.max():>9.2e} "
            f"{100 * np.mean(q <= 0):>6.1f}")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--m", type=int, default=3, help="fingers")
    ap.add_argument("--ks", default="8,16,32,64,128", help="pyramid edge counts")
    ap.add_argument("--batch", type=int, default=10_000, help="grasps for the kernels' rates and errors")
    ap.add_argument("--qhull-seconds", type=float, default=30.0, help="time for the Qhull loop per k")
    ap.add_argument("--repeats", type=int, default=3, help="timed kernel runs (best counts)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=None, help="also write the table to this file")
    args = ap.parse_args(argv)
    ks = [int(k) for k in args.ks.split(",")]
    emit = Printed()
    p, n = make_grasps(np.random.default_rng(args.seed), args.batch, args.m)
    emit(f"# cone_accuracy  m={args.m}  batch={args.batch}  seed={args.seed}  mu={MU}  rho={RHO:.4f} m")
    emit(f"# jax {jax.__version__}  python {platform.python_version()}  host cpus {os.cpu_count()}")

    # The kernels in float32 (the defaults), timed; then the float64 reference.
    rates = {}
    outs = {}
    for cone in ["exact", *ks]:
        rates[cone], outs[cone] = kernel_rate(p, n, cone, args.repeats)
    jax.config.update("jax_enable_x64", True)
    ref = evaluate(p, n, mu=MU, rho=RHO, cone="exact", tol=1e-9, backend="c")
    jax.config.update("jax_enable_x64", False)
    good = ref["force_closure"] & ref["converged"] & (ref["lower"] > 0)
    d = 0.5 * (ref["lower"] + ref["upper"])
    idx = np.flatnonzero(good)
    widest = np.max((ref["upper"] - ref["lower"])[idx] / d[idx])
    emit(f"# reference: float64 exact-cone kernel, tol 1e-9; {idx.size} force-closure grasps of "
         f"{args.batch} (largest bracket {widest:.1e} d)")  # fmt: skip

    # Qhull per k, on the first force-closure grasps, as many as the time allows.
    qhull = {}
    for k in ks:
        q, t0 = [], time.perf_counter()
        failures = 0
        while len(q) < idx.size and (len(q) < 3 or time.perf_counter() - t0 < args.qhull_seconds):
            i = idx[len(q)]
            value = qhull_quality(p[i], n[i], k, on_error=math.nan)
            failures += math.isnan(value)
            q.append(0.0 if math.isnan(value) else value)
        qhull[k] = (np.array(q), len(q) / (time.perf_counter() - t0), failures)

    # An independent check of d: Qhull's inscribed and circumscribed 16-edge pyramids.
    n_check = min(len(qhull[ks[0]][0]), idx.size)
    chk = idx[:n_check]
    lo = np.array([qhull_quality(p[i], n[i], 16, MU) for i in chk])
    hi = np.array([qhull_quality(p[i], n[i], 16, MU / math.cos(math.pi / 16)) for i in chk])
    tol = 1e-9 + 1e-7 * d[chk]
    bad = int(np.sum((lo > ref["upper"][chk] + tol) | (hi < ref["lower"][chk] - tol)))
    emit(f"# check: Q_16(mu) <= d <= Q_16(mu / cos(pi/16)) on {n_check} grasps, violated on {bad}")
    emit()
    emit("## Qhull loop on the k-edge set (the baseline's way), against the exact-cone d")
    emit(f"{'k':>5} {'grasps':>6} {'qhull/s':>9} {'median':>9} {'p90':>9} {'largest':>9} {'Q=0 %':>6} "
         f"{'failed':>6} {'exact kernel / qhull':>21}")  # fmt: skip
    for k in ks:
        q, rate, failures = qhull[k]
        emit(f"{k:>5} {len(q):>6} {rate:>9.3g} {error_stats(d[idx[: len(q)]], q)} {failures:>6} "
             f"{rates['exact'] / rate:>20.3g}x")  # fmt: skip
    emit()
    emit(f"## The fused C++ kernel (float32, tol 1e-4) on all {idx.size} force-closure grasps")
    emit(f"{'cone':>5} {'grasps/s':>10} {'median':>9} {'p90':>9} {'largest':>9} {'Q=0 %':>6} {'conv %':>7}")
    for cone in ["exact", *ks]:
        out = outs[cone]
        q = np.where(out["force_closure"], out["quality"], 0.0)[idx].astype(np.float64)
        emit(f"{cone!s:>5} {rates[cone]:>10.0f} {error_stats(d[idx], q)} "
             f"{100 * out['converged'][idx].mean():>7.2f}")  # fmt: skip
    ex = outs["exact"]
    inside = (ex["lower"][idx] <= d[idx] * (1 + 1e-6)) & (d[idx] <= ex["upper"][idx] * (1 + 1e-6))
    emit(
        f"# exact: d inside the float32 kernel's certified bracket on {int(inside.sum())} of {idx.size} "
        "grasps (its quality is the bracket's lower end)"
    )
    emit("# errors: (d - Q) / d; Q=0 %: force-closure grasps that the cone model calls not force closure;")
    emit("# rates: best of the timed kernel runs; the Qhull loop once over its grasps.")
    emit.save(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
