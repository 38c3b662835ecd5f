"""Zmotion's Ethernet protocol, controller side: the messages ``libzmotion.so`` sends to port 502.

Pure protocol logic: bytes in, bytes out, time as an argument; no sockets, no threads, no clock
(the transport is :mod:`hil.link.zmotion_eth_net`). Every message and the evidence for it is in
docs/zmotion-ethernet.md. In short:

* every frame is Modbus/TCP (MBAP header, big-endian), unit ``0xFE``;
* function ``0x48`` carries a *vendor message*, little-endian:
  request ``len(2) cmd(2) seq(2) payload``, reply ``len(2) cmd(2) seq(2) err(4) data``,
  ``len`` counting the whole message; the library takes a reply only if its cmd and seq match;
* functions 1, 3, 5, 6, 15, 16 are plain Modbus on the controller's registers and bits.

One :class:`EthSession` per client (a TCP connection, or a UDP peer address) holds what is
per client: the partial input, the command-line text and its output, a download in progress,
and the last replies (a UDP retry repeats cmd and seq: it gets the same reply again, and the
work is not done twice). All sessions share one :class:`~hil.link.server.LinkServer`: the
same simulated controller, program, registers and clock as the other transports of ``sim serve``.

An unknown vendor message is not answered (what a real controller says to one was not learned):
the session is marked :attr:`EthSession.closed`, and the transport closes a TCP connection (a UDP
peer just gets no reply, and the call times out in the library with 3402).
"""

from __future__ import annotations

import struct
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any, Callable

from .modbus_slave import IN_COIL_BASE, OP_COIL_BASE, ModbusAccessError, ModbusTcpSlave
from .server import LinkServer, _basic_error
from .zar import MAX_ZAR_BYTES, BASIC_TYPE, Zar, ZarError, decode_wire

__all__ = ["EthSession", "ZmotionEthService", "spec_bytes", "vendor_request", "mbap"]

#: Modbus unit id of every frame (the library's slave id for Ethernet).
UNIT = 0xFE
#: Function codes: vendor message, and a controller push (never sent by us).
FN_VENDOR, FN_PUSH = 0x48, 0x49
#: The vendor message codes answered.
CMD_HEARTBEAT, CMD_STATE, CMD_LINE_TEXT, CMD_LINE_SPACE, CMD_LINE_OUTPUT, CMD_DIRECT = 0, 1, 2, 3, 4, 5
CMD_DOWN_ROM, CMD_DOWN_RAM_RUN, CMD_RUN, CMD_PAUSE, CMD_STOP = 0x64, 0x66, 0x67, 0x68, 0x69
CMD_SPEC, CMD_DOWN_ZAR_FILE, CMD_READ_MESSAGE = 0x6D, 0x6E, 0x14A
CMD_SET_OUT, CMD_GET_IN, CMD_GET_OUT, CMD_SET_OUT_ALL, CMD_GET_IN_ALL, CMD_GET_OUT_ALL = 0x78, 0x79, 0x7A, 0x7B, 0x7C, 0x7D
#: Most I/O one ZMC_GetInAll / GetOutAll / SetOutAll covers (one u32 of bits).
IO_ALL_MAX = 32
#: Index of the last packet of a download.
LAST_PACKET = 0xFFFF

#: Largest frame taken or sent, bytes: the 538k build's receive buffer (the 192k one has 2048).
MAX_FRAME = 1024
#: Largest request frame accepted (the 192k build sends up to 2048 bytes).
MAX_REQUEST = 2048
#: Text bytes in one reply to ZMC_Execute's output poll or ZMC_ReadMessage (fits MAX_FRAME).
TEXT_CHUNK = 1000
#: Free command-line space reported to ZMC_Execute, bytes (<= 1010 keeps its frames in 1024).
LINE_SPACE = 1000
#: Longest command line kept before its terminator, and unread command output kept, bytes.
MAX_LINE, MAX_OUTPUT = 4096, 64 * 1024
#: Replies remembered per session for retries.
REPLY_CACHE = 16
#: Named ZAR files (ZMC_DownZar) the controller keeps.
MAX_STORED_ZARS = 8

#: The ``err`` values this server sends (a real controller's codes for these cases are unknown;
#: these are ours, listed in docs/zmotion-ethernet.md). 0 = OK.
ERR_COMMAND = 2001       #: a command line failed (its message is in the output text)
ERR_DOWNLOAD = 3001      #: a download packet out of order, too large, or not a ZAR we can load
ERR_NO_PROGRAM = 3002    #: run of a program the controller does not have
ERR_TOO_LONG = 3003      #: a ZMC_DirectCommand answer longer than one frame
ERR_IO_RANGE = 3004      #: an input or output number the controller does not have

_MBAP = struct.Struct(">HHH")
_VHEAD = struct.Struct("<HHH")
_AHEAD = struct.Struct("<HHHI")
#: Plain Modbus functions passed to the register map.
MODBUS_FUNCTIONS = frozenset((1, 2, 3, 4, 5, 6, 15, 16, 22, 23))


class _Unsupported(Exception):
    """A request this server does not answer (the session is closed)."""


def mbap(tid: int, pdu: bytes) -> bytes:
    """A Modbus/TCP frame: MBAP header (transaction ``tid``, protocol 0, length) + ``pdu``."""
    return _MBAP.pack(tid & 0xFFFF, 0, len(pdu)) + pdu


def vendor_request(cmd: int, seq: int, payload: bytes = b"", tid: int = 0) -> bytes:
    """A vendor request frame as the library builds it (for tests and clients)."""
    msg = _VHEAD.pack(6 + len(payload), cmd, seq & 0xFFFF) + payload
    return mbap(tid, bytes([UNIT, FN_VENDOR]) + msg)


def _ack(cmd: int, seq: int, err: int = 0, data: bytes = b"") -> bytes:
    return bytes([UNIT, FN_VENDOR]) + _AHEAD.pack(10 + len(data), cmd, seq, err & 0xFFFFFFFF) + data


def spec_bytes(c: Any) -> bytes:
    """``struct_SysMaxSpecification`` (60 bytes) for the simulated controller ``c``: the reply to
    cmd 0x6D that ``ZMC_OpenEth`` waits for. Fields in header order, little-endian; the sizes the
    simulator has no notion of (program space, NAND, timers, ...) are assumed, see the docs."""
    axes = int(c.axes)
    fields = (
        1, 0x06, 1, 0,                                  # Basic; ROM + UDP supported (no PLC); RAM run; not locked
        axes, min(axes, 255), 0,                        # virtual axes, axes, breakpoints
        min(int(c.n_inputs), 255), min(int(c.n_outputs), 255), 0, 0,   # IN, OP, AD, DA
        4096, 16384, 16384,                             # program space, NAND, NAND free (KiB, assumed)
        10000, min(int(c.n_modbus), 10000),             # MODBUS_BIT, MODBUS_REG
        MAX_STORED_ZARS, 0, 0,                          # files, 3-files, reserved
        int(c.table_size), int(getattr(c, "vr_size", 1024)),
        int(c.max_tasks), 64, 1024, 1024,               # tasks; timers, variables, arrays (assumed)
        int(c.table_size),                              # array space (assumed = TABLE)
        1024, 16, 8, 30, 0, 25, 0,                      # subs, stack, scopes, expression depth, -, label chars, -
    )
    return struct.pack("<BBBBHBBBBBBIIIHHHBBIIHHHHIHBBBBBB", *fields)


@dataclass
class _Download:
    cmd: int
    name: str
    total: int
    data: bytearray = field(default_factory=bytearray)
    next_index: int = 1


@dataclass
class EthSession:
    """One client of the virtual controller. Feed it with :meth:`feed` (a TCP stream) or
    :meth:`datagram` (one UDP datagram); send back what they return. :attr:`closed` is the
    reason the transport must end the session (None while it is fine)."""

    service: "ZmotionEthService"
    transport: str = "tcp"
    rx: bytearray = field(default_factory=bytearray)
    last_rx: float = 0.0
    line: bytearray = field(default_factory=bytearray)
    output: bytearray = field(default_factory=bytearray)
    download: _Download | None = None
    replies: "OrderedDict[tuple[int, int, bytes], bytes]" = field(default_factory=OrderedDict)
    closed: str | None = None
    requests: int = 0

    def feed(self, data: bytes, now: float) -> bytes:
        """Bytes received on a TCP connection; returns the bytes to send (replies in order)."""
        self.last_rx = now
        self.rx += data
        out = bytearray()
        while len(self.rx) >= 6 and self.closed is None:
            size = 6 + _MBAP.unpack_from(self.rx)[2]
            if size > MAX_REQUEST or size < 8:
                self.closed = f"bad frame length {size - 6} (allowed 2..{MAX_REQUEST - 6})"
                break
            if len(self.rx) < size:
                break
            frame = bytes(self.rx[:size])
            del self.rx[:size]
            out += self._frame(frame, now)
        return bytes(out)

    def datagram(self, data: bytes, now: float) -> bytes:
        """One UDP datagram (one frame; a partial frame is dropped); returns the reply datagram."""
        self.last_rx = now
        if len(data) < 8 or len(data) > MAX_REQUEST:
            return b""
        size = 6 + _MBAP.unpack_from(data)[2]
        if size < 8 or size > len(data):
            return b""
        return self._frame(bytes(data[:size]), now)

    # ------------------------------------------------------------------ frames
    def _frame(self, frame: bytes, now: float) -> bytes:
        tid = _MBAP.unpack_from(frame)[0]
        pdu = frame[6:]
        if pdu[0] != UNIT:
            return b""  # another station: not ours (the library only ever uses 0xFE)
        fn = pdu[1]
        self.requests += 1
        if fn in MODBUS_FUNCTIONS:
            return self.service.modbus(frame)
        if fn != FN_VENDOR:
            self.service.count("unknown_function")
            return mbap(tid, bytes([UNIT, fn | 0x80, 1]))  # Modbus exception 1: illegal function
        return self._vendor(tid, pdu[2:], now)

    def _vendor(self, tid: int, msg: bytes, now: float) -> bytes:
        if len(msg) < 6:
            self.closed = "vendor message shorter than its 6-byte header"
            return b""
        length, cmd, seq = _VHEAD.unpack_from(msg)
        if not 6 <= length <= len(msg):
            self.closed = f"vendor message length {length} outside 6..{len(msg)}"
            return b""
        payload = msg[6:length]
        if cmd == CMD_HEARTBEAT:
            self.service.count("heartbeats")
            return b""  # sent every 5 s; no reply expected
        if cmd == CMD_SPEC:
            self.restart()  # ZMC_OpenEth: a new handle (on UDP maybe a new process on an old port)
        key = (cmd, seq, payload)
        cached = self.replies.get(key)
        if cached is not None:
            self.service.count("retries")
            return mbap(tid, cached)
        handler = _VENDOR.get(cmd)
        if handler is None:
            self.service.count("unknown_message")
            self.closed = f"unknown vendor message 0x{cmd:02x} ({len(payload)} payload bytes)"
            return b""
        self.service.server.advance(now)
        try:
            err, data = handler(self, cmd, payload, now)
        except _Unsupported as exc:
            self.service.count("unknown_message")
            self.closed = str(exc)
            return b""
        reply = _ack(cmd, seq, err, data)
        self.replies[key] = reply
        while len(self.replies) > REPLY_CACHE:
            self.replies.popitem(last=False)
        return mbap(tid, reply)

    def restart(self) -> None:
        """Forget what an earlier client left: command line, output, download, replies."""
        self.line.clear()
        self.output.clear()
        self.download = None
        self.replies.clear()

    # ------------------------------------------------------------------ command line
    def run_lines(self) -> int:
        """Run every complete command line held (ended by LF or NUL); their output joins
        :attr:`output`. Returns the first failing line's err (0 if none failed)."""
        first_err = 0
        while True:
            cut = [i for i in (self.line.find(b"\n"), self.line.find(b"\x00")) if i >= 0]
            if not cut:
                return first_err
            i = min(cut)
            text = bytes(self.line[:i]).decode("gb18030", "replace").strip()
            del self.line[:i + 1]
            if text:
                err, answer = self.service.command(text)
                first_err = first_err or err
                room = MAX_OUTPUT - len(self.output)
                self.output += answer[:max(0, room)]

    def take_output(self) -> bytes:
        """The next part of the command output: status + text, status 2 = all sent."""
        part = bytes(self.output[:TEXT_CHUNK])
        del self.output[:len(part)]
        return bytes([1 if self.output else 2]) + part


# ---------------------------------------------------------------------- message handlers
#: A vendor message handler: (session, cmd, payload, now) -> (err, data).
Handler = Callable[[EthSession, int, bytes, float], tuple[int, bytes]]


def _no_payload(name: str, payload: bytes) -> None:
    if payload:
        raise _Unsupported(f"{name} with a {len(payload)}-byte payload (a variant not learned)")


def _spec(s: EthSession, cmd: int, payload: bytes, now: float) -> tuple[int, bytes]:
    # 538k sends no payload, 192k a u32 (g_iConnectSecureId, 0 unless set): not checked
    return 0, spec_bytes(s.service.server.c)


def _state(s: EthSession, cmd: int, payload: bytes, now: float) -> tuple[int, bytes]:
    _no_payload("ZMC_GetState", payload)
    return 0, bytes([s.service.server.state() & 0xFF])


def _line_space(s: EthSession, cmd: int, payload: bytes, now: float) -> tuple[int, bytes]:
    return 0, struct.pack("<I", max(0, min(LINE_SPACE, MAX_LINE - len(s.line))))


def _line_text(s: EthSession, cmd: int, payload: bytes, now: float) -> tuple[int, bytes]:
    # the line runs as its text arrives, so its err goes in this ack: an output poll cannot
    # carry it (ZMC_Execute's first polls, which drop what they get, look the same)
    if len(s.line) + len(payload) > MAX_LINE:
        s.line.clear()
        s.output += b"error: command line longer than %d bytes\r\n" % MAX_LINE
        return ERR_COMMAND, b""
    s.line += payload
    return s.run_lines(), b""


def _line_output(s: EthSession, cmd: int, payload: bytes, now: float) -> tuple[int, bytes]:
    return 0, s.take_output()


def _direct(s: EthSession, cmd: int, payload: bytes, now: float) -> tuple[int, bytes]:
    text = payload.split(b"\x00", 1)[0].decode("gb18030", "replace").strip()
    err, answer = s.service.command(text)
    answer = answer.rstrip(b"\r\n")
    if len(answer) > TEXT_CHUNK:
        return ERR_TOO_LONG, b""
    return err, answer


def _read_message(s: EthSession, cmd: int, payload: bytes, now: float) -> tuple[int, bytes]:
    # flag 0 = "ask again": sent whenever this part is full (the next one may then be empty)
    part = s.service.server.read_messages(TEXT_CHUNK)
    return 0, bytes([0 if len(part) == TEXT_CHUNK else 1]) + part


def _download(s: EthSession, cmd: int, payload: bytes, now: float) -> tuple[int, bytes]:
    if len(payload) < 4:
        return ERR_DOWNLOAD, b""
    index, sublen = struct.unpack_from("<HH", payload)
    body = payload[4:4 + sublen]
    if index == 0:
        return _download_start(s, cmd, body)
    d = s.download
    if d is None or (index != LAST_PACKET and index != d.next_index) or d.cmd != cmd:
        s.download = None
        return ERR_DOWNLOAD, b""
    d.data += body
    d.next_index = index + 1
    if len(d.data) > d.total:
        s.download = None
        return ERR_DOWNLOAD, b""
    if index != LAST_PACKET:
        return 0, b""
    s.download = None
    if len(d.data) != d.total:
        return ERR_DOWNLOAD, b""
    return s.service.install(d.cmd, d.name, bytes(d.data), now), b""


def _download_start(s: EthSession, cmd: int, body: bytes) -> tuple[int, bytes]:
    if len(body) < 4:
        return ERR_DOWNLOAD, b""
    total = struct.unpack_from("<I", body)[0]
    name = body[4:].split(b"\x00", 1)[0].decode("gb18030", "replace")
    if total > MAX_ZAR_BYTES:
        s.download = None
        return ERR_DOWNLOAD, b""
    s.download = _Download(cmd, name, total)
    return 0, b""


def _run(s: EthSession, cmd: int, payload: bytes, now: float) -> tuple[int, bytes]:
    name = payload.split(b"\x00", 1)[0].decode("gb18030", "replace")
    return s.service.run(name, now), b""


def _pause(s: EthSession, cmd: int, payload: bytes, now: float) -> tuple[int, bytes]:
    _no_payload("ZMC_Pause", payload)
    s.service.server.pause(now)
    return 0, b""


def _stop(s: EthSession, cmd: int, payload: bytes, now: float) -> tuple[int, bytes]:
    _no_payload("ZMC_Stop", payload)
    srv = s.service.server
    with srv.lock:
        srv._stop()
    return 0, b""


def _io(fmt: str, payload: bytes, name: str) -> tuple[int, ...]:
    if len(payload) != struct.calcsize(fmt):
        raise _Unsupported(f"{name} with a {len(payload)}-byte payload (expected {struct.calcsize(fmt)})")
    return struct.unpack(fmt, payload)


def _io_span(first: int, last: int) -> int:
    if not 0 <= last - first < IO_ALL_MAX:
        raise ModbusAccessError(f"I/O {first}..{last}: 1..{IO_ALL_MAX} at a time")
    return last - first + 1


def _coils(s: EthSession, base: int, first: int, count: int) -> list[bool]:
    srv = s.service.server
    with srv.lock:
        return srv.context.read_coils(base + first, count)


def _get_one(s: EthSession, cmd: int, payload: bytes, now: float) -> tuple[int, bytes]:
    (n,) = _io("<H", payload, "ZMC_GetIn/GetOutput")
    base = IN_COIL_BASE if cmd == CMD_GET_IN else OP_COIL_BASE
    try:
        return 0, bytes([int(_coils(s, base, n, 1)[0])])
    except ModbusAccessError:
        return ERR_IO_RANGE, b"\x00"


def _get_all(s: EthSession, cmd: int, payload: bytes, now: float) -> tuple[int, bytes]:
    first, last = _io("<HH", payload, "ZMC_GetInAll/GetOutAll")
    base = IN_COIL_BASE if cmd == CMD_GET_IN_ALL else OP_COIL_BASE
    try:
        bits = _coils(s, base, first, _io_span(first, last))
    except ModbusAccessError:
        return ERR_IO_RANGE, bytes(4)
    return 0, struct.pack("<I", sum(1 << i for i, b in enumerate(bits) if b))


def _set_out(s: EthSession, cmd: int, payload: bytes, now: float) -> tuple[int, bytes]:
    if cmd == CMD_SET_OUT:
        n, state = _io("<HB", payload, "ZMC_SetOutput")
        first, values = n, [bool(state)]
    else:
        first, last, bits = _io("<HHI", payload, "ZMC_SetOutAll")
        try:
            values = [bool(bits >> i & 1) for i in range(_io_span(first, last))]
        except ModbusAccessError:
            return ERR_IO_RANGE, b""
    srv = s.service.server
    try:
        with srv.lock:
            srv.context.read_coils(OP_COIL_BASE + first, len(values))  # all or nothing
            srv.context.write_coils(OP_COIL_BASE + first, values)
    except ModbusAccessError:
        return ERR_IO_RANGE, b""
    return 0, b""


_VENDOR: dict[int, Handler] = {
    CMD_SPEC: _spec,
    CMD_STATE: _state,
    CMD_LINE_SPACE: _line_space,
    CMD_LINE_TEXT: _line_text,
    CMD_LINE_OUTPUT: _line_output,
    CMD_DIRECT: _direct,
    CMD_READ_MESSAGE: _read_message,
    CMD_DOWN_ROM: _download,
    CMD_DOWN_RAM_RUN: _download,
    CMD_DOWN_ZAR_FILE: _download,
    CMD_RUN: _run,
    CMD_PAUSE: _pause,
    CMD_STOP: _stop,
    CMD_GET_IN: _get_one,
    CMD_GET_OUT: _get_one,
    CMD_GET_IN_ALL: _get_all,
    CMD_GET_OUT_ALL: _get_all,
    CMD_SET_OUT: _set_out,
    CMD_SET_OUT_ALL: _set_out,
}


# ---------------------------------------------------------------------- the shared controller
class ZmotionEthService:
    """What every session shares: the simulated controller (a :class:`LinkServer`), the named
    ZAR files, and counters (:attr:`stats`)."""

    def __init__(self, server: LinkServer | None = None) -> None:
        self.server = server if server is not None else LinkServer()
        self.modbus_slave = ModbusTcpSlave(self.server.context)
        self.stored: "OrderedDict[str, Zar]" = OrderedDict()
        self.stats: dict[str, int] = {"sessions": 0, "heartbeats": 0, "retries": 0, "unknown_message": 0,
                                      "unknown_function": 0, "downloads": 0, "refused": 0}

    def session(self, transport: str = "tcp", now: float = 0.0) -> EthSession:
        """A new client's session."""
        self.stats["sessions"] += 1
        return EthSession(self, transport=transport, last_rx=now)

    def count(self, what: str) -> None:
        self.stats[what] = self.stats.get(what, 0) + 1

    # ------------------------------------------------------------------ Modbus
    def modbus(self, frame: bytes) -> bytes:
        """A plain Modbus request (unit 0xFE) on the controller's map; the reply frame."""
        req = bytearray(frame)
        req[6] = 0  # the map answers unit 0 (a gateway's id) as its own station
        reply = bytearray(self.modbus_slave.feed(req, self.server.lock))
        if len(reply) > 6:
            reply[6] = UNIT
        return bytes(reply)

    # ------------------------------------------------------------------ commands
    def command(self, text: str) -> tuple[int, bytes]:
        """Run one command line; (err, console text with CR LF line ends)."""
        srv = self.server
        try:
            answer = str(srv.online(text))
        except _basic_error() as exc:
            return ERR_COMMAND, f"error: {exc}\r\n".encode("gb18030", "replace")
        except Exception as exc:  # never let one command kill the server
            return ERR_COMMAND, f"error: {type(exc).__name__}: {exc}\r\n".encode("gb18030", "replace")
        if not answer:
            return 0, b""
        return 0, (answer.replace("\r\n", "\n").replace("\n", "\r\n") + "\r\n").encode("gb18030", "replace")

    # ------------------------------------------------------------------ programs
    def install(self, cmd: int, name: str, wire: bytes, now: float) -> int:
        """A complete download: unpack the ZAR and load it (0x66 and run, 0x64 to "ROM", 0x6E
        kept under its name). Returns the err for the last packet's ack."""
        try:
            zar = decode_wire(wire)
            if zar.inferred:
                raise ZarError(f"{len(zar.files)} files in one archive (only one-file archives are loaded)")
        except ZarError:
            self.stats["refused"] += 1
            return ERR_DOWNLOAD
        self.stats["downloads"] += 1
        if cmd == CMD_DOWN_ZAR_FILE:
            self.stored[name] = zar
            self.stored.move_to_end(name)
            while len(self.stored) > MAX_STORED_ZARS:
                self.stored.popitem(last=False)
            return 0
        return self.load(zar, run=cmd == CMD_DOWN_RAM_RUN, rom=cmd == CMD_DOWN_ROM, now=now)

    def load(self, zar: Zar, *, run: bool, rom: bool, now: float) -> int:
        """Load the archive's program into the controller (stopping what runs); a compile error
        is, as on the controller, shown afterwards by the state (100) and the messages."""
        from hil.project import decode_source

        f = zar.files[0]
        if f.kind != BASIC_TYPE:
            self.stats["refused"] += 1
            return ERR_DOWNLOAD
        srv = self.server
        BasicError = _basic_error()
        with srv.lock:
            srv._stop()
            srv.filename = f.name
            try:
                text = decode_source(f.text, f.name)[0]
                srv.load_program(text, run=run, now=now)
                srv.autorun = rom
            except BasicError as exc:
                srv._task_failed(exc)
            except Exception as exc:  # an undecodable text (InputError): the program is not loaded
                srv._task_failed(exc)
        return 0

    def run(self, name: str, now: float) -> int:
        """``ZMC_RunZarFile(name)`` / ``ZMC_Resume`` (no name): start or continue the program."""
        srv = self.server
        if not name:
            srv.resume(now)
            return 0
        zar = self.stored.get(name)
        if zar is not None:
            return self.load(zar, run=True, rom=False, now=now)
        if name == srv.filename and srv.committed is not None:
            srv.resume(now)
            return 0
        return ERR_NO_PROGRAM

