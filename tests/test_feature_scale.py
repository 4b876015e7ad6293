"""Normals and curvature at the fingertip's scale (mesh/smoothing.py, load_mesh's feature_scale).

References are analytic: a sphere's outward normal is radial and its surface is convex everywhere; the
same sphere without noise gives the tree the noisy one should come close to.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from patchtree_jax import build_tree, load_mesh
from patchtree_jax.errors import ParameterError
from patchtree_jax.mesh.smoothing import smooth_vertex_fields, smoothing_steps
from patchtree_jax.search import planner
from patchtree_jax.tree.monotone import CONVEX, curvature_class

RADIUS_M = 0.0175
NOISE_M = 5e-5  # 0.05 mm of radial noise on edges of 0.34 mm, a fine scan's situation


def _sphere_file(tmp_path, noise_m: float) -> str:
    sphere = trimesh.creation.icosphere(6, radius=RADIUS_M)  # 40,962 vertices
    rng = np.random.default_rng(7)
    sphere.vertices *= (1.0 + noise_m / RADIUS_M * rng.standard_normal(len(sphere.vertices)))[:, None]
    path = tmp_path / f"sphere_{noise_m:g}.ply"
    sphere.export(path)
    return str(path)


def _normal_error_deg(mesh) -> np.ndarray:
    radial = mesh.vertices / np.linalg.norm(mesh.vertices, axis=1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", mesh.vertex_normals, radial), -1.0, 1.0)))


def test_noisy_fine_sphere_is_convex_with_radial_normals_at_the_feature_scale(tmp_path):
    path = _sphere_file(tmp_path, NOISE_M)
    raw = load_mesh(path, feature_scale=None)
    smooth = load_mesh(path)  # default 1 mm
    assert raw.repairs == [] and "averaged over 1 mm" in smooth.repairs[-1]
    np.testing.assert_array_equal(raw.vertices, smooth.vertices)  # the surface itself is not moved
    # As measured, the noise dominates: normals 6 deg off, four vertices in five not convex.
    assert _normal_error_deg(raw).mean() > 4.0
    raw_convex = np.mean(curvature_class(raw.gaussian_curvature, raw.mean_curvature, raw.rho) == CONVEX)
    assert raw_convex < 0.3
    # At the fingertip's scale: radial normals to under a degree, most vertices convex again.
    assert _normal_error_deg(smooth).mean() < 1.0
    convex = np.mean(curvature_class(smooth.gaussian_curvature, smooth.mean_curvature, smooth.rho) == CONVEX)
    assert convex > 0.55
    k1, k2 = smooth.principal_curvatures.T
    np.testing.assert_allclose(k1 + k2, 2.0 * smooth.mean_curvature, rtol=1e-12, atol=1e-9)


def test_a_coarser_scan_noisy_at_its_own_sampling_is_averaged_over_a_few_edges(tmp_path, caplog):
    # 10,242 vertices on a 4 cm sphere (mean edge 1.7 mm, coarser than the 1 mm feature scale) with
    # 0.5 mm of radial noise: as measured, 4 vertices in 5 are creases and the normals 11 deg off.
    sphere = trimesh.creation.icosphere(5, radius=0.04)
    rng = np.random.default_rng(0)
    sphere.vertices *= (1.0 + 5e-4 / 0.04 * rng.standard_normal(len(sphere.vertices)))[:, None]
    path = tmp_path / "coarse_noisy.ply"
    sphere.export(path)
    raw = load_mesh(path, feature_scale=None)
    assert raw.crease_vertex.mean() > 0.5 and np.median(_normal_error_deg(raw)) > 8.0
    with caplog.at_level("WARNING", logger="patchtree_jax.mesh"):
        mesh = load_mesh(path)
    assert any("noisy at its own sampling" in r.getMessage() for r in caplog.records)
    assert "averaged over 2.5 mm" in mesh.repairs[-1]  # 3 edges, capped at rho / 10
    assert mesh.crease_vertex.mean() < 0.05 and np.median(_normal_error_deg(mesh)) < 4.0
    np.testing.assert_array_equal(raw.vertices, mesh.vertices)


def test_noisy_fine_sphere_gives_a_tree_near_the_clean_spheres(tmp_path):
    clean = load_mesh(_sphere_file(tmp_path, 0.0))
    noisy_raw = load_mesh(_sphere_file(tmp_path, NOISE_M), feature_scale=None)
    noisy = load_mesh(_sphere_file(tmp_path, NOISE_M))
    leaves = {
        name: build_tree(m, delta_g=math.pi / 5, delta_tau=5.0 * m.rho).n_leaves
        for name, m in (("clean", clean), ("raw", noisy_raw), ("noisy", noisy))
    }
    assert leaves["raw"] > 50 * leaves["clean"]  # the noise shatters the Gauss-map split (5,038 vs 38)
    assert leaves["noisy"] < 6 * leaves["clean"]  # 174 leaves: within the planner's leaf budget


def test_meshes_at_the_usual_resolution_are_untouched():
    # The bundled potato's mean edge is 1.8 mm, longer than the 1 mm default: nothing is averaged.
    a = load_mesh("potato")
    b = load_mesh("potato", feature_scale=None)
    assert not any("averaged" in r for r in a.repairs)
    np.testing.assert_array_equal(a.vertex_normals, b.vertex_normals)
    np.testing.assert_array_equal(a.gaussian_curvature, b.gaussian_curvature)


def test_smoothing_keeps_constant_fields_and_counts_steps():
    faces = trimesh.creation.icosphere(2).faces
    n = int(faces.max()) + 1
    area = np.random.default_rng(0).uniform(0.5, 2.0, n)
    (const,) = smooth_vertex_fields(faces, area, [np.full((n, 3), 2.5)], steps=4)
    np.testing.assert_allclose(const, 2.5, rtol=1e-14)
    assert smoothing_steps(2e-3, 1e-3) == 0 and smoothing_steps(0.5e-3, 1e-3) == 4
    assert smoothing_steps(0.5e-3, 0.0) == 0


def test_bad_feature_scale_is_refused():
    with pytest.raises(Exception, match="feature_scale"):
        load_mesh("potato", feature_scale=-1.0)


def test_plan_refuses_a_search_beyond_any_budget(monkeypatch):
    mesh = load_mesh("potato")
    monkeypatch.setattr(planner, "MAX_LEAF_TUPLES", 10)
    with pytest.raises(ParameterError, match="leaf tuples are beyond any search"):
        planner.auto_tree(mesh, 3, delta_g=math.pi / 5, delta_tau=0.5 * mesh.rho, leaf_budget=1)
