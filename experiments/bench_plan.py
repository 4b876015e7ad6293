"""End-to-end planning time (load, tree, search, kernels, local moves) on ~10k and ~100k-vertex objects.

Objects: the bundled ellipsoid (10,242 vertices) and the bundled potato after two Loop subdivisions
(about 92k vertices), written to a temporary PLY so that loading is timed too. Three fingers,
mu = 0.5, no hand, default thresholds (or the --quick leaf budget). Run unchanged on CPU or GPU.

    python experiments/bench_plan.py [--quick] [--kernels jax,c] [--out experiments/results/bench_plan.txt]

``--kernels`` runs the planner once per quality-kernel backend (``plan(kernel=...)``), same objects.
"""

from __future__ import annotations

import argparse
import itertools
import os
import sys
import tempfile
import time
from pathlib import Path

import jax
import numpy as np
import trimesh

from patchtree_jax.mesh import asset_path
from patchtree_jax.search import plan


def objects(tmp: Path) -> list[tuple[str, Path]]:
    potato = trimesh.load(asset_path("potato"), process=False)
    v, f = trimesh.remesh.subdivide_loop(np.asarray(potato.vertices), np.asarray(potato.faces), iterations=2)
    big = tmp / "potato_loop2.ply"
    trimesh.Trimesh(v, f, process=False).export(big)
    return [("ellipsoid", asset_path("ellipsoid")), ("potato_loop2", big)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="leaf budget 60 instead of the default 200")
    ap.add_argument("--repeats", type=int, default=2, help="runs per object; the first includes compilation")
    ap.add_argument("--out", default="experiments/results/bench_plan.txt")
    ap.add_argument("--kernels", default="jax", help="quality-kernel backends, e.g. jax,c")
    args = ap.parse_args(argv)
    budget = 60 if args.quick else None
    lines: list[str] = []

    def say(text: str = "") -> None:
        print(text, flush=True)
        lines.append(text)

    say(f"load average at the start: {os.getloadavg()[0]:.1f} (1 min)")
    say(f"bench_plan: backend {jax.default_backend()}, devices {jax.device_count()}, 3 fingers, mu 0.5, "
        f"hand none, leaf budget {budget or 'default'}")  # fmt: skip
    head = (
        f"{'object':14s} {'kernel':>6s} {'run':>3s} {'n_vert':>7s} {'t':>4s} {'tested':>8s} {'frac':>7s} "
        f"{'d(G*)':>7s} | "
        f"{'load':>6s} {'tree':>6s} {'search':>7s} {'kernels':>8s} {'optim':>6s} {'total':>7s}  s"
    )
    say(head)
    say("-" * len(head))
    with tempfile.TemporaryDirectory() as tmp:
        for (name, path), kernel in itertools.product(objects(Path(tmp)), args.kernels.split(",")):
            for run in range(args.repeats):
                t0 = time.perf_counter()
                res = plan(path, fingers=3, mu=0.5, hand="none", leaf_budget=budget, kernel=kernel)
                wall = time.perf_counter() - t0
                tm = res.timings
                say(
                    f"{name:14s} {kernel:>6s} {run:3d} {res.mesh.n_vertices:7d} {res.n_leaves:4d} "
                    f"{res.tuples_tested:8d} "
                    f"{100 * res.fraction_tested:6.2f}% {res.quality_gstar:7.4f} | "
                    f"{tm['load']:6.2f} {tm['tree']:6.2f} {tm['search']:7.2f} "
                    f"{tm['kernels']:8.2f} {tm['optimise']:6.2f} {wall:7.2f}"
                )
    say()
    say("run 0 includes JIT compilation of the kernels; run 1 is warm (same process).")
    say(f"load average at the end: {os.getloadavg()[0]:.1f} (1 min), {os.getloadavg()[2]:.1f} (15 min)")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
