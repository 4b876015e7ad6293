"""Would a local solve of d = min_u h(u) let the inner polytope close its bracket with fewer points?

The nineteenth session (``upper_bound_lag.py``) found that a perfect upper bound saves only 12 to 17 %
of the support queries: the lower bound, the inner polytope's nearest facet, is what the iteration
waits for.  This script asks the lower-bound side, with an oracle.  For each force-closure grasp
(m = 3, exact cones, bench_quality's draw) it finds the minimiser u* of h on the unit sphere (SLSQP on
the epigraph from the 12 best of 20,000 random directions, kept only where it reaches the kernel's
float64 d to 1e-5) and reads the face of W at u*: which disks are active (h_i(u*) = d) and which of
those lie whole in the face (A_i^T u* = 0).  Then it builds the inner polytope with Qhull in float64,
as ``insertion_order.py`` does (the kernel's seed and rule, its stopping test), from seeds that an
ideal local solve could hand the kernel:

- ``nearest``: the kernel's rule from its own seed (the baseline);
- ``oracle``: the seed plus the support points at u* of the active disks;
- ``oracle+-D``: those plus, for each active disk touched at one point, its circle points at angle
  +-D radians from it (the flanks a ruled, curved boundary needs for a closed bracket).

    python experiments/oracle_points.py [--grasps 400] [--limit 100]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

import jax
import numpy as np
from scipy.optimize import minimize

jax.config.update("jax_enable_x64", True)
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_quality import MU, RHO, make_grasps  # noqa: E402
from insertion_order import TOL, build, circle_points, supports, wrench_disks  # noqa: E402

from patchtree_jax.grasp.quality import evaluate  # noqa: E402

FLANKS = (0.005, 0.01, 0.02, 0.04)


def minimiser(disks, d: float, rng: np.random.Generator) -> np.ndarray | None:
    """A unit ``u [6]`` with h(u) within 1e-5 d of ``d``, or None where SLSQP finds none."""
    c, a0, a1 = disks
    m = len(c)

    def hs(u):  # each disk's support value h_i along u [6] (or along each column of u [6, N])
        return c @ u + MU * np.hypot(a0 @ u, a1 @ u)

    units = rng.normal(size=(20000, 6))
    units /= np.linalg.norm(units, axis=1, keepdims=True)
    h_all = hs(units.T).max(0)
    cons = [{"type": "ineq", "fun": lambda x, i=i: x[6] - hs(x[:6])[i]} for i in range(m)]
    cons.append({"type": "eq", "fun": lambda x: x[:6] @ x[:6] - 1})
    best = (np.inf, None)
    for s in np.argsort(h_all)[:12]:
        x0 = np.r_[units[s], h_all[s]]
        options = {"ftol": 1e-14, "maxiter": 300}
        r = minimize(lambda x: x[6], x0, constraints=cons, method="SLSQP", options=options)
        u = r.x[:6] / np.linalg.norm(r.x[:6])
        best = min(best, (hs(u).max(), u), key=lambda b: b[0])
        if best[0] < d * (1 + 1e-7):
            break
    return best[1] if best[0] <= d * (1 + 1e-5) else None


def face(disks, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Active disks ``[m]`` bool at ``u`` and, of those, the ones whole in the face."""
    _, a0, a1 = disks
    h = supports(disks, u)[0]
    active = h > h.max() - 1e-6 * abs(h.max()) - 1e-9
    scale = np.sqrt(np.sum(a0 * a0, 1) + np.sum(a1 * a1, 1))
    whole = active & (np.hypot(a0 @ u, a1 @ u) < 1e-4 * scale)
    return active, whole


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", type=int, default=400, help="grasps drawn (force-closure ones are used)")
    ap.add_argument("--limit", type=int, default=100, help="force-closure grasps analysed at most")
    args = ap.parse_args(argv)
    p, n = make_grasps(np.random.default_rng(1), args.grasps, 3)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    ref = evaluate(p, n, tol=1e-10, mu=MU, rho=RHO, cone="exact", backend="c", max_iter=57)
    rules = ["nearest", "oracle"] + [f"oracle+-{f}" for f in FLANKS]
    rows: dict[str, list[tuple[int, int, int]]] = {r: [] for r in rules}  # vertices, facets, extra
    types: Counter[tuple[int, int]] = Counter()
    rng, t0, skipped = np.random.default_rng(0), time.perf_counter(), 0
    for g in np.flatnonzero(ref["force_closure"] & ref["converged"])[: args.limit]:
        disks = wrench_disks(p[g], n[g])
        u = minimiser(disks, float(ref["lower"][g]), rng)
        if u is None:
            skipped += 1
            continue
        active, whole = face(disks, u)
        types[(int(active.sum()), int(whole.sum()))] += 1
        _, s, angle = supports(disks, u)
        extra = {"nearest": [], "oracle": [s[i] for i in np.flatnonzero(active)]}
        for f in FLANKS:
            flanks = [circle_points(tuple(x[i : i + 1] for x in disks), angle[i] + np.array([-f, f]))
                      for i in np.flatnonzero(active & ~whole)]  # fmt: skip
            extra[f"oracle+-{f}"] = extra["oracle"] + [q for fl in flanks for q in fl]
        built = {r: build(disks, "nearest", 0, tuple(e)) for r, e in extra.items()}
        if all(v is not None for v in built.values()):
            for r in rules:
                rows[r].append((*built[r], len(extra[r])))
        print(f"\r{g + 1}/{len(p)} grasps, {time.perf_counter() - t0:.0f} s", end="", file=sys.stderr)
    print(file=sys.stderr)
    print(f"# m = 3 exact cones, tol {TOL}, Qhull float64; {len(rows['nearest'])} force-closure grasps "
          f"(minimiser not found for {skipped})")  # fmt: skip
    print("# face of W at u*: (active disks, whole disks): grasps")
    for k, v in types.most_common():
        print(f"#   {k}: {v}")
    print(f"{'rule':>14} {'vertices':>9} {'facets':>8} {'queries':>8} {'vertices / nearest':>19}")
    base = np.array(rows["nearest"], float)
    for r in rules:
        a = np.array(rows[r], float)
        queries = a[:, 0] - 7 - a[:, 2]  # support queries of the kernel's rule
        print(f"{r:>14} {a[:, 0].mean():9.2f} {a[:, 1].mean():8.1f} {queries.mean():8.2f} "
              f"{np.mean(a[:, 0] / base[:, 0]):19.3f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
