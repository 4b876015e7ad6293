"""Crease vertices: where a mesh's vertex normal is not the normal of the surface around it.

On a sharp edge or corner (a carton's edges, a can's rims, a cube's corners) the faces meeting at a
vertex point in directions far apart, and the vertex normal (their angle-weighted mean) lies between
them: at a 90° edge it is 45° off both faces. A fingertip touching there has its contact normal
somewhere in that spread, set by where exactly it touches; the mean is one guess. A quality computed
with it rewards normals the surface does not have: on boxes the planner's best grasps put fingers on
edges and corners, with normals at 45° and 55° to every face.

A vertex is a crease vertex when some incident face's normal is more than ``deviation_deg`` (default
30°, above the friction cone's half-angle atan 0.5 = 26.6°) from the vertex normal. At that spread the
normal a finger meets can differ from the one assumed by more than the cone allows. Faces of a smooth
surface meshed at a few millimetres deviate by a few degrees (the bundled smooth objects: at most 16°);
a crease of dihedral angle θ gives θ/2 on both of its vertices' sides.
"""

from __future__ import annotations

import numpy as np

CREASE_DEVIATION_DEG = 30.0
"""Default largest angle (degrees) between a vertex normal and the normal of a face at the vertex, above
which the vertex is a crease vertex."""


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
