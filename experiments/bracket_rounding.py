"""How far a float32 bracket can miss the value: float32 kernels against a float64 reference.

For each configuration (m, cone) the float32 kernels (``backend`` list) and the float64 fused kernel at
tol 1e-9 (the reference d, its own bracket some 1e-9 d wide) run on the same grasps of
``bench_quality``'s draw. Where both call the grasp force closure and the reference converged, it counts
the grasps whose float32 bracket misses d (lower above d, or upper below it), and gives the largest miss
in units of the grasp's eps * scale (float32 eps, ``scale`` the bound on its largest wrench norm that the
kernels' tolerances are multiples of: the resolution floor is atol = 256 eps scale).

    python experiments/bracket_rounding.py [--batch 10000] [--configs 3:exact,3:8,4:exact,4:8,5:exact]
                                           [--backends c,jax] [--out FILE]
"""

from __future__ import annotations

import argparse
import os
import sys

import jax
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_quality import MU, RHO, Printed, make_grasps  # noqa: E402

from patchtree_jax.grasp.quality import evaluate  # noqa: E402
from patchtree_jax.grasp.wrench import contact_wrench_disks, wrench_scale  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=10_000)
    ap.add_argument("--configs", default="3:exact,3:8,4:exact,4:8,5:exact,5:8")
    ap.add_argument("--backends", default="c,jax")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    emit = Printed()
    eps32 = float(np.finfo(np.float32).eps)
    emit(f"# bracket_rounding  batch={args.batch}  seed={args.seed}  mu={MU}  rho={RHO:.4f} m")
    emit(f"{'backend':>7} {'m':>2} {'cone':>5} {'compared':>8} {'lower > d':>9} {'upper < d':>9} "
         f"{'largest miss / (eps scale)':>27} {'largest miss / d':>17}")  # fmt: skip
    for config in args.configs.split(","):
        m_text, cone_text = config.split(":")
        m, cone = int(m_text), (cone_text if cone_text == "exact" else int(cone_text))
        p, n = make_grasps(np.random.default_rng(args.seed), args.batch, m)
        jax.config.update("jax_enable_x64", True)
        ref = evaluate(p, n, mu=MU, rho=RHO, cone=cone, tol=1e-9, backend="c")
        c, a = contact_wrench_disks(np.asarray(p), np.asarray(n), RHO)
        scale = np.asarray(wrench_scale(c, a, MU), np.float64)
        jax.config.update("jax_enable_x64", False)
        d = 0.5 * (ref["lower"] + ref["upper"])
        half_width = 0.5 * (ref["upper"] - ref["lower"])
        for backend in args.backends.split(","):
            out = evaluate(p, n, mu=MU, rho=RHO, cone=cone, backend=backend)
            both = ref["force_closure"] & ref["converged"] & out["force_closure"]
            lo, up = out["lower"].astype(np.float64), out["upper"].astype(np.float64)
            over = np.maximum(lo - (d + half_width), 0.0)  # lower above the reference's bracket
            under = np.maximum((d - half_width) - up, 0.0)  # upper below it
            miss = np.where(both, np.maximum(over, under), 0.0)
            j = int(np.argmax(miss / (eps32 * scale)))
            emit(f"{backend:>7} {m:>2} {cone!s:>5} {int(both.sum()):>8} {int(np.sum(both & (over > 0))):>9} "
                 f"{int(np.sum(both & (under > 0))):>9} {miss[j] / (eps32 * scale[j]):>27.3f} "
                 f"{np.max(np.where(both, miss / np.where(d > 0, d, 1.0), 0.0)):>17.2e}")  # fmt: skip
    emit("# miss: how far d (float64, tol 1e-9, its bracket's half-width allowed) lies outside the float32")
    emit("# bracket; scale: the grasp's bound on its largest wrench norm (wrench.wrench_scale); the kernels")
    emit("# resolve to atol = 256 eps scale.")
    emit.save(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
