"""How many support queries a perfect upper bound would save (float64 host build, no float32 floor).

The kernels stop when upper - lower <= tol * value: ``upper`` is the least support value h(u) over the
directions queried (the nearest facets' normals), ``lower`` the inner polytope's nearest facet.  This
script asks which of the two holds the iteration back.  For each force-closure grasp of bench_quality's
draw it reruns the kernel with ``max_iter = 1 .. K`` and reports the mean first k at which

- the kernel's own bracket is within ``1e-4 d`` (d from a ``tol = 1e-9`` run),
- ``d - lower_k`` alone is (an oracle upper bound: the saving that a better upper bound, e.g. a local
  minimisation of the closed-form h between queries, could at most bring),
- ``upper_k - d`` alone is (an oracle lower bound);

and the facets the kernel made (``work_facets_made``) by the first and by the second of those k: the
ceiling on the time saved, since the time goes to facets made.

    python experiments/upper_bound_lag.py [--grasps 5000] [--configs 3:exact,3:8,5:exact]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)  # the float64 build: no float32 floor in the bracket
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_quality import MU, RHO, make_grasps  # noqa: E402

from patchtree_jax.grasp.quality import evaluate  # noqa: E402

K = 40  # largest max_iter tried


def first_within(ok: np.ndarray) -> np.ndarray:
    """``ok [K, B]`` bool: the first k (1-based) where it holds, K + 1 where it never does."""
    return np.where(ok.any(0), ok.argmax(0) + 1, K + 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", type=int, default=5000)
    ap.add_argument("--configs", default="3:exact,3:8,5:exact")
    args = ap.parse_args()
    print("# float64 host build (backend='c'), bench_quality's grasps (seed 1), mu=0.5, rho=0.0258 m;")
    print("# force-closure grasps: mean support queries until the bracket is within 1e-4 d; facets made")
    print(f"{'m':>2} {'cone':>5} {'grasps':>6} {'kernel':>7} {'bracket':>8} {'exact upper':>12} "
          f"{'exact lower':>12} {'saving':>7} {'facets':>7} {'exact up':>8} {'saving':>7}")  # fmt: skip
    for config in args.configs.split(","):
        m_text, cone_text = config.split(":")
        m, cone = int(m_text), (cone_text if cone_text == "exact" else int(cone_text))
        p, n = make_grasps(np.random.default_rng(1), args.grasps, m)
        kw = dict(mu=MU, rho=RHO, cone=cone, backend="c", max_iter=57)
        ref, run = evaluate(p, n, tol=1e-9, **kw), evaluate(p, n, tol=1e-4, **kw)
        fc = ref["force_closure"] & ref["converged"] & run["force_closure"] & run["converged"]
        d = ref["lower"]
        lower, upper = np.zeros((K, len(d))), np.zeros((K, len(d)))
        made = np.zeros((K + 1, len(d)))  # row k - 1: facets made by max_iter = k; row K: the full run
        made[K] = run["work_facets_made"]
        for k in range(1, K + 1):
            r = evaluate(p, n, tol=1e-4, **{**kw, "max_iter": k})
            lower[k - 1], upper[k - 1], made[k - 1] = r["lower"], r["upper"], r["work_facets_made"]
        thr = 1e-4 * d
        at_bracket, at_upper = first_within(upper - lower <= thr), first_within(d - lower <= thr)
        k_bracket, k_upper = at_bracket[fc].mean(), at_upper[fc].mean()
        k_lower = first_within(upper - d <= thr)[fc].mean()
        cols = np.flatnonzero(fc)
        f_bracket = made[at_bracket[fc] - 1, cols].mean()
        f_upper = made[at_upper[fc] - 1, cols].mean()
        print(f"{m:>2} {cone_text:>5} {int(fc.sum()):>6} {run['iterations'][fc].mean():>7.2f} "
              f"{k_bracket:>8.2f} {k_upper:>12.2f} {k_lower:>12.2f} {1 - k_upper / k_bracket:>6.0%} "
              f"{f_bracket:>7.1f} {f_upper:>8.1f} {1 - f_upper / f_bracket:>6.0%}")  # fmt: skip


if __name__ == "__main__":
    main()
