"""How many support points the inner polytope needs before its bracket closes (m = 3, exact cones).

The fused kernel's cost per grasp follows the polytope it builds: every insertion makes about 27 facets
(m = 3, exact cones), and the final polytope of a force-closure grasp has about 20 vertices and 230
facets.  This script asks whether another choice of support points would close the bracket with fewer
vertices.  Each rule builds its polytope with Qhull in float64 (so the vertex counts are those of the
rule, not of the kernel's rounding), from the kernel's seed simplex (7 points greedily chosen from 4
boundary points a disk), and stops where the kernel stops: upper - lower <= tol * upper.

- ``nearest``: the kernel's rule: the support point along the nearest facet's normal.
- ``greedy``: one step of look-ahead: among the support points along the normals of the ``--candidates``
  nearest facets, the one whose insertion raises the least facet offset most (the best next point of
  those a rule of this kind would pick from; not a proof that no rule does better).
- ``all-disks``: along the nearest facet's normal, every disk's support point that lies beyond it.
- ``neighbours``: the nearest rule's point and its two neighbours on the same disk circle, at +-0.05 rad.
- ``seed-k4``: the nearest rule from a seed with 4 more boundary points a disk (angles offset by 45 deg).

    python experiments/insertion_order.py [--grasps 200] [--candidates 12] [--out FILE]

Grasps: those of bench_quality.py (ellipsoid, mu = 0.5), force-closure ones only.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull, QhullError

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_quality import MU, RHO, make_grasps  # noqa: E402

from patchtree_jax.grasp import grasp_quality  # noqa: E402

TOL = 1e-4
RULES = ("nearest", "greedy", "all-disks", "neighbours", "seed-k4")


def wrench_disks(p: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres and axes ``[m, 6]`` of the wrench disks of one grasp (DESIGN.md frame)."""
    a = np.where((np.abs(n[:, 0]) >= 0.9)[:, None], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0])
    s = np.cross(n, a)
    s /= np.linalg.norm(s, axis=-1, keepdims=True)
    t = np.cross(n, s)
    six = lambda v: np.concatenate([v, np.cross(p, v) / RHO], -1)  # noqa: E731
    return six(n), six(s), six(t)


def circle_points(disks, angles: np.ndarray) -> np.ndarray:
    """Points ``[m * len(angles), 6]`` on the disks' boundary circles at these angles (radians)."""
    c, a0, a1 = disks
    ca, sa = np.cos(angles)[None, :, None], np.sin(angles)[None, :, None]
    return (c[:, None] + MU * (ca * a0[:, None] + sa * a1[:, None])).reshape(-1, 6)


def supports(disks, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each disk's support value ``[m]``, support point ``[m, 6]`` and its angle ``[m]`` along ``u``."""
    c, a0, a1 = disks
    x, y = a0 @ u, a1 @ u
    r = np.maximum(np.hypot(x, y), 1e-300)
    return c @ u + MU * r, c + MU * (a0 * (x / r)[:, None] + a1 * (y / r)[:, None]), np.arctan2(y, x)


def seed_simplex(pool: np.ndarray) -> list[np.ndarray]:
    """The kernel's seed: 7 pool points, each farthest from the affine hull of those before."""
    centred = pool - pool.mean(0)
    x0 = pool[np.argmax(np.sum(centred**2, 1))]
    resid, chosen = pool - x0, [x0]
    for _ in range(6):
        d2 = np.sum(resid**2, 1)
        i = int(np.argmax(d2))
        chosen.append(pool[i])
        q = resid[i] / np.sqrt(d2[i])
        resid = resid - (resid @ q)[:, None] * q
    return chosen


def facets(points: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Unit outward normals ``[F, 6]`` and offsets ``[F]`` of the hull (Qhull, float64)."""
    eq = ConvexHull(np.array(points)).equations
    return eq[:, :6], -eq[:, 6]


def least_offset(points: list[np.ndarray]) -> float:
    return float(facets(points)[1].min())


def build(disks, rule: str, candidates: int, extra: tuple[np.ndarray, ...] = ()) -> tuple[int, int] | None:
    """Vertices and facets of the polytope at which the bracket closes under ``rule``, from the kernel's
    seed plus the points ``extra [6]`` (``oracle_points.py``); None if Qhull fails on the way."""
    vertices = seed_simplex(circle_points(disks, np.pi / 2 * np.arange(4))) + list(extra)
    if rule == "seed-k4":
        vertices += list(circle_points(disks, np.pi / 2 * np.arange(4) + np.pi / 4))
    upper = np.inf
    for _ in range(200):
        try:
            normal, offset = facets(vertices)
        except QhullError:
            return None
        order = np.argsort(offset)
        lower = offset[order[0]]
        h, s, angle = supports(disks, normal[order[0]])
        i = int(np.argmax(h))
        upper = min(upper, h[i])
        if upper - max(lower, 0.0) <= TOL * max(upper, 0.0):
            return len(vertices), len(offset)
        if rule == "greedy":
            best = (-np.inf, s[i])
            for j in order[:candidates]:
                hj, sj, _ = supports(disks, normal[j])
                k = int(np.argmax(hj))
                upper = min(upper, hj[k])
                try:
                    gain = least_offset(vertices + [sj[k]])
                except QhullError:
                    continue
                best = max(best, (gain, sj[k]), key=lambda x: x[0])
            vertices.append(best[1])
        elif rule == "all-disks":
            vertices += [s[k] for k in range(len(h)) if k == i or h[k] > lower]
        elif rule == "neighbours":
            vertices.append(s[i])
            c, a0, a1 = (d[i] for d in disks)
            turn = angle[i] + np.array([-0.05, 0.05])
            vertices += list(c + MU * (np.cos(turn)[:, None] * a0 + np.sin(turn)[:, None] * a1))
        else:
            vertices.append(s[i])
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", type=int, default=200, help="grasps drawn (force-closure ones are used)")
    ap.add_argument("--candidates", type=int, default=12, help="facets the greedy rule looks at")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    p, n = make_grasps(np.random.default_rng(0), args.grasps, 3)
    fc = grasp_quality(p, n, mu=MU, rho=RHO, cone="exact", backend="c")[0]
    rows: dict[str, list[tuple[int, int]]] = {r: [] for r in RULES}
    t0 = time.perf_counter()
    for g in np.flatnonzero(fc):
        disks = wrench_disks(p[g], n[g])
        built = {r: build(disks, r, args.candidates) for r in RULES}
        if all(v is not None for v in built.values()):
            for r in RULES:
                rows[r].append(built[r])
        print(f"\r{g + 1}/{len(p)} grasps, {time.perf_counter() - t0:.0f} s", end="", file=sys.stderr)
    print(file=sys.stderr)
    lines = [
        "# inner polytope at the closed bracket, m = 3 exact cones, tol 1e-4, Qhull float64",
        f"# {len(rows['nearest'])} force-closure grasps of {len(p)} drawn (Qhull ran for every rule)",
        f"{'rule':>11} {'vertices':>9} {'facets':>8} {'vertices / nearest':>19}",
    ]
    base = np.array(rows["nearest"], float)
    for r in RULES:
        a = np.array(rows[r], float)
        ratio = np.mean(a[:, 0] / base[:, 0])
        lines.append(f"{r:>11} {a[:, 0].mean():9.2f} {a[:, 1].mean():8.1f} {ratio:19.3f}")
    text = "\n".join(lines)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
