"""Loading, repair, units, refinement, mass properties and bad input (Python API and CLI)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from patchtree_jax.errors import MeshError
from patchtree_jax.mesh import ObjectMesh, load_mesh
from patchtree_jax.mesh.mass import cap_boundary_loops, is_closed

REPO = Path(__file__).resolve().parents[1]


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "patchtree_jax.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd or REPO,
        timeout=120,
    )


# ---------------------------------------------------------------------------------------- from_arrays
def test_from_arrays_takes_arrays_as_they_are() -> None:
    box = trimesh.creation.box((0.02, 0.04, 0.06))
    shift = np.array([0.3, -0.2, 0.1])
    v = np.asarray(box.vertices) + shift
    f = np.asarray(box.faces)
    mesh = ObjectMesh.from_arrays(v, f, density=500.0)
    assert np.array_equal(mesh.faces, f)
    assert np.allclose(mesh.vertices, v - shift, atol=1e-15)
    assert np.allclose(mesh.com, shift)
    assert mesh.mass == pytest.approx(500.0 * 0.02 * 0.04 * 0.06)
    # solid box: I_xx = m (b² + c²) / 12, rho² = trace / 3 / m = (a²+b²+c²)/18
    m = mesh.mass
    assert np.allclose(
        np.diag(mesh.inertia), m / 12 * np.array([0.04**2 + 0.06**2, 0.02**2 + 0.06**2, 0.02**2 + 0.04**2])
    )
    assert mesh.rho == pytest.approx(np.sqrt((0.02**2 + 0.04**2 + 0.06**2) / 18))
    assert mesh.repairs == [] and mesh.is_watertight and not mesh.boundary_vertex.any()


def test_from_arrays_keeps_duplicates_and_order() -> None:
    s = trimesh.creation.icosphere(2, radius=0.05)
    v = np.vstack([s.vertices, s.vertices[:1]])  # an unused duplicate vertex stays
    mesh = ObjectMesh.from_arrays(v, s.faces)
    assert mesh.n_vertices == len(v) and mesh.n_faces == len(s.faces)
    assert np.allclose(mesh.vertices + mesh.com, v)


@pytest.mark.parametrize(
    "vertices,faces,message",
    [
        (np.zeros((0, 3)), np.zeros((0, 3), int), "no vertices"),
        (np.eye(3), np.zeros((0, 3), int), "no faces"),
        (np.eye(3), np.array([[0, 1, 5]]), "out of range"),
        (np.array([[0, 0, 0], [1, 0, 0], [0, np.nan, 0]]), np.array([[0, 1, 2]]), "NaN"),
        (
            np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0], [1, 1, 0]]),
            np.array([[0, 1, 2], [1, 3, 2]]),
            "no volume",
        ),
        (np.ones((4, 2)), np.array([[0, 1, 2]]), "shape"),
        (np.eye(3), np.array([[0, 1, 1]]), "all 1 faces are degenerate"),  # mass was the hull's
        (np.eye(3), np.array([[True, False, True]]), "arrays of numbers, got float64 and bool"),
        (np.eye(3).astype(str), np.array([[0, 1, 2]]), "arrays of numbers, got <U"),
        (  # a Qhull error is cut to its first line
            np.array([[-0.021, 0.034, 0.0], [0.021, 0.034, 0.0], [-0.021, -0.034, 0.0]]),
            np.array([[0, 1, 2]]),
            r"^[^\n]*no volume \(convex hull failed: QH\d+[^\n]*$",
        ),
    ],
)
def test_from_arrays_rejects_bad_arrays(vertices, faces, message) -> None:
    with pytest.raises(MeshError, match=message):
        ObjectMesh.from_arrays(vertices, faces)


def test_from_arrays_rejects_inward_winding() -> None:
    s = trimesh.creation.icosphere(2, radius=0.05)
    with pytest.raises(MeshError, match="inward"):
        ObjectMesh.from_arrays(s.vertices, s.faces[:, ::-1])


def test_open_surface_mass_uses_named_closed_approximation() -> None:
    """A cylinder without caps: the capped approximation is the solid cylinder (exact here)."""
    c = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=128)
    side = np.abs(c.face_normals[:, 2]) < 0.5
    v, f = np.asarray(c.vertices), np.asarray(c.faces)[side]
    mesh = ObjectMesh.from_arrays(v, f)
    assert not mesh.is_watertight
    assert any("2 boundary loop(s) capped" in r for r in mesh.repairs)
    assert mesh.mass == pytest.approx(c.volume * 1000.0, rel=1e-9)
    assert mesh.boundary_vertex.sum() == 256


# ---------------------------------------------------------------------------------------- real meshes
def test_duck_seams_merged_missing_material_and_units(shared_meshes) -> None:
    duck = next(p for p in shared_meshes if p.name == "duck.obj")
    mesh = load_mesh(duck, refine=None)
    text = " | ".join(mesh.repairs)
    assert "duck.mtl not found" in text
    assert "10 bodies in the file" in text
    # the file's own vertex list: 2,277 entries at 2,108 distinct positions (seams store a corner twice)
    raw = trimesh.load(duck, force="mesh", process=False)
    distinct = len(np.unique(np.asarray(raw.vertices), axis=0))
    assert (len(raw.vertices), distinct) == (2277, 2108)
    assert f"merged {len(raw.vertices) - distinct} duplicate vertices" in text
    assert mesh.is_watertight and mesh.euler == 2 and mesh.n_vertices == distinct
    assert "large for a hand-held object" in text


def test_bunny_unit_report_and_scale(shared_meshes) -> None:
    bunny = next(p for p in shared_meshes if p.name == "bunny.obj")
    mesh = load_mesh(bunny, refine=None)
    assert any("1.97 m is large" in r for r in mesh.repairs)
    scaled = load_mesh(bunny, scale=0.075, refine=None)
    assert scaled.scale == 0.075
    assert any("scaled by 0.075" in r for r in scaled.repairs)
    raw_extent = np.ptp(trimesh.load(bunny, force="mesh", process=False).vertices, axis=0).max()  # 1.974674
    assert np.ptp(scaled.vertices, axis=0).max() == pytest.approx(0.075 * raw_extent, rel=1e-5)
    assert scaled.mass == pytest.approx(mesh.mass * 0.075**3, rel=1e-9)
    assert scaled.rho == pytest.approx(mesh.rho * 0.075, rel=1e-9)


def test_large_files_are_read_as_millimetres_or_centimetres(tmp_path: Path) -> None:
    s = trimesh.creation.icosphere(3, radius=40.0)  # 80 "units" across: millimetres
    s.export(tmp_path / "mm.stl")
    mesh = load_mesh(tmp_path / "mm.stl", refine=None)
    assert mesh.scale == 1e-3 and any("assumed millimetres" in r for r in mesh.repairs)
    assert np.ptp(mesh.vertices, axis=0).max() == pytest.approx(0.08, rel=1e-3)
    s = trimesh.creation.icosphere(3, radius=4.0)  # 8 units: centimetres
    s.export(tmp_path / "cm.stl")
    assert load_mesh(tmp_path / "cm.stl").scale == 1e-2


def test_units_come_from_the_object_not_from_debris_far_away(tmp_path: Path) -> None:
    sphere = trimesh.creation.icosphere(3, radius=0.04)  # 8 cm across, in metres
    stray_triangle = trimesh.Trimesh([[5.0, 0, 0], [5.01, 0, 0], [5.0, 0.01, 0]], [[0, 1, 2]])
    stray_body = trimesh.creation.icosphere(1, radius=0.001)
    stray_body.apply_translation([3.0, 0, 0])
    for name, extra in (("triangle", stray_triangle), ("body", stray_body)):
        path = tmp_path / f"{name}.obj"
        trimesh.util.concatenate([sphere, extra]).export(path)
        mesh = load_mesh(path, refine=None)
        assert mesh.scale == 1.0, name
        assert np.ptp(mesh.vertices, axis=0).max() == pytest.approx(0.08, rel=1e-3), name


@pytest.mark.parametrize("radius", [1e30, 1e-9])
def test_sizes_no_unit_makes_hand_held_are_refused(tmp_path: Path, radius: float) -> None:
    path = tmp_path / "odd.stl"  # float32: both sizes survive the file
    trimesh.creation.icosphere(2, radius=radius).export(path)
    with pytest.raises(MeshError, match="no hand-held object.*--scale"):
        load_mesh(path)
    assert load_mesh(path, scale=0.04 / radius, refine=None).scale == pytest.approx(0.04 / radius)


def test_an_explicit_scale_to_a_large_size_is_reported(tmp_path: Path) -> None:
    trimesh.creation.box(extents=[60.0, 40.0, 30.0]).export(tmp_path / "mm.stl")  # millimetres
    mesh = load_mesh(tmp_path / "mm.stl", scale=1.0, refine=None)
    assert any("60 m (scale 1) is large for a hand-held object" in r for r in mesh.repairs)


def test_bottle_sheet_dropped_and_closed(shared_meshes) -> None:
    bottle = next(p for p in shared_meshes if p.name == "bottle.stl")
    mesh = load_mesh(bottle, refine=None)
    assert any("dropped body" in r and "sheet" in r for r in mesh.repairs)
    assert mesh.is_watertight and mesh.euler == 2 and mesh.n_vertices == 66


def test_mug_obj_handle_holes_filled_and_united(shared_meshes) -> None:
    mug = next(p for p in shared_meshes if p.name == "mug.obj")
    mesh = load_mesh(mug, refine=None)
    text = " | ".join(mesh.repairs)
    assert "filled 2 small holes" in text and "united 2" in text
    assert mesh.is_watertight and mesh.euler == 0  # genus 1: the handle
    raw = load_mesh(mug, repair=False, refine=None)
    assert not raw.is_watertight
    assert any("boundary loop(s) capped" in r or "convex hull" in r for r in raw.repairs)


def test_milk_t_junctions_resolved(shared_meshes) -> None:
    milk = next(p for p in shared_meshes if p.name == "milk.stl")
    mesh = load_mesh(milk, refine=None)
    assert any("T-junctions" in r for r in mesh.repairs)
    assert mesh.is_watertight and mesh.euler == 2
    # a carton: its volume matches Qhull's convex hull closely (convex but for the gable seam)
    hull = trimesh.convex.convex_hull(mesh.vertices)
    assert mesh.mass / 1000 == pytest.approx(hull.volume, rel=0.05)


def test_every_real_mesh_loads_closed_with_refinement(shared_meshes) -> None:
    for path in shared_meshes:
        mesh = load_mesh(path)
        assert mesh.n_vertices >= 3000, path.name
        assert any("Loop subdivision" in r for r in mesh.repairs), path.name
        assert mesh.is_watertight, (path.name, mesh.repairs)
        assert np.all(np.isfinite(mesh.gaussian_curvature)) and np.all(np.isfinite(mesh.mean_curvature))
        assert np.allclose(np.linalg.norm(mesh.vertex_normals, axis=1), 1.0)
        assert mesh.mass > 0 and mesh.rho > 0
        # normals outward: mean of n . (x - com) over the surface is positive
        assert np.sum(np.einsum("ij,ij->i", mesh.vertex_normals, mesh.vertices) * mesh.vertex_area) > 0


# ---------------------------------------------------------------------------------------- refinement
def test_loop_refinement_keeps_cube_creases_and_converges_on_sphere() -> None:
    from patchtree_jax.mesh.refine import loop_subdivide, refine_mesh

    box = trimesh.creation.box((0.05, 0.05, 0.05))
    v, f, steps = refine_mesh(np.asarray(box.vertices), np.asarray(box.faces), min_vertices=3000)
    assert steps == 5 and len(v) >= 3000
    assert np.allclose(np.ptp(v, axis=0), 0.05)  # creases and corners kept: still the same cube
    assert trimesh.Trimesh(v, f).volume == pytest.approx(0.05**3, rel=1e-12)
    # smooth Loop step on an icosphere equals trimesh's Loop subdivision
    s = trimesh.creation.icosphere(1)
    ours, _ = loop_subdivide(np.asarray(s.vertices), np.asarray(s.faces), crease_angle_deg=180.0)
    ref, _ = trimesh.remesh.subdivide_loop(s.vertices, s.faces, iterations=1)
    assert np.allclose(np.sort(np.linalg.norm(ours, axis=1)), np.sort(np.linalg.norm(ref, axis=1)))


def test_loop_refinement_of_a_fan_over_a_concave_cap_keeps_every_triangle() -> None:
    """An L-shaped prism whose caps are fans from a convex corner: Loop's edge mask put the edge point
    of the diagonal to the concave corner on the line of the next crease, so refinement made 512
    zero-area faces whose vertex normals were noise (a contact there scored 40 % too high). Coplanar
    regions are now split 1-to-4 (midpoints, vertices kept): the analytic volume, no sliver, no fold."""
    from trimesh.creation import extrude_triangulation

    from patchtree_jax.mesh.refine import refine_mesh

    outline = np.array([[0, 0], [0.08, 0], [0.08, 0.02], [0.02, 0.02], [0.02, 0.06], [0, 0.06]])
    prism = extrude_triangulation(outline, np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]]), 0.03)
    prism.merge_vertices()
    v, f, steps = refine_mesh(np.asarray(prism.vertices), np.asarray(prism.faces), min_vertices=3000)
    assert steps == 5
    refined = trimesh.Trimesh(v, f, process=False)
    assert refined.volume == pytest.approx((0.08 * 0.02 + 0.02 * 0.04) * 0.03, rel=1e-12)
    area = refined.area_faces
    assert area.min() > 0.1 * np.median(area)
    bottom = np.all(np.abs(v[f][:, :, 2]) < 1e-12, axis=1)  # faces of the cap at z = 0
    assert bottom.sum() > 100 and np.all(refined.face_normals[bottom] @ [0, 0, -1] > 1 - 1e-9)


def test_refine_arguments(tmp_path: Path) -> None:
    s = trimesh.creation.icosphere(2, radius=0.05)
    s.export(tmp_path / "s.ply")
    assert load_mesh(tmp_path / "s.ply", refine=None).n_vertices == 162
    assert load_mesh(tmp_path / "s.ply", refine=2000).n_vertices == 2562
    edge = load_mesh(tmp_path / "s.ply", refine=0.004)
    assert (
        np.linalg.norm(edge.vertices[edge.faces[:, 1]] - edge.vertices[edge.faces[:, 0]], axis=1).max()
        <= 0.004
    )
    with pytest.raises(MeshError, match="refine"):
        load_mesh(tmp_path / "s.ply", refine="lots")


# ---------------------------------------------------------------------------------------- bad input
def _bad_files(tmp: Path) -> dict[str, Path]:
    rng = np.random.default_rng(0)
    files = {}
    (tmp / "garbage.stl").write_bytes(rng.integers(0, 256, 3000, dtype=np.uint8).tobytes())
    files["garbage"] = tmp / "garbage.stl"
    (tmp / "text.ply").write_text("hello world\n")
    files["unreadable"] = tmp / "text.ply"
    (tmp / "empty.obj").write_text("")
    files["empty"] = tmp / "empty.obj"
    (tmp / "comments.obj").write_text("# no geometry\n")
    files["no_faces"] = tmp / "comments.obj"
    (tmp / "nan.obj").write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    files["nan"] = tmp / "nan.obj"
    (tmp / "inf.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 inf 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\n")
    files["inf"] = tmp / "inf.obj"
    (tmp / "degenerate.obj").write_text(
        "v 0 0 0\nv 0.1 0 0\nv 0.2 0 0\nv 0.3 0 0\nf 1 2 3\nf 1 2 4\nf 2 3 4\n"
    )
    files["degenerate"] = tmp / "degenerate.obj"
    (tmp / "flat.obj").write_text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0.1 0.1 0\nf 1 2 3\nf 2 4 3\n")
    files["no_volume"] = tmp / "flat.obj"
    files["missing"] = tmp / "does_not_exist.obj"
    trimesh.creation.icosphere(2, radius=0.04).export(tmp / "whole.stl")
    whole = (tmp / "whole.stl").read_bytes()
    (tmp / "truncated.stl").write_bytes(whole[: len(whole) // 2 + 7])
    files["truncated"] = tmp / "truncated.stl"
    trimesh.creation.icosphere(2, radius=0.04).export(tmp / "sphere.ply")
    (tmp / "ply_named.stl").write_bytes((tmp / "sphere.ply").read_bytes())
    files["other_format"] = tmp / "ply_named.stl"
    (tmp / "ascii_garbage.stl").write_text("solid part\nthis is no list of triangles\n")
    files["ascii_garbage"] = tmp / "ascii_garbage.stl"
    corners = "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0 0 0.05\n"
    (tmp / "zero_index.obj").write_text(corners + "f 1 3 2\nf 1 2 4\nf 0 4 3\nf 2 3 4\n")
    files["zero_index"] = tmp / "zero_index.obj"
    header = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nend_header\n"
    (tmp / "header_only.ply").write_text(header + "0\n1\n2\n3\n")
    files["incomplete_ply"] = tmp / "header_only.ply"
    return files


EXPECTED = {
    "garbage": "not a whole binary STL",
    "truncated": r"announces 320 triangles \(16084 bytes\), the file has 8049 bytes \(truncated",
    "other_format": "not a whole binary STL",
    "unreadable": "cannot read",
    "empty": "empty",
    "no_faces": "no triangle mesh",
    "nan": "NaN or infinite",
    "inf": "NaN or infinite",
    "degenerate": "degenerate",
    "no_volume": "no volume",
    "missing": "not found",
    "ascii_garbage": "not a readable ASCII STL: it begins with 'solid' but no 'facet' follows",
    "zero_index": r"line 7: a face names vertex 0 \(OBJ counts vertices from 1\)",
    "incomplete_ply": "no 'y' field",
}


def test_bad_input_python_exceptions(tmp_path: Path) -> None:
    for kind, path in _bad_files(tmp_path).items():
        with pytest.raises(MeshError, match=EXPECTED[kind]) as info:
            load_mesh(path)
        assert str(path) in str(info.value), kind
        assert info.value.path == str(path)


@pytest.mark.parametrize("suffix", [".stl", ".obj"])
def test_unreadable_file_is_a_mesh_error(tmp_path: Path, suffix: str, monkeypatch, capsys) -> None:
    """A file without read permission (as a user other than root meets it): an .stl gave "internal error:
    PermissionError" from the size check, exit 1. Now one line naming the file and the problem, exit 2.
    The refusal is simulated (chmod does not stop root, who runs these tests)."""
    import builtins

    from patchtree_jax.cli import main

    path = tmp_path / f"locked{suffix}"
    trimesh.creation.icosphere(2, radius=0.04).export(path)
    real_open = builtins.open

    def refusing_open(file, *args, **kwargs):
        if Path(str(file)) == path:
            raise PermissionError(13, "Permission denied", str(file))
        return real_open(file, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", refusing_open)
    with pytest.raises(MeshError, match="cannot read the file.*Permission denied") as info:
        load_mesh(path)
    assert info.value.path == str(path)
    assert main(["inspect", str(path), "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and "Permission denied" in err[0], err


@pytest.mark.parametrize("in_process", [False, True])
def test_bad_input_cli_one_line_no_traceback_no_output(tmp_path: Path, capsys, in_process: bool) -> None:
    """Every kind in-process through ``cli.main``; four kinds also in a fresh interpreter."""
    from patchtree_jax.cli import main

    files = _bad_files(tmp_path)
    kinds = list(files) if in_process else ["missing", "garbage", "nan", "no_volume"]
    for kind in kinds:
        path = files[kind]
        png = tmp_path / f"{kind}.png"
        args = ["inspect", str(path), "--json", "--png", str(png)]
        if in_process:
            code = main(args)
            captured = capsys.readouterr()
            stdout, stderr = captured.out, captured.err
        else:
            out = cli(*args)
            code, stdout, stderr = out.returncode, out.stdout, out.stderr
        assert code == 2, kind
        lines = stderr.strip().splitlines()
        assert len(lines) == 1, (kind, stderr)
        assert str(path) in lines[0] and "Traceback" not in stderr, kind
        assert stdout == "", kind
        assert not png.exists(), kind
        assert not list(tmp_path.glob(f".{kind}.png*")), kind


def test_cli_output_into_a_closed_pipe_is_no_traceback(tmp_path: Path) -> None:
    """`patchtree inspect ... --json | head -c 100`: the reader closes the pipe before the result is
    written. That was a BrokenPipeError traceback on stderr, exit 1; now nothing on stderr, exit 141 (128 +
    SIGPIPE, as the shell reports `cat big | head`)."""
    import os

    path = tmp_path / "s.stl"
    trimesh.creation.icosphere(2, radius=0.04).export(path)
    read_end, write_end = os.pipe()
    os.close(read_end)  # a reader that is gone
    try:
        argv = [sys.executable, "-m", "patchtree_jax.cli", "inspect", str(path), "--json"]
        done = subprocess.run(argv, stdout=write_end, stderr=subprocess.PIPE, text=True, cwd=REPO, timeout=99)
    finally:
        os.close(write_end)
    assert done.returncode == 141, done.stderr
    assert "Traceback" not in done.stderr and "BrokenPipe" not in done.stderr, done.stderr


# ---------------------------------------------------------------------------------------- inspect CLI
FIELDS = (
    "n_vertices",
    "n_faces",
    "watertight",
    "euler",
    "bodies",
    "extents",
    "mass",
    "com",
    "rho",
    "repairs",
)


def test_inspect_json_on_real_meshes(shared_meshes, capsys) -> None:
    from patchtree_jax.cli import main

    for path in shared_meshes:
        assert main(["inspect", str(path), "--json"]) == 0, path.name
        data = json.loads(capsys.readouterr().out)
        for field in FIELDS:
            assert field in data, (path.name, field)
        c = data["curvature"]
        assert (
            c["gaussian_1_per_m2"]["min"] <= c["gaussian_1_per_m2"]["median"] <= c["gaussian_1_per_m2"]["max"]
        )
        total = c["area_fraction_K_positive"] + c["area_fraction_K_negative"] + c["area_fraction_K_zero"]
        assert total == pytest.approx(1.0)
        if data["watertight"]:
            assert c["total_angle_defect_over_2pi"] == pytest.approx(data["euler"], abs=1e-6)
    bunny = next(p for p in shared_meshes if p.name == "bunny.obj")
    out = cli("inspect", str(bunny), "--json")
    assert out.returncode == 0 and json.loads(out.stdout)["n_vertices"] > 3000
    assert "large for a hand-held object" in out.stderr and str(bunny) in out.stderr


def test_inspect_bundled_name_and_png(tmp_path: Path) -> None:
    png = tmp_path / "mug.png"
    out = cli("inspect", "mug", "--json", "--png", str(png))
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["euler"] == 0 and data["watertight"] and data["bodies"] == 1
    assert data["repairs"] == []
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from matplotlib.image import imread

    image = imread(png)
    assert image.shape[1] > 1.5 * image.shape[0]  # two panels side by side


def test_cap_boundary_loops_closes_an_open_cup() -> None:
    c = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=64)
    keep = c.face_normals[:, 2] < 0.5  # drop the top cap
    v, f, k = cap_boundary_loops(np.asarray(c.vertices), np.asarray(c.faces)[keep])
    assert k == 1 and is_closed(f, len(v))


def test_faces_that_do_not_share_their_vertices(tmp_path):
    """A torus stored with its corners per triangle: ``from_arrays`` refuses it (its surface would be cut
    into separate triangles: no volume, every vertex on a boundary), and ``load_mesh(repair=False)``
    reads the STL with exactly coincident corners shared, giving the torus's volume (analytic, 2 pi^2
    R r^2, to the tessellation's 2 %) and its curvature."""
    import trimesh

    from patchtree_jax.errors import MeshError
    from patchtree_jax.mesh import ObjectMesh, load_mesh

    big, small = 0.05, 0.02
    torus = trimesh.creation.torus(big, small, major_sections=48, minor_sections=24)
    soup = torus.vertices[torus.faces].reshape(-1, 3)
    with pytest.raises(MeshError, match="without sharing their vertices"):
        ObjectMesh.from_arrays(soup, np.arange(len(soup)).reshape(-1, 3))
    path = tmp_path / "torus.stl"
    torus.export(path)
    mesh = load_mesh(path, repair=False, refine=None)
    assert mesh.n_vertices == len(torus.vertices)
    assert mesh.mass == pytest.approx(1000.0 * 2 * np.pi**2 * big * small**2, rel=0.02)
    outer = np.linalg.norm(mesh.vertices[:, :2], axis=1) > big + 0.9 * small  # the outer equator
    np.testing.assert_allclose(mesh.mean_curvature[outer], -0.5 * (1 / small + 1 / (big + small)), rtol=0.1)
    with pytest.raises(MeshError, match="density"):
        ObjectMesh.from_arrays(torus.vertices, torus.faces, density=float("inf"))
    with pytest.raises(MeshError, match="refine"):
        load_mesh(path, refine=-5)


def test_an_obj_face_past_the_vertices_is_named_as_the_file_counts(tmp_path: Path) -> None:
    """OBJ counts vertices from 1: ``f 1 3 99`` on 4 vertices names vertex 99, not NumPy's 0-based 98."""
    path = tmp_path / "badidx.obj"
    corners = "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0 0 0.05\n"
    path.write_text(corners + "f 1 2 3\nf 1 2 4\nf 1 3 99\nf 2 3 4\n")
    with pytest.raises(MeshError, match=r"badidx\.obj.*names vertex 99, counting from 1 .* of 4 vertices"):
        load_mesh(path)


@pytest.mark.parametrize(
    ("text", "line"),
    [
        (b"f 0 1 2\n", 1),
        (b"v 0 0 0\nvn 0 0 1\nf 1 2 3\nf 1 0 2\n", 4),
        (b"f 10 1 2\nf 1/0/3 2 3\n", None),  # 10; a texture index 0 is no vertex
        (b"f 1 2 0/4/5\n", 1),
        (b"f 1 2 00", 1),
        (b"f 1 2 3 0\r\n", 1),
        (b"  f\t1\t-0\t3", 1),
        (b"f -1 -2 -3\nvn 0 0 1\n", None),
        (b"f 1 2 3 # 0 \n", None),
        (b"fo 0 1\n", None),
    ],
)
def test_obj_zero_index_line(text: bytes, line: int | None) -> None:
    from patchtree_jax.mesh.load import obj_zero_index_line

    assert obj_zero_index_line(text) == line


def test_an_explicit_scale_below_a_fingertip_is_reported(tmp_path: Path) -> None:
    path = tmp_path / "ball.stl"
    trimesh.creation.icosphere(3, radius=0.04).export(path)
    mesh = load_mesh(path, scale=0.05)  # 4 mm across
    assert any("smaller than a fingertip" in note for note in mesh.repairs)
    assert not any("fingertip" in note for note in load_mesh(path).repairs)


def test_an_open_surface_is_warned_about_where_it_is_loaded(tmp_path: Path, caplog) -> None:
    """An open cylinder plans without a word on stderr unless load_mesh says it: its mass is that of
    the surface with the holes capped, and contacts may fall on the rims."""
    tube = trimesh.creation.cylinder(0.03, 0.1, sections=64)
    tube = trimesh.Trimesh(tube.vertices, tube.faces[np.abs(tube.face_normals[:, 2]) < 0.5])
    tube.export(tmp_path / "tube.stl")
    with caplog.at_level("WARNING"):
        mesh = load_mesh(tmp_path / "tube.stl")
    assert not mesh.is_watertight
    assert any("open surface" in r.getMessage() and "open rims" in r.getMessage() for r in caplog.records)
    # 64 sections: 128 rim edges (two loops), multiplied by the refinement's edge splits
    assert any(re.search(r"open surface \(\d+ boundary edges\)", r.getMessage()) for r in caplog.records)
    caplog.clear()
    trimesh.creation.icosphere(3, radius=0.04).export(tmp_path / "ball.stl")
    with caplog.at_level("WARNING"):
        load_mesh(tmp_path / "ball.stl")
    assert not any("open surface" in r.getMessage() for r in caplog.records)


def test_bodies_touching_along_an_edge_are_called_closed_but_not_a_manifold(tmp_path: Path, caplog) -> None:
    """Two cubes sharing an edge (used by four faces) bound a volume and have no rim: the warning names
    the shared edges, not open rims."""
    a = trimesh.creation.box(extents=[0.04] * 3)
    b = trimesh.creation.box(extents=[0.04] * 3)
    b.apply_translation([0.04, 0.04, 0.0])
    trimesh.util.concatenate([a, b]).export(tmp_path / "cubes.stl")
    with caplog.at_level("WARNING"):
        mesh = load_mesh(tmp_path / "cubes.stl", refine=None)
    assert not mesh.is_watertight
    messages = [r.getMessage() for r in caplog.records]
    assert not any("open rims" in m for m in messages), messages
    # the shared edge is one edge of each cube's 12-triangle surface: a single edge used by 4 faces
    assert any("not a manifold (1 edge shared by more than two faces)" in m for m in messages), messages
    assert mesh.mass > 0
