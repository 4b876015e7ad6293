"""Mass properties of a (possibly open) triangle surface: mass, centre of mass, inertia, rho.

The integrals are trimesh's (divergence theorem over the triangles, ``trimesh.triangles.
mass_properties``). A closed, outward-wound surface is used as it is; so is any surface whose oriented
boundary cancels (every edge used as often in each direction, :func:`boundary_cancels`), e.g. two
cubes sharing an edge (used by four faces): the divergence theorem is exact for it. An open surface
bounds no volume, so a closed approximation is used and named in the returned note:

1. every boundary loop capped by a fan of triangles to the loop's centroid (exact for a
   surface whose holes are planar, a good approximation for small holes), if that closes it;
2. otherwise the convex hull of the vertices.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
import trimesh
from scipy.sparse.csgraph import connected_components

from patchtree_jax.errors import MeshError


class MassProperties(NamedTuple):
    """Rigid-body properties of a solid of uniform density.

    Attributes:
        mass: kg.
        com: ``[3]`` m, centre of mass in the frame of the input vertices.
        inertia: ``[3, 3]`` kg·m² about the centre of mass, axes of the input frame.
        rho: m, ``sqrt(trace(inertia) / 3 / mass)`` (paper Section V).
        volume: m³.
        note: which closed approximation was used, or None for a closed surface.
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray
    rho: float
    volume: float
    note: str | None


def unique_sorted(values: np.ndarray) -> np.ndarray:
    """Sorted distinct values of an integer array (sort-based; NumPy 2.4's plain ``unique`` hashes slowly)."""
    flat = np.sort(np.asarray(values).ravel())
    if flat.size == 0:
        return flat
    return flat[np.concatenate([[True], flat[1:] != flat[:-1]])]


def edge_use_counts(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """Undirected edges ``[e, 2]`` (sorted pairs) and how many faces use each ``[e]``."""
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1).astype(np.int64)
    key = edges[:, 0] * n_vertices + edges[:, 1]
    unique, counts = np.unique(key, return_counts=True)
    return np.stack([unique // n_vertices, unique % n_vertices], axis=1), counts


def is_closed(faces: np.ndarray, n_vertices: int) -> bool:
    """Every edge is used by exactly two faces, once in each direction (closed, oriented)."""
    if len(faces) == 0:
        return False
    _, counts = edge_use_counts(faces, n_vertices)
    if not np.all(counts == 2):
        return False
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2).astype(np.int64)
    key = directed[:, 0] * n_vertices + directed[:, 1]
    return len(unique_sorted(key)) == len(key)


class SurfaceDefects(NamedTuple):
    """What keeps a surface from being :func:`is_closed`: its boundary edges (used by one face), edges
    shared by more than two faces (bodies touching along an edge), and whether, with neither, some
    edge's two faces are wound the same way.  ``str()`` says it in words ("" for a closed surface)."""

    boundary_edges: int
    shared_edges: int
    misoriented: bool

    def __str__(self) -> str:
        parts = []
        if self.boundary_edges:
            parts.append(f"{self.boundary_edges} boundary edge{'s' if self.boundary_edges > 1 else ''}")
        if self.shared_edges:
            plural = "s" if self.shared_edges > 1 else ""
            parts.append(f"{self.shared_edges} edge{plural} shared by more than two faces")
        if self.misoriented:
            parts.append("faces wound against their neighbours")
        return ", ".join(parts)


def surface_defects(faces: np.ndarray, n_vertices: int) -> SurfaceDefects:
    """The :class:`SurfaceDefects` of ``faces [f, 3]`` (at least one face)."""
    _, counts = edge_use_counts(faces, n_vertices)
    n_open, n_shared = int(np.sum(counts == 1)), int(np.sum(counts > 2))
    return SurfaceDefects(n_open, n_shared, not (n_open or n_shared) and not is_closed(faces, n_vertices))


def boundary_cancels(faces: np.ndarray, n_vertices: int) -> bool:
    """Every directed edge ``(a, b)`` is used as often as its reverse ``(b, a)``: the oriented boundary of
    the surface is zero, so the divergence theorem gives the enclosed solid's integrals exactly, also
    where edges are used by four or more faces (bodies touching along an edge). :func:`is_closed`
    surfaces (manifold, oriented) pass."""
    if len(faces) == 0:
        return False
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2).astype(np.int64)
    forward = directed[:, 0] < directed[:, 1]
    lo = np.minimum(directed[:, 0], directed[:, 1])
    hi = np.maximum(directed[:, 0], directed[:, 1])
    _, inverse = np.unique(lo * n_vertices + hi, return_inverse=True)
    net = np.bincount(inverse.ravel(), weights=np.where(forward, 1.0, -1.0))
    return bool(np.all(net == 0))


def cap_boundary_loops(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Close every boundary loop with a fan to its centroid, wound consistently with its faces.

    Returns:
        vertices ``[n + k, 3]``, faces ``[f + b, 3]``, and k, the number of loops capped.
    """
    n = len(vertices)
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2).astype(np.int64)
    undirected = np.sort(directed, axis=1)
    key = undirected[:, 0] * n + undirected[:, 1]
    unique, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    boundary = directed[counts[inverse] == 1]  # half-edges without a twin
    if len(boundary) == 0:
        return vertices, faces, 0
    graph = sp.coo_matrix((np.ones(len(boundary)), (boundary[:, 0], boundary[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    loop_of_edge = label[boundary[:, 0]]
    loops, loop_index = np.unique(loop_of_edge, return_inverse=True)
    sums = np.zeros((len(loops), 3))
    np.add.at(sums, loop_index, vertices[boundary[:, 0]])
    centroids = sums / np.bincount(loop_index)[:, None]
    centre_ids = n + loop_index
    caps = np.stack([boundary[:, 1], boundary[:, 0], centre_ids], axis=1)
    return np.vstack([vertices, centroids]), np.vstack([faces, caps]), len(loops)


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Signed enclosed volume (m³) by the divergence theorem; positive for outward winding."""
    p = vertices[faces]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)


def _trimesh_mass(triangles: np.ndarray, density: float) -> tuple[float, np.ndarray, np.ndarray, float]:
    with np.errstate(all="ignore"):
        props = trimesh.triangles.mass_properties(triangles, density=density)
    return (
        float(props["mass"]),
        np.asarray(props["center_mass"]),
        np.asarray(props["inertia"]),
        float(props["volume"]),
    )


def mass_properties(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    density: float = 1000.0,
    path: str | None = None,
    cavity: tuple[np.ndarray, np.ndarray] | None = None,
) -> MassProperties:
    """Mass, centre of mass, inertia about it and rho of the solid the surface bounds.

    Args:
        vertices: ``[n, 3]`` m; faces: ``[f, 3]`` counter-clockwise seen from outside.
        density: kg/m³.
        path: named in errors.
        cavity: ``(vertices [k, 3] m, faces [c, 3])`` of closed surfaces wound inward (negative volume)
            inside the solid, in the frame of ``vertices``: hollows, whose volume the divergence
            theorem subtracts (their triangles are added to the integrals).

    Raises:
        MeshError: the surface (or its closed approximation) bounds no volume, or is wound inward.
    """
    if not density > 0:
        raise MeshError(f"density must be positive, got {density}", path)
    note = None
    v, f = vertices, faces
    if not boundary_cancels(faces, len(vertices)):
        v, f, k = cap_boundary_loops(vertices, faces)
        if k and boundary_cancels(f, len(v)):
            note = (
                f"open surface: mass properties of the surface with its {k} boundary loop(s) capped by fans"
            )
        else:
            v, f = vertices, faces
            note = None
        if note is None or _trimesh_mass(v[f], density)[3] <= 0:
            try:
                with np.errstate(all="ignore"):
                    hull = trimesh.convex.convex_hull(vertices)
            except Exception as error:  # Qhull fails on flat or tiny input
                message = str(error).strip()
                first = message.splitlines()[0] if message else type(error).__name__
                raise MeshError(f"the mesh bounds no volume (convex hull failed: {first})", path) from None
            v, f = np.asarray(hull.vertices), np.asarray(hull.faces)
            note = "open surface: mass properties of the convex hull of the vertices"
    scale = float(np.ptp(vertices, axis=0).max()) if len(vertices) else 0.0
    mass, com, inertia, volume = _trimesh_mass(v[f], density)
    if not np.isfinite(volume) or abs(volume) <= 1e-12 * max(scale, 1e-300) ** 3:
        raise MeshError("the mesh bounds no volume (all faces in a plane or cancelling out)", path)
    if volume < 0:
        raise MeshError(
            "faces are wound inward (negative enclosed volume); reverse them or load with repair", path
        )
    if cavity is not None and len(cavity[1]):
        cv = np.asarray(cavity[0], dtype=np.float64)
        cf = np.asarray(cavity[1], dtype=np.int64)
        hollow = signed_volume(cv, cf)
        if not (hollow < 0 and -hollow < volume):
            raise MeshError(
                f"a cavity must be wound inward with less volume than the solid (cavity {hollow:.3g} m³, "
                f"solid {volume:.3g} m³)",
                path,
            )
        mass, com, inertia, volume = _trimesh_mass(np.concatenate([v[f], cv[cf]]), density)
    trace = float(np.trace(inertia))
    if not trace > 0:
        raise MeshError("the mesh has a non-positive moment of inertia", path)
    rho = float(np.sqrt(trace / 3.0 / mass))
    return MassProperties(mass, com, inertia, rho, volume, note)
