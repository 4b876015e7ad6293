"""``patchtree inspect MESH``: load and repair a mesh, report its geometry, mass properties and curvature."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from patchtree_jax.cli import add_surface_flags, refine_option
from patchtree_jax.errors import MeshError


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "inspect",
        help="load, repair and measure a mesh: size, mass properties, rho, curvature summary",
        description=(
            "Load a mesh (any format trimesh reads, or a bundled object name such as 'mug'), repair it, "
            "and report vertices, faces, watertightness, Euler number, bodies, extents (m), mass (kg), "
            "centre of mass, rho (m), the repairs made and a summary of the discrete curvature "
            "(Meyer et al. 2002; mean curvature negative where convex)."
        ),
    )
    parser.add_argument("mesh", help="mesh file, or a bundled object name (pebble, mug, ...)")
    parser.add_argument("--scale", type=float, default=None, help="factor applied to the file's coordinates")
    parser.add_argument("--no-repair", action="store_true", help="take the file's triangles as they are")
    add_surface_flags(parser)
    parser.add_argument("--density", type=float, default=1000.0, help="kg/m^3 (default 1000)")
    parser.add_argument("--png", default=None, help="save a picture coloured by K and H")
    return parser


def resolve_mesh_argument(name: str) -> str:
    """A path as given, or the bundled asset of that name when no such file exists (the planner's rule,
    with its message for neither)."""
    from patchtree_jax.search.planner import resolve_mesh_path

    return str(resolve_mesh_path(name))


def _stats(values: np.ndarray) -> dict[str, float]:
    q = np.percentile(values, [0, 5, 50, 95, 100])
    return {"min": q[0], "p5": q[1], "median": q[2], "p95": q[3], "max": q[4]}


def curvature_summary(mesh: Any) -> dict[str, Any]:
    """K and H statistics, sign fractions (by area) and Gauss–Bonnet check of an ObjectMesh."""
    gauss = mesh.gaussian_curvature
    mean = mesh.mean_curvature
    area = mesh.vertex_area
    total = float(area.sum())
    # "zero" relative to the curvature of a sphere with the same area
    k_scale = 4.0 * np.pi / total
    zero = np.abs(gauss) <= 1e-2 * k_scale
    interior = ~mesh.boundary_vertex if mesh.boundary_vertex is not None else np.ones(len(gauss), bool)
    defect = float((gauss * area)[interior].sum())
    return {
        "convention": "Meyer et al. 2002; outward normals; H < 0 and kappa1,kappa2 <= 0 where convex",
        "gaussian_1_per_m2": _stats(gauss),
        "mean_1_per_m": _stats(mean),
        "area_fraction_K_positive": float(area[(gauss > 0) & ~zero].sum() / total),
        "area_fraction_K_negative": float(area[(gauss < 0) & ~zero].sum() / total),
        "area_fraction_K_zero": float(area[zero].sum() / total),
        "area_fraction_H_negative": float(area[mean < 0].sum() / total),
        "zero_tolerance_1_per_m2": 1e-2 * k_scale,
        "total_angle_defect_over_2pi": defect / (2.0 * np.pi),
        "boundary_vertices": int(np.count_nonzero(~interior)),
        # sharp edges and corners (normals spread over 25 deg around the vertex): no contacts there
        "crease_vertices": int(np.count_nonzero(mesh.crease_vertex)) if mesh.crease_vertex is not None else 0,
    }


def run(args: argparse.Namespace) -> dict[str, Any]:
    from patchtree_jax._io import check_output_path
    from patchtree_jax.mesh import load_mesh
    from patchtree_jax.mesh.repair import face_components

    check_output_path(args.png, ".png")

    if args.density is not None and not args.density > 0:
        raise MeshError(f"--density must be positive, got {args.density}")
    path = resolve_mesh_argument(args.mesh)
    mesh = load_mesh(
        path,
        scale=args.scale,
        repair=not args.no_repair,
        density=args.density,
        refine=refine_option(args),
        feature_scale=args.feature_scale,
    )
    bodies = int(face_components(mesh.faces, mesh.n_vertices).max()) + 1
    result: dict[str, Any] = {
        "mesh": path,
        "n_vertices": mesh.n_vertices,
        "n_faces": mesh.n_faces,
        "watertight": mesh.is_watertight,
        "euler": mesh.euler,
        "bodies": bodies,
        "extents": np.ptp(mesh.vertices, axis=0),
        "scale": mesh.scale,
        "mass": mesh.mass,
        "com": mesh.com,
        "inertia": mesh.inertia,
        "rho": mesh.rho,
        "surface_area": float(mesh.vertex_area.sum()),
        "repairs": list(mesh.repairs),
        "curvature": curvature_summary(mesh),
    }
    if args.png:
        from patchtree_jax.viz.mesh_plot import curvature_colors, render_mesh

        area = mesh.vertex_area
        k_colors, k_limit = curvature_colors(mesh.faces, mesh.gaussian_curvature, vertex_area=area)
        h_colors, h_limit = curvature_colors(mesh.faces, mesh.mean_curvature, vertex_area=area)
        render_mesh(
            mesh.vertices,
            mesh.faces,
            [k_colors, h_colors],
            ["Gaussian curvature K", "mean curvature H (< 0 convex)"],
            args.png,
            colorbars=[(k_limit, "K [1/m²]"), (h_limit, "H [1/m]")],
        )
        result["png"] = args.png
    return result
