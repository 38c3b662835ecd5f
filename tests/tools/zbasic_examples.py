"""Extract the runnable examples of the vendor's ZBasic programming manual (V2.7) as test material.

The manual's examples of operators and functions are console lines with the printed answer on the
next line (``>>print 1+2`` / ``3``) or one line with the answer after it (``print atan2(1,0)
The result is 1.5708``).  The text extraction squashes and breaks them (``>>pri`` / ``nt10*(`` /
``1+2)`` / ``30``); this script joins the broken lines, puts blanks back around word operators,
and keeps an example when it is *runnable*: every name in it is an operator, math or string
function or constant of the manual's table (``hil/zbasic/manual_names.tsv``) -- an example that
reads controller state (``print DPOS(0)``, ``print TIME``) has no answer independent of that state.

Writes ``tests/data/zbasic_manual_examples.json``: ``{"examples": [{"page", "program", "expect"}],
"skipped": [{"page", "text", "why"}]}`` -- the program is one short line of Basic, the expected
text is what the manual prints.

    python tests/tools/zbasic_examples.py [MANUAL.txt]
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]  # the repository (this file is tests/tools/NAME.py)
sys.path.insert(0, str(ROOT))

from hil.zbasic import manual  # noqa: E402

DEFAULT_MANUAL = ROOT.parent / "shared" / "vendor" / "zmotion" / "docs" / "ZBASIC-programming-manual-v2.7.txt"
OUT = ROOT / "tests" / "data" / "zbasic_manual_examples.json"

#: kinds of names whose value does not depend on controller state
PURE_KINDS = frozenset({"operator", "math function", "string function", "constant"})
_WORD_OPS = ("MOD", "AND", "OR", "XOR", "EQV", "NOT")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\$?")
_ANSWER = re.compile(r"^-?(\d+\.?\d*|\.\d+)$|^[A-Za-z]$")


def _squashed_lines(page: str) -> list[str]:
    return [s for s in (re.sub(r"\s", "", ln) for ln in page.split("\n")) if s]


def _balanced(s: str) -> bool:
    return s.count("(") == s.count(")") and not s.endswith((",", "+", "-", "*", "/", "("))


def _spaced(expr: str) -> str:
    """Blanks back around word operators squashed between operands (``10MOD(1+2)``, ``1eqv1``)."""
    out = expr
    for w in _WORD_OPS:
        out = re.sub(rf"(?i)(?<=[\d)]){w}(?=[\d($(])", f" {w} ", out)
        out = re.sub(rf"(?i)^{w}(?=[\d($(])", f"{w} ", out)
    return out


def _console_examples(lines: list[str]) -> list[tuple[str, str]]:
    """``(command, answer)`` of the ``>>print ...`` examples of one page."""
    found = []
    for i, ln in enumerate(lines):
        if not ln.startswith(">>"):
            continue
        cmd, j = ln[2:], i + 1
        while j < len(lines) and ("print".startswith(cmd.lower()) or not _balanced(cmd)):
            cmd += lines[j]
            j += 1
        if j < len(lines) and cmd.lower().startswith("print"):
            answer = lines[j] + (lines[j + 1] if lines[j] == "-" and j + 1 < len(lines) else "")
            found.append((cmd[5:], answer))
    return found


_PHRASE = "\n?".join("theresultis")
_RESULT = re.compile(rf"(?is)(?:for)?example\d?[:：](.{{1,80}}?)[:：\-.\"'‘]*{_PHRASE}\n?(-?\d+(?:\.\n?\d+)?)")


def _result_examples(lines: list[str]) -> list[tuple[str, str]]:
    """``(expression, answer)`` of the "For example: EXPR The result is N" examples of one page (the
    phrase and the answer may be broken over lines; the expression may start with ``print``)."""
    found = []
    for m in _RESULT.finditer("\n".join(lines)):
        expr = m.group(1).replace("\n", "").strip("\"'‘’,")
        if expr.lower().startswith("print"):
            expr = expr[5:]
        found.append((expr.strip("\"'‘’,"), m.group(2).replace("\n", "")))
    return found


_ASSIGN_PRINT = re.compile(r"(?i)^([a-z]\w*)=(.+?)print\1$")


def _program(expr: str) -> str:
    """One example as a program: ``a=SQR(4)Printa`` is ``a = SQR(4)`` then ``PRINT a``; else ``PRINT expr``."""
    m = _ASSIGN_PRINT.match(expr)
    if m:
        return f"DIM {m.group(1)}\n{m.group(1)} = {m.group(2)}\nPRINT {m.group(1)}\n"
    return f"PRINT {expr}\n"


def _why_not_runnable(expr: str, answer: str) -> str | None:
    table = manual.load_table()
    if not _ANSWER.match(answer):
        return f"the printed answer {answer!r} is not one value"
    m = _ASSIGN_PRINT.match(expr)
    if m:  # a = EXPR / PRINT a: the variable is the example's own
        expr = m.group(2)
    for name in _NAME.findall(re.sub(r"\$[0-9A-Fa-f]+", "", expr)):
        kind = table.get(name.upper(), (0, ""))[1]
        if not kind:
            return f"{name} is not a name of the manual (a variable, or text the extraction joined)"
        if name.upper() not in _WORD_OPS and kind not in PURE_KINDS:
            return f"{name} is a {kind}: its value depends on the controller's state"
    return None


def extract(text: str) -> dict[str, list[dict[str, object]]]:
    """The runnable examples and the skipped ones, in page order."""
    examples: list[dict[str, object]] = []
    skipped: list[dict[str, object]] = []
    for page, body in enumerate(text.split("\f"), start=1):
        lines = _squashed_lines(body)
        for expr, answer in _console_examples(lines) + _result_examples(lines):
            expr = _spaced(expr.rstrip(";"))
            m = re.match(r"(-?\d+(?:\.\d+)?)[‘'\"]", answer)  # an answer followed by a comment
            answer = m.group(1) if m else answer
            why = _why_not_runnable(expr, answer)
            if why:
                skipped.append({"page": page, "text": f"print {expr} -> {answer}", "why": why})
            else:
                examples.append({"page": page, "program": _program(expr), "expect": answer})
    return {"examples": examples, "skipped": skipped}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("manual", nargs="?", type=Path, default=DEFAULT_MANUAL, help="the manual's text extraction")
    a = ap.parse_args(argv)
    data = extract(a.manual.read_text(encoding="utf-8"))
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(data, ensure_ascii=False, indent=1) + "\n", encoding="utf-8")
    print(f"wrote {OUT.relative_to(ROOT)}: {len(data['examples'])} runnable examples, {len(data['skipped'])} skipped")
    return 0


if __name__ == "__main__":
    sys.exit(main())
