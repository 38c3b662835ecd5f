"""The start banner (contract C1): the one line a generated program prints after its set-up and
before it waits for its start flag. :func:`banner_line` writes it (``codegen.program.render``); the hosts
that read it back (``hil sim``, ``hil upload``/``hil serial --via zmotion``) parse it here.

Kept apart from :mod:`codegen.program.render` so that the host side reads the banner without importing
the generator.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

#: Start banner (contract C1): printed once after set-up and before any motion; ``banner_line`` fills it.
BANNER_PREFIX = "zmc-gait banner v1"
#: Printed when the host's start flag has released the program (its motion starts after this line).
RELEASED_LINE = "zmc-gait: released"
#: Start of the line a program prints when it refuses to move (EtherCAT drives missing, ...), then ENDs.
REFUSED_PREFIX = "zmc-gait: refused:"

_BANNER = re.compile(re.escape(BANNER_PREFIX) + r" sha256=(?P<sha>[0-9a-fA-F]{64}|none) rows=(?P<rows>\d+) "
                     r"axes=(?P<axes>\d+) table_start=(?P<start>\d+) start_reg=(?P<reg>\d+)")


def banner_line(sha256: str | None, rows: int, axes: int, table_start: int, start_reg: int) -> str:
    """The start banner, exactly: ``zmc-gait banner v1 sha256=<hex|none> rows=R axes=N table_start=S start_reg=F``."""
    return (f"{BANNER_PREFIX} sha256={sha256 or 'none'} rows={rows} axes={axes} "
            f"table_start={table_start} start_reg={start_reg}")


def match_banner(line: str, *, exact: bool = False) -> re.Match[str] | None:
    """The banner's fields in ``line`` (groups ``sha``, ``rows``, ``axes``, ``start``, ``reg``), or None.

    By default the banner may stand anywhere in the line (a console prompt may precede it) and
    its hex may be in either case. ``exact``: the line is the banner and nothing else (a final
    newline allowed), its hex in lower case, as :func:`banner_line` writes it.
    """
    m = _BANNER.search(line)
    if m is None or not exact:
        return m
    if m.start() or line[m.end():] not in ("", "\n") or m["sha"] != m["sha"].lower():
        return None
    return m


@dataclass(frozen=True)
class Banner:
    """The fields of a start banner line (contract C1)."""

    sha256: str | None
    rows: int
    axes: int
    table_start: int
    start_reg: int
    line: str

    @classmethod
    def parse(cls, line: str) -> "Banner | None":
        """The banner in ``line`` (anywhere in it, see :func:`match_banner`), or None if it holds none."""
        m = match_banner(line)
        if m is None:
            return None
        sha = m.group("sha").lower()
        return cls(None if sha == "none" else sha, int(m.group("rows")), int(m.group("axes")),
                   int(m.group("start")), int(m.group("reg")), m.group(0))
