"""Paper-faithful stack search for finger placements over a patch tree (Section V-C), the reference.

Plain Python with an explicit stack, kept literally as the paper states it:

* the root's children ``M_1 .. M_a`` (left to right) give the valid m-tuples
  ``<M_i1, .., M_im>``, ``i1 <= .. <= im`` (repeats allowed), enumerated in reverse
  lexicographic order; each that passes the quick test is pushed as ``(1, tuple)``;
* a popped ``(i, <N_1..N_m>)`` expands ``N_i`` if it is internal, else the first internal
  ``N_k`` found cyclically from ``i+1`` to ``m`` to ``1`` to ``i-1``; ``N_k`` is replaced by each
  child ``N'`` with ``N_{k-1} < N'`` if ``N_{k-1}`` is a leaf and ``N_{k-1} <= N'`` otherwise (no
  condition for ``k = 1``); each replacement that passes the quick test is pushed as
  ``((k mod m) + 1, alpha)``, in reverse lexicographic order (so the smallest is popped first);
* an element without internal nodes holds m distinct leaves in increasing postorder and is emitted.

Indices here are 0-based (``i`` in ``0..m-1``); orders are postorder ranks.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable

import numpy as np


def _first_internal(tup: tuple[int, ...], i: int, is_leaf: np.ndarray) -> int:
    m = len(tup)
    for step in range(m):
        k = (i + step) % m
        if not is_leaf[tup[k]]:
            return k
    return -1


def stack_search(
    tree,
    fingers: int,
    rejects: Callable[[np.ndarray], np.ndarray],
    *,
    on_emit: Callable[[tuple[int, ...]], None] | None = None,
) -> np.ndarray:
    """Enumerate the surviving leaf m-tuples of a patch tree exactly as Section V-C.

    Args:
        tree: a PatchTree (uses ``child_ptr``, ``child_idx``, ``rank``, ``is_leaf``).
        fingers: m >= 1.
        rejects: quick test, ``[B, m]`` node ids -> ``[B]`` bool (True: reject), e.g.
            ``QuickRejection(tree).rejects``.
        on_emit: optional callback per emitted leaf tuple (in emission order).

    Returns:
        ``[S, m]`` int64 leaf node ids, one row per emitted element, in emission (pop) order.
    """
    m = int(fingers)
    child_ptr = np.asarray(tree.child_ptr, dtype=np.int64)
    child_idx = np.asarray(tree.child_idx, dtype=np.int64)
    rank = np.asarray(tree.rank, dtype=np.int64)
    is_leaf = np.asarray(tree.is_leaf, dtype=bool)

    def children(node: int) -> np.ndarray:
        return child_idx[child_ptr[node] : child_ptr[node + 1]]

    top = children(0)
    combos = list(itertools.combinations_with_replacement(range(top.size), m))  # lexicographic
    stack: list[tuple[int, tuple[int, ...]]] = []
    if combos:
        cand = top[np.array(combos, dtype=np.int64)]
        passed = ~np.asarray(rejects(cand), dtype=bool)
        for row in cand[passed][::-1]:  # reverse lexicographic pushes: the smallest ends on top
            stack.append((0, tuple(int(x) for x in row)))
    emitted: list[tuple[int, ...]] = []
    while stack:
        i, tup = stack.pop()
        k = _first_internal(tup, i, is_leaf)
        if k < 0:
            emitted.append(tup)
            if on_emit is not None:
                on_emit(tup)
            continue
        kids = children(tup[k])
        if k > 0:
            prev = tup[k - 1]
            if is_leaf[prev]:
                kids = kids[rank[kids] > rank[prev]]
            else:
                kids = kids[rank[kids] >= rank[prev]]
        if kids.size == 0:
            continue
        kids = kids[np.argsort(rank[kids], kind="stable")]
        cand = np.repeat(np.array(tup, dtype=np.int64)[None, :], kids.size, axis=0)
        cand[:, k] = kids
        passed = ~np.asarray(rejects(cand), dtype=bool)
        nxt = (k + 1) % m
        for row in cand[passed][::-1]:
            stack.append((nxt, tuple(int(x) for x in row)))
    return np.array(emitted, dtype=np.int64).reshape(-1, m)
