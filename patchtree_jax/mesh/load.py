"""``load_mesh``: read a mesh file (anything trimesh reads), repair it, fix its units, refine it.

Order of operations, each change reported as one line in ``ObjectMesh.repairs``:

1. read (OBJ, STL, PLY, OFF, GLB/GLTF, ...); a scene or several geometries become one mesh;
   a missing material file is ignored (geometry only);
2. units: ``scale`` if given; otherwise a largest extent over 2 m means the file is not in
   metres: 2–20 units are read as centimetres (x 0.01), 20 and more as millimetres
   (x 0.001); reported in ``repairs`` and logged as a warning on stderr (pass ``scale`` to
   override). Extents between 0.5 and 2 m are kept but reported as unusually large;
3. repairs (``repair=True``): merge duplicate vertices (texture seams), drop degenerate and
   duplicate faces, keep the bodies that make the object (report the dropped ones; an enclosed
   body wound against its encloser is a cavity: out of the surface, its volume out of the mass
   properties), make the winding consistent and outward, fill small holes (perimeter up to half the largest
   extent, e.g. where a handle meets a wall; an open cup's rim stays open), unite
   overlapping closed bodies (manifold3d);
4. refinement (``refine="auto"``: meshes under 3000 vertices are Loop-subdivided, with sharp
   creases kept, until they have at least 3000); ``refine`` may also be a vertex count (int),
   a maximum edge length in metres (float), or ``None``/``False`` for none. Cone points (angle
   defect above :data:`patchtree_jax.mesh.refine.CORNER_DEFECT_RAD`) stay fixed too. A volume
   change over ``REFINE_VOLUME_WARN_PERCENT`` is reported and logged as a warning;
5. ``ObjectMesh.from_arrays``: centre-of-mass frame, mass properties, curvature;
6. feature scale (``feature_scale``, default 1 mm, at most a tenth of rho): on a mesh whose mean edge
   is shorter than it, normals and curvature are averaged over that radius
   (:mod:`patchtree_jax.mesh.smoothing`), so that scanner noise below a fingertip's scale does not
   shatter the patch tree; the vertices stay where they are. A file refined in step 4 is averaged only
   if its own mean edge was already shorter: the noise is in the file's vertices, and a coarse file
   subdivided below the scale has none (its sharp edges stay sharp, ``crease_vertex``).
"""

from __future__ import annotations

import dataclasses
import logging
import os
import re
from pathlib import Path

import numpy as np
import trimesh

from patchtree_jax.errors import MeshError
from patchtree_jax.mesh import repair as rp
from patchtree_jax.mesh.assets import ASSET_NAMES, asset_path
from patchtree_jax.mesh.creases import spread_crease_vertices
from patchtree_jax.mesh.mass import cap_boundary_loops, signed_volume, surface_defects
from patchtree_jax.mesh.object_mesh import (
    ObjectMesh,
    degenerate_area,
    require_face_area,
    validate_arrays,
)
from patchtree_jax.mesh.refine import loop_subdivide, refine_mesh
from patchtree_jax.mesh.smoothing import mean_edge_length, smooth_vertex_fields, smoothing_steps
from patchtree_jax.plan_options import FEATURE_SCALE_M

HOLE_PERIMETER = 0.5
"""Holes with a perimeter up to this fraction of the largest extent are filled."""

log = logging.getLogger("patchtree_jax.mesh")

AUTO_REFINE_BELOW = 3000
"""``refine="auto"`` subdivides meshes with fewer vertices than this (until they have as many)."""

MAX_METRES = 2.0
"""A largest extent above this (in file units) means the file is not in metres."""

LARGE_METRES = 0.5
"""Objects larger than this (m) are reported as unusually large for a hand-held object."""

SMALL_METRES = 0.005
"""Objects scaled (``scale=``) to less than this (m) are reported as too small for a hand's fingertips."""

REFINE_VOLUME_WARN_PERCENT = 3.0
"""A refinement that changes the enclosed volume by more than this (percent) is warned about: the mass,
centre of mass and rho then follow a surface noticeably other than the file's."""

NOISY_CREASE_FRACTION = 0.5
"""A mesh with more of its vertices on creases than this is noisy at its sampling scale (``load_mesh``)."""

NOISY_EDGES = 3.0
"""Such a mesh has its normals averaged over this many of the file's mean edges (or the feature scale)."""

MIN_METRES = 1e-4
"""A largest extent below this (in file units) is no hand-held object in any unit inferred."""


def _missing_materials(path: Path) -> list[str]:
    if path.suffix.lower() != ".obj":
        return []
    try:
        with open(path, "rb") as handle:
            head = handle.read(1 << 20).decode("utf-8", errors="replace")
    except OSError:
        return []
    names = re.findall(r"^\s*mtllib\s+(.+?)\s*$", head, flags=re.MULTILINE)
    return [name for name in names if not (path.parent / name).is_file()]


def _check_stl_size(path: Path, name: str) -> None:
    """MeshError for a binary STL whose size is not what its header's triangle count says (truncated, or
    another format named .stl). A file whose start reads as ASCII STL (``solid`` ... ``facet``) passes."""
    size = path.stat().st_size
    with open(path, "rb") as handle:
        head = handle.read(1024)
    ascii_start = head.lstrip().lower().startswith(b"solid")
    if ascii_start and b"facet" in head.lower():
        return  # ASCII STL (a binary header may also begin with "solid": then the size decides)
    count = int(np.frombuffer(head[80:84], dtype="<u4")[0]) if size >= 84 else -1
    if ascii_start and b"\0" not in head and size != 84 + 50 * count:
        raise MeshError("not a readable ASCII STL: it begins with 'solid' but no 'facet' follows", name)
    if size < 84:
        raise MeshError(f"not an STL file: {size} bytes, shorter than a binary STL's 84-byte header", name)
    if size != 84 + 50 * count:
        raise MeshError(
            f"not a whole binary STL: its header announces {count} triangles ({84 + 50 * count} bytes), the "
            f"file has {size} bytes (truncated, or another format named .stl)",
            name,
        )


_OBJ_ZERO_FACE = re.compile(rb"[ \t]*f[ \t](?:[^\n#]*?[ \t])?[+-]?0+(?=[/ \t\r\n]|$)")
"""An OBJ face line (from its start) with a vertex index 0: OBJ counts from 1, and from -1 backwards."""


def obj_zero_index_line(data: bytes) -> int | None:
    """The line (counting from 1) of the first face of OBJ text ``data`` that names vertex 0, or None.
    Vectorised: only the lines with a ``0`` token and a face's or a blank's first byte reach the regex."""
    a = np.frombuffer(data + b"\n", dtype=np.uint8)
    zero = np.flatnonzero(a[1:] == ord("0")) + 1
    after = np.isin(a[np.minimum(zero + 1, a.size - 1)], np.frombuffer(b"/ \t\r\n", np.uint8))
    before = np.isin(a[zero - 1], np.frombuffer(b" \t0+-", np.uint8))
    zero = zero[after & before]
    if zero.size == 0:
        return None
    newlines = np.flatnonzero(a == ord("\n"))
    lines = np.unique(np.searchsorted(newlines, zero))  # 0-based lines holding a candidate
    starts = np.where(lines > 0, newlines[np.maximum(lines - 1, 0)] + 1, 0)
    first = a[starts]
    keep = (first == ord("f")) | (first == ord(" ")) | (first == ord("\t"))
    for line, start in zip(lines[keep], starts[keep], strict=True):
        if _OBJ_ZERO_FACE.match(data[start : newlines[line]]):
            return int(line) + 1
    return None


def _check_obj_indices(path: Path, name: str) -> None:
    """MeshError for an OBJ face that names vertex 0, which OBJ does not have (readers take it for the
    last vertex, or the one before the first)."""
    line = obj_zero_index_line(path.read_bytes())
    if line is not None:
        raise MeshError(f"line {line}: a face names vertex 0 (OBJ counts vertices from 1)", name)


def read_mesh_file(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Read a mesh file into raw arrays (vertices ``[n,3]`` as stored, faces ``[f,3]``).

    Raises:
        MeshError: missing, unreadable, not a triangle mesh, or empty.
    """
    p = Path(path)
    name = str(path)
    if not p.exists():
        raise MeshError("file not found", name)
    if not p.is_file():
        raise MeshError("not a file", name)
    if p.stat().st_size == 0:
        raise MeshError("the file is empty (0 bytes)", name)
    try:  # an unreadable .stl otherwise escaped the size check below as an internal PermissionError
        with open(p, "rb") as handle:
            handle.read(1)
    except OSError as error:
        raise MeshError(f"cannot read the file ({error.strerror or error})", name) from None
    if p.suffix.lower() == ".stl":
        _check_stl_size(p, name)
    if p.suffix.lower() == ".obj":
        _check_obj_indices(p, name)
    notes: list[str] = []
    trimesh_log = logging.getLogger("trimesh")
    level = trimesh_log.level
    trimesh_log.setLevel(logging.CRITICAL)
    try:
        loaded = trimesh.load(name, process=False)
    except IndexError as error:  # trimesh indexes the vertex array with the faces as read
        raise MeshError(f"faces refer to vertices the file does not have ({_index_error_text(error, p)})",
                        name) from None  # fmt: skip
    except KeyError as error:  # a header without the data it announces (a PLY's vertex elements)
        what = f"no {error} field (incomplete header or data)"
        raise MeshError(f"cannot read the file as a mesh: {what}", name) from None
    except Exception as error:  # trimesh raises many types on bad files
        raise MeshError(f"cannot read the file as a mesh ({type(error).__name__}: {error})", name) from None
    finally:
        trimesh_log.setLevel(level)
    for missing in _missing_materials(p):
        notes.append(f"material file {missing} not found: ignored (geometry only)")
    if isinstance(loaded, trimesh.Scene):
        geometries = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh) and len(g.faces)]
        if not geometries:
            raise MeshError(
                f"the file holds no triangle mesh readable as {p.suffix or 'a mesh'} (empty, points or lines "
                "only, or another format under this name)",
                name,
            )
        if len(geometries) > 1:
            notes.append(f"scene with {len(geometries)} meshes merged into one")
        mesh = trimesh.util.concatenate(geometries)
    elif isinstance(loaded, trimesh.Trimesh):
        mesh = loaded
    else:
        raise MeshError(f"the file holds no triangle mesh (got {type(loaded).__name__})", name)
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces)
    if len(vertices) == 0 or len(faces) == 0:
        raise MeshError("the mesh is empty (no vertices or no faces)", name)
    return vertices, faces, notes


def _object_extent(vertices: np.ndarray, faces: np.ndarray, extent: float, area_tol: float) -> float:
    """Largest extent (file units) of the bodies that repair keeps (``select_bodies``: no debris, sheets
    or enclosed parts), for the units: a stray triangle metres away must not rescale the object.
    ``extent``: of all vertices, returned as it is when it is small enough not to matter."""
    if extent <= LARGE_METRES:  # the object is no larger: metres whichever bodies stay
        return extent
    v, f, _ = rp.merge_duplicate_vertices(vertices, faces, tolerance=1e-6 * extent)
    v, f, _ = rp.remove_degenerate_faces(v, f, area_tolerance=area_tol)
    v, f = rp.select_bodies(v, f)[:2]
    used = np.unique(f)
    return float(np.ptp(v[used], axis=0).max()) if used.size else extent


def infer_scale(extent: float, name: str = "") -> tuple[float, str | None]:
    """Scale factor for a file whose object's largest extent is ``extent`` file units, and the note.

    Raises:
        MeshError: where no unit gives a hand-held size (over ``MAX_METRES`` as millimetres, or under
            ``MIN_METRES`` as metres): only ``scale=`` can say what the file means.
    """
    if extent * 1e-3 > MAX_METRES or extent < MIN_METRES:
        raise MeshError(
            f"largest extent {extent:.4g} (file units) is no hand-held object in metres, centimetres or "
            "millimetres: pass --scale/scale= to say what the units are",
            name,
        )
    if extent > 20.0:
        return 1e-3, (
            f"largest extent {extent:.4g} is over {MAX_METRES:g} m: assumed millimetres, scaled by 0.001 "
            "(pass --scale/scale= to override)"
        )
    if extent > MAX_METRES:
        return 1e-2, (
            f"largest extent {extent:.4g} is over {MAX_METRES:g} m: assumed centimetres, scaled by 0.01 "
            "(pass --scale/scale= to override)"
        )
    if extent > LARGE_METRES:
        return 1.0, (
            f"largest extent {extent:.3g} m is large for a hand-held object: kept in metres as stored "
            "(pass --scale/scale= if the file is in other units)"
        )
    return 1.0, None


def _index_error_text(error: IndexError, path: Path) -> str:
    """NumPy's out-of-bounds message as the file numbers its vertices: an OBJ counts from 1 (its face
    ``f 1 3 99`` on 4 vertices reads "index 98 is out of bounds" in NumPy's 0-based terms)."""
    found = re.search(r"index (-?\d+) is out of bounds for axis 0 with size (\d+)", str(error))
    if found is None:
        return str(error)
    index, size = int(found.group(1)), int(found.group(2))
    if path.suffix.lower() == ".obj" and index >= 0:
        return f"a face names vertex {index + 1}, counting from 1 as OBJ does, of {size} vertices"
    if path.suffix.lower() == ".obj":
        return f"a face names vertex {index}, counting back from the last one, of {size} vertices"
    return f"a face names vertex {index}, counting from 0, of {size} vertices"


def load_mesh(
    path: str | os.PathLike[str],
    *,
    scale: float | None = None,
    repair: bool = True,
    density: float = 1000.0,
    refine: str | int | float | bool | None = "auto",
    feature_scale: float | None = FEATURE_SCALE_M,
) -> ObjectMesh:
    """Load, repair, scale and refine a mesh file into an :class:`ObjectMesh` (metres, COM frame).

    Args:
        path: any format trimesh reads, or the name of a bundled object (``"mug"``) when no
            file of that name exists.
        scale: factor applied to the file's coordinates; None infers it (see module docstring).
        repair: run the repairs (merge, degenerate/duplicate faces, bodies, winding, holes, union).
        density: kg/m³.
        refine: "auto", a minimum vertex count (int), a maximum edge length in m (float),
            or None/False.
        feature_scale: m; on a mesh whose mean edge is shorter, normals and curvature are averaged
            over this radius (capped at rho / 10); None or 0 keeps them as measured.

    Raises:
        MeshError: naming the file and the problem (missing, unreadable, empty, NaN/inf,
            all faces degenerate, no volume, bad scale).
    """
    if not Path(path).exists() and str(path) in ASSET_NAMES:
        path = asset_path(str(path))
    name = str(path)
    if feature_scale is not None and not (
        isinstance(feature_scale, int | float | np.integer | np.floating)
        and np.isfinite(feature_scale)
        and feature_scale >= 0
    ):
        raise MeshError(f"feature_scale must be a non-negative length in metres, got {feature_scale!r}", name)
    unit_note = None
    vertices, faces, notes = read_mesh_file(path)
    vertices, faces = validate_arrays(vertices, faces, name)
    extent = float(np.ptp(vertices, axis=0).max())
    if not extent > 0:
        raise MeshError("all vertices coincide (zero extent)", name)
    area_tol = degenerate_area(extent)
    require_face_area(vertices, faces, area_tol, name)
    if scale is not None:
        try:
            factor = float(scale)
        except (TypeError, ValueError):
            raise MeshError(f"scale must be a positive number, got {scale!r}", name) from None
        if not (np.isfinite(factor) and factor > 0):
            raise MeshError(f"scale must be a positive number, got {scale}", name)
        if factor != 1.0:
            notes.append(f"scaled by {factor:g} (as requested)")
    else:
        factor, unit_note = infer_scale(_object_extent(vertices, faces, extent, area_tol), name)
        if unit_note:
            notes.append(unit_note)
    vertices = vertices * factor
    extent *= factor
    area_tol *= factor**2
    cavity: list[tuple[np.ndarray, np.ndarray]] = []  # inward-wound walls of hollows (select_bodies)
    if repair:
        n_file_bodies = 0
        if len(vertices) < 3 * len(faces):  # faces share vertices: bodies in the file mean something
            n_file_bodies = int(rp.face_components(faces, len(vertices)).max()) + 1

        def count_bodies(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[str]]:
            n = int(rp.face_components(f, len(v)).max()) + 1
            if n_file_bodies > 1 and n != n_file_bodies:
                return (
                    v,
                    f,
                    [f"{n_file_bodies} bodies in the file as stored, {n} after merging duplicate vertices"],
                )
            if max(n, n_file_bodies) > 1:
                return v, f, [f"{max(n, n_file_bodies)} bodies in the file"]
            return v, f, []

        def keep_bodies(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[str]]:
            v, f, body_notes, _, walls = rp.select_bodies(v, f)
            if len(walls):
                used, inverse = np.unique(walls, return_inverse=True)
                cavity.append((v[used], inverse.reshape(-1, 3)))
            return v, f, body_notes

        steps = [
            lambda v, f: rp.merge_duplicate_vertices(v, f, tolerance=1e-6 * extent),
            lambda v, f: rp.remove_degenerate_faces(v, f, area_tolerance=area_tol),
            rp.remove_duplicate_faces,
            rp.remove_unreferenced_vertices,
            count_bodies,
            keep_bodies,
            rp.remove_unreferenced_vertices,
            rp.orient_outward,
            lambda v, f: rp.fill_small_holes(v, f, max_perimeter=HOLE_PERIMETER * extent),
            rp.unite_bodies,
            rp.remove_unreferenced_vertices,
        ]
        for step in steps:
            vertices, faces, step_notes = step(vertices, faces)
            notes.extend(step_notes)
    else:  # no repair; but a format that stores corners per triangle (STL) is read with them shared
        vertices, faces, step_notes = rp.merge_duplicate_vertices(vertices, faces, tolerance=0.0)
        notes.extend(step_notes)
    if len(faces) == 0:
        raise MeshError("no faces left after repair", name)
    if scale is not None:  # the units are the caller's; the size is that of the bodies repair kept
        size = float(np.ptp(vertices[np.unique(faces)], axis=0).max())
        if size > LARGE_METRES:
            unit_note = f"largest extent {size:.3g} m (scale {factor:g}) is large for a hand-held object"
            notes.append(unit_note)
        elif size < SMALL_METRES:
            unit_note = (
                f"largest extent {size:.3g} m (scale {factor:g}) is smaller than a fingertip: check the scale"
            )
            notes.append(unit_note)
    file_edge = mean_edge_length(vertices, faces)  # the file's own sampling, where any noise is
    vertices, faces, refine_notes, steps = _refine(vertices, faces, refine, name)
    notes.extend(refine_notes)
    for line in refine_notes[1:]:
        log.warning("%s: %s", name, line)
    hollow = None
    if cavity:
        hollow = cavity[0]
        for _ in range(steps):  # refined as the outer surface was, so that the shell's volume is consistent
            hollow = loop_subdivide(*hollow)
    mesh = ObjectMesh.from_arrays(
        vertices, faces, density=density, repairs=notes, source=name, scale=factor, cavity=hollow
    )
    if feature_scale:
        mesh = at_feature_scale(mesh, float(feature_scale), sampling_edge_m=file_edge)
        share = float(np.mean(mesh.crease_vertex)) if mesh.crease_vertex is not None else 0.0
        if share > NOISY_CREASE_FRACTION:
            # Noise at the file's own sampling: the one-ring rule flags nearly every vertex, and the
            # normals are noise. They are averaged over a few of the file's edges instead.
            averaged = at_feature_scale(mesh, max(float(feature_scale), NOISY_EDGES * file_edge))
            what = averaged.repairs[-1] if averaged is not mesh else "left as measured (no room to average)"
            line = (
                f"{share:.0%} of the vertices lay on creases: the surface is noisy at its own sampling, or "
                f"faceted (low-poly: too coarse for curvature; mean edge {file_edge * 1e3:.2g} mm); {what}"
            )
            mesh = dataclasses.replace(averaged, repairs=[*mesh.repairs, line])
            log.warning("%s: %s", name, line)
    if unit_note:
        log.warning("%s: %s", name, unit_note)
    if not mesh.is_watertight:  # said where a plan is made, not only in inspect's repairs
        log.warning("%s: %s", name, _not_closed_warning(mesh))
    return mesh


def _not_closed_warning(mesh: ObjectMesh) -> str:
    """The stderr line for a surface that is not closed: open rims, or a closed surface that is not a
    manifold (bodies touching along edges, where a contact has no single normal)."""
    defects = surface_defects(mesh.faces, len(mesh.vertices))
    if defects.boundary_edges:
        opened = next((note for note in mesh.repairs if note.startswith("open surface")), "open surface")
        opened = opened.replace("open surface", f"open surface ({defects})", 1)
        return f"{opened}; contacts may fall on its open rims"
    return f"closed, but not a manifold ({defects}); contacts on those edges have no single normal"


def at_feature_scale(
    mesh: ObjectMesh, radius_m: float, *, sampling_edge_m: float | None = None
) -> ObjectMesh:
    """``mesh`` with normals and curvature averaged over ``min(radius_m, rho / 10)`` where its mean
    edge is shorter than that (:mod:`patchtree_jax.mesh.smoothing`); otherwise ``mesh`` itself.

    ``sampling_edge_m``: the mean edge of the file before refinement, where ``load_mesh`` refined it. The
    averaging is for noise in the file's vertices; a coarse file refined below the feature scale has none
    (Loop subdivision adds smooth points), so it is left as it is, sharp edges included.
    """
    radius = min(radius_m, 0.1 * mesh.rho)
    if sampling_edge_m is not None and smoothing_steps(sampling_edge_m, radius) == 0:
        return mesh
    edge = mean_edge_length(mesh.vertices, mesh.faces)
    steps = smoothing_steps(edge, radius)
    if steps == 0:
        return mesh
    normals, gauss, mean = smooth_vertex_fields(
        mesh.faces,
        mesh.vertex_area,
        [mesh.vertex_normals, mesh.gaussian_curvature, mesh.mean_curvature],
        steps,
    )
    averaged = normals  # unit normals averaged, not normalised: their spread marks sharp edges
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.where(length > 0, normals / np.where(length > 0, length, 1.0), mesh.vertex_normals)
    disc = np.sqrt(np.maximum(mean * mean - gauss, 0.0))
    note = (
        f"normals and curvature averaged over {radius * 1e3:.2g} mm ({steps} one-ring steps; mean edge "
        f"{edge * 1e3:.2g} mm is finer than the fingertip's feature scale)"
    )
    return dataclasses.replace(
        mesh,
        vertex_normals=normals,
        gaussian_curvature=gauss,
        mean_curvature=mean,
        principal_curvatures=np.stack([mean - disc, mean + disc], axis=1),
        crease_vertex=spread_crease_vertices(averaged),
        repairs=[*mesh.repairs, note],
    )


def _refine(
    vertices: np.ndarray, faces: np.ndarray, refine: str | int | float | bool | None, name: str
) -> tuple[np.ndarray, np.ndarray, list[str], int]:
    """Refined vertices and faces, the notes (what was done; then a warning where the volume changed by
    more than ``REFINE_VOLUME_WARN_PERCENT``) and the number of Loop steps."""
    if refine is None or refine is False:
        return vertices, faces, [], 0
    min_vertices = None
    max_edge = None
    if refine == "auto" or refine is True:
        if len(vertices) >= AUTO_REFINE_BELOW:
            return vertices, faces, [], 0
        min_vertices = AUTO_REFINE_BELOW
    elif isinstance(refine, bool | str):
        raise MeshError(
            f"refine must be 'auto', a vertex count, an edge length or None, got {refine!r}", name
        )
    elif isinstance(refine, int | np.integer):
        if refine < 0:
            raise MeshError(f"refine vertex count must be non-negative, got {refine}", name)
        min_vertices = int(refine)
    elif isinstance(refine, float):
        if not refine > 0:
            raise MeshError(f"refine edge length must be positive, got {refine}", name)
        max_edge = float(refine)
    else:
        raise MeshError(
            f"refine must be 'auto', a vertex count, an edge length or None, got {refine!r}", name
        )
    before_v = len(vertices)
    volume_before = _volume(vertices, faces)
    v, f, steps = refine_mesh(vertices, faces, min_vertices=min_vertices, max_edge_length=max_edge)
    if steps == 0:
        return vertices, faces, [], 0
    change = (_volume(v, f) / volume_before - 1.0) * 100.0 if volume_before > 0 else float("nan")
    notes = [
        f"refined for curvature: {steps} Loop subdivision step(s) with creases above 40 deg and cone points "
        f"kept sharp, {before_v} -> {len(v)} vertices (volume change {change:+.2f}%)"
    ]
    if abs(change) > REFINE_VOLUME_WARN_PERCENT:
        notes.append(
            f"refinement changed the volume by {change:+.1f}% (more than {REFINE_VOLUME_WARN_PERCENT:g}%): "
            "the subdivided surface rounds off the file's facets and its edges under 40 deg (a coarse mesh "
            "of a curved surface, or a faceted object); mass, centre of mass and rho are the refined "
            "surface's: load without refinement (--no-refine, refine=None) to keep the file's surface"
        )
    return v, f, notes, steps


def _volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    v, f, _ = cap_boundary_loops(vertices, faces)
    return signed_volume(v, f)
