"""The ObjectMesh: a triangle mesh in the centre-of-mass frame with its differential geometry.

This file fixes the data contract every later stage relies on. Loading, repair,
mass properties and curvature live in their own modules of ``patchtree_jax.mesh``
and fill these fields.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class ObjectMesh:
    """A triangle mesh of an object, in SI units, in its centre-of-mass frame.

    Attributes (n vertices, f faces; float64 unless said):
        vertices: ``[n, 3]`` metres, origin at the centre of mass.
        faces: ``[f, 3]`` int64 vertex indices, counter-clockwise seen from outside.
        vertex_normals: ``[n, 3]`` unit outward normals (Meyer et al. 2002 area-weighted).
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

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])
