"""Output files written atomically: a failure leaves nothing half-written."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from patchtree_jax.errors import ParameterError, PatchTreeError


def check_output_path(
    path: str | os.PathLike[str] | None,
    suffix: str | None = None,
    inputs: tuple[str | os.PathLike[str] | None, ...] = (),
) -> None:
    """Refuse an output path before any work: its folder must exist, it must not be a folder or one of
    the command's ``inputs`` (files it reads), and its suffix be ``suffix`` (case-insensitive) when one
    is given. ``None`` (no output asked for) passes."""
    if path is None:
        return
    target = Path(path)
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise PatchTreeError(f"{target}: output folder {parent} does not exist")
    if target.is_dir():
        raise PatchTreeError(f"{target}: is a folder; give a file name")
    if suffix is not None and target.suffix.lower() != suffix:
        raise ParameterError(f"{target}: expected a {suffix} file name")
    for source in inputs:
        if source is not None and target.exists() and Path(source).exists() and target.samefile(source):
            raise ParameterError(f"{target}: is an input of this command; give another output name")


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; move it onto ``path`` only if the block succeeds.

    The temporary file keeps the target's suffix so that writers which look at it
    (matplotlib, trimesh exporters) pick the right format.
    """
    target = Path(path)
    directory = target.parent if str(target.parent) else Path(".")
    if not directory.is_dir():
        raise PatchTreeError(f"{target}: output folder {directory} does not exist")
    if target.is_dir():
        raise PatchTreeError(f"{target}: is a folder; give a file name")
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=target.suffix, dir=directory)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the usual permissions
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()


def check_writable_folder(folder: str | os.PathLike[str], what: str | os.PathLike[str]) -> None:
    """Refuse, before any work, an output whose folder cannot be written: a file is created there and
    removed again (permission bits alone do not tell, e.g. for root on a read-only file system).
    ``what`` names the output in the message."""
    directory = Path(folder) if str(folder) else Path(".")
    try:
        with tempfile.TemporaryFile(prefix=".patchtree-probe.", dir=directory):
            pass
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise PatchTreeError(f"{what}: cannot write in {directory} ({reason})") from error
