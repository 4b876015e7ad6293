"""JAX settings the command line applies: a persistent compilation cache, and the traced programs.

The kernels (hull-based quality, batched IK, MJX rollouts) take seconds to tens of seconds to
compile on a CPU; every ``patchtree`` run would pay that again. The cache keeps compiled programs on
disk between runs, keyed by JAX on the program and the backend, so it is always safe to reuse.
``PATCHTREE_JAX_CACHE`` names the folder (default ``~/.cache/patchtree-jax/jax``); ``off`` disables it.
A cache already configured through JAX's own ``JAX_COMPILATION_CACHE_DIR`` is left alone. The
traced programs (``_programs``, which spare a warm run the tracing) go to its ``programs`` subfolder.

Every package edit or upgrade changes the programs' keys, so old entries are never read again. The
folder is therefore kept under ``PATCHTREE_JAX_CACHE_MAX_MB`` (default 1024; ``0`` or ``off``: no
limit): when it holds more, the files least recently written or loaded are deleted until it holds three
quarters of that (``prune_cache``). One full ``patchtree report`` leaves about 10 MB.
"""

from __future__ import annotations

import os
from pathlib import Path

from patchtree_jax._cache import DEFAULT_CACHE_MAX_MB, cache_limit_bytes, prune_cache

__all__ = [
    "DEFAULT_CACHE_MAX_MB",
    "cache_limit_bytes",
    "enable_cache",
    "enable_persistent_cache",
    "prune_cache",
]


def enable_persistent_cache(
    min_compile_seconds: float = 0.0, folder: str | os.PathLike | None = None
) -> str | None:
    """Point JAX's persistent compilation cache at the project's folder, and keep the traced programs in
    its ``programs`` subfolder (``_programs``); returns the folder or None.

    ``folder``: where (default ``PATCHTREE_JAX_CACHE``, else ``~/.cache/patchtree-jax/jax``; without
    ``folder``, ``PATCHTREE_JAX_CACHE=off`` or JAX's own ``JAX_COMPILATION_CACHE_DIR`` leave everything as
    it is). Every program is kept (``min_compile_seconds`` 0; JAX's default keeps only those that took
    over a second): a plan compiles dozens of small ones (the compaction gathers, dtype conversions,
    result packing; a quarter second each on a CPU), and with them cached a warm ``patchtree plan`` ran
    1.6 to 1.75x faster on a 2-core CPU (BENCHMARKS.md, twenty-seventh session), for 30 to 40 % more
    disk."""
    if folder is None:
        setting = os.environ.get("PATCHTREE_JAX_CACHE", "")
        if setting.lower() in {"off", "0", "none"} or os.environ.get("JAX_COMPILATION_CACHE_DIR"):
            return None
        folder = Path(setting) if setting else Path.home() / ".cache" / "patchtree-jax" / "jax"
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None  # a read-only home: run without the cache
    import jax

    try:
        prune_cache(folder, cache_limit_bytes())
    except OSError:
        pass  # a folder another process is pruning, or a read-only one: run as it is
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", min_compile_seconds)
    from patchtree_jax import _programs

    _programs.set_folder(folder / "programs")
    return str(folder)


def enable_cache(folder: str | os.PathLike | None = None) -> str | None:
    """Keep compiled and traced programs on disk between runs, as the ``patchtree`` command does, so that
    a script's next run skips most of the JIT compilation and tracing. ``folder``: where (default
    ``PATCHTREE_JAX_CACHE``, else ``~/.cache/patchtree-jax/jax``; with no ``folder``,
    ``PATCHTREE_JAX_CACHE=off`` or a ``JAX_COMPILATION_CACHE_DIR`` of your own leave JAX as it is).
    Call it before the first computation. Returns the folder in use, or None."""
    return enable_persistent_cache(0.0, folder)
