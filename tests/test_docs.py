"""The documentation against the code: its figures are what the code prints now, its links stay
inside the repository and resolve, it names no internal issue numbers, and the README's two
commands are the ones CI runs."""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("docs_figures", ROOT / "docs" / "figures.py")
figures = sys.modules.setdefault("docs_figures", importlib.util.module_from_spec(_spec))
_spec.loader.exec_module(figures)  # type: ignore[union-attr]

PAGES = figures.pages()
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def _bodies(page: Path) -> dict[str, str]:
    return {m["name"]: m["body"] for m in figures.MARKER.finditer(page.read_text(encoding="utf-8"))}


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


CHEAP = sorted(n for n, pages in figures.used().items() if n in figures.FIGURES and figures.FIGURES[n].cheap)


def assert_figure_current(name: str) -> None:
    """Every page that marks figure ``name`` holds what its producer makes now."""
    expected = figures.FIGURES[name].make()
    for page in figures.used()[name]:
        assert _bodies(page)[name] == expected, (
            f"{page.relative_to(ROOT)}: figure {name!r} is stale; run `python docs/figures.py` and commit the pages")


@pytest.mark.parametrize("name", CHEAP)
def test_a_cheap_figure_in_the_docs_is_what_the_code_prints_now(name):
    assert_figure_current(name)


def test_every_marked_figure_has_a_producer_and_every_producer_is_used():
    used = figures.used()
    assert set(used) <= set(figures.FIGURES), set(used) - set(figures.FIGURES)
    assert set(figures.FIGURES) <= set(used), set(figures.FIGURES) - set(used)


def test_fill_replaces_only_the_body_between_the_markers():
    text = "a\n<!-- figure: x -->\nold\n<!-- /figure -->\nb <!-- figure: y -->\nkeep\n<!-- /figure -->\n"
    out = figures.fill(text, {"x": "new\n"})
    assert out == "a\n<!-- figure: x -->\nnew\n<!-- /figure -->\nb <!-- figure: y -->\nkeep\n<!-- /figure -->\n"
    assert figures.fill(out, {"x": "new\n"}) == out


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_links_stay_inside_the_repository_and_resolve(page):
    text = page.read_text(encoding="utf-8")
    for doc in ("../shared/spec", "../shared/seed"):  # the project's own documents replace these
        assert doc not in text, f"{page.name} refers to {doc}, which a clone does not have"
    for target in LINK.findall(text):
        assert not re.match(r"[a-z][a-z0-9+.-]*:", target), f"{page.name}: link out of the repository: {target}"
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        assert dest.is_relative_to(ROOT), f"{page.name}: {target} leaves the repository"
        assert dest.exists(), f"{page.name}: {target} does not exist"
        if anchor and dest.suffix == ".md":
            slugs = {_slug(h) for h in re.findall(r"^#+ (.+)$", dest.read_text(encoding="utf-8"), re.M)}
            assert anchor in slugs, f"{page.name}: no heading #{anchor} in {dest.name}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_user_docs_name_no_internal_issue_numbers(page):
    hits = re.findall(r"(?i)\bissues? \d+|\(issue[ :]", page.read_text(encoding="utf-8"))
    assert not hits, f"{page.name}: {hits}"


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Install and run", 1)[1]
    block = section.split("```sh\n", 1)[1].split("```", 1)[0]
    return [ln.strip() for ln in block.splitlines() if ln.strip()]


def test_the_readme_commands_are_exactly_what_ci_runs():
    commands = _readme_commands()
    assert commands == ['python3 -m venv .venv && .venv/bin/pip install -e ".[test]" && .venv/bin/zmc-gait run out/',
                        ".venv/bin/python -m pytest"]
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    for c in commands:
        assert c in [ln.strip() for ln in ci], f".ci/run does not run the README's command {c!r}"


def test_the_readme_stays_a_first_ten_minutes_page():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 100
    assert "![" in text  # the tour has a figure


def _documented_commands() -> list[tuple[str, list[str]]]:
    """(page, argv) of every `zmc-gait ...` line in a sh block of the README and docs pages."""
    import shlex

    out = []
    for page in PAGES:
        for block in re.findall(r"```sh\n(.*?)```", page.read_text(encoding="utf-8"), re.S):
            for ln in block.replace("\\\n", " ").splitlines():
                ln = ln.split(" #", 1)[0].strip().rstrip("&").strip()
                if ln.startswith("zmc-gait "):
                    out.append((page.name, shlex.split(ln)[1:]))
    return out


@pytest.mark.parametrize("page, argv", _documented_commands(), ids=lambda v: v if isinstance(v, str) else " ".join(v))
def test_a_documented_command_names_a_real_command_and_real_options(page, argv):
    import click

    import cli

    cmd: click.Command = cli.main
    words = list(argv)
    while isinstance(cmd, click.Group) and words and not words[0].startswith("-"):
        name = words.pop(0)
        assert name in cmd.commands, f"{page}: no command {name!r} in `zmc-gait {' '.join(argv)}`"
        cmd = cmd.commands[name]
    known = {o for p in cmd.params for o in (*p.opts, *p.secondary_opts)} | {"--help", "-h"}
    for w in words:
        if w.startswith("-") and w != "-":
            assert w.split("=", 1)[0] in known, f"{page}: `{w}` is not an option of {cmd.name}"
