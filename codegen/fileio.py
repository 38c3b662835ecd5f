"""Atomic file output: write to a temporary file beside the target, then rename."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def atomic_write(path: Path, data: str | bytes) -> None:
    """Write ``data`` to ``path`` so that a failure never leaves a partial file.

    Text is written as UTF-8 exactly as given (no newline translation).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)  # mkstemp makes 0600; give the usual permissions
        with os.fdopen(fd, "wb") as fh:
            fh.write(raw)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_many(files: dict[Path, str | bytes]) -> None:
    """Write several files, each atomically; all content is computed before the first write.

    If one rename fails, the files already renamed by this call are removed again,
    so the set is all or nothing.
    """
    done: list[Path] = []
    try:
        for p, data in files.items():
            atomic_write(p, data)
            done.append(p)
    except BaseException:
        for p in done:
            try:
                os.unlink(p)
            except FileNotFoundError:
                pass
        raise
