"""Noisy fine spheres with and without the feature-scale averaging of normals and curvature.

Prints, per sphere and feature scale: one-ring steps, mean normal error against the radial direction,
the share of vertices in the convex class, and the leaves at (delta_G = pi/5, delta_tau = 5 rho).

    python experiments/feature_scale.py [--radius 0.035] [--noise 1e-4] [--subdivisions 6 7]
"""

from __future__ import annotations

import argparse
import math
import re
import tempfile
from pathlib import Path

import numpy as np
import trimesh

from patchtree_jax import build_tree, load_mesh
from patchtree_jax.mesh.smoothing import mean_edge_length
from patchtree_jax.tree.monotone import CONVEX, curvature_class


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--radius", type=float, default=0.035, help="m")
    parser.add_argument("--noise", type=float, default=1e-4, help="m, std of the radial noise")
    parser.add_argument("--subdivisions", type=int, nargs="+", default=[6, 7])
    parser.add_argument("--scales", type=float, nargs="+", default=[0.0, 1e-3, 2e-3], help="m; 0: off")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    header = ("vertices", "mean edge mm", "noise mm", "feature scale mm", "steps", "normal error deg")
    print("| " + " | ".join((*header, "convex", "leaves")) + " |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        for sub in args.subdivisions:
            sphere = trimesh.creation.icosphere(sub, radius=args.radius)
            sphere.vertices *= (1.0 + args.noise / args.radius * rng.standard_normal(len(sphere.vertices)))[
                :, None
            ]
            path = Path(tmp) / f"sphere_{sub}.ply"
            sphere.export(path)
            for scale in args.scales:
                mesh = load_mesh(path, feature_scale=scale or None)
                edge = mean_edge_length(mesh.vertices, mesh.faces)
                radial = mesh.vertices / np.linalg.norm(mesh.vertices, axis=1, keepdims=True)
                cos = np.clip(np.einsum("ij,ij->i", mesh.vertex_normals, radial), -1.0, 1.0)
                convex = curvature_class(mesh.gaussian_curvature, mesh.mean_curvature, mesh.rho) == CONVEX
                tree = build_tree(mesh, delta_g=math.pi / 5, delta_tau=5.0 * mesh.rho)
                note = next((r for r in mesh.repairs if "averaged" in r), "")
                steps = int(re.search(r"\((\d+) one-ring", note).group(1)) if note else 0
                print(
                    f"| {mesh.n_vertices:,} | {edge * 1e3:.2f} | {args.noise * 1e3:.2f} | {scale * 1e3:g} "
                    f"| {steps} | {np.degrees(np.arccos(cos)).mean():.2f} | {convex.mean():.0%} "
                    f"| {tree.n_leaves:,} |"
                )


if __name__ == "__main__":
    main()
