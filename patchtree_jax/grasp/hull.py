"""Certified Ferrari–Canny quality by an expanding inner polytope (Zheng's method, EPA-style), one grasp.

The quality of equation (1), ``d = min_{|u|=1} max_{w in W} u^T w``, is bracketed by an inner polytope
``P`` of points of ``W`` (so ``P`` lies in ``CH(W)``):

* lower bound: when the origin is inside ``P``, its distance to the boundary of ``P``, the least facet
  offset ``b_min``, is at most the distance to the boundary of ``CH(W)``, which is ``d``;
* upper bound: for any unit ``u``, the support value ``h(u) = max_{w in W} u^T w`` is at least ``d``;
  ``h(u) < 0`` certifies that the origin is outside ``CH(W)`` (not force closure).

Each step takes the facet of least offset, queries the support point ``s`` of ``W`` along its normal
(closed form for exact disks, a maximum over edge points for ``cone=k``) and adds ``s`` to ``P`` by
beneath–beyond: visible facets are removed, horizon ridges (5-vertex subsets that occur exactly once
among the visible facets' ridges, found by sorting 30-bit keys) are coned to ``s``.  Everything has a fixed
capacity so that the step is a fixed-shape function that ``vmap`` batches; running out of any capacity or
of the iteration budget stops the grasp with ``converged = False`` and its (still certified) bracket.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from patchtree_jax.grasp.wrench import contact_wrench_disks, disk_boundary_points, unit_normals, wrench_scale

DIM = 6
MAX_VERTICES = 64  # vertex indices take 6 bits in a ridge key (5 x 6 = 30 bits of an int32)
_BITS = 6
_NO_KEY = jnp.iinfo(jnp.int32).max


class Capacities(NamedTuple):
    """Fixed sizes of one grasp's polytope: facets, visible facets per step, new facets per step."""

    facets: int
    visible: int
    horizon: int


class HullResult(NamedTuple):
    """Per-grasp outcome (scalars): certified bracket, verdict, and bookkeeping."""

    force_closure: jnp.ndarray  # bool: origin certified inside the inner polytope
    quality: jnp.ndarray  # the certified lower bound (0 unless force closure)
    lower: jnp.ndarray  # certified lower bound on d (clipped at 0)
    upper: jnp.ndarray  # certified upper bound on d (<= 0: certified not force closure)
    converged: jnp.ndarray  # bool: gap closed within tolerance (or verdict certified)
    iterations: jnp.ndarray  # int32 support queries made
    n_facets: jnp.ndarray  # int32 facets of the final inner polytope
    overflow: jnp.ndarray  # bool: stopped because a capacity ran out
    max_visible: jnp.ndarray  # int32 most facets visible from one inserted point (capacity sizing)
    max_horizon: jnp.ndarray  # int32 most horizon ridges of one insertion (capacity sizing)


def _dot(a: jnp.ndarray, b: jnp.ndarray) -> jnp.ndarray:
    """``sum_c a[..., c] b[..., c]`` over the last axis, as a fixed left-to-right sum of products.

    Used instead of ``@``/``einsum`` for the tiny 6-vectors so that the rounding is the same however XLA
    partitions or tiles the batch (sharded and one-device runs give identical bits)."""
    acc = a[..., 0] * b[..., 0]
    for c in range(1, a.shape[-1]):
        acc = acc + a[..., c] * b[..., c]
    return acc


def _facet_normal(edges: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Unit vector ``n [..., 6]`` orthogonal to the 5 rows of ``edges [..., 5, 6]`` (modified Gram–Schmidt),
    and how far it is from that, ``max_i |n . edges_i| [...]`` (computed, rounding not counted).

    Written component by component (lists of ``[...]`` arrays) so that XLA fuses it into one elementwise
    loop over the batch instead of many reductions over axes of length 6.
    """
    tiny = jnp.finfo(edges.dtype).tiny
    rows = [[edges[..., i, c] for c in range(DIM)] for i in range(5)]

    def dot(x, y):
        acc = x[0] * y[0]
        for c in range(1, DIM):
            acc = acc + x[c] * y[c]
        return acc

    qs: list[list[jnp.ndarray]] = []
    for v in rows:
        for q in qs:
            d = dot(v, q)
            v = [v[c] - d * q[c] for c in range(DIM)]
        r = jax.lax.rsqrt(jnp.maximum(dot(v, v), tiny))
        qs.append([v[c] * r for c in range(DIM)])
    # I - Q^T Q = n n^T: its column with the largest diagonal entry is n times a nonzero number.
    diag = [1.0 - sum(q[c] * q[c] for q in qs) for c in range(DIM)]
    best = diag[0]
    col = [q[0] for q in qs]  # Q[:, k] for the best k so far
    onehot = [jnp.ones_like(best)] + [jnp.zeros_like(best) for _ in range(DIM - 1)]
    for k in range(1, DIM):
        better = diag[k] > best
        best = jnp.where(better, diag[k], best)
        col = [jnp.where(better, q[k], ci) for q, ci in zip(qs, col, strict=True)]
        onehot = [jnp.where(better, 1.0 if c == k else 0.0, onehot[c]) for c in range(DIM)]
    n = [onehot[c] - sum(ci * q[c] for ci, q in zip(col, qs, strict=True)) for c in range(DIM)]
    for q in qs:  # re-project once for accuracy
        d = dot(n, q)
        n = [n[c] - d * q[c] for c in range(DIM)]
    r = jax.lax.rsqrt(jnp.maximum(dot(n, n), tiny))
    n = [n[c] * r for c in range(DIM)]
    misfit = jnp.abs(dot(n, rows[0]))
    for v in rows[1:]:
        misfit = jnp.maximum(misfit, jnp.abs(dot(n, v)))
    return jnp.stack(n, axis=-1), misfit


def _ridge_keys(facet_vertices: jnp.ndarray) -> jnp.ndarray:
    """30-bit keys ``[..., 6]`` of the 6 ridges of facets with sorted vertex indices ``[..., 6]``."""
    keys = []
    for drop in range(6):
        cols = [c for c in range(6) if c != drop]
        key = jnp.zeros(facet_vertices.shape[:-1], jnp.int32)
        for c in cols:
            key = (key << _BITS) | facet_vertices[..., c]
        keys.append(key)
    return jnp.stack(keys, axis=-1)


def _decode_ridge(keys: jnp.ndarray) -> jnp.ndarray:
    """Sorted vertex indices ``[..., 5]`` of ridge keys ``[...]``."""
    mask = (1 << _BITS) - 1
    return jnp.stack([(keys >> (_BITS * (4 - i))) & mask for i in range(5)], axis=-1)


def _compact_indices(mask: jnp.ndarray, capacity: int) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Indices ``[capacity]`` of the true entries of ``mask [n]`` in order (padded with ``n``), and count."""
    n = mask.shape[0]
    rank = jnp.cumsum(mask) - 1
    target = jnp.where(mask, rank, capacity)
    idx = jnp.full((capacity,), n, jnp.int32).at[target].set(jnp.arange(n, dtype=jnp.int32), mode="drop")
    return idx, jnp.sum(mask, dtype=jnp.int32)


class _State(NamedTuple):
    vertices: jnp.ndarray  # [MAX_VERTICES, 6]
    n_vertices: jnp.ndarray  # int32
    facet_vertices: jnp.ndarray  # [F, 6] int32, sorted ascending
    facet_normals: jnp.ndarray  # [F, 6] unit outward
    facet_offsets: jnp.ndarray  # [F] n . x = b on the facet, n . x <= b inside
    facet_valid: jnp.ndarray  # [F] bool
    facet_misfit: jnp.ndarray  # [F] max |n . v - b| over the facet's vertices when it was made (as
    # max |n . (v - s)| from the new vertex s, b = n . s; the seed's at its 6 vertices), rounding not counted
    misfit_max: jnp.ndarray  # the largest facet_misfit of any facet made so far
    lower: jnp.ndarray  # least facet offset of the current polytope (raw, may be negative)
    lower_cert: jnp.ndarray  # the most any polytope so far certified: its least b less misfit_max
    upper: jnp.ndarray  # least support value seen
    iterations: jnp.ndarray
    done: jnp.ndarray
    converged: jnp.ndarray
    overflow: jnp.ndarray
    max_visible: jnp.ndarray
    max_horizon: jnp.ndarray


def _initial_simplex(pool: jnp.ndarray, eps: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """7 points ``[7, 6]`` of ``pool [P, 6]`` chosen greedily (each the farthest from the affine hull of the
    previous ones), whether they are affinely independent (each distance above ``eps``), and the unit
    residual ``[6]`` of the first round that was not (W is thinnest across it: ``deficient_upper``)."""
    centred = pool - jnp.mean(pool, 0)
    first = jnp.argmax(_dot(centred, centred))
    x0 = pool[first]
    resid = pool - x0
    chosen = [x0]
    ok = jnp.array(True)
    thin = jnp.zeros((DIM,), pool.dtype)
    for _ in range(DIM):
        d2 = _dot(resid, resid)
        i = jnp.argmax(d2)
        q = resid[i] * jax.lax.rsqrt(jnp.maximum(d2[i], jnp.finfo(pool.dtype).tiny))
        thin = jnp.where(ok & ~(d2[i] > eps * eps), q, thin)
        ok = ok & (d2[i] > eps * eps)
        chosen.append(pool[i])
        resid = resid - _dot(resid, q)[:, None] * q[None, :]
    return jnp.stack(chosen), ok, thin


def rounding_allowance(atol: jnp.ndarray) -> jnp.ndarray:
    """The bracket's allowance for rounding, ``atol / 16`` (16 eps scale): the rounding of the inputs, the
    disks and the support points moves offsets and support values by a few eps scale each; the reported
    bracket is widened by it on both sides (the fused kernel's ``rounding_allowance``)."""
    return atol / 16.0


def widen_upper(upper: jnp.ndarray, atol: jnp.ndarray) -> jnp.ndarray:
    """``upper`` plus the rounding allowance where it is a finite positive bound (``upper <= 0`` certifies
    "not force closure" to the floor and stays)."""
    return jnp.where((upper > 0) & jnp.isfinite(upper), upper + rounding_allowance(atol), upper)


def deficient_upper(problem: _Problem, thin: jnp.ndarray, exact: bool) -> jnp.ndarray:
    """A certified upper bound on ``d`` of ONE grasp whose seed simplex came out rank-deficient: the lesser
    support value ``h(u)`` (``d = min_{|u|=1} h(u)``) of ``u = +-thin`` (``thin [6]``: the unit residual
    across which the pool is thinnest; W's width across it is the sum of the two). A thin W (torques
    small against forces, say) then gets a small, honest bound instead of a certificate ``d = 0`` its
    dtype cannot give; ``inf`` where ``thin`` is zero (an exactly flat pool). The fused kernel's
    ``deficient_bound``."""
    unit = _dot(thin, thin) > 0.5
    up, down = _support(problem, thin, exact)[0], _support(problem, -thin, exact)[0]
    return jnp.where(unit, jnp.minimum(up, down), jnp.inf)


class _Problem(NamedTuple):
    """Per-grasp constants of the support function and tolerances."""

    centres: jnp.ndarray  # [m, 6] disk centres
    axes: jnp.ndarray  # [m, 6, 2] disk axes
    pool: jnp.ndarray  # [P, 6] points of W (edge points for cone=k; 4 boundary points per disk if exact)
    mu: jnp.ndarray
    tol: jnp.ndarray
    atol: jnp.ndarray
    interior: jnp.ndarray  # [6] a point strictly inside the inner polytope (simplex centroid)
    bad: jnp.ndarray  # bool: invalid input
    independent: jnp.ndarray  # bool: W spans R^6 affinely


class HullState(NamedTuple):
    """Resumable state of one grasp (a pytree; batched along a leading axis by ``vmap``)."""

    problem: _Problem
    poly: _State


def _support(problem: _Problem, u: jnp.ndarray, exact: bool) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Support value ``h(u) = max_{w in W} u.w`` and a maximiser ``[6]``."""
    if exact:
        au = _dot(jnp.swapaxes(problem.axes, -1, -2), u)  # [m, 2]
        anorm = jnp.sqrt(au[..., 0] * au[..., 0] + au[..., 1] * au[..., 1])
        hs = _dot(problem.centres, u) + problem.mu * anorm
        i = jnp.argmax(hs)
        dirn = au[i] / jnp.maximum(anorm[i], jnp.finfo(u.dtype).tiny)
        return hs[i], problem.centres[i] + problem.mu * _dot(problem.axes[i], dirn)
    hs = _dot(problem.pool, u)
    i = jnp.argmax(hs)
    return hs[i], problem.pool[i]


def quick_exit(
    points: jnp.ndarray, normals: jnp.ndarray, axes: jnp.ndarray, mu: jnp.ndarray
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Whether ONE grasp is decided not force closure without a polytope, and the upper bound on ``d``
    that decides it (<= 0): the fused kernel's two quick exits (``setup_grasp`` in ``epa_kernel.cu``).

    * Forces in an open half-space: for circular cones they are exactly when the unit normals fit in a
      spherical cap of angular radius below 90 deg - atan(mu); the least cap around m points is centred
      on a pair's midpoint or a triple's circumcentre, so the force directions -v tried are those
      centres; the value is the support of W along (v, 0) (unit).
    * A free rotation about the line through two contacts a, b (omega = p_b - p_a): contact o moves with
      v_o = omega x (p_o - p_a), a and b not at all; along that twist, u = (-omega x p_a, rho omega), the
      support of W is max(0, max_o v_o.n_o + mu |v_o - (v_o.n_o) n_o|) over the other contacts: 0 when
      none of them resists (the value reported is then 0).

    The circular cone's values bound those of the inscribed k-edge cone, so both exits hold for
    ``cone=k`` too.  ``points, normals [m, 3]`` (unit normals), ``axes [m, 6, 2]`` (the disks' axes).
    """
    m = points.shape[0]
    dtype = points.dtype
    eps = jnp.finfo(dtype).eps
    big = jnp.asarray(3.0e38, dtype)
    pairs = [(a, b) for a in range(m) for b in range(a + 1, m)]
    triples = [(a, b, k) for a in range(m) for b in range(a + 1, m) for k in range(b + 1, m)]
    w = [normals[a] + normals[b] for a, b in pairs]
    for a, b, k in triples:
        c = jnp.cross(normals[b] - normals[a], normals[k] - normals[a])
        w.append(jnp.where(_dot(c, normals[a]) < 0, -c, c))
    w = jnp.stack(w)  # [P, 3] (-w: the force direction tried)
    ww = _dot(w, w)
    d = _dot(normals[None, :, :], w[:, None, :])  # [P, m]: n_i . w
    h = jnp.max(-d + mu * jnp.sqrt(jnp.maximum(ww[:, None] - d * d, 0)), axis=1)
    h = jnp.where(ww > 1e3 * eps, h * jax.lax.rsqrt(jnp.maximum(ww, jnp.finfo(dtype).tiny)), big)
    half_space = jnp.min(h)
    free = jnp.array(False)
    for a, b in pairs:
        omega = points[b] - points[a]
        ok = _dot(omega, omega) > 1e6 * eps * eps * (_dot(points[a], points[a]) + _dot(points[b], points[b]))
        plus, minus = jnp.array(True), jnp.array(True)
        for o in (o for o in range(m) if o not in (a, b)):
            v = jnp.cross(omega, points[o] - points[a])
            vn = _dot(v, normals[o])
            slide = mu * jnp.sqrt(_dot(v, axes[o, :3, 0]) ** 2 + _dot(v, axes[o, :3, 1]) ** 2)
            plus, minus = plus & (vn + slide <= 0), minus & (slide - vn <= 0)
        free = free | (ok & (plus | minus))
    decided = (half_space <= 0) | free
    return decided, jnp.where(half_space <= 0, half_space, jnp.zeros_like(half_space))


def hull_init(
    points: jnp.ndarray,
    normals: jnp.ndarray,
    mu: jnp.ndarray,
    rho: jnp.ndarray,
    tol: jnp.ndarray,
    *,
    cone: str | int,
    caps: Capacities,
) -> HullState:
    """Initial state of ONE grasp: ``points, normals [m, 3]`` (metres; normals are normalised here),
    friction ``mu``, torque scale ``rho`` (m), relative tolerance ``tol``; ``cone`` ``"exact"`` or ``k``.

    The inner polytope starts as the simplex of 7 points of ``W`` chosen greedily.  One that
    :func:`quick_exit` decides is finished at once: quality 0, not force closure (no support query).  So
    is an affinely degenerate ``W`` (rank-deficient seed), with the bracket ``[0, deficient_upper]``,
    closed only where that bound is within the floor or <= 0.
    Invalid grasps (non-finite entries, zero normals, bad ``rho``) are finished at once as quality 0,
    not force closure, not converged.
    """
    dtype = points.dtype
    eps_dtype = jnp.finfo(dtype).eps
    mu = jnp.asarray(mu, dtype)
    rho = jnp.asarray(rho, dtype)
    nrm = jnp.linalg.norm(normals, axis=-1)
    # zero as the host check has it (|n|^2 < 1e-18): short normals are normalised like any other
    bad = ~(jnp.all(jnp.isfinite(points)) & jnp.all(jnp.isfinite(normals)) & jnp.all(nrm > 1e-10))
    bad = bad | ~jnp.isfinite(mu) | (mu < 0) | ~jnp.isfinite(rho) | (rho <= 0)
    # A harmless stand-in keeps the arithmetic of invalid lanes finite; their results are overwritten.
    points = jnp.where(bad, jnp.zeros_like(points), points)
    normals = jnp.where(bad, jnp.ones_like(normals), normals)
    rho = jnp.where(bad, jnp.ones_like(rho), rho)
    mu = jnp.where(bad, jnp.zeros_like(mu), mu)
    normals = unit_normals(normals)
    centres, axes = contact_wrench_disks(points, normals, rho)  # [m, 6], [m, 6, 2]
    pool = disk_boundary_points(centres, axes, mu, 4 if cone == "exact" else int(cone))

    scale = wrench_scale(centres, axes, mu)  # the largest wrench norm (bound)
    atol = 256.0 * eps_dtype * scale  # absolute resolution of offsets and visibility
    simplex, independent, thin = _initial_simplex(pool, 1e3 * eps_dtype * scale)

    nf = caps.facets
    interior = jnp.mean(simplex, axis=0)
    base = jnp.arange(7, dtype=jnp.int32)
    simplex_facets = jnp.stack([jnp.concatenate([base[:j], base[j + 1 :]]) for j in range(7)])  # [7, 6]
    sv = simplex[simplex_facets]  # [7, 6, 6]
    n0, _ = _facet_normal(sv[:, :5] - sv[:, 5:6])
    b0 = _dot(n0, sv[:, 5])
    flip = _dot(n0, interior) > b0
    n0 = jnp.where(flip[:, None], -n0, n0)
    b0 = jnp.where(flip, -b0, b0)
    b0_misfit = jnp.max(jnp.abs(_dot(sv, n0[:, None, :]) - b0[:, None]), -1)

    quick, quick_upper = quick_exit(points, normals, axes, mu)
    quick = quick & ~bad
    problem = _Problem(centres, axes, pool, mu, jnp.asarray(tol, dtype), atol, interior, bad, independent)
    # A rank-deficient seed has no polytope to grow: its bracket is [0, deficient_upper], closed (and the
    # grasp certified not force closure) only where that bound is within the floor or <= 0.
    thin_upper = deficient_upper(problem, thin, cone == "exact")
    thin_closed = (thin_upper <= 0) | (thin_upper <= problem.tol * thin_upper + atol)
    poly = _State(
        vertices=jnp.zeros((MAX_VERTICES, DIM), dtype).at[:7].set(simplex),
        n_vertices=jnp.int32(7),
        facet_vertices=jnp.zeros((nf, 6), jnp.int32).at[:7].set(simplex_facets),
        facet_normals=jnp.zeros((nf, DIM), dtype).at[:7].set(n0),
        facet_offsets=jnp.zeros((nf,), dtype).at[:7].set(b0),
        facet_valid=jnp.zeros((nf,), bool).at[:7].set(True),
        facet_misfit=jnp.zeros((nf,), dtype).at[:7].set(b0_misfit),
        misfit_max=jnp.max(b0_misfit),
        lower=jnp.min(b0),
        lower_cert=jnp.min(b0) - jnp.max(b0_misfit),
        upper=jnp.where(quick, quick_upper, jnp.where(independent, jnp.inf, thin_upper)).astype(dtype),
        iterations=jnp.int32(0),
        done=bad | ~independent | quick,
        converged=~bad & ((~independent & thin_closed) | quick),
        overflow=jnp.array(False),
        max_visible=jnp.int32(0),
        max_horizon=jnp.int32(0),
    )
    return HullState(problem, poly)


def _step(
    pb: _Problem, st: _State, until: jnp.ndarray, cone: str | int, caps: Capacities, sign_only: bool
) -> _State:
    """One support query and insertion of ONE grasp, masked: a grasp that is done or has made ``until``
    queries comes back unchanged.  Every update is a select of scalars or a scatter whose indices are
    dropped when nothing is inserted, so a batched loop needs no select over whole polytopes (which would
    keep the old facet arrays alive and stop XLA from scattering into them in place)."""
    exact = cone == "exact"
    nf = caps.facets
    tol, atol, interior = pb.tol, pb.atol, pb.interior
    active = ~st.done & (st.iterations < until)

    offs = jnp.where(st.facet_valid, st.facet_offsets, jnp.inf)
    j = jnp.argmin(offs)
    b = offs[j]
    u = st.facet_normals[j]
    h, s = _support(pb, u, exact)
    upper = jnp.minimum(st.upper, h)
    lower = jnp.maximum(st.lower, b)
    gap_closed = upper - jnp.maximum(lower, 0) <= tol * jnp.maximum(upper, 0) + atol
    certified = upper <= 0
    if sign_only:
        certified = certified | (lower > atol)
    stop_ok = gap_closed | certified

    # --- beneath-beyond insertion of s ---
    nv = st.n_vertices
    dist = _dot(st.facet_normals, s) - st.facet_offsets
    visible = st.facet_valid & (dist > atol)
    vis_idx, n_vis = _compact_indices(visible, caps.visible)
    vis_ok = jnp.arange(caps.visible) < n_vis
    vis_facets = st.facet_vertices[jnp.minimum(vis_idx, nf - 1)]  # [V, 6]
    keys = jnp.where(vis_ok[:, None], _ridge_keys(vis_facets), _NO_KEY).reshape(-1)
    keys = jnp.sort(keys)
    prev = jnp.concatenate([jnp.array([-1], jnp.int32), keys[:-1]])
    nxt = jnp.concatenate([keys[1:], jnp.array([_NO_KEY], jnp.int32)])
    horizon = (keys != prev) & (keys != nxt) & (keys != _NO_KEY)
    hz_idx, n_hz = _compact_indices(horizon, caps.horizon)
    hz_keys = keys[jnp.minimum(hz_idx, keys.shape[0] - 1)]
    new_facets = jnp.concatenate(
        [_decode_ridge(hz_keys), jnp.broadcast_to(nv, (caps.horizon, 1)).astype(jnp.int32)], axis=-1
    )
    ridge_pts = st.vertices[new_facets[:, :5]]  # [H, 5, 6]: ridges are of existing vertices (< nv)
    # Through s exactly (b = n . s as computed); at the ridge's vertices n . v - b = n . (v - s) to within
    # the rounding that hull_result subtracts.
    nn, n_misfit = _facet_normal(ridge_pts - s)
    nb = _dot(nn, s)
    flipn = _dot(nn, interior) > nb
    nn = jnp.where(flipn[:, None], -nn, nn)
    nb = jnp.where(flipn, -nb, nb)
    free = ~(st.facet_valid & ~visible)
    slots, n_free = _compact_indices(free, caps.horizon)
    hz_ok = jnp.arange(caps.horizon) < n_hz
    slots = jnp.where(hz_ok, slots, nf)
    fits = (n_vis <= caps.visible) & (n_hz <= caps.horizon) & (n_hz <= n_free) & (nv < MAX_VERTICES)
    fits = fits & (n_vis > 0) & (n_hz >= 6)

    go = active & ~stop_ok
    insert = go & fits
    fail = go & ~fits
    slots = jnp.where(insert, slots, nf)  # a masked insertion updates nothing (in place)
    valid_new = (st.facet_valid & ~(visible & insert)).at[slots].set(True, mode="drop")
    new_misfit_max = jnp.max(jnp.where(hz_ok, n_misfit, 0))
    return _State(
        vertices=st.vertices.at[jnp.where(insert, nv, MAX_VERTICES)].set(s, mode="drop"),
        n_vertices=jnp.where(insert, nv + 1, nv),
        facet_vertices=st.facet_vertices.at[slots].set(new_facets, mode="drop"),
        facet_normals=st.facet_normals.at[slots].set(nn, mode="drop"),
        facet_offsets=st.facet_offsets.at[slots].set(nb, mode="drop"),
        facet_valid=valid_new,
        facet_misfit=st.facet_misfit.at[slots].set(n_misfit, mode="drop"),
        misfit_max=jnp.where(insert, jnp.maximum(st.misfit_max, new_misfit_max), st.misfit_max),
        lower=jnp.where(active, lower, st.lower),
        lower_cert=jnp.where(active, jnp.maximum(st.lower_cert, b - st.misfit_max), st.lower_cert),
        upper=jnp.where(active, upper, st.upper),
        iterations=jnp.where(active & ~fail, st.iterations + 1, st.iterations),  # a failed fit is retried
        done=jnp.where(active, stop_ok | fail | (st.iterations + 1 >= until), st.done),
        converged=jnp.where(active, stop_ok, st.converged),
        overflow=jnp.where(active, fail, st.overflow),
        max_visible=jnp.where(go, jnp.maximum(st.max_visible, n_vis), st.max_visible),
        max_horizon=jnp.where(go, jnp.maximum(st.max_horizon, n_hz), st.max_horizon),
    )


def _finish(state: HullState, poly: _State) -> HullState:
    # "done" by the budget of this call only is not final: a later call may resume.
    return HullState(state.problem, poly._replace(done=poly.converged | poly.overflow | state.poly.done))


def hull_advance(state: HullState, until: jnp.ndarray, **kwargs) -> HullState:
    """Run the support-query / insertion loop of ONE grasp until it is done or has made ``until`` queries
    in total (``hull_advance_batch`` of a batch of one; same keyword arguments)."""
    batch = hull_advance_batch(jax.tree.map(lambda x: x[None], state), until, **kwargs)
    return jax.tree.map(lambda x: x[0], batch)


def hull_advance_batch(
    state: HullState,
    until: jnp.ndarray,
    *,
    cone: str | int,
    caps: Capacities,
    sign_only: bool = False,
) -> HullState:
    """Run the support-query / insertion loop of a batch of grasps (every array of ``state`` has a leading
    batch axis ``[B, ...]``) until each is done or has made ``until`` queries in total.  With ``sign_only``
    a grasp also stops as soon as its force-closure verdict is certified.

    One loop over the batch, whose body is the masked step under ``vmap``.  (``vmap`` of a per-grasp
    ``while_loop`` gives the same results lane by lane, but selects between the old and new state of every
    lane after each step: that copies every polytope at every step; the masked step updates in place.)"""
    step = jax.vmap(functools.partial(_step, until=until, cone=cone, caps=caps, sign_only=sign_only))

    def cond(st: _State):
        return jnp.any(~st.done & (st.iterations < until))

    poly = jax.lax.while_loop(cond, lambda st: step(state.problem, st), state.poly)
    return _finish(state, poly)


def hull_promote(state: HullState, facets: int) -> HullState:
    """The state of ONE grasp moved to a facet capacity ``facets`` (not smaller than its own): the facet
    arrays are padded with free slots and an overflow stop is cleared, so that ``hull_advance`` with the
    larger capacities continues exactly where the smaller ones ran out (the facets keep their slots, so the
    continued run is the one a run with the larger capacities from the start would have made)."""
    st = state.poly
    pad = facets - st.facet_valid.shape[0]
    if pad < 0:
        raise ValueError(f"cannot shrink a polytope of capacity {st.facet_valid.shape[0]} to {facets}")
    grow = lambda a: jnp.concatenate([a, jnp.zeros((pad,) + a.shape[1:], a.dtype)])  # noqa: E731
    poly = st._replace(
        facet_vertices=grow(st.facet_vertices),
        facet_normals=grow(st.facet_normals),
        facet_offsets=grow(st.facet_offsets),
        facet_valid=grow(st.facet_valid),
        facet_misfit=grow(st.facet_misfit),
        done=st.done & ~st.overflow,
        overflow=jnp.zeros_like(st.overflow),
    )
    return HullState(state.problem, poly)


def hull_result(state: HullState) -> HullResult:
    """Certified outcome of ONE grasp from its (finished or budget-exhausted) state."""
    pb, st = state.problem, state.poly
    # The last query may have been followed by an insertion; the final polytope's least offset counts too.
    final_lower = jnp.min(jnp.where(st.facet_valid, st.facet_offsets, jnp.inf))
    lower_raw = jnp.maximum(st.lower, final_lower)
    # The reported bracket is certified (epa_kernel.cu's finish).  Every ray from the origin meets the
    # polytope's boundary in a facet, and for any unit n the points of facet f are at least
    # min_v n.v (over its vertices v) from the origin; so the least of that over the facets bounds the
    # distance to the boundary of W from below.  n: the facet's normal; min_v n.v >= b - misfit, the
    # misfit measured when the facet was made (as n . (v - s) at the new vertex s, b = n . s), less
    # 16 eps scale for that measurement's rounding (v - s and its dot product, up to 14 eps scale with
    # |v - s| <= 2 scale, and b's, 3); then the rounding allowance.
    eps_scale = pb.atol / 256.0
    certified = jnp.min(jnp.where(st.facet_valid, st.facet_offsets - st.facet_misfit, jnp.inf))
    # The polytopes before it were inside W too: the most any of them certified counts (in float32 a late
    # insertion can break the polytope).
    best = jnp.maximum(certified, st.lower_cert)
    lower_cert = best - 16.0 * eps_scale - rounding_allowance(pb.atol)
    fc_loop = ~pb.bad & pb.independent & (lower_raw > pb.atol) & (st.upper > 0)
    fc = fc_loop & (lower_cert > 0)
    lower = jnp.where(fc, lower_cert, 0)
    upper = jnp.where(pb.bad, 0, widen_upper(st.upper, pb.atol))  # a rank-deficient grasp: its bound
    # Converged: the certified bracket within tol * upper + 2 atol (the fused kernel's finish); a verdict
    # the certified bound cannot keep is withdrawn, unconverged.
    closed = fc & (upper - lower <= pb.tol * upper + 2 * pb.atol)
    converged = st.converged & ~pb.bad & jnp.where(fc_loop, closed, True)
    # A certificate more than atol short of the loop's bound: rounding broke the polytope (a facet far
    # off its vertices, or a least offset that fell).  Reported as an overflow, so that the float64 redo
    # (``redo_overflow``) computes it again.
    broken = fc_loop & (lower_raw - (lower_cert + rounding_allowance(pb.atol)) > pb.atol)
    return HullResult(
        force_closure=fc,
        quality=lower,
        lower=lower,
        upper=upper,
        converged=converged,
        iterations=st.iterations,
        n_facets=jnp.sum(st.facet_valid, dtype=jnp.int32),
        overflow=st.overflow | broken,
        max_visible=st.max_visible,
        max_horizon=st.max_horizon,
    )


def hull_quality(
    points: jnp.ndarray,
    normals: jnp.ndarray,
    mu: jnp.ndarray,
    rho: jnp.ndarray,
    tol: jnp.ndarray,
    max_iter: jnp.ndarray,
    *,
    cone: str | int,
    caps: Capacities,
    sign_only: bool = False,
) -> HullResult:
    """Certified Ferrari–Canny bracket of ONE grasp ``points, normals [m, 3]`` in one call
    (``hull_init`` + ``hull_advance`` to ``max_iter`` support queries + ``hull_result``)."""
    state = hull_init(points, normals, mu, rho, tol, cone=cone, caps=caps)
    state = hull_advance(state, max_iter, cone=cone, caps=caps, sign_only=sign_only)
    return hull_result(state)
