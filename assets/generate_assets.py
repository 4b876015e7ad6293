"""Write the bundled object meshes (``assets/<name>.ply``), deterministically, in metres.

    python assets/generate_assets.py [--out DIR]

Objects (all closed, outward-wound 2-manifolds; sizes are overall):

* test shapes: ``sphere`` (r 4 cm), ``ellipsoid`` (semi-axes 5, 4, 3 cm, 10242 vertices, a
  mapped geodesic sphere), ``cylinder`` (r 3 cm, 10 cm tall, sharp rims), ``cube`` (5 cm),
  ``torus`` (R 4 cm, r 1.5 cm);
* the paper's kinds of objects: ``pebble`` (6 cm), ``potato`` (9 cm), ``mouse`` (computer
  mouse, 11 cm), ``bottle`` (20 cm), ``mug`` (10 cm tall, handle: genus 1, inner wall),
  ``cup`` (9 cm, no handle, inner wall), ``screwdriver_handle`` (10 cm long, 3 cm across,
  six grooves).

Smooth shapes are star-shaped maps of a geodesic sphere (icosahedron with every face split
into ``k^2`` triangles) or surfaces of revolution whose rings have as many vertices as keep
the triangles near equilateral; the mug's handle is a swept tube joined with manifold3d.
The only randomness (pebble and potato bumps) comes from ``numpy.random.default_rng`` with
fixed seeds. Files are binary little-endian PLY with float64 coordinates.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
TURN = 30.0
"""Profiles of revolved objects turn by at most this many degrees per ring (fillets, rims)."""


# ----------------------------------------------------------------------------- writing
def write_ply(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    """Binary little-endian PLY: float64 x y z, uchar-counted int32 triangle lists."""
    vertices = np.ascontiguousarray(vertices, dtype="<f8")
    faces = np.asarray(faces, dtype=np.int64)
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment patchtree-jax assets/generate_assets.py, metres\n"
        f"element vertex {len(vertices)}\nproperty double x\nproperty double y\nproperty double z\n"
        f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    face_rec = np.empty(len(faces), dtype=[("n", "u1"), ("v", "<i4", (3,))])
    face_rec["n"] = 3
    face_rec["v"] = faces
    with open(path, "wb") as handle:
        handle.write(header.encode("ascii"))
        handle.write(vertices.tobytes())
        handle.write(face_rec.tobytes())


# ----------------------------------------------------------------------------- helpers
def _dedupe(vertices: np.ndarray, faces: np.ndarray, tol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Merge coincident vertices (shared edges of generated patches) and drop collapsed faces."""
    key = np.round(vertices / tol).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    v = vertices[first[order]]
    f = rank[inverse.ravel()][faces]
    good = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])
    return v, f[good]


def _signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    p = vertices[faces]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)


def _outward(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if _signed_volume(vertices, faces) < 0:
        faces = faces[:, ::-1]
    return vertices, np.ascontiguousarray(faces)


def geodesic_sphere(k: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit geodesic sphere: icosahedron faces split in ``k^2`` triangles, projected; ``10k^2+2`` vertices."""
    t = (1.0 + 5**0.5) / 2.0
    ico_v = np.array(
        [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
         [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], dtype=np.float64,
    )  # fmt: skip
    ico_f = np.array(
        [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
         [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
         [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]],
    )  # fmt: skip
    ico_v /= np.linalg.norm(ico_v, axis=1, keepdims=True)
    i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
    keep = i + j <= k
    i, j = i[keep], j[keep]
    index = -np.ones((k + 1, k + 1), dtype=np.int64)
    index[i, j] = np.arange(len(i))
    # local triangles of the barycentric grid
    ii, jj = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    up = ii + jj <= k - 1
    tri_up = np.stack([index[ii[up], jj[up]], index[ii[up] + 1, jj[up]], index[ii[up], jj[up] + 1]], 1)
    down = ii + jj <= k - 2
    tri_dn = np.stack(
        [index[ii[down] + 1, jj[down]], index[ii[down] + 1, jj[down] + 1], index[ii[down], jj[down] + 1]], 1
    )
    local = np.vstack([tri_up, tri_dn])
    a, b, c = (ico_v[ico_f[:, m]] for m in range(3))
    pts = a[:, None] + (b - a)[:, None] * (i / k)[None, :, None] + (c - a)[:, None] * (j / k)[None, :, None]
    vertices = pts.reshape(-1, 3)
    faces = (local[None] + (np.arange(len(ico_f)) * len(i))[:, None, None]).reshape(-1, 3)
    vertices, faces = _dedupe(vertices, faces, tol=1e-9)
    vertices /= np.linalg.norm(vertices, axis=1, keepdims=True)
    return _outward(vertices, faces)


def _strip(a_idx: np.ndarray, a_ang: np.ndarray, b_idx: np.ndarray, b_ang: np.ndarray) -> np.ndarray:
    """Triangulate the band between two rings (angles in [0, 1) turns, sorted) by merging them."""
    na, nb = len(a_idx), len(b_idx)
    next_a = np.append(a_ang[1:], a_ang[0] + 1.0)
    next_b = np.append(b_ang[1:], b_ang[0] + 1.0)
    events = np.concatenate([next_a, next_b])
    is_a = np.concatenate([np.ones(na, bool), np.zeros(nb, bool)])
    order = np.argsort(events, kind="stable")
    is_a = is_a[order]
    ia = np.concatenate([[0], np.cumsum(is_a)[:-1]])
    ib = np.concatenate([[0], np.cumsum(~is_a)[:-1]])
    a0, a1 = a_idx[ia % na], a_idx[(ia + 1) % na]
    b0, b1 = b_idx[ib % nb], b_idx[(ib + 1) % nb]
    return np.where(is_a[:, None], np.stack([a0, a1, b0], 1), np.stack([a0, b1, b0], 1))


def profile_curve(points: list[tuple[float, float, float]], arc_points: int = 24) -> np.ndarray:
    """Polyline ``(r, z, fillet_radius)`` with each corner rounded by a tangent arc; ``[m, 2]``."""
    p = np.array([q[:2] for q in points], dtype=np.float64)
    out = [p[0]]
    for i in range(1, len(p) - 1):
        radius = points[i][2]
        if radius <= 0:
            out.append(p[i])
            continue
        u = p[i - 1] - p[i]
        w = p[i + 1] - p[i]
        lu, lw = np.linalg.norm(u), np.linalg.norm(w)
        u, w = u / lu, w / lw
        half = 0.5 * np.arccos(np.clip(u @ w, -1.0, 1.0))
        dist = radius / np.tan(half)
        if dist > 0.5 * min(lu, lw):
            raise ValueError(f"fillet {radius} too large at corner {i}")
        bis = (u + w) / np.linalg.norm(u + w)
        centre = p[i] + bis * radius / np.sin(half)
        t0, t1 = p[i] + u * dist, p[i] + w * dist
        a0 = np.arctan2(*(t0 - centre)[::-1])
        a1 = np.arctan2(*(t1 - centre)[::-1])
        delta = (a1 - a0 + np.pi) % (2 * np.pi) - np.pi
        ang = a0 + delta * np.linspace(0, 1, arc_points)
        out.extend(centre + radius * np.stack([np.cos(ang), np.sin(ang)], 1))
    out.append(p[-1])
    return np.array(out)


def resample(
    curve: np.ndarray, spacing: float, *, max_turn_deg: float | None = None, grading: float = 1.0
) -> np.ndarray:
    """Points along a polyline ``[m, 2]``, ends kept, as ``[k, 3]`` rows ``(r, z, local spacing)``.

    Uniform arc length ``spacing`` by default. With ``max_turn_deg`` the spacing shrinks where
    the curve bends (at most that many degrees of turning per step), graded so that it grows
    by at most ``grading`` per unit length; corners sharper than 60 degrees stay unrefined.
    """
    # densify long straight pieces so that the graded spacing is local
    seg = np.linalg.norm(np.diff(curve, axis=0), axis=1)
    pieces = np.maximum(1, np.ceil(seg / (0.25 * spacing)).astype(int))
    dense = [curve[:1]]
    for a, b, k in zip(curve[:-1], curve[1:], pieces, strict=True):
        dense.append(a + (b - a) * (np.arange(1, k + 1) / k)[:, None])
    curve = np.vstack(dense)
    seg = np.linalg.norm(np.diff(curve, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    h = np.full(len(curve), spacing)
    if max_turn_deg is not None and len(curve) > 2:
        d = np.diff(curve, axis=0) / seg[:, None]
        turn = np.arccos(np.clip(np.einsum("ij,ij->i", d[1:], d[:-1]), -1.0, 1.0))
        with np.errstate(divide="ignore"):
            radius = np.where(turn > 1e-9, 0.5 * (seg[:-1] + seg[1:]) / turn, np.inf)
        radius = np.where(turn > np.radians(60), np.inf, radius)
        h[1:-1] = np.minimum(spacing, np.radians(max_turn_deg) * radius)
        for i in range(1, len(h)):  # forward and backward grading passes over the profile
            h[i] = min(h[i], h[i - 1] + grading * seg[i - 1])
        for i in range(len(h) - 2, -1, -1):
            h[i] = min(h[i], h[i + 1] + grading * seg[i])
    u = np.concatenate([[0.0], np.cumsum(seg / (0.5 * (h[:-1] + h[1:])))])
    n = max(int(np.ceil(u[-1])), 2)
    t = np.interp(np.linspace(0.0, u[-1], n + 1), u, s)
    return np.stack([np.interp(t, s, curve[:, 0]), np.interp(t, s, curve[:, 1]), np.interp(t, s, h)], 1)


def revolve(
    profile: np.ndarray,
    spacing: float,
    *,
    min_ring: int = 6,
    ring_count=None,
    radial_map=None,
) -> tuple[np.ndarray, np.ndarray]:
    """Surface of revolution about z of a profile ``[m, 2]`` (r, z) running from axis to axis.

    Ring ``i`` gets ``round(2 pi r_i / h_i)`` vertices, ``h_i`` the profile's local spacing
    (third column from :func:`resample`, else ``spacing``), or ``ring_count(r, z)``;
    staggered by half a step on alternate rings; ``radial_map(theta, z) -> factor``
    modulates the radius.
    """
    r, z = profile[:, 0], profile[:, 1]
    local = profile[:, 2] if profile.shape[1] > 2 else np.full(len(r), spacing)
    if r[0] > 1e-12 or r[-1] > 1e-12:
        raise ValueError("profile must start and end on the axis")
    vertices = []
    rings = []
    start = 0
    for i in range(len(r)):
        if r[i] <= 1e-12:
            count = 1
        elif ring_count is not None:
            count = int(ring_count(r[i], z[i], local[i]))
        else:
            count = max(min_ring, int(round(2 * np.pi * r[i] / local[i])))
        ang = ((np.arange(count) + 0.5 * (i % 2)) / count) % 1.0
        ang = np.sort(ang)
        theta = 2 * np.pi * ang
        factor = radial_map(theta, z[i]) if (radial_map is not None and count > 1) else 1.0
        rr = r[i] * factor
        vertices.append(np.stack([rr * np.cos(theta), rr * np.sin(theta), np.full(count, z[i])], 1))
        rings.append((np.arange(start, start + count), ang))
        start += count
    faces = [_strip(*rings[i], *rings[i + 1]) for i in range(len(rings) - 1)]
    v = np.vstack(vertices)
    f = np.vstack(faces)
    good = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])
    return _outward(v, f[good])


def torus_mesh(major: float, minor: float, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Torus about z, staggered grid with about ``spacing`` m edges."""
    nu = int(round(2 * np.pi * major / spacing))
    nv = int(round(2 * np.pi * minor / spacing))
    nu += nu % 2
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    u = 2 * np.pi * i / nu
    v = 2 * np.pi * (j + 0.5 * (i % 2)) / nv
    x = (major + minor * np.cos(v)) * np.cos(u)
    y = (major + minor * np.cos(v)) * np.sin(u)
    zz = minor * np.sin(v)
    vertices = np.stack([x, y, zz], -1).reshape(-1, 3)
    idx = np.arange(nu * nv).reshape(nu, nv)
    faces = []
    for ring in range(nu):
        nxt = (ring + 1) % nu
        ang_a = (np.arange(nv) + 0.5 * (ring % 2)) / nv
        ang_b = (np.arange(nv) + 0.5 * (nxt % 2)) / nv
        faces.append(_strip(idx[ring], ang_a % 1.0, idx[nxt], ang_b % 1.0))
    return _outward(vertices, np.vstack(faces))


def _bumps(directions: np.ndarray, seed: int, n: int, amplitude: float, max_freq: float) -> np.ndarray:
    """Smooth radial factor: sum of ``n`` random plane waves over the unit directions (fixed seed)."""
    rng = np.random.default_rng(seed)
    freq = rng.normal(size=(n, 3))
    freq *= (rng.uniform(1.0, max_freq, size=n) / np.linalg.norm(freq, axis=1))[:, None]
    phase = rng.uniform(0, 2 * np.pi, size=n)
    weight = rng.uniform(0.5, 1.0, size=n)
    waves = np.cos(directions @ freq.T + phase) * weight
    return 1.0 + amplitude * waves.sum(axis=1) / weight.sum()


# ----------------------------------------------------------------------------- objects
def make_sphere() -> tuple[np.ndarray, np.ndarray]:
    v, f = geodesic_sphere(24)
    return 0.04 * v, f


def make_ellipsoid() -> tuple[np.ndarray, np.ndarray]:
    v, f = geodesic_sphere(32)
    return v * np.array([0.05, 0.04, 0.03]), f


def make_cylinder() -> tuple[np.ndarray, np.ndarray]:
    radius, height, spacing = 0.03, 0.10, 0.0026
    pieces = [
        resample(np.array([[0.0, 0.0], [radius, 0.0]]), spacing),
        resample(np.array([[radius, 0.0], [radius, height]]), spacing)[1:],
        resample(np.array([[radius, height], [0.0, height]]), spacing)[1:],
    ]
    v, f = revolve(np.vstack(pieces), spacing)
    v[:, 2] -= height / 2
    return v, f


def make_cube() -> tuple[np.ndarray, np.ndarray]:
    side, k = 0.05, 24
    g = np.linspace(-0.5, 0.5, k + 1)
    a, b = np.meshgrid(g, g, indexing="ij")
    idx = np.arange((k + 1) ** 2).reshape(k + 1, k + 1)
    q = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
    # alternate diagonals for a symmetric triangulation
    flip = ((np.arange(k)[:, None] + np.arange(k)[None]) % 2).ravel().astype(bool)
    tri = np.where(
        flip[:, None, None],
        np.stack([q[:, [0, 1, 3]], q[:, [1, 2, 3]]], 1),
        np.stack([q[:, [0, 1, 2]], q[:, [0, 2, 3]]], 1),
    ).reshape(-1, 3)
    e = np.eye(3)
    frames = [(e[0], e[1], e[2]), (-e[0], e[2], e[1]), (e[1], e[2], e[0]),
              (-e[1], e[0], e[2]), (e[2], e[0], e[1]), (-e[2], e[1], e[0])]  # fmt: skip
    verts, faces = [], []
    for normal, u, w in frames:  # u x w = normal: counter-clockwise seen from outside
        faces.append(tri + len(verts) * (k + 1) ** 2)
        verts.append(0.5 * normal + a.ravel()[:, None] * u + b.ravel()[:, None] * w)
    v, f = _dedupe(np.vstack(verts) * side, np.vstack(faces), tol=1e-9)
    return _outward(v, f)


def make_torus() -> tuple[np.ndarray, np.ndarray]:
    return torus_mesh(0.04, 0.015, 0.0021)


def make_pebble() -> tuple[np.ndarray, np.ndarray]:
    d, f = geodesic_sphere(22)
    radial = _bumps(d, seed=11, n=12, amplitude=0.05, max_freq=2.0)
    return d * radial[:, None] * np.array([0.030, 0.023, 0.0145]), f


def make_potato() -> tuple[np.ndarray, np.ndarray]:
    d, f = geodesic_sphere(24)
    radial = _bumps(d, seed=5, n=16, amplitude=0.12, max_freq=3.0)
    rng = np.random.default_rng(6)  # shallow "eyes": a few smooth dimples
    centres = rng.normal(size=(6, 3))
    centres /= np.linalg.norm(centres, axis=1, keepdims=True)
    for c in centres:
        radial -= 0.035 * np.exp(-(1.0 - d @ c) / 0.02)
    return d * radial[:, None] * np.array([0.045, 0.032, 0.027]), f


def make_mouse() -> tuple[np.ndarray, np.ndarray]:
    d, f = geodesic_sphere(22)
    x, y, z = d.T
    zf = z * (0.7 + 0.3 * np.tanh(z / 0.4))  # monotone: flattened underside, dome on top
    zf += 0.12  # lift so that the underside sits near z = 0 before scaling
    height = 1.0 + 0.22 * np.tanh(-1.2 * x)  # hump toward the palm (back, -x)
    width = 1.0 - 0.12 * x  # narrower at the buttons (front, +x)
    v = np.stack([0.055 * x, 0.031 * y * width, 0.026 * zf * height], 1)
    return _outward(v, f)


def make_bottle() -> tuple[np.ndarray, np.ndarray]:
    body_r, neck_r, cap_r = 0.033, 0.0125, 0.0145
    shoulder = np.linspace(0.0, 1.0, 40)
    shoulder_r = neck_r + (body_r - neck_r) * 0.5 * (1 + np.cos(np.pi * shoulder))
    shoulder_z = 0.125 + 0.04 * shoulder
    points = [(0.0, 0.0, 0.0), (body_r, 0.0, 0.008)]
    points += [(r, zz, 0.0) for r, zz in zip(shoulder_r, shoulder_z, strict=True)]
    points += [(neck_r, 0.178, 0.0008), (cap_r, 0.178, 0.0008), (cap_r, 0.2, 0.003), (0.0, 0.2, 0.0)]
    v, f = revolve(resample(profile_curve(points), 0.0028, max_turn_deg=TURN), 0.0028)
    return v, f


def make_cup() -> tuple[np.ndarray, np.ndarray]:
    wall = 0.004
    points = [
        (0.0, 0.0, 0.0),
        (0.030, 0.0, 0.006),
        (0.040, 0.090, 0.0017),
        (0.040 - wall, 0.090, 0.0017),
        (0.030 - wall * 0.9, 0.005, 0.004),
        (0.0, 0.005, 0.0),
    ]
    return revolve(resample(profile_curve(points), 0.003, max_turn_deg=TURN), 0.003)


def _manifold(vertices: np.ndarray, faces: np.ndarray):
    import manifold3d

    mesh = manifold3d.Mesh64(
        vert_properties=np.array(vertices, dtype=np.float64, order="C", copy=True),
        tri_verts=np.array(faces, dtype=np.uint64, order="C", copy=True),
    )
    part = manifold3d.Manifold(mesh)
    if part.status() != manifold3d.Error.NoError:
        raise RuntimeError(f"manifold3d rejected a part: {part.status()}")
    return part


def _tube(path_fn, n_path: int, radii: tuple[float, float], n_around: int) -> tuple[np.ndarray, np.ndarray]:
    """Closed tube around a closed planar path in the xz-plane (elliptic cross-section)."""
    t = 2 * np.pi * np.arange(n_path) / n_path
    centre, tangent = path_fn(t)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    side = np.array([0.0, 1.0, 0.0])
    normal = np.cross(side, tangent)
    vertices, rings = [], []
    for i in range(n_path):
        ang = ((np.arange(n_around) + 0.5 * (i % 2)) / n_around) % 1.0
        phi = 2 * np.pi * ang
        ring = (
            centre[i] + radii[0] * np.cos(phi)[:, None] * normal[i] + radii[1] * np.sin(phi)[:, None] * side
        )
        vertices.append(ring)
        rings.append((np.arange(i * n_around, (i + 1) * n_around), ang))
    faces = [_strip(*rings[i], *rings[(i + 1) % n_path]) for i in range(n_path)]
    return _outward(np.vstack(vertices), np.vstack(faces))


def _face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    p = vertices[faces]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def collapse_short_edges(
    vertices: np.ndarray, faces: np.ndarray, min_length: float, *, max_rounds: int = 20
) -> tuple[np.ndarray, np.ndarray]:
    """Collapse edges shorter than ``min_length`` (slivers left by a boolean), keeping the mesh manifold.

    Each collapse moves the vertex that lies on less of a crease onto the other (so the
    intersection curve stays where it is), only if the link condition holds and no
    surrounding face turns by more than 30 degrees.
    """
    v = vertices.copy()
    f = faces.copy()
    for _ in range(max_rounds):
        edges = np.sort(f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        edges = np.unique(edges, axis=0)
        length = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
        short = edges[length < min_length][np.argsort(length[length < min_length])]
        if len(short) == 0:
            break
        normals = _face_normals(v, f)
        # crease measure per vertex: smallest cosine between a face normal and the mean normal
        vertex_faces = [[] for _ in range(len(v))]
        for i, tri in enumerate(f):
            for q in tri:
                vertex_faces[q].append(i)
        mean_normal = np.zeros_like(v)
        for c in range(3):
            np.add.at(mean_normal, f[:, c], normals)
        mean_normal /= np.maximum(np.linalg.norm(mean_normal, axis=1, keepdims=True), 1e-300)
        spread = np.ones(len(v))
        for c in range(3):
            np.minimum.at(spread, f[:, c], np.einsum("ij,ij->i", normals, mean_normal[f[:, c]]))
        alive = np.ones(len(f), bool)
        touched = np.zeros(len(v), bool)
        done = 0
        for a, b in short:
            if touched[a] or touched[b]:
                continue
            fa = [i for i in vertex_faces[a] if alive[i]]
            fb = [i for i in vertex_faces[b] if alive[i]]
            shared = sorted(set(fa) & set(fb))
            if len(shared) != 2:
                continue
            na = set(f[fa].ravel()) - {a}
            nb = set(f[fb].ravel()) - {b}
            opposite = set(f[shared].ravel()) - {a, b}
            if (na & nb) != opposite:
                continue
            keep, drop = (a, b) if spread[a] <= spread[b] else (b, a)
            moved = [i for i in (fb if drop == b else fa) if i not in shared]
            new = f[moved].copy()
            new[new == drop] = keep
            if np.any(np.einsum("ij,ij->i", _face_normals(v, new), normals[moved]) < np.cos(np.radians(30))):
                continue
            f[moved] = new
            alive[shared] = False
            for i in moved:
                vertex_faces[keep].append(i)
            touched[list(na | nb | {a, b})] = True
            done += 1
        f = f[alive]
        if done == 0:
            break
    used = np.zeros(len(v), bool)
    used[f.ravel()] = True
    remap = np.cumsum(used) - 1
    return v[used], remap[f]


def make_mug() -> tuple[np.ndarray, np.ndarray]:
    radius, height, wall, bottom = 0.04, 0.10, 0.004, 0.006
    spacing = 0.0034
    points = [
        (0.0, 0.0, 0.0),
        (radius, 0.0, 0.006),
        (radius, height, 0.0019),
        (radius - wall, height, 0.0019),
        (radius - wall, bottom, 0.005),
        (0.0, bottom, 0.0),
    ]
    body = revolve(resample(profile_curve(points), spacing, max_turn_deg=TURN), spacing)
    inner = revolve(
        resample(profile_curve([(0.0, -0.01, 0), (radius - wall / 2, -0.01, 0), (radius - wall / 2, 0.11, 0),
                                (0.0, 0.11, 0)]), spacing), spacing,
    )  # fmt: skip
    ax, az, cz = 0.030, 0.032, 0.05

    def path(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        centre = np.stack([radius + ax * np.cos(t), np.zeros_like(t), cz + az * np.sin(t)], 1)
        tangent = np.stack([-ax * np.sin(t), np.zeros_like(t), az * np.cos(t)], 1)
        return centre, tangent

    tube = _tube(path, 96, (0.0055, 0.0080), 36)
    handle = _manifold(*tube) - _manifold(*inner)
    mug = _manifold(*body) + handle
    out = mug.to_mesh64()
    v = np.asarray(out.vert_properties, dtype=np.float64)[:, :3]
    f = np.asarray(out.tri_verts, dtype=np.int64)
    v, f = collapse_short_edges(v, f, 0.2 * spacing)
    return _outward(v, f)


def make_screwdriver_handle() -> tuple[np.ndarray, np.ndarray]:
    spacing = 0.0016
    grooves = 6

    def body_r(zz: np.ndarray) -> np.ndarray:
        return 0.0150 + 0.0006 * np.sin(np.pi * (zz - 0.012) / 0.06)

    zb = np.linspace(0.012, 0.072, 30)
    points = [(0.0, 0.0, 0.0), (0.0115, 0.0, 0.0035)]
    points += [(float(body_r(q)), float(q), 0.0) for q in zb]
    points += [(0.0095, 0.090, 0.003), (0.0065, 0.092, 0.0012), (0.0065, 0.1, 0.0015), (0.0, 0.1, 0.0)]
    curve = profile_curve(points)
    curve[1 : len(curve) // 3] = curve[1 : len(curve) // 3]

    def window(zz: float) -> float:
        ramp = 0.008
        lo = np.clip((zz - 0.010) / ramp, 0, 1)
        hi = np.clip((0.078 - zz) / ramp, 0, 1)
        return float((0.5 - 0.5 * np.cos(np.pi * lo)) * (0.5 - 0.5 * np.cos(np.pi * hi)))

    def radial_map(theta: np.ndarray, zz: float) -> np.ndarray:
        groove = (0.5 * (1 + np.cos(grooves * theta))) ** 6
        return 1.0 - 0.16 * window(zz) * groove

    def ring_count(r: float, zz: float, h: float) -> int:
        natural = int(round(2 * np.pi * r / h))
        return max(6, 96 if window(zz) > 0 else natural)

    v, f = revolve(
        resample(curve, spacing, max_turn_deg=TURN), spacing, ring_count=ring_count, radial_map=radial_map
    )
    return v, f


MAKERS = {
    "pebble": make_pebble,
    "potato": make_potato,
    "mouse": make_mouse,
    "bottle": make_bottle,
    "mug": make_mug,
    "cup": make_cup,
    "screwdriver_handle": make_screwdriver_handle,
    "sphere": make_sphere,
    "ellipsoid": make_ellipsoid,
    "cylinder": make_cylinder,
    "cube": make_cube,
    "torus": make_torus,
}


def check(name: str, vertices: np.ndarray, faces: np.ndarray) -> str:
    """Assert the mesh is a closed, outward, consistently wound 2-manifold; return a summary line."""
    n = len(vertices)
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2).astype(np.int64)
    key = directed[:, 0] * n + directed[:, 1]
    twin = directed[:, 1] * n + directed[:, 0]
    if len(np.unique(key)) != len(key) or not np.all(np.isin(twin, key)):
        raise RuntimeError(f"{name}: not a closed, consistently wound 2-manifold")
    used = np.zeros(n, bool)
    used[faces.ravel()] = True
    if not used.all():
        raise RuntimeError(f"{name}: unreferenced vertices")
    volume = _signed_volume(vertices, faces)
    if volume <= 0:
        raise RuntimeError(f"{name}: not outward")
    euler = n - len(key) // 2 + len(faces)
    p = vertices[faces]
    e = [np.linalg.norm(p[:, (k + 1) % 3] - p[:, k], axis=1) for k in range(3)]
    cosines = []
    for k in range(3):
        a, b = p[:, (k + 1) % 3] - p[:, k], p[:, (k + 2) % 3] - p[:, k]
        cosines.append(np.einsum("ij,ij->i", a, b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)))
    min_angle = np.degrees(np.arccos(np.clip(np.max(cosines, axis=0), -1, 1)))
    extent = np.ptp(vertices, axis=0) * 100
    return (
        f"{name:20s} {n:6d} v {len(faces):6d} f  euler {euler:2d}"
        f"  extents {extent[0]:5.1f} x {extent[1]:5.1f} x {extent[2]:5.1f} cm"
        f"  volume {volume * 1e6:7.1f} cm3  edge {np.mean(e) * 1000:4.2f} mm"
        f"  min angle p1 {np.percentile(min_angle, 1):4.1f} deg"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=HERE, help="output folder (default: assets/)")
    parser.add_argument("names", nargs="*", help="objects to write (default: all)")
    args = parser.parse_args(argv)
    names = args.names or list(MAKERS)
    total = 0
    for name in names:
        vertices, faces = MAKERS[name]()
        print(check(name, vertices, faces))
        path = args.out / f"{name}.ply"
        write_ply(path, vertices, faces)
        total += path.stat().st_size
    print(f"wrote {len(names)} files, {total / 1e6:.2f} MB", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
