"""The expensive figures of the docs (MuJoCo walks, a few seconds each) are what the code gives now.

When the physics changes on purpose, `python docs/figures.py` writes the new figures, the new
tracker example and the images; commit them with the change.
"""

from __future__ import annotations

import pytest

from test_docs import ROOT, assert_figure_current, figures

EXPENSIVE = sorted(n for n in figures.used() if n in figures.FIGURES and not figures.FIGURES[n].cheap)


@pytest.mark.parametrize("name", EXPENSIVE)
def test_an_expensive_figure_in_the_docs_is_what_the_code_gives_now(name):
    assert_figure_current(name)


def test_the_tracker_example_is_the_walk_of_todays_program(tmp_path):
    figures.make_track_example(tmp_path)
    for name in ("track-example.csv", "track-example.truth.json"):
        assert (tmp_path / name).read_bytes() == (ROOT / "docs" / name).read_bytes(), (
            f"docs/{name} is not what docs/track_example.py makes now; run `python docs/figures.py`")

