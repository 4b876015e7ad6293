"""Closing the open Ferrari–Canny brackets of a few grasps in float64, without capacities (Section V-A).

The batch kernels (``quality.py``, ``native.py``) hold each grasp's inner polytope in fixed arrays: at
most 64 support points and 1,024 to 2,048 facets (four times that in their float64 redo). On
well-balanced grasps, which are the ones a planner ends on (opposed contacts, a whole friction disk
on the face of W nearest the origin), a 1e-4 bracket needs more: 50 to 120 points and 5,000 to 35,000
facets. There the kernels stop with the bracket open and flag it. This module runs the same method
(Zheng's expanding inner polytope: query the support function of W along the normals of the nearest
facets, add the support points) for a handful of grasps with Qhull rebuilding the hull each round,
so that the polytope may grow as far as the bracket needs.

The bracket is certified as the kernels' is:
- upper: the least ``h(u)`` over the unit directions queried (closed form for circular cones, the best
  edge point for k-edge cones), plus a rounding allowance;
- lower: the least over the hull's facets of the least ``n . v`` over the facet's own vertices (the
  input points themselves, not Qhull's rounded or merged planes), less the allowance. The facets'
  boundary surrounds the origin, so every ray from it meets one of them at least that far out, and the
  point met lies in W.

A grasp is refined only as far as ``max_points`` support points, or ``max_work`` facets summed over
the rounds (the work: 11 to 15 us a facet on this project's 2-core VM); one that still has an open
bracket stays ``converged = False``. The work is one Qhull call per round per grasp (``queries``
support points a round), on the CPU; it is meant for the few grasps a plan reports, not for batches.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from patchtree_jax.grasp.wrench import wrench_disks_f64

_EPS = float(np.finfo(np.float64).eps)


class RefinedBracket(NamedTuple):
    """Per grasp ``[B]``: the certified bracket ``lower <= d <= upper`` (float64; ``lower`` is 0 and
    ``upper <= 0`` for a grasp certified not force closure), ``converged`` (the bracket is within the
    tolerance), and ``n_points`` (points of the final inner polytope; 0 where none was built)."""

    lower: np.ndarray
    upper: np.ndarray
    converged: np.ndarray
    n_points: np.ndarray


def _support(centres: np.ndarray, axes: np.ndarray, mu: float, edges: np.ndarray | None,
             u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Support values ``[q]`` and points ``[q, 6]`` of W along unit rows ``u [q, 6]``: the circular
    disks' closed form ``max_i c_i.u + mu |A_i^T u|`` (``edges`` None) or the best of the edge points
    ``edges [m k, 6]``."""
    if edges is not None:
        values = u @ edges.T  # [q, m k]
        best = np.argmax(values, axis=1)
        return values[np.arange(u.shape[0]), best], edges[best]
    proj = np.einsum("icj,qc->qij", axes, u)  # [q, m, 2]
    norm = np.linalg.norm(proj, axis=-1)  # [q, m]
    values = u @ centres.T + mu * norm  # [q, m]
    best = np.argmax(values, axis=1)
    rows = np.arange(u.shape[0])
    f = proj[rows, best] / np.maximum(norm[rows, best], np.finfo(np.float64).tiny)[:, None]  # [q, 2]
    point = centres[best] + mu * np.einsum("qcj,qj->qc", axes[best], f)
    return values[rows, best], point


def _hull(points: np.ndarray):
    """Qhull of ``points [n, 6]``, triangulated, or None where Qhull cannot build it (too few or flat
    points). Where exact merging fails, the input is joggled: the certificate still measures each facet
    at the points themselves, and where every facet certifies a positive value, moving the points
    back from their joggled places carries no facet across the origin (a facet's plane has the
    joggled points and the points themselves on its far side, so every point between them too), so
    the facets still surround it."""
    from scipy.spatial import ConvexHull, QhullError

    for options in ("Qt", "QJ"):
        try:
            return ConvexHull(points, qhull_options=options)
        except (QhullError, ValueError):
            continue
    return None


def _refine_one(centres: np.ndarray, axes: np.ndarray, mu: float, k: int | None, tol: float,
                max_points: int, queries: int, max_work: int) -> tuple[float, float, bool, int]:  # fmt: skip
    """``(lower, upper, converged, n_points)`` of one grasp's disks ``centres [m, 6]``, ``axes [m, 6,
    2]`` (see :func:`refine_bracket`)."""
    sigma = np.linalg.norm(axes, axis=(1, 2))  # >= the largest singular value of each disk's axes
    scale = float(np.max(np.linalg.norm(centres, axis=1) + mu * sigma))
    allowance = 64 * _EPS * scale  # inputs, support values and unit normals, each a few eps scale
    n_init = 8 if k is None else k
    th = 2 * np.pi * np.arange(n_init) / n_init
    ring = np.stack([np.cos(th), np.sin(th)], axis=1)  # [k, 2]
    pool = (centres[:, None, :] + mu * np.einsum("icj,qj->iqc", axes, ring)).reshape(-1, 6)
    edges = pool if k is not None else None
    # A flat W (two contacts, or any whose disks lie in one hyperplane) has no interior: d = 0, and the
    # lesser support value across the hyperplane bounds it (the kernels' rank-deficient seed).
    _, sv, vt = np.linalg.svd(pool - pool.mean(axis=0))
    if sv[-1] <= 64 * _EPS * scale * np.sqrt(pool.shape[0]):
        across, _ = _support(centres, axes, mu, edges, np.stack([vt[-1], -vt[-1]]))
        bound = float(across.min()) + allowance
        return 0.0, bound, bound <= 4 * allowance, 0
    pts = pool
    upper = np.inf
    lower = 0.0
    n_built = work = 0
    while True:
        hull = _hull(pts)
        if hull is None:  # keep the bracket of the last polytope Qhull built
            return lower, upper, False, n_built
        n_built = pts.shape[0]
        work += hull.simplices.shape[0]
        normal = hull.equations[:, :6]
        normal = normal / np.linalg.norm(normal, axis=1, keepdims=True)
        # What each facet certifies: the least n.v over its own vertices (the points themselves). It
        # counts only where the origin is inside every facet's plane as Qhull computed it (joggled or
        # not) and at the points themselves: then the facets surround the origin.
        certificate = np.einsum("fc,fvc->fv", normal, pts[hull.simplices]).min(axis=1)
        if certificate.min() > 0 and (-hull.equations[:, 6]).min() > 0:
            lower = max(lower, float(certificate.min()) - allowance)
        # The nearest facets with distinct planes (Qt gives a merged facet's pieces one plane).
        nearest = np.argsort(certificate, kind="stable")[: 64 * queries]
        same = np.triu(normal[nearest] @ normal[nearest].T >= 1 - 1e-9, k=1).any(axis=0)
        chosen = nearest[~same][:queries]
        values, support_points = _support(centres, axes, mu, edges, normal[chosen])
        upper = min(upper, float(values.min()) + allowance)
        if upper <= 0:  # certified: not force closure
            return 0.0, upper, True, n_built
        if upper - lower <= tol * upper + 4 * allowance:
            return lower, upper, True, n_built
        # New points only: a support point the polytope already has (a vertex, found again where the
        # planes are joggled or where several facets share it) would only grow the hull's input.
        near = 16 * allowance
        fresh = np.abs(support_points[:, None] - pts[None]).max(axis=2).min(axis=1) > near  # [q]
        twin = np.abs(support_points[:, None] - support_points[None]).max(axis=2) <= near  # [q, q]
        new = support_points[fresh & ~np.triu(twin & fresh[:, None], k=1).any(axis=0)]
        if new.shape[0] == 0 or pts.shape[0] >= max_points or work >= max_work:
            return lower, upper, False, n_built
        pts = np.concatenate([pts, new[: max_points - pts.shape[0]]])


def refine_bracket(
    points: np.ndarray,
    normals: np.ndarray,
    *,
    mu: float = 0.5,
    rho: float = 1.0,
    cone: str | int = "exact",
    tol: float = 1e-4,
    max_points: int = 320,
    queries: int = 8,
    max_work: int = 600_000,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
) -> RefinedBracket:
    """Certified float64 brackets of the Ferrari–Canny quality of a few grasps, without the kernels'
    capacities.

    Args:
        points, normals: ``[B, m, 3]`` contacts in the centre-of-mass frame (metres) and their unit
            outward normals.
        mu: friction coefficient. rho: torque scale (metres). cone: "exact" (circular cones, the closed
            form support function) or k (k-edge pyramids with DESIGN.md's edge angles).
        tol: stop once ``upper - lower <= tol * upper`` (relative, as the kernels).
        max_points: the most points the inner polytope may have (the 8 per disk it starts from
            included); the cost of a Qhull round grows steeply with them.
        queries: support queries a round (along the normals of that many nearest distinct facets).
        max_work: the most facets, summed over a grasp's Qhull rounds, before it stops (deterministic,
            unlike a time limit: grasps that reach 600,000 took 6.7 to 8.9 s on this project's 2-core VM).
        lower, upper: ``[B]`` brackets already known (e.g. the kernels'), NaN where none; the result
            is never wider than them, except that a known end on the wrong side of the other end this
            computes is not used (it cannot be certified).

    Returns:
        :class:`RefinedBracket` of ``[B]`` arrays. A grasp whose bracket stays open at ``max_points``
        points or ``max_work`` keeps ``converged`` False.
    """
    from patchtree_jax.errors import ParameterError
    from patchtree_jax.grasp.quality import _validate

    p, n, mu_b, rho_b, cone, tol, _, _ = _validate(points, normals, mu, rho, cone, tol, None, None)
    for name, value in (("max_points", max_points), ("queries", queries), ("max_work", max_work)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
            raise ParameterError(f"{name} must be a positive integer, got {value!r}")
    k = None if cone == "exact" else int(cone)
    p, n = np.asarray(p, dtype=np.float64), np.asarray(n, dtype=np.float64)
    out = np.zeros((p.shape[0], 4))
    for b in range(p.shape[0]):  # a few grasps: one Qhull sequence each
        centres, axes = wrench_disks_f64(p[b], n[b], float(rho_b[b]))
        out[b] = _refine_one(centres, axes, float(mu_b[b]), k, tol, int(max_points), int(queries),
                             int(max_work))  # fmt: skip
    lo, hi, converged, n_points = out[:, 0], out[:, 1], out[:, 2].astype(bool), out[:, 3].astype(np.int64)
    known_lo = np.full(p.shape[0], np.nan) if lower is None else np.asarray(lower, np.float64).reshape(-1)
    known_hi = np.full(p.shape[0], np.nan) if upper is None else np.asarray(upper, np.float64).reshape(-1)
    # A known end is used only on its side of this computation's other end (NaN: none).
    lo = np.where(known_lo <= hi, np.fmax(lo, known_lo), lo)
    hi = np.where(known_hi >= lo, np.fmin(hi, known_hi), hi)
    converged = converged | (hi <= 0) | (hi - lo <= tol * hi)
    return RefinedBracket(np.where(hi <= 0, 0.0, lo), hi, converged, n_points)
