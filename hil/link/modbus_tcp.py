"""The simulated controller as a Modbus TCP slave on a loopback port (``sim serve --modbus-tcp``).

One thread runs a :mod:`selectors` loop (epoll on Linux: no ``select`` limit of 1024
descriptors) over the listening socket and every client. Sockets are non-blocking and each
client has its own send buffer, so a client that sends but never reads only fills its own
buffer: past :data:`MAX_PENDING_OUT` bytes the server stops reading that client's requests
(back-pressure) and keeps serving everyone else. Each loop round answers at most
:data:`FRAMES_PER_ROUND` requests per client (the rest wait in its receive buffer, at most
:data:`MAX_PENDING_IN` bytes), so a client that pipelines thousands of requests gets its turn
like one that sends one at a time, not the whole server. At most ``max_clients`` connections are served
at once; a further one is accepted and closed at once (the refusal; it is counted in
``refused``). Requests are answered by :class:`~hil.link.modbus_slave.ModbusTcpSlave` (a
response or a Modbus exception response for every request).

The loop never lets an error pass silently: an error in one client's handling closes that
client; anything else ends the loop with :attr:`ModbusTcpServer.error` set and
:attr:`ModbusTcpServer.alive` false, which ``sim serve`` reports and exits on.
"""

from __future__ import annotations

import errno
import selectors
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from .errors import LinkError
from .modbus_slave import ModbusTcpSlave

#: Connections served at once by default; one more is refused.
MAX_CLIENTS = 64
#: Bytes of unread responses one client may have queued before its requests stop being read.
MAX_PENDING_OUT = 64 * 1024
#: Bytes of unanswered request data kept per client (a few whole MBAP frames).
MAX_PENDING_IN = 4 * 1024
#: Requests answered per client per loop round.
FRAMES_PER_ROUND = 4
#: Kernel send buffer per client, bytes (small, so that back-pressure on a non-reader starts soon).
KERNEL_SEND_BUFFER = 64 * 1024


@dataclass
class _Client:
    sock: socket.socket
    rx: bytearray = field(default_factory=bytearray)
    tx: bytearray = field(default_factory=bytearray)


class ModbusTcpServer:
    """Serves the simulated controller as a Modbus TCP slave (station address = the server's
    ``unit``) to up to ``max_clients`` clients at once. It shares the controller, its lock and
    its clock with the other transports of the same :class:`~hil.link.server.LinkServer`."""

    poll_interval = 0.005  #: s, longest sleep of the loop while idle

    def __init__(self, server: Any, port: int = 0, host: str = "127.0.0.1",
                 max_clients: int = MAX_CLIENTS) -> None:
        self.server = server
        self.slave = ModbusTcpSlave(server.context)
        self.max_clients = int(max_clients)
        try:
            self.sock = socket.create_server((host, port), backlog=128)
        except OSError as exc:
            raise LinkError(f"cannot serve Modbus TCP on {host}:{port}: {exc.strerror or exc}; give another "
                            "--modbus-tcp PORT (0 = any free port)") from None
        self.sock.setblocking(False)
        self.host, self.port = self.sock.getsockname()[:2]
        self.refused = 0    #: connections refused because max_clients were being served
        self.dropped = 0    #: connections closed because their byte stream lost its framing
        self._clients: dict[int, _Client] = {}
        self._backlog: set[int] = set()  #: clients with whole requests still waiting in their buffer
        self._sel = selectors.DefaultSelector()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> "ModbusTcpServer":
        self._sel.register(self.sock, selectors.EVENT_READ)
        self._thread = threading.Thread(target=self._run, name=f"zmcsim-modbus-tcp {self.port}", daemon=True)
        self._thread.start()
        return self

    @property
    def alive(self) -> bool:
        """True while the serving thread runs."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def clients(self) -> int:
        """Connections being served now."""
        return len(self._clients)

    def stop(self) -> None:
        """Stop serving and close every connection."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5)
        else:
            self.sock.close()

    def __enter__(self) -> "ModbusTcpServer":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()

    # ------------------------------------------------------------------ the loop
    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                events = self._sel.select(0 if self._backlog else self.poll_interval)
                self.server.advance(time.monotonic())
                for key, mask in events:
                    if key.fileobj is self.sock:
                        self._accept()
                    else:
                        self._service(key.fileobj, mask)
                for fd in list(self._backlog):
                    c = self._clients.get(fd)
                    if c is not None:
                        self._service(c.sock, 0)
        except BaseException as exc:  # noqa: BLE001 - reported through .error / .alive
            self.error = exc
        finally:
            for c in list(self._clients.values()):
                self._close(c)
            self._sel.close()
            self.sock.close()

    def _accept(self) -> None:
        """Accept every waiting connection; refuse those beyond ``max_clients``."""
        for _ in range(128):
            try:
                conn, _ = self.sock.accept()
            except BlockingIOError:
                return
            except OSError as exc:  # out of descriptors: leave them waiting, retry on the next round
                if exc.errno in (errno.EMFILE, errno.ENFILE, errno.ENOBUFS, errno.ENOMEM):
                    time.sleep(self.poll_interval)
                    return
                raise
            if len(self._clients) >= self.max_clients:
                self.refused += 1
                conn.close()
                continue
            conn.setblocking(False)
            conn.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, KERNEL_SEND_BUFFER)
            self._clients[conn.fileno()] = _Client(conn)
            self._sel.register(conn, selectors.EVENT_READ)

    def _service(self, sock: Any, mask: int) -> None:
        c = self._clients.get(sock.fileno())
        if c is None:
            return
        try:
            if mask & selectors.EVENT_WRITE:
                self._flush(c)
            if mask & selectors.EVENT_READ and len(c.rx) < MAX_PENDING_IN:
                data = c.sock.recv(MAX_PENDING_IN - len(c.rx))
                if not data:
                    self._close(c)
                    return
                c.rx += data
            if not self._answer(c):
                self.dropped += 1
                self._close(c)
                return
            self._rearm(c)
        except OSError:  # reset by the peer, broken pipe: that client only
            self._close(c)

    def _answer(self, c: _Client) -> bool:
        """Answer up to FRAMES_PER_ROUND of ``c``'s requests (while its replies fit); False when its
        stream lost its framing. A client with whole requests left stays in the backlog."""
        if len(c.tx) < MAX_PENDING_OUT:
            reply = self.slave.feed(c.rx, self.server.lock, FRAMES_PER_ROUND)
            if reply is None:
                return False
            c.tx += reply
            self._flush(c)
        fd = c.sock.fileno()
        if len(c.tx) < MAX_PENDING_OUT and self.slave.has_frame(c.rx):
            self._backlog.add(fd)
        else:
            self._backlog.discard(fd)
        return True

    def _flush(self, c: _Client) -> None:
        if c.tx:
            try:
                sent = c.sock.send(c.tx)
            except BlockingIOError:
                sent = 0
            del c.tx[:sent]

    def _rearm(self, c: _Client) -> None:
        """Read while the client's queued responses and requests are below their caps; write while
        responses wait. A client that fills both caps is left alone until it reads."""
        read = len(c.tx) < MAX_PENDING_OUT and len(c.rx) < MAX_PENDING_IN
        want = (selectors.EVENT_READ if read else 0) | (selectors.EVENT_WRITE if c.tx else 0)
        self._sel.modify(c.sock, want or selectors.EVENT_WRITE)  # (nothing wanted: it is in the backlog)

    def _close(self, c: _Client) -> None:
        self._backlog.discard(c.sock.fileno())
        self._clients.pop(c.sock.fileno(), None)
        try:
            self._sel.unregister(c.sock)
        except (KeyError, ValueError):
            pass
        c.sock.close()
