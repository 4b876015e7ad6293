"""Repairs of triangle soups as users bring them; each returns arrays plus one line per change.

Every function is pure: ``(vertices [n,3], faces [f,3], ...) -> (vertices, faces, notes)``,
``notes`` a list of human-readable lines (empty when nothing was changed).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import trimesh
from scipy.sparse.csgraph import connected_components

from patchtree_jax.mesh.mass import (
    cap_boundary_loops,
    edge_use_counts,
    is_closed,
    signed_volume,
    unique_sorted,
)

Notes = list[str]


def merge_duplicate_vertices(
    vertices: np.ndarray, faces: np.ndarray, *, tolerance: float
) -> tuple[np.ndarray, np.ndarray, Notes]:
    """Merge vertices within ``tolerance`` (m) of each other, e.g. texture and normal seams.

    Pairs closer than the tolerance are found with a k-d tree and merged transitively (the
    survivor of each group is its first vertex in file order, at its own position).
    """
    from scipy.spatial import cKDTree

    n = len(vertices)
    pairs = cKDTree(vertices).query_pairs(r=max(tolerance, 0.0), output_type="ndarray")
    if len(pairs) == 0:
        return vertices, faces, []
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    _, first, inverse = np.unique(label, return_index=True, return_inverse=True)
    order = np.argsort(first)  # keep the file's vertex order for the survivors
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    merged = n - len(first)
    new_vertices = vertices[first[order]]
    new_faces = rank[inverse.ravel()][faces]
    return new_vertices, new_faces, [f"merged {merged} duplicate vertices (texture/normal seams)"]


def remove_degenerate_faces(
    vertices: np.ndarray, faces: np.ndarray, *, area_tolerance: float
) -> tuple[np.ndarray, np.ndarray, Notes]:
    """Drop faces with a repeated vertex; resolve zero-area slivers (area <= ``area_tolerance`` m²).

    A sliver with three distinct (collinear) vertices is a T-junction: its middle vertex lies
    on its longest edge. The face across that edge is split at the middle vertex and the sliver
    removed, which keeps the surface closed; a sliver without such a neighbour is removed.
    """
    repeated = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 2] == faces[:, 0])
    notes: Notes = []
    if repeated.any():
        faces = faces[~repeated]
        notes.append(f"removed {int(repeated.sum())} degenerate faces (repeated vertex)")

    def face_area(f: np.ndarray) -> np.ndarray:
        p = vertices[f]
        return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)

    split = 0
    removed = 0
    for _ in range(len(faces)):  # one sliver per pass; slivers are few
        slivers = np.nonzero(face_area(faces) <= area_tolerance)[0]
        if len(slivers) == 0:
            break
        done = False
        for s in slivers:
            tri = faces[s]
            lengths = np.linalg.norm(vertices[tri[[1, 2, 0]]] - vertices[tri], axis=1)
            k = int(np.argmax(lengths))  # longest side runs corner k -> k+1
            a, b, c = tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]
            across = np.nonzero(np.any((faces == b) & (np.roll(faces, -1, axis=1) == a), axis=1))[0]
            if len(across) != 1:
                continue
            other = faces[across[0]]
            j = int(np.nonzero(other == b)[0][0])
            d = other[(j + 2) % 3]
            keep = np.ones(len(faces), dtype=bool)
            keep[[s, across[0]]] = False
            faces = np.vstack([faces[keep], [[b, c, d], [c, a, d]]])
            split += 1
            done = True
            break
        if not done:
            faces = faces[face_area(faces) > area_tolerance]
            removed += len(slivers)
            break
    if split:
        notes.append(f"resolved {split} zero-area slivers at T-junctions by splitting the face across")
    if removed:
        notes.append(f"removed {removed} degenerate faces (zero area)")
    return vertices, faces, notes


def remove_duplicate_faces(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, Notes]:
    """Keep one face of every set of faces on the same three vertices (either orientation)."""
    key = np.sort(faces, axis=1)
    _, first = np.unique(key, axis=0, return_index=True)
    dropped = len(faces) - len(first)
    if dropped == 0:
        return vertices, faces, []
    return vertices, faces[np.sort(first)], [f"removed {dropped} duplicate faces"]


def remove_unreferenced_vertices(
    vertices: np.ndarray, faces: np.ndarray
) -> tuple[np.ndarray, np.ndarray, Notes]:
    """Drop vertices used by no face; renumber the faces."""
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    if used.all():
        return vertices, faces, []
    remap = np.cumsum(used) - 1
    return vertices[used], remap[faces], [f"removed {int((~used).sum())} unreferenced vertices"]


def face_components(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """``[f]`` body label of every face: faces sharing a manifold edge (used by two faces) are one body.

    Edges used by three or more faces (e.g. a disc glued into a seam) do not join bodies.
    """
    f = len(faces)
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1).astype(np.int64)
    key = edges[:, 0] * n_vertices + edges[:, 1]
    _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    face_of = np.repeat(np.arange(f), 3)
    manifold = counts[inverse] == 2
    incidence = sp.coo_matrix(
        (np.ones(int(manifold.sum())), (face_of[manifold], inverse[manifold])), shape=(f, len(counts))
    )
    adjacency = (incidence @ incidence.T).tocsr()
    _, label = connected_components(adjacency, directed=False)
    return label


def orient_outward(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, Notes]:
    """Make the winding consistent within every body and each body's enclosed volume positive.

    Consistency uses trimesh's face-adjacency propagation; the outward test is the signed
    volume of the body with its boundary loops capped (works for open bodies too).
    """
    labels = face_components(faces, len(vertices))
    out = faces.copy()
    flipped_faces = 0
    reversed_bodies = 0
    for body in unique_sorted(labels):
        idx = np.nonzero(labels == body)[0]
        sub = trimesh.Trimesh(vertices, faces[idx], process=False, validate=False)
        before = sub.faces.copy()
        if not sub.is_winding_consistent:
            trimesh.repair.fix_winding(sub)
        now = np.asarray(sub.faces)
        flipped_faces += int((~np.all(before == now, axis=1)).sum())
        v, f, _ = cap_boundary_loops(vertices, now)
        volume = signed_volume(v, f)
        if volume < 0:
            now = now[:, ::-1]
            reversed_bodies += 1
        out[idx] = now
    notes: Notes = []
    if flipped_faces:
        notes.append(f"made the winding consistent (flipped {flipped_faces} faces)")
    if reversed_bodies:
        notes.append(f"reversed {reversed_bodies} inward-facing bodies so normals point outward")
    return vertices, out, notes


def boundary_loops(faces: np.ndarray, n_vertices: int) -> list[np.ndarray]:
    """Boundary half-edges ``[b, 2]`` grouped by loop (half-edges without a twin)."""
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2).astype(np.int64)
    undirected = np.sort(directed, axis=1)
    key = undirected[:, 0] * n_vertices + undirected[:, 1]
    _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    boundary = directed[counts[inverse.ravel()] == 1]
    if len(boundary) == 0:
        return []
    graph = sp.coo_matrix(
        (np.ones(len(boundary)), (boundary[:, 0], boundary[:, 1])), shape=(n_vertices, n_vertices)
    )
    _, label = connected_components(graph, directed=False)
    loop = label[boundary[:, 0]]
    return [boundary[loop == k] for k in unique_sorted(loop)]


def fill_small_holes(
    vertices: np.ndarray, faces: np.ndarray, *, max_perimeter: float
) -> tuple[np.ndarray, np.ndarray, Notes]:
    """Cap boundary loops whose perimeter is at most ``max_perimeter`` (m) by a fan to the centroid.

    Only simple loops (every vertex on exactly two boundary half-edges) are filled; the fan is
    wound like the surrounding faces, so an outward surface stays outward.
    """
    loops = boundary_loops(faces, len(vertices))
    new_vertices = [vertices]
    new_faces = [faces]
    filled = 0
    left = 0
    n = len(vertices)
    for half_edges in loops:
        perimeter = float(
            np.linalg.norm(vertices[half_edges[:, 1]] - vertices[half_edges[:, 0]], axis=1).sum()
        )
        simple = np.all(np.bincount(half_edges.ravel())[unique_sorted(half_edges)] == 2)
        if perimeter > max_perimeter or not simple:
            left += 1
            continue
        centre = vertices[half_edges[:, 0]].mean(axis=0)
        new_vertices.append(centre[None])
        new_faces.append(np.stack([half_edges[:, 1], half_edges[:, 0], np.full(len(half_edges), n)], axis=1))
        n += 1
        filled += 1
    notes: Notes = []
    if filled:
        notes.append(f"filled {filled} small holes (perimeter <= {max_perimeter * 1000:.1f} mm)")
    if left:
        notes.append(f"left {left} larger or non-simple holes open")
    return np.vstack(new_vertices), np.vstack(new_faces), notes


def _contained(outer_v: np.ndarray, outer_f: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``[p]`` bool: points strictly inside the closed surface (generalised winding number > 1/2)."""
    a = outer_v[outer_f[:, 0]][None] - points[:, None]
    b = outer_v[outer_f[:, 1]][None] - points[:, None]
    c = outer_v[outer_f[:, 2]][None] - points[:, None]
    la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
    det = np.einsum("pfi,pfi->pf", a, np.cross(b, c))
    den = la * lb * lc + np.einsum("pfi,pfi->pf", a, b) * lc
    den += np.einsum("pfi,pfi->pf", b, c) * la + np.einsum("pfi,pfi->pf", c, a) * lb
    winding = np.arctan2(det, den).sum(axis=1) / (2.0 * np.pi)
    return winding > 0.5


def select_bodies(
    vertices: np.ndarray, faces: np.ndarray, *, min_area_fraction: float = 1e-3
) -> tuple[np.ndarray, np.ndarray, Notes, int]:
    """Keep the bodies that make the object; drop debris, flat sheets and enclosed parts.

    A body (edge-connected set of faces) is dropped when its area is below
    ``min_area_fraction`` of the total, when it encloses no volume (a flat or doubled-over
    sheet, e.g. a disc lying on a cap), or when it lies wholly inside another closed body.

    Returns:
        vertices, faces, notes, and the number of bodies kept.
    """
    labels = face_components(faces, len(vertices))
    bodies = unique_sorted(labels)
    if len(bodies) == 1:
        return vertices, faces, [], 1
    p = vertices[faces]
    face_area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    total = face_area.sum()
    extent = float(np.ptp(vertices, axis=0).max())
    info = []
    for body in bodies:
        idx = np.nonzero(labels == body)[0]
        bf = faces[idx]
        cv, cf, _ = cap_boundary_loops(vertices, bf)
        volume = signed_volume(cv, cf)
        closed = is_closed(bf, len(vertices))
        info.append((body, idx, float(face_area[idx].sum()), abs(volume), closed))
    keep = np.ones(len(bodies), dtype=bool)
    notes: Notes = []
    for k, (_, idx, area, volume, _) in enumerate(info):
        if area < min_area_fraction * total:
            keep[k] = False
            notes.append(
                f"dropped body {k} ({len(idx)} faces, {area * 1e4:.3g} cm²): debris below 0.1% of area"
            )
        elif volume <= 1e-9 * extent**3:
            keep[k] = False
            notes.append(
                f"dropped body {k} ({len(idx)} faces, {area * 1e4:.3g} cm²): a sheet enclosing no volume"
            )
    for k, (_, idx, _, _, _) in enumerate(info):
        if not keep[k]:
            continue
        pts = vertices[unique_sorted(faces[idx])]
        for j, (_, jdx, _, _, jclosed) in enumerate(info):
            if j == k or not keep[j] or not jclosed or len(jdx) * len(pts) > 4e7:
                continue
            if _contained(vertices, faces[jdx], pts).all():
                keep[k] = False
                notes.append(f"dropped body {k} ({len(idx)} faces): enclosed by body {j}")
                break
    if keep.all():
        return vertices, faces, [], len(bodies)
    if not keep.any():
        return vertices, faces, [], len(bodies)
    kept_faces = np.isin(labels, bodies[keep])
    return vertices, faces[kept_faces], notes, int(keep.sum())


def unite_bodies(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, Notes]:
    """Boolean union (manifold3d) of several closed bodies into one surface without inner parts.

    Left unchanged (with a note) when a body is not closed or manifold3d rejects the input.
    """
    labels = face_components(faces, len(vertices))
    bodies = unique_sorted(labels)
    if len(bodies) < 2:
        return vertices, faces, []
    import manifold3d

    parts = []
    for body in bodies:
        bf = faces[labels == body]
        used, inv = np.unique(bf, return_inverse=True)
        sub_f = inv.reshape(-1, 3)
        if not is_closed(sub_f, len(used)):
            return vertices, faces, [f"kept {len(bodies)} bodies as one mesh (not all closed, no union)"]
        mesh = manifold3d.Mesh64(
            vert_properties=np.array(vertices[used], dtype=np.float64, order="C", copy=True),
            tri_verts=np.array(sub_f, dtype=np.uint64, order="C", copy=True),
        )
        part = manifold3d.Manifold(mesh)
        if part.status() != manifold3d.Error.NoError:
            return vertices, faces, [f"kept {len(bodies)} bodies as one mesh (manifold3d rejected one)"]
        parts.append(part)
    union = manifold3d.Manifold.batch_boolean(parts, manifold3d.OpType.Add)
    out = union.to_mesh64()
    uv = np.asarray(out.vert_properties, dtype=np.float64)[:, :3]
    uf = np.asarray(out.tri_verts, dtype=np.int64)
    if len(uf) == 0:
        return vertices, faces, [f"kept {len(bodies)} bodies as one mesh (union was empty)"]
    return uv, uf, [f"united {len(bodies)} overlapping closed bodies into one surface (manifold3d)"]


def euler_characteristic(faces: np.ndarray, n_vertices: int) -> int:
    """V - E + F over the vertices used by faces."""
    edges, _ = edge_use_counts(faces, n_vertices)
    return int(len(unique_sorted(faces)) - len(edges) + len(faces))
