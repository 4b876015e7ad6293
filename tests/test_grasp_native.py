"""The fused per-grasp kernel (``epa_kernel.cu``) through its host build (``backend="c"``), against the
same independent float64 references as the XLA kernel: Qhull of the k-edge wrench set, the inscribed and
circumscribed pyramids around exact cones, and analytic degenerate cases.  The CUDA build compiles the
same source (``backend="cuda"`` runs only where CuPy and a GPU exist; see experiments/check_backends.py).
"""

from __future__ import annotations

import os
import platform

import numpy as np
import pytest
import test_grasp_quality as T
from conftest import requires_cxx

from patchtree_jax.errors import ParameterError
from patchtree_jax.grasp import force_closure, grasp_quality, native
from patchtree_jax.grasp.native import evaluate_native
from patchtree_jax.grasp.quality import default_max_iter

pytestmark = requires_cxx


def _grasps(seed: int, batch: int, m: int):
    rng = np.random.default_rng(seed)
    p1, n1 = T.ellipsoid_grasps(rng, batch // 2, m)
    p2, n2 = T.ellipsoid_grasps(rng, batch - batch // 2, m, spread=True)
    return np.concatenate([p1, p2]), np.concatenate([n1, n2])


def test_c_backend_cone8_matches_qhull_float32():
    p, n = _grasps(10, 800, 3)
    info = grasp_quality(p, n, mu=0.5, rho=T.RHO, cone=8, return_info=True, backend="c")
    ref = np.array([T.reference_quality(p[i], n[i], 0.5, T.RHO, 8) for i in range(len(p))])
    assert info.quality.dtype == np.float32
    assert np.sum(ref > 1e-4) > 200
    np.testing.assert_array_less(np.abs(info.quality - ref), 2e-4 + 1e-3 * ref)
    assert np.all(info.force_closure[ref > 1e-4])
    assert not np.any(info.force_closure[ref == 0])
    assert np.all(info.converged)
    assert np.all(info.lower <= ref + 1e-5 + 1e-4 * ref)
    assert np.all(np.maximum(info.upper, 0) >= ref - 1e-5 - 1e-4 * ref)


@pytest.mark.parametrize("m", [3, 4])
def test_c_backend_float64_matches_qhull(m):
    """The float64 build (what ``jax_enable_x64`` selects) agrees with Qhull to 1e-6."""
    p, n = _grasps(11 + m, 300, m)
    batch = len(p)
    out = evaluate_native(
        p, n, np.full(batch, 0.5), np.full(batch, T.RHO), cone=8, tol=1e-10,
        max_iter=default_max_iter(m, 8), sign_only=False, backend="c", dtype=np.float64,
    )  # fmt: skip
    ref = np.array([T.reference_quality(p[i], n[i], 0.5, T.RHO, 8) for i in range(batch)])
    assert out["quality"].dtype == np.float64
    assert np.sum(ref > 1e-4) > 50
    assert np.max(np.abs(out["quality"] - ref)) < 1e-6
    np.testing.assert_array_equal(out["force_closure"], ref > 1e-9)
    assert np.all(out["converged"])


@pytest.mark.parametrize("k", [8, 16])
def test_c_backend_exact_cone_between_pyramids(k):
    """Q_k(mu) <= Q_exact <= Q_k(mu / cos(pi / k)): inscribed and circumscribed k-edge pyramids."""
    p, n = _grasps(20 + k, 200, 3)
    info = grasp_quality(p, n, mu=0.5, rho=T.RHO, cone="exact", return_info=True, backend="c")
    inner = np.array([T.reference_quality(p[i], n[i], 0.5, T.RHO, k) for i in range(len(p))])
    outer_mu = 0.5 / np.cos(np.pi / k)
    outer = np.array([T.reference_quality(p[i], n[i], outer_mu, T.RHO, k) for i in range(len(p))])
    ok = info.converged
    assert ok.mean() > 0.95
    slack = 3e-4 + 2e-3 * outer
    assert np.all(info.quality[ok] >= inner[ok] - slack[ok])
    assert np.all(info.quality[ok] <= outer[ok] + slack[ok])
    assert np.all(info.force_closure[inner > 1e-3])  # inside the inscribed pyramid's closure


def test_c_backend_force_closure_agrees_with_lp():
    p, n = _grasps(30, 200, 3)
    verdict = force_closure(p, n, mu=0.5, rho=T.RHO, cone=8, backend="c")
    compared = {True: 0, False: 0}
    for i in range(len(p)):
        fc_ref, t = T.reference_lp_force_closure(p[i], n[i], 0.5, T.RHO, 8)
        if abs(t) > 1e-4:  # clear-cut cases only (t* near 0 is on the boundary)
            assert verdict[i] == fc_ref, (i, t)
            compared[bool(fc_ref)] += 1
    assert min(compared.values()) >= 20, compared  # both verdicts, many times


def test_c_backend_near_the_force_cone_half_space_boundary():
    """Three contacts on a sphere whose normals lie on a cone of half-angle theta: the friction cones'
    forces lie in one open half-space exactly when theta < 90 deg - atan(mu) (the kernel's quick exit).
    On a grid of theta through that boundary, randomly rotated, the kernel agrees with Qhull (k = 8)
    and the exact-cone quality stays between the inscribed and circumscribed pyramids."""
    rng = np.random.default_rng(7)
    mu = 0.5
    boundary = np.pi / 2 - np.arctan(mu)
    theta = boundary + np.linspace(-0.15, 0.35, 60)
    phi = 2 * np.pi * np.arange(3) / 3 + rng.uniform(-0.2, 0.2, (len(theta), 3))
    d = np.stack([np.sin(theta)[:, None] * np.cos(phi), np.sin(theta)[:, None] * np.sin(phi),
                  np.cos(theta)[:, None] * np.ones_like(phi)], -1)  # fmt: skip
    rot, _ = np.linalg.qr(rng.normal(size=(len(theta), 3, 3)))
    d = np.einsum("bij,bmj->bmi", rot, d)
    p, n = 0.04 * d, d
    q8 = grasp_quality(p, n, mu=mu, rho=T.RHO, cone=8, backend="c")[1]
    ref8 = np.array([T.reference_quality(p[i], n[i], mu, T.RHO, 8) for i in range(len(p))])
    np.testing.assert_array_less(np.abs(q8 - ref8), 2e-4 + 1e-3 * ref8)
    assert np.sum(ref8 > 1e-3) > 10 and np.all(ref8[theta < boundary] == 0)
    info = grasp_quality(p, n, mu=mu, rho=T.RHO, cone="exact", return_info=True, backend="c")
    outer = np.array([T.reference_quality(p[i], n[i], mu / np.cos(np.pi / 16), T.RHO, 16)
                      for i in range(len(p))])  # fmt: skip
    inner = np.array([T.reference_quality(p[i], n[i], mu, T.RHO, 16) for i in range(len(p))])
    ok = info.converged  # the symmetric grasps near the boundary are slow to close (capacity)
    assert ok.mean() > 0.8
    assert np.all(info.quality[ok] <= outer[ok] + 3e-4 + 2e-3 * outer[ok])
    assert np.all(info.quality[ok] >= inner[ok] - 3e-4 - 2e-3 * outer[ok])
    assert not np.any(info.force_closure[theta < boundary - 1e-3])


@pytest.mark.parametrize("m", [3, 4])
def test_c_backend_near_the_pair_rotation_boundary(m):
    """Turning about the line through contacts a and b is resisted by contact o exactly when its normal's
    tilt theta is below atan(mu) (the kernel's second quick exit); for m = 4 a fourth contact sits
    opposite o.  Through that boundary the kernel agrees with Qhull and the pyramids
    (``test_grasp_quality.check_pair_rotation_sweep``)."""
    T.check_pair_rotation_sweep(m, "c")


def _m4_exact_float32(batch: int):
    """Positional and keyword arguments of ``evaluate_native`` for ``batch`` m = 4 exact-cone float32
    grasps (about 3 % of them end with an inconsistent float32 polytope)."""
    p, n = _grasps(50, batch, 4)
    kw = dict(cone="exact", tol=1e-4, max_iter=default_max_iter(4, "exact"), sign_only=False,
              backend="c", dtype=np.float32)  # fmt: skip
    return (p, n, np.full(batch, 0.5, np.float32), np.full(batch, T.RHO, np.float32)), kw


def test_inconsistent_float32_polytopes_are_redone_in_float64():
    """Grasps whose float32 polytope became inconsistent under rounding are computed again in float64:
    the others are untouched, most redone ones converge, and their brackets still hold the exact-cone
    quality between the inscribed and circumscribed 16-edge pyramids (Qhull)."""
    args, kw = _m4_exact_float32(2000)
    p, n = args[:2]
    batch = len(p)
    plain = evaluate_native(*args, **kw, redo_float64=False)
    out = evaluate_native(*args, **kw)
    redone = out["redone_float64"]
    assert 10 < redone.sum() < 0.1 * batch
    assert not plain["converged"][redone].any()
    for key in ("lower", "upper", "converged", "force_closure"):
        np.testing.assert_array_equal(out[key][~redone], plain[key][~redone])
    assert out["lower"].dtype == np.float32
    assert out["converged"][redone].mean() > 0.8
    idx = np.flatnonzero(redone)
    inner = np.array([T.reference_quality(p[i], n[i], 0.5, T.RHO, 16) for i in idx])
    outer = np.array([T.reference_quality(p[i], n[i], 0.5 / np.cos(np.pi / 16), T.RHO, 16) for i in idx])
    assert np.all(out["lower"][idx] <= outer + 1e-6)
    assert np.all(np.maximum(out["upper"][idx], 0) >= inner - 1e-6)
    # Both passes' brackets hold the same d: each one's lower bound is below the other's upper bound.
    assert np.all(plain["lower"][idx] <= np.maximum(out["upper"][idx], 0) + 1e-6)
    assert np.all(out["lower"][idx] <= np.maximum(plain["upper"][idx], 0) + 1e-6)


def test_float64_redo_without_memory_keeps_the_float32_results(monkeypatch):
    """If the float64 redo runs out of (GPU) memory, the float32 results stay, flagged unconverged, with
    one warning; any other error still raises."""
    args, kw = _m4_exact_float32(600)
    plain = evaluate_native(*args, **kw, redo_float64=False)
    real_run = native._run

    def float64_raises(error: Exception):
        def run(grasps, call, dtype, timings, check_values=False):
            if dtype == np.float64:
                raise error
            return real_run(grasps, call, dtype, timings, check_values)

        return run

    class OutOfMemoryError(Exception):
        pass

    monkeypatch.setattr(native, "_run", float64_raises(OutOfMemoryError("out of memory allocating 17 GB")))
    with pytest.warns(RuntimeWarning, match="float64 redo"):
        out = evaluate_native(*args, **kw)
    assert not out["redone_float64"].any()
    np.testing.assert_array_equal(out["lower"], plain["lower"])
    np.testing.assert_array_equal(out["converged"], plain["converged"])

    monkeypatch.setattr(native, "_run", float64_raises(ValueError("a bug")))
    with pytest.raises(ValueError, match="a bug"):
        evaluate_native(*args, **kw)


def test_c_backend_invariances():
    """Permuting contacts and rotating the whole grasp leave Q unchanged; Q grows with mu."""
    p, n = _grasps(40, 200, 4)
    q = grasp_quality(p, n, mu=0.5, rho=T.RHO, backend="c")[1]
    perm = np.random.default_rng(0).permutation(4)
    q_perm = grasp_quality(p[:, perm], n[:, perm], mu=0.5, rho=T.RHO, backend="c")[1]
    np.testing.assert_allclose(q_perm, q, atol=2e-4, rtol=2e-3)
    a = np.random.default_rng(1).normal(size=(3, 3))
    rot, _ = np.linalg.qr(a)
    rot *= np.sign(np.linalg.det(rot))
    q_rot = grasp_quality(p @ rot.T, n @ rot.T, mu=0.5, rho=T.RHO, backend="c")[1]
    np.testing.assert_allclose(q_rot, q, atol=2e-4, rtol=2e-3)
    q_more = grasp_quality(p, n, mu=0.7, rho=T.RHO, backend="c")[1]
    assert np.all(q_more >= q - 2e-4 - 2e-3 * q)


def test_c_backend_degenerate_grasps_score_zero():
    rng = np.random.default_rng(5)
    p, n = T.ellipsoid_grasps(rng, 64, 3, spread=True)
    cases = {
        "two contacts": (p[:, :2], n[:, :2], 0.5),
        "frictionless": (p, n, 0.0),
        "coincident": (np.repeat(p[:, :1], 3, axis=1), np.repeat(n[:, :1], 3, axis=1), 0.5),
        "half-space": (p, np.abs(n) * [1, 1, 1] + [0, 0, 3], 0.5),  # every normal has n_z > 0
    }
    for name, (pp, nn, mu) in cases.items():
        info = grasp_quality(pp, nn, mu=mu, rho=T.RHO, return_info=True, backend="c")
        assert not info.force_closure.any(), name
        assert np.all(info.quality == 0), name


def test_backend_errors():
    p, n = _grasps(50, 4, 3)
    for backend in ("jax", "c"):  # one contact: refused by both, not a JAX stack error or zeros
        with pytest.raises(ParameterError, match="between 2 and 8, got 1"):
            grasp_quality(p[:, :1], n[:, :1], backend=backend)
    with pytest.raises(ParameterError, match="backend"):
        grasp_quality(p, n, backend="fortran")
    with pytest.raises(ParameterError, match="devices"):
        grasp_quality(p, n, backend="c", devices=2)
    try:
        import cupy  # noqa: F401
    except ImportError:
        with pytest.raises(ParameterError, match="CuPy"):
            grasp_quality(p, n, backend="cuda")


def test_compiler_failure_is_one_clear_error(monkeypatch, tmp_path):
    """A compiler that fails names the kernel source and the compiler; nothing half-written is left."""
    from patchtree_jax.grasp import native

    fake = tmp_path / "fakecxx"
    fake.write_text("#!/bin/sh\necho 'fakecxx: fatal error: no such thing' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CXX", str(fake))
    monkeypatch.setenv("PATCHTREE_CACHE", str(tmp_path / "cache"))
    native._host_library.cache_clear()
    try:
        p, n = _grasps(60, 4, 3)
        with pytest.raises(ParameterError, match=r"epa_kernel\.cu: the C\+\+ compiler .*fakecxx failed"):
            grasp_quality(p, n, backend="c")
        assert not list((tmp_path / "cache").rglob("*.so"))
    finally:
        native._host_library.cache_clear()


def test_cuda_launch_setting_is_validated(monkeypatch):
    from patchtree_jax.grasp.native import _cuda_launch

    monkeypatch.delenv("PATCHTREE_CUDA_LAUNCH", raising=False)
    assert _cuda_launch("exact") == (128, 4, "warp") and _cuda_launch(8) == (128, 4, "thread")
    monkeypatch.setenv("PATCHTREE_CUDA_LAUNCH", "64,4,persistent")
    assert _cuda_launch() == (64, 4, "persistent")
    monkeypatch.setenv("PATCHTREE_CUDA_LAUNCH", "128,4,warp")
    assert _cuda_launch() == (128, 4, "warp")
    monkeypatch.setenv("PATCHTREE_CUDA_LAUNCH", "128,4")
    assert _cuda_launch() == (128, 4, "thread")
    for bad in ("64,4,sometimes", "48,4,warp", "many,4"):
        monkeypatch.setenv("PATCHTREE_CUDA_LAUNCH", bad)
        with pytest.raises(ParameterError, match="PATCHTREE_CUDA_LAUNCH"):
            _cuda_launch()


class _FakeArray(np.ndarray):
    """What the fake CuPy hands out: an array "in GPU memory"."""

    @property
    def __cuda_array_interface__(self):
        return {"shape": self.shape, "typestr": self.dtype.str, "data": (self.ctypes.data, False)}

    def get(self, stream=None, out=None):
        if out is None:
            return np.asarray(self).copy()
        assert out.shape == self.shape and out.dtype == self.dtype and out.flags.c_contiguous
        out[...] = self
        return out

    def set(self, arr, stream=None):
        assert arr.shape == self.shape and arr.dtype == self.dtype and arr.flags.c_contiguous
        self[...] = arr


def _fake_cupy():
    """A stand-in for CuPy whose RawModule runs the host build of the same defines (the warp kernel: its
    host emulation): checks the Python side of ``backend="cuda"`` (argument order and types, grid,
    scratch size, output layout, streams) on a machine without a GPU."""
    import ctypes
    import types

    from patchtree_jax.grasp import native

    def array(a, dtype=None):
        return np.ascontiguousarray(a, dtype).view(_FakeArray)

    def launcher(name, defines):
        warp = name == "epa_quality_warp"
        host_lib = native._host_library(defines)

        def launch(grid, block, args, stream=None):
            assert len(args) == (15 if warp else 14) and args[13].dtype == np.uint64
            p, n, mu, rho, edge_cs, tol, max_iter, sign_only, k_edges, batch, lower, upper, ints = args[:13]
            m = p.shape[1]
            if warp:  # persistent warps, one scratch area each
                cone = "exact" if k_edges == 0 else int(k_edges)
                scratch = native._warp_scratch_bytes(m, cone, p.dtype)
                assert block[0] % 32 == 0 and args[14].nbytes >= grid[0] * block[0] // 32 * scratch
                assert grid[0] <= 132 * native._resident_blocks(launch, block[0])
            else:
                assert grid[0] * block[0] >= int(batch)  # every grasp gets a thread
            assert isinstance(tol, p.dtype.type) and isinstance(batch, np.int64)
            assert all(a.dtype == p.dtype for a in (n, mu, rho, edge_cs, lower, upper))
            assert edge_cs.shape == (4 if k_edges == 0 else k_edges, 2)
            ptr = lambda a: a.ctypes.data_as(ctypes.c_void_p)  # noqa: E731
            entry = host_lib.epa_quality_warp_host if warp else host_lib.epa_quality_host
            real_t = ctypes.c_double if p.dtype == np.float64 else ctypes.c_float
            entry(
                ptr(p), ptr(n), ptr(mu), ptr(rho), ptr(edge_cs), real_t(tol),
                ctypes.c_int(max_iter), ctypes.c_int(sign_only), ctypes.c_int(k_edges),
                ctypes.c_longlong(batch), ptr(lower), ptr(upper), ptr(ints),
            )  # fmt: skip

        launch.num_regs = 128
        launch.local_size_bytes = 0
        launch.shared_size_bytes = 7984 if warp else 0  # ptxas sm_90, m = 3: 4 warps' setups
        return launch

    class RawModule:
        def __init__(self, code, options):
            assert 'extern "C" __global__' in code and "-std=c++17" in options
            # The host build of the kernel's defines (the CUDA launch ones do not change it).
            launch_only = ("-DPT_BLOCK=", "-DPT_MIN_BLOCKS=", "-DPT_PERSISTENT=", "-DPT_SCRATCH=")
            keep = [o for o in options if o.startswith("-D") and not o.startswith(launch_only)]
            self.defines = (*[o for o in keep if o != "-DPT_WARP=1"], "-DPT_WARP=1")

        def get_function(self, name):
            assert name in ("epa_quality", "epa_quality_warp")
            return launcher(name, self.defines)

    class Event:
        def record(self, stream=None):
            pass

        def synchronize(self):
            pass

    class Stream:
        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def synchronize(self):
            pass

    runtime = types.SimpleNamespace(getDeviceProperties=lambda i: {"multiProcessorCount": 132})
    pinned = []  # the sizes of the page-locked buffers handed out

    def alloc_pinned_memory(size):
        pinned.append(size)
        return bytearray(size)

    cuda = types.SimpleNamespace(
        Event=Event,
        Stream=Stream,
        alloc_pinned_memory=alloc_pinned_memory,
        pinned=pinned,
        get_elapsed_time=lambda a, b: 1.0,
        runtime=runtime,
        Device=lambda: types.SimpleNamespace(id=0),
    )
    return types.SimpleNamespace(
        RawModule=RawModule,
        asarray=array,
        isfinite=np.isfinite,
        einsum=np.einsum,
        sqrt=np.sqrt,
        abs=np.abs,
        stack=np.stack,
        maximum=np.maximum,
        argwhere=np.argwhere,
        empty=lambda shape, dtype: np.empty(shape, dtype).view(_FakeArray),
        zeros=lambda shape, dtype: np.zeros(shape, dtype).view(_FakeArray),
        ones=lambda shape, dtype: np.ones(shape, dtype).view(_FakeArray),
        where=lambda c, a, b: np.where(c, a, b).view(_FakeArray),
        nan_to_num=np.nan_to_num,
        ascontiguousarray=lambda a, dtype=None: np.ascontiguousarray(a, dtype).view(_FakeArray),
        asnumpy=lambda a: np.asarray(a).copy(),
        cuda=cuda,
    )


@pytest.mark.parametrize(("launch", "chunk"), [("", ""), ("128,4", ""), ("128,4,warp", ""), ("", "40")])
def test_cuda_glue_against_the_host_build(monkeypatch, launch, chunk):
    """chunk "40": the batch in launches of 40 grasps over the two streams (8 launches), a bad grasp in
    a late one."""
    import sys

    monkeypatch.setenv("PATCHTREE_CUDA_CHUNK", chunk)
    p, n = _grasps(70, 300, 3)
    host = grasp_quality(p, n, mu=0.5, rho=T.RHO, return_info=True, backend="c")
    monkeypatch.setitem(sys.modules, "cupy", _fake_cupy())
    if launch:
        monkeypatch.setenv("PATCHTREE_CUDA_LAUNCH", launch)
    else:  # the defaults: the warp driver for exact cones
        monkeypatch.delenv("PATCHTREE_CUDA_LAUNCH", raising=False)
    native._cuda_function.cache_clear()
    try:
        cuda = grasp_quality(p, n, mu=0.5, rho=T.RHO, return_info=True, backend="cuda")
    finally:
        native._cuda_function.cache_clear()
    for field in ("force_closure", "quality", "upper", "converged", "iterations"):
        np.testing.assert_array_equal(getattr(cuda, field), getattr(host, field))
    empty = grasp_quality(p[:0], n[:0], mu=0.5, rho=T.RHO, backend="cuda")
    assert empty[0].shape == empty[1].shape == (0,)
    # Points and normals already on the GPU (here: the fake's arrays) are read where they are.
    fake = sys.modules["cupy"]
    on_gpu = grasp_quality(fake.asarray(p), fake.asarray(n), mu=0.5, rho=T.RHO, return_info=True,
                           backend="cuda")  # fmt: skip
    for field in ("force_closure", "quality", "upper", "converged", "iterations"):
        np.testing.assert_array_equal(getattr(on_gpu, field), getattr(host, field))
        assert type(getattr(on_gpu, field)) is np.ndarray  # results come back to the host
    # Bad values are found on the GPU, with the host's messages (nothing checked them before).
    bad_n = n.copy()
    bad_n[2, 1] = 0.0
    bad_p = p.copy()
    bad_p[5, 0, 2] = np.nan
    try:
        with pytest.raises(ParameterError, match="normal 1 of grasp 2 has zero length"):
            grasp_quality(p, bad_n, mu=0.5, rho=T.RHO, backend="cuda")
        with pytest.raises(ParameterError, match="finite"):
            grasp_quality(bad_p, n, mu=0.5, rho=T.RHO, backend="cuda")
        late = n.copy()
        late[283, 2] = 0.0
        with pytest.raises(ParameterError, match="normal 2 of grasp 283 has zero length"):
            grasp_quality(p, late, mu=0.5, rho=T.RHO, backend="cuda")
        with pytest.raises(ParameterError, match="normal 2 of grasp 283 has zero length"):
            grasp_quality(fake.asarray(p), fake.asarray(late), mu=0.5, rho=T.RHO, backend="cuda")
    finally:
        native._cuda_function.cache_clear()


def test_cuda_launches_copy_through_page_locked_buffers(monkeypatch):
    """Host points and normals go to the GPU, and the outputs come back, through page-locked buffers of
    each stream's largest launch (asynchronous copies; ``native._pinned``), reused launch after launch;
    where the host has no page-locked memory the copies are the pageable ones, with the same results."""
    import sys

    p, n = _grasps(72, 230, 3)
    host = grasp_quality(p, n, mu=0.5, rho=T.RHO, return_info=True, backend="c")
    fake = _fake_cupy()
    monkeypatch.setitem(sys.modules, "cupy", fake)
    monkeypatch.setenv("PATCHTREE_CUDA_CHUNK", "40")  # 6 launches over the two streams
    native._cuda_function.cache_clear()

    def refused(size):
        raise MemoryError("no page-locked memory")

    try:
        staged = grasp_quality(p, n, mu=0.5, rho=T.RHO, return_info=True, backend="cuda")
        sizes = list(fake.cuda.pinned)
        fake.cuda.alloc_pinned_memory = refused
        pageable = grasp_quality(p, n, mu=0.5, rho=T.RHO, return_info=True, backend="cuda")
    finally:
        native._cuda_function.cache_clear()
    # Per stream: points and normals (float64, 40 x 3 x 3), lower and upper (float32), ints (40 x 8).
    assert sorted(sizes) == sorted(2 * [40 * 9 * 8, 40 * 9 * 8, 40 * 4, 40 * 4, 40 * 8 * 4])
    for field in ("force_closure", "quality", "upper", "converged", "iterations"):
        np.testing.assert_array_equal(getattr(staged, field), getattr(host, field))
        np.testing.assert_array_equal(getattr(pageable, field), getattr(host, field))


def test_cuda_float64_redo_inside_the_stream(monkeypatch):
    """The CUDA path redoes a launch's flagged grasps in float64 while the next launches run
    (``_run_cuda``): the same results as the host's redo after its pass, over several launches."""
    import sys

    args, kw = _m4_exact_float32(600)
    host = evaluate_native(*args, **kw)
    assert host["redone_float64"].sum() >= 5
    monkeypatch.setitem(sys.modules, "cupy", _fake_cupy())
    native._cuda_function.cache_clear()
    try:
        cuda = evaluate_native(*args, **{**kw, "backend": "cuda"}, chunk=128)
    finally:
        native._cuda_function.cache_clear()
    for key in host:
        np.testing.assert_array_equal(cuda[key], host[key], err_msg=key)


def test_cuda_precision_guard_from_the_launches(monkeypatch):
    """backend="cuda" gathers the precision guard's inputs during the launches (the largest coordinate
    on the GPU, the inverted brackets as each launch comes back), so the guard makes no host pass over
    the batch: the same guard inputs as that pass would find, and the same results as the host build,
    with grasps whose torques dwarf their forces (recomputed in float64) among ordinary ones."""
    import sys

    p, n = _grasps(71, 240, 3)
    p[::3] *= 1000.0  # points in millimetres with rho in metres: beyond float32
    host = grasp_quality(p, n, mu=0.5, rho=T.RHO, cone=8, return_info=True, backend="c")
    monkeypatch.setitem(sys.modules, "cupy", _fake_cupy())
    monkeypatch.setenv("PATCHTREE_CUDA_CHUNK", "50")  # five launches over the two streams
    native._cuda_function.cache_clear()
    try:
        kw = dict(cone=8, tol=1e-4, max_iter=60, sign_only=False, dtype=np.dtype(np.float32))
        raw = evaluate_native(p, n, np.full(240, 0.5), np.full(240, T.RHO), backend="cuda", **kw)
        cuda = grasp_quality(p, n, mu=0.5, rho=T.RHO, cone=8, return_info=True, backend="cuda")
    finally:
        native._cuda_function.cache_clear()
    hints = raw["guard_inputs"]
    assert hints["max_abs_coordinate"] == np.abs(p.astype(np.float32)).max()
    positive_inverted = (raw["lower"] > raw["upper"]) & (raw["lower"] > 0)
    np.testing.assert_array_equal(hints["suspect"], np.flatnonzero(positive_inverted))
    from patchtree_jax.grasp.quality import MAX_FLOOR_FRACTION, wrench_floor_fraction

    frac = wrench_floor_fraction(p, n, np.full(240, 0.5), np.full(240, T.RHO), np.float32)
    assert np.all(frac[::3] > MAX_FLOOR_FRACTION) and np.all(frac[1::3] < MAX_FLOOR_FRACTION)
    assert host.force_closure[::3].sum() > 20  # the float64 pass resolved them
    for field in ("force_closure", "quality", "lower", "upper", "converged"):
        np.testing.assert_array_equal(getattr(cuda, field), getattr(host, field), err_msg=field)


def test_cuda_launch_size_follows_the_batch(monkeypatch):
    """The default grasps a launch: the power of two nearest an eighth of the batch, within
    2^16 to 2^19 (what the H100 runs of BENCHMARKS.md found best at 10^6 and 10^7 grasps)."""
    monkeypatch.delenv("PATCHTREE_CUDA_CHUNK", raising=False)
    sizes = [native._cuda_chunk(None, b) for b in (10, 10**5, 10**6, 4 * 10**6, 10**7, 10**9)]
    assert sizes == [1 << 16, 1 << 16, 1 << 17, 1 << 19, 1 << 19, 1 << 19]
    assert native._cuda_chunk(1000, 10**7) == 1000
    assert native._chunk_bounds(0, 1 << 17) == []  # an empty batch: no launch
    monkeypatch.setenv("PATCHTREE_CUDA_CHUNK", "4096")
    assert native._cuda_chunk(None, 10**7) == 4096
    monkeypatch.setenv("PATCHTREE_CUDA_CHUNK", "lots")
    with pytest.raises(ParameterError, match="PATCHTREE_CUDA_CHUNK"):
        native._cuda_chunk(None, 10**7)


@pytest.mark.parametrize(
    ("batch", "chunk"), [(1, 8), (5, 8), (100_000, 1 << 18), (10**6, 1 << 18), (10**7, 1 << 18), (77, 1)]
)
def test_cuda_launches_cover_the_batch_ramping_up_and_down(batch, chunk):
    bounds = native._chunk_bounds(batch, chunk)
    starts, stops = (np.array(v) for v in zip(*bounds, strict=True))
    assert starts[0] == 0 and stops[-1] == batch and np.all(starts[1:] == stops[:-1])
    sizes = stops - starts
    first = min(chunk, native._CUDA_FIRST_CHUNK)
    assert sizes[0] == min(batch, first) and sizes.max() <= chunk and sizes.min() >= 1
    ramp = [first * 2**i for i in range(int(np.log2(chunk // first)))]  # the sizes below chunk
    if batch >= 2 * sum(ramp) + chunk:  # up, full launches, down: the last launch as small as the first
        np.testing.assert_array_equal(sizes[: len(ramp)], ramp)
        np.testing.assert_array_equal(sizes[len(sizes) - len(ramp) :], ramp[::-1])
        assert np.sum(sizes == chunk) >= (batch - 2 * sum(ramp)) // chunk
    else:  # up only: each launch but the last doubles the one before, up to chunk
        full = sizes[:-1]
        assert np.all(full[1:] == np.minimum(2 * full[:-1], chunk))


@pytest.mark.parametrize(("m", "cone"), [(3, "exact"), (4, 8)])
def test_warp_driver_emulated_on_the_host(m, cone):
    """The CUDA warp driver (``PATCHTREE_CUDA_LAUNCH=...,warp``), its lanes emulated by one on the host:
    its phases (ballot compaction, lane-shared loops, slot allocation by scanning) reproduce the thread
    driver's polytope bit for bit, in float32 (with the float64 redo) and float64, and it meets Qhull."""
    p, n = _grasps(90 + m, 600, m)
    batch = len(p)
    kw = dict(cone=cone, tol=1e-4, max_iter=default_max_iter(m, cone), sign_only=False, backend="c")
    args = (p, n, np.full(batch, 0.5), np.full(batch, T.RHO))
    for dtype in (np.float32, np.float64):
        thread = evaluate_native(*args, **kw, dtype=np.dtype(dtype))
        warp = evaluate_native(*args, **kw, dtype=np.dtype(dtype), emulate_warp=True)
        for key in thread:
            np.testing.assert_array_equal(warp[key], thread[key], err_msg=key)
    if cone == 8:
        ref = np.array([T.reference_quality(p[i], n[i], 0.5, T.RHO, 8) for i in range(batch)])
        np.testing.assert_array_less(np.abs(warp["quality"] - ref), 1e-6 + 1e-4 * ref)
    # a thin W (rho = 100 m: torques a thousandth of the forces) takes the rank-deficient seed's branch
    # (deficient_bound, then the float64 redo) on some grasps: the same there too
    thin_args = (p, n, np.full(batch, 0.5), np.full(batch, 100.0))
    thread = evaluate_native(*thin_args, **kw, dtype=np.dtype(np.float32))
    warp = evaluate_native(*thin_args, **kw, dtype=np.dtype(np.float32), emulate_warp=True)
    assert thread["redone_float64"].any()
    for key in thread:
        np.testing.assert_array_equal(warp[key], thread[key], err_msg=key)


@pytest.mark.parametrize(("m", "cone", "dtype"), [(3, "exact", np.float32), (4, 8, np.float64)])
def test_warp_scratch_size_matches_the_kernel_layout(m, cone, dtype):
    import ctypes

    from patchtree_jax.grasp import native

    defines = (*native._defines(m, cone, np.dtype(dtype)), "-DPT_WARP=1")
    lib = native._host_library(defines)
    lib.epa_warp_scratch_bytes.restype = ctypes.c_longlong
    assert lib.epa_warp_scratch_bytes() == native._warp_scratch_bytes(m, cone, np.dtype(dtype))


@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="x86-64 instruction sets")
def test_host_isa_flags_follow_cpuinfo():
    """AVX2 only where the CPU lists it (a shared cache must never hand a machine a library it cannot
    run: the options are part of the cache key); popcnt always."""
    with_avx2 = "processor\t: 0\nflags\t\t: fpu sse2 popcnt avx avx2 bmi2\n"
    without = "processor\t: 0\nflags\t\t: fpu sse2 popcnt avx\n"
    assert native._host_isa_flags(with_avx2) == ["-mpopcnt", "-mavx2"]
    assert native._host_isa_flags(without) == ["-mpopcnt"]
    assert native._host_isa_flags("") == ["-mpopcnt"]


def test_resident_blocks_follow_the_occupancy_rules():
    """Registers (65,536 a multiprocessor, in units of 8 a thread, at most 2,048 threads) and static
    shared memory (228 KiB a multiprocessor on Hopper, 1 KiB reserved a block) cap the blocks of a
    persistent launch, as CUDA's occupancy calculator counts them."""
    import types

    fn = lambda regs, shared: types.SimpleNamespace(num_regs=regs, shared_size_bytes=shared)  # noqa: E731
    assert native._resident_blocks(fn(128, 0), 128) == 4
    assert native._resident_blocks(fn(125, 0), 128) == 4  # 125 registers are allocated as 128
    assert native._resident_blocks(fn(64, 3760), 128) == 8
    assert native._resident_blocks(fn(32, 0), 128) == 16  # 2,048 threads at most
    assert native._resident_blocks(fn(64, 60_000), 128) == 3  # 233,472 // 61,024
    assert native._resident_blocks(fn(255, 0), 1024) == 1  # never 0


def test_gpu_arrays_are_recognised_by_the_cuda_array_interface():
    """backend="cuda" reads in place what exposes the CUDA array interface (CuPy, PyTorch, a JAX array
    on one GPU); host arrays, a JAX array on the CPU (which has the attribute, and raises) and lists are
    copied over."""
    import jax.numpy as jnp

    from patchtree_jax.grasp.quality import _on_gpu

    class OnGpu:
        __cuda_array_interface__ = {"shape": (1,), "typestr": "<f4", "data": (0, False), "version": 3}

    assert _on_gpu(OnGpu())
    assert not _on_gpu(np.ones(3)) and not _on_gpu(jnp.ones(3)) and not _on_gpu([1.0, 2.0])


@requires_cxx
@pytest.mark.parametrize("backend", ["c", "jax"])
def test_float32_brackets_hold_the_float64_value_with_rounding_counted(backend):
    """A float32 bracket holds the value: against Qhull in float64 for 8-edge cones, and against the
    float64 build at tol 1e-9 for exact cones with four contacts.  Before the rounding was counted, both
    parts failed for both backends (on bench_quality's draw, BENCHMARKS.md: the fused kernel's lower
    bound lay above the value on 45 % of three-finger 8-edge grasps, by up to 22 eps scale, unmeasured
    planes missing their vertices by up to atol / 2; and on 115 of 5,810 four-finger exact-cone ones)."""
    rng = np.random.default_rng(31)
    p, n = T.ellipsoid_grasps(rng, 600, 3, spread=True)
    ref = np.array([T.reference_quality(p[i], n[i], 0.5, T.RHO, 8) for i in range(len(p))])
    info = grasp_quality(p, n, mu=0.5, rho=T.RHO, cone=8, return_info=True, backend=backend)
    sure = info.force_closure & (ref > 0)
    assert sure.sum() > 300
    assert np.all(info.lower[sure] <= ref[sure]) and np.all(info.upper[sure] >= ref[sure])
    p, n = T.ellipsoid_grasps(rng, 1500, 4)
    b = len(p)
    ref = evaluate_native(
        p, n, np.full(b, 0.5), np.full(b, T.RHO), cone="exact", tol=1e-9, max_iter=56, sign_only=False,
        backend="c", dtype=np.dtype(np.float64),
    )  # fmt: skip
    info = grasp_quality(p, n, mu=0.5, rho=T.RHO, return_info=True, backend=backend)
    sure = info.force_closure & ref["force_closure"] & ref["converged"]
    assert sure.sum() > 500
    assert np.all(info.lower[sure] <= ref["upper"][sure]) and np.all(info.upper[sure] >= ref["lower"][sure])


@requires_cxx
def test_float32_polytope_stopped_on_a_capacity_keeps_an_earlier_certificate():
    """Five-finger exact-cone grasps whose float32 polytope outgrows the largest tier (rounding breaks
    such large polytopes: the final one certifies far less than the loop's bound) keep the most an
    earlier polytope certified: a lower bound within 2 % below the value (the float64 build at 4x the
    capacities and tol 1e-9), where the final polytope's own certificate fell to 0.4 % of it on some
    (median 93 %).  They are flagged overflow, not redone in float64 at the same capacities, and the
    overflow redo closes their brackets."""
    rng = np.random.default_rng(32)
    p, n = T.ellipsoid_grasps(rng, 2000, 5)
    b = len(p)
    mu, rho = np.full(b, 0.5), np.full(b, T.RHO)
    kw = dict(cone="exact", tol=1e-4, max_iter=56, sign_only=False)
    out = evaluate_native(p, n, mu, rho, **kw, backend="c", dtype=np.dtype(np.float32))
    call = native._Call("exact", 1e-9, 56, False, "c", "thread", capacity_scale=4)
    lo64, up64, ints64 = native._run((p, n, mu, rho), call, np.dtype(np.float64), None)
    stuck = out["overflow"] & ~out["converged"] & out["force_closure"] & ((ints64[:, 0] & 2) != 0)
    assert stuck.sum() > 50
    assert not out["redone_float64"][stuck].any()
    assert np.all(out["lower"][stuck] <= up64[stuck])
    assert np.all(out["lower"][stuck] >= 0.98 * lo64[stuck])
    assert np.all(out["upper"][stuck] >= lo64[stuck])
    redone = native.redo_overflowed(out, p, n, mu, rho, **kw)
    assert redone[stuck].all() and out["converged"][stuck].mean() > 0.95


@requires_cxx
def test_verdict_only_pass_redoes_no_more_grasps_in_float64_than_the_full_pass():
    """The verdict-only pass (``sign_only``, as ``force_closure`` runs it) stops a grasp once its verdict is
    certified, its bracket left open: that is no rounding failure, so it sends no more grasps to float64
    than the full pass does (a rule that took the open bracket for one redid nearly every force-closure
    grasp).  Its verdicts are those of the full pass."""
    rng = np.random.default_rng(33)
    p, n = T.ellipsoid_grasps(rng, 3000, 3)
    b = len(p)
    kw = dict(cone="exact", tol=1e-4, max_iter=56, backend="c", dtype=np.dtype(np.float32))
    args = (p, n, np.full(b, 0.5), np.full(b, T.RHO))
    verdict = evaluate_native(*args, **kw, sign_only=True)
    full = evaluate_native(*args, **kw, sign_only=False)
    assert verdict["force_closure"].sum() > 500
    assert verdict["redone_float64"].sum() <= full["redone_float64"].sum() + 2
    sure = full["converged"] & ~full["redone_float64"] & ~verdict["redone_float64"]
    np.testing.assert_array_equal(verdict["force_closure"][sure], full["force_closure"][sure])


def test_the_host_build_lives_under_the_package_cache_and_a_load_renews_it(monkeypatch, tmp_path):
    """The C++ build goes to ``$PATCHTREE_CACHE/native``; loading it again renews its file time (so the
    size limit keeps builds in use), and ``prune_package_caches`` removes the least recent files of the
    package's folders first, as the command line does before every command."""
    from patchtree_jax._cache import prune_package_caches
    from patchtree_jax.grasp import native

    monkeypatch.setenv("PATCHTREE_CACHE", str(tmp_path))
    native._host_library.cache_clear()
    try:
        p, n = _grasps(11, 20, 3)
        grasp_quality(p, n, backend="c", cone=8)
        (lib,) = (tmp_path / "native").glob("epa-*.so")
        os.utime(lib, (1e9, 1e9))  # as if built in 2001
        native._host_library.cache_clear()
        grasp_quality(p, n, backend="c", cone=8)  # loads the same build
        assert lib.stat().st_mtime > 1.7e9
    finally:
        native._host_library.cache_clear()
    size = lib.stat().st_size
    old_build = tmp_path / "native" / "epa-old.so"
    old_build.write_bytes(b"x" * size)
    os.utime(old_build, (1.5e9, 1.5e9))
    (tmp_path / "coacd").mkdir()
    shapes = [tmp_path / "coacd" / f"{i}.npz" for i in range(3)]
    for age, path in enumerate(shapes):
        path.write_bytes(b"y" * size)
        os.utime(path, (1.6e9 - age, 1.6e9 - age))
    assert prune_package_caches(None) == 0
    # A limit of 1.5 builds: native keeps its newest file only, coacd its newest one.
    assert prune_package_caches(int(1.5 * size) + 1) == 3 * size
    assert lib.exists() and not old_build.exists()
    assert [path.exists() for path in shapes] == [True, False, False]
