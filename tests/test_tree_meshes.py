"""Patch trees on the bundled assets and the real meshes; graph helpers against networkx."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
from test_tree import _check_structure
from tree_shapes import icosphere

from patchtree_jax.mesh import ObjectMesh, asset_path, load_mesh
from patchtree_jax.tree import build_tree
from patchtree_jax.tree.graph import label_components, merge_small_components, mesh_edges


@pytest.mark.parametrize(
    "name, delta_g, delta_tau",
    [
        ("bottle", math.pi / 25, 0.015),
        ("mug", math.pi / 5, 0.01),
        ("cup", math.pi / 5, 0.01),
        ("screwdriver_handle", math.pi / 5, 0.01),
        ("pebble", math.pi / 10, 0.008),
    ],
)
def test_bundled_assets(name, delta_g, delta_tau):
    mesh = load_mesh(asset_path(name))
    tree = build_tree(mesh, delta_g=delta_g, delta_tau=delta_tau)
    _check_structure(tree, mesh)
    assert np.mean(tree.unsplittable[tree.leaves] > 0) < 0.01  # unsplittable leaves are rare
    assert tree.height >= 3 and tree.n_leaves > 4 * math.pi / delta_g / 2


def test_real_meshes(shared_meshes):
    scales = {"bunny.obj": 0.15 / 1.97, "duck.obj": 0.1 / 1.65}
    for path in shared_meshes:
        mesh = load_mesh(path, scale=scales.get(path.name))
        tree = build_tree(mesh, delta_g=math.pi / 5, delta_tau=0.01)
        _check_structure(tree, mesh)
        assert np.mean(tree.unsplittable[tree.leaves] > 0) < 0.01, path.name


def test_two_bodies_give_separate_patches():
    v, f = icosphere(0.03, 3)
    v2 = np.concatenate([v - [0.05, 0, 0], v + [0.05, 0, 0]])
    f2 = np.concatenate([f, f + len(v)])
    mesh = ObjectMesh.from_arrays(v2, f2)
    tree = build_tree(mesh, delta_g=math.pi / 5, delta_tau=0.01)
    assert tree.monotone_counts()["convex"] == 2
    for node in (1, 2):
        r = tree.region(node)
        assert np.all(r < len(v)) or np.all(r >= len(v))  # each patch lies on one body
    _check_structure(tree, mesh)


def test_label_components_matches_networkx():
    v, f = icosphere(1.0, 2)
    edges = mesh_edges(f)
    rng = np.random.default_rng(5)
    labels = rng.integers(-1, 3, size=len(v))
    comp = label_components(edges, labels)
    g = nx.Graph()
    g.add_nodes_from(np.flatnonzero(labels >= 0).tolist())
    same = (labels[edges[:, 0]] == labels[edges[:, 1]]) & (labels[edges[:, 0]] >= 0)
    g.add_edges_from(edges[same].tolist())
    ref = list(nx.connected_components(g))
    assert comp.max() + 1 == len(ref)
    for piece in ref:
        ids = np.unique(comp[list(piece)])
        assert ids.size == 1 and np.sum(comp == ids[0]) == len(piece)
    assert np.all(comp[labels < 0] == -1)


def test_merge_small_components_longest_boundary_and_protection():
    # a strip of 6 vertices in a row: pieces [0,1,2] key 0, [3] key 1, [4,5] key 2
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 5]])
    comp = np.array([0, 0, 0, 1, 2, 2])
    key = np.array([0, 0, 0, 1, 2, 2])
    group = np.zeros(6, np.int64)
    merged, merged_key = merge_small_components(edges, comp, group, key, np.ones(6), 2.0)
    # the singleton merges into a neighbour (tie on shared edges: the heavier one, [0,1,2])
    assert merged[3] == merged[0] and merged_key[3] == 0 and merged[4] != merged[0]
    protected, _ = merge_small_components(
        edges, comp, group, key, np.ones(6), 2.0, protect_heaviest_per_key=True
    )
    assert len(np.unique(protected)) == 3  # the singleton is the only piece of its key: kept
