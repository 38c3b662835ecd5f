"""The vendor library, contained: every session runs in a supervised child process.

zmc-gait never loads Zmotion's library into its own process. :func:`load` starts a child
(:mod:`hil.zmotion.worker`) that loads it and answers requests over pipes
(:mod:`hil.zmotion.wire`); :class:`RemoteLibrary` and :class:`RemoteConnection` have the
methods the upload pipeline uses (``open_eth``, ``execute``, ``bas_down``, ...) and forward
each call. The parent enforces a deadline on every request (:data:`LOAD_LIMIT_S` to load,
2 x the reply timeout + :data:`CALL_GRACE_S` for a call, :data:`OPEN_LIMIT_S` to open,
:data:`DOWNLOAD_LIMIT_S` to download) with a reader thread of its own, which the library
cannot take down. A call that overruns, a signal (SIGSEGV, SIGABRT), an ``exit()`` or a closed
pipe stops the child and raises :class:`LibraryDied` (a
:class:`~hil.zmotion.binding.ZmotionError`: the upload reports it as the step that failed,
exit 1, one line with the call and the signal or the time limit); every later call on that
library fails at once. What the library prints goes to a pipe the parent drains and keeps the
start and the end of (:class:`Noise`): zmc-gait's own stdout stays clean.

At load, before anything is opened, the library packs a test file (``ZMC_MakeOneFileZpj``): a
build that does not hand back the file's folder as ``basdir`` (the public 538k Linux build,
which splits paths only at ``\\`` and then crashes in its packer) is refused
(:class:`BrokenBuild`, exit 1, one line naming it and the build that works).
"""

from __future__ import annotations

import hashlib
import os
import queue
import signal
import subprocess
import sys
import threading
import time
import weakref
from pathlib import Path
from typing import Any

from codegen.errors import ZmcGaitError

from . import wire
from .binding import Exports, HandleNotes, LibraryLocation, LibraryMissingError, ZmotionError, locate, short_text

#: Wall seconds the child may take to start, load the library (its constructors, dlopen,
#: ZMC_LinuxLibInit) and answer.
LOAD_LIMIT_S = 10.0
#: A call may take ``CALL_TIMEOUT_FACTOR`` x its reply timeout (ZMC_SetTimeOut) + ``CALL_GRACE_S``
#: wall seconds (11 s at the default 5000 ms).
CALL_TIMEOUT_FACTOR = 2.0
CALL_GRACE_S = 1.0
#: Wall seconds ZMC_OpenEth / ZMC_OpenCom may take at most (an address where nothing answers).
OPEN_LIMIT_S = 20.0
#: Wall seconds a download (pack + ZMC_MakeZarAndRamRun2 / ZMC_MakeZarAndDown2 + ZMC_Resume) may take.
DOWNLOAD_LIMIT_S = 120.0
#: Wall seconds the child gets to end after ``quit`` before it is killed.
QUIT_LIMIT_S = 2.0
#: Bytes of the library's output kept from its start and from its end.
NOISE_KEEP = 2048

#: Public builds we have measured, by SHA-256 (to name them in messages; detection of a broken
#: build is by what it does, :func:`_probe`, never by this table).
KNOWN_BUILDS: dict[str, str] = {
    "02043fe2a983a176e260b4c5f9374080a11fa17ce05ee8c045e2162bdea93c53":
        "the public 192 584-byte Linux build",
    "51645957ed04ce29d842d920eb1e127fac3c06fe8ebca4d1510b68e4ad336c4a":
        "the public 538 646-byte Linux build",
}
#: What to use instead of a build that cannot pack.
WORKING_BUILD = ("a build whose ZMC_MakeOneFileZpj returns the file's folder, e.g. the 192 584-byte "
                 "libzmotion.so (sha256 02043fe2...); check one with `zmc-gait zmotion doctor`")


class LoadFailed(ZmcGaitError):
    """The library's process could not load it: it crashed, hung or exited (exit 1)."""

    exit_code = 1


class BrokenBuild(ZmcGaitError):
    """The library loads but cannot pack a program (exit 1, before anything is opened)."""

    exit_code = 1


class LibraryDied(ZmotionError):
    """The library's process ended or was stopped inside ``call``: ``reason`` says how."""

    def __init__(self, call: str, reason: str) -> None:
        super().__init__(call, 30000, reason)
        self.reason = reason
        self.args = (f"{call}: {reason}",)

    def __str__(self) -> str:
        return str(self.args[0])


def file_sha256(path: Path) -> str:
    """SHA-256 of a file, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def build_name(path: Path) -> str:
    """How to name this build in a message: a known public build, else its size and hash."""
    sha = file_sha256(path)
    return KNOWN_BUILDS.get(sha, f"a {path.stat().st_size}-byte build, sha256 {sha[:16]}...")


class Noise:
    """What the library printed: the first and the last :data:`NOISE_KEEP` bytes, and the count."""

    def __init__(self) -> None:
        self.head, self.tail, self.total = b"", b"", 0
        self._lock = threading.Lock()

    def add(self, chunk: bytes) -> None:
        with self._lock:
            self.total += len(chunk)
            if len(self.head) < NOISE_KEEP:
                self.head += chunk[:NOISE_KEEP - len(self.head)]
            self.tail = (self.tail + chunk)[-NOISE_KEEP:]

    def since(self, mark: int, limit: int = 120) -> str:
        """What was printed after the first ``mark`` bytes, as one short line ("" for nothing)."""
        with self._lock:
            tail, total = self.tail, self.total
        new = total - mark
        if new <= 0:
            return ""
        return short_text(tail[-min(new, len(tail)):].decode("utf-8", "replace"), limit,
                          total=new if new > len(tail) else None)

    def text(self, limit: int = 120) -> str:
        """The output as one short line (its start, and its end when it was longer)."""
        with self._lock:
            head, tail, total = self.head, self.tail, self.total
        if not total:
            return ""
        first = short_text(head.decode("utf-8", "replace"), limit)
        if total <= len(head):
            return first
        return f"{first} ... {short_text(tail.decode('utf-8', 'replace')[-limit:], limit)} ({total} bytes)"


def _signal_name(code: int) -> str:
    try:
        return f"{signal.Signals(-code).name} ({-code})"
    except ValueError:
        return f"signal {-code}"


_BOOT = "import sys; sys.path.insert(0, sys.argv[1]); from hil.zmotion.worker import main; main()"
_ROOT = str(Path(__file__).resolve().parents[2])


def _reap(proc: subprocess.Popen) -> None:
    """Kill the child if it still runs and close our ends of its pipes (a finaliser: no exception
    may escape; an unclosed pipe would leak a descriptor per session)."""
    try:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=QUIT_LIMIT_S)
    except (OSError, subprocess.TimeoutExpired):
        pass
    for pipe in (proc.stdin, proc.stdout, proc.stderr):
        if pipe is not None:
            try:
                pipe.close()
            except OSError:
                pass


class _SelectReplies:
    """POSIX: the replies read in the calling thread, waiting with ``select`` (no thread hand-off)."""

    def __init__(self, pipe: Any) -> None:
        self.reader = wire.FrameReader(pipe.fileno())

    def get(self, limit: float) -> dict[str, Any] | None:
        """The next reply; None when the pipe ended or carried garbage; TimeoutError after ``limit`` s."""
        try:
            return self.reader.next(time.monotonic() + limit)
        except wire.FrameError:
            return None


class _ThreadReplies:
    """Elsewhere (Windows pipes cannot be selected): a reader thread of zmc-gait's own fills a
    queue; waiting on it is bounded the same way."""

    def __init__(self, pipe: Any) -> None:
        self.pipe = pipe
        self.queue: "queue.Queue[dict[str, Any] | None]" = queue.Queue()
        threading.Thread(target=self._read, daemon=True, name="zmotion-replies").start()

    def _read(self) -> None:
        try:
            while True:
                self.queue.put(wire.read_frame(self.pipe))
        except (wire.FrameError, OSError, ValueError):
            self.queue.put(None)

    def get(self, limit: float) -> dict[str, Any] | None:
        try:
            return self.queue.get(timeout=limit)
        except queue.Empty:
            raise TimeoutError from None


#: How replies are awaited on this platform.
REPLY_READER = _ThreadReplies if sys.platform.startswith("win") else _SelectReplies


class Child:
    """One supervised child process: :meth:`request` sends a request and waits for its reply
    at most a given number of wall seconds."""

    def __init__(self) -> None:
        self.noise = Noise()
        self.dead: str | None = None  #: why the child can no longer be used
        try:
            self.proc = subprocess.Popen([sys.executable, "-c", _BOOT, _ROOT], stdin=subprocess.PIPE,
                                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, close_fds=True)
        except OSError as exc:
            raise LoadFailed(f"cannot start the process that holds the Zmotion library ({sys.executable}): "
                             f"{short_text(str(exc))}") from None
        self._replies = REPLY_READER(self.proc.stdout)
        self._mark = 0  #: bytes the library had printed when the current request was sent
        self._drainer = threading.Thread(target=self._drain_noise, daemon=True, name="zmotion-output")
        self._drainer.start()
        self._finalizer = weakref.finalize(self, _reap, self.proc)

    def _drain_noise(self) -> None:
        try:
            for chunk in iter(lambda: self.proc.stderr.read1(65536), b""):
                self.noise.add(chunk)
        except (OSError, ValueError):
            pass

    def _ended(self, call: str, how: str) -> LibraryDied:
        """Stop the child (if it still runs) and the error that says what happened."""
        if self.proc.poll() is None and how == "ended":
            try:  # the reply pipe closed: give the process a moment to be reaped
                self.proc.wait(timeout=QUIT_LIMIT_S)
            except subprocess.TimeoutExpired:
                pass
        _reap(self.proc)
        self._drainer.join(timeout=QUIT_LIMIT_S)  # what it printed as it died, to the end of the pipe
        rc = self.proc.returncode
        if how != "ended":
            reason = how
        elif rc is not None and rc < 0:
            reason = f"the library process was killed by {_signal_name(rc)} inside the call"
        else:
            reason = f"the library process exited with code {rc} inside the call"
        said = self.noise.since(self._mark)
        self.dead = f"{reason} (in {call})"
        return LibraryDied(call, reason + (f"; during the call it printed: {said}" if said else ""))

    def request(self, call: str, req: dict[str, Any], limit: float) -> Any:
        """Send ``req``; its ``ok`` value, else raise (the library's error, or :class:`LibraryDied`)."""
        if self.dead is not None:
            raise LibraryDied(call, f"not called: the library process is gone ({self.dead})")
        self._mark = self.noise.total
        try:
            wire.write_frame(self.proc.stdin, req)
        except (OSError, ValueError):
            raise self._ended(call, "ended") from None
        try:
            reply = self._replies.get(limit)
        except TimeoutError:
            raise self._ended(call, f"the library did not return within {limit:g} s; its process was "
                                    "stopped") from None
        if reply is None:
            raise self._ended(call, "ended")
        if "error" in reply:
            raise _rebuilt(reply["error"])
        return reply.get("ok")

    def quit(self) -> None:
        """End the child: ``quit`` (it closes what is open), killed if it does not end in time."""
        if self.dead is None and self.proc.poll() is None:
            try:
                self.request("quit", {"op": "quit"}, QUIT_LIMIT_S)
            except ZmotionError:
                pass
        self.dead = self.dead or "closed"
        self._finalizer()


def _rebuilt(err: dict[str, Any]) -> ZmcGaitError:
    kind = err.get("kind")
    if kind == "zmotion":
        return ZmotionError(str(err.get("call")), int(err.get("code", 0)), str(err.get("description", "")),
                            str(err.get("detail", "")))
    if kind == "missing":
        return LibraryMissingError(str(err.get("message")))
    return ZmotionError("library process", 30002, f"internal error: {short_text(str(err.get('message')))}")


def call_limit(timeout_ms: float) -> float:
    """Wall seconds a call whose reply timeout is ``timeout_ms`` may take."""
    return CALL_TIMEOUT_FACTOR * float(timeout_ms) / 1000.0 + CALL_GRACE_S


class RemoteLibrary(Exports):
    """The vendor library loaded in a child process (use :func:`load`). ``calls``: the names it
    exports; ``noise``: what it printed. A context manager (:meth:`close` on exit)."""

    def __init__(self, location: LibraryLocation, *, probe: bool = True) -> None:
        self.location = location
        self.timeout_ms = 5000  #: reply timeout set with ZMC_SetTimeOut, ms (5000 assumed by default)
        self.child = Child()
        self.noise = self.child.noise
        try:
            got = self.child.request("load the library", {"op": "load", "path": str(location.main),
                                                          "windows": location.windows}, LOAD_LIMIT_S)
        except LibraryDied as exc:
            self.child.quit()
            raise LoadFailed(f"loading the Zmotion PC library {location.main} failed: {exc.reason}") from None
        except BaseException:
            self.child.quit()
            raise
        self.calls = set(got["calls"])
        if probe:
            try:
                self.probe()
            except BaseException:
                self.child.quit()
                raise

    def __enter__(self) -> "RemoteLibrary":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """End the library's process (it closes any connection still open)."""
        self.child.quit()

    def probe(self) -> None:
        """Pack a test file as every download does; :class:`BrokenBuild` when the library cannot."""
        from .packing import PROBE_NAME, PROBE_TEXT, staged

        with staged(PROBE_TEXT, PROBE_NAME) as path:
            try:
                self.make_zpj(path)
            except LibraryDied as exc:
                raise BrokenBuild(f"refused {self.location.main} ({build_name(self.location.main)}): packing a test "
                                  f"file {exc}; use {WORKING_BUILD}") from None
            except ZmotionError as exc:
                raise BrokenBuild(f"refused {self.location.main} ({build_name(self.location.main)}): packing a test "
                                  f"file, {exc.call} {exc.description}: it cannot download a program, nothing was "
                                  f"opened; use {WORKING_BUILD}") from None

    def wedged(self) -> str | None:
        """Why the library can no longer be called (its process is gone), or None."""
        return self.child.dead

    def describe(self, code: int) -> str:
        """The library's text for ``code`` (our own words where it has none)."""
        return str(self.child.request("ZMC_GetErrcodeDescription", {"op": "describe", "code": int(code)},
                                      call_limit(self.timeout_ms)))

    def make_zpj(self, basfile: str | os.PathLike[str]) -> None:
        """``ZMC_MakeOneFileZpj`` on ``basfile`` as a download makes it (no controller); raises
        the library's error (a name over 25 bytes: 20013, another ending: 20011) or
        :class:`ZmotionError` when the basdir it hands back is not the file's folder."""
        self.child.request("ZMC_MakeOneFileZpj", {"op": "probe", "basfile": os.fspath(basfile)},
                           call_limit(self.timeout_ms))

    def pack(self, basfile: Path, zarfile: Path) -> None:
        """Pack offline (``ZMC_MakeOneFileZpj`` + ``ZMC_MakeZar2``) into ``zarfile``."""
        self.child.request("ZMC_MakeZar2", {"op": "pack", "basfile": str(basfile), "zarfile": str(zarfile)},
                           DOWNLOAD_LIMIT_S)

    def _open(self, call: str, req: dict[str, Any], name: str) -> "RemoteConnection":
        got = self.child.request(call, req, OPEN_LIMIT_S)
        return RemoteConnection(self, int(got["h"]), str(got.get("name", name)))

    def open_com(self, comid: int, baud: int | None = None) -> "RemoteConnection":
        """``ZMC_SetComDefaultBaud`` (when ``baud`` is given) + ``ZMC_OpenCom(comid)``."""
        self.require("ZMC_OpenCom")
        if baud is not None:
            self.require("ZMC_SetComDefaultBaud")
        return self._open("ZMC_OpenCom", {"op": "open_com", "comid": int(comid), "baud": baud}, f"COM {comid}")

    def open_eth(self, ip: str) -> "RemoteConnection":
        """``ZMC_OpenEth(ip)`` (port 502)."""
        self.require("ZMC_OpenEth")
        return self._open("ZMC_OpenEth", {"op": "open_eth", "ip": str(ip)}, str(ip))


#: The call a connection method makes, for messages.
_CALL_NAMES = {"execute": "ZMC_Execute", "direct": "ZMC_DirectCommand", "read_message": "ZMC_ReadMessage",
               "state": "ZMC_GetState", "resume": "ZMC_Resume", "pause": "ZMC_Pause", "stop": "ZMC_Stop",
               "set_timeout": "ZMC_SetTimeOut", "bas_down": "download", "get4x": "ZMC_Modbus_Get4x",
               "set4x": "ZMC_Modbus_Set4x"}


class RemoteConnection(HandleNotes):
    """An open controller handle in the library's process. A context manager (``ZMC_Close``)."""

    def __init__(self, lib: RemoteLibrary, hid: int, name: str) -> None:
        super().__init__(name)
        self.z, self.hid = lib, hid
        self.open = True

    def _call(self, method: str, *args: Any, limit: float | None = None, call: str | None = None) -> Any:
        call = call or _CALL_NAMES[method]
        if not self.open:
            raise ZmotionError(call, 30002, "the connection is closed")
        got = self.z.child.request(call, {"op": "conn", "h": self.hid, "method": method, "args": list(args)},
                                   call_limit(self.z.timeout_ms) if limit is None else limit)
        self.z.timeout_ms = int(got.get("timeout_ms", self.z.timeout_ms))
        return got

    def close(self) -> None:
        """``ZMC_Close``; safe to call twice. When the library's process is gone, the system has
        closed its sockets and ports with it (``closed_with`` says so)."""
        if not self.open:
            return
        self.open = False
        if self.z.child.dead is not None:
            self.closed_with = f"not called: {self.z.child.dead}"
            return
        try:
            got = self.z.child.request("ZMC_Close", {"op": "close", "h": self.hid}, call_limit(self.z.timeout_ms))
            self.closed_with = got.get("closed_with")
        except ZmotionError as exc:
            self.closed_with = str(exc)

    def set_timeout(self, ms: int) -> None:
        """``ZMC_SetTimeOut`` (when exported): the reply timeout of every later call, ms."""
        if not self.z.has("ZMC_SetTimeOut"):
            self.z.timeout_ms = max(self.z.timeout_ms, int(ms))
            return
        self._call("set_timeout", int(ms))

    def execute(self, cmd: str, wait_ms: int | None = None) -> str:
        """``ZMC_Execute``: an online command's reply text."""
        wait = self.z.timeout_ms if wait_ms is None else int(wait_ms)
        return str(self._call("execute", cmd, wait_ms, limit=call_limit(max(self.z.timeout_ms, wait)))["value"])

    def direct(self, cmd: str) -> str:
        """``ZMC_DirectCommand`` (``ZMC_Execute`` when not exported)."""
        return str(self._call("direct", cmd)["value"])

    def read_message(self) -> str:
        """``ZMC_ReadMessage``: what the program PRINTed since the last call (maybe "")."""
        return str(self._call("read_message")["value"])

    def state(self) -> int:
        """``ZMC_GetState`` (see :data:`hil.zmotion.binding.STATE_NAMES`)."""
        return int(self._call("state")["value"])

    def resume(self) -> None:
        """``ZMC_Resume``."""
        self._call("resume")

    def pause(self) -> None:
        """``ZMC_Pause``."""
        self.z.require("ZMC_Pause")
        self._call("pause")

    def stop(self) -> None:
        """``ZMC_Stop``."""
        self.z.require("ZMC_Stop")
        self._call("stop")

    def bas_down(self, basfile: str | os.PathLike[str], rom: bool = False) -> None:
        """Download a staged ``.bas`` (:mod:`hil.zmotion.packing`) as ``ZAux_BasDown`` does, then
        ``ZMC_Resume`` (within :data:`DOWNLOAD_LIMIT_S`)."""
        down = "ZMC_MakeZarAndDown2" if rom else "ZMC_MakeZarAndRamRun2"
        self.z.require(down)
        got = self._call("bas_down", os.fspath(basfile), bool(rom), limit=DOWNLOAD_LIMIT_S,
                         call=f"the download (ZMC_MakeOneFileZpj, {down}, ZMC_Resume)")
        self.resume_error = got.get("resume_error")
        self.stale_lines = int(got.get("stale_lines") or 0)

    def get4x(self, start: int, count: int) -> list[int]:
        """``ZMC_Modbus_Get4x``: ``count`` holding registers from ``start``."""
        self.z.require("ZMC_Modbus_Get4x")
        return [int(v) for v in self._call("get4x", int(start), int(count))["value"]]

    def set4x(self, start: int, values: list[int]) -> None:
        """``ZMC_Modbus_Set4x``: write holding registers from ``start``."""
        self.z.require("ZMC_Modbus_Set4x")
        self._call("set4x", int(start), [int(v) for v in values])


def load(path: str | os.PathLike[str] | None = None, *, probe: bool = True) -> RemoteLibrary:
    """:func:`hil.zmotion.binding.locate` (``--zmotion-lib`` value, or None for ``$ZMOTION_LIB``),
    then load it in a supervised child process and check that it packs (``probe``)."""
    return RemoteLibrary(locate(path), probe=probe)
