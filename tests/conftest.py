"""Shared fixtures: paths to bundled assets and to the real meshes in ../shared/meshes."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from patchtree_jax._gl import choose_offscreen_gl

os.environ.setdefault("JAX_PLATFORMS", "cpu")


# OSMesa first where its library is installed (CI installs libosmesa6), else EGL, else none.
choose_offscreen_gl(prefer=("osmesa", "egl"))
# Compiled kernels are shared between the test process and the CLI subprocesses it starts.
os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".pytest_cache" / "jax")
)
# Every program, however quick to compile: the kernels' small programs (result packing, lane gathers,
# dtype conversions) take 0.1 to 0.3 s each on a CPU, and subprocesses and the other worker reuse them.
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")

from patchtree_jax.grasp.native import compiler_available  # noqa: E402  (after JAX_PLATFORMS is set)

#: Skips a test of the fused C++ kernel (``backend="c"``) where no C++ compiler is on PATH.
requires_cxx = pytest.mark.skipif(not compiler_available(), reason="no C++ compiler on PATH")


def pytest_xdist_auto_num_workers(config) -> int:
    """``-n auto`` (pyproject's addopts): one worker a core, at most 4 (each worker compiles and holds
    its own kernels; the suite's time is mostly single-threaded compilation)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    return max(1, min(4, cores))


REPO = Path(__file__).resolve().parents[1]
ASSETS = REPO / "assets"
SHARED_MESHES = REPO.parent / "shared" / "meshes"


def shared_mesh_paths() -> list[Path]:
    """The real meshes of ../shared/meshes (empty when the folder is absent)."""
    if not SHARED_MESHES.is_dir():
        return []
    return sorted(p for p in SHARED_MESHES.iterdir() if p.suffix.lower() in {".obj", ".stl", ".ply", ".off"})


@pytest.fixture
def shared_meshes() -> list[Path]:
    paths = shared_mesh_paths()
    if not paths:
        pytest.skip("../shared/meshes is absent (real-mesh tests run only beside the shared folder)")
    return paths


@pytest.fixture
def assets_dir() -> Path:
    return ASSETS
