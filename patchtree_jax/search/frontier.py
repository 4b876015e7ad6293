"""Batched search for finger placements: chunked frontier expansion, the same set as the stack search.

Every element ``(i, <N_1..N_m>)`` of the paper's stack is expanded independently of the
others (Section V-C), so the set of emitted leaf tuples does not depend on the order in
which elements are processed. Here whole arrays of elements are expanded at once: find
each element's node to expand (cyclically from ``i``), gather its children from the CSR
child arrays, apply the ``<`` / ``<=`` rule against ``N_{k-1}``, run the quick test on all
new tuples in one vectorised call, keep the survivors. Arrays are processed depth-first in
chunks so that memory stays bounded however many tuples survive; leaf tuples are yielded
chunk by chunk to the evaluator.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np


def nondecreasing_tuples(a: int, m: int) -> np.ndarray:
    """All ``[C(a+m-1, m), m]`` index tuples ``0 <= i_1 <= .. <= i_m < a`` in lexicographic order."""
    if a <= 0 or m <= 0:
        return np.zeros((0, max(m, 0)), dtype=np.int64)
    rows = np.arange(a, dtype=np.int64)[:, None]
    for _ in range(m - 1):
        last = rows[:, -1]
        counts = a - last
        rep = np.repeat(np.arange(rows.shape[0]), counts)
        offs = np.arange(rep.size) - np.repeat(np.cumsum(counts) - counts, counts)
        rows = np.concatenate([rows[rep], (last[rep] + offs)[:, None]], axis=1)
    return rows


class FrontierSearch:
    """Vectorised expansion of the paper's search elements over a patch tree.

    Args:
        tree: a PatchTree (``child_ptr``, ``child_idx``, ``rank``, ``is_leaf``).
        fingers: m.
        rejects: quick test ``[B, m]`` -> ``[B]`` bool (True: reject).
        chunk: largest number of elements expanded in one vectorised step.
        max_new: largest number of new tuples one step makes (and hands to the quick test at once); a
            chunk whose elements have more children between them is split, so that memory stays bounded
            where nodes have hundreds of children.
    """

    def __init__(
        self,
        tree,
        fingers: int,
        rejects: Callable[[np.ndarray], np.ndarray],
        *,
        chunk: int = 65536,
        max_new: int = 1 << 20,
    ):
        self.m = int(fingers)
        self.child_ptr = np.asarray(tree.child_ptr, dtype=np.int64)
        self.child_idx = np.asarray(tree.child_idx, dtype=np.int64)
        self.rank = np.asarray(tree.rank, dtype=np.int64)
        self.is_leaf = np.asarray(tree.is_leaf, dtype=bool)
        self.rejects = rejects
        self.chunk = int(chunk)
        self.max_new = int(max_new)
        self.n_elements = 0  # tuples that were subjected to the quick test
        self.n_expanded = 0

    def root_elements(self) -> tuple[np.ndarray, np.ndarray]:
        """Valid m-tuples of the root's children that pass the quick test: (pointer [F], tuples [F, m])."""
        top = self.child_idx[self.child_ptr[0] : self.child_ptr[1]]
        tuples = top[nondecreasing_tuples(top.size, self.m)]
        self.n_elements += tuples.shape[0]
        keep = ~np.asarray(self.rejects(tuples), dtype=bool) if tuples.size else np.zeros(0, bool)
        tuples = tuples[keep]
        return np.zeros(tuples.shape[0], dtype=np.int64), tuples

    def _expanded_position(self, pointer: np.ndarray, tuples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(rows [r], k [r])``: the elements with an internal node, and the position of the node each
        expands (the first internal one in cyclic order from its pointer)."""
        m = self.m
        order = (pointer[:, None] + np.arange(m)[None, :]) % m  # positions in cyclic order from i
        internal = ~self.is_leaf[np.take_along_axis(tuples, order, axis=1)]
        rows = np.flatnonzero(internal.any(axis=1))
        return rows, order[rows, np.argmax(internal[rows], axis=1)]

    def expand(
        self,
        pointer: np.ndarray,
        tuples: np.ndarray,
        position: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One step for every element: returns (emitted leaf tuples, new pointers, new tuples).
        ``position``: :meth:`_expanded_position` of these elements, where the caller has it already."""
        m = self.m
        f = tuples.shape[0]
        rows, k = self._expanded_position(pointer, tuples) if position is None else position
        has = np.zeros(f, dtype=bool)
        has[rows] = True
        emitted = tuples[~has]
        if rows.size == 0:
            return emitted, np.zeros(0, np.int64), np.zeros((0, m), np.int64)
        tup = tuples[rows]
        node = tup[np.arange(rows.size), k]
        start = self.child_ptr[node]
        count = self.child_ptr[node + 1] - start
        rep = np.repeat(np.arange(rows.size), count)
        kid = self.child_idx[start[rep] + np.arange(rep.size) - np.repeat(np.cumsum(count) - count, count)]
        krep = k[rep]
        prev = tup[rep, np.maximum(krep - 1, 0)]
        prev_rank = self.rank[prev]
        kid_rank = self.rank[kid]
        ok = (krep == 0) | np.where(self.is_leaf[prev], kid_rank > prev_rank, kid_rank >= prev_rank)
        rep, kid, krep = rep[ok], kid[ok], krep[ok]
        new = tup[rep].copy()
        new[np.arange(rep.size), krep] = kid
        self.n_expanded += f
        self.n_elements += new.shape[0]
        keep = np.zeros(new.shape[0], dtype=bool)
        for lo in range(0, new.shape[0], self.max_new):  # the quick test's arrays stay bounded too
            keep[lo : lo + self.max_new] = ~np.asarray(self.rejects(new[lo : lo + self.max_new]), dtype=bool)
        return emitted, (krep[keep] + 1) % m, new[keep]

    def leaf_tuples(self) -> Iterator[np.ndarray]:
        """Yield ``[s, m]`` int64 arrays of surviving leaf tuples (distinct leaves, increasing postorder)."""
        pending = [self.root_elements()]
        while pending:
            pointer, tuples = pending.pop()
            if tuples.shape[0] > self.chunk:
                for s in range(tuples.shape[0] - self.chunk, -self.chunk, -self.chunk):
                    lo = max(s, 0)
                    pending.append((pointer[lo : s + self.chunk], tuples[lo : s + self.chunk]))
                continue
            rows, k = position = self._expanded_position(pointer, tuples)
            node = tuples[rows, k]
            new_count = int((self.child_ptr[node + 1] - self.child_ptr[node]).sum())  # before the order rule
            if tuples.shape[0] > 1 and new_count > self.max_new:
                half = tuples.shape[0] // 2  # the first half is expanded first, as with the chunks above
                pending.append((pointer[half:], tuples[half:]))
                pending.append((pointer[:half], tuples[:half]))
                continue
            emitted, pointer, tuples = self.expand(pointer, tuples, position)
            if emitted.shape[0]:
                yield emitted
            if tuples.shape[0]:
                pending.append((pointer, tuples))


def frontier_search(
    tree,
    fingers: int,
    rejects: Callable[[np.ndarray], np.ndarray],
    *,
    chunk: int = 65536,
    max_new: int = 1 << 20,
) -> np.ndarray:
    """All surviving leaf m-tuples ``[S, m]`` (order unspecified; the set equals :func:`stack_search`'s)."""
    parts = list(FrontierSearch(tree, fingers, rejects, chunk=chunk, max_new=max_new).leaf_tuples())
    if not parts:
        return np.zeros((0, int(fingers)), dtype=np.int64)
    return np.concatenate(parts, axis=0)
