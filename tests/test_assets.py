"""Bundled assets: clean closed 2-manifolds at real sizes, deterministic generator, inspect on each."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from patchtree_jax.errors import MeshError
from patchtree_jax.mesh import ASSET_NAMES, asset_path, load_mesh
from patchtree_jax.mesh.repair import face_components

REPO = Path(__file__).resolve().parents[1]


def test_every_asset_is_a_clean_closed_manifold_at_real_size() -> None:
    sizes = {"pebble": 0.06, "potato": 0.09, "mouse": 0.11, "bottle": 0.20, "mug": 0.115, "cup": 0.09}
    for name in ASSET_NAMES:
        mesh = load_mesh(asset_path(name))
        assert mesh.repairs == [], (name, mesh.repairs)
        assert mesh.is_watertight, name
        assert len(np.unique(face_components(mesh.faces, mesh.n_vertices))) == 1, name
        assert 3000 <= mesh.n_vertices <= 12000, name
        expected_euler = 0 if name in ("mug", "torus") else 2
        assert mesh.euler == expected_euler, name
        extent = np.ptp(mesh.vertices, axis=0).max()
        if name in sizes:
            assert extent == pytest.approx(sizes[name], rel=0.15), name
        # manifold3d agrees that it is a valid manifold of the right genus
        import manifold3d

        man = manifold3d.Manifold(
            manifold3d.Mesh64(
                vert_properties=np.array(mesh.vertices, order="C"),
                tri_verts=np.array(mesh.faces, dtype=np.uint64, order="C"),
            )
        )
        assert man.status() == manifold3d.Error.NoError, name
        assert man.genus() == (1 if name in ("mug", "torus") else 0), name
        assert man.volume() == pytest.approx(mesh.mass / 1000.0, rel=1e-9), name


def test_asset_path_errors() -> None:
    with pytest.raises(MeshError, match="unknown bundled object"):
        asset_path("teapot")


def test_generator_is_deterministic(tmp_path: Path) -> None:
    out = subprocess.run(
        [
            sys.executable,
            str(REPO / "assets" / "generate_assets.py"),
            "--out",
            str(tmp_path),
            "potato",
            "pebble",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    import trimesh

    for name in ("potato", "pebble"):
        fresh = trimesh.load(tmp_path / f"{name}.ply", process=False)
        shipped = trimesh.load(asset_path(name), process=False)
        # same topology; coordinates equal up to libm rounding on another machine
        assert np.array_equal(fresh.faces, shipped.faces), name
        assert np.allclose(fresh.vertices, shipped.vertices, rtol=0, atol=1e-12), name


def test_inspect_every_asset_json(capsys) -> None:
    from patchtree_jax.cli import main

    for name in ASSET_NAMES:
        assert main(["inspect", name, "--json", "--no-refine"]) == 0, name
        data = json.loads(capsys.readouterr().out)
        assert data["watertight"] and data["bodies"] == 1 and data["repairs"] == []
        assert data["curvature"]["total_angle_defect_over_2pi"] == pytest.approx(data["euler"], abs=1e-6)


def test_load_mesh_resolves_bundled_names() -> None:
    mesh = load_mesh("cup")
    assert mesh.source == str(asset_path("cup"))
    with pytest.raises(MeshError, match="file not found"):
        load_mesh("no_such_object_or_file.obj")


def test_assets_enclose_their_inside_once() -> None:
    """Winding number 1 just inside and 0 just outside the surface (outward, no overlapping sheets)."""
    from patchtree_jax.mesh.repair import winding_number

    for name in ASSET_NAMES:
        mesh = load_mesh(asset_path(name))
        v, f = mesh.vertices, mesh.faces
        edge = np.linalg.norm(v[f[:, 1]] - v[f[:, 0]], axis=1).mean()
        pick = np.linspace(0, mesh.n_vertices - 1, 24).astype(int)
        offset = 0.2 * edge * mesh.vertex_normals[pick]
        both = winding_number(v, f, np.vstack([v[pick] - offset, v[pick] + offset]))
        inside, outside = both[:24], both[24:]
        assert np.allclose(inside, 1.0, atol=1e-6), name
        assert np.allclose(outside, 0.0, atol=1e-6), name
