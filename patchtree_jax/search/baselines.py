"""Baselines for the planner with the same kernels: brute force over leaf tuples, random vertex tuples."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from patchtree_jax.search.evaluate import QualityEvaluator, TopK, bounded_best


@dataclass(frozen=True)
class BaselineResult:
    """Best grasp of a baseline: ``vertices [m]`` (empty if none is force closure), quality, evaluations
    (grasps considered), and how many are force closure (``None`` when the bound-first evaluation did
    not decide every grasp; ask for ``count_force_closure=True``)."""

    vertices: np.ndarray
    quality: float
    evaluations: int
    force_closure: int | None


def _leaf_combinations(t: int, m: int, chunk: int):
    """Yield ``[c, m]`` chunks of all ``C(t, m)`` index combinations, lexicographic, without a Python
    loop per combination (the first index is fixed per block)."""
    from patchtree_jax.search.frontier import nondecreasing_tuples

    # strictly increasing tuples = non-decreasing tuples of t - m + 1 values shifted by 0..m-1
    if m > t:
        return
    base = nondecreasing_tuples(t - m + 1, m) + np.arange(m)[None, :]
    for s in range(0, base.shape[0], chunk):
        yield base[s : s + chunk]


def brute_force_best(
    tree,
    mesh,
    fingers: int,
    evaluator: QualityEvaluator,
    *,
    chunk: int = 65536,
    limit=None,
    count_force_closure: bool = False,
):
    """Evaluate every valid leaf m-tuple (distinct leaves) on the leaves' innermost vertices.

    With the default kernels the quality kernel runs in certified-bound order (:func:`bounded_best`),
    which finds the same best tuple; ``count_force_closure`` also decides every tuple's force closure.
    Returns a :class:`BaselineResult`; raises ValueError when ``C(t, m)`` exceeds ``limit``.
    """
    leaves = np.asarray(tree.leaves, dtype=np.int64)
    t = leaves.size
    total = math.comb(t, fingers)
    if limit is not None and total > limit:
        raise ValueError(f"brute force needs {total} evaluations (> limit {limit})")
    inner = np.asarray(tree.innermost_vertex, dtype=np.int64)[leaves]
    v = np.asarray(mesh.vertices, dtype=np.float64)
    n = np.asarray(mesh.vertex_normals, dtype=np.float64)
    best_q, best, n_fc = 0.0, np.zeros(0, np.int64), 0
    if _can_bound(evaluator):
        candidates = []
        for comb in _leaf_combinations(t, fingers, chunk):
            vid = inner[comb]
            if count_force_closure:
                fc = evaluator.force_closure_only(v[vid], n[vid])
                n_fc += int(fc.sum())
                vid = vid[fc]
            candidates.append(vid)
        best, best_q = _best_by_bound(candidates, v, n, evaluator, fingers)
        return BaselineResult(best, best_q, total, n_fc if count_force_closure else None)
    for comb in _leaf_combinations(t, fingers, chunk):
        vid = inner[comb]
        fc, q = evaluator(v[vid], n[vid])
        n_fc += int(fc.sum())
        if fc.any():
            i = int(np.argmax(np.where(fc, q, -np.inf)))
            if q[i] > best_q:
                best_q, best = float(q[i]), vid[i]
    return BaselineResult(best, best_q, total, n_fc)


def random_vertex_sampling(
    mesh,
    fingers: int,
    evaluations: int,
    evaluator: QualityEvaluator,
    *,
    seed: int = 0,
    chunk: int = 65536,
    count_force_closure: bool = False,
) -> BaselineResult:
    """Best of ``evaluations`` uniformly random m-tuples of distinct mesh vertices (seeded); the bound-first
    evaluation and ``count_force_closure`` as in :func:`brute_force_best`."""
    rng = np.random.default_rng(seed)
    v = np.asarray(mesh.vertices, dtype=np.float64)
    n = np.asarray(mesh.vertex_normals, dtype=np.float64)
    nv = v.shape[0]
    best_q, best, n_fc, done = 0.0, np.zeros(0, np.int64), 0, 0
    bound = _can_bound(evaluator)
    candidates: list[np.ndarray] = []
    while done < evaluations:
        b = min(chunk, evaluations - done)
        # distinct vertices per row: sample by sorting random keys would be O(n); rejection-resample instead
        vid = rng.integers(0, nv, size=(b, fingers))
        for _ in range(100):
            srt = np.sort(vid, axis=1)
            dup = np.any(srt[:, 1:] == srt[:, :-1], axis=1)
            if not dup.any():
                break
            vid[dup] = rng.integers(0, nv, size=(int(dup.sum()), fingers))
        if bound and count_force_closure:
            fc = evaluator.force_closure_only(v[vid], n[vid])
            n_fc += int(fc.sum())
            candidates.append(vid[fc])
        elif bound:
            candidates.append(vid)
        else:
            fc, q = evaluator(v[vid], n[vid])
            n_fc += int(fc.sum())
            if fc.any():
                i = int(np.argmax(np.where(fc, q, -np.inf)))
                if q[i] > best_q:
                    best_q, best = float(q[i]), vid[i]
        done += b
    if bound:
        best, best_q = _best_by_bound(candidates, v, n, evaluator, fingers)
    counted = count_force_closure or not bound
    return BaselineResult(best, best_q, int(evaluations), n_fc if counted else None)


def _best_by_bound(candidates: list[np.ndarray], v, n, evaluator, fingers: int) -> tuple[np.ndarray, float]:
    """Best of the vertex rows ``candidates`` (list of ``[b, m]``) by :func:`bounded_best`:
    ``(vertices [m] or empty, quality)``."""
    keep = TopK(1, fingers)
    if candidates:
        bounded_best(np.concatenate(candidates), v, n, evaluator, keep, mu=evaluator.mu, rho=evaluator.rho)
    rows, q = keep.best_first()
    return (rows[0], float(q[0])) if rows.shape[0] else (np.zeros(0, np.int64), 0.0)


def _can_bound(evaluator) -> bool:
    return all(hasattr(evaluator, a) for a in ("force_closure_only", "quality_only", "mu", "rho", "batch"))
