"""Picture of a planned grasp: the patch-coloured mesh with contact points, normals and friction cones.

Headless (matplotlib Agg through ``viz.mesh_plot.render_mesh``). Each contact is drawn as a
dot, its outward normal as an arrow, and its Coulomb friction cone (half-angle ``atan mu``)
as generator lines and a rim circle opening along the normal, all in mesh coordinates (m).
Two panels show the grasp from opposite sides.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

CONTACT_COLORS = np.array(
    [[0.85, 0.1, 0.1], [0.1, 0.35, 0.9], [0.05, 0.65, 0.2], [0.9, 0.55, 0.0], [0.55, 0.1, 0.75]]
)


def tangent_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangents ``s, t`` ``[3]`` of a unit normal ``[3]`` (the DESIGN.md frame rule)."""
    a = np.array([0.0, 1.0, 0.0]) if abs(normal[0]) >= 0.9 else np.array([1.0, 0.0, 0.0])
    s = np.cross(normal, a)
    s /= np.linalg.norm(s)
    return s, np.cross(normal, s)


def friction_cone_lines(
    point: np.ndarray, normal: np.ndarray, mu: float, length: float, n_lines: int = 12
) -> tuple[np.ndarray, np.ndarray]:
    """Generator segments ``[n_lines, 2, 3]`` and rim polyline ``[65, 3]`` of the cone at ``point`` (m)."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    s, t = tangent_basis(n)
    half = np.arctan(mu)
    theta = 2 * np.pi * np.arange(n_lines) / n_lines
    dirs = np.cos(half) * n + np.sin(half) * (np.cos(theta)[:, None] * s + np.sin(theta)[:, None] * t)
    segs = np.stack([np.repeat(point[None], n_lines, 0), point + length * dirs], axis=1)
    phi = np.linspace(0, 2 * np.pi, 65)
    rim_dirs = np.cos(half) * n + np.sin(half) * (np.cos(phi)[:, None] * s + np.sin(phi)[:, None] * t)
    return segs, point + length * rim_dirs


def plot_grasp(
    mesh: Any,
    tree: Any,
    points: np.ndarray,
    normals: np.ndarray,
    mu: float,
    path: str | os.PathLike[str],
    *,
    title: str = "",
) -> None:
    """Save a PNG: e-patch colours (``tree`` may be None: plain grey) with the contacts drawn.

    Args:
        mesh: ObjectMesh (``vertices [n,3]`` m, ``faces [f,3]``).
        tree: its PatchTree, or None.
        points: ``[m, 3]`` contact points (m); normals: ``[m, 3]`` unit outward normals.
        mu: friction coefficient (cone half-angle ``atan mu``).
        path: PNG path (written atomically).
    """
    from patchtree_jax.viz.mesh_plot import render_mesh

    vertices = np.asarray(mesh.vertices, float)
    faces = np.asarray(mesh.faces)
    if tree is not None:
        from patchtree_jax.viz.patch_plot import patch_face_colors

        colors = patch_face_colors(tree, faces)
        colors = colors.copy()
        colors[:, :3] = 0.55 * colors[:, :3] + 0.45  # lighter, so the contacts stand out
    else:
        colors = np.tile(np.array([0.8, 0.8, 0.8, 1.0]), (faces.shape[0], 1))
    points = np.asarray(points, float).reshape(-1, 3)
    normals = np.asarray(normals, float).reshape(-1, 3)
    size = float(np.linalg.norm(vertices.max(0) - vertices.min(0)))
    length = 0.22 * size

    def overlay(ax, panel: int) -> None:
        if panel == 1:
            ax.view_init(elev=-22.0, azim=120.0)
        for i, (p, n) in enumerate(zip(points, normals, strict=True)):
            c = CONTACT_COLORS[i % len(CONTACT_COLORS)]
            ax.scatter(*p, color=c, s=36, depthshade=False, zorder=10)
            ax.quiver(*p, *(n * length * 1.3), color=c, linewidth=1.6, arrow_length_ratio=0.18)
            segs, rim = friction_cone_lines(p, n, mu, length)
            for seg in segs:
                ax.plot(*seg.T, color=c, linewidth=0.6, alpha=0.8)
            ax.plot(*rim.T, color=c, linewidth=0.9, alpha=0.9)

    drawn = [points + 1.3 * length * normals]
    for p, n in zip(points, normals, strict=True):
        segs, rim = friction_cone_lines(p, n, mu, length)
        drawn += [segs[:, 1], rim]
    label = title or f"{points.shape[0]} contacts, friction cones mu={mu:g}"
    render_mesh(
        vertices,
        faces,
        [colors, colors],
        [label, "opposite side"],
        path,
        overlay=overlay,
        view=(22.0, -60.0),
        extra_points=np.concatenate(drawn) if points.size else None,
    )
