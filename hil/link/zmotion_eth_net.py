"""The sockets of the virtual ZMC432's Ethernet port: UDP and TCP on ADDR:502 (``sim serve
--zmotion-eth ADDR``), driving :mod:`hil.link.zmotion_eth` (the protocol, which does no I/O).

One thread serves everything with ``select``: the UDP socket (the 192k library build; one
session per peer address), the TCP listener and every TCP connection (the 538k build; one
session per connection). All sessions share one :class:`~hil.link.server.LinkServer`, its lock
and its clock, so this port serves the same simulated controller as ``--tcp``/``--pty`` and
``--modbus-tcp`` of the same ``sim serve``.

Bounds: at most ``max_clients`` sessions (TCP connections and UDP peers together; one more TCP
client is accepted and closed at once, one more UDP peer is not answered); a session that sends
nothing for ``idle_timeout`` seconds is dropped (the library sends a heartbeat every 5 s, so a
live client never is); a reply that does not fit the connection's kernel send buffer at once
(a client that stopped reading hundreds of kilobytes ago) closes that connection, so no client
can stall the others; a request that breaks the protocol closes its connection. No client can stop the
server: an error in one session closes that session and is counted in :attr:`stats`.
"""

from __future__ import annotations

import ipaddress
import select
import socket
import threading
import time
from typing import Any

from codegen.checks import show_value
from codegen.errors import ParameterError

from .server import LinkServer
from .zmotion_eth import MAX_REQUEST, EthSession, ZmotionEthService

__all__ = ["ZMOTION_PORT", "ZmotionEthServer", "parse_address", "serve"]

#: The port the vendor library always uses (it cannot be changed in ZMC_OpenEth).
ZMOTION_PORT = 502


class ZmotionEthServer:
    """Serves the Zmotion Ethernet protocol on ``host:port`` (UDP and TCP, same port number;
    ``port=0`` picks a free one, for tests). ``start()`` / ``stop()`` or use as a context manager."""

    poll_interval = 0.005  #: s, longest sleep of the loop while idle

    def __init__(self, server: LinkServer, host: str = "127.0.0.1", port: int = ZMOTION_PORT, *,
                 max_clients: int = 16, idle_timeout: float = 20.0) -> None:
        self.service = ZmotionEthService(server)
        self.server = server
        self.max_clients = int(max_clients)
        self.idle_timeout = float(idle_timeout)
        self.tcp, self.udp = _bind_pair(host, port)
        self.host, self.port = self.tcp.getsockname()[:2]
        self._tcp_sessions: dict[socket.socket, EthSession] = {}
        self._udp_sessions: dict[Any, EthSession] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None
        self.stats: dict[str, int] = {"tcp_refused": 0, "udp_refused": 0, "dropped_idle": 0,
                                      "closed_protocol": 0, "closed_unread": 0, "session_errors": 0}

    @property
    def sessions(self) -> int:
        """Sessions open now (TCP connections + UDP peers)."""
        return len(self._tcp_sessions) + len(self._udp_sessions)

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> "ZmotionEthServer":
        self._thread = threading.Thread(target=self._run, name=f"zmotion-eth {self.host}:{self.port}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving, close every connection and both sockets."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5)
        else:
            self._close_all()

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def __enter__(self) -> "ZmotionEthServer":
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.stop()

    # ------------------------------------------------------------------ loop
    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                ready, _, _ = select.select([self.udp, self.tcp, *self._tcp_sessions], [], [], self.poll_interval)
                now = time.monotonic()
                self.server.advance(now)
                for s in ready:
                    if s is self.udp:
                        self._datagram(now)
                    elif s is self.tcp:
                        self._accept(now)
                    else:
                        self._receive(s, now)
                self._expire(now)
        except BaseException as exc:  # pragma: no cover - reported by the caller
            self.error = exc
        finally:
            self._close_all()

    def _datagram(self, now: float) -> None:
        try:
            data, peer = self.udp.recvfrom(MAX_REQUEST + 1)
        except OSError:
            return
        sess = self._udp_sessions.get(peer)
        if sess is None:
            if self.sessions >= self.max_clients:
                self.stats["udp_refused"] += 1
                return
            sess = self._udp_sessions[peer] = self.service.session("udp", now)
        reply = self._guarded(sess, lambda: sess.datagram(data, now))
        if reply:
            try:
                self.udp.sendto(reply, peer)
            except OSError:
                pass
        if sess.closed is not None:
            self.stats["closed_protocol"] += 1
            sess.closed = None  # a UDP peer has no connection to close: it just got no reply

    def _accept(self, now: float) -> None:
        try:
            conn, _ = self.tcp.accept()
        except OSError:
            return
        if self.sessions >= self.max_clients:
            self.stats["tcp_refused"] += 1
            conn.close()
            return
        conn.setblocking(False)
        self._tcp_sessions[conn] = self.service.session("tcp", now)

    def _receive(self, conn: socket.socket, now: float) -> None:
        sess = self._tcp_sessions[conn]
        try:
            data = conn.recv(4096)
        except OSError:
            data = b""
        if not data:  # the client closed or vanished
            self._drop(conn)
            return
        reply = self._guarded(sess, lambda: sess.feed(data, now))
        if reply and not _send_now(conn, reply):
            self.stats["closed_unread"] += 1
            self._drop(conn)
            return
        if sess.closed is not None:
            self.stats["closed_protocol"] += 1
            self._drop(conn)

    def _guarded(self, sess: EthSession, work: Any) -> bytes:
        try:
            return work()
        except Exception as exc:  # a bug must not stop the server: end this session only
            self.stats["session_errors"] += 1
            sess.closed = f"internal error: {type(exc).__name__}: {exc}"
            return b""

    def _expire(self, now: float) -> None:
        limit = now - self.idle_timeout
        for conn in [c for c, s in self._tcp_sessions.items() if s.last_rx < limit]:
            self.stats["dropped_idle"] += 1
            self._drop(conn)
        for peer in [p for p, s in self._udp_sessions.items() if s.last_rx < limit]:
            self.stats["dropped_idle"] += 1
            del self._udp_sessions[peer]

    def _drop(self, conn: socket.socket) -> None:
        self._tcp_sessions.pop(conn, None)
        try:
            conn.close()
        except OSError:
            pass

    def _close_all(self) -> None:
        for conn in list(self._tcp_sessions):
            self._drop(conn)
        self._udp_sessions.clear()
        for s in (self.tcp, self.udp):
            try:
                s.close()
            except OSError:
                pass


def _send_now(conn: socket.socket, data: bytes) -> bool:
    """Send ``data`` on a non-blocking socket without waiting; False if it did not all go."""
    try:
        return conn.send(data) == len(data)
    except OSError:
        return False


def parse_address(text: str) -> str:
    """The IPv4 address ``text`` names (``--zmotion-eth ADDR``). Raises ParameterError."""
    try:
        return str(ipaddress.IPv4Address(text.strip()))
    except ValueError:
        raise ParameterError(f"--zmotion-eth: {show_value(text)} is not an IPv4 address "
                             "(the library dials ADDR:502; e.g. 127.0.0.1)") from None


def serve(server: LinkServer, address: str, port: int = ZMOTION_PORT, **kw: Any) -> ZmotionEthServer:
    """Start serving ``server`` on ``address:port`` (UDP and TCP). Raises ParameterError with the
    reason when the address cannot be bound (port 502 is privileged: root, or a private
    network namespace as from ``unshare -rn``)."""
    host = parse_address(address)
    try:
        return ZmotionEthServer(server, host, port, **kw).start()
    except OSError as exc:
        raise ParameterError(f"--zmotion-eth: cannot listen on {host}:{port} (UDP and TCP): "
                             f"{exc.strerror or exc}; port 502 needs root, or run in a private "
                             "network namespace (unshare -rn)") from None


def _bind_pair(host: str, port: int) -> tuple[socket.socket, socket.socket]:
    """A TCP listener and a UDP socket on the same ``host:port`` (a free port number for both
    when ``port`` is 0). Raises OSError when the address cannot be bound."""
    for _attempt in range(20 if port == 0 else 1):
        tcp = socket.create_server((host, port), backlog=16)
        udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            udp.bind((host, tcp.getsockname()[1]))
        except OSError:
            tcp.close()
            udp.close()
            if port:
                raise
            continue
        tcp.setblocking(False)
        udp.setblocking(False)
        return tcp, udp
    raise OSError(f"no port free for both UDP and TCP on {host}")
