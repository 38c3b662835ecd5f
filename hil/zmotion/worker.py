"""The child process that holds the vendor library (started by :mod:`hil.zmotion.session`).

It is the only process that loads ``libzmotion.so`` / ``zmotion.dll``. Before loading, it moves
its request and reply pipes (stdin, stdout) to private descriptors and points descriptor 1 at
descriptor 2, a pipe the parent drains: whatever the library prints never reaches zmc-gait's
stdout. It then serves one request at a time (:mod:`hil.zmotion.wire` frames) until ``quit`` or
the end of the request pipe. It has no time limits of its own: the parent enforces every
deadline and survives whatever happens here (a crash, ``exit()``, a call that never returns).

Requests: ``{"op": NAME, ...}``; replies ``{"ok": VALUE}`` or ``{"error": {...}}`` (a
:class:`~hil.zmotion.binding.ZmotionError` or :class:`~hil.zmotion.binding.LibraryMissingError`,
rebuilt by the parent).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any, BinaryIO, Callable

from . import wire
from .binding import Connection, LibraryLocation, LibraryMissingError, ZmotionError, ZmotionLibrary


class _State:
    """The library and the open connections of this process (handles are small integers)."""

    def __init__(self) -> None:
        self.lib: ZmotionLibrary | None = None
        self.conns: dict[int, Connection] = {}
        self.next_id = 1

    def need_lib(self) -> ZmotionLibrary:
        if self.lib is None:
            raise ZmotionError("request", 30002, "the library is not loaded")
        return self.lib

    def add(self, conn: Connection) -> dict[str, Any]:
        hid, self.next_id = self.next_id, self.next_id + 1
        self.conns[hid] = conn
        return {"h": hid, "name": conn.name, "timeout_ms": self.need_lib().timeout_ms}

    def conn(self, req: dict[str, Any]) -> Connection:
        c = self.conns.get(int(req.get("h", 0)))
        if c is None:
            raise ZmotionError(str(req.get("method", "call")), 20009, "invalid handle (not open in the library process)")
        return c


def _load(st: _State, req: dict[str, Any]) -> Any:
    st.lib = ZmotionLibrary(LibraryLocation(Path(req["path"]), bool(req.get("windows"))))
    return {"calls": sorted(st.lib.calls)}


def _probe(st: _State, req: dict[str, Any]) -> Any:
    st.need_lib().make_zpj(req["basfile"])
    return {}


def _pack(st: _State, req: dict[str, Any]) -> Any:
    st.need_lib().make_zar(req["basfile"], req["zarfile"])
    return {}


def _open_eth(st: _State, req: dict[str, Any]) -> Any:
    return st.add(st.need_lib().open_eth(str(req["ip"])))


def _open_com(st: _State, req: dict[str, Any]) -> Any:
    baud = req.get("baud")
    return st.add(st.need_lib().open_com(int(req["comid"]), None if baud is None else int(baud)))


#: Connection methods a request may call, with their arguments as JSON gives them.
CONN_METHODS: dict[str, Callable[..., Any]] = {
    "execute": lambda c, cmd, wait_ms=None: c.execute(str(cmd), None if wait_ms is None else int(wait_ms)),
    "direct": lambda c, cmd: c.direct(str(cmd)),
    "read_message": lambda c: c.read_message(),
    "state": lambda c: c.state(),
    "resume": lambda c: c.resume(),
    "pause": lambda c: c.pause(),
    "stop": lambda c: c.stop(),
    "set_timeout": lambda c, ms: c.set_timeout(int(ms)),
    "bas_down": lambda c, path, rom=False: c.bas_down(str(path), bool(rom)),
    "get4x": lambda c, start, count: c.get4x(int(start), int(count)),
    "set4x": lambda c, start, values: c.set4x(int(start), [int(v) for v in values]),
}


def _conn_call(st: _State, req: dict[str, Any]) -> Any:
    c = st.conn(req)
    method = CONN_METHODS.get(str(req.get("method")))
    if method is None:
        raise ZmotionError(str(req.get("method")), 30002, "not a call the library process makes")
    value = method(c, *req.get("args", []))
    return {"value": value, "resume_error": c.resume_error, "stale_lines": c.stale_lines, "timeout_ms": c.z.timeout_ms}


def _close(st: _State, req: dict[str, Any]) -> Any:
    c = st.conns.pop(int(req.get("h", 0)), None)
    if c is None:
        return {"closed_with": None}
    c.close()
    return {"closed_with": c.closed_with}


def _describe(st: _State, req: dict[str, Any]) -> Any:
    return st.need_lib().describe(int(req["code"]))


#: The requests, by ``op``.
OPS: dict[str, Callable[[_State, dict[str, Any]], Any]] = {
    "load": _load, "probe": _probe, "pack": _pack, "open_eth": _open_eth, "open_com": _open_com,
    "conn": _conn_call, "close": _close, "describe": _describe,
}


def _error(exc: BaseException) -> dict[str, Any]:
    if isinstance(exc, ZmotionError):
        return {"kind": "zmotion", "call": exc.call, "code": exc.code, "description": exc.description,
                "detail": exc.detail}
    if isinstance(exc, LibraryMissingError):
        return {"kind": "missing", "message": str(exc)}
    return {"kind": "internal", "message": f"{type(exc).__name__}: {exc}"}


def serve(inp: wire.FrameReader, out: BinaryIO) -> None:
    """Answer requests until ``quit`` or the end of ``inp``."""
    st = _State()
    while True:
        try:
            req = inp.next()
        except wire.FrameError:
            return
        if req is None:
            return
        op = str(req.get("op"))
        if op == "quit":
            for c in list(st.conns.values()):
                c.close()
            wire.write_frame(out, {"ok": None})
            return
        try:
            fn = OPS[op]
            reply = {"ok": fn(st, req)}
        except Exception as exc:  # noqa: BLE001 - every failure goes back to the parent as data
            reply = {"error": _error(exc) if op in OPS else {"kind": "internal", "message": f"unknown op {op!r}"}}
        wire.write_frame(out, reply)


def _die_with_parent() -> None:
    """Linux: have the kernel kill this process when zmc-gait ends (a call that never returns
    must not outlive it). Elsewhere the parent kills it on every way out."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes
    import signal

    try:
        ctypes.CDLL(None).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _private_pipes() -> tuple[wire.FrameReader, BinaryIO]:
    """Move the request/reply pipes off descriptors 0 and 1; 0 becomes the null device and 1
    the noise pipe (descriptor 2), so the library's output never mixes with the replies."""
    req, rep = os.dup(0), os.dup(1)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.close(null)
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    if sys.platform.startswith("win"):  # a DLL may write to the Win32 handle, not the C descriptor
        _point_win32_stdout_at_stderr()
    return wire.FrameReader(req), os.fdopen(rep, "wb", buffering=0)


def _point_win32_stdout_at_stderr() -> None:
    """Windows: STD_OUTPUT_HANDLE := the handle of descriptor 2 (untested here: no Windows CI)."""
    import ctypes
    import msvcrt  # type: ignore[import-not-found]

    try:
        ctypes.windll.kernel32.SetStdHandle(-11, msvcrt.get_osfhandle(2))  # type: ignore[attr-defined]
    except (OSError, AttributeError):
        pass


def main() -> None:
    """The child's entry point. Ctrl-C is zmc-gait's to handle (it closes the connection, then
    ends this process): the child ignores SIGINT."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()
    inp, out = _private_pipes()
    serve(inp, out)
