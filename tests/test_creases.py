"""Crease vertices (sharp edges, corners) against analytic shapes, and the planner keeping contacts off them.

References are geometric: a box's edges are where two coordinates sit at the half-extents; a regular
n-gon prism's side edges have a normal jump of 360°/n (crease when half of it exceeds 25°) and its cap
rims one of 90°; smooth analytic surfaces have none. The planner's contacts on a box are checked against
the box's face planes and normals, and its quality against the float64 Qhull bracket of the exact cone.
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pytest
import trimesh
from test_grasp_quality import reference_quality
from tree_shapes import ellipsoid, icosphere, torus

from patchtree_jax.errors import ParameterError
from patchtree_jax.mesh import ObjectMesh, crease_vertices, load_mesh
from patchtree_jax.search import plan
from patchtree_jax.tree import PatchTree, build_tree

BOX_EXTENTS = np.array([0.06, 0.10, 0.15])


@pytest.fixture(scope="module")
def box_mesh(tmp_path_factory) -> ObjectMesh:
    path = tmp_path_factory.mktemp("box") / "box.stl"
    trimesh.creation.box(extents=BOX_EXTENTS).export(path)
    return load_mesh(path)  # refined: Loop subdivision keeps the faces flat and the edges sharp


def _on_box_edge(vertices: np.ndarray, extents: np.ndarray) -> np.ndarray:
    at_face = np.abs(np.abs(vertices) - extents / 2) < 1e-7  # [n, 3]; STL stores float32
    return at_face.sum(axis=1) >= 2


def test_box_creases_are_its_edges_and_corners(box_mesh):
    on_edge = _on_box_edge(box_mesh.vertices, BOX_EXTENTS)
    assert on_edge.sum() > 100
    np.testing.assert_array_equal(box_mesh.crease_vertex, on_edge)


@pytest.mark.parametrize("sides", [5, 6, 8])
def test_prism_side_edges_are_creases_only_above_25_degrees_each_side(sides):
    # regular n-gon prism: side faces meet at 360/n degrees (72 and 60: 36 and 30 > 25 each side;
    # 45: 22.5 < 25)
    prism = trimesh.creation.cylinder(radius=0.03, height=0.08, sections=sides)
    v, f = np.asarray(prism.vertices), np.asarray(prism.faces)
    mesh = ObjectMesh.from_arrays(v, f)
    x = mesh.vertices  # the prism is symmetric: its centre of mass is the origin
    cap_rim = (np.abs(np.abs(x[:, 2]) - 0.04) < 1e-9) & (np.hypot(x[:, 0], x[:, 1]) > 0.03 - 1e-9)
    side_edge = np.abs(np.abs(x[:, 2]) - 0.04) > 1e-9  # the side's vertices lie on its n edges
    assert cap_rim.sum() == 2 * sides
    expected = cap_rim | (side_edge if sides < 8 else np.zeros_like(side_edge))
    np.testing.assert_array_equal(mesh.crease_vertex, expected)


@pytest.mark.parametrize(
    "shape", [icosphere(0.05, 3), ellipsoid(), torus()], ids=["sphere", "ellipsoid", "torus"]
)
def test_smooth_surfaces_have_no_creases(shape):
    mesh = ObjectMesh.from_arrays(*shape)
    assert not mesh.crease_vertex.any()


def test_crease_threshold_is_the_face_normal_deviation():
    # two faces folded along the x axis by a dihedral of 2a: the two edge vertices' normals bisect them
    for half_angle, expected in ((np.radians(24.0), False), (np.radians(26.0), True)):
        c, s = np.cos(half_angle), np.sin(half_angle)
        v = np.array([[-1.0, 0, 0], [1.0, 0, 0], [0, c, -s], [0, -c, -s]])
        f = np.array([[0, 1, 2], [1, 0, 3]])
        normals = np.array([[0.0, 0, 1], [0, 0, 1], [0, s, c], [0, -s, c]])
        got = crease_vertices(v, f, normals)
        np.testing.assert_array_equal(got, [expected, expected, False, False])


def test_a_small_coarse_box_keeps_its_creases_and_a_fine_scan_is_averaged(tmp_path):
    # a 2 cm box file has 8 vertices: refined below the 1 mm feature scale, it is still not averaged
    small = tmp_path / "small_box.stl"
    trimesh.creation.box(extents=[0.02, 0.02, 0.02]).export(small)
    mesh = load_mesh(small)
    assert not any("averaged" in note for note in mesh.repairs)
    np.testing.assert_array_equal(mesh.crease_vertex, _on_box_edge(mesh.vertices, np.full(3, 0.02)))
    # a file sampled finer than the feature scale is averaged, creases with it
    fine = tmp_path / "fine_sphere.ply"
    trimesh.creation.icosphere(subdivisions=6, radius=0.035).export(fine)
    mesh = load_mesh(fine)
    assert any("averaged" in note for note in mesh.repairs) and not mesh.crease_vertex.any()


def test_a_finely_meshed_box_marks_the_band_along_its_edges(tmp_path):
    # 0.5 mm edges: normals are averaged over 1 mm, so the faces' normals turn across a band at each
    # edge; the band within 0.3 mm of an edge is marked, and nothing farther than 1.5 mm from one
    v, f = trimesh.remesh.subdivide_to_size(*_box_arrays(0.03), max_edge=5e-4)
    path = tmp_path / "fine_box.ply"
    trimesh.Trimesh(v, f).export(path)
    mesh = load_mesh(path)
    assert any("averaged" in note for note in mesh.repairs)
    gap = np.abs(np.abs(mesh.vertices) - 0.015)  # [n, 3] distance to each pair of face planes
    near = np.sort(gap, axis=1)[:, 1]  # distance to the nearest edge (second-smallest face distance)
    assert mesh.crease_vertex[near < 3e-4].all()
    assert not mesh.crease_vertex[near > 1.5e-3].any()


def _box_arrays(side: float) -> tuple[np.ndarray, np.ndarray]:
    box = trimesh.creation.box(extents=[side] * 3)
    return np.asarray(box.vertices), np.asarray(box.faces)


def test_build_tree_excludes_creases_only_when_asked(box_mesh, tmp_path):
    kept = build_tree(box_mesh, delta_g=np.pi / 5, delta_tau=box_mesh.rho)
    assert np.all(kept.leaf_of_vertex >= 0) and kept.params["exclude_creases"] is False
    tree = build_tree(
        box_mesh, delta_g=np.pi / 5, delta_tau=box_mesh.rho, exclude_creases=True, crease_margin=0.0
    )
    np.testing.assert_array_equal(tree.leaf_of_vertex < 0, box_mesh.crease_vertex)
    # the six flat faces are six developable patches once the edges no longer join them
    assert tree.monotone_counts() == {"convex": 0, "concave": 0, "developable": 6, "saddle": 0}
    tree.save(tmp_path / "tree.npz")
    assert PatchTree.load(tmp_path / "tree.npz").params["exclude_creases"] is True
    with pytest.raises(ParameterError, match="exclude_creases"):
        build_tree(box_mesh, delta_g=np.pi / 5, delta_tau=box_mesh.rho, exclude_creases="yes")


def test_build_tree_finds_the_creases_of_a_mesh_assembled_without_them(box_mesh):
    # an ObjectMesh made field by field has crease_vertex None: the tree still leaves the box's edges out
    bare = dataclasses.replace(box_mesh, crease_vertex=None)
    tree = build_tree(bare, delta_g=np.pi / 5, delta_tau=bare.rho, exclude_creases=True, crease_margin=0)
    np.testing.assert_array_equal(tree.leaf_of_vertex < 0, _on_box_edge(bare.vertices, BOX_EXTENTS))


def test_a_thin_plate_keeps_contacts_a_margin_away_from_its_rim(tmp_path):
    # 10 x 10 cm, 1 mm thick: its 1 mm side walls are one vertex row between two creases, which no
    # fingertip can press; the planner's margin (2 mm) leaves the two faces, less a 2 mm band
    extents = np.array([0.1, 0.1, 0.001])
    path = tmp_path / "plate.stl"
    trimesh.creation.box(extents=extents).export(path)
    mesh = load_mesh(path)
    tree = build_tree(mesh, delta_g=np.pi / 5, delta_tau=mesh.rho, exclude_creases=True)
    assert tree.params["crease_margin"] == 0.002
    kept = tree.leaf_of_vertex >= 0
    x = mesh.vertices
    on_face = np.abs(np.abs(x[:, 2]) - 0.0005) < 1e-7
    assert kept.sum() > 1000 and np.all(on_face[kept])  # nothing on the rim
    crease = x[_on_box_edge(x, extents)]
    nearest = np.array([np.min(np.linalg.norm(crease - v, axis=1)) for v in x])  # brute force
    np.testing.assert_array_equal(kept, nearest >= 0.002)
    plain = build_tree(mesh, delta_g=np.pi / 5, delta_tau=mesh.rho, exclude_creases=True, crease_margin=0.0)
    np.testing.assert_array_equal(plain.leaf_of_vertex < 0, mesh.crease_vertex)


def test_a_margin_that_leaves_nothing_falls_back_to_the_creases(tmp_path, caplog):
    path = tmp_path / "cube3mm.stl"
    trimesh.creation.box(extents=[0.003] * 3).export(path)  # every face point is within 1.5 mm of an edge
    mesh = load_mesh(path)
    with caplog.at_level(logging.WARNING, logger="patchtree_jax.tree"):
        tree = build_tree(mesh, delta_g=np.pi / 5, delta_tau=mesh.rho, exclude_creases=True)
    assert any("from every sharp edge" in r.getMessage() for r in caplog.records)
    assert tree.params["crease_margin"] == 0.0
    np.testing.assert_array_equal(tree.leaf_of_vertex < 0, mesh.crease_vertex)
    with pytest.raises(ParameterError, match="crease_margin"):
        build_tree(mesh, delta_g=np.pi / 5, delta_tau=mesh.rho, exclude_creases=True, crease_margin=-1.0)
    # the planner's threshold ladder builds the tree several times: the warning comes once (it came 4
    # times on a reviewer's small cone)
    from patchtree_jax.search.planner import auto_tree

    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="patchtree_jax.tree"):
        auto_tree(mesh, 3)
    assert sum("from every sharp edge" in r.getMessage() for r in caplog.records) == 1


def test_build_tree_refuses_a_mesh_of_creases_only():
    cube = trimesh.creation.box(extents=[0.05, 0.05, 0.05])  # 8 corners, no face interiors
    mesh = ObjectMesh.from_arrays(np.asarray(cube.vertices), np.asarray(cube.faces))
    assert mesh.crease_vertex.all()
    with pytest.raises(ParameterError, match="sharp crease"):
        build_tree(mesh, delta_g=np.pi / 5, delta_tau=mesh.rho, exclude_creases=True)


def test_plan_on_a_box_puts_every_contact_on_a_face(box_mesh, caplog):
    with caplog.at_level(logging.WARNING):
        res = plan(box_mesh, fingers=3, hand="none", leaf_budget=40)
    out = res.to_json()
    # the paper's quick test prunes every tuple of flat faces; the planner says so and uses the other
    assert out["params"]["rejection_requested"] == "paper" and out["params"]["rejection"] == "friction"
    assert any("friction-aware" in r.getMessage() for r in caplog.records)
    assert out["params"]["exclude_creases"] is True and out["force_closure_found"]
    points = np.array([c["point"] for c in out["contacts"]])
    normals = np.array([c["normal"] for c in out["contacts"]])
    half = BOX_EXTENTS / 2
    for p, n in zip(points, normals, strict=True):
        axis = int(np.argmax(np.abs(n)))
        face_normal = np.zeros(3)
        face_normal[axis] = np.sign(n[axis])
        np.testing.assert_allclose(n, face_normal, atol=1e-9)  # the face's own normal
        assert abs(p[axis] - face_normal[axis] * half[axis]) < 1e-7  # on that face's plane (float32 STL)
        others = np.delete(np.arange(3), axis)
        assert np.all(np.abs(p[others]) < half[others] - 1e-6)  # off its edges
    # inscribed and circumscribed 32-gon cones: Q_32(mu) <= Q <= Q_32(mu / cos(pi / 32)), float64 Qhull
    lower = reference_quality(points, normals, 0.5, box_mesh.rho, 32)
    upper = reference_quality(points, normals, 0.5 / np.cos(np.pi / 32), box_mesh.rho, 32)
    assert 0 < lower - 1e-4 <= out["quality_gstar"] <= upper + 1e-4


def test_plan_with_crease_contacts_uses_the_tree_with_creases(box_mesh):
    res = plan(box_mesh, fingers=3, hand="none", leaf_budget=40, exclude_creases=False, max_evaluations=2000)
    assert res.to_json()["params"]["exclude_creases"] is False
    assert np.all(res.tree.leaf_of_vertex[box_mesh.crease_vertex] >= 0)
