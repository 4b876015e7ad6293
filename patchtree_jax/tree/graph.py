"""Vertex-graph operations on a triangle mesh, vectorised: edges, labelled components, small-piece merging,
and distance to a region's boundary.

Every function works on all regions of a labelling at once (one sparse-graph pass), so that a whole
level of the patch tree costs O(n) NumPy/SciPy work and no Python loop over vertices or regions.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, dijkstra


def mesh_edges(faces: np.ndarray) -> np.ndarray:
    """Unique undirected edges ``[E, 2]`` int64 (``i < j``, sorted) of triangles ``faces [f, 3]``."""
    f = np.asarray(faces, dtype=np.int64)
    a = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    b = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    keep = lo != hi
    n = int(f.max()) + 1 if f.size else 0
    code = np.sort(lo[keep] * n + hi[keep])
    code = code[np.concatenate([[True], code[1:] != code[:-1]])] if code.size else code
    return np.stack([code // n, code % n], axis=1) if n else np.zeros((0, 2), np.int64)


def _dense(values: np.ndarray) -> tuple[np.ndarray, int]:
    """Map non-negative ints ``[m]`` to 0..k-1 preserving order (O(m + max), no sort)."""
    if values.size == 0:
        return values.astype(np.int64), 0
    present = np.zeros(int(values.max()) + 1, dtype=bool)
    present[values] = True
    index = np.cumsum(present) - 1
    return index[values], int(index[-1]) + 1


def canonical_relabel(comp: np.ndarray, key: np.ndarray | None = None) -> np.ndarray:
    """Renumber labels ``comp [n]`` (-1 = none) to 0..k-1 ordered by (key of the label, smallest vertex).

    ``key [n]`` (optional) is constant on each label; labels are ordered first by it.
    """
    comp = np.asarray(comp, dtype=np.int64)
    out = np.full(comp.shape, -1, dtype=np.int64)
    valid = np.flatnonzero(comp >= 0)
    if valid.size == 0:
        return out
    inverse, k = _dense(comp[valid])
    first = np.full(k, np.iinfo(np.int64).max, dtype=np.int64)
    np.minimum.at(first, inverse, valid)
    if key is None:
        order = np.argsort(first, kind="stable")
    else:
        key_of_label = np.asarray(key, dtype=np.int64)[first]
        order = np.lexsort((first, key_of_label))
    rank = np.empty(k, dtype=np.int64)
    rank[order] = np.arange(k)
    out[valid] = rank[inverse]
    return out


def label_components(edges: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Connected pieces of every label class: ``comp [n]`` (-1 where ``labels < 0``).

    Two vertices are in the same piece iff a path of mesh edges joins them through vertices of the
    same label (a DFS that backtracks at label changes, as the paper's monotone traversal). Pieces are
    numbered by (label, smallest vertex index). Only the labelled vertices enter the sparse graph.

    Args:
        edges: ``[E, 2]`` mesh edges.
        labels: ``[n]`` int, -1 for vertices outside every region.
    """
    labels = np.asarray(labels, dtype=np.int64)
    n = labels.shape[0]
    sub = np.flatnonzero(labels >= 0)
    out = np.full(n, -1, dtype=np.int64)
    if sub.size == 0:
        return out
    local = np.full(n, -1, dtype=np.int64)
    local[sub] = np.arange(sub.size)
    la, lb = labels[edges[:, 0]], labels[edges[:, 1]]
    keep = (la == lb) & (la >= 0)
    ea, eb = local[edges[keep, 0]], local[edges[keep, 1]]
    m = sub.size
    graph = sp.csr_matrix((np.ones(ea.size, dtype=np.int8), (ea, eb)), shape=(m, m))
    _, comp = connected_components(graph, directed=False)
    out[sub] = comp
    return canonical_relabel(out, np.where(labels >= 0, labels, 0))


def merge_small_components(
    edges: np.ndarray,
    comp: np.ndarray,
    group: np.ndarray,
    key: np.ndarray,
    weight: np.ndarray,
    min_weight: float,
    protect_heaviest_per_key: bool = False,
    max_passes: int = 64,
) -> tuple[np.ndarray, np.ndarray]:
    """Merge every piece lighter than ``min_weight`` into the neighbouring piece of the same group with
    which it shares the most mesh edges (the longest common boundary).

    Chains and mutual choices are resolved by taking connected components of the "merges into" graph, so
    the result does not depend on any processing order. A merged piece takes the ``key`` (e.g. monotone
    type, child slot) of its heaviest member (ties: the lower piece id). Repeats until no light piece
    has a neighbour in its group. Pieces without such a neighbour stay as they are.

    Args:
        edges: ``[E, 2]`` mesh edges.
        comp: ``[n]`` piece id per vertex (-1 = outside every piece), e.g. from :func:`label_components`.
        group: ``[n]`` pieces merge only within a group (e.g. the parent node); constant per piece.
        key: ``[n]`` label carried by each piece; constant per piece.
        weight: ``[n]`` vertex weight (vertex area, or 1 to count vertices).
        min_weight: pieces with total weight below this merge.
        protect_heaviest_per_key: never merge the heaviest piece of each key (within its group): only
            the detached fragments of a child merge, every child keeps its main piece, so a split
            into several children always makes progress.

    Returns:
        ``(comp [n], key [n])`` canonical piece ids (ordered by key, smallest vertex) and their keys.
    """
    comp = np.asarray(comp, dtype=np.int64).copy()
    key = np.asarray(key, dtype=np.int64).copy()
    group = np.asarray(group, dtype=np.int64)
    weight = np.asarray(weight, dtype=np.float64)
    for _ in range(max_passes):
        valid = comp >= 0
        if not np.any(valid):
            break
        k = int(comp.max()) + 1
        w = np.bincount(comp[valid], weights=weight[valid], minlength=k)
        small = w < min_weight
        if protect_heaviest_per_key:
            comp_key = np.zeros(k, dtype=np.int64)
            comp_key[comp[valid]] = key[valid] * (int(group.max()) + 2) + group[valid]
            alive = np.bincount(comp[valid], minlength=k) > 0
            ids = np.flatnonzero(alive)
            order = np.lexsort((ids, -w[ids], comp_key[ids]))
            head = np.ones(order.size, dtype=bool)
            head[1:] = comp_key[ids][order][1:] != comp_key[ids][order][:-1]
            small[ids[order][head]] = False
        if not np.any(small[comp[valid]]):
            break
        ca, cb = comp[edges[:, 0]], comp[edges[:, 1]]
        touch = (ca >= 0) & (cb >= 0) & (ca != cb)
        touch[touch] = small[ca[touch]] | small[cb[touch]]
        e = edges[touch]
        ca, cb = ca[touch], cb[touch]
        cross = group[e[:, 0]] == group[e[:, 1]]
        a, b = ca[cross], cb[cross]
        src = np.concatenate([a, b])
        dst = np.concatenate([b, a])
        sel = small[src]
        src, dst = src[sel], dst[sel]
        if src.size == 0:
            break
        pair = np.sort(src * k + dst)
        start = np.flatnonzero(np.concatenate([[True], pair[1:] != pair[:-1]]))
        pairs = pair[start]
        counts = np.diff(np.concatenate([start, [pair.size]]))
        ps, pd = pairs // k, pairs % k
        # best neighbour per small piece: most shared edges, then heavier, then lower id
        order = np.lexsort((pd, -w[pd], -counts, ps))
        ps, pd = ps[order], pd[order]
        first = np.ones(ps.size, dtype=bool)
        first[1:] = ps[1:] != ps[:-1]
        ps, pd = ps[first], pd[first]
        graph = sp.csr_matrix((np.ones(ps.size, dtype=np.int8), (ps, pd)), shape=(k, k))
        _, union = connected_components(graph, directed=False)
        # key of the heaviest member of each union
        ku = int(union.max()) + 1
        member_order = np.lexsort((np.arange(k), -w, union))
        head = np.ones(k, dtype=bool)
        head[1:] = union[member_order][1:] != union[member_order][:-1]
        rep = np.empty(ku, dtype=np.int64)
        rep[union[member_order][head]] = member_order[head]
        comp_key = np.zeros(k, dtype=np.int64)
        comp_key[comp[valid]] = key[valid]
        new_comp = union[comp[valid]]
        comp[valid] = new_comp
        key[valid] = comp_key[rep[new_comp]]
    comp = canonical_relabel(comp, np.where(comp >= 0, key, 0))
    return comp, key


def boundary_distance(
    vertices: np.ndarray, edges: np.ndarray, region: np.ndarray, on_boundary: np.ndarray
) -> np.ndarray:
    """Graph-geodesic distance ``[n]`` (metres, along mesh edges inside the region) from every vertex to
    the boundary of its region.

    A vertex is on its region's boundary when it has a mesh neighbour in another region (or excluded),
    or ``on_boundary`` marks it (an open mesh border). One multi-source Dijkstra over the graph of
    intra-region edges serves all regions at once. Regions without any boundary vertex (a closed
    component forming one region) get ``inf`` everywhere.

    Args:
        vertices: ``[n, 3]`` metres.
        edges: ``[E, 2]`` mesh edges.
        region: ``[n]`` region id per vertex (-1 outside every region).
        on_boundary: ``[n]`` bool, extra boundary vertices.
    """
    n = vertices.shape[0]
    ra, rb = region[edges[:, 0]], region[edges[:, 1]]
    inside = (ra == rb) & (ra >= 0)
    border = np.asarray(on_boundary, dtype=bool).copy()
    cut = ~inside
    border[edges[cut, 0]] = True
    border[edges[cut, 1]] = True
    border &= region >= 0
    e = edges[inside]
    length = np.linalg.norm(vertices[e[:, 0]] - vertices[e[:, 1]], axis=1)
    length = np.maximum(length, 1e-300)  # zero-length edges still connect
    graph = sp.csr_matrix((length, (e[:, 0], e[:, 1])), shape=(n, n))
    sources = np.flatnonzero(border)
    if sources.size == 0:
        return np.full(n, np.inf)
    return dijkstra(graph, directed=False, indices=sources, min_only=True)
