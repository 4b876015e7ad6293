"""Quick rejection (footnote 9) against an independent LP, and stack search vs batched frontier search."""

from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.optimize import linprog

from patchtree_jax.search.frontier import FrontierSearch, frontier_search, nondecreasing_tuples
from patchtree_jax.search.rejection import QuickRejection, cone_cap_rejects, half_space_rejects
from patchtree_jax.search.stack_search import stack_search


def lp_positively_spans(vectors: np.ndarray) -> bool:
    """Independent reference: the cone of the vectors is R^3 iff each of +-e_x, +-e_y, +-e_z is a
    non-negative combination of them (six LP feasibility problems, SciPy HiGHS)."""
    v = np.asarray(vectors, float)
    for axis in range(3):
        for sign in (1.0, -1.0):
            target = np.zeros(3)
            target[axis] = sign
            res = linprog(np.zeros(v.shape[0]), A_eq=v.T, b_eq=target, bounds=(0, None), method="highs")
            if res.status != 0:
                return False
    return True


def random_sphere(rng: np.random.Generator, n: int) -> np.ndarray:
    x = rng.normal(size=(n, 3))
    return x / np.linalg.norm(x, axis=1, keepdims=True)


def test_half_space_matches_lp_on_random_sets():
    rng = np.random.default_rng(0)
    sets, expected = [], []
    for k in (3, 5, 9, 12):
        for _ in range(40):
            # clustered sets (often in a half-space) and spread sets (often spanning)
            centre = random_sphere(rng, 1)[0]
            spread = rng.uniform(0.2, 2.5)
            v = centre + spread * rng.normal(size=(k, 3))
            v *= rng.uniform(0.01, 3.0, size=(k, 1))  # lengths must not matter
            sets.append(v)
            expected.append(not lp_positively_spans(v))
    results = [bool(half_space_rejects(v[None])[0]) for v in sets]
    assert results == expected
    assert 0.2 < np.mean(expected) < 0.8  # both outcomes are exercised


def test_half_space_batched_equals_single():
    rng = np.random.default_rng(1)
    v = rng.normal(size=(500, 9, 3))
    batched = half_space_rejects(v)
    single = np.array([half_space_rejects(x[None])[0] for x in v])
    np.testing.assert_array_equal(batched, single)


def test_half_space_degenerate_cases():
    e = np.eye(3)
    octa = np.concatenate([e, -e])
    # all six axis directions span R^3, even though (e_x, -e_x) has a zero cross product
    assert not half_space_rejects(octa[None])[0]
    # vectors in a plane (however spread) lie on a plane through the origin -> rejected
    ang = np.linspace(0, 2 * np.pi, 7, endpoint=False)
    planar = np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], axis=1)
    assert half_space_rejects(planar[None])[0]
    # collinear, antipodal
    assert half_space_rejects(np.array([[[1.0, 0, 0], [-2.0, 0, 0], [3.0, 0, 0]]]))[0]
    # a tetrahedron's vertex directions span; three of them do not
    tet = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float)
    assert not half_space_rejects(tet[None])[0]
    assert half_space_rejects(tet[None, :3])[0]
    # closed half-space with vectors ON the plane: rejected ("on or to one side")
    assert half_space_rejects(np.array([[[1.0, 0, 0], [-1.0, 0, 0], [0, 1, 0], [0, 1, 1], [0, 1, -1]]]))[0]
    # zero vectors and padding are ignored
    padded = np.concatenate([tet, np.zeros((2, 3))])[None]
    assert not half_space_rejects(padded)[0]
    mask = np.array([[True, True, True, False, True, True]])
    assert half_space_rejects(padded, mask)[0]


def test_cone_cap_against_direction_sampling():
    """Friction-aware variant vs brute force: max over 100k sphere directions a of min_k a.v_k."""
    rng = np.random.default_rng(2)
    dirs = random_sphere(rng, 50_000)
    mu = 0.5
    margin = np.sin(np.arctan(mu))
    checked = 0
    for _ in range(60):
        k = int(rng.integers(3, 10))
        centre = random_sphere(rng, 1)[0]
        v = centre + rng.uniform(0.3, 1.5) * rng.normal(size=(k, 3))
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        best = np.max(np.min(dirs @ v.T, axis=1))
        if abs(best - margin) < 0.02:  # too close to call by sampling
            continue
        checked += 1
        assert bool(cone_cap_rejects(v[None], mu=mu)[0]) == bool(best >= margin), (best, margin)
    assert checked > 35
    # the conservative test never rejects what the paper's test keeps
    v = rng.normal(size=(2000, 6, 3))
    assert not np.any(cone_cap_rejects(v, mu=mu) & ~half_space_rejects(v))


def test_paper_test_can_prune_force_closure_but_friction_variant_does_not():
    """Cube faces +x, -x, +y: normals in a closed half-space (paper rejects) yet force closure with mu=0.5."""
    normals = np.array([[[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0]]])
    assert half_space_rejects(normals)[0]
    assert not cone_cap_rejects(normals, mu=0.5)[0]
    # mu = 0 is the half-space test without its boundary case: the faces above lie in a closed half-space
    # only (either verdict is allowed there); tilted 1 deg towards +y they lie in an open one, so mu = 0
    # rejects them, while mu = 0.5's cones still leave no half-space (the two are nearly opposed)
    tilt = np.radians(1.0)
    tilted = np.array([[[np.cos(tilt), np.sin(tilt), 0], [-np.cos(tilt), np.sin(tilt), 0], [0, 1.0, 0]]])
    assert cone_cap_rejects(tilted, mu=0.0)[0]
    assert not cone_cap_rejects(tilted, mu=0.5)[0]


# ---------------------------------------------------------------- synthetic patch trees (independent builder)


def icosahedron() -> tuple[np.ndarray, np.ndarray]:
    p = (1 + 5**0.5) / 2
    v = np.array(
        [[-1, p, 0], [1, p, 0], [-1, -p, 0], [1, -p, 0], [0, -1, p], [0, 1, p], [0, -1, -p], [0, 1, -p],
         [p, 0, -1], [p, 0, 1], [-p, 0, -1], [-p, 0, 1]], float)  # fmt: skip
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    f = np.array(
        [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
         [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
         [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])  # fmt: skip
    return v, f


def synthetic_tree(seed: int, n_mono: int = 2, facets_per_mono: int = 4, max_depth: int = 4, p_split=0.55):
    """A random PatchTree-shaped set of arrays: root -> monotone nodes -> facet triangles -> Gauss-map
    4-splits (stage 2) or torque 4-splits (stage 3) with random rectangles."""
    rng = np.random.default_rng(seed)
    iv, ifc = icosahedron()
    parent, stage, tri, rect, mono = [-1], [0], [np.full((3, 3), np.nan)], [np.full((4, 3), np.nan)], [None]
    kids: dict[int, list[int]] = {0: []}

    def add(par, st, t, r, md=None):
        parent.append(par)
        stage.append(st)
        tri.append(t)
        rect.append(r)
        mono.append(md)
        nid = len(parent) - 1
        kids[nid] = []
        kids[par].append(nid)
        return nid

    def grow(node, depth):
        if depth >= max_depth or rng.random() > p_split:
            return
        if stage[node] == 2 and rng.random() < 0.6:
            a, b, c = tri[node]
            ab, bc, ca = [(x + y) / np.linalg.norm(x + y) for x, y in ((a, b), (b, c), (c, a))]
            for t in ([a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]):
                grow(add(node, 2, np.array(t), np.full((4, 3), np.nan)), depth + 1)
        else:
            for _ in range(4):
                centre = rng.normal(size=3) * 0.02
                u1, u2 = np.linalg.qr(rng.normal(size=(3, 2)))[0].T
                d1, d2 = rng.uniform(0.001, 0.02, size=2)
                corners = np.array(
                    [centre + s1 * d1 / 2 * u1 + s2 * d2 / 2 * u2 for s1 in (-1, 1) for s2 in (-1, 1)]
                )
                grow(add(node, 3, tri[node].copy(), corners), depth + 1)

    for _ in range(n_mono):
        facets = rng.choice(20, size=facets_per_mono, replace=False)
        m_node = add(0, 1, np.full((3, 3), np.nan), np.full((4, 3), np.nan), iv[ifc[facets]].reshape(-1, 3))
        for fc in facets:
            grow(add(m_node, 2, iv[ifc[fc]], np.full((4, 3), np.nan)), 2)
    n = len(parent)
    # postorder ranks, left to right
    rank = np.zeros(n, np.int64)
    counter = 0

    def post(node):
        nonlocal counter
        for c in kids[node]:
            post(c)
        rank[node] = counter
        counter += 1

    post(0)
    child_ptr = np.zeros(n + 1, np.int64)
    child_ptr[1:] = np.cumsum([len(kids[i]) for i in range(n)])
    child_idx = np.array([c for i in range(n) for c in kids[i]], np.int64)
    mono_ptr = np.zeros(n + 1, np.int64)
    mono_ptr[1:] = np.cumsum([0 if d is None else len(d) for d in mono])
    mono_dirs = np.concatenate([d for d in mono if d is not None]).reshape(-1, 3)
    is_leaf = np.array([len(kids[i]) == 0 for i in range(n)])
    is_leaf[0] = False
    leaves = np.flatnonzero(is_leaf)
    leaves = leaves[np.argsort(rank[leaves])]
    return SimpleNamespace(
        parent=np.array(parent), child_ptr=child_ptr, child_idx=child_idx, stage=np.array(stage, np.int8),
        rank=rank, is_leaf=is_leaf, triangle=np.array(tri), rect=np.array(rect), mono_dirs_ptr=mono_ptr,
        mono_dirs=mono_dirs, leaves=leaves,
    )  # fmt: skip


def test_nondecreasing_tuples_lexicographic():
    got = nondecreasing_tuples(4, 3)
    want = np.array(list(itertools.combinations_with_replacement(range(4), 3)))
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("m", [3, 4])
def test_search_without_rejection_emits_every_distinct_leaf_tuple_once(m):
    tree = synthetic_tree(3, n_mono=2, facets_per_mono=2, max_depth=4)
    rej = QuickRejection(tree, mode="none")
    emitted = stack_search(tree, m, rej.rejects)
    t = tree.leaves.size
    want = {tuple(c) for c in itertools.combinations(tree.leaves.tolist(), m)}  # leaves in postorder
    got = [tuple(r) for r in emitted.tolist()]
    assert len(got) == len(set(got)) == len(want)
    assert set(got) == want
    assert t >= 8


@pytest.mark.parametrize(
    ("seed", "m", "mode"), [(0, 3, "paper"), (1, 3, "paper"), (4, 4, "paper"), (3, 3, "friction")]
)
def test_stack_and_frontier_agree(seed, m, mode):
    tree = synthetic_tree(seed, n_mono=2, facets_per_mono=3, max_depth=4)
    ref = stack_search(tree, m, QuickRejection(tree, mode=mode).rejects)
    fast = frontier_search(tree, m, QuickRejection(tree, mode=mode).rejects, chunk=97)
    # steps split so that none makes more than 5 new tuples (nor tests more at once): the same set
    split = frontier_search(tree, m, QuickRejection(tree, mode=mode).rejects, chunk=97, max_new=5)
    assert {tuple(r) for r in split.tolist()} == {tuple(r) for r in fast.tolist()}
    assert ref.shape[0] > 0
    assert ref.shape[0] == len({tuple(r) for r in ref.tolist()})
    assert {tuple(r) for r in ref.tolist()} == {tuple(r) for r in fast.tolist()}
    ranks = tree.rank[ref]
    assert np.all(np.diff(ranks, axis=1) > 0)  # distinct leaves, increasing postorder
    assert np.all(tree.is_leaf[ref])
    # the paper's pruning keeps a strict subset of all distinct leaf tuples
    total = len(list(itertools.combinations(range(tree.leaves.size), m)))
    assert ref.shape[0] < total


def test_rejected_leaf_tuples_really_fail_at_some_ancestor():
    """Every emitted tuple passes the quick test itself; FrontierSearch counts every tested element."""
    tree = synthetic_tree(5, n_mono=2, facets_per_mono=3)
    rej = QuickRejection(tree)
    fs = FrontierSearch(tree, 3, rej.rejects, chunk=50)
    out = np.concatenate(list(fs.leaf_tuples()))
    assert not np.any(QuickRejection(tree).rejects(out))
    assert fs.n_elements == rej.n_tested


def test_quick_rejection_uses_the_paper_vectors_per_case():
    """All torque-stage: rectangles B_N; mixed: torque nodes replaced by the triangle of the nearest
    normal-stage ancestor (found here by walking up the parents, not from the stored field)."""
    tree = synthetic_tree(11, n_mono=2, facets_per_mono=4, max_depth=5, p_split=0.8)
    rej = QuickRejection(tree)
    rng = np.random.default_rng(0)
    stage = tree.stage

    def ancestor_triangle(node):
        while stage[node] == 3:
            node = tree.parent[node]
        return tree.triangle[node]

    torque = np.flatnonzero(stage == 3)
    normal = np.flatnonzero(stage == 2)
    assert torque.size > 10 and normal.size > 10
    all_torque = rng.choice(torque, size=(200, 3))
    mixed = np.concatenate([rng.choice(torque, size=(200, 2)), rng.choice(normal, size=(200, 1))], axis=1)
    want_t = half_space_rejects(tree.rect[all_torque].reshape(200, 12, 3))
    want_m = half_space_rejects(
        np.array([[ancestor_triangle(n) for n in row] for row in mixed]).reshape(200, 9, 3)
    )
    np.testing.assert_array_equal(rej.rejects(all_torque), want_t)
    np.testing.assert_array_equal(rej.rejects(mixed), want_m)
    assert 0 < want_t.mean() < 1 and 0 < want_m.mean() < 1


@pytest.mark.parametrize(("mode", "facets"), [("paper", 3), ("friction", 2)])
def test_quick_rejection_of_monotone_tuples_sees_only_their_own_vectors(mode, facets, monkeypatch):
    """A tuple with a monotone node was padded to m times the widest monotone node's vectors (a 5-tuple
    of one torus patch and four triangles: 60 slots for 19 vectors), and both tests cost O(K^3) per tuple:
    `plan torus.stl -m 5` spent 103 of its 118 s there. Each tuple is now tested on its own vectors, in a
    width at most 1.5 times the count of any tuple of the call (at least 8), with the verdicts of the tests
    on the vectors gathered here from the tree (monotone facet vertices, triangles, the ancestor triangle
    of torque nodes)."""
    import patchtree_jax.search.rejection as rejection

    tree = synthetic_tree(7, n_mono=3, facets_per_mono=facets, max_depth=4)
    rej = QuickRejection(tree, mode=mode, mu=0.45)  # at 0.5, icosahedron neighbours sit on the cap's rim
    rng = np.random.default_rng(3)
    stage = tree.stage
    mono = np.flatnonzero(stage == 1)
    below = np.flatnonzero(stage >= 2)
    tuples = np.concatenate([rng.choice(mono, size=(150, 1)), rng.choice(below, size=(150, 3))], axis=1)
    tuples[:30, 1] = rng.choice(mono, size=30)  # some with two monotone nodes

    def vectors(node):
        if stage[node] == 1:
            return tree.mono_dirs[tree.mono_dirs_ptr[node] : tree.mono_dirs_ptr[node + 1]]
        while stage[node] == 3:
            node = tree.parent[node]
        return tree.triangle[node]

    want = []
    for row in tuples:
        v = np.concatenate([vectors(n) for n in row])[None]
        want.append(cone_cap_rejects(v, mu=0.45)[0] if mode == "friction" else half_space_rejects(v)[0])
    seen = []
    for name in ("half_space_rejects_unit", "cone_cap_rejects"):
        inner = getattr(rejection, name)

        def spy(v, mk, *args, _inner=inner, **kwargs):
            seen.append((v.shape[1], int(np.asarray(mk).sum(axis=1).min())))
            return _inner(v, mk, *args, **kwargs)

        monkeypatch.setattr(rejection, name, spy)
    got = rej.rejects(tuples)
    np.testing.assert_array_equal(got, np.array(want))
    assert 0 < np.mean(want) < 1
    assert seen and all(width <= max(8, 1.5 * valid) for width, valid in seen), seen
