"""End-to-end uploads, commits and online commands over zmcsim://, TCP loopback and a real pty."""

from __future__ import annotations

import hashlib
import time

import pytest
import serial

from hil.link import sim
from hil.link.client import LinkClient, upload
from hil.link.errors import ControllerRefusedError, NoReplyError, PortBusyError, PortError, ProgramError
from hil.link.server import LinkServer, PtyServer, TcpServer

from link_support import generated, make_sim, small_program

FAST = dict(timeout=0.2, retries=8)


def test_upload_commit_run_query_zmcsim():
    url, ep = make_sim(speed=50.0)
    prog = small_program(30, tag=7)
    seen = []
    # a clean line: no retransmission may happen, so give a starved CI thread plenty of time
    r = upload(prog, url, progress=lambda d, t: seen.append((d, t)), run=True, timeout=2.0, retries=8)
    sha = hashlib.sha256(prog.encode()).hexdigest()
    assert r.committed == sha == ep.server.committed_sha
    assert ep.server.committed == prog.encode()
    assert r.bytes == len(prog) and r.resumed_from == 0 and r.retries == 0 and r.ran
    assert seen[-1] == (len(prog), len(prog))
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)
    with LinkClient(url, **FAST) as link:
        deadline = time.monotonic() + 30
        while link.hello().running and time.monotonic() < deadline:
            time.sleep(0.01)
        assert link.dpos(0) == 100.0 and link.dpos(1) == -50.0
        tick, pos = link.all_dpos()
        assert pos[:2] == [100.0, -50.0] and tick >= 10
        assert link.idle(0) is True
        assert link.command("UNITS(3)=1000").text == ""
        assert link.command("?UNITS(3)").text == "1000"
        with pytest.raises(ControllerRefusedError, match="error 9"):
            link.command("?NOSUCHTHING(")
    assert ep.server.c.console == ["7"]


def test_stop_and_wait_gives_the_same_commit():
    url, ep = make_sim()
    prog = small_program(20, tag=3)
    r = upload(prog, url, window=1, **FAST)
    assert r.window == 1 and r.committed == ep.server.committed_sha


def test_unparsable_program_sends_nothing():
    url, ep = make_sim()
    upload(small_program(5), url, **FAST)
    before = ep.server.committed_sha
    frames = dict(ep.server.stats)
    with pytest.raises(ProgramError, match=r"<program>:\d+:\d+: .*nothing sent"):
        upload("WHILE 1\r\nMOVE(1)\r\n", url, **FAST)
    # (this used to end in `or True`, so it could not fail)
    assert ep.server.committed_sha == before
    assert dict(ep.server.stats) == frames  # not one frame reached the controller
    assert ep.server.committed_sha == before


def test_controller_side_compile_error_keeps_previous_program():
    url, ep = make_sim()
    good = small_program(5)
    upload(good, url, **FAST)
    with LinkClient(url, **FAST) as link:
        with pytest.raises(ControllerRefusedError, match=r"error 6 COMPILE: .*previous program"):
            link.upload(b"WHILE 1\r\n")  # skip the local check on purpose
    assert ep.server.committed == good.encode()


def test_reupload_of_a_trot_program_and_resume_noop():
    url, ep = make_sim()
    bas = generated()["bas"]
    r1 = upload(bas, url, **FAST)
    r2 = upload(bas, url, **FAST)
    assert r1.committed == r2.committed == ep.server.committed_sha


def test_tcp_loopback_upload_and_busy():
    server = LinkServer()
    with TcpServer(server, port=0).start() as tcp:
        url = f"socket://127.0.0.1:{tcp.port}"
        prog = small_program(10)
        with LinkClient(url, **FAST) as link:
            r = link.upload(prog.encode())
            assert r.committed == server.committed_sha
            with pytest.raises(PortBusyError):
                LinkClient(url, **FAST).open().hello()
            assert link.hello().program == r.committed[:16]


def test_pty_upload_and_busy_and_wrong_baud():
    server = LinkServer(speed=50.0)
    with PtyServer(server, baud=115200).start() as pty:
        prog = small_program(15, tag=2)
        r = upload(prog, pty.device, baud=115200, run=True, **FAST)
        assert r.committed == server.committed_sha
        holder = serial.serial_for_url(pty.device, exclusive=True)
        try:
            with pytest.raises(PortBusyError, match="busy"):
                upload(prog, pty.device, **FAST)
        finally:
            holder.close()
        with pytest.raises(NoReplyError, match="baud rate 9600"):
            upload(small_program(3), pty.device, baud=9600, timeout=0.1, retries=2)
        assert server.committed_sha == r.committed  # nothing changed


def test_unknown_ports():
    for url in ("/dev/does-not-exist", "nosuchscheme://x", "zmcsim://x?bogus=1"):
        with pytest.raises(PortError):
            upload(small_program(2), url, **FAST)


def test_no_reply_from_a_silent_port():
    # loop:// echoes our own frames back: a valid line, but never a reply to our request
    with pytest.raises(NoReplyError, match="no reply"):
        upload(small_program(2), "loop://", timeout=0.05, retries=1)


def test_paced_upload_stays_below_line_capacity():
    url, ep = make_sim(baud=115200)
    prog = small_program(25)
    r = upload(prog, url, baud=115200, **FAST)
    frac = r.bytes / r.transfer_seconds / (115200 / 10)
    # pacing is a hard upper bound; the lower bound only says "paced, not stalled": the rate a busy
    # CI machine reaches is not a property of the code (benchmarks/bench_link.py measures ~0.97)
    assert 0.05 < frac <= 1.0


def test_plain_query_line_from_a_terminal_gets_a_plain_answer():
    server = LinkServer()
    with PtyServer(server).start() as pty:
        port = serial.serial_for_url(pty.device, timeout=1)
        try:
            port.write(b"?*DPOS\r")  # what `screen` sends
            line = port.readline()
        finally:
            port.close()
    assert line == b"0 0 0 0 0 0 0 0\r\n"
