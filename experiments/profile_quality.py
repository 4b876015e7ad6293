"""Where the quality kernel's time goes: seconds per capacity tier and per compiled step, for one batch.

Wraps the jitted init / advance (with its result) / promote programs of ``patchtree_jax.grasp.quality``
so that each call is timed to completion (``block_until_ready``), runs one warm-up and one timed
evaluation of a batch, and prints per (tier, program) the calls, lanes summed over calls, and seconds.
The timing adds a host sync after every call, so the total is an upper bound on the plain run's time
(printed beside).
Optionally sweeps the host-side knobs (chunk, support queries between compaction checks).

    python experiments/profile_quality.py [--batch 100000] [--m 3] [--cone exact] [--sweep]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import defaultdict
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_quality import MU, RHO, make_grasps  # noqa: E402

from patchtree_jax.grasp import quality  # noqa: E402

_ORIGINAL = quality._kernels
_NAMES = ("init", "advance", "promote")  # advance: the state and its result


def _timed_kernels(records: dict):
    """A drop-in for ``quality._kernels`` whose programs record (facets, name) -> [calls, lanes, s]."""

    def make(cone, caps, sign_only):
        progs = _ORIGINAL(cone, caps, sign_only)

        def wrap(name, fn):
            def run(*args):
                t0 = time.perf_counter()
                out = jax.block_until_ready(fn(*args))
                rec = records[(caps.facets, name)]
                rec[0] += 1
                rec[1] += int(jax.tree.leaves(args[0])[0].shape[0])
                rec[2] += time.perf_counter() - t0
                return out

            return run

        return tuple(wrap(n, f) for n, f in zip(_NAMES, progs, strict=True))

    return make


def _run(p, n, cone, **kw) -> tuple[float, dict]:
    t0 = time.perf_counter()
    out = quality.evaluate(p, n, mu=MU, rho=RHO, cone=cone, **kw)
    return time.perf_counter() - t0, out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=100_000)
    ap.add_argument("--m", type=int, default=3)
    ap.add_argument("--cone", default="exact")
    ap.add_argument("--sweep", action="store_true", help="also time chunk sizes and compaction steps")
    ap.add_argument("--chunks", default="", help="also time these chunk sizes, e.g. 262144,1048576")
    ap.add_argument(
        "--tiers",
        action="append",
        default=[],
        help="also time other capacity tiers, e.g. 256x48x96,1024x128x256 (facets x visible x horizon)",
    )
    args = ap.parse_args(argv)
    cone = args.cone if args.cone == "exact" else int(args.cone)
    p, n = make_grasps(np.random.default_rng(0), args.batch, args.m)
    print(f"# profile_quality backend={jax.default_backend()} batch={args.batch} m={args.m} cone={cone}")

    _run(p, n, cone)  # compile
    plain, out = _run(p, n, cone)
    it = out["iterations"]
    print(
        f"plain run {plain:.3f} s  ({args.batch / plain:,.0f} grasps/s)  iterations mean {it.mean():.2f} "
        f"p50 {np.percentile(it, 50):.0f} p90 {np.percentile(it, 90):.0f} max {it.max()}  "
        f"facets p50 {np.percentile(out['n_facets'], 50):.0f} p90 {np.percentile(out['n_facets'], 90):.0f} "
        f"p99 {np.percentile(out['n_facets'], 99):.0f}  converged {out['converged'].mean():.4f}"
    )

    records: dict = defaultdict(lambda: [0, 0, 0.0])
    quality._kernels = _timed_kernels(records)
    try:
        synced, _ = _run(p, n, cone)
    finally:
        quality._kernels = _ORIGINAL
    print(f"synced run {synced:.3f} s (a host sync after every program call)")
    print(f"{'facets':>6} {'program':>8} {'calls':>6} {'lanes':>10} {'s':>8} {'share':>6} {'us/lane':>8}")
    total = sum(r[2] for r in records.values())
    for (facets, name), (calls, lanes, secs) in sorted(records.items()):
        print(
            f"{facets:>6} {name:>8} {calls:>6} {lanes:>10} {secs:>8.3f} {secs / total:>6.1%} "
            f"{1e6 * secs / max(lanes, 1):>8.2f}"
        )

    tiers0 = quality.capacity_tiers
    for spec in args.tiers:
        tiers = tuple(quality.Capacities(*map(int, t.split("x"))) for t in spec.split(","))
        quality.capacity_tiers = lambda m, cone, tiers=tiers: tiers
        try:
            _run(p, n, cone)
            dt, o = _run(p, n, cone)
        finally:
            quality.capacity_tiers = tiers0
        rate = args.batch / dt
        print(f"tiers {spec}: {dt:.3f} s  ({rate:,.0f} grasps/s)  converged {o['converged'].mean():.4f}")

    for chunk in [int(c) for c in args.chunks.split(",") if c]:
        _run(p, n, cone, chunk=chunk)
        dt, o = _run(p, n, cone, chunk=chunk)
        conv = o["converged"].mean()
        print(f"chunk {chunk}: {dt:.3f} s  ({args.batch / dt:,.0f} grasps/s)  converged {conv:.4f}")

    if args.sweep:
        print(f"{'chunk':>8} {'step':>5} {'s':>8} {'grasps/s':>10}")
        step0 = quality._STEP
        for chunk in (1 << 16, 1 << 18):
            for step in (4, 8, 16):
                quality._STEP = step
                _run(p, n, cone, chunk=chunk)
                dt, _ = _run(p, n, cone, chunk=chunk)
                print(f"{chunk:>8} {step:>5} {dt:>8.3f} {args.batch / dt:>10,.0f}", flush=True)
        quality._STEP = step0
    return 0


if __name__ == "__main__":
    sys.exit(main())
