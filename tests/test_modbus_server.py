"""The Modbus slave and `sim serve`'s Modbus TCP server survive hostile clients (issue 18, item 2).

Every request to our unit gets a response or a Modbus exception response, whatever its function
code; connections are capped; descriptors past 1024 work; a client that never reads does not
stall others; a dead serving thread ends `sim serve` with exit 1. Plus a deterministic Modbus
fuzz over every function code, on TCP and on RTU.
"""

from __future__ import annotations

import logging
import random
import resource
import socket
import struct
import threading
import time

import pytest
from pymodbus.framer import FramerRTU

from hil.link import modbus_slave
from hil.link.modbus_slave import SUPPORTED_FC, ModbusSlave, ModbusTcpSlave, RegisterContext, bound_pymodbus_log
from hil.link.modbus_tcp import ModbusTcpServer
from hil.link.server import LinkServer

from link_support import entry_run

ILLEGAL_FUNCTION = 1


def _crc(body: bytes) -> bytes:
    return FramerRTU.compute_CRC(body).to_bytes(2, "big")


def _mbap(tid: int, body: bytes, unit: int = 1) -> bytes:
    return struct.pack(">HHHB", tid, 0, len(body) + 1, unit) + body


_pending: dict[int, bytes] = {}  # bytes received past the last frame, per socket


def _recv_frame(sock: socket.socket, timeout: float = 2.0) -> bytes:
    """One whole MBAP frame (header included); bytes of the next frames are kept for the next call."""
    sock.settimeout(timeout)
    buf = _pending.pop(sock.fileno(), b"")
    while len(buf) < 6 or len(buf) < 6 + int.from_bytes(buf[4:6], "big"):
        chunk = sock.recv(65536)
        if not chunk:
            raise ConnectionError(f"closed after {buf!r}")
        buf += chunk
    size = 6 + int.from_bytes(buf[4:6], "big")
    if len(buf) > size:
        _pending[sock.fileno()] = buf[size:]
    return buf[:size]


def _read_hr(sock: socket.socket, tid: int, reg: int = 0) -> bytes:
    sock.sendall(_mbap(tid, struct.pack(">BHH", 3, reg, 1)))
    return _recv_frame(sock)


@pytest.fixture
def mtcp():
    server = LinkServer()
    with ModbusTcpServer(server, max_clients=8).start() as ep:
        yield ep


def _connect(ep: ModbusTcpServer) -> socket.socket:
    s = socket.create_connection((ep.host, ep.port), timeout=2.0)
    _pending.pop(s.fileno(), None)
    return s


# ------------------------------------------------------------------ every function code
@pytest.mark.parametrize("fc", [0x80, 0x81, 0x83, 0xFF, 0x2B, 0x63, 7, 17, 20, 24])
def test_unsupported_function_code_gets_illegal_function_over_tcp(mtcp, fc):
    with _connect(mtcp) as s:
        s.sendall(_mbap(0x1234, bytes([fc, 0, 0x99, 0, 1])))
        reply = _recv_frame(s)
        assert reply[:2] == b"\x12\x34" and reply[7] == (fc | 0x80) and reply[8] == ILLEGAL_FUNCTION
        assert _read_hr(s, 7)[7] == 3  # the server lives on and still answers
    assert mtcp.alive


@pytest.mark.parametrize("sub", [0, 1, 0x99, 0xFFFF])
def test_diagnostics_with_any_sub_function_gets_an_exception_response(mtcp, sub):
    with _connect(mtcp) as s:
        s.sendall(_mbap(5, struct.pack(">BHH", 8, sub, 0)))
        reply = _recv_frame(s)
        assert reply[7:9] == bytes([0x88, ILLEGAL_FUNCTION])
    assert mtcp.alive


def test_undecodable_body_of_a_supported_code_gets_illegal_data_value():
    slave = ModbusTcpSlave(LinkServer().context)
    out = slave.feed(bytearray(_mbap(9, bytes([16, 0, 0, 0, 2, 9, 1]))), threading.Lock())  # byte count lies
    assert out[7] == 0x90 and out[8] == 3


def test_request_that_raises_while_executing_gets_slave_device_failure():
    ctx = LinkServer().context

    def broken() -> None:
        raise RuntimeError("datastore broke")

    ctx._ctl = broken
    out = ModbusTcpSlave(ctx).feed(bytearray(_mbap(1, struct.pack(">BHH", 3, 0, 1))), threading.Lock())
    assert out[7:9] == bytes([0x83, 4])


def test_mbap_length_beyond_254_closes_only_that_connection(mtcp):
    with _connect(mtcp) as bad, _connect(mtcp) as good:
        bad.sendall(struct.pack(">HHHB", 1, 0, 4000, 1) + b"\x03" * 20)
        bad.settimeout(2.0)
        assert bad.recv(100) == b""
        assert _read_hr(good, 2)[7] == 3
    assert mtcp.dropped == 1


# ------------------------------------------------------------------ capacity and fairness
def test_connections_past_the_cap_are_refused_and_the_others_served(mtcp):
    socks = [_connect(mtcp) for _ in range(8)]
    try:
        for i, s in enumerate(socks):
            assert _read_hr(s, i)[7] == 3
        extra = _connect(mtcp)
        extra.settimeout(2.0)
        assert extra.recv(10) == b""  # accepted and closed at once: the refusal
        extra.close()
        assert mtcp.refused == 1
        assert _read_hr(socks[0], 99)[7] == 3
    finally:
        for s in socks:
            s.close()


def test_descriptors_past_1024_are_served():
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    assert hard >= 1400, f"this test needs RLIMIT_NOFILE >= 1400 (hard limit {hard})"
    resource.setrlimit(resource.RLIMIT_NOFILE, (max(soft, 1400), hard))
    fillers = [socket.socket() for _ in range(1030)]  # push the server's next descriptors past 1024
    try:
        with ModbusTcpServer(LinkServer(), max_clients=16).start() as ep:
            with _connect(ep) as s:
                assert s.fileno() > 1024
                assert _read_hr(s, 1)[7] == 3
            assert ep.alive
    finally:
        for f in fillers:
            f.close()
        resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))


def test_a_client_that_never_reads_does_not_stall_the_others(mtcp):
    hog = _connect(mtcp)
    hog.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    burst = b"".join(_mbap(i & 0xFFFF, struct.pack(">BHH", 3, 0, 125)) for i in range(20000))
    hog.setblocking(False)
    sent = 0
    deadline = time.monotonic() + 3.0
    while sent < len(burst) and time.monotonic() < deadline:
        try:
            sent += hog.send(burst[sent:])
        except BlockingIOError:
            time.sleep(0.01)
    try:
        with _connect(mtcp) as other:
            t0 = time.monotonic()
            assert _read_hr(other, 42)[7] == 3
            assert time.monotonic() - t0 < 1.0
        assert mtcp.alive
    finally:
        hog.close()


# ------------------------------------------------------------------ dying loudly
def test_dead_serving_thread_is_reported_and_not_alive():
    server = LinkServer()
    ep = ModbusTcpServer(server)
    server.advance = lambda now: (_ for _ in ()).throw(RuntimeError("clock broke"))
    ep.start()
    ep._thread.join(timeout=5)
    assert not ep.alive and isinstance(ep.error, RuntimeError)


def test_sim_serve_exits_1_when_the_modbus_tcp_thread_dies(monkeypatch):
    import hil.link.modbus_tcp as mt

    class BrokenSelector(mt.selectors.DefaultSelector):
        def select(self, timeout=None):
            raise OSError(9, "Bad file descriptor")

    monkeypatch.setattr(mt.selectors, "DefaultSelector", BrokenSelector)
    r = entry_run("sim", "serve", "--tcp", "0", "--modbus-tcp", "0")
    assert r.returncode == 1
    assert "Modbus TCP server stopped: OSError" in r.stderr and "Traceback" not in r.stderr


# ------------------------------------------------------------------ logging
def test_pymodbus_log_is_bounded():
    from pymodbus.logging import Log

    budget = modbus_slave._LogBudget(5)
    seen: list[logging.LogRecord] = []

    class Keep(logging.Handler):
        def emit(self, record):
            seen.append(record)

    log = logging.getLogger("pymodbus.logging")
    handler, level, filters = Keep(), log.level, log.filters[:]
    log.filters = [budget]  # this budget alone (the process-wide one may be spent already)
    log.addHandler(handler)
    log.setLevel(logging.WARNING)
    try:
        for i in range(1000):
            log.warning("bad frame %d", i)
        Log.warning("pymodbus' own helper {}", "too")
    finally:
        log.filters = filters
        log.removeHandler(handler)
        log.setLevel(level)
    assert len(seen) == 6 and "suppressed" in seen[-1].getMessage()
    assert budget.suppressed == 996


def test_slaves_install_the_log_bound():
    ModbusTcpSlave(LinkServer().context)
    assert bound_pymodbus_log() in logging.getLogger("pymodbus.logging").filters


# ------------------------------------------------------------------ fuzz, every function code
def _fuzz_bodies(seed: int, per_fc: int = 6) -> list[bytes]:
    rng = random.Random(seed)
    return [bytes([fc]) + rng.randbytes(rng.randrange(0, 12)) for fc in range(256) for _ in range(per_fc)]


def _expected_fc(body: bytes, reply_fc: int) -> bool:
    fc = body[0]
    return reply_fc == (fc | 0x80) or (fc in SUPPORTED_FC and reply_fc == fc)


def test_fuzz_tcp_every_function_code_gets_exactly_one_answer(mtcp):
    bodies = [b for b in _fuzz_bodies(18) if b]
    with _connect(mtcp) as s:
        for tid, body in enumerate(bodies):
            s.sendall(_mbap(tid, body))
            reply = _recv_frame(s)
            assert int.from_bytes(reply[:2], "big") == tid
            assert _expected_fc(body, reply[7]), (body.hex(), reply.hex())
    assert mtcp.alive and mtcp.slave.requests >= len(bodies)


def _rtu_frame(body: bytes) -> bytes:
    return bytes([1]) + body + _crc(bytes([1]) + body)


def _whole_rtu_frames(seed: int) -> list[bytes]:
    """CRC-valid frames of every function code, each as long as pymodbus says its code makes it
    (a random body is cut or padded to that size), so each is exactly one request."""
    slave = ModbusSlave(RegisterContext(lambda: None))
    rng = random.Random(seed)
    frames = []
    for body in _fuzz_bodies(seed):
        frame = _rtu_frame(body)
        for _ in range(4):
            size = slave._frame_size(frame + bytes(300))
            if size in (0, len(frame)) or slave.decoder.lookupPduClass(frame) is None:
                break
            body = (body + rng.randbytes(300))[:max(1, size - 3)]
            frame = _rtu_frame(body)
        frames.append(frame)
    return frames


def test_fuzz_rtu_every_function_code_gets_exactly_one_answer():
    server = LinkServer()
    answered = 0
    for frame in _whole_rtu_frames(19):
        reply = server.feed(frame, time.monotonic())
        server.idle(time.monotonic() + 1.0)  # an RTU silence: a frame cut short is discarded
        server.connection_opened()           # nothing carried over to the next frame
        if server.modbus._frame_size(frame + bytes(300)) != len(frame):
            continue  # its byte count field claims more than it carries: a damaged frame, no answer due
        answered += 1
        assert reply[0] == 1 and FramerRTU.check_CRC(reply[:-2], int.from_bytes(reply[-2:], "big")), frame.hex()
        assert _expected_fc(frame[1:], reply[1]), (frame.hex(), reply.hex())
    assert answered > 0.9 * 256 * 6


def test_fuzz_rtu_random_bytes_never_raise():
    server = LinkServer()
    rng = random.Random(20)
    for _ in range(2000):
        server.feed(bytes([1]) + rng.randbytes(rng.randrange(1, 40)), time.monotonic())
        server.idle(time.monotonic() + 1.0)
    assert server.modbus.requests >= 0
    frame = bytes([1, 3, 0, 0, 0, 1])
    assert server.feed(frame + _crc(frame), time.monotonic())[1] == 3


def test_rtu_unknown_function_code_answered_with_illegal_function():
    slave = ModbusSlave(RegisterContext(lambda: LinkServer().c))
    frame = bytes([1, 0x63, 1, 2, 3])
    used, reply = slave.try_frame(frame + _crc(frame))
    assert used == 7 and reply[1:3] == bytes([0xE3, ILLEGAL_FUNCTION])


def test_rtu_request_arriving_byte_by_byte_is_answered_once():
    server = LinkServer()
    frame = bytes([1, 16, 0, 5, 0, 2, 4, 0, 7, 0, 8])
    frame += _crc(frame)
    replies = [server.feed(frame[i:i + 1], time.monotonic()) for i in range(len(frame))]
    assert [r for r in replies if r][0][:6] == bytes([1, 16, 0, 5, 0, 2])
    assert sum(1 for r in replies if r) == 1 and list(server.c.modbus_regs[5:7]) == [7, 8]


def test_pipelined_requests_are_all_answered_in_order(mtcp):
    with _connect(mtcp) as s:
        s.sendall(b"".join(_mbap(i, struct.pack(">BHH", 3, i % 50, 1)) for i in range(300)))
        tids = [int.from_bytes(_recv_frame(s)[:2], "big") for _ in range(300)]
    assert tids == list(range(300))


def test_a_client_that_stopped_reading_is_served_again_once_it_reads(mtcp):
    from hil.link import modbus_tcp

    s = _connect(mtcp)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 65536)
    n = 3000  # ~770 KB of replies: far past both the server's buffer and the kernels'
    s.sendall(b"".join(_mbap(i & 0xFFFF, struct.pack(">BHH", 3, 0, 125)) for i in range(n)))
    deadline = time.monotonic() + 5.0
    while not any(len(c.tx) >= modbus_tcp.MAX_PENDING_OUT for c in list(mtcp._clients.values())):
        assert time.monotonic() < deadline, "the client was never parked"
        time.sleep(0.01)
    time.sleep(0.2)  # parked (back-pressure), not dropped
    got = [int.from_bytes(_recv_frame(s, timeout=5.0)[:2], "big") for _ in range(n)]
    s.close()
    assert got == list(range(n)) and mtcp.dropped == 0


def test_a_busy_modbus_tcp_port_is_a_one_line_error():
    with socket.create_server(("127.0.0.1", 0)) as busy:
        r = entry_run("sim", "serve", "--tcp", "0", "--modbus-tcp", str(busy.getsockname()[1]))
    assert r.returncode == 2 and "cannot serve Modbus TCP on 127.0.0.1:" in r.stderr and "--modbus-tcp PORT" in r.stderr


def test_sim_serve_exits_1_when_its_line_transport_ends_without_an_error(monkeypatch):
    from hil.link import server as srv

    monkeypatch.setattr(srv.TcpServer, "_run", lambda self: None)  # the pump thread returns at once
    r = entry_run("sim", "serve", "--tcp", "0")
    assert r.returncode == 1 and "the served line ended" in r.stderr and "Traceback" not in r.stderr


def test_a_stray_unit_byte_does_not_hold_up_the_zgl_line_after_it():
    server = LinkServer()
    reply = server.feed(b"\x01" + b"garbage line\n", time.monotonic())
    assert reply and reply[:1] == b"N"  # the line protocol saw the line at once (and refused it)
