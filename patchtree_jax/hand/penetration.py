"""Hand–object penetration: surface samples of the hand's collision geoms against the object mesh.

Every collision geom of the hand (group 3: boxes, capsules, cylinders, spheres and the convex hulls of
the mesh geoms, as MuJoCo collides them) is sampled on its surface, about ``SAMPLE_SPACING_M`` (3 mm)
apart (its vertices plus even surface samples; a convex geom of radius rho pressed into the object can
hide at most about spacing^2 / (8 rho) of depth between samples, 0.2 mm for the 5-9 mm finger
radii). At a solution the samples are placed by forward kinematics, mapped into the object frame
and tested against the object (``ObjectDistance``):

* inside or not: parity of the crossings of a vertical ray (+z) with the mesh triangles, found
  through a uniform xy grid of triangle buckets (exact for a closed mesh, up to rays through edges);
* depth of an inside sample: distance to the nearest point of the object surface subdivided to edges
  of at most ``SURFACE_EDGE_M`` (0.5 mm), a KD-tree query. It over-estimates the exact distance to
  the surface by at most ``edge / sqrt(3)`` (0.29 mm): penetration is never under-reported. Depths
  beyond ``FINE_DEPTH_M`` (3 mm, infeasible anyway) are the distance to the nearest
  mesh vertex instead, a cheaper upper bound.

The reported penetration is the largest depth (0 when no sample is inside). Geoms whose bounding
sphere misses the object's are culled before any sample is placed.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass

import mujoco
import numpy as np
import trimesh
from scipy.spatial import ConvexHull, cKDTree

SAMPLE_SPACING_M = 0.003


@dataclass(frozen=True, eq=False)
class HandSurfaceSamples:
    """Surface samples of the hand's collision geoms.

    Attributes:
        body: ``[k]`` body id of each sample's geom.
        local: ``[k, 3]`` m, sample positions in that body's frame.
        geom: ``[k]`` geom id of each sample.
    """

    body: np.ndarray
    local: np.ndarray
    geom: np.ndarray


def _rot(quat: np.ndarray) -> np.ndarray:
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=np.float64))
    return mat.reshape(3, 3)


def _primitive_surface(model: mujoco.MjModel, g: int) -> trimesh.Trimesh:
    """A triangle mesh of a geom's surface in the geom frame."""
    kind, size = model.geom_type[g], model.geom_size[g]
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[16, 16])
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=24)
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return trimesh.creation.box(extents=2 * size[:3])
    if kind == mujoco.mjtGeom.mjGEOM_MESH:
        mesh = model.geom_dataid[g]
        start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        verts = np.asarray(model.mesh_vert[start : start + count], dtype=np.float64)
        hull = ConvexHull(verts)
        return trimesh.Trimesh(verts, hull.simplices, process=False)
    raise ValueError(f"unsupported geom type {kind}")


@functools.lru_cache(maxsize=4)
def _samples_cached(model_id: int, model: mujoco.MjModel, spacing: float) -> HandSurfaceSamples:
    bodies, locals_, geoms = [], [], []
    for g in range(model.ngeom):
        if model.geom_group[g] != 3:
            continue
        surface = _primitive_surface(model, g)
        count = int(np.ceil(surface.area / spacing**2))
        even, _ = trimesh.sample.sample_surface_even(surface, count, radius=0.5 * spacing, seed=int(g))
        pts = np.concatenate([surface.vertices, even], axis=0)
        pts = pts @ _rot(model.geom_quat[g]).T + model.geom_pos[g]
        bodies.append(np.full(len(pts), model.geom_bodyid[g]))
        locals_.append(pts)
        geoms.append(np.full(len(pts), g))
    return HandSurfaceSamples(
        body=np.concatenate(bodies), local=np.concatenate(locals_), geom=np.concatenate(geoms)
    )


def hand_surface_samples(model: mujoco.MjModel, spacing: float = SAMPLE_SPACING_M) -> HandSurfaceSamples:
    """Surface samples of every collision geom (group 3) of ``model`` (cached per model)."""
    return _samples_cached(id(model), model, float(spacing))


def samples_in_world(samples: HandSurfaceSamples, xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray:
    """World positions ``[..., k, 3]`` of the samples given body frames ``xpos [..., nb, 3]``,
    ``xmat [..., nb, 3, 3]``."""
    rot = xmat[..., samples.body, :, :]
    return xpos[..., samples.body, :] + np.einsum("...kij,kj->...ki", rot, samples.local)


SURFACE_EDGE_M = 0.0005
SDF_RESOLUTION = 40
SDF_CAP_M = 0.02
FINE_DEPTH_M = 0.003


def vertex_gap_m(vertices: np.ndarray, faces: np.ndarray) -> float:
    """m: how far a point of the surface ``(vertices [n, 3], faces [f, 3])`` can be from its nearest mesh
    vertex, at most: the longest edge over sqrt(3). So the distance to the nearest vertex, less this, is a
    lower bound on the distance to the surface."""
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    return float(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=-1).max()) / np.sqrt(3.0)


class ObjectDistance:
    """Inside test and conservative depth of points against one closed triangle mesh (object frame).

    Args:
        vertices: ``[n, 3]`` m; faces: ``[f, 3]`` int.
        surface_edge: longest edge (m) of the subdivided surface used for depths (see module docstring).
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, surface_edge: float = SURFACE_EDGE_M):
        self.vertices = np.asarray(vertices, dtype=np.float64)
        self.faces = np.asarray(faces, dtype=np.int64)
        self._sdf_cache: dict = {}
        tri = self.vertices[self.faces]
        self.lo, self.hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
        # keep the KD-tree below ~2 million points on large objects
        self.surface_edge = max(surface_edge, float(np.sqrt(area / 1e6)))
        dense, _ = trimesh.remesh.subdivide_to_size(
            self.vertices, self.faces, max_edge=self.surface_edge, max_iter=30
        )
        self.tree = cKDTree(dense)
        self.vertex_tree = cKDTree(self.vertices)
        self.vertex_gap = vertex_gap_m(self.vertices, self.faces)
        # xy buckets of triangles for the vertical ray test
        self.tri = tri
        span = np.maximum(self.hi[:2] - self.lo[:2], 1e-9)
        g = int(np.clip(np.sqrt(len(tri) / 2.0), 1, 512))
        self.grid = g
        self.cell = span / g
        tmin = np.floor((tri[:, :, :2].min(axis=1) - self.lo[:2]) / self.cell).astype(np.int64).clip(0, g - 1)
        tmax = np.floor((tri[:, :, :2].max(axis=1) - self.lo[:2]) / self.cell).astype(np.int64).clip(0, g - 1)
        nx, ny = tmax[:, 0] - tmin[:, 0] + 1, tmax[:, 1] - tmin[:, 1] + 1
        counts = nx * ny
        face_rep = np.repeat(np.arange(len(tri)), counts)
        offs = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        cx = tmin[face_rep, 0] + offs % nx[face_rep]
        cy = tmin[face_rep, 1] + offs // nx[face_rep]
        cell_id = cx * g + cy
        order = np.argsort(cell_id, kind="stable")
        cell_id, face_rep = cell_id[order], face_rep[order]
        per_cell = np.bincount(cell_id, minlength=g * g)
        width = max(int(per_cell.max()), 1)
        start = np.cumsum(per_cell) - per_cell
        slot = np.arange(len(cell_id)) - start[cell_id]
        self.buckets = np.full((g * g, width), -1, dtype=np.int64)
        self.buckets[cell_id, slot] = face_rep

    def inside(self, points: np.ndarray) -> np.ndarray:
        """``[k]`` bool: points ``[k, 3]`` strictly inside the closed mesh (vertical-ray parity)."""
        points = np.asarray(points, dtype=np.float64)
        result = np.zeros(len(points), dtype=bool)
        box = np.all((points >= self.lo) & (points <= self.hi), axis=1)
        idx = np.flatnonzero(box)
        if idx.size == 0:
            return result
        p = points[idx]
        c = np.floor((p[:, :2] - self.lo[:2]) / self.cell).astype(np.int64).clip(0, self.grid - 1)
        cand = self.buckets[c[:, 0] * self.grid + c[:, 1]]  # [k, w]
        valid = cand >= 0
        t = self.tri[np.where(valid, cand, 0)]  # [k, w, 3, 3]
        a, b, cc = t[..., 0, :], t[..., 1, :], t[..., 2, :]
        px, py = p[:, None, 0], p[:, None, 1]

        def edge(u, v):
            return (v[..., 0] - u[..., 0]) * (py - u[..., 1]) - (v[..., 1] - u[..., 1]) * (px - u[..., 0])

        e0, e1, e2 = edge(a, b), edge(b, cc), edge(cc, a)
        inside_xy = ((e0 > 0) & (e1 > 0) & (e2 > 0)) | ((e0 < 0) & (e1 < 0) & (e2 < 0))
        total = e0 + e1 + e2
        safe = np.where(np.abs(total) > 1e-300, total, 1.0)
        z = (e1 * a[..., 2] + e2 * b[..., 2] + e0 * cc[..., 2]) / safe  # barycentric z of the crossing
        crosses = valid & inside_xy & (z > p[:, None, 2])
        result[idx] = (crosses.sum(axis=1) % 2) == 1
        return result

    def sdf_grid(
        self, resolution: int = SDF_RESOLUTION, margin: float = SDF_CAP_M, cap: float = SDF_CAP_M
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """Signed distance on a regular grid (for the IK's smooth penetration penalty).

        Returns ``(values [G, G, G], origin [3], spacing)``: metres, positive outside, negative inside,
        clamped to ``[-cap, cap]``; the cube spans the bounding box plus ``margin``; ``G = resolution``.
        Distances come from the dense surface samples (within ``edge / sqrt(3)`` of the exact one).
        """
        key = (resolution, margin, cap)
        if key in self._sdf_cache:
            return self._sdf_cache[key]
        centre = 0.5 * (self.lo + self.hi)
        half = 0.5 * float(np.max(self.hi - self.lo)) + margin
        spacing = 2.0 * half / (resolution - 1)
        origin = centre - half
        axis = np.arange(resolution) * spacing
        grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3) + origin
        dist = self.tree.query(grid, distance_upper_bound=cap)[0]
        dist = np.minimum(dist, cap)
        inside = np.concatenate([self.inside(grid[i : i + 8192]) for i in range(0, len(grid), 8192)])
        values = np.where(inside, -dist, dist).reshape(resolution, resolution, resolution)
        self._sdf_cache[key] = (values, origin, spacing)
        return values, origin, spacing

    def depth(self, points: np.ndarray) -> np.ndarray:
        """``[k]`` m >= 0: conservative depth of points inside the mesh (0 outside)."""
        points = np.asarray(points, dtype=np.float64)
        out = np.zeros(len(points))
        ins = self.inside(points)
        if ins.any():
            p = points[ins]
            depth = self.vertex_tree.query(p)[0]  # upper bound; minus vertex_gap: lower bound
            shallow = depth - self.vertex_gap < FINE_DEPTH_M
            if shallow.any():
                fine = self.tree.query(p[shallow], distance_upper_bound=FINE_DEPTH_M)[0]
                depth[shallow] = np.where(np.isfinite(fine), fine, depth[shallow])
            out[ins] = depth
        return out


def penetration_depth(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Depth ``[k]`` (m, >= 0) of points ``[k, 3]`` inside the closed mesh ``(vertices, faces)``."""
    return object_distance(vertices, faces).depth(points)


_CACHE: dict[tuple[int, int, bytes], ObjectDistance] = {}


def object_distance(vertices: np.ndarray, faces: np.ndarray) -> ObjectDistance:
    """An ``ObjectDistance`` for the mesh, cached (a few meshes) by a digest of its arrays."""
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    key = (len(v), len(f), hashlib.sha1(v.tobytes() + f.tobytes()).digest())
    if key not in _CACHE:
        if len(_CACHE) >= 4:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = ObjectDistance(v, f)
    return _CACHE[key]
