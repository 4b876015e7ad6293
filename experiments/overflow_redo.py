"""The overflow redo of the quality kernels (``grasp_quality(redo_overflow=True)``): how many grasps
need it, how many it closes, and what it costs.

    python experiments/overflow_redo.py [--batch 20000] [--repeats 3] [--objects potato,mouse,...]
        [--out experiments/results/s14_overflow_redo.txt]

1. bench_quality's random grasps (m = 3, 4, 5, exact cones, the fused C++ kernel, float32): the share
   of force-closure grasps converged without and with the redo, and the seconds of each (best of
   ``--repeats``; the same grasps).
2. The planner's best grasps G* (three fingers, no hand; each object as stored and turned by one random
   rotation): the bracket of G*'s contacts without the redo (as the planner had it before the fourteenth
   session) and with it.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_quality import make_grasps  # noqa: E402

from patchtree_jax.grasp import grasp_quality  # noqa: E402
from patchtree_jax.mesh import asset_path, load_mesh  # noqa: E402
from patchtree_jax.search import plan  # noqa: E402


def best_seconds(fn, repeats: int):
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def random_grasps(batch: int, repeats: int) -> list[str]:
    lines = [
        "| m | force closure | converged without / with | seconds without / with | cost |",
        "|---:|---:|---:|---:|---:|",
    ]
    for m in (3, 4, 5):
        p, n = make_grasps(np.random.default_rng(0), batch, m)
        grasp_quality(p[:64], n[:64], backend="c", redo_overflow=True)  # builds compiled
        runs = {}
        for redo in (False, True):

            def run(p=p, n=n, redo=redo):
                return grasp_quality(p, n, mu=0.5, rho=1.0, return_info=True, backend="c", redo_overflow=redo)

            runs[redo] = best_seconds(run, repeats)
        fc = runs[False][1].force_closure | runs[True][1].force_closure
        conv = [runs[r][1].converged[fc].mean() for r in (False, True)]
        secs = [runs[r][0] for r in (False, True)]
        lines.append(
            f"| {m} | {int(fc.sum())} | {100 * conv[0]:.2f} % / {100 * conv[1]:.2f} % | "
            f"{secs[0]:.3f} / {secs[1]:.3f} | +{100 * (secs[1] / secs[0] - 1):.0f} % |"
        )
        print(lines[-1], flush=True)
    return lines


def planner_grasps(objects: list[str]) -> list[str]:
    folder = Path(tempfile.mkdtemp())
    lines = [
        "| object | pose | G* | bracket without the redo | converged | with the redo | converged |",
        "|---|---:|---:|---|---|---|---|",
    ]
    for name in objects:
        for pose in (0, 1):
            mesh = trimesh.load(asset_path(name), force="mesh")
            if pose:
                motion = np.eye(4)
                motion[:3, :3] = Rotation.random(random_state=pose).as_matrix()
                mesh.apply_transform(motion)
            path = folder / f"{name}_{pose}.ply"
            mesh.export(path)
            res = plan(load_mesh(path), fingers=3, hand="none")
            p, n = res.contact_point[None], res.contact_normal[None]
            info = [
                grasp_quality(p, n, mu=res.mu, rho=res.rho, return_info=True, redo_overflow=redo)
                for redo in (False, True)
            ]
            cells = [
                f"[{i.lower[0]:.5f}, {i.upper[0]:.5f}] | {'yes' if i.converged[0] else 'no'}" for i in info
            ]
            lines.append(f"| {name} | {pose} | {res.quality_gstar:.5f} | {cells[0]} | {cells[1]} |")
            print(lines[-1], flush=True)
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--objects", default="potato,mouse,pebble,mug,cup,bottle")
    parser.add_argument("--out", default=None, help="also write the tables to this file")
    args = parser.parse_args()
    lines = random_grasps(args.batch, args.repeats) + [""] + planner_grasps(args.objects.split(","))
    text = "\n".join(lines)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
