"""Plan JSON maps back to the user's file: ``object_frame`` (file, scale, com_in_file) and each contact's
``point_in_file``, checked against the file's own geometry (a sphere stored off-centre, in millimetres)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree
from test_plan import QhullQuality
from test_sim_cli import demo_plan_json

from patchtree_jax.commands.shake import _optimal_from_json
from patchtree_jax.mesh import ObjectMesh, asset_path, load_mesh
from patchtree_jax.search import auto_tree, plan
from patchtree_jax.search.planner import object_frame_json
from patchtree_jax.sim.demo_grasp import closed_hand_sphere_grasp, sphere_scene

CENTRE_MM = np.array([50.0, 50.0, 50.0])
RADIUS_MM = 30.0


def _sphere_file(path, subdivisions: int):
    """A sphere of RADIUS_MM centred at CENTRE_MM, stored in millimetres; returns the file's vertices."""
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions, radius=RADIUS_MM)
    sphere.apply_translation(CENTRE_MM)
    sphere.export(path)
    return np.asarray(trimesh.load(path, process=False).vertices, dtype=np.float64)


def _plan_json(mesh: ObjectMesh) -> dict:
    tree, _, _ = auto_tree(mesh, 3, leaf_budget=30)
    result = plan(mesh, fingers=3, tree=tree, evaluator=QhullQuality(0.5, mesh.rho), hand="none")
    return json.loads(json.dumps(result.to_json()))


@pytest.mark.parametrize("scale", [None, 0.002])
def test_point_in_file_is_a_point_of_the_files_sphere(tmp_path, scale):
    path = tmp_path / "sphere_mm.ply"
    file_vertices = _sphere_file(path, subdivisions=5)  # 10242 vertices: load_mesh does not refine it
    mesh = load_mesh(path, scale=scale)  # None: millimetres inferred (extent 60)
    out = _plan_json(mesh)
    frame = out["object_frame"]
    assert frame["file"] == str(path) and "asset" not in frame
    assert frame["scale"] == pytest.approx(1e-3 if scale is None else scale)
    np.testing.assert_allclose(frame["com_in_file"], CENTRE_MM, atol=1e-3)  # the sphere's centre, mm
    assert "point / scale + com_in_file" in frame["note"]
    assert len(out["contacts"]) == 3
    nearest, _ = cKDTree(file_vertices).query([c["point_in_file"] for c in out["contacts"]])
    for c, gap in zip(out["contacts"], nearest, strict=True):
        p = np.asarray(c["point_in_file"])
        assert np.linalg.norm(p - CENTRE_MM) == pytest.approx(RADIUS_MM, abs=1e-4)  # on the file's sphere
        assert gap < 1e-4  # a vertex of the file itself (mm)
        # the object-frame point (m) and the file point agree through the stated formula
        np.testing.assert_allclose(
            np.asarray(c["point"]) / frame["scale"] + frame["com_in_file"], p, rtol=0, atol=1e-9
        )
        # the vertex field indexes the mesh the plan ran on (repaired, refined)
        np.testing.assert_allclose(mesh.vertices[c["vertex"]], c["point"])
        # the normal is the same in the file's axes: radial from the file's centre
        np.testing.assert_allclose(c["normal"], (p - CENTRE_MM) / RADIUS_MM, atol=1e-3)


def test_point_in_file_of_a_refined_mesh_lies_just_inside_the_files_sphere(tmp_path):
    path = tmp_path / "coarse_mm.ply"
    _sphere_file(path, subdivisions=2)  # 162 vertices: Loop-subdivided by load_mesh, which shrinks it
    mesh = load_mesh(path)
    assert any("Loop subdivision" in line for line in mesh.repairs)
    out = _plan_json(mesh)
    for c in out["contacts"]:
        r = np.linalg.norm(np.asarray(c["point_in_file"]) - CENTRE_MM)
        assert 0.95 * RADIUS_MM < r <= RADIUS_MM + 1e-6  # inside, within the refinement's shrinkage


def test_object_frame_of_arrays_and_of_a_bundled_object():
    s = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    mesh = ObjectMesh.from_arrays(s.vertices + [0.1, 0.0, 0.0], s.faces)
    frame = object_frame_json(mesh)
    assert frame["file"] is None and frame["scale"] == 1.0
    np.testing.assert_allclose(frame["com_in_file"], [0.1, 0.0, 0.0], atol=1e-9)
    pebble = load_mesh("pebble")
    frame = object_frame_json(pebble)
    assert frame["asset"] == "pebble" and frame["file"].endswith("pebble.ply")
    assert frame["scale"] == pebble.scale
    np.testing.assert_allclose(np.asarray(frame["com_in_file"]) * frame["scale"], pebble.com)
    # and the centre of mass of the file's own solid, by trimesh (pebble.ply is closed, in metres)
    raw = trimesh.load(asset_path("pebble"), process=False)
    assert raw.is_watertight and frame["scale"] == 1.0
    size = np.ptp(raw.vertices, axis=0).max()
    np.testing.assert_allclose(frame["com_in_file"], raw.center_mass, atol=2e-4 * size)


@pytest.mark.parametrize("new_keys", [False, True])
def test_shake_reads_plan_files_with_and_without_the_object_frame(tmp_path, new_keys):
    grasp = closed_hand_sphere_grasp(sphere_scene(0.03, 0.1))
    data = demo_plan_json(grasp)
    if new_keys:
        data["object_frame"] = {"file": "sphere.ply", "scale": 1e-3, "com_in_file": [50.0, 50.0, 50.0]}
        for c in data["contacts"]:
            c["point_in_file"] = (np.asarray(c["point"]) / 1e-3 + 50.0).tolist()
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(data))
    loaded, mu = _optimal_from_json(str(path))
    np.testing.assert_allclose(loaded.points, grasp.points)  # the object-frame points, not the file's
    assert mu == 0.5
