"""hil.link.zmotion_eth_net: the UDP and TCP sockets of the virtual controller's Ethernet port.

These use a free loopback port (the protocol does not care which); the real library, which
always dials port 502, is driven in tests/test_zmotion_eth_real.py inside a network namespace.
Every socket operation here has a time-out, so a broken server fails a test instead of hanging it.
"""

from __future__ import annotations

import socket
import struct
import time

import pytest

from codegen.errors import ParameterError
from hil.link.server import LinkServer
from hil.link.zmotion_eth_net import ZmotionEthServer, parse_address, serve

from test_zmotion_eth import OPEN_538K, ack, frame, reply_fields, vendor

WAIT = 3.0  #: s, longest wait for any reply


@pytest.fixture(scope="module")
def link() -> LinkServer:
    return LinkServer()


@pytest.fixture
def eth(link):
    srv = ZmotionEthServer(link, "127.0.0.1", 0, max_clients=4, idle_timeout=1.0).start()
    yield srv
    srv.stop()


def tcp_client(eth) -> socket.socket:
    s = socket.create_connection((eth.host, eth.port), timeout=WAIT)
    s.settimeout(WAIT)
    return s


def udp_client(eth) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.settimeout(WAIT)
    s.connect((eth.host, eth.port))
    return s


def recv_frame(s: socket.socket) -> bytes:
    head = b""
    while len(head) < 6:
        chunk = s.recv(6 - len(head))
        if not chunk:
            raise ConnectionError("closed")
        head += chunk
    body = b""
    n = struct.unpack_from(">H", head, 4)[0]
    while len(body) < n:
        chunk = s.recv(n - len(body))
        if not chunk:
            raise ConnectionError("closed")
        body += chunk
    return head + body


def execute(send, recv, seq: int, text: bytes) -> bytes:
    """ZMC_Execute's four steps; returns the output text."""
    for cmd, payload in ((4, b""), (3, b""), (2, text + b"\x00")):
        send(vendor(cmd, seq, payload))
        recv()
        seq += 1
    send(vendor(4, seq))
    return reply_fields(recv())[3][1:]


def closed_by_server(s: socket.socket) -> bool:
    try:
        return s.recv(1) == b""
    except ConnectionResetError:
        return True


def wait_until(predicate, limit: float = WAIT) -> bool:
    end = time.monotonic() + limit
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.02)
    return predicate()


def test_udp_and_tcp_on_the_same_port_both_answer_the_open_request(eth):
    with udp_client(eth) as u, tcp_client(eth) as t:
        u.send(frame(OPEN_538K))
        t.sendall(frame(OPEN_538K))
        assert reply_fields(u.recv(4096))[:3] == (0x6D, 0, 0)
        assert reply_fields(recv_frame(t))[:3] == (0x6D, 0, 0)


def test_several_clients_at_once_each_get_their_own_answers(eth):
    tcps = [tcp_client(eth) for _ in range(2)]
    udps = [udp_client(eth) for _ in range(2)]
    try:
        for i, t in enumerate(tcps):
            t.sendall(vendor(2, 100 + i, b"?%d*10\x00" % i))
        for i, u in enumerate(udps):
            u.send(vendor(2, 200 + i, b"?%d*10\x00" % (i + 2)))
        for t in tcps:
            recv_frame(t)
        for u in udps:
            u.recv(4096)
        answers = [reply_fields((t.sendall(vendor(4, 1)), recv_frame(t))[1])[3] for t in tcps]
        answers += [reply_fields((u.send(vendor(4, 1)), u.recv(4096))[1])[3] for u in udps]
        assert answers == [b"\x02%d\r\n" % (i * 10) for i in range(4)]
    finally:
        for s in tcps + udps:
            s.close()


def test_a_client_that_vanishes_mid_frame_leaves_the_others_served(eth):
    gone = tcp_client(eth)
    gone.sendall(frame(OPEN_538K)[:5])
    gone.close()
    with tcp_client(eth) as t:
        assert wait_until(lambda: eth.sessions == 1)
        assert execute(t.sendall, lambda: recv_frame(t), 1, b"?1+2") == b"3\r\n"


def test_a_client_beyond_the_cap_is_closed_at_once(eth):
    kept = [tcp_client(eth) for _ in range(eth.max_clients)]
    try:
        assert wait_until(lambda: eth.sessions == eth.max_clients)
        with tcp_client(eth) as extra:
            assert closed_by_server(extra)
        assert eth.stats["tcp_refused"] == 1
    finally:
        for s in kept:
            s.close()


def test_a_udp_peer_beyond_the_cap_gets_no_reply(eth):
    kept = [tcp_client(eth) for _ in range(eth.max_clients)]
    try:
        assert wait_until(lambda: eth.sessions == eth.max_clients)
        with udp_client(eth) as u:
            u.settimeout(0.5)
            u.send(frame(OPEN_538K))
            with pytest.raises(socket.timeout):
                u.recv(4096)
    finally:
        for s in kept:
            s.close()


def test_a_silent_connection_is_dropped_after_the_idle_time(eth):
    with tcp_client(eth) as t:
        t.sendall(frame(OPEN_538K))
        recv_frame(t)
        started = time.monotonic()
        assert closed_by_server(t)
        assert 0.5 < time.monotonic() - started < WAIT


def test_an_unknown_message_closes_that_connection_and_the_server_serves_on(eth):
    with tcp_client(eth) as t:
        t.sendall(vendor(0x6F, 1))
        assert closed_by_server(t)
    with tcp_client(eth) as t:
        t.sendall(frame(OPEN_538K))
        assert reply_fields(recv_frame(t))[2] == 0
    assert eth.alive and eth.stats["closed_protocol"] == 1


def test_a_udp_retry_gets_the_same_reply_without_running_the_command_twice(eth, link):
    link.online("VR(9)=0")
    with udp_client(eth) as u:
        req = vendor(2, 5, b"VR(9)=VR(9)+1\x00")
        u.send(req)
        first = u.recv(4096)
        u.send(req)
        assert u.recv(4096) == first == ack(2, 5)
    assert link.online("?VR(9)") == "1"


def test_stop_closes_the_port(link):
    srv = ZmotionEthServer(link, "127.0.0.1", 0).start()
    port = srv.port
    srv.stop()
    assert not srv.alive
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=1.0)


def test_an_address_that_is_not_ipv4_is_a_parameter_error():
    with pytest.raises(ParameterError, match="'localhost:502' is not an IPv4 address"):
        parse_address("localhost:502")


def test_a_port_already_taken_is_a_parameter_error_naming_it(link):
    with socket.create_server(("127.0.0.1", 0)) as taken:
        port = taken.getsockname()[1]
        with pytest.raises(ParameterError, match=f"cannot listen on 127.0.0.1:{port}"):
            serve(link, "127.0.0.1", port)


def test_sim_serve_refuses_a_zmotion_eth_address_that_is_not_ipv4_in_one_line():
    from cli_entry import run_entry
    from test_cli_core import one_line_error

    line = one_line_error(run_entry("sim", "serve", "--zmotion-eth", "my-robot"))
    assert "--zmotion-eth: 'my-robot' is not an IPv4 address" in line


def test_sim_serve_without_any_transport_names_zmotion_eth_as_a_choice():
    from cli_entry import run_entry
    from test_cli_core import one_line_error

    assert "--zmotion-eth ADDR alone" in one_line_error(run_entry("sim", "serve"))


def test_a_udp_peer_that_goes_quiet_is_forgotten_after_the_idle_time(eth):
    with udp_client(eth) as u:
        u.send(frame(OPEN_538K))
        u.recv(4096)
        assert eth.sessions == 1
        assert wait_until(lambda: eth.sessions == 0, limit=eth.idle_timeout + WAIT)
        assert eth.stats["dropped_idle"] == 1
