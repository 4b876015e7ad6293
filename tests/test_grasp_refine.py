"""The float64 refinement of open brackets (grasp.refine) against independent references.

References: Qhull of the inscribed and circumscribed k-edge pyramids (Q_k(mu) <= d <= Q_k(mu / cos(pi /
k))), Qhull of the k-edge set itself for k-edge cones, and a separate minimisation of the closed-form
support function on the unit sphere (SLSQP on the epigraph with smooth constraints): every value it
finds is an h(u) >= d, so a certified lower bound may not exceed it, and a closed bracket's upper end
may not lie far above the least one found.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import test_grasp_quality as T
from scipy.optimize import minimize
from scipy.spatial import ConvexHull

from patchtree_jax.errors import ParameterError
from patchtree_jax.grasp import grasp_quality
from patchtree_jax.grasp.refine import refine_bracket

MU = 0.5
# A well-balanced grasp of a box: two opposed contacts with antiparallel normals and a third at right
# angles. The face of W nearest the origin holds a whole disk, and the kernels' inner polytope runs out
# of room before its bracket closes.
BOX_P = np.array([[[0.05, 0.0, 0.0], [-0.05, 0.0, 0.0], [0.0, 0.03, 0.0]]])
BOX_N = np.array([[[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]])
BOX_RHO = 0.03


def least_support_found(p: np.ndarray, n: np.ndarray, mu: float, rho: float, starts: int = 2) -> float:
    """The least ``h(u) = max_i c_i.u + mu |A_i^T u|`` over unit ``u`` that SLSQP finds, started from the
    nearest facet normal of Qhull's 32-edge inscribed pyramids and from ``starts`` random directions:
    min t subject to ``(t - c_i.u)^2 >= mu^2 |A_i^T u|^2``, ``t >= c_i.u``, ``|u| = 1``
    (an upper bound on d wherever it lands). Written from DESIGN.md's frame, not the package's."""
    s, t_ = T.reference_frames(n / np.linalg.norm(n, axis=-1, keepdims=True))
    nn = n / np.linalg.norm(n, axis=-1, keepdims=True)
    c = np.concatenate([nn, np.cross(p, nn) / rho], -1)
    a = np.stack(
        [np.concatenate([s, np.cross(p, s) / rho], -1), np.concatenate([t_, np.cross(p, t_) / rho], -1)], -1
    )

    def h(u: np.ndarray) -> float:
        u = u / np.linalg.norm(u)
        return float(np.max(c @ u + mu * np.linalg.norm(np.einsum("icj,c->ij", a, u), axis=1)))

    cons = [{"type": "eq", "fun": lambda x: x[:6] @ x[:6] - 1.0}]
    for i in range(len(c)):
        cons.append({"type": "ineq", "fun": lambda x, i=i: x[6] - c[i] @ x[:6]})
        cons.append({"type": "ineq", "fun": lambda x, i=i: (x[6] - c[i] @ x[:6]) ** 2
                     - mu**2 * np.sum((a[i].T @ x[:6]) ** 2)})  # fmt: skip
    eq = ConvexHull(T.reference_edge_wrenches(p, n, mu, rho, 32)).equations
    rng = np.random.default_rng(0)
    best = math.inf
    for u in [eq[np.argmin(-eq[:, -1]), :6], *rng.normal(size=(starts, 6))]:
        u = u / np.linalg.norm(u)
        res = minimize(lambda x: x[6], np.append(u, h(u)), constraints=cons, method="SLSQP",
                       options={"maxiter": 500, "ftol": 1e-13})  # fmt: skip
        best = min(best, h(res.x[:6]))  # h at the point found: an upper bound on d, feasible or not
    return best


def pyramids(p: np.ndarray, n: np.ndarray, mu: float, rho: float, k: int) -> tuple[float, float]:
    """Float64 Qhull qualities of the inscribed and circumscribed k-edge pyramids (d between them)."""
    return (
        T.reference_quality(p, n, mu, rho, k),
        T.reference_quality(p, n, mu / math.cos(math.pi / k), rho, k),
    )


def test_the_refinement_closes_a_bracket_the_kernel_leaves_open():
    info = grasp_quality(BOX_P, BOX_N, mu=MU, rho=BOX_RHO, return_info=True)
    assert not info.converged[0]  # why the refinement exists (the kernel's capacities)
    out = refine_bracket(BOX_P, BOX_N, mu=MU, rho=BOX_RHO)
    lower, upper = out.lower[0], out.upper[0]
    assert out.converged[0] and 0 < upper - lower <= 1e-4 * upper
    inscribed, circumscribed = pyramids(BOX_P[0], BOX_N[0], MU, BOX_RHO, 32)
    assert inscribed <= upper and lower <= circumscribed
    found = least_support_found(BOX_P[0], BOX_N[0], MU, BOX_RHO)
    assert lower <= found * (1 + 1e-9)  # a certified lower bound is below every h(u)
    assert upper <= found * (1 + 2e-4)  # the upper end is within the tolerance of d
    # and the kernel's bracket, narrowed: the result is never wider than the one it is given
    both = refine_bracket(BOX_P, BOX_N, mu=MU, rho=BOX_RHO, lower=info.lower, upper=info.upper)
    assert info.lower[0] <= both.lower[0] <= both.upper[0] <= info.upper[0] + 1e-12


def test_refined_brackets_of_random_grasps_hold_the_pyramids_and_the_least_support():
    rng = np.random.default_rng(4)
    compared = 0
    for m in (3, 4):
        p, n = T.ellipsoid_grasps(rng, 5, m, spread=True)
        out = refine_bracket(p, n, mu=MU, rho=T.RHO)
        for b in range(len(p)):
            inscribed, circumscribed = pyramids(p[b], n[b], MU, T.RHO, 16)
            assert out.lower[b] <= circumscribed * (1 + 1e-9) + 1e-12
            assert max(out.upper[b], 0.0) >= inscribed * (1 - 1e-9) - 1e-12
            if inscribed > 1e-3:  # force closure by the reference
                compared += 1
                assert out.converged[b] and out.upper[b] - out.lower[b] <= 1e-4 * out.upper[b]
                found = least_support_found(p[b], n[b], MU, T.RHO, starts=1)
                assert out.lower[b] <= found * (1 + 1e-9) and out.upper[b] <= found * (1 + 2e-4)
    assert compared >= 6


def test_k_edge_cones_give_qhull_of_the_edge_set():
    rng = np.random.default_rng(5)
    p, n = T.ellipsoid_grasps(rng, 12, 3, spread=True)
    out = refine_bracket(p, n, mu=MU, rho=T.RHO, cone=8)
    ref = np.array([T.reference_quality(p[b], n[b], MU, T.RHO, 8) for b in range(len(p))])
    assert np.sum(ref > 1e-3) >= 4
    assert np.all(out.converged)
    fc = ref > 0
    np.testing.assert_allclose(out.lower[fc], ref[fc], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(out.upper[fc], ref[fc], rtol=1e-9, atol=1e-12)
    assert np.all(out.lower[~fc] == 0)


def test_grasps_that_are_not_force_closure_get_zero():
    rng = np.random.default_rng(6)
    p, n = T.ellipsoid_grasps(rng, 60, 3)
    cap = (n @ np.array([0.0, 0.0, 1.0]) > 0.8).all(axis=1)  # normals in a narrow cap: no closure
    assert cap.sum() >= 1
    two = (BOX_P[:, :2], BOX_N[:, :2])  # two opposed contacts: a flat wrench set, never closure
    for p_, n_ in ((p[cap], n[cap]), two):
        out = refine_bracket(p_, n_, mu=MU, rho=T.RHO)
        assert np.all(out.lower == 0) and np.all(out.converged)
        assert np.all(out.upper <= 1e-9)


def test_bad_input_is_refused():
    with pytest.raises(ParameterError, match="finite"):
        refine_bracket(np.full((1, 3, 3), np.nan), BOX_N)
    with pytest.raises(ParameterError, match=r"\[B, m, 3\]"):
        refine_bracket(BOX_P[0], BOX_N[0])
    with pytest.raises(ParameterError, match="zero length"):
        refine_bracket(BOX_P, np.zeros_like(BOX_N))
    with pytest.raises(ParameterError, match="max_points"):
        refine_bracket(BOX_P, BOX_N, max_points=0)
    with pytest.raises(ParameterError, match="cone"):
        refine_bracket(BOX_P, BOX_N, cone=2)


def test_known_ends_on_the_wrong_side_are_not_used():
    """A kernel's end that lies beyond this computation's other end (an inverted float32 bracket, or
    NaN) cannot be certified: it is dropped, not passed on as converged."""
    own = refine_bracket(BOX_P, BOX_N, mu=MU, rho=BOX_RHO)
    for lower, upper in (([0.15], None), ([np.nan], [np.nan]), (None, [0.1])):
        out = refine_bracket(BOX_P, BOX_N, mu=MU, rho=BOX_RHO, lower=lower, upper=upper)
        assert out.lower[0] == own.lower[0] and out.upper[0] == own.upper[0] and out.converged[0]


def test_points_the_polytope_has_are_not_added_again():
    """Two contacts 1e-9 apart with nearly the same normal: Qhull needs its joggle, and the nearest
    facets' support points are vertices the polytope has. For 4-edge cones the 12 edge points are all
    there is: the polytope keeps them and no copy."""
    a, eps = 0.03, 1e-9
    p = np.array([[[a, 0, 0], [-a, 0, 0], [-a, eps, 0]]])
    n = np.array([[[1.0, 0, 0], [-1, 0, 0], [-1, eps, eps]]])
    out = refine_bracket(p, n, mu=MU, rho=0.02, cone=4)
    assert out.n_points[0] == 12
    assert 0 <= out.lower[0] <= out.upper[0]


def test_the_work_limit_stops_a_grasp_with_its_bracket_open():
    out = refine_bracket(BOX_P, BOX_N, mu=MU, rho=BOX_RHO, max_work=1)  # one Qhull round
    assert out.n_points[0] == 24 and not out.converged[0]
    assert 0 < out.lower[0] < out.upper[0]
