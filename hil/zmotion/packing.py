"""The program as the vendor library must be handed it: a short folder, a short name.

The real library (both public Linux builds and the Windows DLL) takes a file name of at most
25 bytes ending ``.bas`` or ``.plc`` (else error 20013 "File name too long." / 20011 "file
error."), and aborts on a folder path of about 1 KiB. So every download and every offline pack
copies the program, byte for byte, into a fresh temporary folder with a short path, under
:func:`controller_name`: the name the controller will show.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Iterator

from codegen.errors import ParameterError

from .binding import MAX_NAME_BYTES

#: Longest folder the program is staged in, bytes (the library aborts at about 1 KiB).
MAX_FOLDER_BYTES = 200
#: The ending the staged file gets (the library also takes ``.plc``; ours are Basic programs).
ENDING = ".bas"


def controller_name(path: str | os.PathLike[str]) -> str:
    """The file name the controller will show for ``path``: its stem in ASCII letters, digits,
    ``_`` and ``-`` (anything else becomes ``_``), cut so that name + ``.bas`` is at most 25
    bytes; ``program.bas`` when nothing is left. ``quadruped-trot-quintic.bas`` (26 bytes) →
    ``quadruped-trot-quinti.bas``."""
    stem = Path(path).name
    if stem.lower().endswith((".bas", ".plc")):
        stem = stem[:-4]
    stem = re.sub(r"[^A-Za-z0-9_-]", "_", stem)[:MAX_NAME_BYTES - len(ENDING)].strip("_") or "program"
    return stem + ENDING


def _short_root() -> str:
    """A temporary folder short enough to stage in: the system's, else ``/tmp`` (POSIX)."""
    root = tempfile.gettempdir()
    if len(os.fsencode(root)) + 16 <= MAX_FOLDER_BYTES:
        return root
    if not sys.platform.startswith("win") and os.path.isdir("/tmp") and os.access("/tmp", os.W_OK):
        return "/tmp"
    raise ParameterError(f"the temporary folder {root[:60]}... is {len(os.fsencode(root))} bytes long; Zmotion's "
                         f"library aborts on long folders: set TMPDIR (Windows: TEMP) to a folder of at most "
                         f"{MAX_FOLDER_BYTES - 16} bytes")


@contextlib.contextmanager
def staged(data: bytes, name: str) -> Iterator[Path]:
    """A fresh short temporary folder holding ``data`` as ``name``; the path of that file.
    The folder and the file are removed on the way out."""
    from codegen.fileio import atomic_write

    folder = tempfile.mkdtemp(prefix="zg", dir=_short_root())
    try:
        target = Path(folder) / name
        atomic_write(target, data)
        yield target
    finally:
        shutil.rmtree(folder, ignore_errors=True)


#: The test program packed at load to see how the library splits paths (any valid Basic line).
PROBE_TEXT = b"PRINT \"zmc-gait probe\"\r\n"
PROBE_NAME = "probe.bas"
