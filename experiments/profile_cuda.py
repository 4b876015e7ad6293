"""One launch of the fused CUDA quality kernel on the benchmark's grasps, for a profiler to read
(``ncu ... python experiments/profile_cuda.py``; experiments/gpu_profile_call.sh).

    python experiments/profile_cuda.py [--batch 200000] [--m 3] [--cone exact] [--launch 128,4,warp]
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tune_cuda import batch_parser, timed_batch  # noqa: E402

from patchtree_jax.grasp.native import evaluate_native  # noqa: E402
from patchtree_jax.grasp.quality import _dtype  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = batch_parser(__doc__)
    ap.add_argument("--launch", default=None, help="PATCHTREE_CUDA_LAUNCH for this run")
    args = ap.parse_args(argv)
    if args.launch:
        os.environ["PATCHTREE_CUDA_LAUNCH"] = args.launch
    _, _, (pv, nv, mu, rho, cone, tol, max_iter) = timed_batch(args)
    info: dict = {}
    out = evaluate_native(
        pv, nv, mu, rho, cone=cone, tol=tol, max_iter=max_iter, sign_only=False, backend="cuda",
        dtype=np.dtype(_dtype()), timings=info, redo_float64=False, chunk=len(pv),
    )  # fmt: skip
    print(
        f"# profile_cuda batch={args.batch} m={args.m} cone={cone} launch={args.launch}: "
        f"{args.batch / info['kernel_s']:.4g} grasps/s, {info['registers']} registers, "
        f"{info['local_bytes']} local B; iterations mean {out['iterations'].mean():.2f}, "
        f"facets mean {out['n_facets'].mean():.1f}, scanned mean {out['work_facets_scanned'].mean():.1f}, "
        f"made mean {out['work_facets_made'].mean():.1f}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
