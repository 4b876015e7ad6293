"""Time the per-vertex curvature (Meyer et al. 2002, NumPy) on 10k, 40k and 160k vertices.

    python experiments/bench_curvature.py [--quick] [--repeats N] [--out FILE]

Meshes: geodesic spheres (trimesh icospheres, subdivisions 5, 6, 7 = 10 242, 40 962,
163 842 vertices) mapped onto the 5 x 4 x 3 cm ellipsoid. Timed: ``vertex_curvature``
(normals, mixed areas, K, H, principal curvatures); for comparison in the same run, libigl's
``gaussian_curvature + massmatrix(VORONOI) + cotmatrix`` (C++; the same quantities except
normals and principal curvatures) and ``ObjectMesh.from_arrays`` (adds mass properties).
Also the median relative error of K and H against the closed forms. Best of ``repeats``.
The curvature is NumPy on the CPU; the JAX backend is printed for the record only.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

from patchtree_jax.mesh import ObjectMesh, vertex_curvature

A, B, C = 0.05, 0.04, 0.03


def ellipsoid(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    return np.asarray(s.vertices) * [A, B, C], np.asarray(s.faces, dtype=np.int64)


def closed_forms(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x, y, z = v.T
    h = np.sqrt(x**2 / A**4 + y**2 / B**4 + z**2 / C**4)
    gauss = 1.0 / ((A * B * C) ** 2 * h**4)
    mean = (x * x + y * y + z * z - A * A - B * B - C * C) / (2.0 * (A * B * C) ** 2 * h**3)
    return gauss, mean


def _load() -> str:
    try:
        return f"{os.getloadavg()[0]:.1f}"
    except OSError:
        return "n/a"


def best_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="10k and 40k only, 2 repeats")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", type=Path, default=None, help="also write the table to this file")
    args = parser.parse_args(argv)
    repeats = 2 if args.quick else args.repeats
    levels = (5, 6) if args.quick else (5, 6, 7)
    try:
        import jax

        backend = jax.default_backend()
    except Exception:  # jax absent or broken: irrelevant to this NumPy benchmark
        backend = "n/a"
    try:
        import igl
    except ImportError:
        igl = None
    lines = [
        "curvature benchmark (Meyer et al. 2002, vectorised NumPy, float64, CPU)",
        f"host: {platform.node()} {platform.machine()}, {os.cpu_count()} cores,"
        f" python {platform.python_version()}, numpy {np.__version__}, jax backend {backend};"
        f" best of {repeats}; load average {_load()}",
        "",
        f"{'vertices':>9} {'faces':>9} {'ours s':>8} {'s/100k':>7} {'libigl s':>9} {'from_arrays s':>14}"
        f" {'med|dK|/K':>10} {'med|dH|/H':>10}",
    ]
    rows = []
    for level in levels:
        v, f = ellipsoid(level)
        ours = best_time(lambda v=v, f=f: vertex_curvature(v, f), repeats)
        if igl is not None:

            def ref(v=v, f=f) -> None:
                igl.gaussian_curvature(v, f)
                igl.massmatrix(v, f, igl.MASSMATRIX_TYPE_VORONOI)
                igl.cotmatrix(v, f)

            ref_t = best_time(ref, repeats)
        else:
            ref_t = float("nan")
        full = best_time(lambda v=v, f=f: ObjectMesh.from_arrays(v, f), max(1, repeats // 2))
        curv = vertex_curvature(v, f)
        gauss, mean = closed_forms(v)
        err_k = np.median(np.abs(curv.gaussian_curvature - gauss) / gauss)
        err_h = np.median(np.abs(curv.mean_curvature - mean) / np.abs(mean))
        rows.append((len(v), ours))
        lines.append(
            f"{len(v):9d} {len(f):9d} {ours:8.3f} {ours / len(v) * 1e5:7.3f} {ref_t:9.3f} {full:14.3f}"
            f" {err_k:10.2e} {err_h:10.2e}"
        )
    n = np.array([r[0] for r in rows], dtype=float)
    t = np.array([r[1] for r in rows])
    slope = np.polyfit(np.log(n), np.log(t), 1)[0]
    lines += ["", f"growth: time ~ n^{slope:.2f} (1.00 = linear); target < 1 s per 100k vertices"]
    text = "\n".join(lines)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
