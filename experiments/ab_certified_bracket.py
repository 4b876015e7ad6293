"""The fused C++ kernel before the certified-bracket change (7653fba) against this one, end to end through
``native.evaluate_native`` (the float64 redo included), alternating rounds on the same grasps.

    git worktree add --detach /tmp/old21 7653fba
    python experiments/ab_certified_bracket.py [--old /tmp/old21/patchtree_jax/grasp/epa_kernel.cu]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_quality import MU, RHO, make_grasps  # noqa: E402

from patchtree_jax.grasp import native  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", default="/tmp/old21/patchtree_jax/grasp/epa_kernel.cu")
    ap.add_argument("--batch", type=int, default=20_000)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    sources = {"old": Path(args.old), "new": native.SOURCE}
    for m, cone in ((3, "exact"), (3, 8), (5, "exact")):
        p, n = make_grasps(np.random.default_rng(5), args.batch, m)
        b = len(p)
        mu, rho = np.full(b, MU), np.full(b, RHO)
        kw = dict(cone=cone, tol=1e-4, max_iter=56 if cone == "exact" else 24, sign_only=False,
                  backend="c", dtype=np.dtype(np.float32))  # fmt: skip
        seconds: dict[str, list[float]] = {"old": [], "new": []}
        shares = {}
        for r in range(args.rounds):
            for name, source in sources.items():
                native.SOURCE = source
                native._host_library.cache_clear()
                if r == 0:
                    native.evaluate_native(p, n, mu, rho, **kw)  # build and load outside the timing
                t0 = time.perf_counter()
                out = native.evaluate_native(p, n, mu, rho, **kw)
                seconds[name].append(time.perf_counter() - t0)
                shares[name] = (100 * out["converged"].mean(), int(out["redone_float64"].sum()))
        best = {k: min(v) for k, v in seconds.items()}
        median = {k: float(np.median(v)) for k, v in seconds.items()}
        print(f"m={m} cone={cone}: old {b / best['old']:9.0f} g/s  new {b / best['new']:9.0f} g/s  "
              f"new/old best {best['old'] / best['new']:.3f} median {median['old'] / median['new']:.3f}  "
              f"converged % / redone: old {shares['old'][0]:.2f} / {shares['old'][1]}, "
              f"new {shares['new'][0]:.2f} / {shares['new'][1]}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
