"""Force-closure and quality evaluation of many finger placements in fixed-size batches (Section V-A/V-D).

Leaf tuples are mapped to the innermost vertices of their e-regions and pushed in large
batches through the sign-only force-closure kernel, and the force-closure ones through the
Ferrari–Canny quality kernel (``patchtree_jax.grasp``). A running top-k keeps the best
force-closure placements (k = 1 without a hand; more when a hand must filter them).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np


@dataclass
class QualityEvaluator:
    """Batched ``(force_closure [B], quality [B])`` of contacts ``points, normals [B, m, 3]`` (metres).

    Attributes:
        mu: friction coefficient; rho: torque scale (m); cone: "exact" or edge count.
        batch: rows per kernel call (the kernels pad to power-of-two buckets themselves).
        evaluations: grasps evaluated so far; force_closure_evaluations / quality_evaluations: rows
        through each kernel; seconds: time spent in the kernels.
    """

    mu: float = 0.5
    rho: float = 1.0
    cone: str | int = "exact"
    batch: int = 4096
    evaluations: int = 0
    force_closure_evaluations: int = 0
    quality_evaluations: int = 0
    seconds: float = 0.0

    def __call__(self, points: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``points, normals [B, m, 3]`` -> ``(force_closure [B] bool, quality [B] float64)``.

        Two passes per chunk: the sign-only force-closure kernel on every grasp, then the quality
        kernel on the force-closure ones only (the quality of a non-force-closure grasp is 0).
        """
        from patchtree_jax.grasp import force_closure, grasp_quality

        points = np.asarray(points, dtype=np.float64)
        normals = np.asarray(normals, dtype=np.float64)
        b = points.shape[0]
        fc_out = np.zeros(b, dtype=bool)
        q_out = np.zeros(b, dtype=np.float64)
        if b == 0:
            return fc_out, q_out
        t0 = time.perf_counter()
        for s in range(0, b, self.batch):
            p = points[s : s + self.batch]
            n = normals[s : s + self.batch]
            fc = np.asarray(force_closure(p, n, mu=self.mu, rho=self.rho, cone=self.cone), dtype=bool)
            rows = np.flatnonzero(fc)
            self.force_closure_evaluations += p.shape[0]
            if rows.size:
                fc2, q = grasp_quality(p[rows], n[rows], mu=self.mu, rho=self.rho, cone=self.cone)
                q = np.asarray(q, dtype=np.float64)
                ok = np.asarray(fc2, dtype=bool) & np.isfinite(q) & (q > 0)
                fc_out[s + rows] = ok
                q_out[s + rows] = np.where(ok, q, 0.0)
                self.quality_evaluations += rows.size
        self.seconds += time.perf_counter() - t0
        self.evaluations += b
        return fc_out, q_out


class TopK:
    """Running best-k rows by quality (ties broken by arrival order, so results are deterministic)."""

    def __init__(self, k: int, m: int):
        self.k = int(k)
        self.rows = np.zeros((0, m), dtype=np.int64)
        self.quality = np.zeros(0, dtype=np.float64)
        self.order = np.zeros(0, dtype=np.int64)
        self._seen = 0

    def update(self, rows: np.ndarray, quality: np.ndarray, mask: np.ndarray) -> None:
        """Offer ``rows [B, m]`` with ``quality [B]``; only rows where ``mask`` (force closure) count."""
        arrival = self._seen + np.arange(rows.shape[0])
        self._seen += rows.shape[0]
        if not np.any(mask):
            return
        rows, quality, arrival = rows[mask], quality[mask], arrival[mask]
        all_rows = np.concatenate([self.rows, rows])
        all_q = np.concatenate([self.quality, quality])
        all_o = np.concatenate([self.order, arrival])
        keep = np.lexsort((all_o, -all_q))[: self.k]
        self.rows, self.quality, self.order = all_rows[keep], all_q[keep], all_o[keep]

    def best_first(self) -> tuple[np.ndarray, np.ndarray]:
        """``(rows [k', m], quality [k'])`` sorted best first."""
        return self.rows, self.quality
