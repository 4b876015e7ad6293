"""The float64 redo's share of the fused C++ kernel's time: ``evaluate_native(backend="c")`` on the
benchmark's grasps with and without ``redo_float64``, best of 3 (the grasps a float32 pass flags
inconsistent are computed again in float64).

    python experiments/redo_share.py [--batch 100000] [--ms 3,4,5] [--cone exact]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from bench_quality import make_grasps  # noqa: E402

from patchtree_jax.grasp.native import evaluate_native  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=100_000)
    parser.add_argument("--ms", default="3,4,5")
    parser.add_argument("--cone", default="exact")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    cone = args.cone if args.cone == "exact" else int(args.cone)
    print(f"# fused C++ kernel, float32, cone {cone}, {args.batch} grasps, best of {args.repeats}")
    print(" m  redone   grasps/s with redo   without   redo's share of the time")
    for m in (int(x) for x in args.ms.split(",")):
        p, n = make_grasps(np.random.default_rng(0), args.batch, m)
        b = p.shape[0]
        mu, rho = np.full(b, 0.5, np.float32), np.full(b, 0.0258, np.float32)
        best, redone = {}, 0
        for redo in (True, False):
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                out = evaluate_native(p.astype(np.float32), n.astype(np.float32), mu, rho, cone=cone,
                                      tol=1e-4, max_iter=200, sign_only=False, backend="c",
                                      dtype=np.dtype(np.float32), redo_float64=redo)  # fmt: skip
                best[redo] = min(best.get(redo, np.inf), time.perf_counter() - t0)
            if redo:
                redone = int(np.sum(out["redone_float64"]))
        share = 1 - best[False] / best[True]
        print(f"{m:2d} {redone:7d} {b / best[True]:20.0f} {b / best[False]:9.0f} {100 * share:17.1f} %")


if __name__ == "__main__":
    main()
