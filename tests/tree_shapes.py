"""Analytic test meshes for the tree tests (built here, independent of the package's assets)."""

from __future__ import annotations

import numpy as np
import trimesh


def icosphere(radius: float = 0.05, subdivisions: int = 3) -> tuple[np.ndarray, np.ndarray]:
    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(s.vertices), np.asarray(s.faces)


def ellipsoid(axes=(0.06, 0.04, 0.03), subdivisions: int = 4) -> tuple[np.ndarray, np.ndarray]:
    v, f = icosphere(1.0, subdivisions)
    return v * np.asarray(axes), f


def torus(major: float = 0.05, minor: float = 0.02, n_major: int = 64, n_minor: int = 32):
    t = trimesh.creation.torus(
        major_radius=major, minor_radius=minor, major_sections=n_major, minor_sections=n_minor
    )
    return np.asarray(t.vertices), np.asarray(t.faces)


def closed_cylinder(
    radius: float = 0.03, height: float = 0.1, n_theta: int = 48, n_z: int = 24, n_rings: int = 8
) -> tuple[np.ndarray, np.ndarray]:
    """Closed cylinder (axis z) with vertices on the side grid and concentric rings on the flat caps."""
    theta = 2 * np.pi * np.arange(n_theta) / n_theta
    z = np.linspace(-height / 2, height / 2, n_z + 1)
    side = np.stack(
        [
            np.repeat(radius * np.cos(theta)[None], n_z + 1, 0),
            np.repeat(radius * np.sin(theta)[None], n_z + 1, 0),
            np.repeat(z[:, None], n_theta, 1),
        ],
        axis=-1,
    ).reshape(-1, 3)

    def sid(j, i):
        return j * n_theta + (i % n_theta)

    faces = []
    for j in range(n_z):
        for i in range(n_theta):
            a, b, c, d = sid(j, i), sid(j, i + 1), sid(j + 1, i + 1), sid(j + 1, i)
            faces += [[a, b, c], [a, c, d]]
    verts = [side]
    count = side.shape[0]
    for top in (True, False):
        zc = height / 2 if top else -height / 2
        rim_row = n_z if top else 0
        prev = [sid(rim_row, i) for i in range(n_theta)]
        for k in range(n_rings - 1, 0, -1):
            r = radius * k / n_rings
            ring = np.stack([r * np.cos(theta), r * np.sin(theta), np.full(n_theta, zc)], axis=1)
            ids = list(range(count, count + n_theta))
            verts.append(ring)
            count += n_theta
            for i in range(n_theta):
                a, b = prev[i], prev[(i + 1) % n_theta]
                c, d = ids[(i + 1) % n_theta], ids[i]
                faces += [[a, b, c], [a, c, d]] if top else [[a, c, b], [a, d, c]]
            prev = ids
        centre = count
        verts.append(np.array([[0.0, 0.0, zc]]))
        count += 1
        for i in range(n_theta):
            a, b = prev[i], prev[(i + 1) % n_theta]
            faces.append([a, b, centre] if top else [a, centre, b])
    return np.concatenate(verts), np.asarray(faces, dtype=np.int64)
