"""Collision shape of the object: its convex hull if it is convex, else a CoACD convex decomposition.

MJX collides meshes through their convex hulls (separating-axis test over faces and edges), so
every piece handed to the scene is a convex point set. Its hull is computed by MuJoCo at compile
time with ``maxhullvert`` (at most 64 vertices, MJX's limit for mesh geoms).

Decompositions are slow (seconds to minutes), so they are cached on disk, keyed by a SHA-256 of the
vertex and face arrays and the decomposition parameters: ``$PATCHTREE_CACHE/coacd/<key>.npz``
(``PATCHTREE_CACHE`` defaults to ``~/.cache/patchtree-jax``; ``_cache`` keeps it under a size limit).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from patchtree_jax.errors import SimulationError

#: MJX's upper limit on the hull vertices of one mesh geom.
MJX_MAX_HULL_VERTICES = 64
#: Volume ratio mesh / hull above which a closed mesh is treated as convex.
CONVEX_VOLUME_RATIO = 0.97


def cache_dir() -> Path:
    """Folder of the on-disk decomposition cache (created on demand)."""
    from patchtree_jax._cache import cache_root

    return cache_root() / "coacd"


def mesh_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Signed volume (m³) enclosed by a triangle surface (divergence theorem; outward winding > 0)."""
    tri = vertices[faces]
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


def is_convex_solid(vertices: np.ndarray, faces: np.ndarray, *, ratio: float = CONVEX_VOLUME_RATIO) -> bool:
    """Whether a closed surface is (nearly) convex: its volume is at least ``ratio`` of its hull's."""
    try:
        hull = ConvexHull(vertices)
    except QhullError as exc:
        raise SimulationError(f"object mesh has no volume for a collision hull: {exc}") from exc
    volume = abs(mesh_volume(vertices, faces))
    return bool(volume >= ratio * hull.volume)


def _cache_key(vertices: np.ndarray, faces: np.ndarray, params: dict) -> str:
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(faces, dtype=np.int64).tobytes())
    digest.update(repr(sorted(params.items())).encode())
    return digest.hexdigest()[:32]


def coacd_pieces(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    threshold: float = 0.05,
    max_pieces: int = 12,
    max_hull_vertices: int = MJX_MAX_HULL_VERTICES,
    seed: int = 0,
    use_cache: bool = True,
) -> list[np.ndarray]:
    """Convex pieces ``list of [k_i, 3]`` (m, same frame as ``vertices``) of a CoACD decomposition.

    Args:
        vertices: ``[n, 3]`` metres; faces: ``[f, 3]``.
        threshold: CoACD concavity threshold (smaller: more, tighter pieces).
        max_pieces: CoACD ``max_convex_hull`` (merges pieces down to this count).
        max_hull_vertices: CoACD ``max_ch_vertex`` with decimation on.
        seed: CoACD seed (the decomposition is deterministic for a seed).
        use_cache: read/write the on-disk cache.
    """
    params = {
        "threshold": threshold,
        "max_pieces": max_pieces,
        "max_hull_vertices": max_hull_vertices,
        "seed": seed,
        "v": 1,
    }
    path = cache_dir() / f"{_cache_key(vertices, faces, params)}.npz"
    if use_cache and path.is_file():
        with np.load(path) as data:
            counts = data["counts"]
            flat = data["points"]
        return list(np.split(flat, np.cumsum(counts)[:-1]))
    try:
        import coacd
    except ImportError as exc:  # pragma: no cover - coacd is a declared dependency
        raise SimulationError("the object is not convex and CoACD (pip install coacd) is missing") from exc
    coacd.set_log_level("error")
    with contextlib.redirect_stdout(sys.stderr):
        parts = coacd.run_coacd(
            coacd.Mesh(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)),
            threshold=threshold,
            max_convex_hull=max_pieces,
            decimate=True,
            max_ch_vertex=max_hull_vertices,
            seed=seed,
        )
    pieces = [np.asarray(v, dtype=np.float64) for v, _ in parts if len(v) >= 4]
    if not pieces:
        raise SimulationError("CoACD returned no usable convex piece for the object")
    if use_cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
        np.savez(tmp, counts=np.array([len(p) for p in pieces]), points=np.concatenate(pieces))
        os.replace(tmp, path)
    return pieces


def object_collision_pieces(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    max_pieces: int = 12,
    threshold: float = 0.05,
    use_cache: bool = True,
) -> list[np.ndarray]:
    """Convex point sets ``list of [k_i, 3]`` (m) whose hulls form the object's collision shape.

    One set (the mesh's hull vertices) when the mesh is convex, else the CoACD pieces.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if is_convex_solid(vertices, faces):
        hull = ConvexHull(vertices)
        return [vertices[hull.vertices]]
    return coacd_pieces(vertices, faces, threshold=threshold, max_pieces=max_pieces, use_cache=use_cache)
