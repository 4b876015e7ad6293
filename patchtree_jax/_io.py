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
    parent = _folder_of(target)
    if target.is_dir():
        raise PatchTreeError(f"{target}: is a folder; give a file name")
    if suffix is not None and target.suffix.lower() != suffix:
        raise ParameterError(f"{target}: expected a {suffix} file name")
    for source in inputs:
        if source is not None and target.exists() and Path(source).exists() and target.samefile(source):
            raise ParameterError(f"{target}: is an input of this command; give another output name")
    check_writable_folder(parent, target)


def _folder_of(target: Path) -> Path:
    """The folder ``target`` is to be written in; PatchTreeError where there is none."""
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        state = "is not a folder" if parent.exists() else "does not exist"
        raise PatchTreeError(f"{target}: output folder {parent} {state}")
    return parent


def _temporary_beside(target: Path) -> Path:
    """An empty temporary file in ``target``'s folder, named after it and with its suffix (writers such
    as matplotlib and trimesh's exporters pick the format from it)."""
    directory = _folder_of(target)
    if target.is_dir():
        raise PatchTreeError(f"{target}: is a folder; give a file name")
    try:
        fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=target.suffix, dir=directory)
    except OSError as error:
        raise PatchTreeError(f"{target}: cannot write in {directory} ({error.strerror or error})") from None
    os.close(fd)
    return Path(name)


def _move_into_place(tmp: Path, target: Path) -> None:
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the usual permissions
    try:
        os.replace(tmp, target)
    except OSError as error:
        raise PatchTreeError(f"{target}: cannot be written ({error.strerror or error})") from None


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; move it onto ``path`` only if the block succeeds.

    The temporary file keeps the target's suffix so that writers which look at it
    (matplotlib, trimesh exporters) pick the right format.
    """
    target = Path(path)
    tmp = _temporary_beside(target)
    try:
        yield tmp
        _move_into_place(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()


class StagedOutputs:
    """The files one command writes, staged beside their targets and moved onto them together when the
    command has succeeded (:func:`staged_outputs`): a failure, or a later file that cannot be written,
    leaves every target as it was, none half-written or replaced."""

    def __init__(self) -> None:
        self._staged: list[tuple[Path, Path]] = []

    def path(self, target: str | os.PathLike[str]) -> Path:
        """The temporary path to write ``target``'s content to (an empty file, with its suffix)."""
        tmp = _temporary_beside(Path(target))
        self._staged.append((tmp, Path(target)))
        return tmp

    def drop(self, tmp: Path) -> None:
        """Unstage ``tmp`` (a writer that failed part way): its target is left as it was."""
        self._staged = [(t, target) for t, target in self._staged if t != tmp]
        tmp.unlink(missing_ok=True)

    def commit(self) -> None:
        for tmp, target in self._staged:
            _move_into_place(tmp, target)

    def discard(self) -> None:
        for tmp, _ in self._staged:
            tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def staged_outputs() -> Iterator[StagedOutputs]:
    """Yield a :class:`StagedOutputs`; its files replace their targets only if the block succeeds."""
    stage = StagedOutputs()
    try:
        yield stage
        stage.commit()
    finally:
        stage.discard()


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
