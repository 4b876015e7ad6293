"""Paper-faithful stack search and batched frontier search give the same leaf tuples on bundled objects."""

from __future__ import annotations

import math

import numpy as np
import pytest

from patchtree_jax.mesh import asset_path, load_mesh
from patchtree_jax.search import QuickRejection, auto_tree, frontier_search, stack_search


@pytest.mark.parametrize(
    ("name", "m", "mode", "budget"),
    [
        ("pebble", 3, "paper", 40),
        ("mouse", 3, "paper", 40),
        ("torus", 3, "paper", 50),
        pytest.param("pebble", 4, "paper", 20, marks=pytest.mark.slow),
        ("pebble", 3, "friction", 20),
    ],
)
def test_stack_equals_frontier_on_bundled_objects(name, m, mode, budget):
    mesh = load_mesh(asset_path(name))
    tree, _, _ = auto_tree(mesh, m, leaf_budget=budget)
    ref = stack_search(tree, m, QuickRejection(tree, mode=mode, mu=0.5).rejects)
    fast = frontier_search(tree, m, QuickRejection(tree, mode=mode, mu=0.5).rejects, chunk=1000)
    ref_set = {tuple(r) for r in ref.tolist()}
    assert len(ref_set) == ref.shape[0] > 0  # no duplicates
    assert ref_set == {tuple(r) for r in fast.tolist()}
    assert fast.shape[0] == ref.shape[0]
    assert np.all(tree.is_leaf[ref])
    assert np.all(np.diff(tree.rank[ref], axis=1) > 0)
    assert ref.shape[0] <= math.comb(tree.n_leaves, m)
