"""Platonic solids with triangular facets inscribed in the unit sphere S² (paper Section II-A).

Only the three Platonic solids with triangular facets can seed the Gauss-map subdivision
of the paper: the tetrahedron (4 facets), the octahedron (8) and the icosahedron (20).
Each facet T, projected from the centre onto S², is a spherical triangle h(T) of area
4π / F; the F spherical triangles tessellate S².

Facets are returned counter-clockwise seen from outside (``det(a, b, c) > 0``), in a
canonical order (each facet rotated so that its smallest vertex index comes first, then
the facets sorted lexicographically) so that the same solid always has the same facet ids.
"""

from __future__ import annotations

import numpy as np

from patchtree_jax.errors import ParameterError

SOLIDS: tuple[str, ...] = ("tetrahedron", "octahedron", "icosahedron")
"""Names accepted by :func:`platonic_solid`."""

N_FACETS: dict[str, int] = {"tetrahedron": 4, "octahedron": 8, "icosahedron": 20}

TIE_TOLERANCE = 1e-9
"""Two spherical regions whose tests differ by at most this (times ``|p|``) count as a tie, and a tie goes
to the lower id. The canonical solids put the coordinate axes on facet edges (the icosahedron) or at
vertices (the octahedron), so an axis-aligned flat face has all its normals on a boundary: with an exact
``argmax`` the last bits of each normal (1e-16, from the file's decimal rounding or the subdivision) would
scatter one flat face over two or more regions (a 12 x 8 x 0.4 cm plate: 105 leaves from OBJ, 20 from STL)."""


def _solid_vertices(name: str) -> np.ndarray:
    if name == "tetrahedron":
        v = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=np.float64)
    elif name == "octahedron":
        v = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.float64)
    elif name == "icosahedron":
        phi = (1.0 + np.sqrt(5.0)) / 2.0
        rows = []
        for s1 in (-1.0, 1.0):
            for s2 in (-1.0, 1.0):
                rows += [[0.0, s1, s2 * phi], [s1, s2 * phi, 0.0], [s2 * phi, 0.0, s1]]
        v = np.array(rows, dtype=np.float64)
    else:
        raise ParameterError(f"unknown solid {name!r}: choose one of {', '.join(SOLIDS)}")
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _hull_facets(vertices: np.ndarray) -> np.ndarray:
    """Triangular facets of the convex hull of points on S², outward CCW, canonical order."""
    from scipy.spatial import ConvexHull

    faces = np.asarray(ConvexHull(vertices).simplices, dtype=np.int64)
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    flip = np.einsum("ij,ij->i", a, np.cross(b, c)) < 0.0
    faces[flip] = faces[flip][:, [0, 2, 1]]
    # rotate each facet so that its smallest index comes first (keeps orientation)
    shift = np.argmin(faces, axis=1)
    idx = (shift[:, None] + np.arange(3)[None, :]) % 3
    faces = np.take_along_axis(faces, idx, axis=1)
    order = np.lexsort((faces[:, 2], faces[:, 1], faces[:, 0]))
    return faces[order]


def platonic_solid(name: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices ``[v, 3]`` (unit vectors) and facets ``[F, 3]`` int64 of a Platonic solid in S².

    Args:
        name: ``"tetrahedron"``, ``"octahedron"`` or ``"icosahedron"``.

    Raises:
        ParameterError: for any other name.
    """
    vertices = _solid_vertices(name)
    return vertices, _hull_facets(vertices)


def facet_triangles(name: str) -> np.ndarray:
    """Facets of a Platonic solid as unit-vertex triangles ``[F, 3, 3]`` (facet, corner, xyz), CCW."""
    vertices, faces = platonic_solid(name)
    return vertices[faces]


def facet_normals(name: str) -> np.ndarray:
    """Unit outward normals ``[F, 3]`` of the facet planes (equal to the normalised facet centroids)."""
    tri = facet_triangles(name)
    c = tri.sum(axis=1)
    return c / np.linalg.norm(c, axis=1, keepdims=True)


def locate_in_facets(points: np.ndarray, name: str, allowed: np.ndarray | None = None) -> np.ndarray:
    """Facet id ``[n]`` int64 of the spherical facet of ``name`` containing each direction.

    The ray from the centre along ``p`` leaves an inscribed regular solid through the facet
    whose plane it meets first, i.e. the facet maximising ``p · c_f`` (``c_f`` the unit facet
    normal; every facet plane has the same distance to the centre). This is exact for a
    regular solid, vectorised, and ties (a direction on an edge, within :data:`TIE_TOLERANCE`) go to the
    lower facet id.

    Args:
        points: ``[n, 3]`` directions (need not be unit).
        name: solid name.
        allowed: optional ``[n, F]`` bool; facets that may be chosen per point (the nearest
            allowed facet in the sense above is returned). Every row needs one True.
    """
    normals = facet_normals(name)
    p = np.asarray(points, dtype=np.float64)
    out = np.empty(p.shape[0], dtype=np.int64)
    chunk = 8192  # cache-sized blocks of in-place broadcast products (no BLAS start-up on [n,3] @ [3,F])
    for start in range(0, p.shape[0], chunk):
        q = p[start : start + chunk]
        score = q[:, 0:1] * normals[:, 0]
        score += q[:, 1:2] * normals[:, 1]
        score += q[:, 2:3] * normals[:, 2]
        if allowed is not None:
            score[~allowed[start : start + chunk]] = -np.inf
        out[start : start + chunk] = first_near_max(score, TIE_TOLERANCE * np.linalg.norm(q, axis=1))
    return out


def first_near_max(score: np.ndarray, tolerance: np.ndarray | float) -> np.ndarray:
    """Index ``[n]`` of the first column of ``score [n, c]`` within ``tolerance`` (``[n]`` or scalar) of
    its row's maximum: ``argmax`` with near-ties going to the lowest index (see :data:`TIE_TOLERANCE`)."""
    best = np.max(score, axis=1)
    return np.argmax(score >= (best - tolerance)[:, None], axis=1).astype(np.int64)
