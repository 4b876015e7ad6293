"""The unit sphere S² of the Gauss map: Platonic solids, spherical triangles, solid angles."""

from patchtree_jax.sphere.solids import (
    N_FACETS,
    SOLIDS,
    facet_normals,
    facet_triangles,
    locate_in_facets,
    platonic_solid,
)
from patchtree_jax.sphere.triangles import (
    containment_score,
    edge_plane_normals,
    locate_in_split,
    solid_angle,
    split4,
    split_planes,
    triangle_solid_angle,
)

__all__ = [
    "N_FACETS",
    "SOLIDS",
    "containment_score",
    "edge_plane_normals",
    "facet_normals",
    "facet_triangles",
    "locate_in_facets",
    "locate_in_split",
    "platonic_solid",
    "solid_angle",
    "split4",
    "split_planes",
    "triangle_solid_angle",
]
