"""The one exception type of the ZBasic front end and the simulated controller."""

from __future__ import annotations


class BasicError(Exception):
    """A located error in a ZBasic program (parse, semantic or run-time).

    Attributes:
        filename: name given to the parser (``"<program>"`` by default).
        line: 1-based line number.
        col: 1-based column number.
        message: human-readable description without the location.

    ``str(err)`` is ``f"{filename}:{line}:{col}: {message}"``.
    """

    def __init__(self, filename: str, line: int, col: int, message: str) -> None:
        self.filename = filename
        self.line = int(line)
        self.col = int(col)
        self.message = message
        super().__init__(f"{filename}:{self.line}:{self.col}: {message}")

    def __str__(self) -> str:
        return f"{self.filename}:{self.line}:{self.col}: {self.message}"

    def __reduce__(self):  # keep the exception picklable
        return (BasicError, (self.filename, self.line, self.col, self.message))
