"""``patchtree tree MESH``: build the patch tree (paper Sections II–IV) and report its shape."""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

from patchtree_jax.cli import add_crease_flag, add_surface_flags, refine_option
from patchtree_jax.commands.arg_types import (
    fraction,
    negative_expr,
    nonnegative_float,
    positive_expr,
    positive_int,
)
from patchtree_jax.errors import ParameterError
from patchtree_jax.sphere.solids import SOLIDS


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "tree",
        help="build the patch tree: monotone patches, Gauss-map and torque-PCA subdivision",
        description=(
            "Decompose the mesh into monotone patches (sign of K and H), subdivide each with a Platonic "
            "solid on the Gauss sphere until its total curvature is below --delta-g, then by torque PCA "
            "until the torque variation is below --delta-tau (paper Sections II-IV). Reports the tree's "
            "height, leaves (e-patches), nodes and monotone patch types."
        ),
    )
    parser.add_argument("mesh", help="mesh file, or a bundled object name (pebble, mug, ...)")
    parser.add_argument(
        "--delta-g",
        type=positive_expr,
        default=math.pi / 5,
        help="threshold on a patch's total Gaussian curvature, sr (default pi/5; 'pi/25' works)",
    )
    parser.add_argument(
        "--delta-tau",
        type=positive_expr,
        default=0.01,
        help="threshold on a patch's torque variation, m (default 0.01)",
    )
    parser.add_argument(
        "--solid",
        default="icosahedron",
        choices=SOLIDS,
        help="tetrahedron, octahedron or icosahedron (default)",
    )
    parser.add_argument(
        "--kappa-max",
        type=negative_expr,
        default=None,
        help="fingertip's largest principal curvature, 1/m, negative (-1/r): excludes "
        "points with a principal curvature above -kappa_max (footnote 3)",
    )
    add_crease_flag(parser, planner=False)
    parser.add_argument(
        "--gauss-frame",
        default="principal",
        choices=["principal", "file"],
        help="lay the solid along the object's principal axes (default: the tree turns with the object) "
        "or the file's axes",
    )
    parser.add_argument("--scale", type=float, default=None, help="factor applied to the file's coordinates")
    add_surface_flags(parser)
    parser.add_argument(
        "--zero-band",
        type=nonnegative_float,
        default=0.05,
        help="K is zero where |K| <= band*(H^2 + 1/rho^2) (default 0.05)",
    )
    parser.add_argument(
        "--min-patch-area",
        type=fraction,
        default=0.002,
        help="monotone patches below this fraction of the area merge into a neighbour",
    )
    parser.add_argument(
        "--min-region-vertices",
        type=positive_int,
        default=3,
        help="detached split fragments with fewer vertices merge into a sibling (1: never)",
    )
    parser.add_argument(
        "--torque-spread",
        default="extent",
        choices=["extent", "std"],
        help="delta_i as max-min extent (default) or standard deviation along u_i",
    )
    parser.add_argument("--png", default=None, help="save a picture: e-patches and monotone types")
    parser.add_argument("--glb", default=None, help="save the mesh coloured by e-patch as binary glTF")
    parser.add_argument("--save", default=None, help="save the tree arrays to this .npz")
    return parser


def run(args: argparse.Namespace) -> dict[str, Any]:
    from patchtree_jax._io import check_output_path, staged_outputs
    from patchtree_jax.commands.inspect import resolve_mesh_argument
    from patchtree_jax.mesh import load_mesh
    from patchtree_jax.tree import build_tree

    check_output_path(args.png, ".png")
    check_output_path(args.glb, ".glb")
    check_output_path(args.save, ".npz")
    if args.scale is not None and not (math.isfinite(args.scale) and args.scale > 0):
        raise ParameterError(f"--scale must be positive, got {args.scale}")
    path = resolve_mesh_argument(args.mesh)
    t0 = time.perf_counter()
    mesh = load_mesh(path, scale=args.scale, refine=refine_option(args), feature_scale=args.feature_scale)
    t1 = time.perf_counter()
    tree = build_tree(
        mesh,
        delta_g=args.delta_g,
        delta_tau=args.delta_tau,
        solid=args.solid,
        kappa_max=args.kappa_max,
        exclude_creases=args.exclude_creases,
        gauss_frame=args.gauss_frame,
        zero_band=args.zero_band,
        min_patch_area=args.min_patch_area,
        min_region_vertices=args.min_region_vertices,
        torque_spread=args.torque_spread,
    )
    t2 = time.perf_counter()
    summary = tree.summary()
    result: dict[str, Any] = {
        "mesh": path,
        "n_vertices": mesh.n_vertices,
        "n_faces": mesh.n_faces,
        "scale": mesh.scale,
        "rho": mesh.rho,
        "height": tree.height,
        "n_leaves": tree.n_leaves,
        "n_nodes": tree.n_nodes,
        "monotone": tree.monotone_counts(),
        "build_seconds": t2 - t1,
        "load_seconds": t1 - t0,
        "n_excluded": summary["n_excluded"],
        "leaf_vertices": summary["leaf_vertices"],
        "leaves_by_stage": summary["leaves_by_stage"],
        "unsplittable_leaves": summary["unsplittable_leaves"],
        "params": tree.params,
    }
    with staged_outputs() as stage:  # all of --save, --png and --glb, or none
        if args.save:
            tree.save(stage.path(args.save))
            result["save"] = args.save
        if args.png:
            from patchtree_jax.viz.patch_plot import plot_patch_tree

            plot_patch_tree(mesh, tree, stage.path(args.png))
            result["png"] = args.png
        if args.glb:
            from patchtree_jax.viz.patch_plot import export_glb

            export_glb(mesh, tree, stage.path(args.glb))
            result["glb"] = args.glb
    return result
