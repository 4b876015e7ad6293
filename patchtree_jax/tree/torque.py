"""Torque PCA of many regions at once (paper Sections II-B and III).

For a region R with vertices v_1..v_k, the torques under unit normal force are τ_i = p_i × n̂_i (p in
metres about the centre of mass, n̂ unit outward; units m). PCA of L = (τ_1 - τ̄, …, τ_k - τ̄) gives the
principal axes u_1, u_2, u_3 (eigenvectors of L Lᵀ by decreasing eigenvalue) and the variations
δ_i = max_j (τ_j - τ̄)·u_i - min_j (τ_j - τ̄)·u_i, the extents of the tightest box with these axes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def vertex_torques(vertices: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Torques ``[n, 3]`` (m, i.e. N·m per N of normal force) τ = p × n̂ about the origin (centre of mass)."""
    return np.cross(np.asarray(vertices, dtype=np.float64), np.asarray(normals, dtype=np.float64))


@dataclass(frozen=True)
class GroupPCA:
    """PCA of the torques of k groups.

    Attributes:
        centroid: ``[k, 3]`` τ̄ per group (m).
        axes: ``[k, 3, 3]`` rows u1, u2, u3 (unit, right-handed; each axis' largest-magnitude
            component positive for u1 and u2, so the result is deterministic).
        low, high: ``[k, 3]`` min and max of (τ - τ̄)·u_i over the group (m).
        coords: ``[m, 3]`` (τ - τ̄)·u_i of every input row, in input order.
        std: ``[k, 3]`` standard deviation of the torques along u_i (m), sqrt(λ_i / count).
    """

    centroid: np.ndarray
    axes: np.ndarray
    low: np.ndarray
    high: np.ndarray
    coords: np.ndarray
    std: np.ndarray

    @property
    def extent(self) -> np.ndarray:
        """``[k, 3]`` δ_1, δ_2, δ_3 (m)."""
        return self.high - self.low

    def variation(self, spread: str = "extent") -> np.ndarray:
        """``[k]`` sqrt(δ_1² + δ_2² + δ_3²) (m), compared with delta_tau.

        ``spread="extent"`` (the project's convention): δ_i = max - min along u_i; ``"std"``: δ_i is the
        standard deviation along u_i (another reading of the paper's "variations", for comparison).
        """
        d = self.extent if spread == "extent" else self.std
        return np.linalg.norm(d, axis=1)

    def rectangle(self) -> np.ndarray:
        """Principal rectangles ``[k, 4, 3]``: τ̄ ± δ1/2 u1 ± δ2/2 u2 (paper II-B), corners in cyclic order."""
        d = self.extent
        u1 = self.axes[:, 0] * (d[:, 0:1] / 2)
        u2 = self.axes[:, 1] * (d[:, 1:2] / 2)
        c = self.centroid
        return np.stack([c - u1 - u2, c + u1 - u2, c + u1 + u2, c - u1 + u2], axis=1)


def grouped_pca(torques: np.ndarray, group: np.ndarray, n_groups: int) -> GroupPCA:
    """PCA of ``torques [m, 3]`` per ``group [m]`` (dense ids 0..n_groups-1, every group non-empty).

    Fully vectorised: centroids and 3×3 scatter matrices with ``bincount``, one batched ``eigh``.
    """
    tau = np.asarray(torques, dtype=np.float64)
    g = np.asarray(group, dtype=np.int64)
    count = np.bincount(g, minlength=n_groups).astype(np.float64)
    centroid = np.stack([np.bincount(g, weights=tau[:, j], minlength=n_groups) for j in range(3)], axis=1)
    centroid /= count[:, None]
    d = tau - centroid[g]
    scatter = np.empty((n_groups, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            s = np.bincount(g, weights=d[:, i] * d[:, j], minlength=n_groups)
            scatter[:, i, j] = s
            scatter[:, j, i] = s
    vals, vecs = np.linalg.eigh(scatter)  # ascending eigenvalues, columns are eigenvectors
    axes = np.transpose(vecs[:, :, ::-1], (0, 2, 1)).copy()  # rows u1, u2, u3 by decreasing variance
    for r in range(2):
        big = np.argmax(np.abs(axes[:, r]), axis=1)
        sign = np.sign(axes[np.arange(n_groups), r, big])
        sign[sign == 0] = 1.0
        axes[:, r] *= sign[:, None]
    axes[:, 2] = np.cross(axes[:, 0], axes[:, 1])
    coords = np.einsum("mij,mj->mi", axes[g], d)
    order = np.argsort(g, kind="stable")
    starts = np.concatenate([[0], np.cumsum(count[:-1].astype(np.int64))])
    sorted_coords = coords[order]
    low = np.minimum.reduceat(sorted_coords, starts, axis=0)
    high = np.maximum.reduceat(sorted_coords, starts, axis=0)
    std = np.sqrt(np.maximum(vals[:, ::-1], 0.0) / count[:, None])
    return GroupPCA(centroid=centroid, axes=axes, low=low, high=high, coords=coords, std=std)
