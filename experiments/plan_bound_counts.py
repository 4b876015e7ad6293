"""Tuples each strength of the planner's certified bound handles, with and without the pair-rotation bound.

``support_upper_bound`` (``search/evaluate.py``) is computed in strengths (``BOUND_STRENGTHS``), each one
only for the tuples the cheaper one could not rule out; since the ninth session its cheapest strength
also takes the least h along the rotations about the line through each pair of contacts
(``pair_rotation_bound``). This script plans on the bundled objects (three fingers, mu = 0.5, no hand,
``kernel="c"``, default tree) once with that bound and once with it replaced by +inf, and prints how
many tuples each strength saw, G0, G*, the tuples the bound skipped, and the warm wall time (the second
of two runs). The counts do not depend on the machine's load; the times do.

    python experiments/plan_bound_counts.py [--objects ellipsoid,potato] [--out FILE]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import patchtree_jax.search.evaluate as evaluate
from patchtree_jax.mesh import asset_path
from patchtree_jax.search import plan


def run(name: str, with_pair: bool) -> str:
    seen: dict[tuple, int] = {}
    inner, pair = evaluate.support_upper_bound, evaluate.pair_rotation_bound

    def counted(rows, *args, **kwargs):
        key = (kwargs.get("n_directions"), kwargs.get("refine_steps"), kwargs.get("starts"))
        seen[key] = seen.get(key, 0) + len(rows)
        return inner(rows, *args, **kwargs)

    evaluate.support_upper_bound = counted  # what bounded_best calls
    if not with_pair:
        evaluate.pair_rotation_bound = lambda points, *a, **k: np.full(points.shape[0], np.inf)
    try:
        for _ in range(2):  # the second run is warm
            seen.clear()
            t0 = time.perf_counter()
            res = plan(asset_path(name), fingers=3, hand="none", kernel="c")
            wall = time.perf_counter() - t0
    finally:
        evaluate.support_upper_bound = inner
        evaluate.pair_rotation_bound = pair
    levels = [seen.get(strength, 0) for strength in evaluate.BOUND_STRENGTHS]
    return (
        f"{name:>10} {'with' if with_pair else 'without':>8} {res.tuples_tested:>9} "
        + " ".join(f"{n:>9}" for n in levels)
        + f" {res.quality_g0:>9.6f} {res.quality_gstar:>9.6f} {res.params['quality_skipped_by_bound']:>9}"
        + f" {wall:>7.2f}"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", default="ellipsoid,potato")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    strengths = " ".join(f"{f'{d}/{s}/{k}':>9}" for d, s, k in evaluate.BOUND_STRENGTHS)
    lines = [
        "# tuples per bound strength (directions/refinement steps/starts); plan(fingers=3, kernel='c')",
        f"{'object':>10} {'pair':>8} {'tested':>9} {strengths} {'G0':>9} {'G*':>9} {'skipped':>9}"
        f" {'warm s':>7}",
    ]
    for name in args.objects.split(","):
        for with_pair in (False, True):
            lines.append(run(name, with_pair))
            print(lines[-1], flush=True)
    if args.out:
        Path(args.out).write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
