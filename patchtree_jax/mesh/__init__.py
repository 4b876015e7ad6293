"""Meshes: loading, repair, scale, mass properties (rho), refinement and discrete curvature.

Public face: :func:`load_mesh`, :class:`ObjectMesh` (with ``ObjectMesh.from_arrays``),
:func:`vertex_curvature`, :func:`crease_vertices`, :func:`mass_properties`, :func:`asset_path`,
:data:`ASSET_NAMES`.
"""

from __future__ import annotations

from patchtree_jax.mesh.assets import ASSET_NAMES, asset_path
from patchtree_jax.mesh.creases import CREASE_DEVIATION_DEG, crease_vertices
from patchtree_jax.mesh.curvature import VertexCurvature, vertex_curvature
from patchtree_jax.mesh.load import load_mesh
from patchtree_jax.mesh.mass import MassProperties, mass_properties
from patchtree_jax.mesh.object_mesh import ObjectMesh

__all__ = [
    "ASSET_NAMES",
    "CREASE_DEVIATION_DEG",
    "MassProperties",
    "ObjectMesh",
    "VertexCurvature",
    "asset_path",
    "crease_vertices",
    "load_mesh",
    "mass_properties",
    "vertex_curvature",
]
