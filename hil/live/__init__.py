"""The live view: watch a replay in the browser while it runs (``--live [HOST:]PORT``).

* :mod:`.feed` -- the bounded, thread-safe store the run pushes samples into;
* :mod:`.tracker` -- the planned position at any tick, the live ``table_tracking`` check, feet;
* :mod:`.page` -- the Bokeh document of one browser session;
* :mod:`.server` -- the Bokeh server on its own thread, and the CSV/PNG export of a window;
* :mod:`.session` -- one live view of one run, and the simulator's paced runner.

Needs the optional extra ``live`` (Bokeh): :func:`require` says what to install.
"""

from __future__ import annotations

from codegen.errors import ParameterError

__all__ = ["require"]

INSTALL_HINT = 'pip install -e ".[live]" (Bokeh)'


def require() -> None:
    """Raise :class:`ParameterError` (one line, what to install) when Bokeh is missing."""
    try:
        import bokeh  # noqa: F401
    except ImportError:
        raise ParameterError(f"--live needs the optional live view: {INSTALL_HINT}") from None
