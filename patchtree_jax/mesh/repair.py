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
from patchtree_jax.mesh.object_mesh import face_areas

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
    note = f"merged {merged} duplicate vertices (texture or normal seams, or corners stored per triangle)"
    return new_vertices, new_faces, [note]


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

    area = face_areas(vertices, faces)
    pending = [int(i) for i in np.nonzero(area <= area_tolerance)[0]]
    if not pending:
        return vertices, faces, notes
    n = len(vertices)
    faces = faces.tolist()
    alive = [True] * len(faces)
    is_sliver = [False] * len(faces)
    for i in pending:
        is_sliver[i] = True
    # directed half-edge (u, v) -> faces holding it, for the faces that exist now
    directed = np.asarray(faces, dtype=np.int64)[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    key = directed[:, 0] * n + directed[:, 1]
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    added: dict[int, list[int]] = {}

    def holders(u: int, v: int) -> list[int]:
        k = u * n + v
        lo, hi = np.searchsorted(sorted_key, [k, k + 1])
        found = [int(order[t]) // 3 for t in range(lo, hi)] + added.get(k, [])
        return [i for i in found if alive[i]]

    split = 0
    progress = True
    while pending and progress:
        progress = False
        rest = []
        for s_id in pending:
            if not alive[s_id]:
                continue
            tri = faces[s_id]
            pts = vertices[list(tri)]
            lengths = np.linalg.norm(pts[[1, 2, 0]] - pts, axis=1)
            k = int(np.argmax(lengths))  # longest side runs corner k -> k+1
            a, b, c = tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]
            across = holders(b, a)
            if len(across) != 1 or is_sliver[across[0]]:
                rest.append(s_id)
                continue
            t = across[0]
            other = faces[t]
            j = other.index(b)
            d = other[(j + 2) % 3]
            alive[s_id] = alive[t] = False
            for new in ((b, c, d), (c, a, d)):
                faces.append(new)
                alive.append(True)
                is_sliver.append(False)
                for u, v in ((new[0], new[1]), (new[1], new[2]), (new[2], new[0])):
                    added.setdefault(u * n + v, []).append(len(faces) - 1)
            split += 1
            progress = True
        pending = rest
    removed = sum(1 for i in pending if alive[i])
    for i in pending:
        alive[i] = False
    out = np.asarray(faces, dtype=np.int64)[np.asarray(alive)]
    if split:
        notes.append(f"resolved {split} zero-area slivers at T-junctions by splitting the face across")
    if removed:
        notes.append(f"removed {removed} degenerate faces (zero area)")
    return vertices, out, notes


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


def winding_number(
    vertices: np.ndarray, faces: np.ndarray, points: np.ndarray, chunk: int = 65536
) -> np.ndarray:
    """``[p]`` generalised winding number of a closed surface at points (Van Oosterom–Strackee).

    1 inside, 0 outside an outward surface; faces are processed in chunks to bound memory.
    """
    total = np.zeros(len(points))
    for start in range(0, len(faces), chunk):
        f = faces[start : start + chunk]
        a = vertices[f[:, 0]][None] - points[:, None]
        b = vertices[f[:, 1]][None] - points[:, None]
        c = vertices[f[:, 2]][None] - points[:, None]
        la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
        det = np.einsum("pfi,pfi->pf", a, np.cross(b, c))
        den = la * lb * lc + np.einsum("pfi,pfi->pf", a, b) * lc
        den += np.einsum("pfi,pfi->pf", b, c) * la + np.einsum("pfi,pfi->pf", c, a) * lb
        total += np.arctan2(det, den).sum(axis=1)
    return total / (2.0 * np.pi)


def select_bodies(
    vertices: np.ndarray, faces: np.ndarray, *, min_area_fraction: float = 1e-3
) -> tuple[np.ndarray, np.ndarray, Notes, int, np.ndarray]:
    """Keep the bodies that make the object; drop debris, flat sheets and enclosed parts; find cavities.

    A body (set of faces joined by manifold edges) is dropped when its area is below
    ``min_area_fraction`` of the total, when it encloses no volume (a flat or doubled-over
    sheet, e.g. a disc lying on a cap), or when it lies inside another closed body (16
    of its vertices, spread over it, have winding number of magnitude > 1/2 with respect to that
    body). An enclosed body wound the other way round than its encloser (both closed and
    consistently wound: e.g. an inner sphere wound inward in an outer one wound outward) is the
    wall of a cavity: a hollow body. It is taken out of the faces too (it cannot be touched from
    outside) but returned, wound inward, for the mass properties; an enclosed body wound like its
    encloser is a solid inside a solid and is dropped. A cavity of a body that is itself dropped
    goes with it.

    Returns:
        vertices, faces, notes, the number of bodies kept, and the cavities' faces ``[c, 3]`` (into
        the returned vertices, wound inward: negative signed volume; empty without cavities).
    """
    labels = face_components(faces, len(vertices))
    bodies = unique_sorted(labels)
    no_cavity = np.zeros((0, 3), dtype=np.int64)
    if len(bodies) == 1:
        return vertices, faces, [], 1, no_cavity
    face_area = face_areas(vertices, faces)
    total = face_area.sum()
    extent = float(np.ptp(vertices, axis=0).max())
    body_area = np.bincount(labels, weights=face_area, minlength=len(bodies))
    body_faces = np.bincount(labels, minlength=len(bodies))
    debris = body_area < min_area_fraction * total
    keep = ~debris
    notes: Notes = []
    if debris.any():
        notes.append(
            f"dropped {int(debris.sum())} debris bodies ({int(body_faces[debris].sum())} faces, "
            f"{body_area[debris].sum() * 1e4:.3g} cm², each below 0.1% of the area)"
        )
    order = np.argsort(labels, kind="stable")
    starts = np.concatenate([[0], np.cumsum(body_faces)])
    info: list[tuple[int, np.ndarray, float, float, bool]] = []
    for k in range(len(bodies)):  # at most 1/min_area_fraction bodies get here
        idx = order[starts[k] : starts[k + 1]]
        if not keep[k]:
            info.append((k, idx, float(body_area[k]), 0.0, False))
            continue
        bf = faces[idx]
        cv, cf, _ = cap_boundary_loops(vertices, bf)
        signed = signed_volume(cv, cf)
        volume = abs(signed)
        info.append((k, idx, float(body_area[k]), signed, is_closed(bf, len(vertices))))
        if volume <= 1e-9 * extent**3:
            keep[k] = False
            notes.append(
                f"dropped body {k} ({len(idx)} faces, {body_area[k] * 1e4:.3g} cm²):"
                " a sheet enclosing no volume"
            )
    cavity_of: dict[int, int] = {}
    for k, (_, idx, _, _, _) in enumerate(info):
        if not keep[k]:
            continue
        body_vertices = unique_sorted(faces[idx])
        sample = body_vertices[
            np.linspace(0, len(body_vertices) - 1, min(16, len(body_vertices))).astype(int)
        ]
        pts = vertices[sample]
        lo, hi = vertices[body_vertices].min(axis=0), vertices[body_vertices].max(axis=0)
        for j, (_, jdx, _, _, jclosed) in enumerate(info):
            if j == k or not keep[j] or not jclosed:
                continue
            outer = vertices[faces[jdx].ravel()]
            if np.any(lo < outer.min(axis=0)) or np.any(hi > outer.max(axis=0)):
                continue  # not within the other body's bounding box
            on_surface = np.isin(sample, faces[jdx])  # shared vertices are not inside
            winding = np.abs(winding_number(vertices, faces[jdx], pts))  # either orientation
            if not on_surface.all() and np.all(winding[~on_surface] > 0.5):
                keep[k] = False
                if info[k][4] and info[k][3] * info[j][3] < 0:  # closed, wound against its encloser
                    cavity_of[k] = j
                else:
                    notes.append(f"dropped body {k} ({len(idx)} faces): enclosed by body {j}")
                break
    cavity = np.zeros(len(bodies), dtype=bool)
    for k, j in sorted(cavity_of.items()):
        if keep[j]:
            cavity[k] = True
            notes.append(
                f"body {k} ({len(info[k][1])} faces) is a cavity of body {j} (enclosed, wound against it): "
                "its volume is taken out of the mass properties, its faces out of the grasp surface"
            )
        else:
            notes.append(f"dropped body {k} ({len(info[k][1])} faces): a cavity of body {j}, dropped")
    if keep.all():
        return vertices, faces, [], len(bodies), no_cavity
    if not keep.any():
        return vertices, faces, [], len(bodies), no_cavity
    kept_faces = np.isin(labels, bodies[keep])
    walls = [faces[info[k][1]][:, :: 1 if info[k][3] < 0 else -1] for k in np.nonzero(cavity)[0]]
    hollow = np.concatenate(walls).astype(np.int64) if walls else no_cavity
    return vertices, faces[kept_faces], notes, int(keep.sum()), hollow


def unite_bodies(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, Notes]:
    """Boolean union (manifold3d) of several closed bodies into one surface without inner parts.

    Left unchanged (with a note) when a body is not closed, manifold3d rejects the input, or
    the bodies do not overlap (the union's volume is the sum of theirs).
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
    separate = sum(part.volume() for part in parts)
    if union.status() != manifold3d.Error.NoError or union.is_empty():
        return vertices, faces, [f"kept {len(bodies)} bodies as one mesh (union failed)"]
    if abs(union.volume() - separate) <= 1e-9 * separate:
        return (
            vertices,
            faces,
            [f"kept {len(bodies)} separate closed bodies as one mesh (they do not overlap)"],
        )
    out = union.to_mesh64()
    uv = np.asarray(out.vert_properties, dtype=np.float64)[:, :3]
    uf = np.asarray(out.tri_verts, dtype=np.int64)
    return uv, uf, [f"united {len(bodies)} overlapping closed bodies into one surface (manifold3d)"]


def euler_characteristic(faces: np.ndarray, n_vertices: int) -> int:
    """V - E + F over the vertices used by faces."""
    edges, _ = edge_use_counts(faces, n_vertices)
    return int(len(unique_sorted(faces)) - len(edges) + len(faces))
