"""Force-closure and quality evaluation of many finger placements in fixed-size batches (Section V-A/V-D).

Leaf tuples are mapped to the innermost vertices of their e-regions and pushed in large
batches through the sign-only force-closure kernel, and the force-closure ones through the
Ferrari–Canny quality kernel (``patchtree_jax.grasp``). A running top-k keeps the best
force-closure placements (k = 1 without a hand; more when a hand must filter them).
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from patchtree_jax._programs import stored_jit


@dataclass
class QualityEvaluator:
    """Batched ``(force_closure [B], quality [B])`` of contacts ``points, normals [B, m, 3]`` (metres).

    Attributes:
        mu: friction coefficient; rho: torque scale (m); cone: "exact" or edge count.
        backend: quality kernel, "jax" (XLA), "c" (fused C++) or "cuda" (fused CUDA); see grasp_quality.
        redo_overflow: grasps that outgrew the kernel's capacities are computed again in float64 with
            larger ones (grasp_quality's option; on by default here: the best grasps are the ones that
            outgrow them most, and a bracket left open ranks a grasp by its lower bound).
        batch: rows per kernel call (the kernels pad to power-of-two buckets themselves).
        devices: JAX devices each kernel call's batch is split over (``grasp_quality``'s option; None:
            one; backend "jax" only).
        evaluations: grasps evaluated so far; force_closure_evaluations / quality_evaluations: rows
        through each kernel; seconds: time spent in the kernels.
    """

    mu: float = 0.5
    rho: float = 1.0
    cone: str | int = "exact"
    batch: int = 4096
    backend: str = "jax"
    redo_overflow: bool = True
    devices: int | None = None
    evaluations: int = 0
    force_closure_evaluations: int = 0
    quality_evaluations: int = 0
    seconds: float = 0.0

    def __call__(self, points: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``points, normals [B, m, 3]`` -> ``(force_closure [B] bool, quality [B] float64)``.

        Two passes: the sign-only force-closure kernel on every grasp, then the quality
        kernel on the force-closure ones only (the quality of a non-force-closure grasp is 0).
        """
        points = np.asarray(points, dtype=np.float64)
        normals = np.asarray(normals, dtype=np.float64)
        fc_out = np.zeros(points.shape[0], dtype=bool)
        q_out = np.zeros(points.shape[0], dtype=np.float64)
        rows = np.flatnonzero(self.force_closure_only(points, normals))
        if rows.size:
            fc_out[rows], q_out[rows] = self.quality_only(points[rows], normals[rows])
        return fc_out, q_out

    def force_closure_only(self, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """``[B]`` bool verdicts of the sign-only force-closure kernel (no quality)."""
        from patchtree_jax.grasp import force_closure

        points = np.asarray(points, dtype=np.float64)
        normals = np.asarray(normals, dtype=np.float64)
        out = np.zeros(points.shape[0], dtype=bool)
        t0 = time.perf_counter()
        for s in range(0, points.shape[0], self.batch):
            p, n = points[s : s + self.batch], normals[s : s + self.batch]
            out[s : s + p.shape[0]] = np.asarray(
                force_closure(
                    p,
                    n,
                    mu=self.mu,
                    rho=self.rho,
                    cone=self.cone,
                    backend=self.backend,
                    redo_overflow=self.redo_overflow,
                    devices=self.devices,
                ),
                dtype=bool,
            )
        self.seconds += time.perf_counter() - t0
        self.force_closure_evaluations += points.shape[0]
        self.evaluations += points.shape[0]
        return out

    def quality_only(self, points: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(force_closure [B], quality [B])`` of the quality kernel alone (for grasps already found
        force closure by :meth:`force_closure_only`)."""
        points = np.asarray(points, dtype=np.float64)
        normals = np.asarray(normals, dtype=np.float64)
        fc_out = np.zeros(points.shape[0], dtype=bool)
        q_out = np.zeros(points.shape[0])
        t0 = time.perf_counter()
        for s in range(0, points.shape[0], self.batch):
            p, n = points[s : s + self.batch], normals[s : s + self.batch]
            info = self._info(p, n)
            fc, q = info.force_closure, np.asarray(info.quality, dtype=np.float64)
            ok = np.asarray(fc, dtype=bool) & np.isfinite(q) & (q > 0)
            fc_out[s : s + p.shape[0]] = ok
            q_out[s : s + p.shape[0]] = np.where(ok, q, 0.0)
        self.seconds += time.perf_counter() - t0
        self.quality_evaluations += points.shape[0]
        return fc_out, q_out

    def _info(self, points: np.ndarray, normals: np.ndarray):
        """The quality kernel's ``QualityInfo`` of ``points, normals [B, m, 3]`` with this evaluator's
        settings."""
        from patchtree_jax.grasp import grasp_quality

        return grasp_quality(points, normals, mu=self.mu, rho=self.rho, cone=self.cone, backend=self.backend,
                             redo_overflow=self.redo_overflow, devices=self.devices,
                             return_info=True)  # fmt: skip

    def bracket(
        self, points: np.ndarray, normals: np.ndarray, *, refine_open: bool = False
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(lower [B], upper [B], converged [B])`` of the quality kernel for ``points, normals [B, m,
        3]``: the certified bracket ``lower <= d <= upper`` (float64; ``upper`` is negative or 0 for a
        grasp that is not force closure) and whether it closed to the kernel's tolerance.

        ``refine_open``: brackets the kernel left open are closed further in float64 without its
        capacities (``grasp.refine.refine_bracket``: a Qhull polytope per grasp, 0.10 to 1.14 s on
        the odd meshes' G*, at most its ``max_work`` of facets: a few seconds), for the few grasps a plan
        reports."""
        points = np.asarray(points, dtype=np.float64)
        normals = np.asarray(normals, dtype=np.float64)
        info = self._info(points, normals)
        lower = np.asarray(info.lower, dtype=np.float64).copy()
        upper = np.asarray(info.upper, dtype=np.float64).copy()
        converged = np.asarray(info.converged, dtype=bool).copy()
        rows = np.flatnonzero(~converged & (upper > 0)) if refine_open else np.zeros(0, np.int64)
        if rows.size:
            from patchtree_jax.grasp.refine import refine_bracket

            sound = lower[rows] <= upper[rows]  # an inverted kernel bracket (float32) is not passed on
            out = refine_bracket(points[rows], normals[rows], mu=self.mu, rho=self.rho, cone=self.cone,
                                 lower=np.where(sound, lower[rows], np.nan),
                                 upper=np.where(sound, upper[rows], np.nan))  # fmt: skip
            lower[rows], upper[rows], converged[rows] = out.lower, out.upper, out.converged
        return lower, upper, converged


@lru_cache(maxsize=8)
def _refine_kernel(steps: int):
    """Jitted projected-subgradient descent of ``h(u)`` on the unit sphere, tracking the least value."""
    import jax
    import jax.numpy as jnp

    HIGHEST = jax.lax.Precision.HIGHEST  # full float32 on GPUs (TF32 would make the bound uncertified)

    def refine(c, a0, a1, u, mu):
        def body(k, carry):
            u, best = carry
            x0 = jnp.einsum("bmk,bk->bm", a0, u, precision=HIGHEST)
            x1 = jnp.einsum("bmk,bk->bm", a1, u, precision=HIGHEST)
            r = jnp.sqrt(x0 * x0 + x1 * x1)
            h = jnp.einsum("bmk,bk->bm", c, u, precision=HIGHEST) + mu * r
            i = jnp.argmax(h, axis=1)
            best = jnp.minimum(best, jnp.max(h, axis=1))
            take = lambda arr: jnp.take_along_axis(arr, i[:, None, None], axis=1)[:, 0]  # noqa: E731
            rr = jnp.maximum(jnp.take_along_axis(r, i[:, None], axis=1), 1e-12)
            g = take(c) + mu * (
                take(a0) * jnp.take_along_axis(x0, i[:, None], axis=1) / rr
                + take(a1) * jnp.take_along_axis(x1, i[:, None], axis=1) / rr
            )
            g = g - jnp.sum(g * u, axis=1, keepdims=True) * u
            u = u - 0.3 * (0.93**k) * g
            u = u / jnp.linalg.norm(u, axis=1, keepdims=True)
            return u, best

        u, best = jax.lax.fori_loop(0, steps, body, (u, jnp.full(u.shape[0], jnp.inf, u.dtype)))
        x0 = jnp.einsum("bmk,bk->bm", a0, u, precision=HIGHEST)
        x1 = jnp.einsum("bmk,bk->bm", a1, u, precision=HIGHEST)
        h = jnp.einsum("bmk,bk->bm", c, u, precision=HIGHEST) + mu * jnp.sqrt(x0 * x0 + x1 * x1)
        return jnp.minimum(best, jnp.max(h, axis=1))

    return stored_jit(refine, name=f"evaluate.refine/{steps}")


def support_upper_bound(
    vertex_rows: np.ndarray,
    points: np.ndarray,
    normals: np.ndarray,
    *,
    mu: float,
    rho: float,
    n_directions: int = 256,
    refine_steps: int = 60,
    starts: int = 1,
    seed: int = 0,
    pair_rotations: bool = True,
) -> np.ndarray:
    """Certified upper bound ``[B]`` on the Ferrari–Canny quality of grasps on mesh vertices.

    For every unit ``u`` in R^6, ``d(G) = min_|u|=1 max_{w in W} u.w <= h(u) = max_i (u.c_i + mu |A_i^T u|)``,
    the support of the union of the contacts' wrench disks (centre ``c_i = (n; p x n / rho)``, axes
    ``A_i``; a linearised cone's support is smaller still, so the bound holds for it too). The bound
    is the least ``h(u)`` seen: over the 12 axis directions and ``n_directions`` fixed random ones
    (per-vertex supports computed once), then along ``refine_steps`` projected-subgradient steps on
    the sphere from the best of them (a jitted JAX loop, float64 host values, float32 or float64
    in the loop; every ``h(u)`` it reports is a valid bound up to rounding, so 1e-5 relative is added).
    With ``pair_rotations``, also along the rotations about the line through each pair of contacts
    (:func:`pair_rotation_bound`, the kernels' second quick exit): 0 where no other contact resists one
    of them.

    Args:
        vertex_rows: ``[B, m]`` vertex ids of each grasp. points, normals: ``[n, 3]`` mesh vertices (m)
            and unit outward normals. mu, rho: friction coefficient and torque scale (m).
    """
    rows = np.asarray(vertex_rows, dtype=np.int64)
    if rows.size == 0:
        return np.zeros(rows.shape[0])
    uniq, inv = np.unique(rows, return_inverse=True)
    inv = inv.reshape(rows.shape)
    p = np.asarray(points, dtype=np.float64)[uniq]
    n = np.asarray(normals, dtype=np.float64)[uniq]
    from patchtree_jax.grasp.wrench import wrench_disks_f64

    c, axes = wrench_disks_f64(p, n, rho)  # normals rescaled to unit length there
    a0, a1 = axes[..., 0], axes[..., 1]
    rand = np.random.default_rng(seed).normal(size=(int(n_directions), 6))
    u = np.concatenate([np.eye(6), -np.eye(6), rand / np.linalg.norm(rand, axis=1, keepdims=True)])
    h = c @ u.T + mu * np.sqrt((a0 @ u.T) ** 2 + (a1 @ u.T) ** 2)  # [unique vertices, D]
    out = np.empty(rows.shape[0])
    refine = _refine_kernel(int(refine_steps)) if refine_steps > 0 else None
    starts = max(1, min(int(starts), u.shape[0]))
    step = max(1, 16384 // starts)
    for k in range(0, rows.shape[0], step):
        sel = inv[k : k + step]
        hmax = h[sel].max(axis=1)  # [b, D]
        bound = hmax.min(axis=1)
        if refine is not None:
            b = sel.shape[0]
            # the `starts` best directions of each grasp, refined independently: [b * starts] rows
            if starts > 1:
                best = np.argpartition(hmax, starts - 1, axis=1)[:, :starts]
            else:
                best = hmax.argmin(axis=1)[:, None]
            sel_s = np.repeat(sel, starts, axis=0)
            u0 = u[best.reshape(-1)]
            bs = b * starts
            pad = step * starts if rows.shape[0] > step else max(64, 1 << int(np.ceil(np.log2(bs))))
            idx = np.concatenate([sel_s, np.repeat(sel_s[:1], pad - bs, axis=0)])
            u0 = np.concatenate([u0, np.repeat(u0[:1], pad - bs, axis=0)])
            refined = np.asarray(refine(c[idx], a0[idx], a1[idx], u0, mu), dtype=np.float64)[:bs]
            refined = refined.reshape(b, starts).min(axis=1)
            bound = np.minimum(bound, refined * (1 + 1e-5) + 1e-7)
        if pair_rotations:
            bound = np.minimum(bound, pair_rotation_bound(p[sel], c[sel], a0[sel], a1[sel], mu=mu, rho=rho))
        out[k : k + step] = bound
    return out


def pair_rotation_bound(
    points: np.ndarray, centres: np.ndarray, axes_s: np.ndarray, axes_t: np.ndarray, *, mu: float, rho: float
) -> np.ndarray:
    """Upper bound ``[B]`` on d(G) along the rotations of the object about the line through two contacts.

    Turning about the line through contacts a and b (angular velocity +-omega, omega = p_b - p_a) moves
    contact o with velocity v_o = omega x (p_o - p_a) and a, b not at all: it is the wrench direction
    u = (-omega x p_a, rho omega), with u.w = v_o.f for every force f at o.  So h(u) / |u| =
    max(0, max_o (u.c_o + mu |A_o^T u|)) / |u| over the other contacts o: 0 exactly where none of them
    resists (a pair of contacts alone is never force closure).  Nonzero values get the 1e-5 relative
    margin of :func:`support_upper_bound`.

    Args:
        points: ``[B, m, 3]`` contact points (m). centres, axes_s, axes_t: ``[B, m, 6]`` wrench-disk centres
            and axes (``c_i``, ``A_i``). mu, rho: friction coefficient and torque scale (m).
    """
    m = points.shape[1]
    best = np.full(points.shape[0], np.inf)
    for a, b in itertools.combinations(range(m), 2):  # at most 15 pairs; every grasp at once
        omega = points[:, b] - points[:, a]
        u = np.concatenate([-np.cross(omega, points[:, a]), rho * omega], axis=1)  # [B, 6]
        norm = np.linalg.norm(u, axis=1)
        others = [o for o in range(m) if o not in (a, b)]
        along = np.einsum("bok,bk->bo", centres[:, others], u)  # [B, m - 2]
        slide = mu * np.hypot(np.einsum("bok,bk->bo", axes_s[:, others], u),
                              np.einsum("bok,bk->bo", axes_t[:, others], u))  # fmt: skip
        for sign in (1.0, -1.0):
            h = np.max(sign * along + slide, axis=1, initial=0.0)
            value = np.where(h > 0, h * (1 + 1e-5) + 1e-7 * norm, 0.0) / np.maximum(norm, 1e-300)
            best = np.minimum(best, np.where(norm > 0, value, np.inf))
    return best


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

    @property
    def threshold(self) -> float:
        """Quality a new row must exceed to enter (-inf while fewer than k rows are kept)."""
        return float(self.quality.min()) if self.quality.size >= self.k else -np.inf

    def best_first(self) -> tuple[np.ndarray, np.ndarray]:
        """``(rows [k', m], quality [k'])`` sorted best first."""
        return self.rows, self.quality


#: Strengths of the certified bound tried in turn by :func:`bounded_best`: (directions, refinement steps,
#: starts); each is computed only for the grasps the previous one could not rule out.
BOUND_STRENGTHS = ((64, 0, 1), (64, 20, 1), (256, 60, 4))


def bounded_best(
    rows: np.ndarray,
    vertices: np.ndarray,
    normals: np.ndarray,
    evaluator: QualityEvaluator,
    keep: TopK,
    *,
    mu: float,
    rho: float,
    progress: bool = False,
) -> int:
    """Offer grasps ``rows [B, m]`` (vertex ids) to ``keep`` exactly as evaluating them all would, running
    the quality kernel only in decreasing order of a certified upper bound until the k-th best quality
    found is at least the bound of every remaining grasp. Returns how many were skipped.

    The bound (:func:`support_upper_bound`) is tightened in steps (``BOUND_STRENGTHS``): the cheapest for
    every grasp; each time a k-th best quality is known, the next strength for the grasps whose bound is
    still above it. A grasp with a bound of at most 0 is proved not force closure without a kernel call.
    With ``progress``, a tqdm bar on stderr counts the grasps evaluated and shows the k-th best quality
    and the next grasp's bound: the pass ends when the first reaches the second.
    """
    if rows.shape[0] == 0:
        return 0

    def bound(sel: np.ndarray, level: int) -> np.ndarray:  # the pair rotations once, at the cheapest
        nd, steps, starts = BOUND_STRENGTHS[level]
        return support_upper_bound(sel, vertices, normals, mu=mu, rho=rho, n_directions=nd,
                                   refine_steps=steps, starts=starts, pair_rotations=level == 0)  # fmt: skip

    level = 0
    ub = bound(rows, level)
    order = np.argsort(-ub, kind="stable")
    rows, ub = rows[order], ub[order]
    done = 0
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(desc="quality, best bound first", unit="grasp", leave=False, dynamic_ncols=True)
    while done < rows.shape[0] and not keep.threshold >= ub[done]:
        if level + 1 < len(BOUND_STRENGTHS) and np.isfinite(keep.threshold):
            level += 1
            cand = done + np.flatnonzero(ub[done:] > keep.threshold)
            ub[cand] = np.minimum(ub[cand], bound(rows[cand], level))
            tail = done + np.argsort(-ub[done:], kind="stable")
            rows[done:], ub[done:] = rows[tail], ub[tail]
            continue
        step = min(evaluator.batch, max(64, done))  # small first batches, then doubling
        stop = min(rows.shape[0], done + step)
        fc, q = evaluator.quality_only(vertices[rows[done:stop]], normals[rows[done:stop]])
        keep.update(rows[done:stop], q, fc)
        if bar is not None:
            bar.update(stop - done)
            following = float(ub[stop]) if stop < rows.shape[0] else 0.0
            bar.set_postfix(kth_best=f"{keep.threshold:.4f}", next_bound=f"{following:.4f}", refresh=False)
        done = stop
    if bar is not None:
        bar.close()
    return int(rows.shape[0] - done)
