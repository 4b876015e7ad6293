"""The planner on meshes unlike the bundled ones, and each final bracket against an independent reference.

Writes about twenty generated meshes to a temporary folder in the formats users bring (STL, PLY, OBJ with
quads, OFF, GLB scenes): thin, long, concave, coarse, open, non-manifold, wound inside out, in
millimetres, noisy, with duplicate and degenerate faces; and files that must be refused (empty, a point
cloud, a flat square, a NaN vertex, text that is no mesh). Plans each with ``plan(hand="none")`` and
prints what happened: the warnings ``load_mesh`` and ``plan`` gave, the tree, G*'s certified bracket, and
whether that bracket agrees with a float64 Qhull bracket of the same contacts (bench_quality's Qhull loop
body, the reference the benchmarks compare against): the inscribed k-edge pyramids give Q_k(mu) <= d and
the circumscribed ones d <= Q_k(mu / cos(pi / k)), so the kernel's ``lower`` must not exceed the second
nor its ``upper`` fall below the first.

    python experiments/odd_meshes.py [--k 32] [--kernel jax|c] [--out experiments/results/odd_meshes.txt]

Exits 1 if a bracket disagrees with the reference or a mesh that must be refused is planned.
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh
from bench_quality import qhull_quality

from patchtree_jax.errors import PatchTreeError
from patchtree_jax.search import plan

REFUSED = ("empty", "pointcloud", "flat", "nan_vertex", "not_a_mesh")


def _prism(polygon: np.ndarray, height: float) -> trimesh.Trimesh:
    """A prism over a polygon that is star-shaped about its centroid (fan triangulation of the caps)."""
    n = len(polygon)
    centre = polygon.mean(axis=0)
    v = np.vstack(
        [
            np.c_[polygon, np.zeros(n)],
            np.c_[polygon, np.full(n, height)],
            [[*centre, 0.0]],
            [[*centre, height]],
        ]
    )
    i = np.arange(n)
    j = (i + 1) % n
    faces = np.concatenate(
        [
            np.c_[np.full(n, 2 * n), j, i],
            np.c_[np.full(n, 2 * n + 1), n + i, n + j],
            np.c_[i, j, n + j],
            np.c_[i, n + j, n + i],
        ]
    )
    return trimesh.Trimesh(v, faces)


def write_meshes(folder: Path, seed: int = 3) -> dict[str, Path]:
    """The test objects, written to ``folder``: name -> path."""
    c = trimesh.creation
    rng = np.random.default_rng(seed)
    paths: dict[str, Path] = {}

    def save(name: str, mesh, ext: str = "stl") -> None:
        paths[name] = folder / f"{name}.{ext}"
        mesh.export(paths[name])

    save("capsule", c.capsule(height=0.08, radius=0.02, count=[24, 24]))
    save("cone", c.cone(radius=0.03, height=0.08, sections=32))
    save("annulus", c.annulus(r_min=0.02, r_max=0.035, height=0.02, sections=48))
    save("icosahedron", c.icosahedron().apply_scale(0.04))
    save(
        "tetrahedron",
        trimesh.Trimesh(
            [[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0], [0, 0, 0.05]],
            [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        ),
        "obj",
    )
    save("plate_2mm", c.box(extents=[0.12, 0.08, 0.002]))
    save("needle_4mm", c.cylinder(radius=0.002, height=0.15, sections=16))
    save("cigar", c.icosphere(4, 1.0).apply_scale([0.09, 0.012, 0.012]))
    save("sphere_160k_faces", c.icosphere(subdivisions=7, radius=0.04), "ply")
    cubes = c.box(extents=[0.04] * 3), c.box(extents=[0.04] * 3).apply_translation([0.04, 0.04, 0.0])
    save("cubes_sharing_an_edge", trimesh.util.concatenate(cubes))
    boxes = (
        c.box(extents=[0.08, 0.02, 0.03]).apply_translation([0.04, 0.01, 0.015]),
        c.box(extents=[0.02, 0.06, 0.03]).apply_translation([0.01, 0.03, 0.015]),
    )
    save("overlapping_boxes", trimesh.util.concatenate(boxes))
    tube = c.cylinder(radius=0.03, height=0.1, sections=40)
    save("open_tube", trimesh.Trimesh(tube.vertices, tube.faces[np.abs(tube.face_normals[:, 2]) < 0.5]))
    inside_out = c.icosphere(3, 0.04)
    save("inside_out", trimesh.Trimesh(inside_out.vertices, inside_out.faces[:, ::-1]), "off")
    save("box_in_mm", c.box(extents=[60, 40, 30]))
    angles = np.linspace(0, 2 * np.pi, 11)[:-1]
    radii = np.where(np.arange(10) % 2 == 0, 0.04, 0.018)
    save("star_prism", _prism(np.c_[radii * np.cos(angles), radii * np.sin(angles)], 0.03))
    arc = np.linspace(0.05, np.pi / 2, 20)
    profile = np.vstack(
        [
            [0, -0.05],
            np.c_[0.05 * np.sin(arc), -0.05 * np.cos(arc)],
            np.c_[0.045 * np.sin(arc[::-1]), -0.045 * np.cos(arc[::-1])],
            [0, -0.045],
        ]
    )
    save("bowl", c.revolve(profile, sections=48))
    ball = c.icosphere(2, 0.03)
    messy = trimesh.Trimesh(
        np.vstack([ball.vertices, rng.normal(size=(5, 3))]),
        np.vstack([ball.faces, ball.faces[:10], [[0, 0, 1], [2, 2, 2]]]),
        process=False,
    )
    save("duplicate_and_degenerate_faces", messy, "obj")
    noisy = c.icosphere(5, 0.035)
    noisy.vertices += rng.normal(scale=0.0004, size=noisy.vertices.shape)
    save("noisy_sphere", noisy)
    scene = trimesh.Scene()
    scene.add_geometry(c.box(extents=[0.04] * 3))
    scene.add_geometry(
        c.cylinder(radius=0.01, height=0.05),
        transform=trimesh.transformations.translation_matrix([0, 0, 0.045]),
    )
    paths["glb_scene"] = folder / "glb_scene.glb"
    scene.export(paths["glb_scene"])
    corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing="ij")).reshape(3, -1).T
    quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
    lines = [f"v {x * 0.025} {y * 0.015} {z * 0.01}" for x, y, z in corners]
    paths["obj_quads"] = folder / "obj_quads.obj"
    paths["obj_quads"].write_text("\n".join(lines + [f"f {' '.join(str(k + 1) for k in q)}" for q in quads]))
    paths["empty"] = folder / "empty.stl"
    paths["empty"].write_bytes(b"")
    paths["pointcloud"] = folder / "pointcloud.ply"
    trimesh.PointCloud(rng.normal(size=(100, 3)) * 0.03).export(paths["pointcloud"])
    save(
        "flat",
        trimesh.Trimesh([[0, 0, 0], [0.05, 0, 0], [0.05, 0.05, 0], [0, 0.05, 0]], [[0, 1, 2], [0, 2, 3]]),
        "obj",
    )
    bad = c.icosphere(2, 0.03)
    vertices = bad.vertices.copy()
    vertices[3] = np.nan
    save("nan_vertex", trimesh.Trimesh(vertices, bad.faces, process=False), "ply")
    paths["not_a_mesh"] = folder / "not_a_mesh.obj"
    paths["not_a_mesh"].write_text("hello world\nv 1 2\n")
    return paths


def qhull_bracket(points: np.ndarray, normals: np.ndarray, mu: float, rho: float, k: int) -> tuple:
    """Float64 ``(Q_k(mu), Q_k(mu / cos(pi / k)))`` of contacts ``[m, 3]`` (COM frame, unit outward
    normals): the inscribed and circumscribed k-edge pyramids' least facet offsets, by bench_quality's
    per-grasp Qhull loop body (NaN where Qhull fails, so that the check fails)."""
    return tuple(
        qhull_quality(points, normals, k, friction, on_error=np.nan, rho=rho)
        for friction in (mu, mu / np.cos(np.pi / k))
    )


def finish(lines: list[str], failures: int, out: str | None) -> int:
    """Writes the table ``lines`` to ``out`` (if given); the exit status: 1 if anything failed."""
    if out:
        Path(out).write_text("\n".join(lines) + "\n")
    return 1 if failures else 0


class _Notes(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(record.getMessage())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--k", type=int, default=32, help="edges of the Qhull reference pyramids (default 32)")
    ap.add_argument("--kernel", default="jax", help="quality kernel of the planner (jax, c)")
    ap.add_argument("--out", default=None, help="also write the table to this file")
    args = ap.parse_args(argv)
    notes = _Notes()
    logging.getLogger("patchtree_jax").addHandler(notes)
    lines: list[str] = []

    def emit(text: str) -> None:
        print(text, flush=True)
        lines.append(text)

    failures = 0
    header = (
        f"{'object':<32} {'result':<8} {'faces':>7} {'t':>4} {'solid':<11} {'lower':>8} {'upper':>8} "
        f"{'conv':>5} {'Qhull in':>8} {'Qhull out':>9} {'agree':>5} {'s':>6}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        paths = write_meshes(Path(tmp))
        emit(f"# kernel {args.kernel}, hand none, 3 fingers, mu 0.5; Qhull reference k = {args.k}")
        emit(header)
        for name, path in paths.items():
            notes.lines.clear()
            t0 = time.perf_counter()
            try:
                res = plan(path, hand="none", kernel=args.kernel)
            except PatchTreeError as err:
                seconds = time.perf_counter() - t0
                ok = name in REFUSED
                failures += not ok
                emit(f"{name:<32} {'refused' if ok else 'FAILED':<8} {str(err)[:150]}  ({seconds:.1f} s)")
                continue
            seconds = time.perf_counter() - t0
            if name in REFUSED:
                failures += 1
                emit(f"{name:<32} FAILED   planned, but should have been refused")
                continue
            if not res.found:
                emit(f"{name:<32} {'no grasp':<8} {len(res.mesh.faces):>7} {res.n_leaves:>4}")
                continue
            upper, converged = res.bracket_gstar
            q_in, q_out = qhull_bracket(
                np.asarray(res.contact_point, np.float64),
                np.asarray(res.contact_normal, np.float64),
                res.mu,
                res.rho,
                args.k,
            )
            slack = 1e-5 * max(q_out, 1e-3)  # float32 rounding of the kernel's bracket
            agree = res.quality_gstar <= q_out + slack and upper >= q_in - slack
            failures += not agree
            emit(
                f"{name:<32} {'planned':<8} {len(res.mesh.faces):>7} {res.n_leaves:>4} "
                f"{res.params['solid']:<11} {res.quality_gstar:>8.5f} {upper:>8.5f} {converged!s:>5} "
                f"{q_in:>8.5f} {q_out:>9.5f} {'yes' if agree else 'NO':>5} {seconds:>6.1f}"
            )
            for note in dict.fromkeys(notes.lines):
                emit(f"{'':<34}- {note[:160]}")
    emit(f"# {failures} failure(s)")
    return finish(lines, failures, args.out)


if __name__ == "__main__":
    sys.exit(main())
