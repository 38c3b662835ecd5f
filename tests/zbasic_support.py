"""Helpers of the ZBasic language tests: run a program and read its console, catch its located error,
read the vendor's manual (where the folder is), load one of our tests/tools/ scripts."""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path
from types import ModuleType

import pytest

from hil.controller import SimulatedController
from hil.zbasic import BasicError, compile_source

ROOT = Path(__file__).resolve().parent.parent
MANUAL_TXT = ROOT.parent / "shared" / "vendor" / "zmotion" / "docs" / "ZBASIC-programming-manual-v2.7.txt"


def run(src: str, seconds: float = 1.0, **kw) -> list[str]:
    """The console lines of ``src`` run for ``seconds`` on a default simulated controller."""
    c = SimulatedController(**kw)
    c.load(src, "prog.bas")
    c.run(seconds)
    return c.console


def error_of(src: str, filename: str = "bad.bas") -> BasicError:
    """The BasicError compiling ``src`` raises (the test fails when it compiles)."""
    with pytest.raises(BasicError) as ei:
        compile_source(src, filename)
    return ei.value


def manual_text() -> str:
    """The manual's text extraction; skipped only outside CI when the vendor folder is absent (in CI a
    missing folder fails)."""
    if not MANUAL_TXT.is_file():
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"vendor manual missing in CI: {MANUAL_TXT}")
        pytest.skip("vendor manual not present (../shared/vendor/zmotion/docs)")
    return MANUAL_TXT.read_text(encoding="utf-8")


def tool(name: str) -> ModuleType:
    """The script ``tests/tools/<name>.py`` as a module."""
    spec = importlib.util.spec_from_file_location(f"tool_{name}", ROOT / "tests" / "tools" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod


def runtime_error_of(src: str, filename: str = "t.bas", seconds: float = 0.1) -> BasicError:
    """The located BasicError running ``src`` raises (the test fails when it runs through)."""
    c = SimulatedController()
    c.load(src, filename)
    with pytest.raises(BasicError) as ei:
        c.run(seconds)
    return ei.value


def run_files(d: Path, files: dict[str, str], seconds: float = 0.1) -> list[str]:
    """The console of a program of several files written into ``d`` (the first auto-runs), read as
    ``hil sim a.bas b.bas`` reads them."""
    from hil.project import load_into, load_project

    for name, text in files.items():
        (d / name).write_text(text, encoding="utf-8")
    c = SimulatedController()
    load_into(c, load_project([d / name for name in files]))
    c.run(seconds)
    return c.console
