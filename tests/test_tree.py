"""Patch tree: structure, partitions, thresholds, monotone types on analytic shapes, Gauss–Bonnet,
determinism, save/load, bad input. References: closed forms, networkx graph searches, SVD, L'Huilier."""

from __future__ import annotations

import dataclasses

import networkx as nx
import numpy as np
import pytest
from tree_shapes import closed_cylinder, ellipsoid, icosphere, torus

from patchtree_jax.errors import MeshError, ParameterError
from patchtree_jax.mesh import ObjectMesh
from patchtree_jax.tree import STAGE_MONOTONE, STAGE_NORMAL, STAGE_TORQUE, PatchTree, build_tree

CONVEX, CONCAVE, DEVELOPABLE, SADDLE = 0, 1, 2, 3


@pytest.fixture(scope="module")
def sphere_mesh():
    return ObjectMesh.from_arrays(*icosphere(0.05, 3))


@pytest.fixture(scope="module")
def ellipsoid_mesh():
    return ObjectMesh.from_arrays(*ellipsoid((0.06, 0.04, 0.03), 4))


@pytest.fixture(scope="module")
def torus_mesh():
    return ObjectMesh.from_arrays(*torus(0.05, 0.02, 64, 32))


@pytest.fixture(scope="module")
def cylinder_mesh():
    return ObjectMesh.from_arrays(*closed_cylinder(0.03, 0.1, 48, 24, 8))


@pytest.fixture(scope="module")
def ellipsoid_tree(ellipsoid_mesh):
    return build_tree(ellipsoid_mesh, delta_g=np.pi / 10, delta_tau=0.01)


def _lhuilier(a, b, c):
    ea = np.arccos(np.clip(np.sum(b * c, -1), -1, 1))
    eb = np.arccos(np.clip(np.sum(c * a, -1), -1, 1))
    ec = np.arccos(np.clip(np.sum(a * b, -1), -1, 1))
    s = (ea + eb + ec) / 2
    prod = np.tan(s / 2) * np.tan((s - ea) / 2) * np.tan((s - eb) / 2) * np.tan((s - ec) / 2)
    return 4 * np.arctan(np.sqrt(np.clip(prod, 0, None)))


def _graph(mesh):
    g = nx.Graph()
    g.add_nodes_from(range(mesh.n_vertices))
    f = mesh.faces
    for a, b in ((0, 1), (1, 2), (2, 0)):
        g.add_edges_from(zip(f[:, a].tolist(), f[:, b].tolist(), strict=True))
    return g


def _check_structure(tree: PatchTree, mesh) -> None:
    n = mesh.n_vertices
    # leaves partition the non-excluded vertices
    included = np.flatnonzero(tree.leaf_of_vertex >= 0)
    leaf_sets = [tree.region(int(leaf)) for leaf in tree.leaves]
    allv = np.concatenate(leaf_sets)
    assert np.array_equal(np.sort(allv), included)
    for leaf, verts in zip(tree.leaves, leaf_sets, strict=True):
        assert np.all(tree.leaf_of_vertex[verts] == leaf)
        assert tree.innermost_vertex[leaf] in set(verts.tolist())
    assert np.array_equal(np.sort(tree.region(0)), included)
    # children partition their parent; parent pointers agree with child lists
    for node in range(tree.n_nodes):
        kids = tree.children(node)
        assert np.all(tree.parent[kids] == node)
        assert np.all(tree.depth[kids] == tree.depth[node] + 1)
        if kids.size:
            union = np.concatenate([tree.region(int(k)) for k in kids])
            assert np.array_equal(np.sort(union), np.sort(tree.region(node)))
            assert not tree.is_leaf[node]
        else:
            assert tree.is_leaf[node] and tree.region(node).size > 0
    # postorder rank against an independent recursive traversal
    order: list[int] = []

    def visit(v: int) -> None:
        for k in tree.children(v):
            visit(int(k))
        order.append(v)

    visit(0)
    expected = np.empty(tree.n_nodes, np.int64)
    expected[np.asarray(order)] = np.arange(tree.n_nodes)
    assert np.array_equal(tree.rank, expected)
    assert np.array_equal(tree.leaves, np.asarray([v for v in order if tree.is_leaf[v]]))
    # stages: root, monotone patches at depth 1, facets at depth 2, then normal/torque nodes
    assert tree.stage[0] == 0 and tree.parent[0] == -1
    assert np.all(tree.stage[tree.depth == 1] == STAGE_MONOTONE)
    assert np.all(tree.stage[tree.depth == 2] == STAGE_NORMAL)
    torque_nodes = np.flatnonzero(tree.stage == STAGE_TORQUE)
    assert np.all(np.isin(tree.stage[tree.parent[torque_nodes]], [STAGE_NORMAL, STAGE_TORQUE]))
    assert np.all(np.isfinite(tree.rect[torque_nodes]))
    assert np.all(np.isnan(tree.rect[tree.stage != STAGE_TORQUE]))
    # stage-3 nodes carry their nearest stage-2 ancestor's triangle
    for v in torque_nodes[:50]:
        a = int(tree.parent[v])
        while tree.stage[a] == STAGE_TORQUE:
            a = int(tree.parent[a])
        assert np.array_equal(tree.triangle[v], tree.triangle[a])
    assert tree.leaf_of_vertex.shape == (n,)


def _check_thresholds(tree: PatchTree, mesh, delta_g: float, delta_tau: float, max_unsplit_frac: float):
    unsplit = tree.unsplittable[tree.leaves] > 0
    assert unsplit.mean() <= max_unsplit_frac
    ok = tree.leaves[~unsplit]
    nondev = ok[tree.monotone_type[ok] != DEVELOPABLE]
    assert np.all(tree.gamma[nondev] < delta_g)
    # torque variation recomputed independently with an SVD of the centred torque matrix
    tau = np.cross(mesh.vertices, mesh.vertex_normals)
    assert np.all(tree.torque_variation[ok] <= delta_tau * (1 + 1e-9))
    compared = 0
    for leaf in ok:
        d = tau[tree.region(int(leaf))]
        d = d - d.mean(axis=0)
        if d.shape[0] < 4:
            continue
        _, sv, vt = np.linalg.svd(d, full_matrices=True)
        if not (sv[0] > 1.2 * sv[1] and sv[1] > 1.2 * sv[2]):
            continue  # near-degenerate axes: the extents depend on the choice of axes
        proj = d @ vt.T
        variation = np.linalg.norm(proj.max(axis=0) - proj.min(axis=0))
        assert tree.torque_variation[leaf] == pytest.approx(variation, rel=1e-6, abs=1e-12)
        compared += 1
    assert compared > 0 or ok.size < 20 or np.nanmax(tree.torque_variation[ok]) < 1e-6
    # the normals of each stage-2 leaf lie in (or, for merged fragments, next to) its triangle
    from patchtree_jax.sphere import containment_score

    for leaf in ok[tree.stage[ok] == STAGE_NORMAL][:100]:
        verts = tree.region(int(leaf))
        score = containment_score(mesh.vertex_normals[verts], tree.triangle[leaf][None])
        assert np.mean(score >= -1e-9) >= 0.6


@pytest.mark.parametrize("solid, facets", [("tetrahedron", 4), ("octahedron", 8), ("icosahedron", 20)])
def test_sphere_one_convex_patch_one_child_per_facet(sphere_mesh, solid, facets):
    delta_g = np.pi / 10
    tree = build_tree(sphere_mesh, delta_g=delta_g, delta_tau=0.01, solid=solid)
    assert tree.monotone_counts() == {"convex": 1, "concave": 0, "developable": 0, "saddle": 0}
    mono = np.flatnonzero(tree.stage == STAGE_MONOTONE)
    assert mono.tolist() == [1]
    assert tree.children(1).size == facets
    assert tree.n_leaves >= 4 * np.pi / delta_g
    # Gauss–Bonnet: the leaves' total curvature is 4π; independent per-face check with L'Huilier
    assert tree.gamma[tree.leaves].sum() == pytest.approx(4 * np.pi, rel=1e-9)
    n = sphere_mesh.vertex_normals[sphere_mesh.faces]
    assert _lhuilier(n[:, 0], n[:, 1], n[:, 2]).sum() == pytest.approx(4 * np.pi, rel=1e-6)
    # facet children's triangles are the solid's facets: areas 4π/F
    from patchtree_jax.sphere import triangle_solid_angle

    kids = tree.children(1)
    np.testing.assert_allclose(triangle_solid_angle(tree.triangle[kids]), 4 * np.pi / facets, rtol=1e-9)
    mono_dirs = tree.mono_dirs[tree.mono_dirs_ptr[1] : tree.mono_dirs_ptr[2]]
    assert mono_dirs.shape[0] == {4: 4, 8: 6, 20: 12}[facets]  # every vertex of the solid
    _check_structure(tree, sphere_mesh)
    _check_thresholds(tree, sphere_mesh, delta_g, 0.01, 0.02)


def test_ellipsoid_convex_and_thresholds(ellipsoid_mesh, ellipsoid_tree):
    tree = ellipsoid_tree
    assert tree.monotone_counts() == {"convex": 1, "concave": 0, "developable": 0, "saddle": 0}
    assert tree.gamma[tree.leaves].sum() == pytest.approx(4 * np.pi, rel=1e-9)
    assert np.any(tree.stage == STAGE_TORQUE)  # an ellipsoid has torques, unlike a sphere
    _check_structure(tree, ellipsoid_mesh)
    _check_thresholds(tree, ellipsoid_mesh, np.pi / 10, 0.01, 0.02)


def test_leaf_regions_connected_and_innermost_vertex(ellipsoid_mesh, ellipsoid_tree):
    tree, mesh = ellipsoid_tree, ellipsoid_mesh
    g = _graph(mesh)
    length = {e: float(np.linalg.norm(mesh.vertices[e[0]] - mesh.vertices[e[1]])) for e in g.edges}
    nx.set_edge_attributes(g, length, "w")
    for node in range(1, tree.n_nodes):
        assert nx.is_connected(g.subgraph(tree.region(node).tolist()))
    for leaf in tree.leaves[:: max(1, tree.n_leaves // 40)]:
        region = set(tree.region(int(leaf)).tolist())
        sub = g.subgraph(region)
        border = [v for v in region if any(u not in region for u in g.neighbors(v))]
        dist = nx.multi_source_dijkstra_path_length(sub, border, weight="w")
        best = max(dist.values())
        assert dist[int(tree.innermost_vertex[leaf])] == pytest.approx(best, abs=1e-12)


def test_torus_convex_outside_saddle_inside(torus_mesh):
    mesh = torus_mesh
    tree = build_tree(mesh, delta_g=np.pi / 5, delta_tau=0.01)
    counts = tree.monotone_counts()
    assert counts["convex"] == 1 and counts["saddle"] == 1 and counts["concave"] == 0
    r_xy = np.hypot(mesh.vertices[:, 0], mesh.vertices[:, 1])
    z = mesh.vertices[:, 2]
    mono_of_vertex = tree.monotone_type[_monotone_ancestor(tree)[tree.leaf_of_vertex]]
    outer = (r_xy > 0.05 + 0.005) & (np.abs(z) < 0.015)
    inner = (r_xy < 0.05 - 0.005) & (np.abs(z) < 0.015)
    assert np.all(mono_of_vertex[outer] == CONVEX)
    assert np.all(mono_of_vertex[inner] == SADDLE)
    # total absolute curvature: ∫K = 4π on the outside (K > 0) and ∫|K| = 4π on the inside (K < 0);
    # the developable bands at the top and bottom circles have K = 0
    leaves = tree.leaves
    assert tree.gamma[leaves[tree.monotone_type[leaves] == CONVEX]].sum() == pytest.approx(
        4 * np.pi, rel=0.01
    )
    assert tree.gamma[leaves[tree.monotone_type[leaves] == SADDLE]].sum() == pytest.approx(
        4 * np.pi, rel=0.01
    )
    _check_structure(tree, mesh)
    _check_thresholds(tree, mesh, np.pi / 5, 0.01, 0.02)


def _monotone_ancestor(tree: PatchTree) -> np.ndarray:
    anc = np.arange(tree.n_nodes)
    for _ in range(tree.height):
        up = tree.stage[anc] > STAGE_MONOTONE
        anc = np.where(up, tree.parent[anc], anc)
    return anc


def test_closed_cylinder_developable_side_and_caps_convex_rims(cylinder_mesh):
    mesh = cylinder_mesh
    tree = build_tree(mesh, delta_g=np.pi / 5, delta_tau=0.02)
    # side and the two flat caps are developable (K = 0), the two rims (K concentrated) are convex
    assert tree.monotone_counts() == {"convex": 2, "concave": 0, "developable": 3, "saddle": 0}
    z = mesh.vertices[:, 2]
    anc = _monotone_ancestor(tree)[tree.leaf_of_vertex]
    side = np.abs(z) < 0.05 - 1e-6
    assert np.unique(anc[side]).size == 1 and tree.monotone_type[anc[side][0]] == DEVELOPABLE
    rim = (np.abs(np.abs(z) - 0.05) < 1e-9) & (np.hypot(mesh.vertices[:, 0], mesh.vertices[:, 1]) > 0.0299)
    assert np.all(tree.monotone_type[anc[rim]] == CONVEX)
    # the side's normals lie on the equator: its facets are those the equator crosses (footnote 5),
    # and its developable nodes are refined until their spherical triangles are below delta_g
    side_patch = int(anc[side][0])
    normals_z = tree.mono_dirs[tree.mono_dirs_ptr[side_patch] : tree.mono_dirs_ptr[side_patch + 1]][:, 2]
    assert normals_z.min() < 0 < normals_z.max()
    from patchtree_jax.sphere import triangle_solid_angle

    dev_leaves = tree.leaves[
        (tree.monotone_type[tree.leaves] == DEVELOPABLE) & (tree.unsplittable[tree.leaves] == 0)
    ]
    assert np.all(triangle_solid_angle(tree.triangle[dev_leaves]) < np.pi / 5)
    _check_structure(tree, mesh)


def test_kappa_max_excludes_tight_concave_points(torus_mesh):
    mesh = torus_mesh
    # inner equator: principal curvatures -1/r (around the tube) and +1/(R - r) (around the hole)
    kappa_max = -25.0  # a fingertip of radius 4 cm cannot touch where a curvature exceeds 25 1/m
    tree = build_tree(mesh, delta_g=np.pi / 5, delta_tau=0.01, kappa_max=kappa_max)
    should = mesh.principal_curvatures.max(axis=1) > -kappa_max
    assert should.any() and not should.all()
    assert np.array_equal(tree.leaf_of_vertex < 0, should)
    r_xy = np.hypot(mesh.vertices[:, 0], mesh.vertices[:, 1])
    assert not np.any(should[r_xy > 0.055])  # nothing excluded on the convex outside
    _check_structure(tree, mesh)
    with pytest.raises(ParameterError):
        build_tree(mesh, delta_g=np.pi / 5, delta_tau=0.01, kappa_max=25.0)
    tight = dataclasses.replace(mesh, principal_curvatures=np.full_like(mesh.principal_curvatures, 100.0))
    with pytest.raises(ParameterError, match="excludes every vertex"):
        build_tree(tight, delta_g=np.pi / 5, delta_tau=0.01, kappa_max=-50.0)


def test_deterministic_and_save_load_round_trip(ellipsoid_mesh, ellipsoid_tree, tmp_path):
    again = build_tree(ellipsoid_mesh, delta_g=np.pi / 10, delta_tau=0.01)
    path = tmp_path / "tree.npz"
    ellipsoid_tree.save(path)
    loaded = PatchTree.load(path)
    for f in dataclasses.fields(PatchTree):
        a, b, c = getattr(ellipsoid_tree, f.name), getattr(again, f.name), getattr(loaded, f.name)
        if f.name == "params":
            assert a == b == c
        else:
            np.testing.assert_array_equal(a, b)
            np.testing.assert_array_equal(a, c)
            assert a.dtype == c.dtype
    assert loaded.height == ellipsoid_tree.height and loaded.n_leaves == ellipsoid_tree.n_leaves


def test_damaged_tree_files_are_refused_with_the_file_named(ellipsoid_tree, tmp_path):
    from patchtree_jax.errors import PatchTreeError

    path = tmp_path / "tree.npz"
    ellipsoid_tree.save(path)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(path.read_bytes()[:200])
    text = tmp_path / "text.npz"
    text.write_text("not a tree")
    cases = {truncated: "cannot read patch tree", text: "not a patch tree file"}
    for name, change in (
        ("child_idx", lambda a: a + 10**6),
        ("parent", lambda a: a[:2]),
        ("params_json", lambda a: np.array("{oops")),
    ):
        damaged = tmp_path / f"bad_{name}.npz"
        np.savez(damaged, **{**arrays, name: change(arrays[name])})
        cases[damaged] = "damaged patch tree file"
    for bad, message in cases.items():
        with pytest.raises(PatchTreeError, match=message) as caught:
            PatchTree.load(bad)
        assert str(bad) in str(caught.value)
    with pytest.raises(PatchTreeError, match="is a folder"):
        ellipsoid_tree.save(tmp_path)


def test_thresholds_monotone_in_leaf_count(ellipsoid_mesh):
    coarse = build_tree(ellipsoid_mesh, delta_g=np.pi / 5, delta_tau=0.02)
    fine = build_tree(ellipsoid_mesh, delta_g=np.pi / 20, delta_tau=0.005)
    assert fine.n_leaves > coarse.n_leaves
    assert fine.height >= coarse.height


def test_min_region_vertices_one_keeps_triangles_strict(ellipsoid_mesh):
    from patchtree_jax.sphere import containment_score

    tree = build_tree(ellipsoid_mesh, delta_g=np.pi / 10, delta_tau=0.01, min_region_vertices=1)
    normal_nodes = np.flatnonzero(tree.stage == STAGE_NORMAL)
    for node in normal_nodes:
        verts = tree.region(int(node))
        score = containment_score(ellipsoid_mesh.vertex_normals[verts], tree.triangle[node][None])
        assert np.all(score >= -1e-9)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"delta_g": 0.0, "delta_tau": 0.01},
        {"delta_g": -1.0, "delta_tau": 0.01},
        {"delta_g": float("nan"), "delta_tau": 0.01},
        {"delta_g": 0.5, "delta_tau": 0.0},
        {"delta_g": 0.5, "delta_tau": "0.01"},
        {"delta_g": 0.5, "delta_tau": 0.01, "solid": "cube"},
        {"delta_g": 0.5, "delta_tau": 0.01, "kappa_max": 0.0},
        {"delta_g": 0.5, "delta_tau": 0.01, "min_patch_area": 1.5},
    ],
)
def test_bad_parameters(sphere_mesh, kwargs):
    with pytest.raises(ParameterError):
        build_tree(sphere_mesh, **kwargs)


def test_mesh_without_faces(sphere_mesh):
    empty = dataclasses.replace(sphere_mesh, faces=np.zeros((0, 3), np.int64))
    with pytest.raises(MeshError):
        build_tree(empty, delta_g=0.5, delta_tau=0.01)
    bad = dataclasses.replace(sphere_mesh, vertex_normals=np.full_like(sphere_mesh.vertex_normals, np.nan))
    with pytest.raises(MeshError):
        build_tree(bad, delta_g=0.5, delta_tau=0.01)


def test_monotone_small_patch_merge(cylinder_mesh):
    from patchtree_jax.tree import curvature_class, monotone_patches
    from patchtree_jax.tree.graph import mesh_edges

    m = cylinder_mesh
    cls = curvature_class(m.gaussian_curvature, m.mean_curvature, m.rho)
    rng = np.random.default_rng(0)
    noisy = cls.copy()
    flip = rng.choice(np.flatnonzero(np.abs(m.vertices[:, 2]) < 0.04), 10, replace=False)
    noisy[flip] = SADDLE  # isolated noise vertices in the side
    edges = mesh_edges(m.faces)
    excluded = np.zeros(m.n_vertices, bool)
    patch, ptype = monotone_patches(edges, noisy, m.vertex_area, excluded, min_patch_area=0.0)
    assert ptype.size == 5 + 10
    patch, ptype = monotone_patches(edges, noisy, m.vertex_area, excluded, min_patch_area=0.002)
    assert ptype.size == 5 and np.all(ptype[patch[flip]] == DEVELOPABLE)


def test_sphere_node_curvature_equals_triangle_area():
    """On a sphere the Gauss map is the radial projection: a node's γ is the area of its triangle T_N.

    The sphere is turned by a fixed generic rotation: trimesh's icosphere is the icosahedron subdivided,
    so aligned with the solid every vertex normal on a facet edge is a tie, and ties go to the lower facet
    id (a flat face must stay in one region), which moves whole edge strips of faces to one side. (A
    sphere's principal axes are undetermined, so the solid lies in the file's axes turned by
    ``frame.SOLID_TURN_ROTVEC``: the sphere's turn must differ from that one.)"""
    from scipy.spatial.transform import Rotation

    from patchtree_jax.sphere import triangle_solid_angle

    vertices, faces = icosphere(0.05, 5)
    turn = Rotation.from_rotvec([-0.52, 0.91, 0.27]).as_matrix()
    mesh = ObjectMesh.from_arrays(vertices @ turn.T, faces)
    tree = build_tree(mesh, delta_g=np.pi / 40, delta_tau=0.01)
    assert tree.params["gauss_rotation"] != np.eye(3).tolist()
    nodes = np.flatnonzero(tree.stage == STAGE_NORMAL)
    area = triangle_solid_angle(tree.triangle[nodes])
    rel = np.abs(tree.gamma[nodes] - area) / area
    size = np.diff(tree.region_ptr)[nodes]  # the boundary-face error shrinks with the vertex count
    assert np.median(rel[size >= 100]) < 0.1 and np.max(rel[size >= 100]) < 0.2
    assert np.max(rel[size >= 300]) < 0.05
    # depth-2 facets of the icosahedron: γ = 4π/20 up to the boundary faces
    facets = tree.children(1)
    np.testing.assert_allclose(tree.gamma[facets], 4 * np.pi / 20, rtol=0.05)


def test_flat_faces_do_not_depend_on_the_last_bits_of_their_normals(tmp_path):
    """A plate written as OBJ (decimal text) and as STL (float32) has the same geometry, but its flat
    faces' normals differ by rounding (1e-16); the axes lie on the icosahedron's edges and the quadrant
    splits of collinear torques have one degenerate axis, so both are ties. Same tree either way (before
    the tie tolerance: 811 leaves from the OBJ, 140 from the STL)."""
    import trimesh

    from patchtree_jax.mesh import load_mesh

    plate = trimesh.creation.box(extents=[0.12, 0.08, 0.004])
    sizes = []
    for name in ("plate.obj", "plate.stl"):
        plate.export(tmp_path / name)
        mesh = load_mesh(tmp_path / name)
        tree = build_tree(mesh, delta_g=np.pi / 5, delta_tau=mesh.rho)
        sizes.append(np.sort(np.diff(tree.region_ptr)[tree.is_leaf]))
    np.testing.assert_array_equal(sizes[0], sizes[1])


def test_a_vertex_without_surface_around_it_gets_no_patch(ellipsoid_mesh):
    """A vertex whose faces have no area (as a degenerate refinement can leave) has a normal that is
    noise: it is left out of the tree like an unused vertex, and the others keep theirs."""
    area = np.array(ellipsoid_mesh.vertex_area)
    area[7] = 0.0
    mesh = dataclasses.replace(ellipsoid_mesh, vertex_area=area)
    tree = build_tree(mesh, delta_g=np.pi / 5, delta_tau=0.01)
    assert tree.leaf_of_vertex[7] == -1
    assert np.count_nonzero(tree.leaf_of_vertex < 0) == 1
