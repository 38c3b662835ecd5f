"""The simulated controller behind the vendor library's door: the server of the fake
``libzmotion.so`` (a test double, ``tests/fake_zmotion/fake_zmotion.c``).

The fake library exports the ``ZMC_*`` calls with the vendor's signatures and sends each
call over a loopback TCP socket to :class:`ZmotionDoor`, which runs it on a
:class:`~hil.link.server.LinkServer` (the same simulated controller ``sim serve`` serves):
downloads load and start the program, ``ZMC_Execute`` runs online commands (``?*max``
included), ``ZMC_ReadMessage`` returns the program's PRINT output, ``ZMC_GetState`` its
state (100 after a run-time error), ``ZMC_Modbus_Get4x`` reads the Modbus map. Wire format:
docs/protocol.md, "The fake libzmotion.so". It is ours, not the vendor's protocol.

**Clock.** The door moves simulated time by ``ms_per_call`` simulated milliseconds at every
call (default 1 ms, about a serial round trip), not with wall time, so a test's outcome does
not depend on how loaded the machine is. ``wall_speed`` > 0 also lets time run with the wall
clock (simulated seconds per wall second), as ``sim serve`` does.

**Faults** (:class:`DoorFaults`, also parsed from ``ZMOTION_FAKE_FAULTS``-style text):
``open=CODE`` (ZMC_OpenCom/OpenEth fail), ``download=CODE`` (the download call fails, nothing
loaded), ``state=N`` (ZMC_GetState reports N), ``banner=bad`` (the banner's sha256 is
altered on its way to the host), ``table=INDEX:DELTA`` (TABLE(INDEX) changes by DELTA
before the host reads it back), ``max_NAME=V`` (``?*max`` reports V for NAME), ``dpos_axes=N``
(``?*DPOS`` answers only its first N values: a controller that reports fewer axes than the
program drives).
"""

from __future__ import annotations

import re
import select
import socket
import struct
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from .server import LinkServer, _basic_error

#: Result codes the door returns (the fake library's table gives their text).
ERR_OK = 0
ERR_SYNTAX = 2001
ERR_UNKNOWN_NAME = 2033
ERR_NOT_ONLINE = 2082
ERR_DOWNLOAD_REFUSED = 20031  #: the real library's "Controller is Locked."
ERR_OPEN_REFUSED = 20005      #: the real library's "Connect too many."
ERR_BAD_CALL = 30002

_SHA = re.compile(rb"sha256=([0-9a-fA-F]{64})")


@dataclass
class DoorFaults:
    """Faults the door injects (see module doc). Zero / None = no fault."""

    open_error: int = 0
    download_error: int = 0
    state: int | None = None
    bad_banner: bool = False
    table_poke: tuple[int, float] | None = None
    max_override: dict[str, int] = field(default_factory=dict)
    dpos_axes: int | None = None

    @classmethod
    def parse(cls, spec: str | None) -> "DoorFaults":
        """``open=20005,download=20031,state=0,banner=bad,table=17:1,max_table=100``."""
        f = cls()
        for part in (spec or "").split(","):
            part = part.strip()
            if not part:
                continue
            key, sep, val = part.partition("=")
            if not sep:
                raise ValueError(f"fault {part!r}: expected NAME=VALUE")
            key = key.strip().lower()
            if key == "open":
                f.open_error = int(val)
            elif key == "download":
                f.download_error = int(val)
            elif key == "state":
                f.state = int(val)
            elif key == "banner":
                f.bad_banner = val.strip().lower() in ("bad", "1", "yes")
            elif key == "table":
                i, _, d = val.partition(":")
                f.table_poke = (int(i), float(d or 1))
            elif key == "dpos_axes":
                f.dpos_axes = int(val)
            elif key.startswith("max_"):
                f.max_override[key] = int(val)
            else:
                raise ValueError(f"unknown fault {key!r} (open, download, state, banner, table, dpos_axes, max_NAME)")
        return f


def _u32(b: bytes, o: int) -> int:
    return struct.unpack_from(">I", b, o)[0]


def _fields(body: bytes) -> list[bytes]:
    out, o = [], 0
    while o < len(body):
        n = _u32(body, o)
        out.append(body[o + 4:o + 4 + n])
        o += 4 + n
    return out


def _recv_exact(sock: socket.socket, n: int) -> bytes | None:
    buf = bytearray()
    while len(buf) < n:
        try:
            chunk = sock.recv(n - len(buf))
        except OSError:
            return None
        if not chunk:
            return None
        buf += chunk
    return bytes(buf)


class ZmotionDoor:
    """Serves the fake library's calls on ``127.0.0.1:port`` against ``server``'s controller.

    Attributes for tests: ``opens`` (list of (kind, where, settings) per ZMC_Open*),
    ``calls`` (call names in order), ``downloads`` (list of (mode, name, bytes)).
    """

    def __init__(self, server: LinkServer | None = None, *, port: int = 0, host: str = "127.0.0.1",
                 ms_per_call: float = 1.0, wall_speed: float = 0.0,
                 faults: DoorFaults | None = None) -> None:
        self.server = server if server is not None else LinkServer()
        self.faults = faults or DoorFaults()
        self.server.max_override.update(self.faults.max_override)
        self.ms_per_call = float(ms_per_call)
        self.wall_speed = float(wall_speed)
        self.vnow = 0.0
        self._wall0 = time.monotonic()
        self.sock = socket.create_server((host, port))
        self.host, self.port = self.sock.getsockname()[:2]
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._poked = False
        self.opens: list[tuple[str, str, str]] = []
        self.calls: list[str] = []
        self.downloads: list[tuple[str, str, bytes]] = []
        self.error: BaseException | None = None

    @property
    def address(self) -> str:
        """The value for ``ZMOTION_FAKE_ADDR``."""
        return f"{self.host}:{self.port}"

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> "ZmotionDoor":
        self._thread = threading.Thread(target=self._serve, name=f"zmotion-door {self.port}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        try:
            self.sock.close()
        except OSError:
            pass
        if self._thread is not None:
            self._thread.join(timeout=5)

    def __enter__(self) -> "ZmotionDoor":
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.stop()

    def _serve(self) -> None:
        self.sock.settimeout(0.05)
        while not self._stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except (TimeoutError, socket.timeout):
                continue
            except OSError:
                break
            conn.settimeout(None)
            threading.Thread(target=self._client, args=(conn,), daemon=True).start()

    def _client(self, conn: socket.socket) -> None:
        try:
            while not self._stop.is_set():
                r, _, _ = select.select([conn], [], [], 0.05)
                if not r:
                    continue
                head = _recv_exact(conn, 4)
                if head is None:
                    return
                body = _recv_exact(conn, _u32(head, 0))
                if body is None:
                    return
                f = _fields(body)
                code, payload = self._call(f)
                conn.sendall(struct.pack(">iI", code, len(payload)) + payload)
                if f and f[0] == b"CLOSE":
                    return
        except BaseException as exc:  # pragma: no cover - kept for the test to report
            self.error = exc
        finally:
            conn.close()

    # ------------------------------------------------------------------ calls
    def _tick(self) -> float:
        """Advance the clock for one call; returns the door's ``now``."""
        self.vnow += self.ms_per_call / 1000.0
        if self.wall_speed > 0:
            self.vnow = max(self.vnow, (time.monotonic() - self._wall0) * self.wall_speed)
        self.server.advance(self.vnow)
        return self.vnow

    def _call(self, f: list[bytes]) -> tuple[int, bytes]:
        if not f:
            return ERR_BAD_CALL, b""
        name = f[0].decode("ascii", "replace")
        self.calls.append(name)
        now = self._tick()
        srv = self.server
        try:
            if name == "OPEN":
                self.opens.append(tuple(x.decode("utf-8", "replace") for x in f[1:4]))  # type: ignore[arg-type]
                return (self.faults.open_error or ERR_OK), b""
            if name == "CLOSE":
                return ERR_OK, b""
            if name in ("EXEC", "DIRECT"):
                return self._exec(f[1].decode("gb18030", "replace"))
            if name == "READMSG":
                limit = int(f[1])
                out = srv.read_messages(limit)
                if self.faults.bad_banner:
                    out = _SHA.sub(lambda m: b"sha256=" + bytes(reversed(m.group(1))), out)
                return ERR_OK, out
            if name == "STATE":
                st = srv.state() if self.faults.state is None else self.faults.state
                return ERR_OK, bytes([st & 0xFF])
            if name == "RESUME":
                srv.resume(now)
                return ERR_OK, b""
            if name == "PAUSE":
                srv.pause(now)
                return ERR_OK, b""
            if name == "STOP":
                with srv.lock:
                    srv._stop()
                return ERR_OK, b""
            if name == "DOWN":
                return self._download(f[1].decode(), f[2].decode("utf-8", "replace"), f[3], now)
            if name == "GET4X":
                start, n = int(f[1]), int(f[2])
                with srv.lock:
                    regs = srv.context.read_registers(start, n)
                return ERR_OK, struct.pack(f">{n}H", *regs)
            if name == "SET4X":
                start = int(f[1])
                raw = f[2]
                vals = list(struct.unpack(f">{len(raw) // 2}H", raw))
                with srv.lock:
                    srv.context.write_registers(start, vals)
                return ERR_OK, b""
        except Exception as exc:  # never let one call kill the door
            return ERR_BAD_CALL, str(exc).encode("utf-8", "replace")
        return ERR_BAD_CALL, f"unknown call {name}".encode()

    def _exec(self, cmd: str) -> tuple[int, bytes]:
        srv = self.server
        if self.faults.table_poke is not None and not self._poked and "TABLE(" in cmd.upper():
            i, d = self.faults.table_poke
            with srv.lock:
                srv.c.table[i] = srv.c.table[i] + d
            self._poked = True
        try:
            text = srv.online(cmd)
        except _basic_error() as exc:
            msg = str(exc)
            low = msg.lower()
            code = ERR_UNKNOWN_NAME if "unknown" in low else ERR_NOT_ONLINE if "online" in low else ERR_SYNTAX
            return code, msg.encode("utf-8", "replace")
        if self.faults.dpos_axes is not None and cmd.strip().upper() == "?*DPOS":
            text = " ".join(text.split()[:self.faults.dpos_axes])
        return ERR_OK, text.encode("gb18030", "replace")

    def _download(self, mode: str, name: str, data: bytes, now: float) -> tuple[int, bytes]:
        srv = self.server
        self.downloads.append((mode, name, data))
        if self.faults.download_error:
            return self.faults.download_error, b""
        with srv.lock:
            if srv.c.running:
                srv._stop()
            srv.filename = name
            try:
                text = data.decode("gb18030")
            except UnicodeDecodeError:
                text = None
            try:
                if text is None:
                    raise _basic_error()(name, 1, 1, "not GBK/ASCII text")
                srv.load_program(text, run=(mode == "ram"), autorun=(mode == "rom"), now=now)
                if mode == "rom":  # stored; ZMC_Resume (as ZAux_BasDown calls it) starts it
                    srv._stop()
            except _basic_error() as exc:
                # like the controller: the download itself succeeds, the error shows in the state
                # and the messages afterwards (there is no syntax check on the PC side)
                srv.task_error = str(exc)
                srv._msg += f"error: {exc}\r\n".encode("utf-8", "replace")
        return ERR_OK, b""
