"""Host cost of the quality kernels' precision guard (``quality._guard_precision``) on real kernel
outputs: 10^6 three-finger exact-cone grasps of bench_quality, the C++ build's brackets, the guard of
the sixteenth session (59cba37, read from git) against this code's host path and its CUDA path (the
inputs gathered during the launches).  Seventeenth session: the first H100 run of the CUDA path gave
2.5 M grasps/s at 10^7 against 11.1 M, because the suspects were lower > upper, which takes in every
grasp that is not force closure (lower clipped at 0 above a negative upper).

    python experiments/guard_host_cost.py     (from the repository root, in a git checkout)
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from bench_quality import RHO, make_grasps  # noqa: E402

from patchtree_jax.grasp import quality as q_new  # noqa: E402
from patchtree_jax.grasp.native import evaluate_native  # noqa: E402


def old_guard_module():
    source = subprocess.run(["git", "show", "59cba37:patchtree_jax/grasp/quality.py"], capture_output=True,
                            text=True, check=True).stdout  # fmt: skip
    path = Path(tempfile.mkdtemp()) / "quality_s16.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location("patchtree_jax.grasp.quality_s16", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def main() -> None:
    q_old = old_guard_module()
    batch = 10**6
    p, n = make_grasps(np.random.default_rng(0), batch, 3)
    mu, rho = np.broadcast_to(0.5, (batch,)), np.broadcast_to(RHO, (batch,))
    out = evaluate_native(p, n, mu, rho, cone="exact", tol=1e-4, max_iter=40, sign_only=False, backend="c",
                          dtype=np.dtype(np.float32))  # fmt: skip
    lower, upper = out["lower"], out["upper"]
    print(f"# {batch} grasps: lower > upper on {int((lower > upper).sum())}, "
          f"lower > max(upper, 0) on {int((lower > np.maximum(upper, 0)).sum())}")  # fmt: skip
    kw = dict(cone="exact", tol=1e-4, max_iter=40, sign_only=False, xp=np)
    suspect = np.flatnonzero(lower > np.maximum(upper, 0))
    hints = {"max_abs_coordinate": float(np.abs(p).max()), "suspect": suspect}
    rows = (
        ("sixteenth session, host", q_old._guard_precision, None),
        ("this code, host", q_new._guard_precision, None),
        ("this code, CUDA inputs", q_new._guard_precision, hints),
    )
    print("| guard | ms per 10^6 grasps (three runs) |\n|---|---|")
    for name, guard, given in rows:
        times = []
        for _ in range(3):
            o = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in out.items()}
            if given is not None:
                o["guard_inputs"] = given
            t0 = time.perf_counter()
            guard(o, p, n, mu, rho, **kw)
            times.append(1e3 * (time.perf_counter() - t0))
        print(f"| {name} | {', '.join(f'{t:.1f}' for t in times)} |")


if __name__ == "__main__":
    main()
