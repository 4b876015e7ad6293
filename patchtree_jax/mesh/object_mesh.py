"""The ObjectMesh: a triangle mesh in the centre-of-mass frame with its differential geometry.

This file fixes the data contract every later stage relies on. Loading, repair,
mass properties and curvature live in their own modules of ``patchtree_jax.mesh``
and fill these fields.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from patchtree_jax.errors import MeshError


@dataclass(frozen=True, eq=False)
class ObjectMesh:
    """A triangle mesh of an object, in SI units, in its centre-of-mass frame.

    Attributes (n vertices, f faces; float64 unless said):
        vertices: ``[n, 3]`` metres, origin at the centre of mass.
        faces: ``[f, 3]`` int64 vertex indices, counter-clockwise seen from outside.
        vertex_normals: ``[n, 3]`` unit outward normals (angle-weighted mean of the face normals).
            ``load_mesh`` averages these and the curvatures below over its ``feature_scale`` on meshes
            finer than it (reported in ``repairs``).
        gaussian_curvature: ``[n]`` 1/m², angle defect over mixed Voronoi area.
        mean_curvature: ``[n]`` 1/m, signed; the paper's convention: negative where convex
            (outward normals, kappa1, kappa2 <= 0 on a convex surface).
        principal_curvatures: ``[n, 2]`` 1/m, ``kappa1 <= kappa2`` (same sign convention).
        vertex_area: ``[n]`` m², mixed Voronoi area.
        mass: kg.
        com: ``[3]`` centre of mass in the file's frame after scaling (m); the vertices
            were translated by ``-com``.
        inertia: ``[3, 3]`` kg·m² about the centre of mass.
        rho: m, ``sqrt(trace(inertia) / 3 / mass)`` (paper Section V).
        repairs: what was done to the input, in order, one human-readable line each.
        source: the path the mesh came from, or None for arrays.
        scale: the factor applied to the file's coordinates.
        is_watertight: whether the (repaired) surface is closed.
        boundary_vertex: ``[n]`` bool, vertex lies on an open boundary.
        crease_vertex: ``[n]`` bool, vertex on a sharp edge or corner: a face there has its normal more
            than 25° from the vertex normal; where ``load_mesh`` averaged the normals over its feature
            scale, the raw normals within that scale spread by more than 25°
            (:mod:`patchtree_jax.mesh.creases`). ``plan`` places no contact on these by default.

    Curvature at boundary vertices is filled from interior neighbours (see
    :mod:`patchtree_jax.mesh.curvature`).
    """

    vertices: np.ndarray
    faces: np.ndarray
    vertex_normals: np.ndarray
    gaussian_curvature: np.ndarray
    mean_curvature: np.ndarray
    principal_curvatures: np.ndarray
    vertex_area: np.ndarray
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    rho: float
    repairs: list[str] = field(default_factory=list)
    source: str | None = None
    scale: float = 1.0
    is_watertight: bool = True
    boundary_vertex: np.ndarray | None = None
    crease_vertex: np.ndarray | None = None

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    @property
    def euler(self) -> int:
        """Euler characteristic V - E + F of the face graph."""
        from patchtree_jax.mesh.mass import edge_use_counts

        edges, _ = edge_use_counts(self.faces, self.n_vertices)
        return int(self.n_vertices - len(edges) + self.n_faces)

    @classmethod
    def from_arrays(
        cls,
        vertices: np.ndarray,
        faces: np.ndarray,
        *,
        density: float = 1000.0,
        repairs: list[str] | None = None,
        source: str | None = None,
        scale: float = 1.0,
        cavity: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> ObjectMesh:
        """An ObjectMesh from arrays taken as they are: no repair, refinement or reordering.

        The only change is the move to the centre-of-mass frame (``vertices - com``).

        Args:
            vertices: ``[n, 3]`` m.
            faces: ``[f, 3]`` int vertex indices, counter-clockwise seen from outside.
            density: kg/m³ for the mass properties (trimesh; an open surface uses the closed
                approximation named in ``repairs``).
            repairs, source, scale: provenance, stored as given (``load_mesh`` fills them).
            cavity: ``(vertices [k, 3] m, faces [c, 3])``, closed surfaces wound inward inside the
                solid, in the frame of ``vertices``: hollows whose volume is taken out of the mass
                properties; they are not part of the mesh (no contact surface). ``load_mesh`` passes
                the enclosed bodies of a file wound against their encloser.

        Raises:
            MeshError: empty, wrongly shaped, not numbers, non-finite, out-of-range indices, every face
                degenerate, no volume.
        """
        from patchtree_jax.mesh.creases import crease_vertices
        from patchtree_jax.mesh.curvature import vertex_curvature
        from patchtree_jax.mesh.mass import is_closed, mass_properties

        v, f = validate_arrays(vertices, faces, source)
        require_face_area(v, f, degenerate_area(float(np.ptp(v, axis=0).max())), source)
        seams = unshared_seam_edges(v, f)
        if seams:
            raise MeshError(
                f"{seams} edges lie on other faces' edges without sharing their vertices (vertices stored "
                "twice at one position, e.g. corners per triangle): merge them first (load_mesh does; "
                "trimesh: merge_vertices()); the surface is otherwise cut into pieces along them",
                source,
            )
        if not (isinstance(density, int | float | np.integer | np.floating) and np.isfinite(density)
                and density > 0):  # fmt: skip
            raise MeshError(f"density must be a positive number of kg/m³, got {density!r}", source)
        props = mass_properties(v, f, density=density, path=source, cavity=cavity)
        notes = list(repairs or [])
        if props.note:
            notes.append(props.note)
        centred = v - props.com
        curv = vertex_curvature(centred, f)
        return cls(
            vertices=centred,
            faces=f,
            vertex_normals=curv.vertex_normals,
            gaussian_curvature=curv.gaussian_curvature,
            mean_curvature=curv.mean_curvature,
            principal_curvatures=curv.principal_curvatures,
            vertex_area=curv.vertex_area,
            mass=props.mass,
            com=np.asarray(props.com, dtype=np.float64),
            inertia=np.asarray(props.inertia, dtype=np.float64),
            rho=props.rho,
            repairs=notes,
            source=source,
            scale=float(scale),
            is_watertight=is_closed(f, len(v)),
            boundary_vertex=curv.boundary_vertex,
            crease_vertex=crease_vertices(centred, f, curv.vertex_normals),
        )


def unshared_seam_edges(vertices: np.ndarray, faces: np.ndarray) -> int:
    """The number of boundary edges (used by one face) of ``faces [f, 3]`` that another face also has
    once vertices at exactly the same position of ``vertices [n, 3]`` count as one: seams the file's
    duplicate vertices cut into the surface.  0 for a mesh whose faces share their vertices."""
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, index, counts = np.unique(edges, axis=0, return_inverse=True, return_counts=True)
    boundary = counts[index.ravel()] == 1
    if not boundary.any():
        return 0
    _, position = np.unique(vertices, axis=0, return_inverse=True)
    placed = np.sort(position.ravel()[edges], axis=1)
    _, index, counts = np.unique(placed, axis=0, return_inverse=True, return_counts=True)
    return int(np.sum(boundary & (counts[index.ravel()] > 1)))


def validate_arrays(
    vertices: np.ndarray, faces: np.ndarray, path: str | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Check and convert mesh arrays: ``[n, 3]`` finite float64 and ``[f, 3]`` int64 in range.

    Raises:
        MeshError: naming ``path`` and the problem.
    """
    try:
        v = np.asarray(vertices)
        f = np.asarray(faces)
    except (TypeError, ValueError) as error:
        raise MeshError(f"vertices/faces are not numeric arrays ({error})", path) from None
    if v.dtype.kind not in "fiu" or f.dtype.kind not in "fiu":
        raise MeshError(f"vertices and faces must be arrays of numbers, got {v.dtype} and {f.dtype}", path)
    v = v.astype(np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise MeshError(f"vertices must have shape [n, 3], got {list(v.shape)}", path)
    if len(v) == 0:
        raise MeshError("the mesh has no vertices (empty)", path)
    if f.size == 0:
        raise MeshError("the mesh has no faces (empty)", path)
    if f.ndim != 2 or f.shape[1] != 3:
        raise MeshError(f"faces must have shape [f, 3] (triangles), got {list(f.shape)}", path)
    if not np.issubdtype(f.dtype, np.integer):
        if not np.all(np.isfinite(f)) or not np.all(f == np.round(f)):
            raise MeshError("face indices are not integers", path)
    f = f.astype(np.int64)
    if f.min() < 0 or f.max() >= len(v):
        raise MeshError(f"face indices out of range [0, {len(v)})", path)
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        count = int(bad.sum())
        which = "1 vertex has" if count == 1 else f"{count} vertices have"
        raise MeshError(f"{which} NaN or infinite coordinates", path)
    return v, f


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``[f]`` areas (m²) of the triangles ``faces [f, 3]`` of ``vertices [n, 3]``."""
    p = vertices[faces]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def degenerate_area(extent: float) -> float:
    """The area (in the units of ``extent`` squared) at or below which a face of a mesh ``extent``
    across counts as degenerate: ``(1e-10 extent)²``."""
    return (1e-10 * extent) ** 2


def require_face_area(vertices: np.ndarray, faces: np.ndarray, area_tol: float, path: str | None) -> None:
    """MeshError naming ``path`` unless some face of ``faces [f, 3]`` has an area above ``area_tol``."""
    if not np.any(face_areas(vertices, faces) > area_tol):
        raise MeshError(f"all {len(faces)} faces are degenerate (zero area)", path)


def mesh_label(mesh) -> str:
    """The mesh's file name for messages (``mesh`` for one made from arrays, or any object without a
    ``source``)."""
    return Path(getattr(mesh, "source", None) or "mesh").name


def mesh_fingerprint(mesh) -> dict:
    """What a patch tree records of the mesh it was built on, to recognise it again: the vertex and face
    counts, the vertices' mean (m) and second central moments (m², upper triangle) and a checksum of
    the faces (their vertex ids, in order; wrapping uint64 arithmetic)."""
    v = np.asarray(mesh.vertices, np.float64)
    f = np.asarray(mesh.faces, np.int64).astype(np.uint64)
    mean = v.mean(axis=0) if len(v) else np.zeros(3)
    c = v - mean
    moments = (c.T @ c / max(len(v), 1))[np.triu_indices(3)]
    rows = np.arange(1, len(f) + 1, dtype=np.uint64)
    with np.errstate(over="ignore"):
        checksum = int(np.sum(rows * (f @ np.array([1, 1 << 20, 1 << 40], np.uint64)), dtype=np.uint64))
    return {
        "n_vertices": int(len(v)),
        "n_faces": int(len(f)),
        "vertex_mean": mean.tolist(),
        "vertex_moments": moments.tolist(),
        "face_checksum": checksum,
    }


def fingerprint_mismatch(recorded: dict, mesh) -> str | None:
    """Why ``mesh`` is not the mesh of the fingerprint ``recorded`` (``mesh_fingerprint``), or None:
    counts and face checksum must be equal, the moments agree to 1e-9 of the mesh's size."""
    now = mesh_fingerprint(mesh)
    for key, what in (("n_vertices", "vertices"), ("n_faces", "faces")):
        if recorded[key] != now[key]:
            return f"{recorded[key]} {what}, this mesh has {now[key]}"
    if recorded["face_checksum"] != now["face_checksum"]:
        return "other faces (the same counts, other vertex ids)"
    size2 = max(sum(now["vertex_moments"][i] for i in (0, 3, 5)), 1e-300)
    mean_gap = np.linalg.norm(np.subtract(recorded["vertex_mean"], now["vertex_mean"]))
    moment_gap = np.abs(np.subtract(recorded["vertex_moments"], now["vertex_moments"])).max()
    if mean_gap > 1e-9 * np.sqrt(size2) or moment_gap > 1e-9 * size2:
        return "other vertex positions (the same counts and faces)"
    return None
