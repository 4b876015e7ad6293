"""Where the end-to-end time of ``evaluate(..., backend="cuda")`` goes, beside the kernel alone (same run).

Rows: the kernel alone (CUDA events); ``evaluate`` end to end (validation, the value checks on the GPU,
transfers, kernel, float64 redo, outputs); and the same with the value checks on the host instead
(``quality.check_values`` over the NumPy batch, then ``evaluate_native``), as before the sixth session.

    python experiments/bench_e2e_cuda.py [--batch 1000000] [--m 3] [--cone exact] [--repeats 3]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_quality import MU, RHO  # noqa: E402
from tune_cuda import batch_parser, timed_batch  # noqa: E402

from patchtree_jax.grasp.native import evaluate_native  # noqa: E402
from patchtree_jax.grasp.quality import _dtype, _validate, check_values, evaluate  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    args = batch_parser(__doc__).parse_args(argv)
    p, n, (pv, nv, mu, rho, cone, tol, max_iter) = timed_batch(args)
    kw = dict(
        cone=cone, tol=tol, max_iter=max_iter, sign_only=False, backend="cuda", dtype=np.dtype(_dtype())
    )

    def host_checked() -> None:  # the path before the sixth session: every check on the host
        v = _validate(p, n, MU, RHO, cone, 1e-4, None, None)
        evaluate_native(*v[:4], **kw)

    def host_checks_alone() -> None:
        check_values(p, n)

    rows = {
        "evaluate (checks on the GPU)": lambda: evaluate(p, n, mu=MU, rho=RHO, cone=cone, backend="cuda"),
        "checks on the host + evaluate_native": host_checked,
        "host checks alone": host_checks_alone,
    }
    kernel = []
    for _ in range(args.repeats + 1):
        info: dict = {}
        evaluate_native(pv, nv, mu, rho, **kw, timings=info)
        kernel.append(info["kernel_s"])
    print(f"# bench_e2e_cuda batch={args.batch} m={args.m} cone={cone}; best of {args.repeats}")
    best = float(np.min(kernel[1:]))
    print(f"{'kernel alone':>40} {best * 1e3:9.1f} ms {args.batch / best:12.4g} grasps/s")
    for name, fn in rows.items():
        times = []
        for _ in range(args.repeats + 1):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        best = min(times[1:])
        print(f"{name:>40} {best * 1e3:9.1f} ms {args.batch / best:12.4g} grasps/s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
