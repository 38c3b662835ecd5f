"""Modbus RTU path to a real ZMC432 (or the simulated one): write a pulse table into holding
registers for the resident ``player`` program, read it back, and only then set the start flag.

All Modbus framing, CRC and request/response handling is pymodbus's (``ModbusSerialClient``,
RTU framer); the register layout is :class:`codegen.program.modbus_map.ModbusMap`, the one map the
player template reads too. The serial ports of a ZMC432 are Modbus RTU slaves with station
address 1 by default (seen); the baud rate default is **assumed** 38400 8N1.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from codegen.program.modbus_map import DEFAULT_MAP, ModbusMap

from . import __name__ as _pkg  # noqa: F401  (registers zmcsim://)
from .client import open_port
from .errors import ControllerRefusedError, LinkError, NoReplyError, VerifyError

#: Registers per write request (the Modbus limit for function 16 is 123).
WRITE_CHUNK = 120
#: Registers per read request (the Modbus limit for function 3 is 125).
READ_CHUNK = 125
#: **assumed** default baud rate of the ZMC432 serial ports (zmc432.md).
DEFAULT_BAUD = 38400


@dataclass(frozen=True)
class ModbusUploadResult:
    """Outcome of :func:`upload_table`. Seconds are wall seconds."""

    rows: int
    axes: int
    registers: int        #: registers written (header + table)
    seconds: float
    verified: bool        #: read-back matched every register
    started: bool         #: start flag written


#: Longest quoted library error line, characters (a peer or a library may put a megabyte in one).
MAX_QUOTED_CHARS = 160


def first_line(exc: BaseException) -> str:
    """The first line of a library's error text, cut by :func:`codegen.checks.show_value` to
    :data:`MAX_QUOTED_CHARS`."""
    from codegen.checks import show_value

    lines = str(exc).strip().splitlines()
    return show_value(lines[0], MAX_QUOTED_CHARS) if lines else type(exc).__name__


def load_pulses(path: str | Path):
    """Read ``NAME.pulses.csv`` as a :class:`codegen.program.pulses.PulseTable` (one-line errors)."""
    from codegen.errors import ZmcGaitError
    from codegen.program.pulses import PulseTable

    from codegen.fileio import MAX_TABLE_BYTES, read_text  # (H-E: regular file, size cap)

    text = read_text(path, "pulse table", MAX_TABLE_BYTES)
    try:
        return PulseTable.from_csv(text)
    except ZmcGaitError as exc:
        raise LinkError(f"{path}: {exc}") from None


def table_registers(positions: np.ndarray, ticks_per_row: int, cycles: int,
                    modbus_map: ModbusMap = DEFAULT_MAP) -> list[tuple[int, list[int]]]:
    """The (start register, values) blocks that describe a table to the player."""
    pos = np.asarray(positions, dtype=np.int64)
    rows, axes = pos.shape
    header = {modbus_map.rows_reg: rows, modbus_map.ticks_reg: ticks_per_row,
              modbus_map.cycles_reg: cycles, modbus_map.axes_reg: axes}
    for reg, v in header.items():
        if not 0 <= v <= 0xFFFF:
            raise LinkError(f"value {v} for register {reg} does not fit in 16 bits")
    blocks = [(reg, [int(v)]) for reg, v in sorted(header.items())]
    blocks.append((modbus_map.table_reg, [int(v) for v in modbus_map.encode_table(pos)]))
    return blocks


def _chunks(blocks: list[tuple[int, list[int]]], size: int) -> list[tuple[int, list[int]]]:
    merged: list[tuple[int, list[int]]] = []
    for start, vals in sorted(blocks):
        if merged and merged[-1][0] + len(merged[-1][1]) == start:
            merged[-1] = (merged[-1][0], merged[-1][1] + vals)
        else:
            merged.append((start, list(vals)))
    out = []
    for start, vals in merged:
        for i in range(0, len(vals), size):
            out.append((start + i, vals[i:i + size]))
    return out


def _client_class():
    import array
    import fcntl
    import termios

    from pymodbus.client import ModbusSerialClient

    class _Client(ModbusSerialClient):
        """pymodbus's serial client; for socket-backed pyserial URLs (``socket://``) it asks the
        socket how many bytes wait (FIONREAD) instead of pyserial's 0-or-1 ``in_waiting``, which
        would make pymodbus read byte by byte."""

        def _in_waiting(self):  # noqa: D401 - pymodbus hook
            sock = getattr(self.socket, "_socket", None)
            if sock is not None:
                buf = array.array("i", [0])
                fcntl.ioctl(sock.fileno(), termios.FIONREAD, buf)
                return int(buf[0])
            return super()._in_waiting()

    return _Client


class _Bus:
    """Thin wrapper: pymodbus client calls turned into our one-line errors."""

    def __init__(self, port_url: str, baud: int, unit: int, timeout: float, retries: int) -> None:
        from pymodbus.framer import FramerType

        ModbusSerialClient = _client_class()

        open_port(port_url, baud).close()  # unknown / busy port: our one-line PortError
        logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
        self.url, self.unit, self.baud = port_url, unit, baud
        self.client = ModbusSerialClient(port=port_url, framer=FramerType.RTU, baudrate=baud,
                                         timeout=timeout, retries=retries)
        if not self.client.connect():
            raise NoReplyError(f"cannot open Modbus port {port_url}")

    def close(self) -> None:
        self.client.close()

    def _call(self, what: str, fn: Callable, *args, **kw):
        from pymodbus.exceptions import ModbusException

        try:
            rr = fn(*args, device_id=self.unit, **kw)
        except ModbusException as exc:
            raise NoReplyError(f"no Modbus reply from unit {self.unit} at {self.url} to {what} "
                               f"(check port, unit and baud rate {self.baud}): {first_line(exc)}") from None
        if rr.isError():
            code = getattr(rr, "exception_code", 0)
            raise ControllerRefusedError(f"Modbus unit {self.unit} refused {what}: exception code {code}", int(code or 0))
        return rr

    def read(self, start: int, count: int, size: int = READ_CHUNK) -> list[int]:
        """Read ``count`` registers; a request that gets no reply is split in halves and retried."""
        out: list[int] = []
        for i in range(0, count, size):
            n = min(size, count - i)
            try:
                rr = self._call(f"read of registers {start + i}..{start + i + n - 1}",
                                self.client.read_holding_registers, start + i, count=n)
            except NoReplyError:
                if n <= 8:
                    raise
                out.extend(self.read(start + i, n, max(8, n // 2)))
                continue
            if len(rr.registers) != n:
                raise VerifyError(f"Modbus read of {n} registers at {start + i} returned {len(rr.registers)}")
            out.extend(int(v) for v in rr.registers)
        return out

    def write(self, start: int, values: list[int]) -> None:
        """Write registers; a request that gets no reply is split in halves and retried (noisy line)."""
        try:
            self._call(f"write of registers {start}..{start + len(values) - 1}",
                       self.client.write_registers, start, values)
        except NoReplyError:
            if len(values) <= 8:
                raise
            h = len(values) // 2
            self.write(start, values[:h])
            self.write(start + h, values[h:])


def dpos_floats(registers: list[int], axes: int, source: str) -> list[float]:
    """DPOS(0) .. DPOS(axes-1), units, from the registers read at ``DPOS_BASE`` (two per axis,
    IEEE-754 single, low word first). A reply that holds another number of registers than the
    ``2·axes`` asked is a :class:`VerifyError` (exit 1) naming ``source``, never an IndexError."""
    from .modbus_slave import registers_float

    if len(registers) != 2 * axes:
        raise VerifyError(f"{source} answered the DPOS read of {2 * axes} registers with {len(registers)}: "
                          "the reply is short or garbled; the run is not checked")
    return [registers_float(registers[2 * i], registers[2 * i + 1]) for i in range(axes)]


class ModbusSource:
    """DPOS samples over plain Modbus with pymodbus, for ``hil serial --via modbus`` (a
    :class:`hil.link.watch.DposSource`): ``url`` a pyserial URL (RTU) or ``host`` (TCP); DPOS(axis)
    at 4x ``DPOS_BASE + 2·axis``.

    Before the start flag, a peer that does not answer is a :class:`NoReplyError` and a refusal a
    :class:`LinkError` (exit 2: nothing was started). From :meth:`release` on (the write may have
    reached the controller even if its reply did not), a reply that is missing, garbled, refused
    or short is a :class:`VerifyError` (exit 1): the program may be running, the run is not checked.
    """

    resolution = 0.0  # float32: per sample, see ``read``

    def __init__(self, axes: int, *, url: str | None = None, host: str | None = None, port: int = 502,
                 baud: int = 38400, unit: int = 1, timeout: float = 1.0, retries: int = 3) -> None:
        logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
        self.axes, self.unit = int(axes), int(unit)
        self.released = False
        if (url is None) == (host is None):
            raise LinkError("Modbus source: give a serial port URL or a TCP host")
        if url is not None:
            from pymodbus.framer import FramerType

            open_port(url, baud).close()  # unknown / busy port: our one-line PortError
            self.client = _client_class()(port=url, framer=FramerType.RTU, baudrate=baud,
                                          timeout=timeout, retries=retries)
            self.name = f"Modbus RTU {url} unit {unit}"
        else:
            from pymodbus.client import ModbusTcpClient

            self.client = ModbusTcpClient(host, port=port, timeout=timeout, retries=retries)
            self.name = f"Modbus TCP {host}:{port} unit {unit}"
        if not self.client.connect():
            raise NoReplyError(f"cannot connect to {self.name}")

    def _failed(self, error: type[LinkError], message: str) -> LinkError:
        if self.released:
            return VerifyError(f"{message}; the start flag was written, so the program may be running: "
                               "the run is not checked")
        return error(message)

    def _call(self, what: str, fn: Callable, *args, **kw):
        try:
            rr = fn(*args, device_id=self.unit, **kw)
        except Exception as exc:  # noqa: BLE001 - pymodbus' ModbusException, or what a garbled reply raises in it
            raise self._failed(NoReplyError, f"no Modbus reply from {self.name} to {what}: {first_line(exc)}") \
                from None
        if rr.isError():
            raise self._failed(LinkError, f"{self.name} refused {what}: exception code "
                                          f"{getattr(rr, 'exception_code', '?')}")
        return rr

    def read(self) -> list[float]:
        """DPOS of every axis, units (float32 as the controller sends them)."""
        from .modbus_slave import DPOS_BASE

        rr = self._call(f"the read of registers {DPOS_BASE}..{DPOS_BASE + 2 * self.axes - 1}",
                        self.client.read_holding_registers, DPOS_BASE, count=2 * self.axes)
        return dpos_floats(list(rr.registers), self.axes, self.name)

    def finished(self) -> str | None:
        return None  # Modbus does not tell the task state: the matcher decides when it is over

    def release(self, flag_reg: int) -> None:
        """Write 1 to the program's start flag register."""
        self.released = True
        self._call(f"the start flag write (register {flag_reg})", self.client.write_register, int(flag_reg), 1)

    def close(self) -> None:
        self.client.close()


#: MODBUS_REG registers of a ZMC432 (assumed 10000: 0..9999; from 10000 on the Modbus map holds
#: the read-only DPOS/MPOS floats, zmc432.md).
DEFAULT_REGISTERS = 10000
#: The player's own start flag register (contract C1, ``controller.start_flag_reg``, assumed 9000).
DEFAULT_START_FLAG_REG = 9000
#: Wall seconds the player has to take the job (clear the start flag) before the upload fails.
START_TIMEOUT = 2.0


def check_fits(rows: int, axes: int, registers: int = DEFAULT_REGISTERS,
               modbus_map: ModbusMap = DEFAULT_MAP) -> int:
    """Registers a table of ``rows`` × ``axes`` needs; :class:`LinkError` (exit 2) when it does not
    fit below ``registers`` (the controller's MODBUS_REG count). Checked before the first write."""
    need = modbus_map.registers_needed(rows, axes)
    if need > registers:
        per_row = 2 * axes
        fit = max(0, (registers - modbus_map.table_reg) // per_row)
        raise LinkError(f"the pulse table ({rows} rows x {axes} axes) needs MODBUS_REG 0..{need - 1}, the controller "
                        f"has MODBUS_REG 0..{registers - 1} (controller.modbus_regs = {registers}): at most {fit} rows "
                        f"of {axes} axes fit; use a larger --dt; nothing written")
    return need


def upload_table(positions: np.ndarray, ticks_per_row: int, port_url: str, *, baud: int = DEFAULT_BAUD,
                 unit: int = 1, cycles: int = 1, modbus_map: ModbusMap = DEFAULT_MAP,
                 timeout: float = 0.5, retries: int = 3, start: bool = True,
                 registers: int = DEFAULT_REGISTERS, start_timeout: float = START_TIMEOUT,
                 release_reg: int | None = DEFAULT_START_FLAG_REG,
                 progress: Callable[[int, int], None] | None = None) -> ModbusUploadResult:
    """Write ``positions`` (rows × axes pulses, closing row included) for the player, verify, start.

    ``ticks_per_row``: servo periods between rows. ``cycles``: cycles the player plays (0 = until
    stopped). The table must fit below ``registers`` (checked before anything is written). The
    start flag is written only after every register read back equal; on any failure the flag
    stays clear, so the player never starts on a wrong table. After the flag, the player must
    take the job (clear the flag) within ``start_timeout`` wall seconds, else no player is
    running and the upload fails (exit 1). ``release_reg``: the player's own start flag
    (contract C1, ``controller.start_flag_reg``): a player still waiting for its release after
    the banner is released then, after the table is verified. ``progress(done, total)`` counts
    registers written then read.
    """
    t0 = time.monotonic()
    pos = np.asarray(positions, dtype=np.int64)
    if pos.ndim != 2 or pos.shape[0] < 2:
        raise LinkError("pulse table needs at least two rows")
    check_fits(pos.shape[0], pos.shape[1], registers, modbus_map)
    blocks = table_registers(pos, ticks_per_row, cycles, modbus_map)
    writes = _chunks(blocks, WRITE_CHUNK)
    total = sum(len(v) for _, v in writes)
    bus = _Bus(port_url, baud, unit, timeout, retries)
    try:
        flag = bus.read(modbus_map.flag_reg, 1)[0]
        status = bus.read(modbus_map.status_reg, 1)[0]
        if flag == modbus_map.flag_start or status == modbus_map.status_running:
            raise ControllerRefusedError(
                f"player on unit {unit} is busy (flag {flag}, status {status}); table not written", 0)
        done = 0
        for start_reg, vals in writes:
            bus.write(start_reg, vals)
            done += len(vals)
            if progress:
                progress(done, 2 * total)
        for start_reg, vals in writes:
            got = bus.read(start_reg, len(vals))
            for i, (w, g) in enumerate(zip(vals, got)):
                if w != g:
                    reg = start_reg + i
                    where = ""
                    if reg >= modbus_map.table_reg:
                        k = (reg - modbus_map.table_reg) // 2
                        where = f" (row {k // pos.shape[1]}, axis column {k % pos.shape[1]})"
                    raise VerifyError(f"Modbus read-back mismatch at register {reg}{where}: wrote {w}, "
                                      f"read {g}; start flag not set, the player keeps waiting")
            done += len(vals)
            if progress:
                progress(done, 2 * total)
        if start:
            _start_player(bus, modbus_map, unit, start_timeout, release_reg)
        return ModbusUploadResult(rows=pos.shape[0], axes=pos.shape[1], registers=total,
                                  seconds=time.monotonic() - t0, verified=True, started=start)
    finally:
        bus.close()


def _start_player(bus: _Bus, modbus_map: ModbusMap, unit: int, timeout: float, release_reg: int | None) -> None:
    """Set the start flag, release a C1 player, wait for it to take the job. From the flag write on
    (it may have arrived even if its reply did not), a peer that stops answering is a
    :class:`VerifyError` (exit 1): the player may be playing, the upload's outcome is unknown."""
    try:
        bus.write(modbus_map.flag_reg, [modbus_map.flag_start])
        if release_reg is not None and bus.read(release_reg, 1)[0] != 1:
            bus.write(release_reg, [1])  # C1: the player starts only once released
        _wait_taken(bus, modbus_map, unit, timeout)
    except NoReplyError as exc:
        raise VerifyError(f"{exc}; the start flag was written, so the player may be playing: check the "
                          "controller") from None


def _wait_taken(bus: _Bus, modbus_map: ModbusMap, unit: int, timeout: float) -> None:
    """The player clears the start flag when it takes the job; nobody doing so means no player."""
    deadline = time.monotonic() + timeout
    while True:
        flag = bus.read(modbus_map.flag_reg, 1)[0]
        status = bus.read(modbus_map.status_reg, 1)[0]
        if flag != modbus_map.flag_start:
            if status == modbus_map.status_refused:
                raise ControllerRefusedError(f"the player on unit {unit} refused the table (status {status})", status)
            return
        if time.monotonic() > deadline:
            bus.write(modbus_map.flag_reg, [0])  # withdraw the request: nothing must start later
            raise ControllerRefusedError(
                f"no player on unit {unit} took the table within {timeout:g} s (start flag still set, status "
                f"{status}): is the resident player program loaded and running? (zmc-gait generate --template "
                "player); start flag withdrawn", 0)
        time.sleep(0.02)


def read_status(port_url: str, *, baud: int = DEFAULT_BAUD, unit: int = 1,
                modbus_map: ModbusMap = DEFAULT_MAP, timeout: float = 0.5, retries: int = 3) -> dict[str, int]:
    """Read the player's flag and status registers."""
    bus = _Bus(port_url, baud, unit, timeout, retries)
    try:
        return {"flag": bus.read(modbus_map.flag_reg, 1)[0], "status": bus.read(modbus_map.status_reg, 1)[0]}
    finally:
        bus.close()
