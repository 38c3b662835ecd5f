"""Build the table of names the vendor's ZBasic programming manual (V2.7) documents.

The manual's text extraction (one page per form feed, the printed page number equal to the
page's position) puts every entry of its reference part as a heading line -- the name, often
broken over several lines -- followed by a ``Type:`` line.  This script finds those headings,
joins the broken name, and writes ``hil/zbasic/manual_names.tsv`` (name, first page, kind).
Only our table of names is written, none of the manual's text.

    python tests/tools/zbasic_names.py [MANUAL.txt]          # write the table, then the docs table
    python tests/tools/zbasic_names.py --docs                # only regenerate the docs table
    python tests/tools/zbasic_names.py --check [MANUAL.txt]  # exit 1 when either file is stale

The default manual is ``../shared/vendor/zmotion/docs/ZBASIC-programming-manual-v2.7.txt``
relative to the repository.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]  # the repository (this file is tests/tools/NAME.py)
sys.path.insert(0, str(ROOT))

from hil.zbasic import manual  # noqa: E402

DOC_PATH = ROOT / "docs" / "zbasic-subset.md"
DEFAULT_MANUAL = ROOT.parent / "shared" / "vendor" / "zmotion" / "docs" / "ZBASIC-programming-manual-v2.7.txt"

#: a heading fragment: upper-case name characters; ``#`` of ``GET #`` and the ``n`` of ``ONTIMERn``
_FRAGMENT = re.compile(r"^[A-Z_$][A-Z0-9_$#-]*n?$|^[A-Z0-9_$]+$")
#: headings the manual writes as two words, squashed by the extraction
_TWO_WORDS = {"WAITUNTIL": "WAIT UNTIL", "WAITIDLE": "WAIT IDLE", "WAITLOADED": "WAIT LOADED",
              "ONGOSUB": "ON GOSUB", "ONGOTO": "ON GOTO"}
#: the kind of an entry, from the start of its ``Type:`` text (squashed, lower case; first match wins)
_KINDS = (
    ("operator", "operator"), ("mathemati", "math function"), ("string", "string function"),
    ("axisstat", "axis status"), ("axi", "axis parameter"), ("task", "task"), ("program", "program structure"),
    ("grammar", "statement"), ("special", "motion command"), ("multi", "motion command"),
    ("singl", "motion command"), ("simult", "motion command"), ("coordinate", "motion command"),
    ("moti", "motion command"), ("constant", "constant"), ("bus", "bus (EtherCAT)"),
    ("input", "I/O"), ("pwm", "I/O"), ("channel", "I/O"), ("emulator", "simulator input"),
    ("storage", "storage"), ("communication", "communication"), ("modbus", "communication"),
    ("print", "print"), ("systempar", "system parameter"), ("systemonly", "system parameter"),
    ("thestate", "system parameter"), ("syst", "system command"), ("callback", "task"),
    ("interr", "interrupt"),
)


def _squash(line: str) -> str:
    return re.sub(r"\s", "", line)


def _is_type_line(sq: list[str], i: int) -> bool:
    """True when squashed line ``i`` starts an entry's ``Type`` field (``ty`` / ``pe:`` may be split)."""
    low = sq[i].lower()
    if low.startswith("type") and not low.startswith("type,"):
        return not (i > 0 and sq[i - 1].lower() in ("t", "ty", "typ"))
    nxt = sq[i + 1].lower() if i + 1 < len(sq) else ""
    return low in ("t", "ty", "typ") and (low + nxt).startswith("type")


def _kind(sq: list[str], i: int) -> str:
    text = "".join(sq[i:i + 3]).lower()
    text = re.sub(r"^t?y?p?e?[:：]?", "", text)
    return next((kind for word, kind in _KINDS if text.startswith(word)), "other")


def _heading(sq: list[str], i: int) -> str:
    """The name above the ``Type`` line ``i``: the fragments on the lines just before it."""
    frags: list[str] = []
    j = i - 1
    while j >= 0 and len(frags) < 5:
        if not sq[j]:
            if frags:
                break
        elif _FRAGMENT.match(sq[j]):
            frags.insert(0, sq[j])
        else:
            break
        j -= 1
    name = "".join(frags).rstrip("#").replace("-", "_")
    if name.endswith("n") and not name[:-1].endswith("_"):
        name = name[:-1] + "N"
    return _TWO_WORDS.get(name, name)


def extract(text: str) -> list[tuple[str, int, str]]:
    """``(name, first page, kind)`` of every entry of the manual's text, in page order, each name once."""
    seen: dict[str, tuple[str, int, str]] = {}
    for page, body in enumerate(text.split("\f"), start=1):
        sq = [_squash(ln) for ln in body.split("\n")]
        for i in range(len(sq)):
            if not _is_type_line(sq, i):
                continue
            name = _heading(sq, i)
            if name and not name.isdigit() and name not in seen:
                seen[name] = (name, page, _kind(sq, i))
    return list(seen.values())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("manual", nargs="?", type=Path, default=DEFAULT_MANUAL, help="the manual's text extraction")
    ap.add_argument("--docs", action="store_true", help="only regenerate the table in docs/zbasic-subset.md")
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 when a generated file is stale")
    a = ap.parse_args(argv)
    stale = []
    if not a.docs:
        table = manual.format_table(extract(a.manual.read_text(encoding="utf-8")))
        old = manual.TABLE_PATH.read_text(encoding="utf-8") if manual.TABLE_PATH.exists() else ""
        if old != table:
            stale.append(manual.TABLE_PATH)
            if not a.check:
                manual.TABLE_PATH.write_text(table, encoding="utf-8")
                manual.load_table.cache_clear()
    doc = DOC_PATH.read_text(encoding="utf-8")
    new = manual.replace_docs_table(doc)
    if new != doc:
        stale.append(DOC_PATH)
        if not a.check:
            DOC_PATH.write_text(new, encoding="utf-8")
    for p in stale:
        print(f"{'stale' if a.check else 'wrote'}: {p.relative_to(ROOT)}")
    return 1 if a.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
