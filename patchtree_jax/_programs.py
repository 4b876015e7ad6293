"""Traced programs kept on disk between runs (``jax.export``), beside JAX's compilation cache.

JAX's persistent compilation cache (``_jax_config``) spares a warm ``patchtree`` run the XLA
compilation, but not the Python tracing and MLIR lowering that come before it: JAX needs the lowered
module to compute the cache key. A warm ``patchtree plan`` on the potato spent 15 of its 42 s there
(151 programs: the quality kernels' buckets and tiers, the batched IK, the compaction gathers;
BENCHMARKS.md, twenty-ninth session). ``stored_jit`` keeps each traced program as a serialized
``jax.export.Exported`` under ``programs/`` next to the compilation cache; a later run deserializes it
(milliseconds) and jits its ``call``, which the compilation cache then serves.

A program is stored under a key made of its name (which must name everything the function closes
over: static settings, model constants), the avals and tree structure of its arguments, the platform,
the x64 flag, the JAX, jaxlib and NumPy versions and a digest of every file of this package, so that
an edit, an upgrade or another machine never reuses a stale program. The program run is the same in
both cases: the first run calls the ``Exported`` it has just stored, not the traced function (that
costs the first run a second lowering, of the stored module: it took 1.18x a plain cold run's time in
BENCHMARKS.md's measurement; the stored program's outputs are never weakly typed). The key also holds
the JAX settings a trace bakes in (matmul precision, promotion rules, the PRNG). Calls that a stored
one-device program would not take run as plain ``jax.jit``: inside ``jit``, ``vmap`` or ``grad``, with
sharded arrays or arrays on another backend than the default, and under ``jax.disable_jit()``.

Without a folder (``set_folder(None)``, the default for the library and the tests; ``enable_cache`` or
the command line set one) ``stored_jit`` is ``jax.jit``.
"""

from __future__ import annotations

import functools
import hashlib
import os
import tempfile
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

_FOLDER: Path | None = None
_SUFFIX = ".jaxexport"
_registered: set[type] = set()


def set_folder(folder: str | os.PathLike | None) -> None:
    """Keep traced programs in ``folder`` (created when first written); ``None``: keep none."""
    global _FOLDER
    _FOLDER = None if folder is None else Path(folder)


def folder() -> Path | None:
    """The folder programs are kept in, or None."""
    return _FOLDER


@functools.lru_cache(maxsize=1)
def package_digest() -> str:
    """SHA-256 over the JAX, jaxlib and NumPy versions (NumPy computes constants a trace bakes in) and the
    relative path and bytes of every file of this package."""
    import jax
    import jaxlib

    root = Path(__file__).resolve().parent
    h = hashlib.sha256(f"jax {jax.__version__} jaxlib {jaxlib.__version__} numpy {np.__version__}".encode())
    for path in sorted(p for p in root.rglob("*") if p.is_file() and "__pycache__" not in p.parts):
        h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def content_digest(*objs) -> str:
    """SHA-256 of nested dataclasses, tuples, lists, dicts, arrays and scalars, by value (for names of
    programs that close over model constants)."""
    h = hashlib.sha256()

    def feed(x) -> None:
        if hasattr(x, "__dataclass_fields__"):
            h.update(type(x).__qualname__.encode())
            for name in x.__dataclass_fields__:
                feed(getattr(x, name))
        elif isinstance(x, dict):
            for k in sorted(x):
                feed(k)
                feed(x[k])
        elif isinstance(x, (tuple, list)):
            h.update(b"(%d" % len(x))
            for v in x:
                feed(v)
        elif isinstance(x, np.ndarray | np.generic) or type(x).__module__.startswith("jax"):
            a = np.ascontiguousarray(np.asarray(x))
            h.update(f"{a.dtype.str}{a.shape}".encode() + a.tobytes())
        else:
            h.update(repr(x).encode())

    for obj in objs:
        feed(obj)
    return h.hexdigest()


def _register(types: Sequence[type]) -> None:
    """Let ``jax.export`` serialize these NamedTuple pytree nodes (once per process)."""
    import jax

    for cls in types:
        if cls not in _registered:
            jax.export.register_namedtuple_serialization(
                cls, serialized_name=f"{cls.__module__}.{cls.__qualname__}"
            )
            _registered.add(cls)


@functools.lru_cache(maxsize=1)
def _supported() -> bool:
    """Whether this JAX has what ``StoredJit`` uses (``jax.typeof``, NamedTuple serialization)."""
    import jax

    return hasattr(jax, "typeof") and hasattr(jax.export, "register_namedtuple_serialization")


#: JAX settings a trace bakes into a program besides x64 (part of every key).
_TRACE_SETTINGS = (
    "jax_enable_x64",
    "jax_default_matmul_precision",
    "jax_numpy_rank_promotion",
    "jax_numpy_dtype_promotion",
    "jax_default_prng_impl",
    "jax_threefry_partitionable",
)


def _single_device_platform(leaves) -> str | None:
    """The default backend's platform where every array leaf is a concrete array on one device of it
    (what a stored one-device program for that backend takes), else None: tracers (a call inside
    ``jit``, ``vmap`` or ``grad``), sharded arrays, arrays on another backend."""
    import jax

    default = jax.default_backend()
    for leaf in leaves:
        if isinstance(leaf, jax.core.Tracer):
            return None
        if isinstance(leaf, jax.Array):
            devices = leaf.sharding.device_set
            if len(devices) != 1 or next(iter(devices)).platform != default:
                return None
    return default


class StoredJit:
    """``jax.jit(fun, donate_argnums=...)`` whose traced programs are kept in ``folder()`` (see the
    module's docstring); call it as the jitted function."""

    def __init__(self, fun: Callable, name: str, donate_argnums: tuple[int, ...], namedtuples):
        self.fun = fun
        self.name = name
        self.donate_argnums = donate_argnums
        self.namedtuples = tuple(namedtuples)
        self._jitted_fun: Callable | None = None
        self._loaded: dict[tuple, Callable] = {}  # by the arguments' signature

    @property
    def _jitted(self) -> Callable:
        import jax

        if self._jitted_fun is None:
            self._jitted_fun = jax.jit(self.fun, donate_argnums=self.donate_argnums)
        return self._jitted_fun

    def __call__(self, *args):
        if _FOLDER is None or not _supported():
            return self._jitted(*args)
        import jax

        leaves, tree = jax.tree.flatten(args)
        platform = _single_device_platform(leaves)
        if platform is None or jax.config.jax_disable_jit:
            return self._jitted(*args)
        signature = (
            tree,
            tuple((t.shape, t.dtype, t.weak_type) for t in map(jax.typeof, leaves)),
            platform,
            tuple(str(getattr(jax.config, name, None)) for name in _TRACE_SETTINGS),
            _FOLDER,
        )
        program = self._loaded.get(signature)
        if program is not None:
            return program(*args)
        key = hashlib.sha256(repr((self.name, signature[:4], package_digest())).encode()).hexdigest()
        path = _FOLDER / f"{key[:40]}{_SUFFIX}"
        program = self._load(path)
        if program is not None:
            try:
                out = program(*args)
            except Exception:  # stored, but it does not take these arguments: trace it again
                program = None
            else:
                self._loaded[signature] = program
                return out
        program = self._store(path, args)
        self._loaded[signature] = program
        return program(*args)

    def _load(self, path: Path) -> Callable | None:
        """The program stored at ``path``, jitted, or None (none there, or not readable as one)."""
        import jax

        _register(self.namedtuples)
        try:
            exported = jax.export.deserialize(bytearray(path.read_bytes()))
        except Exception:  # absent, truncated or foreign: traced again and replaced
            return None
        try:
            os.utime(path)  # recently used: the cache's size limit deletes the least recent first
        except OSError:
            pass  # a read-only folder
        return jax.jit(exported.call, donate_argnums=self.donate_argnums)

    def _store(self, path: Path, args) -> Callable:
        """Trace ``fun`` on ``args``, store the program at ``path`` and return it jitted (plain
        ``jax.jit`` with a warning where ``jax.export`` cannot take it)."""
        import jax

        _register(self.namedtuples)
        try:
            exported = jax.export.export(jax.jit(self.fun))(*args)
            data = exported.serialize()
        except Exception as err:
            warnings.warn(f"{self.name}: not kept between runs ({err})", RuntimeWarning, stacklevel=3)
            return self._jitted
        _write_atomically(path, data)
        return jax.jit(exported.call, donate_argnums=self.donate_argnums)


def _write_atomically(path: Path, data: bytes | bytearray) -> None:
    """Write ``data`` to ``path`` (readable by all, as files the umask allows) through a temporary file
    in the same folder, so that readers never see half a file; an unwritable folder, or an interrupt,
    leaves nothing behind."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".part")
    except OSError:
        return
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)  # mkstemp makes it private; a shared cache folder needs it read
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException as err:
        Path(tmp).unlink(missing_ok=True)
        if not isinstance(err, OSError):
            raise


def stored_jit(
    fun: Callable, *, name: str, donate_argnums: int | tuple[int, ...] = (), namedtuples: Sequence[type] = ()
) -> StoredJit:
    """``jax.jit(fun)`` whose traced programs a later run loads instead of tracing again. ``name`` must
    identify ``fun`` with everything it closes over (``content_digest`` for arrays); ``namedtuples``:
    the NamedTuple classes in its arguments and results."""
    donate = (donate_argnums,) if isinstance(donate_argnums, int) else tuple(donate_argnums)
    return StoredJit(fun, name, donate, namedtuples)
