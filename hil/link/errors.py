"""Errors of the serial link. Each message is one line that says what happened.

Exit codes (used by the CLI through :class:`codegen.errors.ZmcGaitError`):
2 for bad input or an unusable link (unknown or busy port, no reply / wrong
baud, a program that does not parse), 1 for a transfer or verification that
ran and failed (retries exhausted, controller refused, controller reset,
Modbus read-back mismatch).
"""

from __future__ import annotations

from codegen.errors import ZmcGaitError


class LinkError(ZmcGaitError):
    """Base of every serial-link error."""

    exit_code = 2


class PortError(LinkError):
    """The port cannot be opened: unknown device or URL, or busy."""


class PortBusyError(PortError):
    """Another program holds the port."""


class NoReplyError(LinkError):
    """Nothing valid came back within the timeout (cable, port or baud rate wrong, link cut)."""


class ProgramError(LinkError):
    """The program does not parse locally; nothing was sent."""


class RetriesExhaustedError(LinkError):
    """A frame was answered only with bad checksums (or not at all) after N retries."""

    exit_code = 1


class ControllerRefusedError(LinkError):
    """The controller answered with an error code (see :class:`hil.link.protocol.ErrorCode`)."""

    exit_code = 1

    def __init__(self, message: str, code: int = 0) -> None:
        super().__init__(message)
        self.code = code


class ControllerResetError(LinkError):
    """The controller restarted during an operation (its boot id changed / session lost)."""

    exit_code = 1


class VerifyError(LinkError):
    """A read-back did not match what was written."""

    exit_code = 1
