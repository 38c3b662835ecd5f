"""Build the second, independent fake ``libzmotion.so`` (``alt_zmotion.c``) with the system C
compiler. A test double only: plain C, no simulator behind it; its behaviour variants are chosen
with ``ALT_*`` environment variables (see the head of ``alt_zmotion.c``)."""

from __future__ import annotations

from pathlib import Path

from fake_zmotion.support import compile_shared, compiler

#: Every environment variable that chooses a behaviour of the fake (the head of alt_zmotion.c),
#: and ZMOTION_LIB: a test starts with none of them set (:func:`clear_variants`).
ALT_KEYS = ("ALT_MAX", "ALT_TABLE_FMT", "ALT_MSG_CHUNK", "ALT_MSG_EMPTY", "ALT_MSG_PRE", "ALT_MSG_CRLF",
            "ALT_MSG_NONUL", "ALT_STATE_ZERO", "ALT_STATE", "ALT_OPEN_ERR", "ALT_DOWN_ERR", "ALT_EXEC_ERR",
            "ALT_NOANSWER", "ALT_TABLE_BAD", "ALT_BANNER_BAD", "ALT_REFUSE", "ALT_NODESC", "ALT_ZPJ",
            "ALT_DIRECT", "ALT_ASSIGN", "ALT_DPOS", "ALT_RESUME", "ALT_BASDIR", "ALT_SETTIMEOUT", "ALT_QUERY",
            "ALT_RELEASED", "ALT_MSG_STALE", "ALT_MSG_NOPROG", "ALT_BLOCK", "ALT_BLOCK_S", "ALT_LOG",
            "ALT_CTOR", "ALT_CRASH", "ALT_EXIT", "ALT_NOISE", "ALT_ERRLINE", "ZMOTION_LIB")


def clear_variants(monkeypatch) -> None:
    """Unset every :data:`ALT_KEYS` variable for one test."""
    for k in ALT_KEYS:
        monkeypatch.delenv(k, raising=False)


def generated_trot(dest: Path, name: str = "trot.bas") -> Path:
    """``zmc-gait generate --trajectory quintic -o dest/name`` (the bundle of three files)."""
    from cli_entry import run_entry

    out = Path(dest) / name
    r = run_entry("generate", "--trajectory", "quintic", "-o", out)
    if r.returncode != 0:
        raise RuntimeError(f"generate failed: {r.stderr}")
    return out

__all__ = ["ALT_KEYS", "SOURCE", "build", "clear_variants", "compile_shared", "compiler", "generated_trot"]

SOURCE = Path(__file__).with_name("alt_zmotion.c")


def build(dest: Path, name: str = "libzmotion.so", defines: tuple[str, ...] = ()) -> Path:
    """Compile ``alt_zmotion.c`` into ``dest/name`` (``cc -shared -fPIC``); returns the path."""
    out = compile_shared(SOURCE, Path(dest) / name, defines)
    if out is None:
        raise RuntimeError("no C compiler")
    return out
