"""Atomic file output: write to a temporary file beside the target, then rename."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .errors import OutputError


def _cannot_write(path: Path, exc: OSError) -> OutputError:
    reason = exc.strerror or str(exc)
    if isinstance(exc, IsADirectoryError) or path.is_dir():
        reason = "it is a directory (give a file name)"
    return OutputError(path, reason)


def _stage(path: Path, data: str | bytes) -> str:
    """Write ``data`` to a new temporary file beside ``path``; return its name."""
    if path.is_dir():
        raise OutputError(path, "it is a directory (give a file name)")
    raw = data.encode("utf-8") if isinstance(data, str) else data
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise _cannot_write(path, exc) from None
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)  # mkstemp makes 0600; give the usual permissions
        with os.fdopen(fd, "wb") as fh:
            fh.write(raw)
    except BaseException as exc:
        _unlink(tmp)
        if isinstance(exc, OSError):
            raise _cannot_write(path, exc) from None
        raise
    return tmp


def _unlink(name: str | Path) -> None:
    try:
        os.unlink(name)
    except FileNotFoundError:
        pass


def atomic_write(path: Path, data: str | bytes) -> None:
    """Write ``data`` to ``path`` so that a failure never leaves a partial file.

    Missing parent directories are created.  Text is written as UTF-8 exactly
    as given (no newline translation).  Failures raise :class:`OutputError`
    naming ``path`` (not the temporary file) and the reason.
    """
    atomic_write_many({Path(path): data})


def atomic_write_many(files: dict[Path, str | bytes]) -> None:
    """Write several files, each atomically; all content is computed before the first write.

    Every file is first written in full to a temporary file beside its target;
    only when all of them are written are they renamed into place.  If a rename
    still fails, the files already renamed by this call are removed again, so
    the set is all or nothing.
    """
    staged: list[tuple[Path, str]] = []
    done: list[Path] = []
    try:
        for p, data in files.items():
            p = Path(p)
            staged.append((p, _stage(p, data)))
        for p, tmp in staged:
            try:
                os.replace(tmp, p)
            except OSError as exc:
                raise _cannot_write(p, exc) from None
            done.append(p)
    except BaseException:
        for p, tmp in staged:
            _unlink(tmp)
        for p in done:
            _unlink(p)
        raise
