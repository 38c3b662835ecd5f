"""Upload, verify and release a program through Zmotion's PC library (``upload --via zmotion``).

Steps, in order; the first that fails raises :class:`StepFailed` (exit 1) naming it, and
nothing after it runs:

1. **parse** the program locally (our own ZBasic front end: the PC library has no syntax check)
   and load its bundle (pulse table and manifest; the manifest gives the expected banner, the
   start flag register and what the program needs from its controller);
2. **limits**: open the controller (``ZMC_OpenCom``/``ZMC_OpenEth``), read ``?*max`` with
   ``ZMC_Execute``, parse it with :meth:`codegen.model.controller_model.ControllerModel.from_max_text`
   and refuse a program that does not fit (a limit the controller does not print is unknown and
   reported, not failed);
3. **download** to RAM (default) or ROM, exactly as the vendor's ``ZAux_BasDown`` does
   (:meth:`hil.zmotion.binding.Connection.bas_down`), from a short temporary folder under the
   name the controller will show (at most 25 bytes, ``.bas``: :mod:`hil.zmotion.packing`);
4. **state**: ``ZMC_GetState`` must be 1 (running); on 100 (error) the controller's messages
   say why;
5. **banner**: the program's start banner (contract C1) arrives through ``ZMC_ReadMessage``;
   it must equal the manifest's, its ``sha256=`` being the pulse table's SHA-256. A
   ``zmc-gait: refused: ...`` line (e.g. an EtherCAT drive missing) fails this step, and so
   does one anywhere in the program's output later;
6. **table**: TABLE is read back with ``?TABLE(i) TABLE(i+1) ...`` (15 values a command, as the
   vendor's ``ZAux_Direct_GetTable``) and compared value for value with the pulse table
   (as float32, the controller's TABLE type); the axes must not have moved since step 4;
7. **release** (only with ``run=True`` and only after 1-6 passed): ``MODBUS_REG(F)=1``, then
   the program must say ``zmc-gait: released`` (not before the flag was set: that line would
   be an earlier run's) and keep running: any refusal line printed since the download, or a
   state that is not running at the end of the settle polls, fails the upload.

Nothing moves before step 7: a generated program waits for its start flag after the banner.
The library never prints: progress goes to ``progress(ProgressEvent)``.

**Tolerance** (a real library, or another test double, may differ from ours in ways the vendor
facts leave open): replies are read leniently but never guessed (:func:`parse_numbers`,
:func:`normalise_max`); message text is joined across reads and split at any line end; a state
of 0 is re-read for ``state_timeout``; TABLE is read with ``ZMC_DirectCommand``, else
``ZMC_Execute``, else one value a command (:class:`_TableReader`); the release is written again
through ``ZMC_Modbus_Set4x`` if the program does not answer it; the no-motion check uses
``?*DPOS``, else ``?DPOS(a) ...``, else is reported as not made. **Every wait is bounded**:
each library call (:mod:`hil.zmotion.session`, in the library's own child process: load
10 s, a call 2 x the reply timeout + 1 s; open 20 s; download 120 s), the running state (``state_timeout``, 1 s), the banner (``banner_timeout``,
10 s), the release (``release_timeout``, 5 s); polls ``poll_interval`` (10 ms) apart.
"""

from __future__ import annotations

import hashlib
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from codegen.program.banner import BANNER_PREFIX, REFUSED_PREFIX, RELEASED_LINE, Banner
from codegen.errors import InputError, ZmcGaitError

from .binding import STATE_NAMES, ZmotionError
from .packing import controller_name, staged
from .session import RemoteConnection as Connection
from .session import RemoteLibrary as ZmotionLibrary

#: The step names, by number (the issue's list).
STEPS: dict[int, str] = {
    1: "parse locally",
    2: "read the controller's limits (?*max)",
    3: "download",
    4: "check the state is running",
    5: "read the start banner",
    6: "read the TABLE back",
    7: "release the gait",
}
#: TABLE values per read command (the vendor's ZAux_Direct_GetTable).
TABLE_PER_COMMAND = 15


class StepFailed(ZmcGaitError):
    """An upload step failed (exit 1). ``step``: its number; the message names it."""

    exit_code = 1

    def __init__(self, step: int, message: str) -> None:
        self.step = step
        self.reason = message
        tail = "; the gait was not released" if step < 7 else ""
        super().__init__(f"upload step {step} ({STEPS[step]}) failed: {message}{tail}")


@dataclass(frozen=True)
class ProgressEvent:
    """One progress report: ``status`` is "start", "done" or "progress" (``done`` of ``total``)."""

    step: int
    name: str
    status: str
    detail: str = ""
    done: int = 0
    total: int = 0


ProgressFn = Callable[[ProgressEvent], None]


@dataclass
class Expectation:
    """What the host expects of the program, from step 1 (the bundle)."""

    path: Path
    text: str
    table: Any                   #: codegen.program.pulses.PulseTable
    banner: Banner
    flag_reg: int
    requirements: Any | None     #: codegen.model.controller_model.ProgramRequirements, or None
    manifest: dict[str, Any]
    data: bytes = b""            #: the program file's bytes (what is downloaded)


@dataclass
class ZmotionUploadResult:
    """Outcome of :func:`upload_zmotion` (all steps passed). Seconds are wall seconds."""

    program: str
    target: str
    rom: bool
    banner: Banner
    limits: Any                               #: ControllerModel from ?*max
    unknown_limits: list[str]                 #: limits ?*max did not report (not checked)
    table_values: int                         #: TABLE values read back and compared
    table_commands: int
    released: bool
    seconds: float
    step_seconds: dict[int, float] = field(default_factory=dict)
    messages: list[str] = field(default_factory=list)
    dpos_before: list[float] = field(default_factory=list)
    #: How "no axis moved before the release" was checked ("?*DPOS", "?DPOS(0) ..."), or
    #: "not made: why" when the controller answered neither.
    motion_check: str = "?*DPOS"
    #: Empty when the program printed its released line; else why the release still counts.
    release_note: str = ""
    #: The file name the controller shows (at most 25 bytes, ``.bas``).
    controller_file: str = ""

    def summary(self) -> str:
        """One line for the user: what was verified and whether the gait runs."""
        name = Path(self.program).name
        sha = f"banner sha256 {self.banner.sha256[:16]}... = manifest" if self.banner.sha256 else \
            "banner = manifest (a player: its table comes over Modbus)"
        table = f", {self.table_values} TABLE values read back equal" if self.table_values else ""
        state = "released, running" if self.released else "verified, waiting for its start flag (use --run)"
        if self.release_note:
            state += f" ({self.release_note})"
        unknown = (f"; limits not reported by ?*max (unknown, not checked): {', '.join(self.unknown_limits)}"
                   if self.unknown_limits else "")
        motion = (f"; no-motion check {self.motion_check}" if self.motion_check.startswith("not made") else "")
        shown = f" as {self.controller_file}" if self.controller_file and self.controller_file != name else ""
        return (f"downloaded {name}{shown} to {'ROM' if self.rom else 'RAM'} of {self.target}: {sha}{table} "
                f"({self.seconds:.2f} s); {state}{unknown}{motion}")


# ----------------------------------------------------------------------------- step 1
def _read_program(path: Path) -> tuple[str, bytes]:
    """The program text and bytes (a regular file of at most 4 MiB; decoded as ``hil sim``
    decodes sources: UTF-8 with or without BOM, else GBK as ZDevelop saves,
    :func:`hil.project.decode_source`)."""
    from codegen.fileio import MAX_PROGRAM_BYTES, read_bytes
    from hil.project import decode_source

    data = read_bytes(path, "program", MAX_PROGRAM_BYTES)
    try:
        return decode_source(data, str(path))[0], data
    except InputError as exc:
        raise StepFailed(1, str(exc)) from None


def _load_bundle(path: Path) -> tuple[Any, dict[str, Any]]:
    """(PulseTable, manifest) beside the program (contract C5); one-line errors as StepFailed(1)."""
    from codegen.program.bundle import load_bundle

    try:
        b = load_bundle(path, require_table=True)
    except ZmcGaitError as exc:
        raise StepFailed(1, str(exc)) from None
    if b.manifest is None:
        raise StepFailed(1, f"{path.name}: no manifest beside the program (NAME.manifest.json)")
    return b.table, b.manifest


def expectation(path: Path) -> Expectation:
    """Step 1: parse the program locally and read what it must print and hold."""
    from hil.link.client import check_program
    from hil.link.errors import ProgramError

    text, data = _read_program(path)
    try:
        check_program(text, str(path))
    except ProgramError as exc:
        raise StepFailed(1, str(exc)) from None
    table, manifest = _load_bundle(path)
    start = manifest.get("start") if isinstance(manifest.get("start"), dict) else {}
    banner_text = start.get("banner")
    banner = Banner.parse(banner_text) if isinstance(banner_text, str) else None
    if banner is None:
        raise StepFailed(1, f"the manifest of {path.name} has no start banner (manifest.start.banner, "
                            "contract C1): regenerate the program with this zmc-gait")
    if banner.sha256 is not None and banner.sha256 != table.sha256:
        raise StepFailed(1, f"the manifest's banner sha256 {banner.sha256[:16]}... is not the pulse "
                            f"table's {table.sha256[:16]}...")
    if (banner.rows, banner.axes) != tuple(table.positions.shape):
        raise StepFailed(1, f"the banner says {banner.rows} rows x {banner.axes} axes, the pulse table "
                            f"has {table.positions.shape[0]} x {table.positions.shape[1]}")
    flag = start.get("flag_reg", banner.start_reg)
    if flag != banner.start_reg:
        raise StepFailed(1, f"manifest start.flag_reg {flag} differs from the banner's start_reg {banner.start_reg}")
    bas_sha = (manifest.get("sha256") or {}).get("bas") if isinstance(manifest.get("sha256"), dict) else None
    if bas_sha is not None and bas_sha != hashlib.sha256(text.encode("utf-8")).hexdigest():
        raise StepFailed(1, f"{path.name} is not the program its manifest describes (sha256 differs): "
                            "regenerate, or keep the three files together")
    req = None
    if isinstance(manifest.get("requirements"), dict):
        from codegen.model.controller_model import ProgramRequirements

        try:
            req = ProgramRequirements.from_dict(manifest["requirements"])
        except (KeyError, TypeError, ValueError) as exc:
            raise StepFailed(1, f"manifest requirements unreadable: {exc}") from None
    return Expectation(path, text, table, banner, int(banner.start_reg), req, manifest, data)


# ----------------------------------------------------------------------------- the pipeline
@dataclass(frozen=True)
class Target:
    """Where the controller is: a serial port number (``ZMC_OpenCom``) or an IP address."""

    port: int | None = None
    ip: str | None = None
    baud: int | None = None

    def __post_init__(self) -> None:
        if (self.port is None) == (self.ip is None):
            raise ValueError("give exactly one of port or ip")

    def describe(self) -> str:
        return f"COM port {self.port} (/dev/ttyS{self.port} on Linux)" if self.port is not None else f"{self.ip}"


def open_target(lib: ZmotionLibrary, target: Target, timeout_ms: int) -> Connection:
    """Open the controller (``ZMC_SetComDefaultBaud`` + ``ZMC_OpenCom``, or ``ZMC_OpenEth``)."""
    conn = lib.open_com(target.port, target.baud) if target.port is not None else lib.open_eth(str(target.ip))
    try:
        conn.set_timeout(timeout_ms)
    except ZmotionError as exc:
        if lib.wedged():
            conn.close()
            raise
        conn.timeout_note = f"ZMC_SetTimeOut refused ({exc}): the library's own reply timeout applies"
    return conn


def read_dpos(conn: Connection) -> list[float]:
    """``?*DPOS``: the commanded position of every axis."""
    return numbers_reply(conn.execute("?*DPOS"), "?*DPOS")


def read_axes(conn: Connection, axes: list[int]) -> tuple[list[float] | None, str]:
    """DPOS of ``axes`` for the "nothing moved" check: ``?*DPOS`` when it holds every one of
    ``axes``, else ``?DPOS(a) DPOS(b) ...`` (a controller or library that does not answer
    ``?*DPOS``, or answers fewer axes). Returns (values, how), or (None, why) when neither is
    answered: the check is then reported as not made."""
    need = max(axes) + 1 if axes else 1
    try:
        got = read_dpos(conn)
        if len(got) >= need:  # every axis the program drives, or it is not the check
            return got, "?*DPOS"
        why = f"?*DPOS answered {len(got)} values, the program drives axes up to {need - 1}" if got else \
            "?*DPOS answered nothing"
    except ZmotionError as exc:
        why = f"?*DPOS: {exc}"
    if axes:
        cmd = "?" + " ".join(f"DPOS({a})" for a in axes)
        try:
            got = numbers_reply(conn.execute(cmd), cmd)
            if len(got) == len(axes):
                return got, cmd
            why += f"; {cmd} answered {len(got)} values"
        except ZmotionError as exc:
            why += f"; {cmd}: {exc}"
    return None, why


#: Tokens a reply may carry besides its numbers: a command prompt (">>", ">", "#").
_PROMPT = re.compile(r">+|#|\$")


def parse_numbers(text: str) -> list[float]:
    """Numbers separated by spaces, tabs, commas or line ends (CR, LF), as a controller prints
    them ("1234", "1234.0000", "-3.5e+03"); a trailing prompt (">>") and NUL padding are ignored,
    anything else is an error (never guessed)."""
    out = []
    for tok in text.replace("\0", " ").replace(",", " ").split():
        try:
            out.append(float(tok))
        except ValueError:
            if _PROMPT.fullmatch(tok):
                continue
            raise ZmotionError("reply", 30001, f"not a number: {tok!r} in {' '.join(text.split())[:80]!r}") from None
    return out


_MAX_PAIR = re.compile(r"\b(max_[A-Za-z0-9_]+)\s*[:=]?\s*([-+]?\d+(?:\.\d+)?)\b", re.IGNORECASE)


def normalise_max(text: str) -> str:
    """A ``?*max`` reply as one ``name: value`` a line: the controller may print ``name: value``,
    ``name:value``, ``name=value``, ``name<TAB>value`` or ``name value``, one or several pairs a
    line, with CR LF ends and lines without a value (dropped here; names not ``max_*`` are kept
    as they were)."""
    out = []
    for line in re.split(r"\r\n|\r|\n", text.replace("\0", "")):
        pairs = _MAX_PAIR.findall(line)
        if pairs:
            out.extend(f"{name.lower()}: {value}" for name, value in pairs)
        elif line.strip():
            out.append(line.strip())
    return "\n".join(out)


#: Wall seconds a partial line (text after the last line end) may sit unchanged before it
#: counts as a whole line: a library that hands out the last line without its line end.
PARTIAL_LINE_S = 0.3
#: ZMC_ReadMessage calls per poll at most.
READS_PER_POLL = 64
#: Lines kept (the oldest are dropped beyond it: a library that hands the same text out again
#: and again must not fill the memory).
MAX_LINES = 10000


class _Messages:
    """Lines the program printed (``ZMC_ReadMessage``), joined across reads and split at line
    ends (CR LF, LF or CR). :meth:`poll` keeps every line; :meth:`take` returns the lines the
    caller has not taken yet (also those an earlier :meth:`poll` collected)."""

    def __init__(self, conn: Connection) -> None:
        self.conn, self.buf, self.lines = conn, "", []
        self.taken = 0
        self._buf_since = 0.0

    def poll(self) -> list[str]:
        """Read until the library has nothing more (at most :data:`READS_PER_POLL` calls: a
        library that hands out a few bytes a call is drained without waiting between calls)."""
        chunks = []
        for _ in range(READS_PER_POLL):
            c = self.conn.read_message()
            if not c:
                break
            chunks.append(c)
        chunk = "".join(chunks)
        now = time.monotonic()
        if not chunk:
            if self.buf.strip() and now - self._buf_since > PARTIAL_LINE_S:
                line, self.buf = self.buf.strip(), ""
                self.lines.append(line)
                return [line]
            return []
        self.buf += chunk
        self._buf_since = now
        parts = re.split(r"\r\n|\r|\n", self.buf)
        self.buf = parts.pop()
        new = [p.strip() for p in parts if p.strip()]
        self.lines.extend(new)
        if len(self.lines) > MAX_LINES:
            drop = len(self.lines) - MAX_LINES
            del self.lines[:drop]
            self.taken = max(0, self.taken - drop)
        return new

    def take(self) -> list[str]:
        """Poll once, then every line not taken before, oldest first."""
        self.poll()
        new = self.lines[self.taken:]
        self.taken = len(self.lines)
        return new


def _state_problem(conn: Connection, msgs: _Messages, st: int | None = None) -> str | None:
    """None while running; else why not (state name, and the controller's error lines).
    ``st``: the state just read (read here when None)."""
    st = conn.state() if st is None else st
    if st == 1:
        return None
    msgs.poll()
    refused = [m for m in msgs.lines if REFUSED_PREFIX in m]
    state = f"controller state {st} ({STATE_NAMES.get(st, 'unknown')}), not 1 (running)"
    if refused:
        return f"the program refused to start: {refused[-1].strip()} ({state})"
    errs = [m for m in msgs.lines if m.lower().startswith("error")]
    return state + (f"; the controller says: {errs[-1]}" if errs else "")


def upload_zmotion(program: str | Path, target: Target, *, lib: ZmotionLibrary, rom: bool = False,
                   run: bool = False, progress: ProgressFn | None = None, banner_timeout: float = 10.0,
                   release_timeout: float = 5.0, poll_interval: float = 0.01, timeout_ms: int = 5000,
                   state_timeout: float = 1.0, keep_open: bool = False) -> tuple[ZmotionUploadResult, Connection | None]:
    """Run steps 1-7 (see module doc). Returns the result and, with ``keep_open``, the open
    connection (for sampling the run; the caller closes it), else None.

    ``banner_timeout``/``release_timeout``: wall seconds to wait for the banner / the released
    line; ``state_timeout``: wall seconds a "stopped" state right after the download may take to
    become "running"; ``poll_interval``: wall seconds between polls of the controller while waiting.
    """
    t0 = time.monotonic()
    emit = progress or (lambda ev: None)
    times: dict[int, float] = {}

    def start(n: int, detail: str = "") -> float:
        emit(ProgressEvent(n, STEPS[n], "start", detail))
        return time.monotonic()

    def done(n: int, since: float, detail: str = "") -> None:
        times[n] = time.monotonic() - since
        emit(ProgressEvent(n, STEPS[n], "done", detail))

    path = Path(program)
    s = start(1, str(path))
    exp = expectation(path)
    lib.require("ZMC_OpenCom" if target.port is not None else "ZMC_OpenEth",
                "ZMC_MakeZarAndDown2" if rom else "ZMC_MakeZarAndRamRun2")
    done(1, s, f"{len(exp.text)} characters; table {exp.table.positions.shape[0]} rows x "
               f"{exp.table.positions.shape[1]} axes, sha256 {exp.table.sha256[:16]}...")

    s = start(2, target.describe())
    try:
        conn = open_target(lib, target, timeout_ms)
    except ZmotionError as exc:
        raise StepFailed(2, f"cannot open {target.describe()}: {exc}") from None
    ok = False
    try:
        limits, unknown = _check_limits(conn, exp)
        done(2, s, "fits" + (f" (not reported, unknown: {', '.join(unknown)})" if unknown else ""))
        stale = _drain_stale(conn)

        shown = controller_name(path)
        s = start(3, ("ROM" if rom else "RAM") + f" as {shown} ({len(exp.data)} bytes)"
                  + (f"; {stale} earlier message line(s) discarded" if stale else ""))
        _download(conn, exp, shown, rom)
        done(3, s, f"the controller shows it as {shown}" + (f"; {conn.stale_lines} earlier message line(s) "
                                                             "read away before ZMC_Resume" if conn.stale_lines else ""))

        msgs = _Messages(conn)
        s = start(4)
        try:
            problem = _settled_problem(conn, msgs, state_timeout, poll_interval)
        except ZmotionError as exc:
            raise StepFailed(4, str(exc)) from None
        if problem:
            raise StepFailed(4, problem + (f"; after the download {conn.resume_error}" if conn.resume_error else ""))
        axes = _program_axes(exp)
        dpos0, dpos_how = read_axes(conn, axes)
        if conn.z.wedged():
            raise StepFailed(4, dpos_how)
        done(4, s, "running" + ("" if dpos0 is not None else f" (DPOS not readable: {dpos_how})"))

        s = start(5)
        banner = _wait_banner(conn, msgs, exp, banner_timeout, poll_interval, state_timeout)
        done(5, s, f"sha256 {banner.sha256[:16] if banner.sha256 else 'none'}... = manifest's")

        s = start(6)
        if exp.banner.sha256 is None:  # the player: its table arrives later over Modbus
            n_values = n_cmds = 0
        else:
            n_values, n_cmds = _verify_table(conn, exp, emit)
        _check_waiting(conn, msgs, dpos0, dpos_how, state_timeout, poll_interval)
        done(6, s, f"{n_values} values equal in {n_cmds} commands" if exp.banner.sha256 else
             "no TABLE to read: the program plays a table written over Modbus later (upload --modbus "
             "reads that back)")

        released = False
        release_note = ""
        if run:
            s = start(7, f"MODBUS_REG({exp.flag_reg})=1")
            if any(RELEASED_LINE in m for m in msgs.lines):  # not before the flag: an earlier run's output
                raise StepFailed(7, f"'{RELEASED_LINE}' arrived before the start flag was set: the messages are "
                                    "an earlier run's, not this download's (was the controller running it already?)")
            release_note = _release(conn, msgs, exp, release_timeout, poll_interval, state_timeout)
            released = True
            done(7, s, "released, running" + (f" ({release_note})" if release_note else ""))
        result = ZmotionUploadResult(
            program=str(path), target=target.describe(), rom=rom, banner=banner, limits=limits,
            unknown_limits=unknown, table_values=n_values, table_commands=n_cmds, released=released,
            seconds=time.monotonic() - t0, step_seconds=times, messages=list(msgs.lines),
            dpos_before=dpos0 or [], release_note=release_note, controller_file=shown,
            motion_check=dpos_how if dpos0 is not None else f"not made: {dpos_how}")
        ok = True
        return result, (conn if keep_open else None)
    finally:
        if not (ok and keep_open):
            conn.close()


def _check_limits(conn: Connection, exp: Expectation) -> tuple[Any, list[str]]:
    """Step 2 after the open: ``?*max``, and the program must fit it. Returns (the
    :class:`~codegen.model.controller_model.ControllerModel`, the limits it did not report)."""
    from codegen.model.controller_model import ControllerModel

    try:
        max_text = conn.execute("?*max")
    except ZmotionError as exc:
        raise StepFailed(2, f"?*max: {exc}") from None
    limits = ControllerModel.from_max_text(normalise_max(max_text))
    problems = _fit_problems(limits, exp)
    if problems:
        raise StepFailed(2, "the program does not fit this controller: " + "; ".join(problems))
    return limits, [name for name, value in _limit_items(limits) if value is None]


def _drain_stale(conn: Connection) -> int:
    """Drop what an earlier program printed (an old banner among it is not this program's);
    the number of lines dropped."""
    try:
        return _drain_messages(conn)
    except ZmotionError as exc:
        if conn.z.wedged():
            raise StepFailed(2, f"ZMC_ReadMessage before the download: {exc}") from None
        return 0  # a library may have no messages to give before a program is there


def _check_waiting(conn: Connection, msgs: "_Messages", dpos0: list[float] | None, dpos_how: str,
                   settle_s: float, poll: float) -> None:
    """The end of step 6: still running, no refusal printed, and no axis moved since step 4
    (read with the same command)."""
    try:
        dpos1 = numbers_reply(conn.execute(dpos_how), dpos_how) if dpos0 is not None else None
        problem = _settled_problem(conn, msgs, settle_s, poll)
    except ZmotionError as exc:
        raise StepFailed(6, str(exc)) from None
    if problem:
        raise StepFailed(6, problem)
    if refusal(msgs):
        raise StepFailed(6, f"the program refused after its banner: {refusal(msgs)}")
    if dpos0 is not None and dpos1 != dpos0:
        moved = [i for i, (a, b) in enumerate(zip(dpos0, dpos1)) if a != b]
        raise StepFailed(6, f"axes {moved} moved before the release (DPOS {dpos0} -> {dpos1}): "
                            "the program does not wait for its start flag")


def _download(conn: Connection, exp: Expectation, shown: str, rom: bool) -> None:
    """Step 3: stage the program's bytes as ``shown`` in a short temporary folder (the
    library's rules, :mod:`hil.zmotion.packing`) and download it from there."""
    try:
        with staged(exp.data, shown) as basfile:
            conn.bas_down(basfile, rom=rom)
    except ZmotionError as exc:
        raise StepFailed(3, str(exc)) from None


def _program_axes(exp: Expectation) -> list[int]:
    """The axis numbers the program drives (the manifest's requirements), else 0..axes-1."""
    req = exp.requirements
    if req is not None and getattr(req, "axes", None):
        return sorted({int(a.axis) for a in req.axes})
    return list(range(exp.banner.axes))


def _limit_items(limits: Any) -> list[tuple[str, Any]]:
    from codegen.model.controller_model import MAX_NAMES

    return [(name, getattr(limits, attr, None)) for name, attr in MAX_NAMES.items()]


def _fit_problems(limits: Any, exp: Expectation) -> list[str]:
    """What ``?*max`` says the program cannot have (unknown limits are not checked)."""
    if exp.requirements is not None:
        return list(limits.fits(exp.requirements))
    problems = []  # no requirements in the manifest: at least the TABLE range and the axes
    b = exp.banner
    end = b.table_start + b.rows * b.axes
    if limits.table_size is not None and end > limits.table_size:
        problems.append(f"TABLE({b.table_start}..{end - 1}) does not fit TABLE of {limits.table_size} entries")
    if limits.max_axes is not None and b.axes > limits.max_axes:
        problems.append(f"{b.axes} axes, the controller has {limits.max_axes}")
    return problems


def _drain_messages(conn: Connection, max_reads: int = READS_PER_POLL) -> int:
    """Read and drop what is waiting in the message buffer (at most ``max_reads`` calls);
    returns the number of line ends dropped."""
    dropped = 0
    for _ in range(max_reads):
        chunk = conn.read_message()
        if not chunk:
            break
        dropped += chunk.count("\n") or 1
    return dropped


def _settled_problem(conn: Connection, msgs: _Messages, settle_s: float, poll: float) -> str | None:
    """:func:`_state_problem`, but a "stopped" (0) state is read again for up to ``settle_s``
    wall seconds (a controller may report 0 for a moment, e.g. until the task starts), unless
    the program has printed a refusal or an error."""
    st = conn.state()
    problem = _state_problem(conn, msgs, st)
    settle = time.monotonic() + settle_s
    while problem and st == 0 and time.monotonic() < settle and \
            not any(REFUSED_PREFIX in m or m.lower().startswith("error") for m in msgs.lines):
        time.sleep(poll)
        st = conn.state()  # one read per round: the state that decides is the one shown
        problem = _state_problem(conn, msgs, st)
    return problem


def _wait_banner(conn: Connection, msgs: _Messages, exp: Expectation, timeout: float,
                 poll: float, settle_s: float = 1.0) -> Banner:
    deadline = time.monotonic() + timeout
    zero_since: float | None = None
    try:
        while True:
            batch = msgs.take()
            refused = refusal(msgs)  # every line so far: one after the banner in this batch too
            if refused:
                raise StepFailed(5, f"the program refused to start: {refused}")
            for line in batch:
                got = Banner.parse(line)
                if got is not None:
                    return _check_banner(got, exp)
                if line.lstrip("> \t").startswith(BANNER_PREFIX):
                    raise StepFailed(5, f"unreadable banner {line.strip()[:120]!r}")
            st = conn.state()
            problem = _state_problem(conn, msgs, st)
            if problem and st == 0 and not any(REFUSED_PREFIX in m for m in msgs.lines):
                # stopped for a moment (see _settled_problem): fail only when it lasts
                zero_since = time.monotonic() if zero_since is None else zero_since
                if time.monotonic() - zero_since < settle_s:
                    problem = None
            else:
                zero_since = None
            if problem:
                raise StepFailed(5, f"no banner: {problem}")
            if time.monotonic() > deadline:
                raise StepFailed(5, f"no banner within {timeout:g} s (program printed "
                                    f"{len(msgs.lines)} line(s)); is this a program generated by zmc-gait?")
            time.sleep(poll)
    except ZmotionError as exc:
        raise StepFailed(5, str(exc)) from None


def refusal(msgs: "_Messages") -> str | None:
    """The first ``zmc-gait: refused`` line the program printed since the download, or None."""
    for m in msgs.lines:
        if REFUSED_PREFIX in m:
            return m.strip()
    return None


def _check_banner(got: Banner, exp: Expectation) -> Banner:
    want = exp.banner
    if got.sha256 != want.sha256:
        raise StepFailed(5, f"banner sha256={got.sha256 or 'none'} is not the manifest's pulse table "
                            f"sha256={want.sha256 or 'none'}: the controller runs a different table")
    for name in ("rows", "axes", "table_start", "start_reg"):
        if getattr(got, name) != getattr(want, name):
            raise StepFailed(5, f"banner {name}={getattr(got, name)}, the manifest says {getattr(want, name)}")
    return got


def numbers_reply(reply: str, cmd: str) -> list[float]:
    """The numbers of a reply to ``cmd``; an echo of the command in front is dropped."""
    text = reply.lstrip()
    if text.startswith(cmd):
        text = text[len(cmd):]
    return parse_numbers(text)


class _TableReader:
    """Reads TABLE values. First as the vendor's ``ZAux_Direct_GetTable`` does:
    ``?TABLE(i) TABLE(i+1) ...`` through ``ZMC_DirectCommand``. If the first such command fails
    or answers the wrong count, ``ZMC_Execute`` is tried, then one value a command
    (``?TABLE(i)``); the first that answers right is used from then on (``mode``)."""

    MODES = ("direct", "execute", "single-direct", "single-execute")

    def __init__(self, conn: Connection) -> None:
        self.conn = conn
        self.mode: str | None = None
        self.commands = 0

    def _ask(self, mode: str, cmd: str) -> list[float]:
        self.commands += 1
        reply = self.conn.direct(cmd) if mode.endswith("direct") else self.conn.execute(cmd)
        return numbers_reply(reply, cmd)

    def _read(self, mode: str, idx: list[int]) -> list[float]:
        if mode.startswith("single"):
            out = []
            for t in idx:
                got = self._ask(mode, f"?TABLE({t})")
                if len(got) != 1:
                    raise StepFailed(6, f"?TABLE({t}) answered {len(got)} values, expected 1")
                out.extend(got)
            return out
        cmd = "?" + " ".join(f"TABLE({t})" for t in idx)
        got = self._ask(mode, cmd)
        if len(got) != len(idx):
            raise StepFailed(6, f"{cmd} answered {len(got)} values, expected {len(idx)}")
        return got

    def read(self, idx: list[int]) -> list[float]:
        """The values of TABLE(idx...)."""
        if self.mode is not None:
            try:
                return self._read(self.mode, idx)
            except ZmotionError as exc:
                raise StepFailed(6, f"TABLE({idx[0]}..{idx[-1]}): {exc}") from None
        tried = []
        for mode in self.MODES:
            if mode.endswith("direct") and not self.conn.z.has("ZMC_DirectCommand"):
                continue
            try:
                got = self._read(mode, idx)
            except (ZmotionError, StepFailed) as exc:
                if self.conn.z.wedged():
                    raise StepFailed(6, str(exc)) from None
                tried.append(f"{mode}: {getattr(exc, 'reason', exc)}")
                continue
            self.mode = mode
            return got
        raise StepFailed(6, f"TABLE({idx[0]}..{idx[-1]}) could not be read: " + "; ".join(tried))


def _verify_table(conn: Connection, exp: Expectation, emit: ProgressFn) -> tuple[int, int]:
    """Read TABLE back, 15 values a command, and compare with the pulse table as float32."""
    b = exp.banner
    want = np.asarray(exp.table.positions, dtype=np.float64).ravel().astype(np.float32)
    n = want.size
    reader = _TableReader(conn)
    for i in range(0, n, TABLE_PER_COMMAND):
        k = min(TABLE_PER_COMMAND, n - i)
        idx = [b.table_start + i + j for j in range(k)]
        got = reader.read(idx)
        g = np.asarray(got, dtype=np.float64)
        w = want[i:i + k].astype(np.float64)
        bad = np.flatnonzero(g != w)
        if bad.size:
            j = int(bad[0])
            flat = i + j
            row, col = divmod(flat, b.axes)
            raise StepFailed(6, f"TABLE({b.table_start + flat}) = {got[j]:g} on the controller, the pulse "
                                f"table has {float(w[j]):g} (row {row}, axis column {col})")
        emit(ProgressEvent(6, STEPS[6], "progress", done=i + k, total=n))
    return n, reader.commands


#: Wall seconds after ``MODBUS_REG(F)=1`` without the released line before the flag is written
#: once more through ``ZMC_Modbus_Set4x`` (a library that accepts the assignment but drops it).
RELEASE_REWRITE_S = 1.0
#: State polls after the released line before the release counts as done (a program that
#: dies right after it starts must not be reported as running).
SETTLE_POLLS = 10


def read_flag(conn: Connection, reg: int) -> int | None:
    """The start flag as the controller holds it: ``?MODBUS_REG(reg)``, else
    ``ZMC_Modbus_Get4x``; None if neither answers."""
    cmd = f"?MODBUS_REG({int(reg)})"
    try:
        got = numbers_reply(conn.execute(cmd), cmd)
        if len(got) == 1:
            return int(got[0])
    except ZmotionError:
        if conn.z.wedged():
            return None
    if conn.z.has("ZMC_Modbus_Get4x"):
        try:
            return int(np.int16(conn.get4x(int(reg), 1)[0]))
        except ZmotionError:
            return None
    return None


def _release(conn: Connection, msgs: _Messages, exp: Expectation, timeout: float, poll: float,
             settle_s: float = 1.0) -> str:
    """Step 7; returns "" when the program said it was released, else a note saying why the
    release still counts (the flag reads back 1 and the program runs, its line did not come)."""
    try:
        set_flag(conn, exp.flag_reg)
        t_set = time.monotonic()
        deadline = t_set + timeout
        settle = -1
        rewritten = False
        zero_since: float | None = None
        while True:
            if (not rewritten and settle < 0 and time.monotonic() - t_set > RELEASE_REWRITE_S
                    and conn.z.has("ZMC_Modbus_Set4x")):
                # the online assignment was taken but not acted on: the same register over Modbus
                rewritten = True
                conn.set4x(int(exp.flag_reg), [1])
            msgs.poll()
            if refusal(msgs):
                raise StepFailed(7, f"the program refused: {refusal(msgs)}")
            st = conn.state()
            if st == 100:
                msgs.poll()
                errs = [m for m in msgs.lines if m.lower().startswith("error")]
                raise StepFailed(7, "the program stopped with an error after the release"
                                    + (f": {errs[-1]}" if errs else " (controller state 100)"))
            if settle < 0 and any(RELEASED_LINE in m for m in msgs.lines):
                settle = 0
            if settle >= 0:
                settle += 1
                if settle > SETTLE_POLLS:
                    return _still_running(conn, msgs, st, settle_s, poll)
            elif st != 1:
                now = time.monotonic()
                zero_since = now if zero_since is None else zero_since
                if st != 0 or now - zero_since >= settle_s:  # 0 for a moment is re-read
                    raise StepFailed(7, f"the program did not start: controller state {st} "
                                        f"({STATE_NAMES.get(st, 'unknown')})")
            else:
                zero_since = None
            if time.monotonic() > deadline:
                flag = read_flag(conn, exp.flag_reg)
                if flag == 1 and st == 1:
                    return (f"MODBUS_REG({exp.flag_reg}) reads 1 and the program runs, but its "
                            f"'{RELEASED_LINE}' line did not arrive within {timeout:g} s")
                raise StepFailed(7, f"no '{RELEASED_LINE}' within {timeout:g} s after MODBUS_REG({exp.flag_reg})=1 "
                                    f"(the flag reads {'nothing' if flag is None else flag}, controller state {st})")
            time.sleep(poll)
    except ZmotionError as exc:
        raise StepFailed(7, str(exc)) from None


def _still_running(conn: Connection, msgs: "_Messages", st: int, settle_s: float, poll: float) -> str:
    """The end of step 7: the program must run (a 0 is read again for ``settle_s``) and must not
    have refused; "" when it does, else :class:`StepFailed`."""
    settle = time.monotonic() + settle_s
    while st == 0 and time.monotonic() < settle:
        time.sleep(poll)
        st = conn.state()
    msgs.poll()
    if refusal(msgs):
        raise StepFailed(7, f"the program refused: {refusal(msgs)}")
    if st != 1:
        raise StepFailed(7, f"the program is not running after its release: controller state {st} "
                            f"({STATE_NAMES.get(st, 'unknown')})")
    return ""


def set_flag(conn: Connection, reg: int) -> None:
    """The release: the online command ``MODBUS_REG(reg)=1``; if the library refuses it, the
    same register through ``ZMC_Modbus_Set4x`` (holding register ``reg``)."""
    try:
        conn.execute(f"MODBUS_REG({int(reg)})=1")
    except ZmotionError as exc:
        if not conn.z.has("ZMC_Modbus_Set4x"):
            raise
        try:
            conn.set4x(int(reg), [1])
        except ZmotionError as exc2:
            raise ZmotionError(exc.call, exc.code, exc.description,
                               f"MODBUS_REG({reg})=1; ZMC_Modbus_Set4x too: {exc2}") from None


def target_from_options(port: str | None, ip: str | None, baud: int | None = None) -> Target:
    """``--port N`` (a COM number: ``ZMC_OpenCom(N)``, /dev/ttyS<N> on Linux) or ``--ip ADDR``;
    one-line :class:`codegen.errors.ParameterError` (exit 2) otherwise."""
    from codegen.checks import show_value
    from codegen.errors import ParameterError

    if (port is None) == (ip is None):
        raise ParameterError("--via zmotion needs exactly one of --port N (serial port number: Linux "
                             "/dev/ttyS<N>) or --ip ADDR")
    if port is not None:
        p = str(port).strip()
        m = re.fullmatch(r"(?:/dev/ttyS|COM)?(\d{1,3})", p, flags=re.IGNORECASE)
        if m is None or int(m.group(1)) > 255:
            raise ParameterError(f"--port {show_value(p)}: --via zmotion takes a serial port number 0..255 "
                                 "(ZMC_OpenCom(N) opens /dev/ttyS<N>; link a USB adapter there, e.g. "
                                 "ln -s /dev/ttyUSB0 /dev/ttyS10 and --port 10)")
        return Target(port=int(m.group(1)), baud=baud)
    addr = str(ip).strip()
    if not re.fullmatch(r"[0-9]{1,3}(\.[0-9]{1,3}){3}", addr) or any(int(x) > 255 for x in addr.split(".")):
        raise ParameterError(f"--ip {show_value(addr)}: expected an IPv4 address such as 192.168.0.11")
    return Target(ip=addr)
