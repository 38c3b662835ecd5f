"""ZGL/1 constants shared by the sender (host) and the receiver (simulated controller).

Frame types (first byte of a frame body), see docs/protocol.md:

host -> controller
    ``P<tag>``                          ping / hello
    ``U<tag> <uid> <nbytes>``          open (or resume) the upload ``uid``
    ``D<off> <data>`` / ``L`` / ``M``  program bytes at byte offset ``off``;
                                       ``L`` appends an implied LF, ``M`` an implied CRLF
    ``C<tag> <sha256>``                commit the staged upload ``sha256[:16]`` if its SHA-256 matches
    ``X<tag> <command>``               online command (``RUN``, ``STOP``, ``?DPOS(0)``, ...)

controller -> host
    ``A<cum> <off> <len>``             ACK of the data frame at ``off``; ``cum`` = contiguous bytes staged
    ``N<cum> <code> [<hint>]``         NAK: a bad frame (``hint`` = offset the receiver expected next),
                                       or no upload session (after a reset), or out of range
    ``R<tag> <text>``                  success reply to the request ``tag``
    ``E<tag> <code> <message>``        error reply to the request ``tag``

All numbers are lower-case hex without prefix.
"""

from __future__ import annotations

import enum


class ErrorCode(enum.IntEnum):
    """Error codes the controller sends in ``N`` and ``E`` frames."""

    BAD_FRAME = 1        #: checksum or syntax wrong (NAK)
    NO_SESSION = 2       #: data or commit for an upload that is not open (e.g. after a reset)
    RANGE = 3            #: data outside the announced program size
    INCOMPLETE = 4       #: commit before every byte was staged
    HASH_MISMATCH = 5    #: staged bytes do not have the announced SHA-256; staging discarded
    COMPILE = 6          #: the staged program does not compile; previous program kept
    BUSY = 7             #: a program is running (commit refused) or another client holds the port
    NO_PROGRAM = 8       #: RUN with no committed program
    ONLINE = 9           #: the online command failed (message = controller's error)
    UNKNOWN = 10         #: unknown frame type
    TOO_LARGE = 11       #: program larger than the controller accepts


ERROR_TEXT = {
    ErrorCode.BAD_FRAME: "bad frame checksum",
    ErrorCode.NO_SESSION: "no upload session (controller restarted?)",
    ErrorCode.RANGE: "data outside the program",
    ErrorCode.INCOMPLETE: "upload incomplete",
    ErrorCode.HASH_MISMATCH: "whole-program checksum mismatch",
    ErrorCode.COMPILE: "program does not compile on the controller",
    ErrorCode.BUSY: "controller busy",
    ErrorCode.NO_PROGRAM: "no program committed",
    ErrorCode.ONLINE: "online command failed",
    ErrorCode.UNKNOWN: "unknown frame type",
    ErrorCode.TOO_LARGE: "program too large",
}

#: Largest program the simulated controller stages, bytes.
MAX_PROGRAM_BYTES = 4 * 1024 * 1024
#: Largest data payload in one frame, bytes (before escaping).
MAX_SEGMENT = 512
#: Staged partial uploads kept by the controller (oldest dropped first).
MAX_STAGED = 4
#: Length of the upload id: leading hex digits of the program's SHA-256.
UID_LEN = 16
