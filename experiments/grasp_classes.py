"""Where the fused C++ kernel's time goes, by kind of grasp, on the benchmark's grasps.

Each grasp of ``bench_quality.make_grasps`` (seed 0) is put in one class: decided by the half-space
exit (the forces of the cones fit in an open half-space), by the pair-rotation exit (a rotation about
the line through two contacts that no other cone resists), not force closure after a polytope, or force
closure. The two exits' conditions are restated here in float64 NumPy (not the kernel's code), and the
script counts the grasps where the kernel's quick exits (no support query) decide otherwise. Then each class
runs through the kernel on its own (``backend="c"``, float32, best of ``--repeats``): its share of the
grasps and of the time, microseconds a grasp (wall time over the threads), mean support queries,
facets made, and facets of the final polytope.

    python experiments/grasp_classes.py [--grasps 20000] [--ms 3,4,5] [--cones exact,8] [--out FILE]
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_quality import MU, RHO, make_grasps  # noqa: E402

from patchtree_jax.grasp.native import evaluate_native  # noqa: E402
from patchtree_jax.grasp.quality import default_max_iter  # noqa: E402

CLASSES = ("half-space exit", "pair exit", "not fc, polytope", "force closure")


def half_space(n: np.ndarray, mu: float) -> np.ndarray:
    """``[B]``: the unit normals ``[B, m, 3]`` fit in a spherical cap of radius below 90 deg - atan(mu),
    tried on the caps centred on each pair's midpoint and each triple's circumcentre."""
    m = n.shape[1]
    dirs = [n[:, a] + n[:, b] for a, b in itertools.combinations(range(m), 2)]
    for a, b, k in itertools.combinations(range(m), 3):
        c = np.cross(n[:, b] - n[:, a], n[:, k] - n[:, a])
        dirs.append(np.where(np.sum(c * n[:, a], -1, keepdims=True) < 0, -c, c))
    w = np.stack(dirs, 1)  # [B, P, 3]; forces along -w
    w /= np.maximum(np.linalg.norm(w, axis=-1, keepdims=True), 1e-300)
    d = np.einsum("bpi,bmi->bpm", w, n)
    h = np.max(-d + mu * np.sqrt(np.maximum(1 - d * d, 0)), axis=2)  # support along (-w, 0)
    return np.min(h, axis=1) <= 0


def pair_rotation(p: np.ndarray, n: np.ndarray, mu: float) -> np.ndarray:
    """``[B]``: turning about the line through some pair of contacts, one way or the other, moves no
    other contact into its friction cone (v.n + mu |v - (v.n) n| <= 0 for every other contact)."""
    m = p.shape[1]
    free = np.zeros(len(p), bool)
    for a, b in itertools.combinations(range(m), 2):
        others = [o for o in range(m) if o not in (a, b)]
        v = np.cross(p[:, b, None] - p[:, a, None], p[:, others] - p[:, a, None])  # [B, m - 2, 3]
        vn = np.sum(v * n[:, others], -1)
        slide = mu * np.linalg.norm(v - vn[..., None] * n[:, others], axis=-1)
        free |= np.all(vn + slide <= 0, axis=1) | np.all(slide - vn <= 0, axis=1)
    return free


def run(p, n, cone, repeats: int) -> tuple[dict, float]:
    b = len(p)
    f32 = np.float32
    args = (p.astype(f32), n.astype(f32), np.full(b, MU, f32), np.full(b, RHO, f32))
    kw = dict(cone=cone, tol=1e-4, max_iter=default_max_iter(p.shape[1], cone), sign_only=False, backend="c",
              dtype=np.float32)  # fmt: skip
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = evaluate_native(*args, **kw)
        best = min(best, time.perf_counter() - t0)
    return out, best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", type=int, default=20000)
    ap.add_argument("--ms", default="3,4,5")
    ap.add_argument("--cones", default="exact,8")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    head = f"{'m':>2} {'cone':>5} {'class':>17} {'grasps':>7} {'time':>6} {'us/grasp':>9} {'queries':>8}"
    lines = [f"# bench_quality grasps (seed 0), {args.grasps} a configuration; backend c, float32",
             head + f" {'made':>7} {'facets':>7}"]  # fmt: skip
    for m in (int(v) for v in args.ms.split(",")):
        p, n = make_grasps(np.random.default_rng(0), args.grasps, m)
        hs = half_space(n, MU)
        pair = ~hs & pair_rotation(p, n, MU)
        for cone in (c if c == "exact" else int(c) for c in args.cones.split(",")):
            out, total = run(p, n, cone, args.repeats)
            quick = out["iterations"] == 0
            differ = int(np.sum(quick != (hs | pair)))  # float32 against float64 at the boundaries
            lines.append(f"# m = {m}, cone {cone}: {differ} grasps where the kernel's quick exits differ")
            fc = out["force_closure"]
            for name, mask in zip(CLASSES, (hs, pair, ~quick & ~fc, fc), strict=True):
                sub, secs = run(p[mask], n[mask], cone, args.repeats)
                lines.append(
                    f"{m:>2} {cone!s:>5} {name:>17} {mask.mean():7.1%} {secs / total:6.1%}"
                    f" {1e6 * secs / max(mask.sum(), 1):9.3f} {sub['iterations'].mean():8.2f}"
                    f" {sub['work_facets_made'].mean():7.1f} {sub['n_facets'].mean():7.1f}"
                )
                print(lines[-1], flush=True)
    lines.append("# time: the class's own run over the whole batch's (the classes' runs sum to about 1);")
    lines.append("# us/grasp: wall time over all threads; made: facets made a grasp; facets: final polytope")
    text = "\n".join(lines)
    if args.out:
        Path(args.out).write_text(text + "\n")
    print("\n".join(lines[-2:]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
