"""Kernel sources side by side on one GPU, same run, same grasps: each source file (a copy of
``epa_kernel.cu`` as of some commit) is compiled with the backend's defines and launch, timed on the
benchmark's batch (CUDA events, median of the repeats), and its outputs compared with the first's (the
largest quality gap over the grasps both converged on; the float64 redo is off).

    python experiments/ab_cuda.py --sources base.cu,new.cu [--batch 1000000] [--m 3] [--cone exact]
                                  [--launch 128,4,warp] [--repeats 3]
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tune_cuda import batch_parser, kernel_runs, timed_batch  # noqa: E402

from patchtree_jax.grasp import native  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = batch_parser(__doc__)
    ap.add_argument("--sources", required=True, help="comma-separated kernel source files")
    ap.add_argument("--launch", default=None, help="PATCHTREE_CUDA_LAUNCH (default: the backend's)")
    args = ap.parse_args(argv)
    if args.launch:
        os.environ["PATCHTREE_CUDA_LAUNCH"] = args.launch
    _, _, (pv, nv, mu, rho, cone, tol, max_iter) = timed_batch(args)
    kw = dict(cone=cone, tol=tol, max_iter=max_iter, sign_only=False)
    print(f"# ab_cuda batch={args.batch} m={args.m} cone={cone} launch={native._cuda_launch(cone)}")
    print(f"{'source':>28} {'regs':>5} {'local B':>8} {'kernel g/s':>12} {'vs first':>9}  outputs")
    first = None
    for src in args.sources.split(","):
        native.SOURCE = Path(src)
        native._cuda_function.cache_clear()
        seconds, out, info = kernel_runs((pv, nv, mu, rho), args.repeats, **kw, redo_float64=False,
                                         chunk=len(pv))  # fmt: skip
        rate = args.batch / float(np.median(seconds))
        if first is None:
            first = (rate, out)
        same = all(np.array_equal(first[1][k], out[k]) for k in out)
        both = first[1]["converged"] & out["converged"]  # unconverged brackets may differ by more
        gap = float(np.max(np.abs(first[1]["quality"] - out["quality"])[both], initial=0.0))
        agree = float(np.mean(first[1]["force_closure"] == out["force_closure"]))
        print(
            f"{Path(src).name:>28} {info['registers']!s:>5} {info['local_bytes']!s:>8} {rate:>12.4g} "
            f"{rate / first[0]:>8.2f}x  identical {same}, max |dQ| (both converged) {gap:.2e}, "
            f"verdicts agree {agree:.4%}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
