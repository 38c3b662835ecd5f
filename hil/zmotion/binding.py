"""A small typed ctypes binding of Zmotion's PC library (``libzmotion.so`` / ``zmotion.dll``).

Only the ``ZMC_*`` calls zmc-gait needs, declared with the vendor header's exact signatures
(``zmotion.h``: every call returns ``int32``, 0 = OK; ``ZMC_HANDLE`` is ``void*``; replies go
into caller-owned buffers, 2048 bytes here, made with :func:`ctypes.create_string_buffer`).
The vendor's own Python wrapper is not used: it is Windows-only as published and hands the
library immutable 1-byte buffers for 2048-byte replies (zmotion-pc-library.md).

The library is never shipped, vendored or downloaded: the user installs it and points to it
with ``--zmotion-lib PATH`` or the ``ZMOTION_LIB`` environment variable (a file or the folder
holding it). Linux x86-64: ``libzmotion.so`` through :class:`ctypes.CDLL`, with
``ZMC_LinuxLibInit()`` called once; Windows: ``zmotion.dll`` + ``zauxdll.dll`` through
:class:`ctypes.WinDLL` (stdcall). A missing library is :class:`LibraryMissingError` (exit 2,
one line saying what to install and where to point); a failing call is :class:`ZmotionError`
carrying the code and ``ZMC_GetErrcodeDescription`` text.

**This module runs only inside the library's child process** (:mod:`hil.zmotion.worker`,
supervised by :mod:`hil.zmotion.session`): calls are made directly, with no thread and no time
limit of their own; the parent enforces every deadline and survives a crash. Only
:data:`CORE_CALLS` must be exported; route-specific calls are checked with
:meth:`ZmotionLibrary.require` (exit 2 naming the call), optional ones are skipped or replaced
when absent.

The real library's rules (measured on the two public Linux builds, docs/real-zmc432.md): the
file name given to ``ZMC_MakeOneFileZpj`` is at most 25 bytes and ends ``.bas``/``.plc`` (else
20013 / 20011), its folder must be short (about 1 KiB aborts the library), ``basdir`` must come
back as that folder (a build that returns anything else cannot download), ``ZMC_Resume`` starts
a downloaded program, and on Windows ``ZMC_SetComDefaultBaud`` takes Win32 stop-bit values.
"""

from __future__ import annotations

import ctypes
import os
import sys
from ctypes import (POINTER, byref, c_bool, c_char_p, c_int32, c_uint8, c_uint16, c_uint32, c_void_p,
                    create_string_buffer)
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, TypeVar

from codegen.errors import ZmcGaitError

#: Reply buffer size for ZMC_Execute / ZMC_DirectCommand / ZMC_ReadMessage, bytes.
REPLY_BYTES = 2048
#: Buffers the vendor's ZAux_BasDown passes to ZMC_MakeOneFileZpj (char[4096] each).
ZPJ_BYTES = 4096
#: Longest online command the library accepts, characters (longer: error 20002).
MAX_COMMAND_CHARS = 1000
#: ZMC_GetState values (zmotion.h, ZBASIC_TASKSTATE).
STATE_NAMES = {0: "stopped", 1: "running", 2: "step", 3: "paused", 4: "pausing", 5: "stopping",
               100: "error"}
#: Environment variable naming the library (file or folder).
ENV_VAR = "ZMOTION_LIB"
#: Text encoding of controller replies (ZDevelop's GBK; plain ASCII is a subset).
REPLY_ENCODING = "gb18030"


class LibraryMissingError(ZmcGaitError):
    """The vendor library is not installed where we were told to look (exit 2)."""

    exit_code = 2


#: Longest library text (an error description, a reply quoted in an error) kept, characters:
#: a library that hands out a 1 MiB error line must not have it echoed whole.
MAX_TEXT_CHARS = 160


def short_text(text: str, limit: int = MAX_TEXT_CHARS, total: int | None = None) -> str:
    """``text`` on one line (whitespace runs joined), cut to ``limit`` characters with a note of
    its length (``total``: the length of the whole text when ``text`` is already its start)."""
    one = " ".join(str(text).split())
    whole = len(one) if total is None else total
    return one if len(one) <= limit and whole <= len(one) else f"{one[:limit]}... ({whole} characters)"


class ZmotionError(ZmcGaitError):
    """A ``ZMC_*`` call returned a non-zero code (exit 1): ``call``, ``code``, ``description``."""

    exit_code = 1

    def __init__(self, call: str, code: int, description: str, detail: str = "") -> None:
        description, detail = short_text(description, 2 * MAX_TEXT_CHARS), short_text(detail, 2 * MAX_TEXT_CHARS)
        self.call, self.code, self.description, self.detail = call, int(code), description, detail
        extra = f" ({detail})" if detail else ""
        super().__init__(f"{call} returned error {code}: {description}{extra}")


#: Our own words for codes the library's ZMC_GetErrcodeDescription has no text for (it returns
#: NULL outside its table of 40; measured on both Linux builds). 2000x/3000x: the vendor header
#: and helper source; 20010: what the 192k build returns when the connection cannot be made
#: (measured with an unreachable address); 3402: what the 538k build returns when nothing
#: answers its open (assumed meaning, from its 5 s wait).
OWN_TEXT: dict[int, str] = {
    20002: "command longer than 1000 characters",
    20003: "the command or its reply timed out",
    20009: "invalid handle (closed, or never opened)",
    20010: "the connection to the controller could not be made",
    20030: "the message buffer is too small",
    30000: "no acknowledgement from the controller",
    30001: "acknowledgement error",
    30002: "bad parameter",
    3402: "no answer from the controller to the open request",
}


@dataclass(frozen=True)
class LibraryLocation:
    """Where the library file is (an absolute path): ``main`` holds every ``ZMC_*`` call."""

    main: Path
    windows: bool = False


def _names(platform: str) -> tuple[str, ...]:
    return ("zmotion.dll",) if platform.startswith("win") else ("libzmotion.so",)


def _missing(why: str, platform: str) -> LibraryMissingError:
    what = "zmotion.dll (x64 or x86, as your Python)" if platform.startswith("win") else \
        "libzmotion.so (Linux x86-64)"
    return LibraryMissingError(
        f"Zmotion PC library not found ({why}): install the vendor's PC library ({what}, from "
        f"Zmotion's PC SDK; zmc-gait never ships it) and point to it with --zmotion-lib PATH "
        f"or {ENV_VAR}=PATH (the file or its folder)")


def locate(path: str | os.PathLike[str] | None = None, *, env: Mapping[str, str] | None = None,
           platform: str | None = None) -> LibraryLocation:
    """Find the library: ``path`` (``--zmotion-lib``), else ``$ZMOTION_LIB``; a file or a folder.

    The result is an absolute path, so the loader never searches ``LD_LIBRARY_PATH`` or the
    system folders for it (``./libzmotion.so``, ``.`` and a bare name all mean a file here).
    On Windows only ``zmotion.dll`` is needed (``zauxdll.dll`` holds only ``ZAux_*`` helpers).
    Raises :class:`LibraryMissingError` when neither is given or the file is not there.
    """
    env = os.environ if env is None else env
    platform = sys.platform if platform is None else platform
    given = os.fspath(path) if path is not None else env.get(ENV_VAR) or None
    source = "--zmotion-lib" if path is not None else ENV_VAR
    if not given:
        raise _missing(f"neither --zmotion-lib nor {ENV_VAR} is set", platform)
    p = Path(os.path.abspath(Path(given).expanduser()))
    name = _names(platform)[0]
    folder, main = (p, p / name) if p.is_dir() else (p.parent, p)
    if not main.is_file():
        if main.exists():  # /dev/zero, a FIFO ...: there, but not a library file
            from codegen.fileio import file_kind

            raise _missing(f"{source}={short_text(given, 80)}: {main} is {file_kind(main.stat().st_mode)}, "
                           "not a regular file", platform)
        raise _missing(f"{source}={short_text(given, 80)}: no {main.name if p.is_dir() else 'such file'}"
                       + (f" in {folder}" if p.is_dir() else ""), platform)
    return LibraryLocation(main=main, windows=platform.startswith("win"))


#: The vendor header's signatures of every call the binding may use: (restype, argtypes).
SIGNATURES: dict[str, tuple[Any, list[Any]]] = {
    "ZMC_LinuxLibInit": (c_bool, []),
    "ZMC_GetErrcodeDescription": (c_char_p, [c_int32]),
    "ZMC_SetComDefaultBaud": (c_int32, [c_uint32, c_uint32, c_uint32, c_uint32]),
    "ZMC_OpenCom": (c_int32, [c_uint32, POINTER(c_void_p)]),
    "ZMC_OpenEth": (c_int32, [c_char_p, POINTER(c_void_p)]),
    "ZMC_SetTimeOut": (c_int32, [c_void_p, c_uint32]),
    "ZMC_Close": (c_int32, [c_void_p]),
    "ZMC_Execute": (c_int32, [c_void_p, c_char_p, c_uint32, c_char_p, c_uint32]),
    "ZMC_DirectCommand": (c_int32, [c_void_p, c_char_p, c_char_p, c_uint32]),
    "ZMC_ReadMessage": (c_int32, [c_void_p, c_char_p, c_uint32, POINTER(c_uint32)]),
    "ZMC_GetState": (c_int32, [c_void_p, POINTER(c_uint8)]),
    "ZMC_Resume": (c_int32, [c_void_p]),
    "ZMC_Pause": (c_int32, [c_void_p]),
    "ZMC_Stop": (c_int32, [c_void_p]),
    "ZMC_MakeOneFileZpj": (c_int32, [c_void_p, c_char_p, c_char_p]),
    "ZMC_MakeZar2": (c_int32, [c_void_p, c_char_p, c_char_p, c_char_p, c_uint32]),
    "ZMC_MakeZarAndRamRun2": (c_int32, [c_void_p, c_void_p, c_char_p, c_char_p, c_uint32]),
    "ZMC_MakeZarAndDown2": (c_int32, [c_void_p, c_void_p, c_char_p, c_char_p, c_uint32]),
    "ZMC_Modbus_Get4x": (c_uint32, [c_void_p, c_uint16, c_uint16, POINTER(c_uint16)]),
    "ZMC_Modbus_Set4x": (c_uint32, [c_void_p, c_uint16, c_uint16, POINTER(c_uint16)]),
}
#: Calls every upload needs: a library without one of these is not Zmotion's (exit 2, named).
#: ZMC_Resume is the run command (ZMC_RunZarFile(NULL)): after a ROM download nothing runs
#: until it is called; every build seen exports it. The others are needed only by some routes
#: (:meth:`ZmotionLibrary.require`) or are optional (ZMC_GetErrcodeDescription, ZMC_SetTimeOut,
#: ZMC_DirectCommand, ZMC_MakeZar2, the Modbus calls).
CORE_CALLS = ("ZMC_Close", "ZMC_Execute", "ZMC_ReadMessage", "ZMC_GetState", "ZMC_MakeOneFileZpj",
              "ZMC_Resume")
#: The file name ZMC_MakeOneFileZpj takes at most, bytes, and the endings it takes (any case).
MAX_NAME_BYTES = 25
NAME_ENDINGS = (".bas", ".plc")


def _declare(lib: ctypes.CDLL) -> set[str]:
    """argtypes/restype of every exported call, as in the vendor header; the names found."""
    found = set()
    for name, (res, args) in SIGNATURES.items():
        try:
            fn = getattr(lib, name)
        except AttributeError:
            continue
        fn.restype = res
        fn.argtypes = args
        found.add(name)
    return found


def stop_bits_value(windows: bool) -> int:
    """``ZMC_SetComDefaultBaud``'s stop-bit argument for one stop bit: the Win32 value 0
    (ONESTOPBIT; 1 would be 1.5 stop bits) on Windows, 1 on Linux."""
    return 0 if windows else 1


class Exports:
    """What a loaded library exports (``calls``, at ``location``): either side of the session."""

    location: LibraryLocation
    calls: set[str]

    def has(self, name: str) -> bool:
        """Whether the library exports ``name``."""
        return name in self.calls

    def require(self, *names: str) -> None:
        """Raise :class:`LibraryMissingError` (exit 2) naming the first of ``names`` not exported."""
        for n in names:
            if n not in self.calls:
                raise LibraryMissingError(f"{self.location.main} does not export {n}, which this route needs "
                                          "(an old or partial Zmotion PC library?)")


class ZmotionLibrary(Exports):
    """The loaded vendor library (in the child process). Open connections with
    :meth:`open_com` / :meth:`open_eth`."""

    def __init__(self, location: LibraryLocation) -> None:
        self.location = location
        loader = getattr(ctypes, "WinDLL", ctypes.CDLL) if location.windows else ctypes.CDLL
        #: Reply timeout set with ZMC_SetTimeOut, ms (the vendor default is not documented: 5000 assumed).
        self.timeout_ms = 5000
        try:
            self.lib = loader(str(location.main))  # absolute: never searched for
        except OSError as exc:
            raise LibraryMissingError(
                f"cannot load the Zmotion PC library {location.main}: {short_text(str(exc))} (is it the "
                f"build for this machine, e.g. Linux x86-64?)") from None
        self.calls = _declare(self.lib)
        missing = [n for n in CORE_CALLS if n not in self.calls]
        if missing:
            raise LibraryMissingError(f"{location.main} is not Zmotion's PC library: it does not export "
                                      f"{', '.join(missing)}")
        if not location.windows and "ZMC_LinuxLibInit" in self.calls:
            if not self.call("ZMC_LinuxLibInit"):
                raise ZmotionError("ZMC_LinuxLibInit", -1, "library initialisation failed (returned false)")

    def call(self, name: str, *args: Any) -> Any:
        """Call ``name`` (declared with the vendor signature) directly."""
        if name not in self.calls:
            raise LibraryMissingError(f"{self.location.main} does not export {name}")
        return getattr(self.lib, name)(*args)

    def describe(self, code: int) -> str:
        """The library's text for ``code``; our own (:data:`OWN_TEXT`) when it has none; cut to
        :data:`MAX_TEXT_CHARS`."""
        raw = self.call("ZMC_GetErrcodeDescription", int(code)) if self.has("ZMC_GetErrcodeDescription") else None
        text = short_text(raw[:MAX_TEXT_CHARS].decode(REPLY_ENCODING, "replace"), total=len(raw)) if raw else ""
        if text:
            return text
        own = OWN_TEXT.get(int(code))
        return f"{own} (zmc-gait's words: the library has no text for it)" if own else f"error {code}"

    def check(self, call: str, code: int, detail: str = "") -> None:
        """Raise :class:`ZmotionError` for a non-zero ``code``."""
        if code:
            code = ctypes.c_int32(code).value  # the Modbus calls return uint32
            raise ZmotionError(call, code, self.describe(code), detail)

    def open_com(self, comid: int, baud: int | None = None) -> "Connection":
        """``ZMC_OpenCom(comid)`` (Linux: ``/dev/ttyS<comid>``), after ``ZMC_SetComDefaultBaud``
        when ``baud`` is given (8 data bits, no parity, one stop bit: :func:`stop_bits_value`)."""
        self.require("ZMC_OpenCom")
        if baud is not None:
            self.require("ZMC_SetComDefaultBaud")
            self.check("ZMC_SetComDefaultBaud", self.call("ZMC_SetComDefaultBaud", int(baud), 8, 0,
                                                          stop_bits_value(self.location.windows)))
        h = c_void_p()
        self.check("ZMC_OpenCom", self.call("ZMC_OpenCom", int(comid), byref(h)),
                   f"port {comid}" + (f", /dev/ttyS{comid}" if not self.location.windows else ""))
        return Connection(self, h, f"COM {comid}")

    def open_eth(self, ip: str) -> "Connection":
        """``ZMC_OpenEth(ip)`` (port 502)."""
        self.require("ZMC_OpenEth")
        h = c_void_p()
        ipbuf = create_string_buffer(ip.encode("ascii"))  # char* (not const): a writable copy
        self.check("ZMC_OpenEth", self.call("ZMC_OpenEth", ipbuf, byref(h)), ip)
        return Connection(self, h, ip)

    def make_zpj(self, basfile: str) -> tuple[Any, bytes]:
        """``ZMC_MakeOneFileZpj`` as the vendor's ``ZAux_BasDown`` calls it (two writable
        ``char[4096]``; basdir filled with the folder first, for a library that leaves it to its
        caller). Returns (zpj buffer, basdir). Raises :class:`ZmotionError` when the library
        refuses the name or hands back a basdir that is not the file's folder (a build that
        cannot download: it would crash in the packer)."""
        name = _path_bytes(basfile, self.location.windows)
        if len(name) >= ZPJ_BYTES:
            raise ZmotionError("ZMC_MakeOneFileZpj", 30002, f"path longer than {ZPJ_BYTES - 1} bytes", "not called")
        folder = os.path.dirname(name)
        zpj = create_string_buffer(ZPJ_BYTES)
        basdir = create_string_buffer(folder, ZPJ_BYTES)
        self.check("ZMC_MakeOneFileZpj", self.call("ZMC_MakeOneFileZpj", zpj, basdir, create_string_buffer(name)),
                   os.fsdecode(os.path.basename(name)))
        got = basdir.value
        if got.rstrip(b"/\\") != folder.rstrip(b"/\\"):
            raise ZmotionError("ZMC_MakeOneFileZpj", 30002, f"hands back basdir {short_text(os.fsdecode(got), 60)!r}, "
                               f"not the file's folder {short_text(os.fsdecode(folder), 60)!r}", "not downloaded")
        return zpj, got

    def make_zar(self, basfile: str, zarfile: str) -> None:
        """Pack offline (no controller): :meth:`make_zpj`, then ``ZMC_MakeZar2`` into ``zarfile``."""
        self.require("ZMC_MakeZar2")
        zpj, basdir = self.make_zpj(basfile)
        zar = create_string_buffer(_path_bytes(zarfile, self.location.windows))
        self.check("ZMC_MakeZar2", self.call("ZMC_MakeZar2", zpj, basdir, zar, create_string_buffer(b""), 0))


def _path_bytes(path: str, windows: bool) -> bytes:
    """A file name as the library's ``char*`` takes it: the file-system bytes on Linux, the ANSI
    code page on Windows (a ``char*`` DLL does not read Python's UTF-8 file-system encoding)."""
    if not windows:
        return os.fsencode(path)
    try:
        return path.encode("mbcs", "strict")
    except (LookupError, UnicodeEncodeError):
        raise ZmotionError("ZMC_MakeOneFileZpj", 30002, f"{path!r} cannot be written in this Windows "
                           "code page: move the program to a plain ASCII path", "not called") from None


_H = TypeVar("_H", bound="HandleNotes")


class HandleNotes:
    """What either side of an open connection notes about it (the child's :class:`Connection`,
    the parent's :class:`hil.zmotion.session.RemoteConnection`); a context manager that closes."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.closed_with: str | None = None  #: why ZMC_Close could not be called, if it could not
        self.timeout_note: str | None = None  #: why ZMC_SetTimeOut did not take, if it did not
        self.resume_error: str | None = None  #: what ZMC_Resume answered after the download, if it refused
        self.stale_lines = 0  #: earlier-run lines read away between a ROM download and ZMC_Resume

    def close(self) -> None:  # pragma: no cover - each side closes its own way
        raise NotImplementedError

    def __enter__(self: _H) -> _H:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Connection(HandleNotes):
    """An open controller handle. Use as a context manager (``ZMC_Close`` on exit)."""

    def __init__(self, lib: ZmotionLibrary, handle: c_void_p, name: str) -> None:
        super().__init__(name)
        self.z, self.lib, self.h = lib, lib.lib, handle

    def _call(self, name: str, *args: Any) -> Any:
        if self.h is None:
            raise ZmotionError(name, 30002, "the connection is closed")
        return self.z.call(name, self.h, *args)

    def close(self) -> None:
        """``ZMC_Close`` (always, even on a NULL handle the library handed out); safe to call twice."""
        if self.h is None:
            return
        h, self.h = self.h, None
        code = self.z.call("ZMC_Close", h)
        if code:
            self.closed_with = f"ZMC_Close returned error {code}"

    def set_timeout(self, ms: int) -> None:
        """``ZMC_SetTimeOut``: reply timeout of every later call, ms (skipped if not exported)."""
        if not self.z.has("ZMC_SetTimeOut"):
            self.z.timeout_ms = max(self.z.timeout_ms, int(ms))
            return
        self.z.check("ZMC_SetTimeOut", self._call("ZMC_SetTimeOut", int(ms)))
        self.z.timeout_ms = int(ms)

    @staticmethod
    def _cmd(cmd: str) -> bytes:
        raw = cmd.encode(REPLY_ENCODING)
        if len(raw) > MAX_COMMAND_CHARS:
            raise ZmotionError("online command", 20002, f"command longer than {MAX_COMMAND_CHARS} "
                               f"characters ({len(raw)})", "not sent")
        if b"\0" in raw:
            raise ZmotionError("online command", 30002, "a NUL byte in the command", "not sent")
        return raw

    @staticmethod
    def _text(buf: Any) -> str:
        return buf.value[:REPLY_BYTES].decode(REPLY_ENCODING, "replace")

    def execute(self, cmd: str, wait_ms: int | None = None) -> str:
        """``ZMC_Execute``: run an online command (any statement), return its reply text.
        ``wait_ms``: how long the library may wait for room in the command buffer (default: the
        reply timeout)."""
        wait_ms = self.z.timeout_ms if wait_ms is None else wait_ms
        buf = create_string_buffer(REPLY_BYTES + 1)  # + 1: room for a NUL after resplen bytes
        code = self._call("ZMC_Execute", self._cmd(cmd), int(wait_ms), buf, REPLY_BYTES)
        reply = short_text(self._text(buf), 120) if code else ""
        self.z.check("ZMC_Execute", code, f"{cmd[:80]!r}" + (f": {reply}" if reply else "") if code else "")
        return self._text(buf)

    def direct(self, cmd: str) -> str:
        """``ZMC_DirectCommand``: parameters, arrays, motion; literal arguments only
        (``ZMC_Execute`` when the library does not export it)."""
        if not self.z.has("ZMC_DirectCommand"):
            return self.execute(cmd)
        buf = create_string_buffer(REPLY_BYTES + 1)
        code = self._call("ZMC_DirectCommand", self._cmd(cmd), buf, REPLY_BYTES)
        self.z.check("ZMC_DirectCommand", code, repr(cmd[:80]) if code else "")
        return self._text(buf)

    def read_message(self) -> str:
        """``ZMC_ReadMessage``: what the program PRINTed since the last call (maybe "").
        ``nread`` says how many bytes are valid (the text need not be NUL-terminated); a library
        that leaves ``nread`` at 0 but writes a NUL-terminated text is read up to the NUL."""
        buf = create_string_buffer(REPLY_BYTES)
        n = c_uint32(0)
        self.z.check("ZMC_ReadMessage", self._call("ZMC_ReadMessage", buf, REPLY_BYTES - 1, byref(n)))
        k = min(int(n.value), REPLY_BYTES - 1)
        if k == 0:
            raw = buf.value
            data = raw if len(raw) < REPLY_BYTES - 1 else b""
        else:
            data = buf.raw[:k]
        return data.replace(b"\0", b"").decode(REPLY_ENCODING, "replace")

    def state(self) -> int:
        """``ZMC_GetState``: 0 stopped, 1 running, 3 paused, 100 error (see :data:`STATE_NAMES`)."""
        s = c_uint8(0)
        self.z.check("ZMC_GetState", self._call("ZMC_GetState", byref(s)))
        return int(s.value)

    def resume(self) -> None:
        """``ZMC_Resume``: run the downloaded program (a core call: every build exports it)."""
        self.z.check("ZMC_Resume", self._call("ZMC_Resume"))

    def pause(self) -> None:
        """``ZMC_Pause``."""
        self.z.require("ZMC_Pause")
        self.z.check("ZMC_Pause", self._call("ZMC_Pause"))

    def stop(self) -> None:
        """``ZMC_Stop``."""
        self.z.require("ZMC_Stop")
        self.z.check("ZMC_Stop", self._call("ZMC_Stop"))

    def bas_down(self, basfile: str | os.PathLike[str], rom: bool = False) -> None:
        """Download one ``.bas`` file exactly as the vendor's ``ZAux_BasDown`` does:
        :meth:`ZmotionLibrary.make_zpj`, then ``ZMC_MakeZarAndRamRun2`` (RAM, ``rom=False``) or
        ``ZMC_MakeZarAndDown2`` (ROM) with an empty password ``""`` and uid 0, then
        ``ZMC_Resume``. ``basfile`` must already follow the library's rules (a short folder, a
        name of at most 25 bytes ending ``.bas``: :mod:`hil.zmotion.packing` stages it).

        After a ROM download nothing runs until ``ZMC_Resume``: what the message buffer holds
        then is an earlier run's output and is read away first (``stale_lines`` counts it), so
        that no earlier banner can pass for this download's."""
        call = "ZMC_MakeZarAndDown2" if rom else "ZMC_MakeZarAndRamRun2"
        self.z.require(call)
        zpj, basdir = self.z.make_zpj(os.path.abspath(basfile))
        password = create_string_buffer(b"")
        self.z.check(call, self._call(call, zpj, create_string_buffer(basdir), password, 0))
        self.stale_lines = self._drain_stale() if rom else 0
        self.resume_error = None
        try:
            self.resume()
        except ZmotionError as exc:
            # a library may refuse to resume a program that already runs: whether it runs is
            # for the caller's state check to say (it shows this error if it does not)
            self.resume_error = str(exc)

    def _drain_stale(self, max_reads: int = 64) -> int:
        """Read away what the message buffer holds (at most ``max_reads`` calls); line ends read
        (1 for text without one). A library that refuses the read before a run gives 0."""
        dropped = 0
        for _ in range(max_reads):
            try:
                chunk = self.read_message()
            except ZmotionError:
                break
            if not chunk:
                break
            dropped += chunk.count("\n") or 1
        return dropped

    def get4x(self, start: int, count: int) -> list[int]:
        """``ZMC_Modbus_Get4x``: ``count`` holding registers from ``start`` (MODBUS_REG)."""
        self.z.require("ZMC_Modbus_Get4x")
        arr = (c_uint16 * max(int(count), 1))()
        self.z.check("ZMC_Modbus_Get4x", self._call("ZMC_Modbus_Get4x", int(start), int(count), arr),
                     f"registers {start}..{start + count - 1}")
        return [int(v) for v in arr[:count]]

    def set4x(self, start: int, values: list[int]) -> None:
        """``ZMC_Modbus_Set4x``: write holding registers from ``start``."""
        self.z.require("ZMC_Modbus_Set4x")
        arr = (c_uint16 * max(len(values), 1))(*[int(v) & 0xFFFF for v in values])
        self.z.check("ZMC_Modbus_Set4x", self._call("ZMC_Modbus_Set4x", int(start), len(values), arr),
                     f"registers {start}..{start + len(values) - 1}")
