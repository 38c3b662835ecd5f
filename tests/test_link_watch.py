"""The simulator behind the documented doors: the Modbus map (DPOS/MPOS floats, IN/OP coils,
station address) over RTU and TCP, hil serial --via modbus, and a server that survives a
program's run-time error (issue 11, item 1), plus upload --modbus checks (issue 11, items 8, 10).

Commands run through the real entry point ``cli.entry`` (in-process; ``sim serve`` as a real
subprocess where the test is about that process). Simulated time on these routes runs with the
wall clock (as on a real controller); the watch needs no deadline of its own: it stops when the
samples reach the end of the planned motion. The only waits are bounded polls (10 s), far above
what a 2-core machine needs.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fake_zmotion import support
from link_support import entry_run


def entry(*args: object) -> tuple[int, str, str]:
    """Run ``cli.entry()`` with ``args``; returns (exit code, stdout, stderr)."""
    r = entry_run(*args)
    return r.exit_code, r.stdout, r.stderr


@pytest.fixture(scope="module")
def trot(tmp_path_factory) -> Path:
    return support.c1_program(tmp_path_factory.mktemp("watch"), "trot", cycles=1)


def _server(program: Path | str | None = None, speed: float = 4.0, unit: int = 1):
    from codegen.model.robot import default_robot
    from hil.controller import controller_for
    from hil.link.server import LinkServer

    srv = LinkServer(controller_for(default_robot()), speed=speed, unit=unit)
    if program is not None:
        text = program.read_text() if isinstance(program, Path) else program
        srv.load_program(text, run=True)
    return srv


# ----------------------------------------------------------------------------- the Modbus map
def test_dpos_and_mpos_are_floats_at_10000_and_11000_plus_two_per_axis():
    from pymodbus.client import ModbusTcpClient

    from hil.link.modbus_slave import registers_float
    from hil.link.modbus_tcp import ModbusTcpServer

    srv = _server("DPOS(3) = 1234.5\r\nDPOS(7) = -99999\r\n")
    srv.advance(time.monotonic() + 0.01)
    with ModbusTcpServer(srv).start() as ep:
        cl = ModbusTcpClient("127.0.0.1", port=ep.port, timeout=2)
        assert cl.connect()
        r = cl.read_holding_registers(10000, count=16, device_id=1).registers
        dpos = [registers_float(r[2 * i], r[2 * i + 1]) for i in range(8)]
        m = cl.read_holding_registers(11006, count=2, device_id=1).registers
        cl.close()
    assert dpos[3] == 1234.5 and dpos[7] == -99999.0 and dpos[0] == 0.0
    assert registers_float(*m) == 1234.5  # no encoder model: the simulated MPOS follows DPOS


def test_inputs_and_outputs_are_coils_at_10000_and_20000_and_inputs_are_read_only():
    from pymodbus.client import ModbusTcpClient

    from hil.link.modbus_tcp import ModbusTcpServer

    srv = _server()
    srv.c.set_input(5, 1)
    srv.c.outputs[2] = 1
    with ModbusTcpServer(srv).start() as ep:
        cl = ModbusTcpClient("127.0.0.1", port=ep.port, timeout=2)
        assert cl.connect()
        ins = cl.read_coils(10000, count=8, device_id=1).bits[:8]
        outs = cl.read_coils(20000, count=4, device_id=1).bits[:4]
        assert not cl.write_coil(20003, True, device_id=1).isError()
        refused = cl.write_coil(10001, True, device_id=1).isError()
        dpos_write = cl.write_register(10000, 5, device_id=1).isError()
        cl.close()
    assert ins == [False] * 5 + [True, False, False]
    assert outs == [False, False, True, False]
    assert int(srv.c.outputs[3]) == 1
    assert refused and dpos_write


def test_the_station_address_is_answered_and_no_other():
    from pymodbus.client import ModbusTcpClient
    from pymodbus.exceptions import ModbusIOException

    from hil.link.modbus_tcp import ModbusTcpServer

    srv = _server(unit=5)
    srv.c.modbus_regs[100] = 4242
    with ModbusTcpServer(srv).start() as ep:
        cl = ModbusTcpClient("127.0.0.1", port=ep.port, timeout=0.5, retries=0)
        assert cl.connect()
        assert cl.read_holding_registers(100, count=1, device_id=5).registers == [4242]
        with pytest.raises(ModbusIOException, match="No response"):  # unit 1 gets no answer at all
            cl.read_holding_registers(100, count=1, device_id=1)
        cl.close()


# ----------------------------------------------------------------------------- hil serial --via modbus
def test_hil_serial_via_modbus_over_tcp_against_sim_serve(trot):
    p = subprocess.Popen([sys.executable, "-c", "import cli; cli.entry()", "sim", "serve", "--tcp", "0",
                          "--modbus-tcp", "0", "--speed", "4", "--program", str(trot), "--run"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        p.stdout.readline()
        mb = p.stdout.readline().split()
        assert mb[0] == "modbus-tcp", mb
        code, out, err = entry("hil", "serial", trot, "--via", "modbus", "--ip", mb[1])
        assert p.poll() is None  # sim serve still serving
    finally:
        p.terminate()
        p.wait(timeout=10)
    assert code == 0, out + err
    assert "pass  samples_match_replay" in out and "pass  samples_cover_plan" in out
    assert "Modbus TCP" in out and "aligned by monotone matching" in out


def test_hil_serial_via_modbus_rtu_on_a_pty_against_sim_serve(trot):
    p = subprocess.Popen([sys.executable, "-c", "import cli; cli.entry()", "sim", "serve", "--pty",
                          "--speed", "4", "--program", str(trot), "--run"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        device = p.stdout.readline().strip()
        assert device.startswith("/dev/"), device
        code, out, err = entry("hil", "serial", trot, "--via", "modbus", "--port", device)
        assert p.poll() is None
    finally:
        p.terminate()
        p.wait(timeout=10)
    assert code == 0, out + err
    assert "Modbus RTU" in out and "pass  samples_match_replay" in out and "pass  segment_ends" in out


def test_hil_serial_via_modbus_fails_when_the_controller_runs_another_table(trot, tmp_path):
    from hil.link.modbus_tcp import ModbusTcpServer

    lines = trot.read_text().splitlines()
    n = [i for i, ln in enumerate(lines) if ln.startswith("TABLE(")][2]  # a TABLE line past row 0
    head, vals = lines[n].split(",", 1)
    v = vals.rstrip(")").split(",")
    v[3] = str(int(v[3]) + 40)  # one value on the controller differs from PROGRAM's table
    lines[n] = head + "," + ",".join(v) + ")"
    srv = _server("\r\n".join(lines) + "\r\n")
    with ModbusTcpServer(srv).start() as ep:
        code, out, err = entry("hil", "serial", trot, "--via", "modbus", "--ip", f"127.0.0.1:{ep.port}")
    assert code == 1, out + err
    assert "FAIL  samples_match_replay" in out


# ----------------------------------------------------------------------------- run-time errors
DIES = "DELAY(5)\r\nx = 0\r\ny = 1 / x\r\n"


def test_sim_serve_survives_a_run_time_error_and_reports_it(tmp_path):
    from hil.link.client import LinkClient

    e = tmp_path / "e.bas"
    e.write_text(DIES)
    p = subprocess.Popen([sys.executable, "-c", "import cli; cli.entry()", "sim", "serve", "--tcp", "0",
                          "--program", str(e), "--run"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url = p.stdout.readline().strip()
        with LinkClient(url) as link:
            deadline = time.monotonic() + 10
            while True:
                _tick, state, err = link.state()
                if state == 100 or time.monotonic() > deadline:
                    break
                time.sleep(0.02)
            assert state == 100 and "e.bas:3" in err and "division by zero" in err
            assert link.hello().running is False
            assert link.command("?1+1").text == "2"  # still answering
        assert p.poll() is None
    finally:
        p.terminate()
        p.wait(timeout=10)


def test_upload_run_of_a_program_that_dies_exits_1_with_the_cause(tmp_path):
    from hil.link.server import TcpServer

    e = tmp_path / "e.bas"
    e.write_text(DIES)
    srv = _server(speed=1.0)
    with TcpServer(srv).start() as ep:
        code, out, err = entry("upload", e, "--port", f"socket://127.0.0.1:{ep.port}", "--run")
    assert code == 1
    assert "division by zero" in err and "Traceback" not in err
    assert srv.state() == 100


def test_hil_serial_shows_the_run_time_error_not_a_closed_connection(tmp_path):
    from hil.link.server import TcpServer

    e = tmp_path / "e.bas"
    e.write_text(DIES)
    srv = _server(speed=1.0)
    with TcpServer(srv).start() as ep:
        code, out, err = entry("hil", "serial", e, "--port", f"socket://127.0.0.1:{ep.port}", "--seconds", "1")
    assert code in (1, 2)
    assert "division by zero" in out + err and "connection closed" not in out + err


# ----------------------------------------------------------------------------- upload --modbus
def test_upload_modbus_refuses_a_table_beyond_the_register_map_before_writing(tmp_path):
    from hil.link.server import TcpServer

    rows = 700  # 16 + 2 * 700 * 8 = 11216 registers > MODBUS_REG 0..9999
    header = "tick," + ",".join(f"axis{a}" for a in range(8))
    lines = [header] + [",".join([str(10 * r)] + ["0"] * 8) for r in range(rows)]
    csv = tmp_path / "big.pulses.csv"
    csv.write_text("\n".join(lines) + "\n")
    srv = _server()
    with TcpServer(srv).start() as ep:
        code, out, err = entry("upload", "--modbus", "--pulses", csv, "--port", f"socket://127.0.0.1:{ep.port}")
    assert code == 2
    assert "MODBUS_REG 0..9999" in err and "nothing written" in err
    assert srv.context.writes == 0 and not np.any(srv.c.modbus_regs)


def test_upload_modbus_fails_when_no_player_takes_the_table(tmp_path):
    from hil.link import modbus
    from hil.link.errors import ControllerRefusedError
    from hil.link.server import TcpServer

    srv = _server()  # nothing loaded: no player
    pos = np.array([[0, 0], [10, -10], [0, 0]])
    with TcpServer(srv).start() as ep:
        with pytest.raises(ControllerRefusedError, match="no player on unit 1 took the table"):
            modbus.upload_table(pos, 10, f"socket://127.0.0.1:{ep.port}", start_timeout=0.3)
    assert int(srv.c.modbus_regs[0]) == 0  # start flag withdrawn


def test_modbus_float_blocks_follow_the_controllers_axes():
    from hil.link.modbus_slave import ModbusAccessError, RegisterContext

    srv = _server()
    ctx = RegisterContext(lambda: srv.c)
    with pytest.raises(ModbusAccessError):
        ctx.read_registers(10000, 2 * srv.c.axes + 2)
    assert len(ctx.read_registers(10001, 3)) == 3


def test_upload_run_over_zgl_releases_a_c1_program_after_its_banner(trot):
    from hil.link.server import TcpServer

    srv = _server(speed=4.0)
    with TcpServer(srv).start() as ep:
        r = entry("upload", trot, "--port", f"socket://127.0.0.1:{ep.port}", "--run")
    assert r[0] == 0, r
    assert int(srv.c.modbus_regs[9000]) == 1 and srv.state() in (0, 1)  # released; running or done
    assert any(str(line).startswith("zmc-gait banner v1") for line in srv.c.console)
    assert "zmc-gait: released" in srv.c.console


def test_baud_0_is_a_usage_error_everywhere(trot):
    """issue 11, item 10: `--baud 0` meant "unpaced" in one command and was an error in another."""
    for args in (("sim", "serve", "--tcp", "0", "--baud", "0"),
                 ("upload", trot, "--port", "socket://127.0.0.1:1", "--baud", "0"),
                 ("upload", trot, "--via", "modbus", "--port", "socket://127.0.0.1:1", "--baud", "0"),
                 ("hil", "serial", trot, "--port", "socket://127.0.0.1:1", "--baud", "0")):
        code, out, err = entry(*args)
        assert code == 2 and "--baud" in err and "Traceback" not in err, (args, err)


# ----------------------------------------------------------------------------- the end of the plan
def _ramp_with_tiny_last_step() -> np.ndarray:
    """One axis: 0 -> 100 pulses over 100 ticks, then a last step of 2e-5 pulse (below a 1e-4 read)."""
    pos = np.concatenate([np.linspace(0.0, 100.0, 101), [100.00002]])
    return pos[:, None]


def test_a_last_step_below_the_read_resolution_still_covers_the_plan():
    from hil.link.watch import Matcher

    m = Matcher(_ramp_with_tiny_last_step(), 0.0)
    for v in (0.0, 50.0, 100.0):
        assert m.add(np.array([v]), 1e-4)
    assert m.pos == 100 and m.end == 101
    assert m.reached_end and m.settled == 100


def test_stopping_short_of_a_measurable_remainder_does_not_cover_the_plan():
    from hil.link.watch import Matcher

    m = Matcher(_ramp_with_tiny_last_step(), 0.0)
    for v in (0.0, 50.0, 99.0):
        assert m.add(np.array([v]), 1e-4)
    assert not m.reached_end and m.settled == 100


class _InterruptedSource:
    """A controller whose third DPOS read is interrupted by Ctrl-C (the program is running)."""

    name = "test source"
    resolution = 0.0

    def __init__(self) -> None:
        self.reads = 0
        self.closed = False

    def read(self) -> list[float]:
        self.reads += 1
        if self.reads == 3:
            raise KeyboardInterrupt
        return [0.0]

    def finished(self) -> str | None:
        return None

    def release(self, flag_reg: int) -> None:
        pass

    def close(self) -> None:
        self.closed = True


def test_ctrl_c_while_sampling_says_the_released_program_runs_and_closes_the_source():
    from hil.link.watch import Matcher, ReleasedInterrupted, _sample

    src = _InterruptedSource()
    with pytest.raises(ReleasedInterrupted) as exc:
        _sample(src, Matcher(np.arange(10.0)[:, None], 0.0), 5.0, 0.0, 0.0, None)  # a plan still to play
    assert exc.value.released and src.closed and "test source" in str(exc.value)


def test_hil_serial_ctrl_c_on_a_released_route_names_the_running_program(trot, monkeypatch):
    from hil.link import watch
    from hil.link.watch import ReleasedInterrupted

    def interrupted(*args, **kw):
        raise ReleasedInterrupted("Modbus TCP 127.0.0.1:1502 unit 1")

    monkeypatch.setattr(watch, "serial_via_modbus", interrupted)
    r = entry_run("hil", "serial", trot, "--via", "modbus", "--ip", "127.0.0.1:1502")
    assert r.exit_code == 130
    assert "released and is running on the controller" in r.stderr and "previous program" not in r.stderr
