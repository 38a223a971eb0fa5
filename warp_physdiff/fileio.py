"""Output files: checked before any work (:func:`check_writable_file`) and written atomically
(:func:`atomic_path`: a file appears complete under its name or not at all)."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Iterator

__all__ = ["atomic_path", "check_writable_file", "check_writable_folder"]


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary file path beside ``path``; move it onto ``path`` when the block succeeds.

    The temporary file gets the usual permissions (``0666`` less the umask, not ``mkstemp``'s
    ``0600``) and ``suffix`` (default: ``path``'s own, so writers that choose a format by the file
    ending see the right one). When the block raises, the temporary file is removed and ``path``
    is left as it was. The parent folder is created if needed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix if suffix is None else suffix)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def check_writable_file(path: str | os.PathLike, suffixes: tuple[str, ...], name: str) -> Path:
    """``path`` as a Path after checking, before any work, that a file of one of ``suffixes`` can
    be written there (its missing folders created); ``name`` (the argument, e.g. '--out') is
    named in the ``ValueError``. Nothing is left behind: the nearest existing folder is probed
    with a temporary file (removed at once), which also catches what permission bits do not
    tell (a read-only or virtual file system, or running as root)."""
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise ValueError(f"{name}: expected a file name ending in {' or '.join(suffixes)}, got {str(p)!r}")
    if p.is_dir():
        raise ValueError(f"{name}: {str(p)!r} is a directory; expected a file name")
    if p.exists():
        if not os.access(p, os.W_OK):
            raise ValueError(f"{name}: {str(p)!r} exists and is not writable")
        return p
    _check_creatable(p, name)
    return p


def check_writable_folder(path: str | os.PathLike, name: str) -> Path:
    """``path`` as a Path after checking, before any work, that it is a folder files can be
    written into, or can be created as one; ``name`` is named in the ``ValueError``. Nothing is
    left behind (the probe of :func:`check_writable_file`)."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"{name}: {str(p)!r} exists and is not a folder")
    _check_creatable(p / "probe", name, shown=p)
    return p


def _check_creatable(p: Path, name: str, shown: Path | None = None) -> None:
    """Raise ValueError unless a new file ``p`` can be made: its nearest existing folder accepts
    a temporary file (missing folders below it are made by the writer)."""
    shown = p if shown is None else shown
    anc = p.parent
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    if not anc.is_dir():
        raise ValueError(f"{name}: cannot create {str(shown)!r}: {str(anc)!r} is not a directory")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise ValueError(f"{name}: cannot write {str(shown)!r}: directory {str(anc)!r} is not writable")
    try:
        with tempfile.TemporaryFile(dir=anc):
            pass
    except OSError as exc:
        raise ValueError(f"{name}: cannot write {str(shown)!r}: directory {str(anc)!r} does not take new files "
                         f"({exc.strerror})") from None
