"""Each repair of ``load_mesh`` on synthetic broken meshes, checked against what the mesh should be."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from patchtree_jax.mesh import load_mesh
from patchtree_jax.mesh.repair import remove_degenerate_faces, winding_number

R = 0.04


def sphere(subdivisions: int = 3, radius: float = R, centre=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    s.apply_translation(centre)
    return s


def save(tmp_path: Path, name: str, vertices: np.ndarray, faces: np.ndarray) -> Path:
    path = tmp_path / name
    trimesh.Trimesh(vertices, faces, process=False).export(path)
    return path


def joined(repairs: list[str]) -> str:
    return " | ".join(repairs)


def test_inward_mesh_is_reversed(tmp_path: Path) -> None:
    s = sphere()
    mesh = load_mesh(save(tmp_path, "inward.ply", s.vertices, s.faces[:, ::-1]), refine=None)
    assert "reversed 1 inward-facing bodies" in joined(mesh.repairs)
    assert mesh.mass == pytest.approx(1000 * s.volume, rel=1e-6)
    radial = mesh.vertices / np.linalg.norm(mesh.vertices, axis=1, keepdims=True)
    assert np.all(np.einsum("ij,ij->i", radial, mesh.vertex_normals) > 0.99)
    assert np.all(mesh.mean_curvature < 0)


def test_inconsistent_winding_is_fixed(tmp_path: Path) -> None:
    s = sphere()
    faces = s.faces.copy()
    faces[:10] = faces[:10, ::-1]
    mesh = load_mesh(save(tmp_path, "mixed.ply", s.vertices, faces), refine=None)
    assert "flipped 10 faces" in joined(mesh.repairs)
    assert np.array_equal(mesh.faces, s.faces)
    assert mesh.is_watertight


def test_duplicate_faces_and_unreferenced_vertices(tmp_path: Path) -> None:
    s = sphere()
    vertices = np.vstack([s.vertices, [[1.0, 1.0, 1.0], [2.0, 2.0, 2.0]]])
    faces = np.vstack([s.faces, s.faces[:5], s.faces[5:7, ::-1]])
    mesh = load_mesh(save(tmp_path, "dup.ply", vertices, faces), refine=None)
    text = joined(mesh.repairs)
    assert "removed 7 duplicate faces" in text and "removed 2 unreferenced vertices" in text
    assert mesh.n_faces == len(s.faces) and mesh.is_watertight


def test_small_hole_filled_large_hole_left(tmp_path: Path) -> None:
    s = sphere(4)
    # small hole: the fan around one vertex
    hole = np.any(s.faces == 0, axis=1)
    mesh = load_mesh(save(tmp_path, "hole.ply", s.vertices, s.faces[~hole]), refine=None)
    assert "filled 1 small holes" in joined(mesh.repairs)
    assert mesh.is_watertight and mesh.euler == 2
    assert mesh.mass == pytest.approx(1000 * s.volume, rel=1e-3)
    # large hole: a hemisphere cut by the plane z = 0 (rim perimeter 2 pi R > half the extent)
    t = np.linspace(0.0, np.pi / 2, 40)
    open_half = trimesh.creation.revolve(np.c_[R * np.cos(t), R * np.sin(t)], sections=64)
    hemi = load_mesh(save(tmp_path, "hemi.ply", open_half.vertices, open_half.faces), refine=None)
    text = joined(hemi.repairs)
    assert "left 1 larger or non-simple holes open" in text
    assert "boundary loop(s) capped" in text  # the closed approximation used for mass
    assert not hemi.is_watertight and hemi.boundary_vertex.any()
    # the rim is planar (z = 0), so capping is exact: trimesh's divergence-theorem volume of
    # the open surface about an origin in that plane is the same solid's
    assert hemi.mass == pytest.approx(1000 * open_half.volume, rel=1e-6)
    assert hemi.com[2] == pytest.approx(3 * R / 8, rel=0.01)  # solid hemisphere: 3R/8
    assert hemi.mass == pytest.approx(1000 * 2 / 3 * np.pi * R**3, rel=0.01)


def test_debris_and_enclosed_bodies_dropped(tmp_path: Path) -> None:
    big = sphere(3)
    debris = sphere(1, radius=0.0005, centre=(0.2, 0, 0))
    inner = sphere(2, radius=0.01, centre=(0.005, 0, 0))
    parts = [big, debris, inner]
    mesh = load_mesh(_export_many(tmp_path, parts), refine=None)
    text = joined(mesh.repairs)
    assert "debris" in text and "enclosed by body" in text
    assert mesh.n_faces == len(big.faces)
    assert mesh.mass == pytest.approx(1000 * big.volume, rel=1e-6)


def _export_many(tmp_path: Path, parts: list[trimesh.Trimesh]) -> Path:
    path = tmp_path / "many.ply"
    trimesh.util.concatenate(parts).export(path)
    return path


def test_overlapping_bodies_united_volume_matches_lens_formula(tmp_path: Path) -> None:
    """Two overlapping spheres: the union's volume by inclusion–exclusion with the lens formula."""
    r, d = 0.03, 0.04
    a, b = sphere(4, radius=r), sphere(4, radius=r, centre=(d, 0, 0))
    mesh = load_mesh(_export_many(tmp_path, [a, b]), refine=None)
    assert "united 2 overlapping closed bodies" in joined(mesh.repairs)
    assert mesh.is_watertight and mesh.euler == 2
    lens = np.pi * (4 * r + d) * (2 * r - d) ** 2 / 12  # intersection of two balls
    exact = 2 * a.volume - lens  # a.volume: the polyhedral ball (within 0.1% of 4/3 pi r^3)
    assert mesh.mass / 1000 == pytest.approx(exact, rel=2e-3)
    # no vertex of the union lies inside either ball
    # no vertex of the union lies inside either ball (polyhedral balls: within 1% of r)
    points = mesh.vertices + mesh.com
    assert np.linalg.norm(points, axis=1).min() > 0.99 * r
    assert np.linalg.norm(points - [d, 0, 0], axis=1).min() > 0.99 * r
    # and the winding number of the union at the two centres is 1
    assert np.allclose(
        winding_number(mesh.vertices, mesh.faces, np.array([[0, 0, 0], [d, 0, 0]]) - mesh.com), 1
    )


def test_scene_with_two_meshes_becomes_one(tmp_path: Path) -> None:
    scene = trimesh.Scene()
    scene.add_geometry(sphere(3), node_name="a")
    scene.add_geometry(sphere(3, centre=(0.2, 0.0, 0.0)), node_name="b")
    path = tmp_path / "scene.glb"
    scene.export(path)
    mesh = load_mesh(path, refine=None)
    assert "scene with 2 meshes merged into one" in joined(mesh.repairs)
    assert "2 separate closed bodies" in joined(mesh.repairs)
    assert mesh.mass == pytest.approx(2 * 1000 * sphere(3).volume, rel=1e-6)
    assert mesh.com[0] == pytest.approx(0.1, abs=1e-9)


def test_off_and_obj_formats(tmp_path: Path) -> None:
    s = sphere(3)
    for suffix in (".off", ".obj", ".stl", ".ply"):
        path = tmp_path / f"s{suffix}"
        s.export(path)
        mesh = load_mesh(path, refine=None)
        assert mesh.n_vertices == len(s.vertices), suffix
        assert mesh.mass == pytest.approx(1000 * s.volume, rel=1e-6), suffix


def test_t_junction_sliver_is_resolved_into_a_closed_surface() -> None:
    """A tetrahedron whose edge (0,1) carries a midpoint vertex 4 joined by a zero-area sliver."""
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0.5, 0, 0]], dtype=float) * 0.05
    faces = np.array(
        [
            [0, 2, 1],  # bottom, holds the long edge (1, 0) undivided
            [0, 4, 3],
            [4, 1, 3],  # front face already split at 4
            [0, 1, 4],  # the sliver (collinear), holding (0, 1) opposite the bottom's (1, 0)
            [1, 2, 3],
            [0, 3, 2],
        ]
    )
    out_v, out_f, notes = remove_degenerate_faces(v, faces, area_tolerance=1e-20)
    assert any("T-junction" in n for n in notes)
    mesh = trimesh.Trimesh(out_v, out_f, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume == pytest.approx(0.05**3 / 6)
    assert len(out_f) == 6


def test_negative_and_zero_scale_rejected(tmp_path: Path) -> None:
    from patchtree_jax.errors import MeshError

    path = save(tmp_path, "s.ply", sphere().vertices, sphere().faces)
    for bad in (0.0, -1.0, float("nan"), "big"):
        with pytest.raises(MeshError, match="scale must be a positive"):
            load_mesh(path, scale=bad)


def test_no_repair_keeps_file_arrays(tmp_path: Path) -> None:
    s = sphere()
    faces = np.vstack([s.faces, s.faces[:3]])
    mesh = load_mesh(save(tmp_path, "raw.ply", s.vertices, faces), repair=False, refine=None)
    assert mesh.n_faces == len(faces)
    assert np.allclose(mesh.vertices + mesh.com, s.vertices)
