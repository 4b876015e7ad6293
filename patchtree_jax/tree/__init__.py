"""The patch tree (paper Sections II–IV): monotone patches, Gauss-map and torque-PCA subdivision."""

from patchtree_jax.tree.build import build_tree
from patchtree_jax.tree.monotone import MONOTONE_NAMES, curvature_class, excluded_vertices, monotone_patches
from patchtree_jax.tree.patch_tree import (
    STAGE_MONOTONE,
    STAGE_NORMAL,
    STAGE_ROOT,
    STAGE_TORQUE,
    UNSPLIT_NAMES,
    PatchTree,
)
from patchtree_jax.tree.torque import grouped_pca, vertex_torques

__all__ = [
    "MONOTONE_NAMES",
    "STAGE_MONOTONE",
    "STAGE_NORMAL",
    "STAGE_ROOT",
    "STAGE_TORQUE",
    "UNSPLIT_NAMES",
    "PatchTree",
    "build_tree",
    "curvature_class",
    "excluded_vertices",
    "grouped_pca",
    "monotone_patches",
    "vertex_torques",
]
