"""Discrete differential geometry of triangle meshes (Meyer, Desbrun, Schröder, Barr 2002).

Every quantity is per vertex and computed with vectorised NumPy (no Python loop over
vertices or faces):

* mixed Voronoi area ``A_mixed`` (Meyer et al., Fig. 4): the Voronoi area of the vertex in
  each non-obtuse triangle, ``area/2`` at an obtuse corner, ``area/4`` at the other two
  corners of an obtuse triangle;
* Gaussian curvature ``K = (2 pi - sum of corner angles) / A_mixed`` (angle defect, eq. 9);
* the mean-curvature normal from the cotangent Laplace–Beltrami operator (eq. 8),
  ``Delta x_i = 1/(2 A_mixed) sum_j (cot alpha_ij + cot beta_ij) (x_j - x_i)``;
* mean curvature ``H = (Delta x_i . n_i) / 2``.

Sign convention (the paper's, kappa1, kappa2 <= 0 on a convex surface): with outward unit
normals ``n``, the Laplace–Beltrami of the position is ``2 H n``, so a sphere of radius ``r``
has ``H = -1/r`` and ``K = 1/r^2``; principal curvatures are
``kappa1,2 = H -/+ sqrt(max(H^2 - K, 0))`` with ``kappa1 <= kappa2``.

Boundary vertices (on an edge used by one face) have no discrete curvature in Meyer's
scheme (their angle defect measures the boundary's turning, not the surface); their K and
H are filled with the area-weighted mean over the interior vertices of their one-ring
(propagated inward-out for boundary vertices without interior neighbours, 0 on a surface
without interior vertices) and they are flagged in ``boundary_vertex``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

_TINY = 1e-300


class VertexCurvature(NamedTuple):
    """Per-vertex differential geometry of a triangle mesh (n vertices).

    Attributes:
        vertex_normals: ``[n, 3]`` unit normals, angle-weighted mean of the face normals
            (faces counter-clockwise seen from outside give outward normals).
        gaussian_curvature: ``[n]`` 1/m², angle defect over mixed Voronoi area.
        mean_curvature: ``[n]`` 1/m, ``(Delta x . n) / 2``, negative where convex.
        principal_curvatures: ``[n, 2]`` 1/m, ``kappa1 <= kappa2``.
        vertex_area: ``[n]`` m², mixed Voronoi area (sums to the surface area).
        angle_defect: ``[n]`` rad, ``2 pi - sum of corner angles`` (boundary vertices too).
        boundary_vertex: ``[n]`` bool, vertex on an edge used by exactly one face.
    """

    vertex_normals: np.ndarray
    gaussian_curvature: np.ndarray
    mean_curvature: np.ndarray
    principal_curvatures: np.ndarray
    vertex_area: np.ndarray
    angle_defect: np.ndarray
    boundary_vertex: np.ndarray


class CornerGeometry(NamedTuple):
    """Per-face quantities (f faces; corner ``k`` of face ``i`` is at vertex ``faces[i, k]``).

    Attributes:
        angles: ``[f, 3]`` rad.
        cot: ``[f, 3]`` cotangents of the corner angles (0 on degenerate faces).
        area: ``[f]`` m².
        opposite_sq: ``[f, 3]`` m², squared length of the side opposite each corner.
        face_normal: ``[f, 3]`` unit face normals (right-hand rule; 0 on degenerate faces).
    """

    angles: np.ndarray
    cot: np.ndarray
    area: np.ndarray
    opposite_sq: np.ndarray
    face_normal: np.ndarray


def corner_geometry(vertices: np.ndarray, faces: np.ndarray) -> CornerGeometry:
    """Corner angles and cotangents, face areas, opposite side lengths and face normals.

    Args:
        vertices: ``[n, 3]`` positions (m).
        faces: ``[f, 3]`` vertex indices.
    """
    p0, p1, p2 = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    e0, e1, e2 = p2 - p1, p0 - p2, p1 - p0  # side e_k is opposite corner k
    dot = np.einsum
    opposite_sq = np.stack([dot("ij,ij->i", e0, e0), dot("ij,ij->i", e1, e1), dot("ij,ij->i", e2, e2)], 1)
    # corner 0 spans e2 and -e1, corner 1 spans e0 and -e2, corner 2 spans e1 and -e0
    dots = -np.stack([dot("ij,ij->i", e2, e1), dot("ij,ij->i", e0, e2), dot("ij,ij->i", e1, e0)], 1)
    cross = np.cross(e2, -e1)
    double_area = np.sqrt(dot("ij,ij->i", cross, cross))  # [f]
    angles = np.arctan2(np.broadcast_to(double_area[:, None], dots.shape), dots)
    ok = double_area > _TINY
    safe = np.where(ok, double_area, 1.0)
    cot = np.where(ok[:, None], dots / safe[:, None], 0.0)
    normal = np.where(ok[:, None], cross / safe[:, None], 0.0)
    return CornerGeometry(angles, cot, 0.5 * double_area, opposite_sq, normal)


def mixed_voronoi_area(faces: np.ndarray, geometry: CornerGeometry, n_vertices: int) -> np.ndarray:
    """Mixed Voronoi area of every vertex (Meyer et al. 2002, Fig. 4).

    Args:
        faces: ``[f, 3]``; geometry: from :func:`corner_geometry`; n_vertices: n.

    Returns:
        ``[n]`` m²; sums to the surface area.
    """
    sq, cot, angles, area = geometry.opposite_sq, geometry.cot, geometry.angles, geometry.area
    # Voronoi part at corner k: 1/8 (|e_{k,k+1}|^2 cot(k+2) + |e_{k,k+2}|^2 cot(k+1));
    # side (k, k+1) is opposite corner k+2, side (k, k+2) opposite corner k+1
    w = sq * cot
    voronoi = (w[:, [2, 0, 1]] + w[:, [1, 2, 0]]) / 8.0
    obtuse_corner = angles > 0.5 * np.pi
    obtuse_face = obtuse_corner.any(axis=1)
    corner_area = np.where(
        obtuse_face[:, None],
        np.where(obtuse_corner, 0.5, 0.25) * area[:, None],
        voronoi,
    )
    return np.bincount(faces.ravel(), weights=corner_area.ravel(), minlength=n_vertices)


def boundary_vertices(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """``[n]`` bool: vertex lies on an edge used by exactly one face."""
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    key = edges[:, 0].astype(np.int64) * n_vertices + edges[:, 1]
    unique, counts = np.unique(key, return_counts=True)
    once = unique[counts == 1]
    flag = np.zeros(n_vertices, dtype=bool)
    flag[once // n_vertices] = True
    flag[once % n_vertices] = True
    return flag


def vertex_normals(
    vertices: np.ndarray, faces: np.ndarray, geometry: CornerGeometry | None = None
) -> np.ndarray:
    """``[n, 3]`` unit vertex normals: face normals weighted by the corner angle at the vertex.

    A vertex in no face gets the direction from the vertex centroid (or +z).
    """
    if geometry is None:
        geometry = corner_geometry(vertices, faces)
    n = len(vertices)
    flat = faces.ravel()
    w = geometry.angles
    fn = geometry.face_normal
    normals = np.stack(
        [np.bincount(flat, weights=(w * fn[:, c : c + 1]).ravel(), minlength=n) for c in range(3)], axis=1
    )
    length = np.linalg.norm(normals, axis=1)
    bad = length < 1e-12
    if bad.any():
        radial = vertices[bad] - vertices.mean(axis=0)
        radial_len = np.linalg.norm(radial, axis=1, keepdims=True)
        fallback = np.where(radial_len > 0, radial / np.maximum(radial_len, _TINY), np.array([0.0, 0.0, 1.0]))
        normals[bad] = fallback
        length[bad] = 1.0
    return normals / length[:, None]


def laplacian_of_positions(vertices: np.ndarray, faces: np.ndarray, cot: np.ndarray) -> np.ndarray:
    """``[n, 3]`` product ``L x`` with the cotangent stiffness ``L`` (:func:`cotangent_laplacian`), unformed.

    ``(L x)_i = 1/2 sum_j (cot alpha_ij + cot beta_ij) (x_j - x_i)``: every corner's cotangent
    weights the side opposite it, in both directions.
    """
    n = len(vertices)
    i = faces[:, [1, 2, 0]].ravel()  # side opposite corner k: (k+1, k+2)
    j = faces[:, [2, 0, 1]].ravel()
    w = 0.5 * cot.ravel()
    d = (vertices[j] - vertices[i]) * w[:, None]  # contribution to i; -d goes to j
    idx = np.concatenate([i, j])
    return np.stack(
        [np.bincount(idx, weights=np.concatenate([d[:, c], -d[:, c]]), minlength=n) for c in range(3)], axis=1
    )


def cotangent_laplacian(faces: np.ndarray, cot: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """Cotangent stiffness matrix ``L`` (``[n, n]``, symmetric, rows sum to 0).

    ``(L x)_i = 1/2 sum_j (cot alpha_ij + cot beta_ij) (x_j - x_i)``; the Laplace–Beltrami of
    a function is ``(L u) / A_mixed`` (Meyer et al. eq. 8).
    """
    i = faces[:, [1, 2, 0]].ravel()  # edge opposite corner k: (k+1, k+2)
    j = faces[:, [2, 0, 1]].ravel()
    w = 0.5 * cot.ravel()
    off = sp.coo_matrix((w, (i, j)), shape=(n_vertices, n_vertices))
    off = (off + off.T).tocsr()
    diag = np.asarray(off.sum(axis=1)).ravel()
    return (off - sp.diags(diag)).tocsr()


def _fill_boundary(
    values: np.ndarray, faces: np.ndarray, known: np.ndarray, weight: np.ndarray
) -> np.ndarray:
    """Fill ``values`` where ``~known`` by weighted means over known one-ring neighbours, repeatedly."""
    n = len(values)
    if known.all():
        return values
    i = faces[:, [0, 1, 1, 2, 2, 0]].ravel()
    j = faces[:, [1, 0, 2, 1, 0, 2]].ravel()
    adjacency = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)).tocsr()
    adjacency.data[:] = 1.0
    out = np.where(known, values, 0.0)
    known = known.copy()
    for _ in range(n):  # terminates in at most (graph diameter) sweeps
        missing = ~known
        if not missing.any():
            break
        w = np.where(known, weight, 0.0)
        total_w = adjacency @ w
        total = adjacency @ (w * out)
        reach = missing & (total_w > 0)
        if not reach.any():
            break
        out[reach] = total[reach] / total_w[reach]
        known = known | reach
    return out


def vertex_curvature(vertices: np.ndarray, faces: np.ndarray) -> VertexCurvature:
    """Per-vertex normals, Gaussian, mean and principal curvature (Meyer et al. 2002).

    Args:
        vertices: ``[n, 3]`` float positions (m).
        faces: ``[f, 3]`` int vertex indices, counter-clockwise seen from outside.

    Returns:
        :class:`VertexCurvature` (K in 1/m², H and kappa in 1/m, negative where convex).
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    n = len(vertices)
    geometry = corner_geometry(vertices, faces)
    vertex_area = mixed_voronoi_area(faces, geometry, n)
    angle_sum = np.bincount(faces.ravel(), weights=geometry.angles.ravel(), minlength=n)
    angle_defect = 2.0 * np.pi - angle_sum
    normals = vertex_normals(vertices, faces, geometry)
    lx = laplacian_of_positions(vertices, faces, geometry.cot)  # [n, 3] = A_mixed * Delta x
    has_area = vertex_area > _TINY
    inv_area = np.where(has_area, 1.0 / np.where(has_area, vertex_area, 1.0), 0.0)
    delta_x = lx * inv_area[:, None]
    mean = 0.5 * np.einsum("ij,ij->i", delta_x, normals)
    gauss = angle_defect * inv_area
    boundary = boundary_vertices(faces, n)
    interior = ~boundary & has_area
    if not interior.all():
        gauss = _fill_boundary(gauss, faces, interior, vertex_area)
        mean = _fill_boundary(mean, faces, interior, vertex_area)
    disc = np.sqrt(np.maximum(mean * mean - gauss, 0.0))
    principal = np.stack([mean - disc, mean + disc], axis=1)
    return VertexCurvature(
        vertex_normals=normals,
        gaussian_curvature=gauss,
        mean_curvature=mean,
        principal_curvatures=principal,
        vertex_area=vertex_area,
        angle_defect=angle_defect,
        boundary_vertex=boundary,
    )
