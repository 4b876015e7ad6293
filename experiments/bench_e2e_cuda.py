"""Where the end-to-end time of ``evaluate(..., backend="cuda")`` goes, beside the kernel alone (same run).

Rows: the kernel alone (one launch, CUDA events); ``evaluate`` end to end (validation, transfers, the
value checks on the GPU, kernel, float64 redo, outputs) streamed in launches of ``--chunks`` grasps over
two CUDA streams (``native._run_cuda``), and in one launch (the seventh session's path); ``evaluate`` on
points and normals already on the GPU (CuPy arrays); and the value checks on the host with
``evaluate_native`` after them, as before the sixth session.

    python experiments/bench_e2e_cuda.py [--batch 1000000] [--m 3] [--cone exact] [--repeats 3]
                                         [--chunks 65536,131072,262144,524288]
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_quality import MU, RHO  # noqa: E402
from tune_cuda import batch_parser, kernel_runs, timed_batch  # noqa: E402

from patchtree_jax.grasp.native import evaluate_native  # noqa: E402
from patchtree_jax.grasp.quality import _dtype, _validate, check_values, evaluate  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = batch_parser(__doc__)
    ap.add_argument("--chunks", default="65536,131072,262144,524288", help="grasps a launch, streamed")
    args = ap.parse_args(argv)
    p, n, (pv, nv, mu, rho, cone, tol, max_iter) = timed_batch(args)
    kernel_kw = dict(cone=cone, tol=tol, max_iter=max_iter, sign_only=False)
    kw = dict(kernel_kw, backend="cuda", dtype=np.dtype(_dtype()))

    def host_checked() -> None:  # the path before the sixth session: every check on the host
        v = _validate(p, n, MU, RHO, cone, 1e-4, None, None)
        evaluate_native(*v[:4], **kw, chunk=len(p))

    def host_checks_alone() -> None:
        check_values(p, n)

    def streamed(chunk: int):
        def run() -> None:
            os.environ["PATCHTREE_CUDA_CHUNK"] = str(chunk)
            evaluate(p, n, mu=MU, rho=RHO, cone=cone, backend="cuda")

        return run

    import cupy

    p_gpu, n_gpu = cupy.asarray(p), cupy.asarray(n)  # a batch made on the GPU: no copy to the host

    def on_gpu() -> None:
        os.environ.pop("PATCHTREE_CUDA_CHUNK", None)
        evaluate(p_gpu, n_gpu, mu=MU, rho=RHO, cone=cone, backend="cuda")

    rows = {f"evaluate, streamed, {c} a launch": streamed(int(c)) for c in args.chunks.split(",")}
    rows["evaluate, inputs already on the GPU"] = on_gpu
    rows["evaluate, one launch"] = streamed(args.batch)
    rows["host checks + evaluate_native, one launch"] = host_checked
    rows["host checks alone"] = host_checks_alone
    print(f"# bench_e2e_cuda batch={args.batch} m={args.m} cone={cone}; best of {args.repeats}")
    # The kernel alone (one launch), and the GPU's span from the first streamed launch's start to the
    # last one's end (CUDA events; the float64 redo runs on its own stream, outside both).
    for name, chunk in (("kernel alone, one launch", len(pv)), ("kernel span, streamed", None)):
        best = min(kernel_runs((pv, nv, mu, rho), args.repeats, **kernel_kw, chunk=chunk)[0])
        print(f"{name:>44} {best * 1e3:9.1f} ms {args.batch / best:12.4g} grasps/s")
    for name, fn in rows.items():
        times = []
        for _ in range(args.repeats + 1):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        best = min(times[1:])
        print(f"{name:>44} {best * 1e3:9.1f} ms {args.batch / best:12.4g} grasps/s")
    # Where the host's time goes in one streamed call (default chunk): evaluate's validation, then
    # evaluate_native's phases (timings), the best of the repeats.
    os.environ.pop("PATCHTREE_CUDA_CHUNK", None)
    phases: dict[str, list[float]] = {}
    for _ in range(args.repeats + 1):
        t0 = time.perf_counter()
        _validate(p, n, MU, RHO, cone, 1e-4, None, None, values=False)
        info = {"validate_s": time.perf_counter() - t0}
        evaluate_native(pv, nv, mu, rho, **kw, timings=info, check_values=True)
        for key in ("validate_s", "run_s", "stream_s", "kernel_s", "redo_s", "unpack_s"):
            phases.setdefault(key, []).append(info.get(key, float("nan")))
    print(
        "# phases of one streamed call (ms, best of the repeats): "
        + ", ".join(f"{key[:-2]} {min(v[1:]) * 1e3:.1f}" for key, v in phases.items())
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
