"""Local optimisation of a grasp within the fingers' elementary regions (paper Section V-D).

Rounds in a random (seeded) finger order; each finger in turn moves to the 1-ring
neighbouring vertex of its own e-region with the largest quality gain (no move when none
gains); the search ends after a round in which no finger moved. The moves of all fingers
still to be adjusted in a round are evaluated in one kernel batch; after a finger moves,
the moves of the remaining fingers are re-evaluated (one batch) against the new grasp, so
the result is exactly the sequential procedure of the paper.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp


def vertex_neighbours(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """Mesh 1-ring as CSR: neighbours of vertex v are ``idx[ptr[v]:ptr[v+1]]`` (sorted, no self)."""
    f = np.asarray(faces, dtype=np.int64)
    i = np.concatenate([f[:, 0], f[:, 1], f[:, 2], f[:, 1], f[:, 2], f[:, 0]])
    j = np.concatenate([f[:, 1], f[:, 2], f[:, 0], f[:, 0], f[:, 1], f[:, 2]])
    a = sp.coo_matrix((np.ones(i.size, dtype=np.int8), (i, j)), shape=(n_vertices, n_vertices)).tocsr()
    a.sum_duplicates()
    a.sort_indices()
    a.setdiag(0)
    a.eliminate_zeros()
    return a.indptr.astype(np.int64), a.indices.astype(np.int64)


@dataclass(frozen=True)
class LocalOptResult:
    """Outcome of the local moves: final vertices ``[m]``, quality, rounds, moves, kernel evaluations,
    the quality after every accepted move (non-decreasing), ``history [moves + 1]``, and the grasp after
    every accepted move, ``path [moves + 1, m]`` (row 0 is G0)."""

    vertices: np.ndarray
    quality: float
    rounds: int
    moves: int
    evaluations: int
    history: np.ndarray
    path: np.ndarray
    hand: object = None


def local_optimise(
    start_vertices: np.ndarray,
    start_quality: float,
    *,
    region_of_vertex: np.ndarray,
    neighbours: tuple[np.ndarray, np.ndarray],
    evaluate: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    seed: int = 0,
    feasible: Callable[[np.ndarray], list] | None = None,
    start_hand: object = None,
    max_rounds: int = 10_000,
    upper_bound: Callable[[np.ndarray], np.ndarray] | None = None,
) -> LocalOptResult:
    """Hill-climb a grasp by single-finger 1-ring moves inside each finger's e-region.

    Args:
        start_vertices: ``[m]`` vertex ids of G0.
        start_quality: d(G0).
        region_of_vertex: ``[n]`` region (leaf) id of each vertex; a finger may only move to a vertex
            with the same id as its start vertex.
        neighbours: CSR 1-ring ``(ptr [n+1], idx)`` from :func:`vertex_neighbours`.
        evaluate: ``vertices [B, m] -> (force_closure [B], quality [B])``.
        seed: seeds the finger order of every round.
        feasible: optional ``vertices [B, m] -> list[solution]`` (objects with ``.feasible``); a move is
            taken only when the moved grasp stays feasible (best gain first).
        start_hand: the hand solution of G0 (returned when nothing moves).
        upper_bound: optional ``vertices [B, m] -> [B]`` certified upper bounds on the quality; moves
            whose bound is not above the current quality cannot gain and are not evaluated (the result
            is the same, with fewer kernel calls).

    Returns:
        :class:`LocalOptResult`; its quality is never below ``start_quality``.
    """
    ptr, idx = neighbours
    rng = np.random.default_rng(seed)
    cur = np.asarray(start_vertices, dtype=np.int64).copy()
    m = cur.size
    region = np.asarray(region_of_vertex)
    own = region[cur].copy()
    q_cur = float(start_quality)
    hand = start_hand
    history = [q_cur]
    path = [cur.copy()]
    evaluations = 0
    rounds = 0
    moves = 0
    for _ in range(max_rounds):
        rounds += 1
        pending = list(rng.permutation(m))
        moved_in_round = False
        while pending:
            fingers, cands = [], []
            for j in pending:
                nb = idx[ptr[cur[j]] : ptr[cur[j] + 1]]
                nb = nb[region[nb] == own[j]]
                fingers.append(np.full(nb.size, j))
                cands.append(nb)
            fj = np.concatenate(fingers) if fingers else np.zeros(0, np.int64)
            cv = np.concatenate(cands) if cands else np.zeros(0, np.int64)
            if cv.size == 0:
                break
            grasps = np.repeat(cur[None, :], cv.size, axis=0)
            grasps[np.arange(cv.size), fj] = cv
            fc = np.zeros(cv.size, dtype=bool)
            q = np.zeros(cv.size)
            todo = np.arange(cv.size)
            if upper_bound is not None:
                todo = np.flatnonzero(np.asarray(upper_bound(grasps)) > q_cur)
            if todo.size:
                fc[todo], q[todo] = evaluate(grasps[todo])
            evaluations += todo.size
            moved = False
            for pos, j in enumerate(pending):
                rows = np.flatnonzero((fj == j) & fc & (q > q_cur))
                if rows.size == 0:
                    continue
                rows = rows[np.lexsort((cv[rows], -q[rows]))]  # best gain first, ties by vertex id
                chosen = rows[0]
                if feasible is not None:
                    sols = feasible(grasps[rows])
                    ok = [r for r, s in zip(rows, sols, strict=True) if s.feasible]
                    if not ok:
                        continue
                    chosen = ok[0]
                    hand = sols[list(rows).index(chosen)]
                cur = grasps[chosen].copy()
                q_cur = float(q[chosen])
                history.append(q_cur)
                path.append(cur.copy())
                moves += 1
                moved = moved_in_round = True
                pending = pending[pos + 1 :]
                break
            if not moved:
                break
        if not moved_in_round:
            break
    return LocalOptResult(cur, q_cur, rounds, moves, evaluations, np.array(history), np.array(path), hand)
