"""Fig. 4(b) of the paper: patch trees of the bottle, screwdriver handle, mug and cup (and Fig. 3's pebble).

Builds each tree with the paper's thresholds and prints height and number of leaves beside the paper's,
then the same for the real meshes of ../shared/meshes (scaled to their real size). Two diagnostics
explain the gap: the leaf count when the torque "variation" δ_i is read as a standard deviation instead
of the project's max-min extent, and the δ_τ (extent reading) that would give the paper's leaf count.

    python experiments/fig4_trees.py [--quick] [--out experiments/results/fig4_trees.txt] [--png-dir DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from patchtree_jax.mesh import asset_path, load_mesh
from patchtree_jax.tree import build_tree

# name: (delta_g, delta_tau, paper height, paper leaves)
PAPER = {
    "bottle": (math.pi / 25, 0.015, 8, 329),
    "screwdriver_handle": (math.pi / 5, 0.01, 6, 172),
    "mug": (math.pi / 5, 0.01, 6, 250),
    "cup": (math.pi / 5, 0.01, 7, 157),
    "pebble": (math.pi / 10, 0.008, 4, 215),  # Fig. 3
}
# real meshes: file -> scale to real size (README of ../shared/meshes)
REAL = {
    "mug.obj": None,
    "bunny.obj": 0.15 / 1.97,
    "duck.obj": 0.10 / 1.65,
    "bottle.stl": None,
    "can.stl": None,
    "milk.stl": None,
}
SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "meshes"


def delta_tau_for_leaves(mesh, delta_g: float, target: int, lo: float = 1e-3, hi: float = 1.0) -> float:
    """Geometric bisection on delta_tau (extent reading) for the tree with ``target`` leaves (NaN when the
    normal stage alone already gives more leaves than ``target``)."""
    if build_tree(mesh, delta_g=delta_g, delta_tau=hi).n_leaves > target:
        return float("nan")
    for _ in range(14):
        mid = math.sqrt(lo * hi)
        if build_tree(mesh, delta_g=delta_g, delta_tau=mid).n_leaves > target:
            lo = mid
        else:
            hi = mid
    return math.sqrt(lo * hi)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="skip the delta_tau bisection")
    parser.add_argument("--out", default="experiments/results/fig4_trees.txt")
    parser.add_argument("--png-dir", default="experiments/results", help="where to save fig4_<name>.png")
    args = parser.parse_args()

    lines: list[str] = []

    def say(text: str = "") -> None:
        print(text, flush=True)
        lines.append(text)

    records = []
    say("Fig. 4(b): patch trees with the paper's thresholds (icosahedron; torque tau = p x n in metres)")
    header = (
        f"{'object':20s} {'n_vert':>6s} {'rho_m':>6s} {'delta_g':>8s} {'d_tau':>6s} | {'height':>6s} "
        f"{'paper':>5s} | {'leaves':>6s} {'paper':>5s} | {'mono c/cc/d/s':>13s} | {'std':>5s} | "
        f"{'d_tau@paper':>11s} | {'build_s':>7s}"
    )
    say(header)
    say("-" * len(header))
    for name, (dg, dt, paper_h, paper_t) in PAPER.items():
        mesh = load_mesh(asset_path(name))
        t0 = time.perf_counter()
        tree = build_tree(mesh, delta_g=dg, delta_tau=dt)
        seconds = time.perf_counter() - t0
        std_tree = build_tree(mesh, delta_g=dg, delta_tau=dt, torque_spread="std")
        dt_match = float("nan") if args.quick else delta_tau_for_leaves(mesh, dg, paper_t)
        normal_only = build_tree(mesh, delta_g=dg, delta_tau=1.0).n_leaves
        mono = tree.monotone_counts()
        mono_text = "/".join(str(mono[k]) for k in ("convex", "concave", "developable", "saddle"))
        say(
            f"{name:20s} {mesh.n_vertices:6d} {mesh.rho:6.3f} {dg:8.4f} {dt:6.3f} | {tree.height:6d} "
            f"{paper_h:5d} | {tree.n_leaves:6d} {paper_t:5d} | {mono_text:>13s} | {std_tree.n_leaves:5d} | "
            f"{normal_only:6d} | {dt_match:11.4f} | {seconds:7.3f}"
        )
        records.append(
            {
                "object": name,
                "n_vertices": mesh.n_vertices,
                "rho": mesh.rho,
                "delta_g": dg,
                "delta_tau": dt,
                "height": tree.height,
                "paper_height": paper_h,
                "n_leaves": tree.n_leaves,
                "paper_leaves": paper_t,
                "monotone": mono,
                "leaves_std_spread": std_tree.n_leaves,
                "height_std_spread": std_tree.height,
                "delta_tau_for_paper_leaves": dt_match,
                "leaves_normal_stage_only": normal_only,
                "build_seconds": seconds,
                "unsplittable": tree.unsplittable_counts(),
            }
        )
        if args.png_dir and name != "pebble":
            from patchtree_jax.viz.patch_plot import plot_patch_tree

            plot_patch_tree(mesh, tree, Path(args.png_dir) / f"fig4_{name}.png")
    say("columns: std = leaves when delta_i is the standard deviation along u_i;")
    say("         normal = leaves of the normal stage alone (delta_tau = 1 m);")
    say("         d_tau@paper = delta_tau (extent reading) giving the paper's leaf count")
    say("         (nan: the normal stage alone exceeds it); mono = convex/concave/developable/saddle")
    say()
    if SHARED.is_dir():
        say("Real meshes of ../shared/meshes (delta_g = pi/5, delta_tau = 0.01, scaled to real size)")
        header = f"{'mesh':12s} {'scale':>7s} {'n_vert':>6s} {'rho_m':>6s} | {'height':>6s} {'leaves':>6s} {'nodes':>6s} | {'mono c/cc/d/s':>13s} | {'std':>5s} | {'build_s':>7s}"  # noqa: E501
        say(header)
        say("-" * len(header))
        for file, scale in REAL.items():
            path = SHARED / file
            if not path.exists():
                continue
            mesh = load_mesh(path, scale=scale)
            t0 = time.perf_counter()
            tree = build_tree(mesh, delta_g=math.pi / 5, delta_tau=0.01)
            seconds = time.perf_counter() - t0
            std_tree = build_tree(mesh, delta_g=math.pi / 5, delta_tau=0.01, torque_spread="std")
            mono = tree.monotone_counts()
            mono_text = "/".join(str(mono[k]) for k in ("convex", "concave", "developable", "saddle"))
            say(
                f"{file:12s} {mesh.scale:7.4f} {mesh.n_vertices:6d} {mesh.rho:6.3f} | {tree.height:6d} "
                f"{tree.n_leaves:6d} {tree.n_nodes:6d} | {mono_text:>13s} | {std_tree.n_leaves:5d} | "
                f"{seconds:7.3f}"
            )
            records.append(
                {
                    "mesh": file,
                    "scale": mesh.scale,
                    "n_vertices": mesh.n_vertices,
                    "rho": mesh.rho,
                    "height": tree.height,
                    "n_leaves": tree.n_leaves,
                    "n_nodes": tree.n_nodes,
                    "monotone": mono,
                    "leaves_std_spread": std_tree.n_leaves,
                    "build_seconds": seconds,
                    "unsplittable": tree.unsplittable_counts(),
                }
            )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    out.with_suffix(".json").write_text(json.dumps(records, indent=1, default=float) + "\n")
    np.set_printoptions()


if __name__ == "__main__":
    main()
