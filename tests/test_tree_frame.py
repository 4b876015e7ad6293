"""The solid's frame on the Gauss sphere: the object's principal axes, so that the tree (and the grasp
planned on it) turns with the object. References: the known axes of a turned ellipsoid, and the same
object posed by random rigid motions (the tree's partition of the vertices and the planned contacts must
not change; the file's frame, the trees before, does change them)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from patchtree_jax.errors import ParameterError
from patchtree_jax.mesh import ObjectMesh, asset_path, load_mesh
from patchtree_jax.search import plan
from patchtree_jax.tree import build_tree
from patchtree_jax.tree.frame import principal_frame


def _posed(tmp_path, name: str, seed: int):
    mesh = trimesh.load(asset_path(name), force="mesh")
    if seed:
        motion = np.eye(4)
        motion[:3, :3] = Rotation.random(random_state=seed).as_matrix()
        motion[:3, 3] = [0.3, -0.1, 0.05]
        mesh.apply_transform(motion)
    path = tmp_path / f"{name}_{seed}.ply"
    mesh.export(path)
    return load_mesh(path)


def _partition(leaf_of_vertex: np.ndarray) -> np.ndarray:
    """Leaf labels renumbered by first appearance: equal for the same partition of the vertices."""
    _, first, inverse = np.unique(leaf_of_vertex, return_index=True, return_inverse=True)
    rank = np.empty_like(first)
    rank[np.argsort(first)] = np.arange(first.size)
    return rank[inverse]


def test_principal_axes_of_a_turned_ellipsoid_are_its_semi_axes():
    sphere = trimesh.creation.icosphere(5)
    turn = Rotation.from_rotvec([0.4, -1.1, 0.7]).as_matrix()
    semi = np.array([0.05, 0.02, 0.035])
    mesh = ObjectMesh.from_arrays(sphere.vertices * semi @ turn.T, np.asarray(sphere.faces))
    frame = principal_frame(mesh.vertices, mesh.vertex_area)
    np.testing.assert_allclose(frame.T @ frame, np.eye(3), atol=1e-12)
    assert np.linalg.det(frame) == pytest.approx(1.0)
    # ascending second moment: the 2 cm, then the 3.5 cm, then the 5 cm semi-axis (up to sign)
    expected = turn[:, np.argsort(semi)]
    np.testing.assert_allclose(np.abs(np.sum(frame * expected, axis=0)), 1.0, atol=1e-6)


@pytest.mark.parametrize("name", ["potato", "mouse"])
def test_the_tree_turns_with_the_object(tmp_path, name):
    meshes = [_posed(tmp_path, name, seed) for seed in (0, 1, 2, 3)]
    trees = [build_tree(m, delta_g=math.pi / 5, delta_tau=m.rho) for m in meshes]
    base = _partition(trees[0].leaf_of_vertex)
    for tree in trees[1:]:
        assert tree.n_leaves == trees[0].n_leaves
        np.testing.assert_array_equal(_partition(tree.leaf_of_vertex), base)
    # in the file's frame the same poses give other trees
    filed = [build_tree(m, delta_g=math.pi / 5, delta_tau=m.rho, gauss_frame="file") for m in meshes]
    assert len({t.n_leaves for t in filed}) > 1
    assert filed[0].params["gauss_rotation"] == np.eye(3).tolist()
    turned = np.array(trees[1].params["gauss_rotation"])
    np.testing.assert_allclose(turned.T @ turned, np.eye(3), atol=1e-12)


def test_the_planned_contacts_turn_with_the_object(tmp_path):
    results = [plan(_posed(tmp_path, "mouse", seed), fingers=3, hand="none") for seed in (0, 2)]
    assert results[0].found
    np.testing.assert_array_equal(results[0].contact_vertex, results[1].contact_vertex)
    assert results[1].quality_gstar == pytest.approx(results[0].quality_gstar, rel=1e-3)


def test_gauss_frame_is_checked():
    mesh = load_mesh(asset_path("pebble"))
    with pytest.raises(ParameterError, match="gauss_frame"):
        build_tree(mesh, delta_g=math.pi / 5, delta_tau=mesh.rho, gauss_frame="world")


def test_a_translated_box_picks_the_same_innermost_vertices(tmp_path):
    # the box's grids make exact ties in the boundary distance; rounding moves with the translation
    trees = []
    for k, shift in enumerate(([0.0, 0.0, 0.0], [0.3, -0.2, 0.05])):
        box = trimesh.creation.box(extents=[0.06, 0.10, 0.15])
        box.apply_translation(shift)
        box.export(tmp_path / f"box{k}.obj")
        mesh = load_mesh(tmp_path / f"box{k}.obj")
        trees.append(build_tree(mesh, delta_g=math.pi / 5, delta_tau=mesh.rho, exclude_creases=True))
    np.testing.assert_array_equal(_partition(trees[1].leaf_of_vertex), _partition(trees[0].leaf_of_vertex))
    leaves = [np.flatnonzero(t.is_leaf) for t in trees]
    np.testing.assert_array_equal(
        np.sort(trees[1].innermost_vertex[leaves[1]]), np.sort(trees[0].innermost_vertex[leaves[0]])
    )
