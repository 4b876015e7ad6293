"""The package's own on-disk caches besides JAX's (``_jax_config``), and the size limit of them all.

``PATCHTREE_CACHE`` names the folder (default ``~/.cache/patchtree-jax``): the C++ builds of the quality
kernel go to its ``native`` subfolder (``grasp.native``), the CoACD decompositions of non-convex objects
to ``coacd`` (``sim.collision_shape``). JAX's compiled and traced programs go to ``PATCHTREE_JAX_CACHE``
(default ``~/.cache/patchtree-jax/jax``). Every kernel edit makes new builds and every package edit new
programs, and nothing reads the old ones again, so each of these folders is kept under
``PATCHTREE_JAX_CACHE_MAX_MB`` (default 1024; ``0`` or ``off``: no limit) by ``prune_cache``.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

DEFAULT_CACHE_MAX_MB = 1024.0


def cache_root() -> Path:
    """``PATCHTREE_CACHE``, else ``~/.cache/patchtree-jax`` (not created here)."""
    setting = os.environ.get("PATCHTREE_CACHE", "")
    return Path(setting) if setting else Path.home() / ".cache" / "patchtree-jax"


def prune_package_caches(max_bytes: int | None) -> int:
    """``prune_cache`` on each of the package's own cache folders (``native``, ``coacd``) that exists;
    returns the bytes gone. Errors of the file system (another process pruning, a read-only folder)
    leave a folder as it is."""
    removed = 0
    for name in ("native", "coacd"):
        folder = cache_root() / name
        if folder.is_dir():
            try:
                removed += prune_cache(folder, max_bytes)
            except OSError:
                pass
    return removed


def cache_limit_bytes() -> int | None:
    """The cache folder's size limit in bytes from ``PATCHTREE_JAX_CACHE_MAX_MB`` (default 1024 MB), or
    None for no limit (``0``, ``off``, ``none``); an unreadable value is refused."""
    from patchtree_jax.errors import ParameterError

    setting = os.environ.get("PATCHTREE_JAX_CACHE_MAX_MB", "").strip()
    if setting.lower() in {"off", "none", "0"}:
        return None
    try:
        megabytes = float(setting) if setting else DEFAULT_CACHE_MAX_MB
    except ValueError:
        raise ParameterError(f"PATCHTREE_JAX_CACHE_MAX_MB={setting!r}: not a number of megabytes") from None
    if not megabytes >= 0 or megabytes == float("inf"):
        raise ParameterError(f"PATCHTREE_JAX_CACHE_MAX_MB={setting!r}: not a size (a number >= 0)")
    return None if megabytes == 0 else int(megabytes * 2**20)


def prune_cache(folder: str | os.PathLike, max_bytes: int | None, keep_fraction: float = 0.75) -> int:
    """When the files under ``folder`` (recursively) take more than ``max_bytes``, delete the least
    recently modified first (a stored program's time is renewed each time it is loaded; a compiled one's
    is when JAX wrote it) until they take at most ``keep_fraction * max_bytes``. Returns the bytes
    gone (0 when under the limit, or ``max_bytes`` None); a file that vanished meanwhile (another process
    pruning) counts as gone."""
    if max_bytes is None:
        return 0
    entries = []
    for path in Path(folder).rglob("*"):
        try:
            st = path.stat()
        except OSError:
            continue
        if stat.S_ISREG(st.st_mode):
            entries.append((st.st_mtime, st.st_size, path))
    total = sum(size for _, size, _ in entries)
    if total <= max_bytes:
        return 0
    target = keep_fraction * max_bytes
    removed = 0
    for _, size, path in sorted(entries, key=lambda e: (e[0], str(e[2]))):
        if total - removed <= target:
            break
        try:
            path.unlink()
        except FileNotFoundError:
            pass
        removed += size
    return removed
