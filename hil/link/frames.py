"""ZGL/1 framing: one ASCII line per frame, a CRC-16 per line, escaping of control bytes.

A frame on the wire is ``BODY*CCCC\\n`` where ``CCCC`` is the CRC-16/CCITT-FALSE
(``binascii.crc_hqx(BODY, 0xFFFF)``) of ``BODY`` in four upper-case hex digits.
``BODY`` never contains a raw CR, LF or other control byte except TAB (they are
escaped as ``\\m`` for CRLF, ``\\r``, ``\\n``, ``\\xHH``; a backslash is ``\\\\``), so a receiver finds frame
boundaries by splitting on LF (or CR) and resynchronises after any garbage.
See docs/protocol.md for the frame types.
"""

from __future__ import annotations

import binascii
import re
from dataclasses import dataclass

#: Protocol name and version, sent in the reply to ``P`` (ping/hello).
PROTOCOL = "ZGL1"

TERMINATORS = (0x0A, 0x0D)
_TERM_RE = re.compile(rb"[\r\n]")


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) of ``data`` via the stdlib."""
    return binascii.crc_hqx(data, 0xFFFF)


_ESC_RE = re.compile(rb"\r\n|[\x00-\x1f\x7f\\]")


def _esc(m: re.Match[bytes]) -> bytes:
    if len(m.group(0)) == 2:
        return b"\\m"  # CRLF, the Windows line end, in two characters
    b = m.group(0)[0]
    if b == 0x5C:
        return b"\\\\"
    if b == 0x0A:
        return b"\\n"
    if b == 0x0D:
        return b"\\r"
    if b == 0x09:
        return b"\t"  # TAB is harmless on the wire
    return b"\\x%02X" % b


def escape(data: bytes) -> bytes:
    """Escape control bytes and backslash so ``data`` can travel inside one frame."""
    return _ESC_RE.sub(_esc, data)


_UNESC_RE = re.compile(rb"\\(\\|n|r|m|x[0-9A-Fa-f]{2})")


def _unesc(m: re.Match[bytes]) -> bytes:
    s = m.group(1)
    if s == b"\\":
        return b"\\"
    if s == b"n":
        return b"\n"
    if s == b"r":
        return b"\r"
    if s == b"m":
        return b"\r\n"
    return bytes([int(s[1:], 16)])


def unescape(data: bytes) -> bytes:
    """Inverse of :func:`escape`. Raises ValueError on a dangling backslash."""
    out = _UNESC_RE.sub(_unesc, data)
    # a backslash that is not part of a valid escape means a damaged frame
    if b"\\" in _UNESC_RE.sub(b"", data):
        raise ValueError("bad escape")
    return out


def encode_frame(body: bytes) -> bytes:
    """Wrap an (already escaped) body into a wire frame ``BODY*CCCC\\n``."""
    return body + b"*%04X\n" % crc16(body)


def decode_frame(line: bytes) -> bytes | None:
    """Return the body of one received line if its CRC is right, else None.

    ``line`` excludes the terminator.
    """
    if len(line) < 6 or line[-5] != 0x2A:  # '*'
        return None
    body, crc = line[:-5], line[-4:]
    try:
        value = int(crc, 16)
    except ValueError:
        return None
    if crc != crc.upper() or value != crc16(body):
        return None
    return body


class LineSplitter:
    """Accumulates received bytes and yields complete lines (terminator removed).

    CR and LF both end a line; empty lines are skipped. A line longer than
    ``max_line`` bytes is discarded (and reported as one bad line) so garbage
    without terminators cannot grow the buffer without bound.
    """

    def __init__(self, max_line: int = 4096) -> None:
        self.buf = bytearray()
        self.max_line = max_line
        self.overflows = 0

    def feed(self, data: bytes) -> list[bytes]:
        """Add ``data``; return the complete lines it finished."""
        self.buf.extend(data)
        parts = _TERM_RE.split(bytes(self.buf))
        buf = self.buf = bytearray(parts[-1])
        out = [p for p in parts[:-1] if p]
        if len(buf) > self.max_line:
            self.overflows += 1
            out.append(bytes(buf[: self.max_line]))
            buf.clear()
        return out


@dataclass(frozen=True)
class Frame:
    """A decoded frame: its type letter and the rest of the body (still escaped)."""

    kind: str
    rest: bytes

    @staticmethod
    def parse(body: bytes) -> "Frame":
        return Frame(chr(body[0]) if body else "", body[1:])


def hexint(b: bytes) -> int:
    """Parse a hex field strictly (upper-case or lower-case digits only)."""
    if not b or len(b) > 16 or not all(c in b"0123456789abcdefABCDEF" for c in b):
        raise ValueError(f"bad hex field {b!r}")
    return int(b, 16)
