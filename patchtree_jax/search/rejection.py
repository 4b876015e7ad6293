"""Quick rejection of a finger placement (paper Section V-B, footnote 9), vectorised over many tuples.

A tuple of patches fails the quick test when its test vectors (the vertices of the
spherical triangles ``T_N``, of the principal torque rectangles ``B_N``, or of the
solid's facets hit by a monotone patch's normals) lie on or to one side of some
plane through the origin, i.e. when some ``a != 0`` has ``a . v >= 0`` for every
test vector ``v``. Footnote 9: this happens iff the vectors lie in a plane (or a
line) or two of them, ``v_i``, ``v_j``, have a cross product whose dot products with
all the other vectors share one sign or vanish. (Proof sketch: the cone of such
``a`` is polyhedral; if the vectors span R^3 it is pointed and, when not {0}, has an
extreme ray where two independent constraints ``a . v_i = a . v_j = 0`` are active,
so ``a`` is parallel to ``v_i x v_j``.)

The paper's test ignores friction, so it can reject a tuple that achieves force
closure with friction (a cube grasped on two opposite faces and a third face has all
three normals in a half-space). :func:`cone_cap_rejects` is a conservative variant:
it rejects only when every friction cone (half-angle ``atan mu``) around every test
direction lies in one closed half-space, i.e. some unit ``a`` has
``a . v >= sin(atan mu)`` for all unit test directions ``v``. Then all contact forces
lie in that half-space and no grasp in the tuple can be force closure.
"""

from __future__ import annotations

import itertools
from functools import lru_cache

import numpy as np

from patchtree_jax._programs import stored_jit

#: Relative tolerance on the sign of ``(v_i x v_j) . v_k`` for unit vectors ("on the plane").
SIGN_TOLERANCE = 1e-9
#: The same for the float32 JAX kernel of the paper's test.
SIGN_TOLERANCE_F32 = 1e-6
PARALLEL_TOLERANCE_F32 = 1e-6
_MAX_BUCKET = 32768
_MIN_BUCKET = 256
_WORK = 1 << 24
#: Two unit vectors whose cross product is shorter than this are treated as parallel.
PARALLEL_TOLERANCE = 1e-9
#: Widths (test vectors per tuple) the quick tests see for tuples with a monotone node: about 1.3x apart,
#: so that a tuple pays for at most a third more slots than it has vectors and few kernels compile.
_WIDTHS = np.array([8, 12, 16, 20, 24, 32, 40, 48, 64, 80, 96, 128, 160, 192, 256, 320, 384, 512, 1 << 30])
#: Elements of the [B, P, K] work array per chunk (bounds the memory of one call).
_CHUNK_ELEMENTS = 3_000_000


@lru_cache(maxsize=64)
def _pairs(k: int) -> tuple[np.ndarray, np.ndarray]:
    if k < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    i, j = np.triu_indices(k, 1)
    return i.astype(np.int64), j.astype(np.int64)


@lru_cache(maxsize=64)
def _triples(k: int) -> np.ndarray:
    if k < 3:
        return np.zeros((0, 3), np.int64)
    return np.array(list(itertools.combinations(range(k), 3)), dtype=np.int64)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis, written out (elementwise, so bitwise the same in any batch)."""
    return np.stack(
        (
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ),
        axis=-1,
    )


def _unit_and_mask(vectors: np.ndarray, mask: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Normalise ``[B, K, 3]`` vectors; vanishing (or NaN, or masked-out) vectors are dropped."""
    v = np.asarray(vectors, dtype=np.float64)
    if v.ndim != 3 or v.shape[-1] != 3:
        raise ValueError(f"test vectors must have shape [B, K, 3], got {v.shape}")
    norm = np.sqrt(np.einsum("bkc,bkc->bk", v, v))
    finite = np.isfinite(norm)
    scale = np.max(np.where(finite, norm, 0.0), axis=1, keepdims=True)
    ok = finite & (norm > 1e-12 * np.maximum(scale, 1e-300)) & (norm > 0)
    if mask is not None:
        ok &= np.asarray(mask, dtype=bool)
    unit = np.where(ok[..., None], v / np.where(ok, norm, 1.0)[..., None], 0.0)
    return unit, ok


@lru_cache(maxsize=32)
def _half_space_kernel(k: int):
    """Jitted footnote-9 test for ``[B, k, 3]`` unit float32 vectors with a ``[B, k]`` mask."""
    import jax.numpy as jnp

    pi, pj = _pairs(k)

    def kernel(u, ok, tol):
        a, b = u[:, pi], u[:, pj]
        c0 = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
        c1 = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
        c2 = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
        cn = jnp.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        # (v_i x v_j) . v_k, written out so that XLA fuses it into one loop
        d = (
            c0[:, :, None] * u[:, None, :, 0]
            + c1[:, :, None] * u[:, None, :, 1]
            + c2[:, :, None] * u[:, None, :, 2]
        )
        pair_ok = ok[:, pi] & ok[:, pj] & (cn > PARALLEL_TOLERANCE_F32)
        band = tol * cn[:, :, None]  # tolerance on the normalised dot product
        one_side = jnp.all(d >= -band, axis=2) | jnp.all(d <= band, axis=2)
        return jnp.any(one_side & pair_ok, axis=1) | ~jnp.any(pair_ok, axis=1)

    return stored_jit(kernel, name=f"rejection.half_space/{k}")


def _bucket(b: int, k: int) -> int:
    """Batch sizes the jitted kernels see for ``k`` vectors per tuple: at most three per ``k`` (so each
    kernel compiles at most three times), each capped so one call touches about ``_WORK`` pair-vector
    products."""
    pairs = max(1, k * (k - 1) // 2)
    cap = max(16, 1 << int(np.floor(np.log2(max(1.0, _WORK / (pairs * k))))))
    if b <= _MIN_BUCKET:
        return min(_MIN_BUCKET, cap)
    return min(_MAX_BUCKET if b > 4096 else 4096, cap)


@lru_cache(maxsize=32)
def _separating_guess_kernel(k: int):
    """Jitted sufficient test: does the mean direction or one of the vectors separate strictly?"""
    import jax.numpy as jnp

    def kernel(u, ok, tol):
        mean = jnp.sum(u, axis=1, keepdims=True)
        cand = jnp.concatenate([mean, u], axis=1)  # [B, K+1, 3]
        d = (
            cand[:, :, None, 0] * u[:, None, :, 0]
            + cand[:, :, None, 1] * u[:, None, :, 1]
            + cand[:, :, None, 2] * u[:, None, :, 2]
        )
        cn = jnp.sqrt(jnp.sum(cand * cand, axis=-1))
        strict = (d > 4 * tol * cn[:, :, None]) | ~ok[:, None, :]
        return jnp.any(jnp.all(strict, axis=2) & (cn > 0), axis=1) & jnp.any(ok, axis=1)

    return stored_jit(kernel, name=f"rejection.separating_guess/{k}")


def _run_bucketed(kernel, u32: np.ndarray, ok: np.ndarray, tol: float) -> np.ndarray:
    b, k, _ = u32.shape
    out = np.zeros(b, dtype=bool)
    size = _bucket(b, k)
    for s in range(0, b, size):
        u = u32[s : s + size]
        m = ok[s : s + size]
        n = u.shape[0]
        if n < size:
            u = np.concatenate([u, np.zeros((size - n, k, 3), np.float32)])
            m = np.concatenate([m, np.zeros((size - n, k), bool)])
        out[s : s + n] = np.asarray(kernel(u, m, np.float32(tol)))[:n]
    return out


def half_space_rejects_unit(
    u32: np.ndarray, ok: np.ndarray, *, tol: float = SIGN_TOLERANCE_F32
) -> np.ndarray:
    """:func:`half_space_rejects` on already normalised float32 vectors ``[B, K, 3]`` with mask ``[B, K]``.

    Two passes: a cheap sufficient test (the mean direction or one of the vectors has a strictly
    positive dot product with every vector, which implies rejection), then the exact pairwise
    criterion of footnote 9 on the undecided tuples only.
    """
    b, k, _ = u32.shape
    out = np.ones(b, dtype=bool)
    if b == 0 or k < 2:
        return out
    quick = _run_bucketed(_separating_guess_kernel(k), u32, ok, tol)
    rest = np.flatnonzero(~quick)
    if rest.size:
        out[rest] = _run_bucketed(_half_space_kernel(k), u32[rest], ok[rest], tol)
    return out


def half_space_rejects(
    vectors: np.ndarray, mask: np.ndarray | None = None, *, tol: float = SIGN_TOLERANCE_F32
) -> np.ndarray:
    """Paper's quick test: do the test vectors of each tuple lie on or to one side of a plane through 0?

    Runs as jitted float32 JAX kernels over fixed batch sizes (rows are padded), so a tuple's
    verdict does not depend on the batch it comes in.

    Args:
        vectors: ``[B, K, 3]`` test vectors of B tuples (any length; only directions matter;
            a zero vector lies on every plane and is ignored).
        mask: optional ``[B, K]`` bool, False marks padding.
        tol: a dot product ``(v_i x v_j)/|v_i x v_j| . v_k`` within ``tol`` of 0 counts as on the plane.

    Returns:
        ``[B]`` bool, True where the tuple is rejected (the vectors do NOT positively span R^3).
    """
    unit, ok = _unit_and_mask(vectors, mask)
    return half_space_rejects_unit(unit.astype(np.float32), ok, tol=tol)


def cone_cap_rejects(
    vectors: np.ndarray, mask: np.ndarray | None = None, *, mu: float, tol: float = SIGN_TOLERANCE
) -> np.ndarray:
    """Friction-aware conservative test: do all friction cones around the test directions fit a half-space?

    Rejects a tuple iff some unit ``a`` has ``a . v >= sin(atan mu)`` for every unit test direction
    ``v`` (the directions fit a spherical cap of angular radius ``pi/2 - atan mu``). The smallest
    enclosing cap is centred on a direction, the midpoint of two, or the circumcentre of three of
    them, so those candidates are checked exhaustively. With ``mu = 0`` this is the paper's test
    without its "on the plane" boundary case.

    Args:
        vectors: ``[B, K, 3]`` directions (normalised here).
        mask: optional ``[B, K]`` bool padding mask.
        mu: friction coefficient (>= 0).

    Returns:
        ``[B]`` bool, True where every force in the tuple's cones lies in one closed half-space.
    """
    if mu < 0:
        raise ValueError("mu must be >= 0")
    margin = float(np.sin(np.arctan(mu)))
    unit, ok = _unit_and_mask(vectors, mask)
    b, k, _ = unit.shape
    out = np.zeros(b, dtype=bool)
    if b == 0:
        return out
    pi, pj = _pairs(k)
    tri = _triples(k)
    n_cand = k + pi.size + tri.shape[0]
    step = max(1, _CHUNK_ELEMENTS // max(1, n_cand * k))
    for s in range(0, b, step):
        u = unit[s : s + step]
        m = ok[s : s + step]
        cands = [u]
        cand_ok = [m]
        if pi.size:
            mid = u[:, pi] + u[:, pj]
            mn = np.linalg.norm(mid, axis=-1)
            pok = m[:, pi] & m[:, pj] & (mn > 1e-9)
            cands.append(mid / np.where(pok, mn, 1.0)[..., None])
            cand_ok.append(pok)
        if tri.size:
            a0, a1, a2 = u[:, tri[:, 0]], u[:, tri[:, 1]], u[:, tri[:, 2]]
            nrm = _cross(a1 - a0, a2 - a0)
            nn = np.linalg.norm(nrm, axis=-1)
            tok = m[:, tri[:, 0]] & m[:, tri[:, 1]] & m[:, tri[:, 2]] & (nn > 1e-12)
            nrm = nrm / np.where(tok, nn, 1.0)[..., None]
            sign = np.where(np.einsum("bpc,bpc->bp", nrm, a0) < 0, -1.0, 1.0)
            cands.append(nrm * sign[..., None])
            cand_ok.append(tok)
        cand = np.concatenate(cands, axis=1)  # [b, C, 3]
        cok = np.concatenate(cand_ok, axis=1)
        d = np.einsum("bpc,bkc->bpk", cand, u)
        d = np.where(m[:, None, :], d, np.inf)
        fits = np.min(d, axis=2) >= margin - tol
        out[s : s + step] = np.any(fits & cok, axis=1) & np.any(m, axis=1)
    return out


class QuickRejection:
    """The quick test of Section V-B over a patch tree's stored shapes, for many m-tuples of nodes.

    Per node it gathers the test vectors once: a monotone (stage-1) node's facet vertices
    (``mono_dirs``, de-duplicated), a normal-stage node's triangle ``T_N``, a torque-stage node's
    rectangle ``B_N`` and the triangle of its nearest normal-stage ancestor (the tree stores that
    in ``triangle``). A tuple of only torque-stage nodes is tested on the rectangles; any other
    tuple (normal-only, or mixed) on the triangles / facet vertices (the paper's mixed rule).

    Args:
        tree: a PatchTree (or any object with its arrays ``stage``, ``triangle``, ``rect``,
            ``mono_dirs_ptr``, ``mono_dirs``).
        mode: ``"paper"`` (default: footnote 9, friction ignored), ``"friction"`` (the conservative
            cone-cap variant on the normal-side vectors only, never the torque rectangles) or
            ``"none"`` (nothing is rejected; brute force through the tree).
        mu: friction coefficient used by ``mode="friction"``.
    """

    MODES = ("paper", "friction", "none")

    def __init__(self, tree, *, mode: str = "paper", mu: float = 0.5):
        if mode not in self.MODES:
            raise ValueError(f"unknown rejection mode {mode!r}; choose one of {self.MODES}")
        self.mode = mode
        self.mu = float(mu)
        self.stage = np.asarray(tree.stage, dtype=np.int8)
        n = self.stage.shape[0]
        self.triangle = np.asarray(tree.triangle, dtype=np.float64).reshape(n, 3, 3)
        self.rect = np.asarray(tree.rect, dtype=np.float64).reshape(n, 4, 3)
        ptr = np.asarray(tree.mono_dirs_ptr, dtype=np.int64)
        dirs = np.asarray(tree.mono_dirs, dtype=np.float64).reshape(-1, 3)
        per_node: list[np.ndarray] = []
        kmax = 3
        for node in np.flatnonzero(self.stage == 1):
            d = dirs[ptr[node] : ptr[node + 1]]
            d = np.unique(np.round(d, 12), axis=0) if d.size else d
            per_node.append(d)
            kmax = max(kmax, d.shape[0])
        vec = np.zeros((n, kmax, 3))
        vmask = np.zeros((n, kmax), dtype=bool)
        tri_nodes = self.stage >= 2
        vec[tri_nodes, :3] = self.triangle[tri_nodes]
        vmask[tri_nodes, :3] = True
        for node, d in zip(np.flatnonzero(self.stage == 1), per_node, strict=True):
            vec[node, : d.shape[0]] = d
            vmask[node, : d.shape[0]] = True
        self.normal_vectors = vec  # [N, Kmax, 3]
        self.normal_mask = vmask  # [N, Kmax]
        unit, ok = _unit_and_mask(vec, vmask)
        self._normal_unit, self._normal_ok = unit.astype(np.float32), ok
        rect = np.where(np.isfinite(self.rect), self.rect, 0.0)
        unit, ok = _unit_and_mask(rect, None)
        self._rect_unit, self._rect_ok = unit.astype(np.float32), ok
        self.n_tested = 0

    def _normal_side(self, tuples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unit float32 normal-side test vectors ``[B, m*k, 3]`` and their mask of node tuples."""
        b, m = tuples.shape
        # a fixed width per group (3, or the widest stage-1 node) so that each kernel compiles once
        k = 3 if np.all(self.stage[tuples] >= 2) else self._normal_unit.shape[1]
        v = self._normal_unit[tuples][:, :, :k].reshape(b, m * k, 3)
        mk = self._normal_ok[tuples][:, :, :k].reshape(b, m * k)
        return v, mk

    def _normal_side_test(self, tuples: np.ndarray, test) -> np.ndarray:
        """``test(vectors [B, K, 3], mask [B, K]) -> [B]`` on the normal-side vectors of node tuples, each
        tuple with only its own valid vectors, first, in a width of :data:`_WIDTHS` that depends on their
        count alone (so a verdict does not depend on the batch). A tuple with a monotone node is padded to
        m times the widest monotone node's vectors, most of them masked (a 5-tuple with one monotone node
        of a torus: 60 slots, 19 vectors); both tests cost O(K^3) per tuple, masked slots included."""
        v, mk = self._normal_side(tuples)
        b, k, _ = v.shape
        if k <= 3 * tuples.shape[1]:  # triangles only, every slot valid
            return test(v, mk)
        order = np.argsort(~mk, axis=1, kind="stable")  # valid vectors first, in their order
        v = np.take_along_axis(v, order[..., None], axis=1)
        mk = np.take_along_axis(mk, order, axis=1)
        width = np.minimum(_WIDTHS[np.searchsorted(_WIDTHS, mk.sum(axis=1))], k)
        out = np.zeros(b, dtype=bool)
        for w in np.unique(width):
            rows = np.flatnonzero(width == w)
            out[rows] = test(v[rows, :w], mk[rows, :w])
        return out

    def rejects(self, tuples: np.ndarray) -> np.ndarray:
        """``tuples [B, m]`` node ids -> ``[B]`` bool, True where the tuple fails the quick test."""
        tuples = np.asarray(tuples, dtype=np.int64)
        b, m = tuples.shape
        self.n_tested += b
        out = np.zeros(b, dtype=bool)
        if b == 0 or self.mode == "none":
            return out
        st = self.stage[tuples]
        if np.any(st <= 0):
            raise ValueError("the root (stage 0) cannot be part of a finger placement")
        if self.mode == "friction":
            return self._normal_side_test(tuples, lambda v, mk: cone_cap_rejects(v, mk, mu=self.mu))
        torque_only = np.all(st == 3, axis=1)
        if torque_only.any():
            sel = tuples[torque_only]
            nb = sel.shape[0]
            out[torque_only] = half_space_rejects_unit(
                self._rect_unit[sel].reshape(nb, 4 * m, 3), self._rect_ok[sel].reshape(nb, 4 * m)
            )
        rest = ~torque_only
        if rest.any():
            sel = tuples[rest]
            has_mono = np.any(self.stage[sel] == 1, axis=1)
            idx_rest = np.flatnonzero(rest)
            for group in (~has_mono, has_mono):
                if group.any():
                    out[idx_rest[group]] = self._normal_side_test(sel[group], half_space_rejects_unit)
        return out
