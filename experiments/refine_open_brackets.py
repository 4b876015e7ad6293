"""The G* brackets the quality kernel leaves open on odd meshes, closed by ``grasp.refine.refine_bracket``.

Plans every mesh of ``odd_meshes.py`` (``plan(hand="none")``, 3 fingers), evaluates its G* again with the
planner's quality kernel alone (``grasp_quality``, the float64 redo on), and for each bracket the kernel
leaves open runs ``refine_bracket`` with 1, 8 and 16 support queries a round: seconds, points at the
end, the refined bracket, and whether it lies inside the float64 Qhull bracket of the inscribed and
circumscribed ``--k``-edge pyramids.

    python experiments/refine_open_brackets.py [--k 32] [--queries 1,8,16] [--out FILE]
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from odd_meshes import REFUSED, finish, qhull_bracket, write_meshes  # noqa: E402

from patchtree_jax import plan  # noqa: E402
from patchtree_jax.grasp import grasp_quality, refine_bracket  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--k", type=int, default=32, help="edges of the Qhull reference pyramids (default 32)")
    ap.add_argument("--queries", default="1,8,16", help="support queries a round, comma-separated")
    ap.add_argument("--out", default=None, help="also write the table to this file")
    args = ap.parse_args(argv)
    logging.getLogger("patchtree_jax").setLevel(logging.ERROR)
    queries = [int(q) for q in args.queries.split(",")]
    lines: list[str] = []

    def emit(text: str) -> None:
        print(text, flush=True)
        lines.append(text)

    emit(f"# plan(hand='none'), 3 fingers; kernel jax with the float64 redo; Qhull reference k = {args.k}")
    emit(f"{'object':<32} {'kernel lower':>12} {'upper':>9} {'queries':>7} {'refined lower':>13} "
         f"{'upper':>9} {'conv':>5} {'points':>6} {'s':>6} {'in Qhull':>8}")  # fmt: skip
    failures = 0
    with tempfile.TemporaryDirectory() as tmp:
        for name, path in write_meshes(Path(tmp)).items():
            if name in REFUSED:
                continue
            res = plan(path, hand="none")
            if not res.found:
                continue
            p = np.asarray(res.contact_point, np.float64)[None]
            n = np.asarray(res.contact_normal, np.float64)[None]
            info = grasp_quality(p, n, mu=res.mu, rho=res.rho, redo_overflow=True, return_info=True)
            if bool(info.converged[0]):
                continue
            q_in, q_out = qhull_bracket(p[0], n[0], res.mu, res.rho, args.k)
            for q in queries:
                t0 = time.perf_counter()
                out = refine_bracket(p, n, mu=res.mu, rho=res.rho, queries=q,
                                     lower=info.lower, upper=info.upper)  # fmt: skip
                seconds = time.perf_counter() - t0
                inside = out.lower[0] <= q_out * (1 + 1e-9) and out.upper[0] >= q_in * (1 - 1e-9)
                failures += not inside
                emit(f"{name:<32} {float(info.lower[0]):>12.6f} {float(info.upper[0]):>9.6f} {q:>7} "
                     f"{out.lower[0]:>13.6f} {out.upper[0]:>9.6f} {bool(out.converged[0])!s:>5} "
                     f"{int(out.n_points[0]):>6} {seconds:>6.2f} {'yes' if inside else 'NO':>8}")  # fmt: skip
    emit(f"# {failures} failure(s)")
    return finish(lines, failures, args.out)


if __name__ == "__main__":
    sys.exit(main())
