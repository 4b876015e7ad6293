"""Fig. 5(a) of the paper: three-finger grasps (mu = 0.5) through the patch tree, with baselines.

For each object: leaves t, valid leaf triples C(t, 3), the share that reached the force-closure
test ("triples evaluated"), d(G0) and d(G*) beside the paper's values; the best leaf triple by
brute force over all C(t, 3) with the same kernels (where C(t, 3) <= --brute-limit), the ratio
G*/brute, and the best of uniformly random vertex triples with the same number of kernel
evaluations as the planner. Both quick tests are run: the paper's (friction ignored) and the
conservative friction-aware one.

    python experiments/fig5_grasps.py [--quick] [--out experiments/results/fig5_grasps.txt]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import jax

from patchtree_jax.mesh import asset_path, load_mesh
from patchtree_jax.search import QualityEvaluator, auto_tree, brute_force_best, plan, random_vertex_sampling

PAPER = {  # Fig. 5(a): triples evaluated, d(G0), d(G*)
    "pebble": (0.1421, 0.2720, 0.3127),
    "potato": (0.1024, 0.3267, 0.3556),
    "mouse": (0.2106, 0.2302, 0.2476),
    "mug": (0.1841, 0.2130, 0.2354),  # the paper's "cup" column (the mug of Fig. 4 is simulated)
}
SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "meshes"


def objects(include_real: bool) -> list[tuple[str, Path]]:
    out = [(name, asset_path(name)) for name in PAPER]
    if include_real and SHARED.is_dir():
        out += [(p.name, p) for p in sorted(SHARED.iterdir()) if p.suffix.lower() in {".obj", ".stl", ".ply"}]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--quick", action="store_true", help="coarse trees (leaf budget 40), bundled objects only"
    )
    ap.add_argument("--leaf-budget", type=int, default=None, help="override the leaf budget")
    ap.add_argument("--brute-limit", type=int, default=3_000_000, help="largest C(t,3) brute-forced")
    ap.add_argument("--modes", default="paper,friction", help="quick tests to run, comma-separated")
    ap.add_argument("--objects", default=None, help="comma-separated subset of object names")
    ap.add_argument("--out", default="experiments/results/fig5_grasps.txt")
    args = ap.parse_args(argv)
    budget = args.leaf_budget if args.leaf_budget is not None else (40 if args.quick else None)
    lines: list[str] = []

    def say(text: str = "") -> None:
        print(text, flush=True)
        lines.append(text)

    say(f"Fig. 5(a): 3-finger grasps, mu = 0.5, exact cones; backend {jax.default_backend()}, "
        f"devices {jax.device_count()}; leaf budget {budget or 'default (200)'}")  # fmt: skip
    head = (
        f"{'object':16s} {'test':8s} {'t':>4s} {'C(t,3)':>9s} {'tested':>8s} {'frac':>7s} {'paper':>7s} | "
        f"{'d(G0)':>7s} {'paper':>7s} {'d(G*)':>7s} {'paper':>7s} | {'brute':>7s} {'G*/br':>6s} | "
        f"{'random':>7s} {'kernel':>8s} | {'random':>7s} {'cands':>8s} | {'plan_s':>7s}"
    )
    say(head)
    say("-" * len(head))
    rows = []
    wanted = None if args.objects is None else set(args.objects.split(","))
    for name, path in objects(include_real=not args.quick):
        if wanted is not None and name not in wanted:
            continue
        mesh = load_mesh(path)
        tree, dg, dt = auto_tree(mesh, 3, leaf_budget=budget)
        evaluator = QualityEvaluator(mu=0.5, rho=mesh.rho)
        total = math.comb(tree.n_leaves, 3)
        brute = None
        if total <= args.brute_limit:
            brute = brute_force_best(tree, mesh, 3, evaluator)
        paper = PAPER.get(name, (math.nan,) * 3)
        for mode in args.modes.split(","):
            t0 = time.perf_counter()
            res = plan(mesh, fingers=3, mu=0.5, hand="none", tree=tree, rejection=mode, seed=0)
            wall = time.perf_counter() - t0
            rnd = random_vertex_sampling(mesh, 3, res.kernel_evaluations, evaluator, seed=1)
            # the same number of candidates as the planner considered (its tested tuples + local moves),
            # with the same bound-first machinery
            n_same = res.tuples_tested + res.optimisation["evaluations"]
            rnd_same = random_vertex_sampling(mesh, 3, n_same, evaluator, seed=1)
            b = brute.quality if brute is not None else math.nan
            say(
                f"{name:16s} {mode:8s} {res.n_leaves:4d} {total:9d} {res.tuples_tested:8d} "
                f"{100 * res.fraction_tested:6.2f}% {100 * paper[0]:6.2f}% | "
                f"{res.quality_g0:7.4f} {paper[1]:7.4f} {res.quality_gstar:7.4f} {paper[2]:7.4f} | "
                f"{b:7.4f} {res.quality_gstar / b if b else math.nan:6.3f} | "
                f"{rnd.quality:7.4f} {res.kernel_evaluations:8d} | {rnd_same.quality:7.4f} {n_same:8d} | "
                f"{wall:7.1f}"
            )
            rows.append({
                "object": name, "rejection": mode, "n_vertices": mesh.n_vertices, "rho": mesh.rho,
                "delta_g": dg, "delta_tau": dt, "n_leaves": res.n_leaves, "tuples_total": total,
                "tuples_tested": res.tuples_tested, "fraction_tested": res.fraction_tested,
                "quality_g0": res.quality_g0, "quality_gstar": res.quality_gstar,
                "brute_force_best": b, "random_best": rnd.quality,
                "random_best_same_candidates": rnd_same.quality, "candidates": n_same,
                "kernel_evaluations": res.kernel_evaluations,
                "paper": paper, "timings": res.timings,
            })  # fmt: skip
    say()
    say("frac = valid leaf triples (distinct leaves) that reached the force-closure test / C(t,3).")
    say("brute = best leaf triple over all C(t,3) on the innermost vertices, same kernels;")
    say("random/kernel = best of uniform random vertex triples with the planner's number of kernel")
    say("evaluations (search + local moves); random/cands = the same with as many candidates as the")
    say("planner considered (tested tuples + local moves), both bound-first with the same kernels.")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    out.with_suffix(".json").write_text(json.dumps(rows, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
