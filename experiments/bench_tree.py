"""Patch-tree build time against mesh size (paper Section IV claims O(n·b), b the tree height).

Meshes: a bumpy ellipsoid (convex, concave and saddle regions) at about 10k, 40k and 160k vertices
(icosphere subdivisions 5, 6, 7), the same thresholds for all. Prints build time (best and median of
``--repeat`` runs, curvature excluded), leaves, height and time per vertex per level, t / (n·b).

    python experiments/bench_tree.py [--quick] [--repeat 3] [--out experiments/results/bench_tree.txt]
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from pathlib import Path

import numpy as np
import trimesh

from patchtree_jax.mesh import ObjectMesh
from patchtree_jax.tree import build_tree


def bumpy_ellipsoid(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    """An ellipsoid 12 x 8 x 6 cm with smooth bumps and dents (deterministic)."""
    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    v = np.asarray(s.vertices)
    bump = 1.0 + 0.12 * np.sin(3 * v[:, 0] + 1.0) * np.cos(4 * v[:, 1]) * np.sin(2 * v[:, 2] + 0.5)
    return v * bump[:, None] * np.array([0.06, 0.04, 0.03]), np.asarray(s.faces)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="10k and 40k only, one repeat")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--delta-g", type=float, default=math.pi / 10)
    parser.add_argument("--delta-tau", type=float, default=0.01)
    parser.add_argument("--out", default="experiments/results/bench_tree.txt")
    args = parser.parse_args()
    levels = (5, 6) if args.quick else (5, 6, 7)
    repeat = 1 if args.quick else max(1, args.repeat)

    lines: list[str] = []

    def say(text: str = "") -> None:
        print(text, flush=True)
        lines.append(text)

    say(
        f"bench_tree: build_tree on a bumpy ellipsoid, delta_g = {args.delta_g:.4f} sr, "
        f"delta_tau = {args.delta_tau} m, icosahedron"
    )
    say(
        f"host: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, numpy {np.__version__}; "
        f"load average {os.getloadavg()[0]:.1f}; best / median of {repeat} runs (mesh curvature not included)"
    )
    header = (
        f"{'n_vertices':>10s} {'n_faces':>8s} {'leaves':>7s} {'nodes':>7s} {'height':>6s} "
        f"{'monotone':>8s} {'best_s':>8s} {'median_s':>8s} {'us/vertex':>9s} {'ns/(n*b)':>9s}"
    )
    say(header)
    say("-" * len(header))
    for level in levels:
        v, f = bumpy_ellipsoid(level)
        mesh = ObjectMesh.from_arrays(v, f)
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            tree = build_tree(mesh, delta_g=args.delta_g, delta_tau=args.delta_tau)
            times.append(time.perf_counter() - t0)
        best, med = min(times), float(np.median(times))
        n = mesh.n_vertices
        mono = sum(tree.monotone_counts().values())
        say(
            f"{n:10d} {mesh.n_faces:8d} {tree.n_leaves:7d} {tree.n_nodes:7d} {tree.height:6d} {mono:8d} "
            f"{best:8.3f} {med:8.3f} {1e6 * best / n:9.2f} {1e9 * best / (n * tree.height):9.1f}"
        )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
