"""Modbus RTU path: pymodbus host writes the pulse table, reads it back, sets the start flag;
the simulated controller answers as slave 1 and runs the resident player program."""

from __future__ import annotations

import time

import numpy as np
import pytest

from codegen.program.modbus_map import DEFAULT_MAP as MAP
from hil.link.client import LinkClient
from hil.link.errors import ControllerRefusedError, NoReplyError, VerifyError
from hil.link.faults import FaultConfig
from hil.link.modbus import read_status, upload_table
from hil.link.server import LinkServer, PtyServer

from link_support import generated, make_sim


def _player_sim(**kw):
    url, ep = make_sim(speed=kw.pop("speed", 50.0), **kw)
    ep.server.load_program(generated("player")["bas"], autorun=True)
    return url, ep


def _wait_status(url, want, seconds=10.0, **kw):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        st = read_status(url, **kw)
        if st["status"] == want:
            return st
        time.sleep(0.05)
    raise AssertionError(f"status never became {want}: {st}")


def test_table_written_verified_and_played_by_the_player():
    url, ep = _player_sim()
    table = generated("player")["table"]
    r = upload_table(table.positions, table.dt_ticks, url, baud=115200, cycles=1)
    assert r.verified and r.started and r.rows == table.rows and r.axes == 8
    regs = ep.server.c.modbus_regs
    n = table.positions.size * 2
    assert np.array_equal(regs[MAP.table_reg:MAP.table_reg + n], MAP.encode_table(table.positions))
    _wait_status(url, MAP.status_done, baud=115200)
    with LinkClient(url, timeout=0.2) as link:  # the same port also speaks ZGL/1
        _tick, pos = link.all_dpos()
    rest = generated("player")["bas"].split("MOVEABS(")[1].split(")")[0]
    assert pos == [float(v) for v in rest.split(",")]


def test_corrupted_register_write_is_caught_by_read_back():
    url, ep = _player_sim(faults=FaultConfig(regflip=37))
    table = generated("player")["table"]
    with pytest.raises(VerifyError, match=r"read-back mismatch at register \d+ .*start flag not set") as err:
        upload_table(table.positions, table.dt_ticks, url, baud=115200)
    assert err.value.exit_code == 1
    assert int(ep.server.c.modbus_regs[MAP.flag_reg]) == 0
    assert int(ep.server.c.modbus_regs[MAP.status_reg]) == MAP.status_idle  # the player still waits


def test_noisy_line_is_retried_by_pymodbus_and_verifies():
    url, ep = _player_sim(faults=FaultConfig(drop=0.0005, corrupt=0.0005, seed=4), speed=1.0)
    table = generated("player")["table"]
    r = upload_table(table.positions, table.dt_ticks, url, baud=115200, timeout=0.3, retries=8, start=False)
    assert r.verified and ep.server.modbus.crc_errors + ep.wire.stats["dropped"] > 0


def test_busy_player_is_refused_and_unit_that_does_not_answer():
    url, ep = _player_sim()
    table = generated("player")["table"]
    upload_table(table.positions, table.dt_ticks, url, baud=115200, cycles=0)  # plays until stopped
    _wait_status(url, MAP.status_running, baud=115200)
    with pytest.raises(ControllerRefusedError, match="busy"):
        upload_table(table.positions, table.dt_ticks, url, baud=115200)
    with pytest.raises(NoReplyError, match="unit 7"):
        upload_table(table.positions, table.dt_ticks, url, baud=115200, unit=7, timeout=0.05, retries=0)


def test_modbus_over_a_real_pty():
    server = LinkServer(speed=50.0)
    server.load_program(generated("player")["bas"], autorun=True)
    with PtyServer(server, baud=115200).start() as pty:
        table = generated("player")["table"]
        r = upload_table(table.positions, table.dt_ticks, pty.device, baud=115200)
        assert r.verified
        _wait_status(pty.device, MAP.status_done, baud=115200)


def test_modbus_over_tcp_loopback():
    from hil.link.server import TcpServer

    server = LinkServer(speed=50.0)
    server.load_program(generated("player")["bas"], autorun=True)
    with TcpServer(server, port=0).start() as tcp:
        table = generated("player")["table"]
        r = upload_table(table.positions, table.dt_ticks, f"socket://127.0.0.1:{tcp.port}", baud=115200)
        assert r.verified and r.started


def test_hil_serial_via_modbus_fails_in_one_line_when_dpos_replies_come_back_short(tmp_path):
    """Issue 18 item 5: a peer whose DPOS replies hold fewer registers than asked, once the start
    flag is written, is a clean failure (exit 1, one line), not an IndexError (exit 70)."""
    from fake_zmotion import support
    from hil.link.modbus_tcp import ModbusTcpServer

    from link_support import entry_run

    trot = support.c1_program(tmp_path, "trot", cycles=1)
    server = LinkServer(speed=4.0)
    server.load_program(trot.read_text(), run=True)
    full = server.context.read_registers
    server.context.read_registers = lambda start, count: (
        full(start, count)[:-1] if server.context.writes and count > 1 else full(start, count))
    with ModbusTcpServer(server).start() as ep:
        r = entry_run("hil", "serial", trot, "--via", "modbus", "--ip", f"127.0.0.1:{ep.port}")
    assert r.returncode == 1, r.stderr
    assert r.stderr.count("\n") == 1 and "answered the DPOS read of 16 registers with 15" in r.stderr
    assert server.context.writes >= 1  # it failed after the start flag was written


def test_a_megabyte_library_error_line_is_cut_in_the_message():
    from hil.link.modbus import first_line

    text = first_line(RuntimeError("x" * (1 << 20) + "\nsecond line"))
    assert len(text) < 200 and "chars)" in text
    assert first_line(RuntimeError("")) == "RuntimeError"


def _short_reply_server(trot_text: str, *, mangle):
    """A simulated controller running ``trot_text`` whose Modbus TCP replies pass through
    ``mangle(reply_bytes) -> bytes`` once anything was written (the start flag)."""
    from hil.link import modbus_slave
    from hil.link.modbus_tcp import ModbusTcpServer

    server = LinkServer(speed=4.0)
    server.load_program(trot_text, run=True)
    ep = ModbusTcpServer(server)
    real = ep.slave.feed

    def feed(buf, lock, limit=None):
        out = real(buf, lock, limit)
        return mangle(out) if out and server.context.writes else out

    ep.slave.feed = feed
    assert isinstance(ep.slave, modbus_slave.ModbusTcpSlave)
    return ep.start()


def test_hil_serial_via_modbus_with_truncated_replies_after_the_flag_is_exit_1(tmp_path):
    import struct

    from fake_zmotion import support

    from link_support import entry_run

    trot = support.c1_program(tmp_path, "trot", cycles=1)

    def cut_pdu(out: bytes) -> bytes:  # a consistent MBAP header around a PDU cut to 5 bytes
        if len(out) <= 20:
            return out
        pdu = out[7:12]
        return out[:4] + struct.pack(">H", len(pdu) + 1) + out[6:7] + pdu

    with _short_reply_server(trot.read_text(), mangle=cut_pdu) as ep:
        r = entry_run("hil", "serial", trot, "--via", "modbus", "--ip", f"127.0.0.1:{ep.port}")
    assert r.returncode == 1, r.stderr
    assert r.stderr.count("\n") == 1 and "the start flag was written, so the program may be running" in r.stderr


def test_a_peer_that_stops_answering_after_the_start_flag_is_exit_1_not_2():
    url, ep = _player_sim()
    table = generated("player")["table"]
    real = ep.server.modbus.try_frame

    def mute_after_flag(buf):
        used, reply = real(buf)
        return used, (None if int(ep.server.c.modbus_regs[MAP.flag_reg]) == MAP.flag_start else reply)

    ep.server.modbus.try_frame = mute_after_flag
    with pytest.raises(VerifyError, match="the start flag was written, so the player may be playing") as err:
        upload_table(table.positions, table.dt_ticks, url, baud=115200, timeout=0.1, retries=0)
    assert err.value.exit_code == 1
