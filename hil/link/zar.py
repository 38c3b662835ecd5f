"""Unpack the ZAR program archive that Zmotion's PC library sends on a download.

Layout as observed from the real packer (``ZMC_MakeOneFileZpj`` + ``ZMC_MakeZarAndRamRun2`` /
``ZMC_MakeZarAndDown2`` of the 192k Linux build; evidence and open questions in
docs/zmotion-ethernet.md, "The ZAR archive"). All integers little-endian:

====== ======= ===============================================================
offset size    field
====== ======= ===============================================================
0x00   4       tag ``ZAR\\0``
0x04   u32     archive size, bytes (the whole archive)
0x08   u16     0 (meaning unknown)
0x0A   u16     1 (meaning unknown)
0x20   4+4     project tag ``ZPJ\\0`` and version ``1.0\\0``
0x2C   u32     number of files in the project
0x60   ...     the files, each: name (26 bytes, NUL padded), type u16 (1 = Basic),
               size u32 (text + NUL, rounded up to 4), checksum u32
               (:func:`text_checksum` of the text), then ``size`` bytes of text
====== ======= ===============================================================

The packer strips comments and leading blanks but keeps every line (so line numbers match the
source file) and ends lines with LF. On the wire every byte is masked as ``(2 - b) mod 256``;
:func:`unmask` undoes it (the map is its own inverse).

Only archives of one file were ever made by the real packer here (``ZMC_MakeOneFileZpj`` is the
one packer the Linux builds export that works): several files are parsed by the same rule, an
inference, and are flagged by :attr:`Zar.inferred`.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

__all__ = ["MAX_FILES", "MAX_ZAR_BYTES", "Zar", "ZarError", "ZarFile", "decode_wire", "parse_zar", "text_checksum",
           "unmask"]

#: The wire mask: ``wire = (MASK_KEY - plain) mod 256``.
MASK_KEY = 2
_UNMASK = bytes((MASK_KEY - b) & 0xFF for b in range(256))
#: Largest archive accepted, bytes (the project's 4 MiB program limit plus headers).
MAX_ZAR_BYTES = (4 << 20) + 64 * 1024
#: Most files one archive may hold (as hil.project.MAX_PROJECT_FILES).
MAX_FILES = 64

_ZAR_TAG, _ZPJ_TAG = b"ZAR\x00", b"ZPJ\x00"
_ZPJ_AT, _COUNT_AT, _FILES_AT = 0x20, 0x2C, 0x60
_NAME_BYTES = 26
_ENTRY = struct.Struct("<HII")  # type, size, checksum after the name
#: ``type`` of a Basic file (as ``FileType<i>=1`` in a .zpj)
BASIC_TYPE = 1


class ZarError(ValueError):
    """The bytes are not a ZAR this module can unpack (the message says what is wrong)."""


@dataclass(frozen=True)
class ZarFile:
    """One file of the archive: ``name`` (as the project calls it), ``kind`` (1 = Basic),
    ``text`` (the packed program text, without its NUL and padding) and ``checksum`` (as sent)."""

    name: str
    kind: int
    text: bytes
    checksum: int


@dataclass(frozen=True)
class Zar:
    """An unpacked archive: its ``size`` in bytes and its ``files`` in order."""

    size: int
    files: tuple[ZarFile, ...]

    @property
    def inferred(self) -> bool:
        """True when the archive has more than one file (a layout never seen from the real packer)."""
        return len(self.files) != 1


def unmask(wire: bytes) -> bytes:
    """The plain archive from the bytes on the wire (and back: the map is an involution)."""
    return bytes(wire).translate(_UNMASK)


def text_checksum(text: bytes) -> int:
    """The packer's checksum of a file's text: ``h = h * 5 + b`` over the bytes taken as
    signed chars, modulo 2**32, from h = 0 (vectorised: ``sum(b[i] * 5**(n-1-i))``; numpy's
    uint64 arithmetic wraps modulo 2**64, a multiple of 2**32)."""
    if not text:
        return 0
    signed = np.frombuffer(text, dtype=np.int8).astype(np.int64).astype(np.uint64)
    factors = np.full(len(text), 5, dtype=np.uint64)
    factors[0] = 1
    powers = np.cumprod(factors)[::-1]  # 5**(n-1), ..., 5, 1 (mod 2**64)
    return int((signed * powers).sum(dtype=np.uint64)) & 0xFFFFFFFF


def _u32(data: bytes, at: int) -> int:
    return struct.unpack_from("<I", data, at)[0]


def _file(plain: bytes, at: int, index: int) -> tuple[ZarFile, int]:
    head_end = at + _NAME_BYTES + _ENTRY.size
    if head_end > len(plain):
        raise ZarError(f"file {index}: its header runs past the end of the archive")
    raw_name = plain[at:at + _NAME_BYTES].split(b"\x00", 1)[0]
    kind, size, checksum = _ENTRY.unpack_from(plain, at + _NAME_BYTES)
    if not raw_name:
        raise ZarError(f"file {index}: empty name")
    end = head_end + size
    if end > len(plain):
        raise ZarError(f"file {index} ({raw_name!r}): {size} bytes of text run past the end of the archive")
    text = plain[head_end:end].split(b"\x00", 1)[0]
    name = raw_name.decode("gb18030", "replace")
    if text_checksum(text) != checksum:
        raise ZarError(f"file {index} ({name}): checksum 0x{text_checksum(text):08x} of its text, "
                       f"0x{checksum:08x} sent (damaged on the way)")
    return ZarFile(name, kind, text, checksum), end


def parse_zar(plain: bytes) -> Zar:
    """Unpack a plain (unmasked) archive. Raises :class:`ZarError` naming what is wrong."""
    if len(plain) > MAX_ZAR_BYTES:
        raise ZarError(f"archive of {len(plain)} bytes exceeds {MAX_ZAR_BYTES}")
    if len(plain) < _FILES_AT or plain[:4] != _ZAR_TAG:
        raise ZarError("no ZAR tag (an encrypted archive, or not a ZAR)")
    size = _u32(plain, 4)
    if size != len(plain):
        raise ZarError(f"archive says {size} bytes, {len(plain)} arrived")
    if plain[_ZPJ_AT:_ZPJ_AT + 4] != _ZPJ_TAG:
        raise ZarError("no ZPJ project tag at 0x20")
    count = _u32(plain, _COUNT_AT)
    if not 1 <= count <= MAX_FILES:
        raise ZarError(f"{count} files in the project (allowed: 1..{MAX_FILES})")
    files, at = [], _FILES_AT
    for i in range(count):
        f, at = _file(plain, at, i)
        files.append(f)
    return Zar(size, tuple(files))


def decode_wire(wire: bytes) -> Zar:
    """:func:`unmask` then :func:`parse_zar`."""
    return parse_zar(unmask(wire))
