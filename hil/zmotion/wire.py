"""The framing between zmc-gait and the library's child process (:mod:`hil.zmotion.session`,
:mod:`hil.zmotion.worker`): each message is a 4-byte big-endian length, then that many bytes
of UTF-8 JSON (an object). Ours alone; both ends are zmc-gait's code.
"""

from __future__ import annotations

import json
import os
import select
import struct
import time
from typing import Any, BinaryIO

#: Largest message either side accepts, bytes (a reply text is at most 2 KiB; a list of calls
#: a few hundred bytes): a larger length is a broken or hostile peer, not a message.
MAX_FRAME_BYTES = 1 << 20


class FrameError(Exception):
    """The other end closed the pipe, or sent something that is not a frame."""


def write_frame(out: BinaryIO, obj: dict[str, Any]) -> None:
    """Send ``obj`` as one frame (flushed)."""
    data = json.dumps(obj, separators=(",", ":"), ensure_ascii=True).encode("ascii")
    out.write(struct.pack(">I", len(data)) + data)
    out.flush()


def _read_exact(inp: BinaryIO, n: int) -> bytes:
    buf = bytearray()
    while len(buf) < n:
        chunk = inp.read(n - len(buf))
        if not chunk:
            raise FrameError("end of pipe" if not buf else "pipe closed inside a frame")
        buf += chunk
    return bytes(buf)


def _length(head: bytes) -> int:
    (n,) = struct.unpack(">I", head)
    if n > MAX_FRAME_BYTES:
        raise FrameError(f"a frame of {n} bytes (at most {MAX_FRAME_BYTES})")
    return n


def _decode(data: bytes) -> dict[str, Any]:
    try:
        obj = json.loads(data.decode("ascii"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise FrameError(f"not a frame: {exc}") from None
    if not isinstance(obj, dict):
        raise FrameError("not a frame: not an object")
    return obj


def read_frame(inp: BinaryIO) -> dict[str, Any]:
    """The next frame's object; :class:`FrameError` at the end of the pipe or on garbage."""
    return _decode(_read_exact(inp, _length(_read_exact(inp, 4))))


def take_frame(buf: bytearray) -> dict[str, Any] | None:
    """The first whole frame in ``buf`` (removed from it), or None while it is incomplete;
    :class:`FrameError` on garbage."""
    if len(buf) < 4:
        return None
    n = _length(bytes(buf[:4]))
    if len(buf) < 4 + n:
        return None
    data = bytes(buf[4:4 + n])
    del buf[:4 + n]
    return _decode(data)


class FrameReader:
    """Frames from a pipe's descriptor, read in large chunks (one ``read`` for a whole small
    frame). :meth:`next` waits forever, or until a ``deadline`` with ``select`` (POSIX pipes)."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self.buf = bytearray()

    def next(self, deadline: float | None = None) -> dict[str, Any] | None:
        """The next frame's object; None at the end of the pipe; :class:`TimeoutError` when
        ``deadline`` (``time.monotonic()`` seconds) passes first; :class:`FrameError` on garbage."""
        while True:
            got = take_frame(self.buf)
            if got is not None:
                return got
            if deadline is not None:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError
                if not select.select([self.fd], [], [], left)[0]:
                    continue
            chunk = os.read(self.fd, 65536)
            if not chunk:
                return None
            self.buf += chunk
