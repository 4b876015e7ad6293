"""Crease vertices: where a mesh's vertex normal is not the normal of the surface around it.

On a sharp edge or corner (a carton's edges, a can's rims, a cube's corners) the faces meeting at a
vertex point in directions far apart, and the vertex normal (their angle-weighted mean) lies between
them: at a 90° edge it is 45° off both faces. A fingertip touching there has its contact normal
somewhere in that spread, set by where exactly it touches; the mean is one guess. A quality computed
with it rewards normals the surface does not have: on boxes the planner's best grasps put fingers on
edges and corners, with normals at 45° and 55° to every face.

A vertex is a crease vertex when the normals around it spread by more than ``deviation_deg`` (default
25°, just under the friction cone's half-angle atan 0.5 = 26.6°) from its normal: a finger meeting the
surface there may find a normal further from the one assumed than the friction cone allows. "Around"
is the scale at which the mesh is trusted:

* on a mesh as given (or Loop-refined from a coarse file), the faces at the vertex: some face's normal
  is more than ``deviation_deg`` from the vertex normal (:func:`crease_vertices`). A crease of normal
  jump θ gives θ/2 on both sides, so a box's 90° edges (45°), a hexagonal prism's edges (30°) and a
  pentagonal one's (36°) are creases and an octagonal prism's (22.5°) are not. Faces of a smooth surface
  meshed at a few millimetres deviate by a few degrees (the bundled smooth objects: at most 16°);
* on a mesh whose normals ``load_mesh`` averaged over its feature scale (a file finer than it, where
  single faces carry scanner noise), the raw normals averaged over that scale: their resultant is
  shorter than ``cos(deviation_deg)`` (:func:`spread_crease_vertices`). Both faces of an edge then fall
  inside the average, which has length cos 45° on a 90° edge, while normals scattered by 10° (rms)
  shorten it by about 1 - cos 10° = 1.5 %.
  The band of vertices within about the feature scale of an edge, whose averaged normals turn from one
  face to the other, is marked with it.
"""

from __future__ import annotations

import numpy as np

CREASE_DEVIATION_DEG = 25.0
"""Default largest spread (degrees) of the normals around a vertex from its own, above which the vertex is
a crease vertex."""

CREASE_MARGIN_M = 0.002
"""Default distance (m) from a crease vertex within which the planner places no contact: about the radius
of a fingertip pad's contact patch, which would straddle the edge (one vertex row is 0.6 mm on a refined
2 cm cube, and a 1 mm plate's rim is one vertex row wide)."""


def face_normal_deviation_cos(
    vertices: np.ndarray, faces: np.ndarray, vertex_normals: np.ndarray
) -> np.ndarray:
    """``[n]`` the smallest cosine between each vertex's normal and the unit normals of its faces.

    Args:
        vertices: ``[n, 3]`` m. faces: ``[f, 3]`` vertex ids, counter-clockwise from outside.
        vertex_normals: ``[n, 3]`` unit outward normals.

    Returns:
        ``[n]`` in ``[-1, 1]``; 1 for a vertex without faces of non-zero area.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    p = v[f]
    normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    has_area = length[:, 0] > 0
    normal = normal / np.where(length > 0, length, 1.0)
    cos = np.einsum("fkc,fc->fk", np.asarray(vertex_normals, dtype=np.float64)[f], normal)  # [f, 3]
    cos = np.where(has_area[:, None], cos, 1.0)
    smallest = np.ones(len(v))
    np.minimum.at(smallest, f.ravel(), cos.ravel())
    return np.clip(smallest, -1.0, 1.0)


def crease_vertices(
    vertices: np.ndarray,
    faces: np.ndarray,
    vertex_normals: np.ndarray,
    *,
    deviation_deg: float = CREASE_DEVIATION_DEG,
) -> np.ndarray:
    """``[n]`` bool: vertices with a face whose normal is more than ``deviation_deg`` from the vertex normal.

    Args:
        vertices: ``[n, 3]`` m. faces: ``[f, 3]``. vertex_normals: ``[n, 3]`` unit.
        deviation_deg: degrees, in (0, 180).
    """
    cos = face_normal_deviation_cos(vertices, faces, vertex_normals)
    return cos < np.cos(np.radians(float(deviation_deg)))


def spread_crease_vertices(
    averaged_normals: np.ndarray, *, deviation_deg: float = CREASE_DEVIATION_DEG
) -> np.ndarray:
    """``[n]`` bool: vertices whose unit normals, averaged over a neighbourhood, spread by more than
    ``deviation_deg``: the average (not normalised) is shorter than ``cos(deviation_deg)``.

    Args:
        averaged_normals: ``[n, 3]`` weighted means of unit normals (weights summing to 1), e.g. from
            :func:`patchtree_jax.mesh.smoothing.smooth_vertex_fields`.
        deviation_deg: degrees, in (0, 90).
    """
    length = np.linalg.norm(np.asarray(averaged_normals, dtype=np.float64), axis=1)
    return length < np.cos(np.radians(float(deviation_deg)))


def near_creases(vertices: np.ndarray, crease_vertex: np.ndarray, margin_m: float) -> np.ndarray:
    """``[n]`` bool: the crease vertices and every vertex closer than ``margin_m`` (Euclidean) to one.

    Args:
        vertices: ``[n, 3]`` m. crease_vertex: ``[n]`` bool. margin_m: m, >= 0 (0: the creases alone).
    """
    from scipy.spatial import cKDTree

    creases = np.asarray(crease_vertex, dtype=bool)
    if margin_m <= 0 or not creases.any():
        return creases.copy()
    distance, _ = cKDTree(vertices[creases]).query(vertices, distance_upper_bound=float(margin_m))
    return creases | (distance < margin_m)
