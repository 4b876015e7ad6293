"""Grasp search on the patch tree (paper Section V-B to V-D).

Public face: :func:`plan` and :class:`PlanResult`; the stages: :class:`QuickRejection`
(:func:`half_space_rejects`, :func:`cone_cap_rejects`), :func:`stack_search` (the paper-faithful
reference), :class:`FrontierSearch` / :func:`frontier_search` (batched, same set),
:class:`QualityEvaluator`, :func:`local_optimise`, and the baselines
:func:`brute_force_best` and :func:`random_vertex_sampling`.
"""

from __future__ import annotations

from patchtree_jax.search.baselines import brute_force_best, random_vertex_sampling
from patchtree_jax.search.evaluate import QualityEvaluator, TopK
from patchtree_jax.search.frontier import FrontierSearch, frontier_search, nondecreasing_tuples
from patchtree_jax.search.local_opt import LocalOptResult, local_optimise, vertex_neighbours
from patchtree_jax.search.planner import (
    DEFAULT_DELTA_G,
    DELTA_G_LADDER,
    DELTA_TAU_LADDER_PER_RHO,
    LEAF_BUDGET,
    PlanResult,
    auto_tree,
    plan,
    resolve_mesh_path,
)
from patchtree_jax.search.rejection import QuickRejection, cone_cap_rejects, half_space_rejects
from patchtree_jax.search.stack_search import stack_search

__all__ = [
    "DEFAULT_DELTA_G",
    "DELTA_G_LADDER",
    "DELTA_TAU_LADDER_PER_RHO",
    "LEAF_BUDGET",
    "FrontierSearch",
    "LocalOptResult",
    "PlanResult",
    "QualityEvaluator",
    "QuickRejection",
    "TopK",
    "brute_force_best",
    "cone_cap_rejects",
    "auto_tree",
    "frontier_search",
    "half_space_rejects",
    "local_optimise",
    "nondecreasing_tuples",
    "plan",
    "random_vertex_sampling",
    "resolve_mesh_path",
    "stack_search",
    "vertex_neighbours",
]
