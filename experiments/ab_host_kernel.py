"""The host build of two versions of ``epa_kernel.cu``, timed alternately on the same grasps.

Both sources are compiled with the package's flags (``native._host_library``) and run through
``native.evaluate_native`` on bench_quality's grasps; the table gives the kernel's own seconds
(``timings["kernel_s"]``, the float32 pass without the float64 redo) per run, best and median over
``--repeats`` alternating rounds, and the ratio of the bests.  On a shared VM, alternating rounds in the
same minutes is what makes the two comparable.

    python experiments/ab_host_kernel.py --old /tmp/base/patchtree_jax/grasp/epa_kernel.cu
        [--batch 100000] [--repeats 5] [--configs 3:exact,3:8,5:exact]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_quality import MU, RHO, make_grasps  # noqa: E402

from patchtree_jax.grasp import native  # noqa: E402


def kernel_seconds(source: Path, points, normals, cone) -> float:
    """The float32 kernel pass's seconds with the host build of ``source``."""
    native.SOURCE = source
    native._host_library.cache_clear()
    timings: dict = {}
    b = len(points)
    native.evaluate_native(
        points, normals, np.full(b, MU), np.full(b, RHO), cone=cone, tol=1e-4, max_iter=64,
        sign_only=False, backend="c", dtype=np.dtype(np.float32), timings=timings,
    )  # fmt: skip
    return timings["kernel_s"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", type=Path, required=True, help="the other epa_kernel.cu")
    parser.add_argument("--batch", type=int, default=100_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--configs", default="3:exact,3:8,5:exact", help="m:cone, comma-separated")
    args = parser.parse_args()
    new = native.SOURCE
    print(f"# {args.batch} grasps a run, float32, host build; old = {args.old}, new = {new}")
    print(f"{'m':>2} {'cone':>5} {'old best s':>10} {'old median':>10} {'new best s':>10} {'new median':>10} "
          f"{'new/old speed':>13}")  # fmt: skip
    for config in args.configs.split(","):
        m_text, cone_text = config.split(":")
        cone = cone_text if cone_text == "exact" else int(cone_text)
        points, normals = make_grasps(np.random.default_rng(0), args.batch, int(m_text))
        for source in (args.old, new):  # compile and warm both
            kernel_seconds(source, points, normals, cone)
        times: dict[str, list[float]] = {"old": [], "new": []}
        for _ in range(args.repeats):
            times["old"].append(kernel_seconds(args.old, points, normals, cone))
            times["new"].append(kernel_seconds(new, points, normals, cone))
        old, cur = np.array(times["old"]), np.array(times["new"])
        print(f"{m_text:>2} {cone_text:>5} {old.min():10.4f} {np.median(old):10.4f} {cur.min():10.4f} "
              f"{np.median(cur):10.4f} {old.min() / cur.min():13.3f}")  # fmt: skip
    native.SOURCE = new


if __name__ == "__main__":
    main()
