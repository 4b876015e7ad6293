"""Ferrari–Canny quality and force closure against independent float64 references.

References: ``scipy.spatial.ConvexHull`` (Qhull) of the k-edge wrench set (quality = least facet offset,
0 unless the origin is strictly inside) and ``scipy.optimize.linprog`` for the paper's force-closure
test (rank(G) = 6 and -w_c in the interior of the wrench cone C).  Nothing here compares the kernel
with itself.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import compiler_available, requires_cxx
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, QhullError

from patchtree_jax.errors import ParameterError
from patchtree_jax.grasp import force_closure, grasp_quality, quality_kernel

ELLIPSOID = np.array([0.05, 0.04, 0.03])  # semi-axes, metres
RHO = float(np.sqrt(2.0 * np.sum(ELLIPSOID**2) / 15.0))  # sqrt(I_avg / mass) of the solid ellipsoid


# ----------------------------------------------------------------------------- references (float64)
def reference_frames(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """DESIGN.md tangent frame, written independently in NumPy."""
    a = np.where((np.abs(n[..., 0]) >= 0.9)[..., None], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0])
    s = np.cross(n, a)
    s /= np.linalg.norm(s, axis=-1, keepdims=True)
    return s, np.cross(n, s)


def reference_edge_wrenches(p: np.ndarray, n: np.ndarray, mu: float, rho: float, k: int) -> np.ndarray:
    """[m*k, 6] primitive wrenches of the k-edge pyramids (unit normal force, torque / rho)."""
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    s, t = reference_frames(n)
    th = 2 * np.pi * np.arange(k) / k
    f = n[:, None, :] + mu * (np.cos(th)[:, None] * s[:, None, :] + np.sin(th)[:, None] * t[:, None, :])
    tau = np.cross(p[:, None, :], f) / rho
    return np.concatenate([f, tau], -1).reshape(-1, 6)


def reference_quality(p, n, mu, rho, k) -> float:
    """Qhull: least facet offset of CH(W_k), 0 unless the origin is strictly inside."""
    try:
        hull = ConvexHull(reference_edge_wrenches(p, n, mu, rho, k))
    except QhullError:
        return 0.0  # flat wrench set: no interior
    q = float(np.min(-hull.equations[:, -1]))
    return max(q, 0.0)


def reference_lp_force_closure(p, n, mu, rho, k) -> tuple[bool, float]:
    """Paper's test by LP: rank(G) = 6 and -w_c = sum lambda_j w_j with every lambda_j >= t > 0.
    Returns (verdict, t*)."""
    w = reference_edge_wrenches(p, n, mu, rho, k)
    if np.linalg.matrix_rank(w, tol=1e-9) < 6:
        return False, 0.0
    nn = n / np.linalg.norm(n, axis=-1, keepdims=True)
    w_c = np.concatenate([nn, np.cross(p, nn) / rho], -1).mean(0)
    nw = w.shape[0]
    # variables (lambda_1..nw, t): maximise t subject to W^T lambda = -w_c, lambda_j - t >= 0, t <= 1
    c = np.zeros(nw + 1)
    c[-1] = -1.0
    a_eq = np.concatenate([w.T, np.zeros((6, 1))], 1)
    a_ub = np.concatenate([-np.eye(nw), np.ones((nw, 1))], 1)
    res = linprog(
        c,
        A_ub=a_ub,
        b_ub=np.zeros(nw),
        A_eq=a_eq,
        b_eq=-w_c,
        bounds=[(0, None)] * nw + [(None, 1.0)],
        method="highs",
    )
    if res.status != 0:
        return False, -np.inf  # infeasible: -w_c not in C
    t = float(-res.fun)
    return t > 0, t


def ellipsoid_grasps(rng: np.random.Generator, batch: int, m: int, spread: bool = False):
    """Contacts on the ellipsoid surface with outward normals; ``spread`` places them around the body
    (more often force closure)."""
    if spread:
        ang = 2 * np.pi * (np.arange(m) / m + rng.uniform(-0.12, 0.12, (batch, m)))
        z = rng.uniform(-0.5, 0.5, (batch, m))
        d = np.stack([np.cos(ang), np.sin(ang), z], -1)
    else:
        d = rng.normal(size=(batch, m, 3))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    p = d * ELLIPSOID
    n = p / ELLIPSOID**2
    return p, n / np.linalg.norm(n, axis=-1, keepdims=True)


def pair_rotation_grasps(rng: np.random.Generator, theta: np.ndarray, m: int = 3):
    """Contacts a, b at -+5 cm on the x axis and o at (0, 4, 0) cm with its normal tilted by ``theta`` from
    y towards z (for m = 4 also (0, -4, 0) cm, tilted towards -z), a and b's normals jittered off the
    axis, each grasp randomly rotated: ``points, normals [len(theta), m, 3]``.  Turning about the line
    through a and b moves o along z, which o's friction cone resists exactly when theta < atan(mu)."""
    b = len(theta)
    c, s = np.cos(theta), np.sin(theta)
    p = [np.tile([-0.05, 0.0, 0.0], (b, 1)), np.tile([0.05, 0.0, 0.0], (b, 1)),
         np.tile([0.0, 0.04, 0.0], (b, 1))]  # fmt: skip
    n = [np.tile([-1.0, 0.0, 0.0], (b, 1)), np.tile([1.0, 0.0, 0.0], (b, 1)),
         np.stack([0 * c, c, s], -1)]  # fmt: skip
    if m == 4:  # the same rotation moves (0, -4, 0) cm along -z
        p.append(np.tile([0.0, -0.04, 0.0], (b, 1)))
        n.append(np.stack([0 * c, -c, -s], -1))
    p, n = np.stack(p, 1), np.stack(n, 1)
    n[:, :2] += rng.normal(scale=0.05, size=(b, 2, 3))  # a, b off the axis: a generic grasp
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    rot, _ = np.linalg.qr(rng.normal(size=(b, 3, 3)))
    return np.einsum("bij,bmj->bmi", rot, p), np.einsum("bij,bmj->bmi", rot, n)


def check_pair_rotation_sweep(m: int, backend: str) -> None:
    """On a grid of theta through atan(mu) (``pair_rotation_grasps``) the kernel agrees with Qhull
    (k = 8), the exact-cone quality stays between the inscribed and circumscribed 16-edge pyramids, and
    past the boundary the grasps are decided without a support query (the quick exit), upper bound <= 0."""
    mu = 0.5
    boundary = np.arctan(mu)
    theta = boundary + np.linspace(-0.3, 0.3, 61)
    p, n = pair_rotation_grasps(np.random.default_rng(17 + m), theta, m)
    info8 = grasp_quality(p, n, mu=mu, rho=RHO, cone=8, return_info=True, backend=backend)
    ref8 = np.array([reference_quality(p[i], n[i], mu, RHO, 8) for i in range(len(p))])
    np.testing.assert_array_less(np.abs(info8.quality - ref8), 2e-4 + 1e-3 * ref8)
    past = theta > boundary + 1e-3
    assert np.sum(ref8 > 1e-3) > 10 and np.all(ref8[past] < 1e-12)  # Qhull's rounding: 1e-16
    info = grasp_quality(p, n, mu=mu, rho=RHO, cone="exact", return_info=True, backend=backend)
    outer = np.array([reference_quality(p[i], n[i], mu / np.cos(np.pi / 16), RHO, 16) for i in range(len(p))])
    inner = np.array([reference_quality(p[i], n[i], mu, RHO, 16) for i in range(len(p))])
    ok = info.converged
    assert ok.mean() > 0.8
    assert np.all(info.quality[ok] <= outer[ok] + 3e-4 + 2e-3 * outer[ok])
    assert np.all(info.quality[ok] >= inner[ok] - 3e-4 - 2e-3 * outer[ok])
    assert not np.any(info.force_closure[past]) and np.all(info.converged[past])
    assert np.all(info.iterations[past] == 0) and np.all(info8.iterations[past] == 0)
    assert np.all(info.upper[past] <= 0)


# ----------------------------------------------------------------------------- tests
def test_cone8_matches_qhull_float32():
    rng = np.random.default_rng(0)
    p1, n1 = ellipsoid_grasps(rng, 700, 3)
    p2, n2 = ellipsoid_grasps(rng, 700, 3, spread=True)
    p, n = np.concatenate([p1, p2]), np.concatenate([n1, n2])
    info = grasp_quality(p, n, mu=0.5, rho=RHO, cone=8, return_info=True)
    ref = np.array([reference_quality(p[i], n[i], 0.5, RHO, 8) for i in range(len(p))])
    assert info.quality.dtype == np.float32
    assert np.sum(ref > 1e-4) > 300  # the sample has plenty of force-closure grasps
    np.testing.assert_array_less(np.abs(info.quality - ref), 2e-4 + 1e-3 * ref)
    sure = ref > 1e-4
    assert np.all(info.force_closure[sure])
    assert not np.any(info.force_closure[ref == 0])
    assert np.all(info.converged)
    # certified bracket, up to float32 rounding
    assert np.all(info.lower <= ref + 1e-5 + 1e-4 * ref)
    assert np.all(np.maximum(info.upper, 0) >= ref - 1e-5 - 1e-4 * ref)


_X64_SCRIPT = r"""
import json, sys
import jax
jax.config.update("jax_enable_x64", True)
import numpy as np
sys.path.insert(0, sys.argv[1])
import test_grasp_quality as T
from patchtree_jax.grasp import grasp_quality
rng = np.random.default_rng(1)
p1, n1 = T.ellipsoid_grasps(rng, 300, 3)
p2, n2 = T.ellipsoid_grasps(rng, 300, 4, spread=True)
out = {}
for name, (p, n) in {"m3": (p1, n1), "m4": (p2, n2)}.items():
    info = grasp_quality(p, n, mu=0.5, rho=T.RHO, cone=8, tol=1e-10, return_info=True)
    ref = np.array([T.reference_quality(p[i], n[i], 0.5, T.RHO, 8) for i in range(len(p))])
    out[name] = dict(dtype=str(info.quality.dtype), err=float(np.max(np.abs(info.quality - ref))),
                     n_fc=int(np.sum(ref > 1e-4)), fc_ok=bool(np.all(info.force_closure == (ref > 1e-9))),
                     conv=bool(np.all(info.converged)))
# exact cones in float64: one configuration (each costs this process some 25 s of compilation)
ex = grasp_quality(p2[:64], n2[:64], mu=0.5, rho=T.RHO, cone="exact", return_info=True)
out["exact"] = dict(dtype=str(ex.quality.dtype), conv=float(np.mean(ex.converged)))
print(json.dumps(out))
"""


def test_cone8_matches_qhull_float64():
    tests_dir = str(Path(__file__).resolve().parent)
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    res = subprocess.run(
        [sys.executable, "-c", _X64_SCRIPT, tests_dir], capture_output=True, text=True, env=env, timeout=600
    )
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    exact = out.pop("exact")
    assert exact["dtype"] == "float64" and exact["conv"] > 0.9
    for r in out.values():
        assert r["dtype"] == "float64"
        assert r["err"] < 1e-6
        assert r["n_fc"] > 50
        assert r["fc_ok"] and r["conv"]


@pytest.mark.parametrize("k", [8, 16, 32])
def test_exact_cone_between_inscribed_and_circumscribed_pyramids(k):
    rng = np.random.default_rng(10 + k)
    count = {8: 60, 16: 30, 32: 10}[k]
    p, n = ellipsoid_grasps(rng, count, 3, spread=True)
    info = grasp_quality(p, n, mu=0.5, rho=RHO, cone="exact", return_info=True)
    inner = np.array([reference_quality(p[i], n[i], 0.5, RHO, k) for i in range(count)])
    outer = np.array([reference_quality(p[i], n[i], 0.5 / np.cos(np.pi / k), RHO, k) for i in range(count)])
    assert np.sum(inner > 1e-3) > count // 3
    slack = 2e-4 + 1e-3 * outer
    assert np.all(info.quality >= inner - slack)  # certified lower bound above the inscribed value
    assert np.all(np.maximum(info.upper, 0) >= inner - slack)
    assert np.all(info.lower <= outer + slack)
    ok = info.converged
    assert ok.mean() > 0.9
    assert np.all(info.quality[ok] <= outer[ok] + slack[ok])
    assert np.all(info.force_closure[inner > 1e-4])
    assert not np.any(info.force_closure[outer == 0])


def test_force_closure_agrees_with_lp():
    rng = np.random.default_rng(3)
    p1, n1 = ellipsoid_grasps(rng, 150, 3)
    p2, n2 = ellipsoid_grasps(rng, 150, 3, spread=True)
    p, n = np.concatenate([p1, p2]), np.concatenate([n1, n2])
    verdict = force_closure(p, n, mu=0.4, rho=RHO, cone=8)
    lp = [reference_lp_force_closure(p[i], n[i], 0.4, RHO, 8) for i in range(len(p))]
    lp_fc = np.array([v for v, _ in lp])
    lp_t = np.array([t for _, t in lp])
    clear = np.abs(lp_t) > 1e-6  # away from the boundary of the cone
    assert lp_fc[clear].sum() > 50 and (~lp_fc[clear]).sum() > 50
    np.testing.assert_array_equal(verdict[clear], lp_fc[clear])
    # the quality kernel's verdict is the same certificate
    fc_q, _ = grasp_quality(p, n, mu=0.4, rho=RHO, cone=8)
    np.testing.assert_array_equal(fc_q[clear], lp_fc[clear])
    # exact cones: inscribed pyramid in force closure => exact cone too; circumscribed not => not
    fc_exact = force_closure(p, n, mu=0.4, rho=RHO, cone="exact")
    lp_out = np.array(
        [reference_lp_force_closure(p[i], n[i], 0.4 / np.cos(np.pi / 8), RHO, 8)[1] for i in range(len(p))]
    )
    assert np.all(fc_exact[(lp_t > 1e-6)])
    assert not np.any(fc_exact[lp_out < -1e-6])


def test_degenerate_inputs():
    rng = np.random.default_rng(4)
    p, n = ellipsoid_grasps(rng, 8, 3, spread=True)
    bad = p.copy()
    bad[2, 1, 0] = np.nan
    with pytest.raises(ParameterError, match="finite"):
        grasp_quality(bad, n)
    zero = n.copy()
    zero[3, 2] = 0.0
    with pytest.raises(ParameterError, match="zero length"):
        grasp_quality(p, zero)
    with pytest.raises(ParameterError):
        grasp_quality(p[..., :2], n[..., :2])
    with pytest.raises(ParameterError, match="real numbers"):
        grasp_quality(p.astype(complex), n)
    with pytest.raises(ParameterError, match="positive number of JAX devices"):
        grasp_quality(p, n, devices=0)
    with pytest.raises(ParameterError):
        grasp_quality(p, n, mu=-1.0)
    with pytest.raises(ParameterError):
        grasp_quality(p, n, rho=0.0)
    with pytest.raises(ParameterError):
        grasp_quality(p, n, cone=2)
    with pytest.raises(ParameterError, match="mu must be a number"):
        grasp_quality(p, n, mu="0.5")  # was taken as 0.5
    for backend in ("jax", "c") if compiler_available() else ("jax",):
        # tol >= 1 closed every bracket at the first query: the C++ build then called force-closure
        # grasps not force closure (lower 0, converged), the XLA kernel certified them
        for tol in (1.0, 10.0, -0.1, float("nan")):
            with pytest.raises(ParameterError, match=r"tol must be in \[0, 1\)"):
                grasp_quality(p, n, tol=tol, backend=backend)
        with pytest.raises(ParameterError, match="max_iter must be an integer"):
            grasp_quality(p, n, max_iter=2.5, backend=backend)  # was taken as 2
    with pytest.raises(ParameterError, match=r"rho must be a scalar or a \[B\] array, got shape \(8, 1\)"):
        grasp_quality(p, n, rho=np.full((len(p), 1), RHO))
    # inside a jitted kernel the same inputs give quality 0, not force closure (no exception possible)
    import jax.numpy as jnp

    pk = np.concatenate([p, bad[2:3], p[3:4]])
    nk = np.concatenate([n, n[2:3], zero[3:4]])
    r = quality_kernel(jnp.asarray(pk, jnp.float32), jnp.asarray(nk, jnp.float32), 0.5, RHO)
    valid_q = np.asarray(r.quality[:8])
    assert np.all(np.asarray(r.quality[8:]) == 0) and not np.any(np.asarray(r.force_closure[8:]))
    assert valid_q.max() > 0
    # coincident contacts: all three fingers at one point; normals that are not unit are normalised
    same_p = np.repeat(p[:1, :1], 3, axis=1)
    same_n = np.repeat(n[:1, :1], 3, axis=1)
    fc, q = grasp_quality(same_p, same_n)
    assert not fc[0] and q[0] == 0
    fc1, q1 = grasp_quality(p, n)
    fc2, q2 = grasp_quality(p, 7.5 * n)
    np.testing.assert_array_equal(fc1, fc2)
    np.testing.assert_allclose(q1, q2, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize(
    "mixed, first, second",
    [(0, (16, 8, 16), (64, 16, 32)), (700, (48, 16, 32), (128, 32, 64))],
)
def test_capacity_promotion_continues_the_same_run(monkeypatch, mixed, first, second):
    """A grasp whose polytope outgrows a small first tier moves to the next with its polytope; the bracket
    and the number of support queries must equal a run that had the large capacities from the start.
    With ``mixed`` random grasps before 300 spread ones the batch (1,024 lanes) is compacted, and lanes
    are parked at a compaction and again at the end: a tier continues them from two parked pieces."""
    import patchtree_jax.grasp.quality as gq
    from patchtree_jax.grasp.hull import Capacities

    rng = np.random.default_rng(11)
    p1, n1 = ellipsoid_grasps(rng, mixed, 3)
    p2, n2 = ellipsoid_grasps(rng, 300 if mixed else 96, 3, spread=True)
    p, n = np.concatenate([p1, p2]), np.concatenate([n1, n2])
    big = Capacities(1024, 128, 256)
    monkeypatch.setattr(gq, "capacity_tiers", lambda m, cone: (big,))
    one = gq.evaluate(p, n, mu=0.5, rho=RHO)
    monkeypatch.setattr(gq, "capacity_tiers", lambda m, cone: (Capacities(*first), Capacities(*second), big))
    pieces = []
    concat = gq._concat
    monkeypatch.setattr(gq, "_concat", lambda states: (pieces.append(len(states)), concat(states))[1])
    staged = gq.evaluate(p, n, mu=0.5, rho=RHO)
    assert np.mean(staged["n_facets"] > first[0]) > (0.4 if mixed else 0.5)  # promoted at least once
    assert max(pieces) >= (2 if mixed else 1)
    for field in ("force_closure", "quality", "lower", "upper", "converged", "iterations", "n_facets"):
        np.testing.assert_array_equal(staged[field], one[field], err_msg=field)


def test_near_the_pair_rotation_boundary():
    """The XLA kernel's quick exit for a free rotation about two contacts (as the fused kernel's)."""
    check_pair_rotation_sweep(3, "jax")


@requires_cxx
def test_overflow_redo_closes_the_brackets_the_capacities_left_open():
    """Grasps spread around the ellipsoid whose polytope outgrows the largest capacity tier: the float64
    redo with 4x the capacities closes their bracket, inside the one the first pass certified, and both
    hold the exact-cone quality between Qhull's inscribed and circumscribed 32-edge pyramids."""
    rng = np.random.default_rng(21)
    p, n = ellipsoid_grasps(rng, 4000, 3, spread=True)
    first = grasp_quality(p, n, mu=0.5, rho=RHO, return_info=True, backend="c")
    stuck = np.flatnonzero(~first.converged)
    # 17 with this seed, every one of them with the overflow flag (polytopes that float32 rounding broke
    # are computed again in float64 by the fused kernel's own redo, so only the capacities' are left)
    assert stuck.size >= 10
    p, n = p[stuck], n[stuck]
    inner = np.array([reference_quality(p[i], n[i], 0.5, RHO, 32) for i in range(stuck.size)])
    mu_out = 0.5 / np.cos(np.pi / 32)
    outer = np.array([reference_quality(p[i], n[i], mu_out, RHO, 32) for i in range(stuck.size)])
    slack = 1e-6 + 1e-5 * outer
    for backend in ("c", "jax"):
        before = grasp_quality(p, n, mu=0.5, rho=RHO, return_info=True, backend=backend)
        after = grasp_quality(p, n, mu=0.5, rho=RHO, return_info=True, backend=backend, redo_overflow=True)
        redone = ~before.converged  # all for "c"; the XLA kernel rounds differently and closes a few
        assert redone.sum() >= (10 if backend == "c" else 8), backend
        assert np.array_equal(after.converged[~redone], before.converged[~redone])
        assert after.converged[redone].mean() >= 0.9, backend
        assert np.all(after.lower >= before.lower) and np.all(after.upper <= before.upper)
        for info in (before, after):  # certified: the exact quality lies in [inner, outer]
            assert np.all(info.lower <= outer + slack) and np.all(info.upper >= inner - slack)
        ok = after.converged
        assert np.all(after.quality[ok] >= inner[ok] - slack[ok]), backend  # closed to 1e-4 of d
        assert np.all(after.force_closure == (after.lower > 0))
    fc = force_closure(p, n, mu=0.5, rho=RHO, backend="c", redo_overflow=True)
    assert np.all(fc[inner > 1e-4])


@pytest.mark.parametrize("backend", ["jax", pytest.param("c", marks=requires_cxx)])
def test_torques_that_dwarf_forces_are_not_scored_above_the_reference(backend):
    """Points in millimetres with rho in metres (|p| / rho about 2000): torques dwarf the unit forces, and
    float32 cannot resolve the bracket.  Those grasps are computed in float64 (the host build) and
    agree with Qhull's k = 8 quality; before, the C++ kernel scored such grasps up to 30 % above it and
    called force-closure grasps not force closure.  So are those at |p| / rho about 20 (a float32 floor
    up to 1e-3, since the eighteenth session).  At |p| / rho up to about 4, float32 stays, and its bracket
    holds the reference up to the floor it reports (256 eps times the largest wrench norm)."""
    rng = np.random.default_rng(5)
    p, n = ellipsoid_grasps(rng, 150, 3, spread=True)
    for factor in (1000.0, 10.0, 2.0):
        ps = p * factor
        ref = np.array([reference_quality(ps[i], n[i], 0.5, RHO, 8) for i in range(len(p))])
        assert np.sum(ref > 1e-2) > 50
        info = grasp_quality(ps, n, mu=0.5, rho=RHO, cone=8, return_info=True, backend=backend)
        assert info.quality.dtype == np.float32
        pp = np.einsum("bmi,bmi->bm", ps, ps)
        pn = np.einsum("bmi,bmi->bm", ps, n)
        scale = (np.sqrt(1 + (pp - pn**2) / RHO**2) + 0.5 * np.sqrt(1 + pp / RHO**2)).max(1)
        floor = 256 * np.finfo(np.float32).eps * scale
        assert np.all(floor < 2e-4 * 1.5) == (factor == 2.0)  # only those stay in float32
        if factor != 2.0:
            floor = 1e-6 + 1e-6 * ref  # the float64 pass, rounded to float32
        assert np.all(info.lower <= ref + floor), factor
        assert np.all(np.maximum(info.upper, 0) >= ref - floor), factor
        assert np.all(info.force_closure[ref > 2 * floor]), factor
        assert not np.any(info.force_closure[ref == 0]), factor


@pytest.mark.parametrize("backend", ["jax", pytest.param("c", marks=requires_cxx)])
def test_far_contacts_close_their_bracket_to_the_float32_accuracy(backend):
    """Exact cones on contacts 0.3 to 1 m from the centre of mass with rho = 2.6 cm (|p| / rho of 10 to
    40; a reviewer's grasps): float32's floor there is up to 1.7e-3, and the bracket came back
    "converged" 27 % wide (the XLA kernel; 11 % under the inscribed pyramid).  A closed float32 bracket
    is now within tol relative or 2e-4 (1 + mu) absolute, and it lies between Qhull's inscribed and
    circumscribed 32-edge pyramids."""
    rng = np.random.default_rng(9)
    p0, n = ellipsoid_grasps(rng, 12, 3, spread=True)
    for offset in (0.3, 1.0):
        p = p0 + np.array([offset, 0.0, 0.0])
        inner = np.array([reference_quality(p[i], n[i], 0.5, RHO, 32) for i in range(len(p))])
        outer = np.array(
            [reference_quality(p[i], n[i], 0.5 / np.cos(np.pi / 32), RHO, 32) for i in range(len(p))]
        )
        assert np.sum(inner > 1e-3) >= 4
        info = grasp_quality(p, n, mu=0.5, rho=RHO, return_info=True, backend=backend)
        closed = info.converged & info.force_closure
        assert closed.sum() >= 4
        gap = (info.upper - info.lower)[closed]
        assert np.all(gap <= np.maximum(1e-4 * info.upper[closed], 2e-4 * 1.5)), (offset, gap.max())
        assert np.all(info.lower <= outer * (1 + 1e-6) + 1e-7), offset
        assert np.all(np.maximum(info.upper, 0) >= inner * (1 - 1e-6) - 1e-7), offset


@pytest.mark.parametrize("backend", ["jax", pytest.param("c", marks=requires_cxx)])
def test_thin_wrench_sets_are_never_certified_not_force_closure(backend):
    """A large rho (torques a thousandth of the forces, and less) makes W thin across its torque
    directions.  Force closure does not depend on rho (the LP decides it); the kernels called such
    grasps "certified not force closure" (upper = 0, converged): the C++ seed's updated residual lengths
    cancelled and took it for rank-deficient (a reviewer's grasps at rho = 30 and 100), and both
    kernels at rho = 1e4, where d is below float32's floor.  Now the bracket holds Qhull's quality,
    and its upper bound stays above 0 wherever the LP finds force closure."""
    rng = np.random.default_rng(12)
    p, n = ellipsoid_grasps(rng, 60, 4, spread=True)
    lp = np.array([reference_lp_force_closure(p[i], n[i], 0.5, RHO, 8)[0] for i in range(len(p))])
    assert lp.sum() > 30
    floor = 256 * np.finfo(np.float32).eps * 1.6
    for rho in (30.0, 100.0, 1e4):
        info = grasp_quality(p, n, mu=0.5, rho=rho, cone=8, return_info=True, backend=backend)
        assert np.all(info.upper[lp] > 0), rho
        assert not np.any(info.force_closure[~lp]), rho
        if rho < 1e3:  # Qhull resolves these
            ref = np.array([reference_quality(p[i], n[i], 0.5, rho, 8) for i in range(len(p))])
            assert np.all(info.lower <= ref + floor) and np.all(info.upper >= ref - floor), rho
            assert np.all(info.force_closure[ref > 2 * floor]), rho


@pytest.mark.parametrize("backend", ["jax", pytest.param("c", marks=requires_cxx)])
def test_short_normals_are_normalised_not_refused(backend):
    """Normals are normalised: 1e-5 long ones (unnormalised cross products of small triangles in
    metres) score what unit ones score (Qhull), as a reviewer found they scored 0 below 1.2e-4."""
    rng = np.random.default_rng(13)
    p, n = ellipsoid_grasps(rng, 20, 3, spread=True)
    ref = np.array([reference_quality(p[i], n[i], 0.5, RHO, 8) for i in range(len(p))])
    assert np.sum(ref > 1e-2) > 5
    for length in (1e-3, 1e-5, 1e-8):
        _, q = grasp_quality(p, n * length, mu=0.5, rho=RHO, cone=8, backend=backend)
        np.testing.assert_allclose(q, ref, atol=2e-4, rtol=1e-3, err_msg=str(length))


def test_unresolvable_grasps_score_zero_without_a_float64_pass(monkeypatch):
    """Without a C++ compiler (and without x64), the float32 XLA kernel's grasps that it cannot resolve
    score 0, unconverged, with a warning: a precision failure never scores above a real result."""
    import patchtree_jax.grasp.native as native

    monkeypatch.setattr(native, "compiler_available", lambda: False)
    rng = np.random.default_rng(6)
    p, n = ellipsoid_grasps(rng, 40, 3, spread=True)
    p[:20] *= 1000.0  # these: torques dwarf forces
    with pytest.warns(RuntimeWarning, match="same units"):
        info = grasp_quality(p, n, mu=0.5, rho=RHO, cone=8, return_info=True)
    assert np.all(info.quality[:20] == 0) and not np.any(info.force_closure[:20])
    assert not np.any(info.converged[:20]) and np.all(np.isinf(info.upper[:20]))
    ref = np.array([reference_quality(p[i], n[i], 0.5, RHO, 8) for i in range(20, 40)])
    np.testing.assert_array_less(np.abs(info.quality[20:] - ref), 2e-4 + 1e-3 * ref)


def test_an_open_bracket_is_said_when_no_info_is_asked_for():
    """Six contacts at a cube's face centres (mu = 0.3): the exact-cone polytope outgrows the capacities,
    so the default call returns the certified lower bound, below Qhull's inscribed 8-edge pyramid. The
    caller, who cannot see the flags, is told; the float64 redo closes it, at or above that pyramid."""
    n = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float)
    p, rho = 0.5 * n, 1.0  # a unit cube
    inscribed = reference_quality(p, n, 0.3, rho, 8)
    with pytest.warns(RuntimeWarning, match="1 of 1 force-closure grasps did not close"):
        fc, q = grasp_quality(p[None], n[None], mu=0.3, rho=rho)
    assert fc[0] and 0.0 < q[0] < inscribed
    info = grasp_quality(p[None], n[None], mu=0.3, rho=rho, return_info=True)  # no warning: flags given
    assert not info.converged[0] and info.upper[0] >= inscribed
    if not compiler_available():
        return  # the redo needs the C++ build
    closed = grasp_quality(p[None], n[None], mu=0.3, rho=rho, return_info=True, redo_overflow=True)
    assert closed.converged[0] and closed.quality[0] >= inscribed * (1 - 1e-4)  # d >= Q_8, to the tolerance
