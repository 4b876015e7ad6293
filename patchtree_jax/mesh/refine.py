"""Mesh refinement for curvature: Loop subdivision with sharp creases kept (Hoppe et al. 1994).

Coarse meshes (tens to a few thousand vertices) give poor pointwise curvature. One Loop
step splits every triangle in four and smooths with the Loop masks; edges whose dihedral
angle exceeds ``crease_angle_deg`` and open-boundary edges are creases (cubic B-spline
rules along them, corners where three or more creases meet stay fixed), so flat faces and
sharp edges of, e.g., a carton stay flat and sharp. Where an edge's two faces are coplanar the edge point
is its midpoint, and a vertex whose faces are all coplanar stays: Loop's masks would only slide points
within the plane, and on a coarse flat region with a concave boundary that can flatten or fold
triangles. Every step is one sparse matrix ``S [n + e, n]`` applied to the vertices.

A vertex without creases whose angle defect (2π minus the sum of its faces' angles) exceeds
:data:`CORNER_DEFECT_RAD` is a corner too, e.g. the apex of a cone: its side faces meet at small
dihedral angles, so no edge there is a crease, but the smooth rules would round the tip off (a
32-sided 8 cm cone came out 4.9 cm tall). The bound: the angle defect of a vertex is the area of the
Gauss image of its faces (the spherical polygon of their normals). On a smooth surface sampled finely
enough that the faces at a vertex lie within ``CREASE_DEVIATION_DEG`` (25°) of its normal (the
resolution :mod:`patchtree_jax.mesh.creases` assumes; coarser vertices it calls creases), that
polygon lies in a spherical cap of radius 25°, of area 2π(1 − cos 25°) = 0.589 rad (33.7°). A larger
defect is a point no smooth surface sampled at that resolution has: a cone point. (A cone of
half-angle α has defect 2π(1 − sin α): 4.08 rad at the 8 cm cone's 20.6°; the bundled objects' vertices
off creases have at most 0.2 rad.)
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from patchtree_jax.mesh.creases import CREASE_DEVIATION_DEG

CORNER_DEFECT_RAD = 2.0 * np.pi * (1.0 - np.cos(np.radians(CREASE_DEVIATION_DEG)))
"""Angle defect (rad, absolute) above which a vertex without creases is kept fixed as a corner: the area
of a spherical cap of radius ``CREASE_DEVIATION_DEG`` (0.589 rad; see the module docstring)."""


def _edges(faces: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unique edges ``[e, 2]``, ``[f, 3]`` edge id opposite... of each face side, use counts ``[e]``.

    Side k of a face joins corners k and k+1.
    """
    sides = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2).astype(np.int64)
    key = np.sort(sides, axis=1)
    key = key[:, 0] * n + key[:, 1]
    unique, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    edges = np.stack([unique // n, unique % n], axis=1)
    return edges, inverse.reshape(-1, 3), counts


COPLANAR_COS = 1.0 - 1e-12
"""Two faces whose unit normals have a dot product above this (about 1.4e-6 rad apart) are coplanar."""


def _dihedral_cos(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``[e]`` over :func:`_edges` order: the dot product of the unit normals of an edge's two faces
    (-2 where the edge has other than two faces; 0 beside a face without area)."""
    n = len(vertices)
    edges, side_edge, counts = _edges(faces, n)
    p = vertices[faces]
    normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
    flat_edge = side_edge.ravel()
    face_of = np.repeat(np.arange(len(faces)), 3)
    order = np.argsort(flat_edge, kind="stable")
    starts = np.searchsorted(flat_edge[order], np.arange(len(edges)))
    cos = np.full(len(edges), -2.0)
    two = np.nonzero(counts == 2)[0]
    f0 = face_of[order[starts[two]]]
    f1 = face_of[order[starts[two] + 1]]
    cos[two] = np.einsum("ij,ij->i", normal[f0], normal[f1])
    return cos


def crease_edges(vertices: np.ndarray, faces: np.ndarray, crease_angle_deg: float) -> np.ndarray:
    """``[e]`` bool over :func:`_edges` order: boundary, non-manifold or dihedral above the angle."""
    return _dihedral_cos(vertices, faces) < np.cos(np.radians(crease_angle_deg))


def angle_defects(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``[n]`` rad: 2π minus the sum of the angles of the faces at each vertex (2π for an unused one)."""
    p = vertices[faces]
    total = np.zeros(len(vertices))
    for k in range(3):
        a = p[:, (k + 1) % 3] - p[:, k]
        b = p[:, (k + 2) % 3] - p[:, k]
        angle = np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))
        np.add.at(total, faces[:, k], angle)
    return 2.0 * np.pi - total


def corner_vertices(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    crease_angle_deg: float = 40.0,
    corner_defect_rad: float = CORNER_DEFECT_RAD,
) -> np.ndarray:
    """``[n]`` bool: the vertices Loop subdivision keeps fixed: three or more crease edges meet there, or
    fewer than two and the absolute angle defect exceeds ``corner_defect_rad`` (a cone point)."""
    n = len(vertices)
    edges, _, _ = _edges(faces, n)
    crease = crease_edges(vertices, faces, crease_angle_deg)
    return _corners(vertices, faces, np.bincount(edges[crease].ravel(), minlength=n), corner_defect_rad)


def _corners(
    vertices: np.ndarray, faces: np.ndarray, crease_degree: np.ndarray, corner_defect_rad: float
) -> np.ndarray:
    """``[n]`` bool: the fixed vertices, given each vertex's number of crease edges ``crease_degree [n]``:
    three or more creases, or a used vertex on fewer than two with absolute angle defect above the bound."""
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    point = used & (crease_degree < 2) & (np.abs(angle_defects(vertices, faces)) > corner_defect_rad)
    return (crease_degree > 2) | point


def loop_subdivide(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    crease_angle_deg: float = 40.0,
    corner_defect_rad: float = CORNER_DEFECT_RAD,
) -> tuple[np.ndarray, np.ndarray]:
    """One Loop subdivision step with creases.

    Args:
        vertices: ``[n, 3]``; faces: ``[f, 3]``.
        crease_angle_deg: edges whose face normals differ by more than this are kept sharp.
        corner_defect_rad: a vertex on fewer than two creases whose absolute angle defect exceeds this is
            kept fixed (a cone point; see :data:`CORNER_DEFECT_RAD`).

    Returns:
        vertices ``[n + e, 3]`` (old vertices first, then one per edge) and faces ``[4 f, 3]``
        (same orientation).
    """
    n = len(vertices)
    edges, side_edge, counts = _edges(faces, n)
    cos = _dihedral_cos(vertices, faces)
    crease = cos < np.cos(np.radians(crease_angle_deg))
    # Where the faces are coplanar, Loop's masks only slide points within the plane, and on a coarse
    # flat region with a concave boundary that can fold or flatten triangles (a fan over an L-shaped cap
    # put an edge point on the line of the next crease: zero-area faces whose vertex normals were
    # noise). There the step is the plain 1-to-4 split: edge midpoints, vertices kept.
    planar_edge = cos > COPLANAR_COS
    e = len(edges)
    # --- edge points
    opposite = faces[:, [2, 0, 1]]  # corner opposite side k
    rows, cols, vals = [], [], []
    smooth_side = ~(crease | planar_edge)[side_edge]
    er = np.arange(e)
    # endpoints: 3/8 each for smooth edges, 1/2 for creases and coplanar edges
    w_end = np.where(crease | planar_edge, 0.5, 3.0 / 8.0)
    rows += [n + er, n + er]
    cols += [edges[:, 0], edges[:, 1]]
    vals += [w_end, w_end]
    rows.append(n + side_edge[smooth_side])
    cols.append(opposite[smooth_side])
    vals.append(np.full(int(smooth_side.sum()), 1.0 / 8.0))
    # --- vertex points
    crease_degree = np.bincount(edges[crease].ravel(), minlength=n)
    valence = np.bincount(edges.ravel(), minlength=n)
    k = np.maximum(valence, 1).astype(np.float64)
    beta = (5.0 / 8.0 - (3.0 / 8.0 + 0.25 * np.cos(2.0 * np.pi / k)) ** 2) / k
    corner = _corners(vertices, faces, crease_degree, corner_defect_rad)
    # a vertex whose every edge joins coplanar faces has a flat one-ring: it stays
    flat_ring = np.bincount(edges[~planar_edge].ravel(), minlength=n) == 0
    smooth_vertex = (crease_degree < 2) & ~corner & ~flat_ring
    crease_vertex = crease_degree == 2
    self_w = np.where(smooth_vertex, 1.0 - k * beta, np.where(crease_vertex, 0.75, 1.0))
    rows.append(np.arange(n))
    cols.append(np.arange(n))
    vals.append(self_w)
    for a, b in ((0, 1), (1, 0)):
        va, vb = edges[:, a], edges[:, b]
        use_smooth = smooth_vertex[va]
        rows.append(va[use_smooth])
        cols.append(vb[use_smooth])
        vals.append(beta[va[use_smooth]])
        use_crease = crease_vertex[va] & crease
        rows.append(va[use_crease])
        cols.append(vb[use_crease])
        vals.append(np.full(int(use_crease.sum()), 1.0 / 8.0))
    del corner
    matrix = sp.coo_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n + e, n)
    ).tocsr()
    new_vertices = matrix @ vertices
    m0, m1, m2 = (n + side_edge[:, k] for k in range(3))  # midpoints of sides 01, 12, 20
    a, b, c = faces[:, 0], faces[:, 1], faces[:, 2]
    new_faces = np.concatenate(
        [
            np.stack([a, m0, m2], 1),
            np.stack([m0, b, m1], 1),
            np.stack([m2, m1, c], 1),
            np.stack([m0, m1, m2], 1),
        ]
    )
    return new_vertices, new_faces.astype(np.int64)


def refine_mesh(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    min_vertices: int | None = None,
    max_edge_length: float | None = None,
    crease_angle_deg: float = 40.0,
    corner_defect_rad: float = CORNER_DEFECT_RAD,
    max_vertices: int = 400_000,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Loop-subdivide until at least ``min_vertices`` vertices or all edges <= ``max_edge_length`` m.

    Stops before exceeding ``max_vertices``. Returns vertices, faces and the number of steps.
    """
    steps = 0
    v, f = vertices, faces
    while True:
        done = True
        if min_vertices is not None and len(v) < min_vertices:
            done = False
        if max_edge_length is not None:
            sides = v[f[:, [1, 2, 0]]] - v[f]
            if np.linalg.norm(sides, axis=2).max() > max_edge_length:
                done = False
        # a Loop step adds one vertex per edge (about 3 per 2 faces... ~ 3 n)
        if done or len(v) + 1.5 * len(f) > max_vertices:
            return v, f, steps
        v, f = loop_subdivide(v, f, crease_angle_deg=crease_angle_deg, corner_defect_rad=corner_defect_rad)
        steps += 1
