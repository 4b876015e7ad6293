"""Run the quality kernel on the same grasps on two backends (e.g. GPU and CPU, or XLA and fused CUDA).

For each configuration it prints how often the two agree on the verdict and on convergence, the largest
quality difference among grasps both converged, and why the grasps that did not converge stopped
(capacity overflow at the last tier, the support-query budget, or invalid input).

    python experiments/check_backends.py [--batch 20000] [--platforms cuda,cpu]

Each entry of ``--platforms`` is a JAX platform, optionally with ``+KERNEL`` for the kernel backend of
``evaluate`` (``jax`` by default, ``c`` or ``cuda`` for the fused kernels): ``cuda+cuda,cuda`` compares the
fused CUDA kernel with the XLA kernel on the same GPU; ``cuda+cuda,cpu+c`` with the fused C++ build.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
CONFIGS = [(3, "exact"), (3, 8), (4, "exact")]


def _evaluate(out_path: str, batch: int, kernel: str) -> None:
    """Child process: evaluate every configuration on this process's default backend, save an .npz."""
    sys.path.insert(0, str(HERE))
    import jax
    from bench_quality import MU, RHO, make_grasps

    from patchtree_jax.grasp.quality import default_max_iter, evaluate

    arrays = {"backend": np.array(f"{jax.default_backend()}+{kernel}")}
    for m, cone in CONFIGS:
        p, n = make_grasps(np.random.default_rng(7), batch, m)
        o = evaluate(p, n, mu=MU, rho=RHO, cone=cone, backend=kernel)
        for key, value in o.items():
            arrays[f"{m}_{cone}_{key}"] = value
        arrays[f"{m}_{cone}_max_iter"] = np.array(default_max_iter(m, cone))
    np.savez(out_path, **arrays)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=20000)
    parser.add_argument("--platforms", default="cuda,cpu")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    parser.add_argument("--kernel", default="jax", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        _evaluate(args.child, args.batch, args.kernel)
        return 0
    results = {}
    specs = args.platforms.split(",")
    with tempfile.TemporaryDirectory() as tmp:
        for i, spec in enumerate(specs):
            platform, _, kernel = spec.partition("+")
            path = os.path.join(tmp, f"{i}.npz")
            env = dict(os.environ, JAX_PLATFORMS=platform)
            cmd = [sys.executable, __file__, "--batch", str(args.batch), "--child", path]
            subprocess.run([*cmd, "--kernel", kernel or "jax"], env=env, check=True)
            results[spec] = dict(np.load(path))
    a, b = (results[p] for p in specs)
    print(f"backends: {a['backend']} vs {b['backend']}, {args.batch} grasps per configuration")
    print(
        "| m | cone | verdict agrees | both converged | max |dq| (both converged) "
        "| unconverged: overflow / budget / other |"
    )
    print("|---:|---|---:|---:|---:|---|")
    for m, cone in CONFIGS:
        key = f"{m}_{cone}_"
        fa, fb = a[key + "force_closure"], b[key + "force_closure"]
        ca, cb = a[key + "converged"], b[key + "converged"]
        both = ca & cb
        dq = np.abs(a[key + "quality"] - b[key + "quality"])[both]
        reasons = []
        for r in (a, b):
            unc = ~r[key + "converged"]
            over = unc & r[key + "overflow"]
            budget = unc & ~r[key + "overflow"] & (r[key + "iterations"] >= r[key + "max_iter"])
            other = unc & ~over & ~budget
            reasons.append(f"{over.sum()}/{budget.sum()}/{other.sum()}")
        print(
            f"| {m} | {cone} | {np.mean(fa == fb):.4f} | {np.mean(ca):.4f} / {np.mean(cb):.4f} | "
            f"{dq.max() if dq.size else 0:.2e} | {reasons[0]} vs {reasons[1]} |"
        )
        other_a = np.flatnonzero(~ca & ~a[key + "overflow"] & (a[key + "iterations"] < a[key + "max_iter"]))
        if other_a.size:
            i = other_a[:5]
            print(
                f"    {a['backend']} 'other' examples: rows {i.tolist()} "
                f"iterations {a[key + 'iterations'][i].tolist()} "
                f"lower {a[key + 'lower'][i].tolist()} upper {a[key + 'upper'][i].tolist()}; "
                f"{b['backend']} converged {cb[i].tolist()} iterations {b[key + 'iterations'][i].tolist()}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
