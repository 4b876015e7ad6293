"""Monotone decomposition of a mesh (paper Sections II-C and III, footnotes 3 and 4).

Every vertex gets one of four curvature classes:

* ``CONVEX`` (0): K > 0 and H < 0 (paper convention: outward normals, κ1, κ2 ≤ 0 on a convex surface),
* ``CONCAVE`` (1): K > 0 and H ≥ 0,
* ``DEVELOPABLE`` (2): K numerically zero (ruled / developable, e.g. a cylinder's side, a plane),
* ``SADDLE`` (3): K < 0.

**Zero band (footnote 4).** K is deemed zero when ``|K| ≤ zero_band · (H² + 1/ρ²)``. Both terms have
units 1/m², so the test is invariant under scaling the mesh: ``K/H²`` is the dimensionless ratio
``4κ1κ2/(κ1+κ2)²`` (1 on a sphere, 0 on a cylinder, whatever the radius), so a strongly curved but
developable region is recognised however small it is; the ``1/ρ²`` term (ρ the radius of gyration, the
paper's force/torque scale) keeps nearly flat regions, where H and K are both just noise, developable.
The default ``zero_band = 0.05`` deems ``K`` zero when one principal curvature is below about 1/20 of
the other (or both are far below 1/ρ).

**Traversal.** The paper's DFS backtracks whenever the class of K changes; its rounds are exactly the
connected components of the mesh graph restricted to edges whose two ends have the same class
(convex and concave are separate classes, so adjacent convex and concave regions are never joined).
Components are found for all vertices at once with one sparse-graph pass.

**Noise.** Discrete curvature of real meshes flickers, giving monotone patches of a few vertices. Any
patch whose area (sum of mixed Voronoi areas) is below ``min_patch_area`` times the surface area is
merged into the neighbouring patch with which it shares the longest boundary (most mesh edges), and
takes the class of the heavier side (see :func:`patchtree_jax.tree.graph.merge_small_components`).
Default 0.002 (0.2 % of the surface); 0 keeps every patch.

**Exclusion (footnote 3).** A convex fingertip whose largest principal curvature is ``kappa_max < 0``
(paper sign convention; ``-1/r`` for a hemispherical tip of radius r) cannot touch a point having a
principal curvature greater than ``-kappa_max`` (a concave bend tighter than the tip). Such vertices,
with ``max(κ1, κ2) > -kappa_max``, are excluded before the traversal: they belong to no patch and get
leaf -1. By construction they lie on concave, developable or saddle regions, never on convex ones.
"""

from __future__ import annotations

import numpy as np

from patchtree_jax.tree.graph import label_components, merge_small_components

CONVEX, CONCAVE, DEVELOPABLE, SADDLE = 0, 1, 2, 3
MONOTONE_NAMES: tuple[str, ...] = ("convex", "concave", "developable", "saddle")


def excluded_vertices(principal_curvatures: np.ndarray, kappa_max: float | None) -> np.ndarray:
    """``[n]`` bool: vertices a convex fingertip of largest principal curvature ``kappa_max`` cannot touch.

    Args:
        principal_curvatures: ``[n, 2]`` 1/m, paper convention (≤ 0 on convex regions).
        kappa_max: 1/m, negative (``-1/r`` for a tip of radius r m), or None for no exclusion.
    """
    n = principal_curvatures.shape[0]
    if kappa_max is None:
        return np.zeros(n, dtype=bool)
    return np.max(principal_curvatures, axis=1) > -float(kappa_max)


def curvature_class(
    gaussian_curvature: np.ndarray, mean_curvature: np.ndarray, rho: float, zero_band: float = 0.05
) -> np.ndarray:
    """Curvature class ``[n]`` int8 (CONVEX, CONCAVE, DEVELOPABLE, SADDLE) of every vertex.

    Args:
        gaussian_curvature: ``[n]`` K in 1/m².
        mean_curvature: ``[n]`` H in 1/m, negative where convex.
        rho: radius of gyration in m (curvature scale 1/ρ² of the zero band).
        zero_band: dimensionless width of the zero band of K (see module docstring).
    """
    k = np.asarray(gaussian_curvature, dtype=np.float64)
    h = np.asarray(mean_curvature, dtype=np.float64)
    band = zero_band * (h * h + 1.0 / (rho * rho))
    cls = np.full(k.shape, DEVELOPABLE, dtype=np.int8)
    positive = k > band
    cls[positive & (h < 0.0)] = CONVEX
    cls[positive & (h >= 0.0)] = CONCAVE
    cls[k < -band] = SADDLE
    return cls


def monotone_patches(
    edges: np.ndarray,
    vertex_class: np.ndarray,
    vertex_area: np.ndarray,
    excluded: np.ndarray,
    min_patch_area: float = 0.002,
) -> tuple[np.ndarray, np.ndarray]:
    """Decompose the mesh into monotone patches.

    Args:
        edges: ``[E, 2]`` mesh edges.
        vertex_class: ``[n]`` from :func:`curvature_class`.
        vertex_area: ``[n]`` m².
        excluded: ``[n]`` bool, vertices in no patch.
        min_patch_area: patches lighter than this fraction of the total area merge into a neighbour.

    Returns:
        ``patch [n]`` int64 (-1 where excluded) and ``patch_type [P]`` int8; patches are numbered by
        decreasing area (ties: smallest vertex index).
    """
    labels = np.where(excluded, -1, vertex_class.astype(np.int64))
    comp = label_components(edges, labels)
    total_area = float(np.sum(vertex_area[~excluded])) if np.any(~excluded) else 0.0
    if min_patch_area > 0.0 and total_area > 0.0:
        comp, labels = merge_small_components(
            edges, comp, np.zeros_like(comp), labels, vertex_area, min_patch_area * total_area
        )
    valid = comp >= 0
    if not np.any(valid):
        return comp, np.zeros(0, dtype=np.int8)
    k = int(comp.max()) + 1
    area = np.bincount(comp[valid], weights=vertex_area[valid], minlength=k)
    first = np.full(k, np.iinfo(np.int64).max)
    np.minimum.at(first, comp[valid], np.flatnonzero(valid))
    order = np.lexsort((first, -area))
    rank = np.empty(k, dtype=np.int64)
    rank[order] = np.arange(k)
    patch = np.where(valid, rank[np.maximum(comp, 0)], -1)
    patch_type = np.empty(k, dtype=np.int8)
    patch_type[patch[valid]] = labels[valid]
    return patch, patch_type
