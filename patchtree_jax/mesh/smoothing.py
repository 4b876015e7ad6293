"""Normals and curvature at the fingertip's scale: averaging over a surface neighbourhood.

Discrete normals and curvature are measured at the scale of one mesh edge. On a fine scan that scale
is below the scanner's noise: a sphere of radius 35 mm with 164k vertices (edges of 0.36 mm) and
0.1 mm of radial noise has vertex normals 12 deg off on average, and more saddle vertices than
convex ones. Its monotone decomposition then sees one saddle patch, and the Gauss-map split cuts
the surface into tens of thousands of fragments (30,251 leaves at delta_G = pi/5, against 38 without
the noise). A fingertip, millimetres across, feels the surface averaged over its contact, not the
noise.

``smooth_vertex_fields`` averages per-vertex fields over the one-ring, weighted by the mixed
Voronoi areas, ``steps`` times: a diffusion whose reach grows as about ``sqrt(steps)`` mean edge
lengths. ``smoothing_steps`` picks the number of steps that reaches a given radius: none on a mesh
whose mean edge is at least that long, so meshes at the usual resolution are untouched.

The averaged Gaussian curvature is an area average of angle defects, which is the total curvature of
the neighbourhood over its area (Gauss-Bonnet): noise of the vertex positions cancels inside it. The
mean curvature is averaged the same way, and the principal curvatures follow from both. Normals are
averaged and normalised.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def mean_edge_length(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Mean length (m) of the faces' edges, shared edges counted once per face: ``[n, 3]``, ``[f, 3]``."""
    p = vertices[faces]
    return float(np.linalg.norm(p - np.roll(p, 1, axis=1), axis=2).mean())


def smoothing_steps(mean_edge_m: float, radius_m: float) -> int:
    """One-ring averaging steps that spread a field over ``radius_m``: ``floor((radius / edge)^2)``."""
    if not (radius_m > 0 and mean_edge_m > 0):
        return 0
    return int(np.floor((radius_m / mean_edge_m) ** 2))


def smooth_vertex_fields(
    faces: np.ndarray, vertex_area: np.ndarray, fields: list[np.ndarray], steps: int
) -> list[np.ndarray]:
    """Area-weighted one-ring averages of per-vertex fields, applied ``steps`` times.

    Args:
        faces: ``[f, 3]`` int vertex indices.
        vertex_area: ``[n]`` m², the weights (mixed Voronoi areas).
        fields: arrays ``[n]`` or ``[n, k]``.
        steps: number of averaging steps (0 returns the fields unchanged).

    Returns:
        The averaged fields, same shapes. Each step maps ``x_i`` to
        ``sum_{j in ring(i) + i} A_j x_j / sum_{j in ring(i) + i} A_j``.
    """
    n = len(vertex_area)
    if steps <= 0:
        return [np.asarray(x, dtype=np.float64) for x in fields]
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    ring = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    ring = ((ring + ring.T) > 0).astype(np.float64) + sp.identity(n, format="csr")
    weights = np.maximum(np.asarray(vertex_area, dtype=np.float64), 0.0)
    weighted = (ring @ sp.diags(weights)).tocsr()
    total = np.asarray(weighted.sum(axis=1)).ravel()
    average = sp.diags(np.where(total > 0, 1.0 / np.where(total > 0, total, 1.0), 0.0)) @ weighted
    columns = [np.asarray(x, dtype=np.float64).reshape(n, -1) for x in fields]
    stacked = np.concatenate(columns, axis=1)  # [n, k total]: one sparse product per step for all fields
    for _ in range(steps):
        stacked = average @ stacked
    parts = np.split(stacked, np.cumsum([c.shape[1] for c in columns])[:-1], axis=1)
    return [p.reshape(np.shape(x)) for p, x in zip(parts, fields, strict=True)]
