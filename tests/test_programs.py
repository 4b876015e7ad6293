"""Traced programs kept between runs (``_programs``): the same results as ``jax.jit``, reused by a later
process, and never a stale or broken file taken for a program."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
import pytest

from patchtree_jax import _programs
from patchtree_jax.grasp import grasp_quality

# A child process: grasp_quality with its programs kept under sys.argv[1] (the public switch, as the
# command line sets it); prints the results as JSON.
_CHILD = """
import json, sys
import numpy as np
import patchtree_jax as pt
from patchtree_jax.grasp import grasp_quality
assert pt.enable_cache(sys.argv[1]) == sys.argv[1]
p, n = (np.asarray(a) for a in json.loads(sys.argv[2]))
fc, q = grasp_quality(p, n, mu=0.5, rho=0.04, cone="exact")
print(json.dumps({"fc": np.asarray(fc).tolist(), "q": np.asarray(q, np.float32).view(np.uint32).tolist()}))
"""


def _grasps(batch: int = 40) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    axes = np.array([0.05, 0.04, 0.03])
    d = rng.normal(size=(batch, 3, 3))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    p = d * axes
    n = p / axes**2
    return p, n / np.linalg.norm(n, axis=-1, keepdims=True)


def _run_child(folder: Path, p: np.ndarray, n: np.ndarray) -> dict:
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    args = [sys.executable, "-c", _CHILD, str(folder), json.dumps([p.tolist(), n.tolist()])]
    done = subprocess.run(args, capture_output=True, text=True, env=env, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_kept_programs_give_jit_results_and_are_reused(tmp_path):
    """Two fresh processes keep their quality kernels in one folder (``enable_cache``): the first stores
    them, the second loads every one (no file is added or rewritten, each one's time renewed), and both
    give the bits of plain ``jax.jit`` in this process (where no folder is set)."""
    p, n = _grasps()
    first = _run_child(tmp_path, p, n)
    folder = tmp_path / "programs"
    # A rewrite replaces the file (a new inode, _write_atomically); a load only renews its time.
    files = {f.name: (f.stat().st_ino, f.read_bytes()) for f in folder.iterdir()}
    assert files and all(name.endswith(".jaxexport") for name in files)
    times = {f.name: f.stat().st_mtime_ns for f in folder.iterdir()}
    second = _run_child(tmp_path, p, n)
    assert {f.name: (f.stat().st_ino, f.read_bytes()) for f in folder.iterdir()} == files
    assert all(f.stat().st_mtime_ns > times[f.name] for f in folder.iterdir())  # every one was loaded
    assert _programs.folder() is None
    fc, q = grasp_quality(p, n, mu=0.5, rho=0.04, cone="exact")
    plain = np.asarray(q, np.float32).view(np.uint32).tolist()
    assert first["q"] == plain and second["q"] == plain
    assert first["fc"] == second["fc"] == np.asarray(fc).tolist()
    assert 0 < sum(first["fc"]) < len(first["fc"])  # both verdicts occur


class _Pair(NamedTuple):
    a: jnp.ndarray
    b: jnp.ndarray


def _affine(pair: _Pair, scale):
    return _Pair(pair.a * scale + pair.b, pair.b - pair.a)


@pytest.fixture
def program_folder(tmp_path):
    _programs.set_folder(tmp_path)
    yield tmp_path
    _programs.set_folder(None)


def test_broken_or_foreign_files_are_traced_again(program_folder):
    """A truncated file under a program's key, or another program's file put there, is not run: the
    function is traced again and the file replaced by one that loads."""
    pair = _Pair(jnp.arange(4.0), jnp.ones(4))
    want = _Pair(np.arange(4.0) * 3 + 1, 1 - np.arange(4.0))
    out = _programs.stored_jit(_affine, name="test.affine", namedtuples=(_Pair,))(pair, 3.0)
    np.testing.assert_array_equal(out.a, want.a)
    (path,) = program_folder.iterdir()
    good = path.read_bytes()
    path.write_bytes(good[: len(good) // 2])
    out = _programs.stored_jit(_affine, name="test.affine", namedtuples=(_Pair,))(pair, 3.0)
    np.testing.assert_array_equal(out.b, want.b)
    assert path.read_bytes() == good
    # Another function's program under this key (as a name reused for other code would leave it).
    other = _programs.stored_jit(lambda x: x + 1, name="test.other")
    other(jnp.arange(4.0))
    (other_path,) = set(program_folder.iterdir()) - {path}
    path.write_bytes(other_path.read_bytes())
    out = _programs.stored_jit(_affine, name="test.affine", namedtuples=(_Pair,))(pair, 3.0)
    np.testing.assert_array_equal(out.a, want.a)
    np.testing.assert_array_equal(out.b, want.b)


def test_keys_follow_names_shapes_and_the_package(program_folder, monkeypatch):
    """Another name, another shape, or another package digest (an edit or a JAX upgrade) is another
    program; without a folder nothing is written."""
    f = _programs.stored_jit(lambda x: 2 * x, name="test.double")
    f(jnp.ones(3))
    f(jnp.ones(3))
    assert len(list(program_folder.iterdir())) == 1
    f(jnp.ones(5))
    _programs.stored_jit(lambda x: 2 * x, name="test.double.other")(jnp.ones(3))
    assert len(list(program_folder.iterdir())) == 3
    monkeypatch.setattr(_programs, "package_digest", lambda: "edited")
    _programs.stored_jit(lambda x: 2 * x, name="test.double")(jnp.ones(3))
    assert len(list(program_folder.iterdir())) == 4
    _programs.set_folder(None)
    np.testing.assert_array_equal(_programs.stored_jit(lambda x: 2 * x, name="test.none")(jnp.ones(2)), 2.0)
    assert len(list(program_folder.iterdir())) == 4


def test_content_digest_is_by_value():
    digest = _programs.content_digest
    a = {"x": np.arange(3.0), "y": (1, "s")}
    assert digest(a) == digest({"y": (1, "s"), "x": np.arange(3.0)})
    assert digest(a) != digest({"x": np.arange(3.0) + 1e-12, "y": (1, "s")})
    assert digest(np.arange(3.0)) != digest(np.arange(3.0, dtype=np.float32))


def test_what_a_stored_program_would_not_take_runs_as_jit(program_folder):
    """Inside ``jit``/``vmap``/``grad`` and under ``disable_jit`` a stored function is ``jax.jit``: it
    gives jit's results and stores nothing (a stored one-device program takes concrete arrays only)."""
    import jax

    calls = []

    def cube(x):
        calls.append(1)
        return x**3

    f = _programs.stored_jit(cube, name="test.cube")
    x = jnp.arange(1.0, 4.0)
    np.testing.assert_allclose(jax.jit(lambda v: f(v) + 1)(x), x**3 + 1)
    np.testing.assert_allclose(jax.vmap(f)(x), x**3)
    np.testing.assert_allclose(jax.grad(lambda v: f(v).sum())(x), 3 * x**2)
    assert not list(program_folder.iterdir())
    with jax.disable_jit():
        before = len(calls)
        np.testing.assert_allclose(f(x), x**3)
        assert len(calls) == before + 1  # the Python body ran
    assert not list(program_folder.iterdir())


def test_trace_settings_are_part_of_the_key_and_files_are_readable(program_folder):
    """A matmul precision set differently is another program (it is baked in when traced), and the
    files are created with the umask's permissions, not private to their owner (a shared cache)."""
    import os

    import jax

    f = _programs.stored_jit(lambda a, b: a @ b, name="test.matmul")
    a = jnp.ones((4, 4))
    f(a, a)
    with jax.default_matmul_precision("highest"):
        f(a, a)
    files = list(program_folder.iterdir())
    assert len(files) == 2
    umask = os.umask(0)
    os.umask(umask)
    assert {p.stat().st_mode & 0o777 for p in files} == {0o666 & ~umask}


def test_a_loaded_program_counts_as_recently_used(program_folder):
    """Loading a stored program renews its file's time, so the cache's size limit (``prune_cache``, least
    recent first) keeps the programs still in use."""
    f = _programs.stored_jit(lambda x: 3 * x, name="test.triple")
    f(jnp.ones(3))
    (path,) = program_folder.iterdir()
    os.utime(path, (1e9, 1e9))  # written in 2001
    g = _programs.stored_jit(lambda x: 3 * x, name="test.triple")  # a new object: loads the file
    np.testing.assert_array_equal(g(jnp.ones(3)), 3.0)
    assert path.stat().st_mtime > 1.7e9


def test_the_cache_is_pruned_least_recent_first_down_to_three_quarters(tmp_path, monkeypatch):
    from patchtree_jax._jax_config import cache_limit_bytes, enable_persistent_cache, prune_cache
    from patchtree_jax.errors import ParameterError

    (tmp_path / "programs").mkdir()
    files = [tmp_path / f"entry{i}-cache" for i in range(6)] + [
        tmp_path / "programs" / f"p{i}" for i in range(4)
    ]
    for age, path in enumerate(files):  # 10 files of 100 kB, files[0] the newest
        path.write_bytes(b"x" * 100_000)
        os.utime(path, (2e9 - 1000 * age, 2e9 - 1000 * age))
    assert prune_cache(tmp_path, 1_000_000) == 0 and prune_cache(tmp_path, None) == 0  # at the limit
    assert prune_cache(tmp_path, 800_000) == 400_000  # down to 600 kB: the four oldest go
    assert [p.exists() for p in files] == [True] * 6 + [False] * 4
    monkeypatch.setenv("PATCHTREE_JAX_CACHE_MAX_MB", "0.3")  # 314,573 bytes: keep 235,929
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    monkeypatch.setattr("jax.config.update", lambda *a: None)  # leave this process's JAX as it is
    try:
        assert enable_persistent_cache(folder=tmp_path) == str(tmp_path)
    finally:
        _programs.set_folder(None)
    assert [p.exists() for p in files] == [True] * 2 + [False] * 8
    for value, want in [("", 1024 * 2**20), ("off", None), ("0", None), ("2.5", int(2.5 * 2**20))]:
        monkeypatch.setenv("PATCHTREE_JAX_CACHE_MAX_MB", value)
        assert cache_limit_bytes() == want
    for bad in ["lots", "-1", "nan", "inf"]:
        monkeypatch.setenv("PATCHTREE_JAX_CACHE_MAX_MB", bad)
        with pytest.raises(ParameterError, match="PATCHTREE_JAX_CACHE_MAX_MB"):
            cache_limit_bytes()


def test_cli_refuses_a_bad_cache_limit_in_one_line(tmp_path):
    env = {**os.environ, "PATCHTREE_JAX_CACHE_MAX_MB": "lots", "PATCHTREE_JAX_CACHE": str(tmp_path)}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    done = subprocess.run(
        [sys.executable, "-m", "patchtree_jax.cli", "inspect", "pebble"], capture_output=True, text=True,
        env=env, timeout=300,
    )  # fmt: skip
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.strip().splitlines() == [
        "patchtree inspect: error: PATCHTREE_JAX_CACHE_MAX_MB='lots': not a number of megabytes"
    ]


def test_cli_prunes_the_package_caches_before_the_command(tmp_path):
    """Every command first keeps the C++ builds' and decompositions' folders under the size limit (here a
    command that then fails on its input: the pruning comes before it)."""
    cache = tmp_path / "cache"
    (cache / "native").mkdir(parents=True)
    old, new = cache / "native" / "epa-old.so", cache / "native" / "epa-new.so"
    for path, when in ((old, 1.5e9), (new, 1.6e9)):
        path.write_bytes(b"x" * 1000)
        os.utime(path, (when, when))
    env = {**os.environ, "PATCHTREE_CACHE": str(cache), "PATCHTREE_JAX_CACHE": str(tmp_path / "jax")}
    env["PATCHTREE_JAX_CACHE_MAX_MB"] = "0.0015"  # 1,572 bytes: keep 1,179
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    done = subprocess.run(
        [sys.executable, "-m", "patchtree_jax.cli", "inspect", str(tmp_path / "absent.ply")],
        capture_output=True, text=True, env=env, timeout=300,
    )  # fmt: skip
    assert done.returncode != 0 and "absent.ply" in done.stderr
    assert new.exists() and not old.exists()
