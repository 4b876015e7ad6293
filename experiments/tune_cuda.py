"""Launch configurations of the fused CUDA quality kernel (``backend="cuda"``), timed on one batch.

For each (threads per block, resident blocks per multiprocessor asked of the compiler, one grasp per
thread, grasps taken from a counter by persistent threads or one grasp per warp, and optionally the
shared-memory carve-out in percent, ``PATCHTREE_CUDA_CARVEOUT``) it prints the
registers and local memory per thread of the compiled kernel, the kernel's own rate (CUDA events) and the
end-to-end rate of ``evaluate`` (validation, transfers and all), and checks that every configuration gives
bit-identical results to the first.

    python experiments/tune_cuda.py [--batch 1000000] [--m 3] [--cone exact]
                                    [--configs "128,4;128,4,persistent;128,4,warp,28"]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_quality import MU, RHO, make_grasps  # noqa: E402

from patchtree_jax.grasp.native import evaluate_native  # noqa: E402
from patchtree_jax.grasp.quality import _dtype, _validate, evaluate  # noqa: E402

CONFIGS = [
    (128, 1, ""), (128, 2, ""), (128, 3, ""), (128, 4, ""), (64, 4, ""), (256, 1, ""),
    (128, 1, "persistent"), (128, 2, "persistent"), (128, 4, "persistent"),
]  # fmt: skip


def batch_parser(doc: str) -> argparse.ArgumentParser:
    """The options of the timed batch (shared with bench_e2e_cuda.py)."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--batch", type=int, default=1_000_000)
    ap.add_argument("--m", type=int, default=3)
    ap.add_argument("--cone", default="exact")
    ap.add_argument("--repeats", type=int, default=3)
    return ap


def timed_batch(args: argparse.Namespace) -> tuple:
    """The benchmark's grasps ``p, n`` for ``args`` and their validated kernel inputs
    ``(points, normals, mu, rho, cone, tol, max_iter)``."""
    cone = args.cone if args.cone == "exact" else int(args.cone)
    p, n = make_grasps(np.random.default_rng(0), args.batch, args.m)
    return p, n, _validate(p, n, MU, RHO, cone, 1e-4, None, None)[:7]


def kernel_runs(grasps: tuple, repeats: int, **kw) -> tuple[list[float], dict, dict]:
    """``repeats`` timed calls of ``evaluate_native(*grasps, backend="cuda", **kw)`` after one that
    compiles: the kernel seconds of each (CUDA events, ``timings["kernel_s"]``), and the last call's
    outputs and timings."""
    seconds = []
    for _ in range(repeats + 1):
        info: dict = {}
        out = evaluate_native(*grasps, backend="cuda", dtype=np.dtype(_dtype()), timings=info, **kw)
        seconds.append(info["kernel_s"])
    return seconds[1:], out, info


def main(argv: list[str] | None = None) -> int:
    ap = batch_parser(__doc__)
    ap.add_argument(
        "--configs",
        default=None,
        help='"BLOCK,MIN_BLOCKS[,thread|persistent|warp[,CARVEOUT%]];..." (default: a sweep)',
    )
    args = ap.parse_args(argv)
    configs = CONFIGS
    if args.configs:
        configs = [tuple(c.split(",")) for c in args.configs.split(";")]
        mode = lambda c: (c[2:3] or [""])[0].replace("thread", "")  # noqa: E731
        configs = [(int(c[0]), int(c[1]), mode(c), *c[3:4]) for c in configs]
    p, n, (pv, nv, mu, rho, cone, tol, max_iter) = timed_batch(args)
    print(f"# tune_cuda batch={args.batch} m={args.m} cone={cone}")
    print(
        f"{'block':>5} {'minblk':>6} {'mode':>10} {'regs':>5} {'local B':>8} {'kernel g/s':>12} "
        f"{'e2e g/s':>12} same"
    )
    ref = None
    for block, min_blocks, mode, *carveout in configs:
        os.environ["PATCHTREE_CUDA_LAUNCH"] = f"{block},{min_blocks}" + (f",{mode}" if mode else "")
        os.environ["PATCHTREE_CUDA_CARVEOUT"] = carveout[0] if carveout else ""
        mode = mode + (f" c{carveout[0]}%" if carveout else "")
        e2e_s = []
        try:
            kernel_s, out, info = kernel_runs((pv, nv, mu, rho), args.repeats, cone=cone, tol=tol,
                                              max_iter=max_iter, sign_only=False, chunk=len(pv))  # fmt: skip
            for _ in range(args.repeats + 1):  # the first call compiles
                t0 = time.perf_counter()
                evaluate(p, n, mu=MU, rho=RHO, cone=cone, backend="cuda")
                e2e_s.append(time.perf_counter() - t0)
        except Exception as err:  # a launch that cannot run (e.g. out of memory) is reported, not fatal
            print(f"{block:>5} {min_blocks:>6} {mode:>10} failed: {type(err).__name__}: {err}", flush=True)
            continue
        if ref is None:
            ref = out
        same = all(np.array_equal(ref[k], out[k]) for k in ref)
        print(
            f"{block:>5} {min_blocks:>6} {mode or 'one each':>10} {info['registers']!s:>5} "
            f"{info['local_bytes']!s:>8} "
            f"{args.batch / np.median(kernel_s):>12.4g} "
            f"{args.batch / np.median(e2e_s[1:]):>12.4g} {same}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
