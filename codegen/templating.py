"""The one Jinja environment for every template under ``templates/``.

Templates hold layout only: callers compute every value and pass plain data.
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import jinja2


@lru_cache(maxsize=1)
def environment() -> jinja2.Environment:
    """Jinja environment: StrictUndefined, trim_blocks, lstrip_blocks, keep_trailing_newline.
    (jinja2 is imported here, on the first render: ``hil sim`` imports this module through the robot
    file reader but renders nothing, and jinja2 is a good part of its start-up.)"""
    import jinja2

    return jinja2.Environment(
        loader=jinja2.PackageLoader("templates", "."),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        autoescape=False,
    )


def render(template: str, **values: object) -> str:
    """Render ``templates/<template>`` with plain values."""
    return environment().get_template(template).render(**values)


def fmt_number(value: float | int | bool) -> str:
    """Stable number formatting for generated text: integers bare, floats by ``repr``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    f = float(value)
    if f.is_integer() and abs(f) < 1e15:
        return f"{f:.1f}"
    return repr(f)
