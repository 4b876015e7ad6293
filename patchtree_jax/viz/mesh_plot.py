"""Headless pictures of triangle meshes with per-face colours (matplotlib Agg, no display needed).

``render_mesh`` draws one 3-D panel per colour array, shaded with a fixed light so that the
shape reads, and lets callers draw on top of each panel (points, arrows, friction cones)
through ``overlay(ax)`` with the panel's ``mpl_toolkits.mplot3d`` axes, in the mesh's
coordinates. ``curvature_colors`` maps a per-vertex field to symmetric, robust face colours.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import colors as mcolors  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from patchtree_jax._io import atomic_output  # noqa: E402

LIGHT_DIRECTION = np.array([0.35, -0.55, 0.76])


def shade(face_colors: np.ndarray, face_normals: np.ndarray, *, ambient: float = 0.45) -> np.ndarray:
    """Lambert-shaded RGBA ``[f, 4]``: ``rgb * (ambient + (1 - ambient) * |n . light|)``."""
    light = LIGHT_DIRECTION / np.linalg.norm(LIGHT_DIRECTION)
    intensity = ambient + (1.0 - ambient) * np.abs(face_normals @ light)
    out = np.array(face_colors, dtype=np.float64, copy=True)
    out[:, :3] *= intensity[:, None]
    return np.clip(out, 0.0, 1.0)


def symmetric_limit(values: np.ndarray, weights: np.ndarray | None = None, percentile: float = 95.0) -> float:
    """Robust symmetric colour limit: the ``percentile`` of ``|values|`` (weighted), never 0."""
    a = np.abs(np.asarray(values, dtype=np.float64))
    a = a[np.isfinite(a)]
    if a.size == 0:
        return 1.0
    if weights is None:
        limit = float(np.percentile(a, percentile))
    else:
        w = np.asarray(weights, dtype=np.float64)[np.isfinite(np.abs(values))]
        order = np.argsort(a)
        cum = np.cumsum(w[order])
        limit = float(a[order][np.searchsorted(cum, percentile / 100.0 * cum[-1])])
    return limit if limit > 0 else (float(a.max()) or 1.0)


def curvature_colors(
    faces: np.ndarray,
    vertex_values: np.ndarray,
    *,
    limit: float | None = None,
    cmap: str = "coolwarm",
    vertex_area: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """Face colours ``[f, 4]`` for a per-vertex field, on a symmetric range ``[-limit, limit]``.

    The face value is the mean of its three vertex values; ``limit`` defaults to the
    area-weighted 95th percentile of ``|values|``. Returns the colours and the limit used.
    """
    values = np.asarray(vertex_values, dtype=np.float64)
    if limit is None:
        limit = symmetric_limit(values, vertex_area)
    face_values = values[faces].mean(axis=1)
    norm = mcolors.Normalize(vmin=-limit, vmax=limit, clip=True)
    return plt.get_cmap(cmap)(norm(face_values)), float(limit)


def _takes_panel_index(callback: Callable) -> bool:
    """Whether ``callback`` accepts a second positional argument (the panel index)."""
    import inspect

    try:
        params = inspect.signature(callback).parameters.values()
    except (TypeError, ValueError):
        return False
    positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    return len(positional) >= 2 or any(p.kind == p.VAR_POSITIONAL for p in params)


def render_mesh(
    vertices: np.ndarray,
    faces: np.ndarray,
    face_colors_per_panel: Sequence[np.ndarray],
    titles: Sequence[str],
    path: str | os.PathLike[str],
    *,
    overlay: Callable | None = None,
    colorbars: Sequence[tuple[float, str] | None] | None = None,
    view: tuple[float, float] = (22.0, -60.0),
    panel_size: float = 4.2,
    dpi: int = 110,
    extra_points: np.ndarray | None = None,
) -> None:
    """Save a PNG with one shaded 3-D view of the mesh per colour array.

    Args:
        vertices: ``[n, 3]`` m; faces ``[f, 3]`` int.
        face_colors_per_panel: list of ``[f, 4]`` RGBA arrays in [0, 1], one per panel.
        titles: one title per panel.
        path: output PNG, written atomically.
        overlay: ``overlay(ax)`` (or ``overlay(ax, panel_index)``) called on every panel's 3-D
            axes after the mesh is drawn, to add points, arrows or cones in mesh coordinates.
        colorbars: per panel ``(limit, label)`` for a symmetric coolwarm colour bar, or None.
        view: (elevation, azimuth) in degrees.
        extra_points: ``[k, 3]`` points (m) the overlay draws that the view must also hold
            (arrow tips, cone rims), so nothing is cut off at the panel's edge.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if len(face_colors_per_panel) != len(titles):
        raise ValueError("one title per colour panel")
    tri = vertices[faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    centre, half = 0.5 * (lo + hi), 0.5 * float((hi - lo).max()) or 1.0
    zoom = 1.35
    if extra_points is not None and np.size(extra_points):
        # The zoomed cube shows a ball of radius ``half`` about its centre whole, not its corners.
        extra = np.reshape(np.asarray(extra_points, dtype=np.float64), (-1, 3))
        lo, hi = np.minimum(lo, extra.min(axis=0)), np.maximum(hi, extra.max(axis=0))
        centre = 0.5 * (lo + hi)
        half = max(0.5 * float((hi - lo).max()), float(np.linalg.norm(extra - centre, axis=1).max()))
        zoom = 1.6  # the ball's disc stays inside the panel from the views used here
    n_panels = len(titles)
    fig = plt.figure(figsize=(panel_size * n_panels, panel_size + 0.4), dpi=dpi)
    try:
        for k, (colors, title) in enumerate(zip(face_colors_per_panel, titles, strict=True)):
            colors = np.asarray(colors, dtype=np.float64)
            if colors.shape != (len(faces), 4):
                raise ValueError(f"panel {k}: colours must be [f, 4] = [{len(faces)}, 4], got {colors.shape}")
            width = 1.0 / n_panels
            has_bar = colorbars is not None and k < len(colorbars) and colorbars[k] is not None
            ax = fig.add_axes((k * width, 0.0, width * (0.80 if has_bar else 1.0), 0.86), projection="3d")
            collection = Poly3DCollection(
                tri, facecolors=shade(colors, normals), edgecolors="none", linewidths=0
            )
            ax.add_collection3d(collection)
            ax.set_xlim(centre[0] - half, centre[0] + half)
            ax.set_ylim(centre[1] - half, centre[1] + half)
            ax.set_zlim(centre[2] - half, centre[2] + half)
            ax.set_box_aspect((1, 1, 1), zoom=zoom)
            ax.view_init(elev=view[0], azim=view[1])
            ax.set_axis_off()
            # In figure coordinates, above the axes: the zoomed view may reach past the axes' top.
            fig.text((k + 0.5 * (0.80 if has_bar else 1.0)) * width, 0.985, title, fontsize=10,
                     ha="center", va="top")  # fmt: skip
            if has_bar:
                limit, label = colorbars[k]
                mappable = plt.cm.ScalarMappable(norm=mcolors.Normalize(-limit, limit), cmap="coolwarm")
                bar_ax = fig.add_axes((k * width + 0.80 * width, 0.2, 0.035 * width, 0.55))
                bar = fig.colorbar(mappable, cax=bar_ax)
                bar.set_label(label, fontsize=8)
                bar.ax.tick_params(labelsize=7)
            if overlay is not None:
                if _takes_panel_index(overlay):
                    overlay(ax, k)
                else:
                    overlay(ax)
        with atomic_output(path) as tmp:
            fig.savefig(tmp, dpi=dpi)
    finally:
        plt.close(fig)
