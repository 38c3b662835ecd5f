"""A simulated Zmotion ZMC432 that runs ZBasic programs in simulated time.

Time model
----------
Time advances in servo ticks of ``servo_period`` seconds.  Row ``k`` of the trace
is DPOS at the end of tick ``k`` (time ``k * servo_period``); row 0 is the state at
t = 0 before any motion.  At each tick boundary ``k`` the controller, in order,
(1) applies scripted input changes due at ``k``, (2) lets every task run, in
task-number order, until it blocks, ends or has used ``statements_per_tick``
statements; then the motion of tick ``k+1`` is computed.  A move issued at
boundary ``k`` therefore produces its first position in row ``k+1``, and a
``MOVE_PT(n, ...)`` issued at ``k`` onto an idle group ends exactly in row ``k+n``.

The simulator never runs the interpreter for ticks in which nothing can happen:
it jumps straight to the next event (segment end, DELAY expiry, scripted input,
a task that still has work) and renders the trace for whole segments with
numpy.  ``WAIT UNTIL`` conditions are classified at compile time: conditions on
DPOS/MPOS are re-evaluated every tick, conditions on IDLE at every motion event,
others whenever something that could change them happened (which is exactly
equivalent to re-evaluating them every tick).  The common state of a streamed program (one
task blocked on a full motion buffer or in ``WAIT IDLE`` while PT segments chain, the other tasks
waiting for inputs) is fast-forwarded segment by segment by ``_stream``, with exactly the same tick
semantics as the generic event loop.

Motion model
------------
* One motion buffer per *base axis* (the first axis of the group a move is issued
  on).  ``buffer_capacity`` counts moves waiting behind the executing one; a move
  command on a full buffer blocks its task until a slot frees.
* ``MOVE_PT(n, d...)`` / ``MOVE_PTABS(n, p...)``: exact linear interpolation, at
  tick ``j`` of ``n``: ``p0*(1-j/n) + p1*(j/n)`` (so the segment end is exactly the
  target).  Consecutive segments run back to back with no idle tick, with or
  without ``MERGE``.
* ``MOVE`` / ``MOVEABS``: trapezoidal (triangular when short) profile on the
  vector of the move's axes, using SPEED/ACCEL/DECEL of the base axis as vector
  speed/accel/decel, starting and ending at zero speed; the segment lasts
  ``ceil(T / servo_period)`` ticks where ``T`` is the continuous profile duration.
  ``MERGE`` velocity blending of MOVE segments is not modelled.
* ``MOVE_DELAY(ms)``: a buffered pause of ``round(ms / servo_ms)`` ticks.
* ``RAPIDSTOP`` / ``CANCEL`` stop instantly (no deceleration ramp): the position
  of the boundary at which the command runs is held from the next row on.  After
  ``RAPIDSTOP(2)`` or ``RAPIDSTOP(3)`` the controller is *latched* (setting
  ``rapidstop_latch``, default True): further moves are discarded until
  ``DATUM(0)``.  Set ``rapidstop_latch = False`` to let later moves run.
* MPOS = DPOS (ideal axes); ATYPE, SRAMP and soft limits are stored only.
"""

from __future__ import annotations

import math
import struct
from array import array
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from .zbasic import BasicError, compile_source
from .zbasic import names as N
from .zbasic.compiler import Expr, Instr, Unit
from .zbasic.runtime_math import ENV as _MATH_ENV
from .zbasic.runtime_math import BasicRuntimeError, format_number

__all__ = ["SimulatedController", "Trace"]

# task states
_READY, _DELAY, _BUF, _IDLE, _UNTIL, _LOADED, _DEAD = range(7)
# op return codes (non-negative values are the next pc)
_RELOAD = -1  # the op changed t.code / t.pc / t.L
_STOP = -2  # the op blocked or ended the task (t.pc set by the op)
# move kinds
_PTABS, _PTREL, _LINABS, _LINREL, _MDELAY = range(5)
_MOVE_KIND = {"MOVE_PTABS": _PTABS, "MOVE_PT": _PTREL, "MOVEABS": _LINABS, "MOVE": _LINREL, "MOVE_DELAY": _MDELAY}

#: helpers whose presence in a condition means it reads more than digital I/O
_NON_IO = ("G[", "L[", "_TM", "_tab", "_mreg", "_mlong", "_par", "_ag", "_dpos", "_idle", "t.")

#: positions (user units) beyond this are refused (keeps every profile computation finite)
MAX_POS = 1e15

_DPOS = N.PID["DPOS"]
_MPOS = N.PID["MPOS"]
_IDLEP = N.PID["IDLE"]
_UNITS = N.PID["UNITS"]
_SPEED = N.PID["SPEED"]
_ACCEL = N.PID["ACCEL"]
_DECEL = N.PID["DECEL"]


# ---------------------------------------------------------------------------------------------
@dataclass
class Trace:
    """DPOS of every axis at every servo tick.

    Attributes:
        ticks: int64 (n,), absolute tick numbers of the rows (row k = end of tick k).
        dpos: float64 (n, axes), demand positions in user units.
        units: float64 (axes,), UNITS (pulses per user unit) at the end of the run.
        servo_period: seconds per tick.
        timed_out: True when ``run`` stopped at ``seconds`` with a task alive or an axis moving.
        console: PRINT output, one entry per PRINT.
        estop_tick: boundary tick at which the first RAPIDSTOP ran (rows after it are held), or None.
        console_ticks: tick at which each console entry was printed.
        stop_reason: "finished", "timeout", "waiting" (only tasks waiting for inputs were left),
            "halted" (HALT), or "running" (incremental API).
    """

    ticks: np.ndarray
    dpos: np.ndarray
    units: np.ndarray
    servo_period: float
    timed_out: bool = False
    console: list[str] = field(default_factory=list)
    estop_tick: int | None = None
    console_ticks: list[int] = field(default_factory=list)
    stop_reason: str = "running"

    def pulses(self) -> np.ndarray:
        """Commanded positions in pulses: ``dpos * units`` (float64, shape (n, axes))."""
        return self.dpos * self.units

    @property
    def times(self) -> np.ndarray:
        """Row times in seconds."""
        return self.ticks * self.servo_period

    def save(self, path: str) -> None:
        """Write the trace to a ``.npz`` file (no pickles)."""
        np.savez(
            path,
            ticks=self.ticks,
            dpos=self.dpos,
            units=self.units,
            servo_period=np.float64(self.servo_period),
            timed_out=np.bool_(self.timed_out),
            console=np.array(self.console, dtype=str),
            console_ticks=np.array(self.console_ticks, dtype=np.int64),
            estop_tick=np.int64(-1 if self.estop_tick is None else self.estop_tick),
            stop_reason=np.array(self.stop_reason),
        )

    @classmethod
    def load(cls, path: str) -> "Trace":
        """Read a trace written by :meth:`save`."""
        with np.load(path, allow_pickle=False) as z:
            est = int(z["estop_tick"])
            return cls(
                ticks=z["ticks"].astype(np.int64),
                dpos=z["dpos"].astype(np.float64),
                units=z["units"].astype(np.float64),
                servo_period=float(z["servo_period"]),
                timed_out=bool(z["timed_out"]),
                console=[str(s) for s in z["console"]],
                estop_tick=None if est < 0 else est,
                console_ticks=[int(v) for v in z["console_ticks"]],
                stop_reason=str(z["stop_reason"]),
            )


class _Queue:
    """Motion buffer of one base axis."""

    __slots__ = ("key", "pending", "active")

    def __init__(self, key: int) -> None:
        self.key = key
        self.pending: deque = deque()
        self.active: list | None = None  # [kind, s, end, axes, p0, p1, n, logref, prof]


class _Task:
    __slots__ = ("id", "code", "pc", "L", "unit", "stack", "group", "base", "state", "wake", "queue",
                 "stash", "cond", "cond_dep", "cond_io", "kf_io", "online")

    def __init__(self, tid: int, code: list, unit: Unit, L: list, group: tuple[int, ...]) -> None:
        self.id = tid
        self.code = code
        self.pc = 0
        self.L = L
        self.unit = unit
        self.stack: list[tuple] = []
        self.group = group
        self.base = group[0]
        self.state = _READY
        self.wake = 0
        self.queue: _Queue | None = None
        self.stash: tuple | None = None
        self.cond: Callable | None = None
        self.cond_dep = 0
        self.cond_io = False  # WAIT UNTIL condition reads only IN/OP and constants
        self.kf_io = -1  # I/O version at which the condition was last found false
        self.online = False


class _Halt(Exception):
    pass


# ---------------------------------------------------------------------------------------------
class SimulatedController:
    """A ZMC432 simulated tick by tick in simulated time.

    Args:
        axes: number of axes.
        servo_period: seconds per servo tick (1 ms on the ZMC432).
        buffer_capacity: motion buffer entries per base axis (moves waiting behind the current one).
        table_size: number of TABLE entries (float32).
        n_inputs, n_outputs: digital I/O counts.
        modbus_regs: number of 16-bit MODBUS_REG registers.

    Settings (attributes, may be changed after construction): ``statements_per_tick`` (1000),
    ``max_tasks`` (22), ``rapidstop_latch`` (True), ``online_statement_limit`` (100 000).

    State arrays ``table`` (float32, TABLE), ``modbus_regs`` (uint16, MODBUS_REG), ``inputs`` and
    ``outputs`` (int8, 0/1) are created once: a host (e.g. a Modbus slave) may read and write them in
    place between :meth:`advance` calls, but must not rebind them.  ``console`` holds one entry per
    PRINT (``console_ticks`` the tick of each); ``tick`` is the current boundary.
    """

    def __init__(self, axes: int = 8, servo_period: float = 0.001, buffer_capacity: int = 128,
                 table_size: int = 500_000, n_inputs: int = 24, n_outputs: int = 12,
                 modbus_regs: int = 65536) -> None:
        if axes < 1:
            raise ValueError("axes must be >= 1")
        if not servo_period > 0:
            raise ValueError("servo_period must be > 0")
        if buffer_capacity < 1:
            raise ValueError("buffer_capacity must be >= 1")
        self.axes = int(axes)
        self.servo_period = float(servo_period)
        self.buffer_capacity = int(buffer_capacity)
        self.table_size = int(table_size)
        self.n_inputs = int(n_inputs)
        self.n_outputs = int(n_outputs)
        self.n_modbus = int(modbus_regs)
        self.statements_per_tick = 1000
        self.max_tasks = 22
        self.rapidstop_latch = True
        self.online_statement_limit = 100_000
        self._fast = True  # fast-forward loop for streamed PT moves (False: generic event loop only)
        self.table = np.zeros(self.table_size, dtype=np.float32)
        self.modbus_regs = np.zeros(self.n_modbus, dtype=np.uint16)
        self.inputs = np.zeros(self.n_inputs, dtype=np.int8)
        self.outputs = np.zeros(self.n_outputs, dtype=np.int8)
        self.load("", "<empty>")

    # -- public API ----------------------------------------------------------------------------
    def load(self, source: str, filename: str = "<program>") -> None:
        """Parse and compile ``source`` and reset the controller (axes, tasks, TABLE, I/O, trace).

        Raises:
            BasicError: located syntax or semantic error; the previous program stays loaded.
        """
        prog = compile_source(source, filename)
        self._program = prog
        self._reset()
        self._units: dict[str, tuple[list, Unit]] = {}
        self._units[""] = (self._build(prog.main), prog.main)
        for name, u in prog.subs.items():
            self._units[name] = (self._build(u), u)

    def start(self) -> None:
        """Start task 0 (the main program) from the current state."""
        if 0 in self._tasks:
            raise BasicError(self._program.filename, 1, 1, "task 0 is already running")
        code, unit = self._units[""]
        self._new_task(0, code, unit, [])
        self._ran_tick = -1

    def advance(self, seconds: float) -> None:
        """Advance simulated time by ``round(seconds / servo_period)`` ticks."""
        n = int(round(seconds / self.servo_period))
        if n < 0:
            raise ValueError("seconds must be >= 0")
        self._guarded(self.tick + n, False, False)

    def run(self, seconds: float = 10.0, inputs: list[tuple[float, int, int]] | None = None, *,
            stop_when_waiting: bool = True) -> Trace:
        """Start task 0 and run until everything ended or ``seconds`` simulated seconds elapsed.

        Args:
            seconds: simulated time limit in seconds.
            inputs: ``(time_s, input_no, state)`` changes, applied at boundary ``round(time_s/servo_period)``.
            stop_when_waiting: also stop (``stop_reason="waiting"``, not timed out) when no axis moves and
                every live task waits for a condition nothing but a future external input could change
                (e.g. an e-stop task in ``WAIT UNTIL IN(0) = ON``) and no scripted input is left.

        Returns:
            the :class:`Trace` from load time to the stop.
        """
        if inputs:
            self.schedule_inputs(inputs)
        self.start()
        end = self.tick + int(round(seconds / self.servo_period))
        reason = self._guarded(end, True, stop_when_waiting)
        tr = self.trace
        tr.stop_reason = reason
        tr.timed_out = reason == "timeout"
        return tr

    def stop(self) -> None:
        """Stop all tasks and cancel all motion (current and buffered), holding the current positions."""
        self._kill_all_tasks()
        for q in list(self._queues.values()):
            self._cancel_queue(q, 2)

    def online(self, line: str) -> str:
        """Execute an online command line as a PC would and return the reply text.

        ``"?DPOS(0)"`` -> ``"123"``; ``"?*DPOS"`` -> all axes separated by spaces; ``"UNITS(3)=1000"``
        -> ``""``.  Several statements may be separated by newlines or ``:``; the replies of several
        PRINTs are joined with newlines.  The command runs in the current tick and must not block
        (WAIT, DELAY and a move on a full buffer are refused).

        Raises:
            BasicError: bad command (file name ``<online>``).
        """
        prog = compile_source(line, "<online>", base=self._program, online=True)
        code = self._build(prog.main)
        t = _Task(-1, code, prog.main, self._new_frame(prog.main, []), tuple(range(self.axes)))
        t.online = True
        self._online_out = []
        try:
            self._exec(t, self.online_statement_limit, online=True)
        except _Halt:
            pass
        if t.state == _READY:
            raise BasicError("<online>", 1, 1, "online command did not finish (statement limit)")
        if t.state != _DEAD:
            raise BasicError("<online>", 1, 1, "command not allowed online (it would block)")
        self._trace_cache = None
        self._recheck = True
        self._io_version += 1
        return "\n".join(self._online_out)

    def set_input(self, n: int, state: int) -> None:
        """Set digital input ``n`` (0/1) now; tasks see it at the next boundary they run."""
        if not 0 <= n < self.n_inputs:
            raise ValueError(f"input {n} out of range 0..{self.n_inputs - 1}")
        self.inputs[n] = 1 if state else 0
        self._recheck = True
        self._io_version += 1

    def schedule_inputs(self, inputs: list[tuple[float, int, int]]) -> None:
        """Schedule ``(time_s, input_no, state)`` input changes (absolute simulated time)."""
        for tm, n, st in inputs:
            if not 0 <= int(n) < self.n_inputs:
                raise ValueError(f"input {n} out of range 0..{self.n_inputs - 1}")
            k = max(int(round(float(tm) / self.servo_period)), self.tick)
            self._in_events.append((k, int(n), 1 if st else 0))
        self._in_events.sort(key=lambda e: e[0])

    @property
    def running(self) -> bool:
        """True while a task is alive or an axis is moving or has buffered moves."""
        return bool(self._tasks) or self._motion_busy()

    @property
    def time(self) -> float:
        """Current simulated time in seconds."""
        return self.tick * self.servo_period

    @property
    def trace(self) -> Trace:
        """The trace from load time to the current tick (rendered on demand, cached)."""
        if self._trace_cache is None or self._trace_cache[0] != (self.tick, self._version):
            tr = self._render()
            self._trace_cache = ((self.tick, self._version), tr)
        return self._trace_cache[1]

    def dpos(self, axis: int) -> float:
        """Current DPOS of ``axis`` in user units."""
        return self._cur_pos(axis)

    def param(self, name: str, axis: int) -> float:
        """Current value of axis parameter ``name`` (e.g. ``"SPEED"``) of ``axis``."""
        pid = N.PID[name.upper()]
        if pid in (_DPOS, _MPOS):
            return self._cur_pos(axis)
        if pid == _IDLEP:
            return -1.0 if self._axis_idle(axis) else 0.0
        return self._par[pid][axis]

    # -- state -----------------------------------------------------------------------------------
    def _reset(self) -> None:
        ax = self.axes
        self.tick = 0
        self._ran_tick = -1
        self._recheck = False
        self._execs = 0
        self._io_version = 0
        self._version = 0
        self._trace_cache: tuple | None = None
        self.console: list[str] = []
        self.console_ticks: list[int] = []
        self._online_out: list[str] = []
        self.table[:] = 0
        self.modbus_regs[:] = 0
        self.inputs[:] = 0
        self.outputs[:] = 0
        self._par = [[p.default] * ax for p in N.PARAM_BY_ID]
        self._pos = [0.0] * ax
        self._init_pos = [0.0] * ax
        self._owner: list[_Queue | None] = [None] * ax
        self._queues: dict[int, _Queue] = {}
        self._busy: list[_Queue] = []  # queues with an active segment
        self._blocked_qs: list[_Queue] = []  # queues whose head waits for axes owned elsewhere
        # PT segments per axes tuple: [starts, tick counts, ticks run (cut), [(index, start position)] of
        # the segments not chained to the previous one, targets (flat, len(axes) per segment)]
        self._pt_log: dict[tuple[int, ...], list] = {}
        self._trap_log: list[list] = []
        self._set_log: list[tuple[int, int, float]] = []
        self._tasks: dict[int, _Task] = {}
        self._order: list[_Task] = []
        self._in_events: list[tuple[int, int, int]] = []
        self._in_idx = 0
        self._latched = False
        self._halted = False
        self.estop_tick: int | None = None
        prog = self._program
        G: list[Any] = [0.0] * prog.n_globals
        for _name, (slot, size) in prog.global_arrays.items():
            G[slot] = [0.0] * size
        self._G = G
        self._env = self._make_env()

    def _new_frame(self, unit: Unit, args: list[float]) -> list:
        L: list[Any] = [0.0] * unit.n_slots
        for i, v in enumerate(args):
            L[i] = float(v)
        for _n, (slot, size) in unit.local_arrays.items():
            L[slot] = [0.0] * size
        return L

    def _new_task(self, tid: int, code: list, unit: Unit, args: list[float]) -> _Task:
        t = _Task(tid, code, unit, self._new_frame(unit, args), tuple(range(self.axes)))
        self._tasks[tid] = t
        self._order = [self._tasks[k] for k in sorted(self._tasks)]
        return t

    def _end_task(self, t: _Task) -> None:
        t.state = _DEAD
        if self._tasks.get(t.id) is t:
            del self._tasks[t.id]
            self._order = [self._tasks[k] for k in sorted(self._tasks)]

    def _kill_all_tasks(self) -> None:
        for t in list(self._tasks.values()):
            t.state = _DEAD
        self._tasks.clear()
        self._order = []

    # -- run-time environment for compiled expressions --------------------------------------------
    def _make_env(self) -> dict[str, Any]:
        env = dict(_MATH_ENV)
        table = self.table
        tsize = self.table_size
        regs = self.modbus_regs
        nreg = self.n_modbus
        inputs = self.inputs
        outputs = self.outputs
        nin, nout = self.n_inputs, self.n_outputs
        par = self._par
        nax = self.axes
        R = BasicRuntimeError

        def _tab(x: float) -> float:
            i = int(x)
            if 0 <= i < tsize:
                return table.item(i)
            raise R(f"TABLE index {i} out of range 0..{tsize - 1}")

        def _in(x: float) -> float:
            i = int(x)
            if 0 <= i < nin:
                return 1.0 if inputs[i] else 0.0
            raise R(f"IN({i}) out of range 0..{nin - 1}")

        def _op(x: float) -> float:
            i = int(x)
            if 0 <= i < nout:
                return 1.0 if outputs[i] else 0.0
            raise R(f"OP({i}) out of range 0..{nout - 1}")

        def _mreg(x: float) -> float:
            i = int(x)
            if 0 <= i < nreg:
                return float(regs[i])
            raise R(f"MODBUS_REG index {i} out of range 0..{nreg - 1}")

        def _mlong(x: float) -> float:
            i = int(x)
            if 0 <= i < nreg - 1:
                v = int(regs[i]) | (int(regs[i + 1]) << 16)
                return float(v - (1 << 32) if v >= (1 << 31) else v)
            raise R(f"MODBUS_LONG index {i} out of range 0..{nreg - 2}")

        def _par(pid: int, x: float) -> float:
            a = int(x)
            if 0 <= a < nax:
                return par[pid][a]
            raise R(f"axis {a} out of range 0..{nax - 1}")

        def _dpos(x: float) -> float:
            a = int(x)
            if 0 <= a < nax:
                return self._cur_pos(a)
            raise R(f"axis {a} out of range 0..{nax - 1}")

        def _idle(x: float) -> float:
            a = int(x)
            if 0 <= a < nax:
                return -1.0 if self._axis_idle(a) else 0.0
            raise R(f"axis {a} out of range 0..{nax - 1}")

        def _ag(arr: list, x: float) -> float:
            i = int(x)
            if 0 <= i < len(arr):
                return arr[i]
            raise R(f"array index {i} out of range 0..{len(arr) - 1}")

        def _tabx(i: int) -> float:
            raise R(f"TABLE index {i} out of range 0..{tsize - 1}")

        def _inx(i: int) -> float:
            raise R(f"IN({i}) out of range 0..{nin - 1}")

        self._env_names = [n for n in list(_MATH_ENV) + ["_INP", "_NIN", "_inx", "_TM", "_TN", "_tabx", "_tab",
                                                         "_in", "_op", "_mreg", "_mlong", "_par", "_dpos",
                                                         "_idle", "_ag"] if not n.startswith("__")]
        env.update(_INP=memoryview(inputs), _NIN=nin, _inx=_inx, _TM=memoryview(table), _TN=tsize, _tabx=_tabx, _tab=_tab, _in=_in, _op=_op, _mreg=_mreg, _mlong=_mlong, _par=_par, _dpos=_dpos,
                   _idle=_idle, _ag=_ag, G=self._G)
        return env

    def _lam(self, exprs: list[Expr], tuple_: bool = False, split: bool = False) -> Callable:
        """Compile expression sources into ``f(t, L)`` returning a value (or a tuple if ``tuple_``).

        With ``split``, ``f`` returns ``(first value, tuple of the other values)``.
        """
        if not (tuple_ or split):
            return self._lam_src(exprs[0].src, set())
        extra: set[str] = set()
        try:
            if split:
                return self._lam_src(f"({exprs[0].src}, {self._tuple_src(exprs[1:], extra)})", extra)
            return self._lam_src(self._tuple_src(exprs, extra), extra)
        except Exception:  # the fused / split source nests deeper: fall back to the plain tuple
            f = self._lam_src("(" + "".join(e.src + ", " for e in exprs) + ")", set())
            if split:
                return lambda t, L, f=f: ((v := f(t, L))[0], v[1:])
            return f

    def _lam_src(self, body: str, extra: set[str]) -> Callable:
        # bind the run-time names the body uses as defaults: local loads are faster than global ones
        binds = "".join(f", {n}={n}" for n in self._env_names if n in body)
        binds += "".join(f", {n}={n}" for n in sorted(extra))
        return eval(f"lambda t, L, G=G{binds}: {body}", self._env)  # noqa: S307 - generated from the AST

    def _inline_op(self, name: str, *stmts: str) -> Callable | None:
        """An op ``name(t)`` running ``stmts`` with the expressions inlined (no call per expression).

        The statements may use ``L`` (the task's frame) and ``G``.  Returns None if the source does not
        compile (the caller then uses its closure over the ``_lam`` function, which did compile).
        """
        body = "".join(f"    {x}\n" for x in stmts)
        if "L[" in body:
            body = "    L = t.L\n" + body
        binds = "".join(f", {n}={n}" for n in self._env_names if n in body)
        ns: dict[str, Any] = {}
        try:
            exec(f"def {name}(t, G=G{binds}):\n{body}", self._env, ns)  # noqa: S102 - generated from the AST
        except Exception:
            return None
        return ns[name]

    def _tuple_src(self, exprs: list[Expr], extra: set[str]) -> str:
        """Source of the tuple of the values of ``exprs`` (evaluated left to right).

        A run of two or more TABLE reads at consecutive indices (``TABLE(i), TABLE(i + 1), ...`` with
        the same non-constant part, or constant indices) becomes one ``struct`` read of the run, used
        when the index of its first entry is integral and the whole run is in range (then every entry
        reads exactly what its own expression would); otherwise the entries' own expressions run (and
        report errors as usual).  The names of the ``struct`` readers used are added to ``extra``.
        """
        items: list[str] = []
        i, n = 0, len(exprs)
        while i < n:
            e = exprs[i]
            j = i + 1
            if e.tab is not None:
                base, off = e.tab
                while j < n and exprs[j].tab is not None and exprs[j].tab == (base, off + (j - i)):
                    j += 1
            run = exprs[i:j]
            fused = self._run_src(run, e.tab, extra) if len(run) >= 2 else None
            if fused is None:
                items.extend(x.src for x in run)
            elif len(run) == n:
                return fused
            else:
                items.append("*" + fused)
            i = j
        return "(" + "".join(x + ", " for x in items) + ")"

    def _run_src(self, run: list[Expr], tab: tuple[str, float], extra: set[str]) -> str | None:
        """Tuple source reading the TABLE entries of ``run`` (consecutive indices) at once, or None."""
        base, off = tab
        k = len(run)
        o = int(off)
        tn = self.table_size
        name = f"_U{k}"
        if name not in self._env:
            self._env[name] = struct.Struct(f"={k}f").unpack_from  # TABLE is float32 (native order)
        generic = "(" + "".join(x.src + ", " for x in run) + ")"
        if base == "":
            if not (0 <= o and o + k <= tn):
                return None
            extra.add(name)
            return f"{name}(_TM, {4 * o})"
        lo, hi = -o, tn - k - o  # entries int(b + o + m), m < k, are in range for integral b in [lo, hi]
        if hi < lo:
            return None
        extra.add(name)
        at = "_j * 4" if o == 0 else f"(_j * 4 + {4 * o})"
        return (f"({name}(_TM, {at}) if {float(lo)!r} <= (_b := {base}) <= {float(hi)!r} "
                f"and (_j := int(_b)) == _b else {generic})")

    # -- building closures from IR ------------------------------------------------------------------
    def _build(self, unit: Unit) -> list[Callable]:
        code: list[Callable] = []
        for pc, ins in enumerate(unit.code):
            try:
                code.append(self._build_op(ins, pc))
            except BasicError:
                raise
            except Exception:  # SyntaxError / RecursionError / MemoryError from Python's compiler
                raise BasicError(self._program.filename if unit is not None else "<program>", ins.line,
                                 ins.col, "expression too complex") from None
        return code

    def _build_op(self, ins: Instr, pc: int) -> Callable:  # noqa: C901 - one branch per op
        op, a = ins.op, ins.args
        nxt = pc + 1
        C = self
        G = self._G

        if op == "let":
            (scope, slot), e = a
            f = self._lam([e])
            fn = self._inline_op("o_let" if scope == "G" else "o_letl", f"{scope}[{slot}] = {e.src}", f"return {nxt}")
            if fn is not None:
                return fn
            if scope == "G":
                def o_let(t, f=f, G=G, s=slot, nxt=nxt):
                    G[s] = f(t, t.L)
                    return nxt
                return o_let

            def o_letl(t, f=f, s=slot, nxt=nxt):
                L = t.L
                L[s] = f(t, L)
                return nxt
            return o_letl

        if op == "jf":
            f = self._lam([a[0]])
            target = a[1]
            fn = self._inline_op("o_jf", f"return {nxt} if {a[0].src} else {target}")
            if fn is not None:
                return fn

            def o_jf(t, f=f, target=target, nxt=nxt):
                return nxt if f(t, t.L) else target
            return o_jf

        if op == "jmp":
            target = a[0]
            return lambda t, target=target: target

        if op == "for_init":
            (scope, slot), ea, eb, ec, ls, ss, exit_ = a
            f = self._lam([ea, eb, ec], tuple_=True)
            is_g = scope == "G"

            def o_for(t, f=f, G=G, is_g=is_g, slot=slot, ls=ls, ss=ss, exit_=exit_, nxt=nxt):
                L = t.L
                v, lim, st = f(t, L)
                if is_g:
                    G[slot] = v
                else:
                    L[slot] = v
                L[ls] = lim
                L[ss] = st
                if (v > lim) if st >= 0 else (v < lim):
                    return exit_
                return nxt
            return o_for

        if op == "for_next":
            (scope, slot), ls, ss, body = a
            if scope == "G":
                def o_next(t, G=G, slot=slot, ls=ls, ss=ss, body=body, nxt=nxt):
                    L = t.L
                    st = L[ss]
                    v = G[slot] + st
                    G[slot] = v
                    if (v <= L[ls]) if st >= 0 else (v >= L[ls]):
                        return body
                    return nxt
                return o_next

            def o_nextl(t, slot=slot, ls=ls, ss=ss, body=body, nxt=nxt):
                L = t.L
                st = L[ss]
                v = L[slot] + st
                L[slot] = v
                if (v <= L[ls]) if st >= 0 else (v >= L[ls]):
                    return body
                return nxt
            return o_nextl

        if op == "move":
            name, es, ax = a
            kind = _MOVE_KIND[name]
            f = self._lam(es, tuple_=True)  # (also for the PT ops below: reports "too complex" as always)
            fa = self._lam([ax]) if ax is not None else None

            if (fa is None and kind <= _PTREL and len(es) >= 2 and es[0].const is not None
                    and math.isfinite(es[0].const) and round(es[0].const) >= 1):
                queues = self._queues
                cap = self.buffer_capacity
                fp = self._lam(es[1:], tuple_=True)
                n_c = es[0].const
                ni_c = round(n_c)

                def o_ptmove_n(t, fp=fp, kind=kind, nxt=nxt, queues=queues, cap=cap, n=n_c, ni=ni_c, fsum=sum,
                               MAXP=MAX_POS):
                    # o_ptmove with a constant tick count (>= 1)
                    pv = fp(t, t.L)
                    group = t.group
                    k = len(pv)
                    sp = fsum(pv)  # NaN check (NaN propagates through the sum)
                    if k > len(group) or sp != sp or min(pv) < -MAXP or max(pv) > MAXP:
                        return C._op_move(t, kind, (n,) + pv, None, nxt)  # reports the error
                    if C._latched:
                        return nxt
                    q = queues.get(group[0])
                    if q is None or q.active is None or t.online:
                        return C._op_move(t, kind, (n,) + pv, None, nxt)
                    spec = (kind, group if k == len(group) else group[:k], pv, ni)
                    if len(q.pending) >= cap:  # full buffer: block until a slot frees
                        t.state = _BUF
                        t.stash = spec
                        t.queue = q
                        t.pc = nxt
                        return _STOP
                    q.pending.append(spec)
                    return nxt
                return o_ptmove_n

            if fa is None and kind <= _PTREL and len(es) >= 2:
                queues = self._queues
                cap = self.buffer_capacity
                fs = self._lam(es, split=True)

                def o_ptmove(t, fs=fs, kind=kind, nxt=nxt, queues=queues, cap=cap, fsum=sum, MAXP=MAX_POS):
                    # hot path of streamed MOVE_PT / MOVE_PTABS on the task's group (same checks as _op_move)
                    n, pv = fs(t, t.L)
                    group = t.group
                    k = len(pv)
                    ni = round(n)
                    sp = fsum(pv)  # NaN check (NaN propagates through the sum)
                    if ni < 1 or k > len(group) or sp != sp or min(pv) < -MAXP or max(pv) > MAXP:
                        return C._op_move(t, kind, (n,) + pv, None, nxt)  # reports the error
                    if C._latched:
                        return nxt
                    q = queues.get(group[0])
                    if q is None or q.active is None or t.online:
                        return C._op_move(t, kind, (n,) + pv, None, nxt)
                    spec = (kind, group if k == len(group) else group[:k], pv, ni)
                    if len(q.pending) >= cap:  # full buffer: block until a slot frees
                        t.state = _BUF
                        t.stash = spec
                        t.queue = q
                        t.pc = nxt
                        return _STOP
                    q.pending.append(spec)
                    return nxt
                return o_ptmove

            def o_move(t, f=f, fa=fa, kind=kind, nxt=nxt):
                vals = f(t, t.L)
                axis = None if fa is None else fa(t, t.L)
                return C._op_move(t, kind, vals, axis, nxt)
            return o_move

        if op == "let_par":
            pid, ax, es = a
            f = self._lam(es, tuple_=True)
            fa = self._lam([ax]) if ax is not None else None

            def o_par(t, f=f, fa=fa, pid=pid, nxt=nxt):
                vals = f(t, t.L)
                if fa is not None:
                    C._set_par(pid, C._axis(fa(t, t.L)), vals[0])
                elif len(vals) == 1:
                    C._set_par(pid, t.base, vals[0])
                else:
                    g = t.group
                    if len(vals) > len(g):
                        raise BasicRuntimeError(f"{len(vals)} values for a group of {len(g)} axes")
                    for i, v in enumerate(vals):
                        C._set_par(pid, g[i], v)
                return nxt
            return o_par

        if op == "let_arr":
            (scope, slot), ei, ev = a
            f = self._lam([ei, ev], tuple_=True)
            is_g = scope == "G"

            def o_arr(t, f=f, G=G, is_g=is_g, slot=slot, nxt=nxt):
                i, v = f(t, t.L)
                arr = G[slot] if is_g else t.L[slot]
                j = int(i)
                if not 0 <= j < len(arr):
                    raise BasicRuntimeError(f"array index {j} out of range 0..{len(arr) - 1}")
                arr[j] = v
                return nxt
            return o_arr

        if op == "let_table":
            f = self._lam(list(a), tuple_=True)
            table, n = self.table, self.table_size

            def o_tab(t, f=f, nxt=nxt):
                i, v = f(t, t.L)
                j = int(i)
                if not 0 <= j < n:
                    raise BasicRuntimeError(f"TABLE index {j} out of range 0..{n - 1}")
                with np.errstate(over="ignore", invalid="ignore"):
                    table[j] = v
                return nxt
            return o_tab

        if op == "fill_table":
            e0, es = a
            f = self._lam([e0] + list(es), tuple_=True)
            table, n = self.table, self.table_size

            def o_fill(t, f=f, nxt=nxt):
                vals = f(t, t.L)
                j = int(vals[0])
                k = len(vals) - 1
                if not (0 <= j and j + k <= n):
                    raise BasicRuntimeError(f"TABLE({j}, ...) writes {k} values beyond 0..{n - 1}")
                with np.errstate(over="ignore", invalid="ignore"):
                    table[j:j + k] = vals[1:]
                return nxt
            return o_fill

        if op in ("let_mreg", "let_mlong", "let_op"):
            f = self._lam(list(a), tuple_=True)
            setter = {"let_mreg": self._set_mreg, "let_mlong": self._set_mlong, "let_op": self._set_op}[op]

            def o_set(t, f=f, setter=setter, nxt=nxt):
                i, v = f(t, t.L)
                setter(i, v)
                return nxt
            return o_set

        if op == "base":
            f = self._lam(a[0], tuple_=True)

            def o_base(t, f=f, nxt=nxt):
                axes = tuple(C._axis(v) for v in f(t, t.L))
                if len(set(axes)) != len(axes):
                    raise BasicRuntimeError("BASE lists an axis twice")
                t.group = axes
                t.base = axes[0]
                return nxt
            return o_base

        if op == "delay":
            f = self._lam([a[0]])

            def o_delay(t, f=f, nxt=nxt):
                ms = f(t, t.L)
                if ms < 0:
                    raise BasicRuntimeError("DELAY time must be >= 0")
                n = max(1, int(round(ms * 1e-3 / C.servo_period)))
                t.state = _DELAY
                t.wake = C.tick + n
                t.pc = nxt
                return _STOP
            return o_delay

        if op == "print":
            items = a[0]
            exprs = [it[1] for it in items if it[0] == "e"]
            f = self._lam(exprs, tuple_=True) if exprs else None
            plan = [(k, v if k != "sep" else ("\t" if v == "," else "")) for k, v in items]

            def o_print(t, f=f, plan=plan, nxt=nxt):
                vals = f(t, t.L) if f is not None else ()
                out = []
                i = 0
                for k, v in plan:
                    if k == "e":
                        out.append(format_number(vals[i]))
                        i += 1
                    else:
                        out.append(v)
                C._emit("".join(out), t)
                return nxt
            return o_print

        if op == "print_star":
            pid = a[0]

            def o_star(t, pid=pid, nxt=nxt):
                C._emit(" ".join(format_number(C.param(N.PARAM_BY_ID[pid].name, i)) for i in range(C.axes)), t)
                return nxt
            return o_star

        if op == "wait_idle":
            def o_widle(t, nxt=nxt):
                t.pc = nxt
                if C._group_idle(t.group):
                    return nxt
                if t.online:
                    raise BasicRuntimeError("WAIT is not allowed online")
                t.state = _IDLE
                return _STOP
            return o_widle

        if op == "wait_loaded":
            def o_wload(t, nxt=nxt):
                t.pc = nxt
                if C._group_loaded(t.group):
                    return nxt
                t.state = _LOADED
                return _STOP
            return o_wload

        if op == "wait_until":
            e = a[0]
            f = self._lam([e])

            io_only = e.dep == 0 and not any(k in e.src for k in _NON_IO)

            def o_wuntil(t, f=f, dep=e.dep, io_only=io_only, nxt=nxt):
                t.pc = nxt
                if f(t, t.L):
                    return nxt
                t.state = _UNTIL
                t.cond = f
                t.cond_dep = dep
                t.cond_io = io_only
                t.wake = -1
                t.kf_io = C._io_version
                return _STOP
            return o_wuntil

        if op == "call":
            name, es = a
            f = self._lam(es, tuple_=True)

            def o_call(t, f=f, name=name, nxt=nxt):
                args = f(t, t.L)
                code, unit = C._units[name]
                if len(t.stack) >= 1000:
                    raise BasicRuntimeError("SUB calls nested too deeply (limit 1000)")
                t.stack.append((t.code, nxt, t.L, t.unit))
                t.code, t.unit, t.L, t.pc = code, unit, C._new_frame(unit, list(args)), 0
                return _RELOAD
            return o_call

        if op == "gosub":
            def o_gosub(t, nxt=nxt, ins=ins):
                if len(t.stack) >= 1000:
                    raise BasicRuntimeError("GOSUB nested too deeply (limit 1000)")
                t.stack.append((t.code, nxt, t.L, t.unit))
                return ins.args[0]
            return o_gosub

        if op == "ret":
            def o_ret(t):
                if not t.stack:
                    if t.unit.name == "":
                        raise BasicRuntimeError("RETURN without GOSUB")
                    C._end_task(t)
                    return _STOP
                t.code, t.pc, t.L, t.unit = t.stack.pop()
                return _RELOAD
            return o_ret

        if op == "end":
            def o_end(t):
                C._end_task(t)
                return _STOP
            return o_end

        if op == "halt":
            def o_halt(t):
                C._halted = True
                C.stop()
                t.state = _DEAD
                raise _Halt()
            return o_halt

        if op == "runtask":
            en, name, es = a
            f = self._lam([en] + list(es), tuple_=True)

            def o_run(t, f=f, name=name, nxt=nxt):
                vals = f(t, t.L)
                n = int(vals[0])
                if not 0 <= n < C.max_tasks:
                    raise BasicRuntimeError(f"task number {n} out of range 0..{C.max_tasks - 1}")
                if n in C._tasks:
                    raise BasicRuntimeError(f"task {n} is already running")
                code, unit = C._units[name]
                C._new_task(n, code, unit, list(vals[1:]))
                return nxt
            return o_run

        if op == "stoptask":
            f = self._lam([a[0]]) if a[0] is not None else None

            def o_stop(t, f=f, nxt=nxt):
                n = t.id if f is None else int(f(t, t.L))
                victim = C._tasks.get(n)
                if victim is not None:
                    C._end_task(victim)
                if victim is t:
                    return _STOP
                return nxt
            return o_stop

        if op == "rapidstop":
            f = self._lam([a[0]]) if a[0] is not None else None

            def o_rs(t, f=f, nxt=nxt):
                mode = 0 if f is None else int(f(t, t.L))
                C._rapidstop(mode)
                return nxt
            return o_rs

        if op == "cancel":
            em, ea = a
            fm = self._lam([em]) if em is not None else None
            fa = self._lam([ea]) if ea is not None else None

            def o_cancel(t, fm=fm, fa=fa, nxt=nxt):
                mode = 0 if fm is None else int(fm(t, t.L))
                ax = t.base if fa is None else C._axis(fa(t, t.L))
                C._cancel_axis(ax, mode)
                return nxt
            return o_cancel

        if op == "datum":
            em, ea = a
            fm = self._lam([em])
            fa = self._lam([ea]) if ea is not None else None

            def o_datum(t, fm=fm, fa=fa, nxt=nxt):
                mode = int(fm(t, t.L))
                ax = t.base if fa is None else C._axis(fa(t, t.L))
                if mode == 0:
                    C._latched = False
                elif 1 <= mode <= 9:
                    C._set_par(_DPOS, ax, 0.0)
                else:
                    raise BasicRuntimeError(f"DATUM mode {mode} is not supported")
                return nxt
            return o_datum

        if op == "nop":
            return lambda t, nxt=nxt: nxt

        raise BasicError(self._program.filename, ins.line, ins.col, f"internal: unknown op {op}")  # pragma: no cover

    # -- helpers used by ops ---------------------------------------------------------------------
    def _axis(self, v: float) -> int:
        a = int(v)
        if not 0 <= a < self.axes:
            raise BasicRuntimeError(f"axis {a} out of range 0..{self.axes - 1}")
        return a

    def _emit(self, text: str, t: _Task) -> None:
        if t.online:
            self._online_out.append(text)
        else:
            self.console.append(text)
            self.console_ticks.append(self.tick)

    def _set_par(self, pid: int, ax: int, v: float) -> None:
        if not 0 <= ax < self.axes:
            raise BasicRuntimeError(f"axis {ax} out of range 0..{self.axes - 1}")
        v = float(v)
        if pid == _DPOS or pid == _MPOS:
            if not -MAX_POS <= v <= MAX_POS:
                raise BasicRuntimeError(f"position {format_number(v)} out of range +-{MAX_POS:g}")
            if self._owner[ax] is not None:
                raise BasicRuntimeError(f"cannot set {N.PARAM_BY_ID[pid].name} of axis {ax} while it moves")
            self._pos[ax] = v
            self._set_log.append((self.tick, ax, v))
            self._version += 1
        elif pid == _IDLEP:
            raise BasicRuntimeError("IDLE is read-only")
        else:
            self._par[pid][ax] = v

    def _set_mreg(self, i: float, v: float) -> None:
        j = int(i)
        if not 0 <= j < self.n_modbus:
            raise BasicRuntimeError(f"MODBUS_REG index {j} out of range 0..{self.n_modbus - 1}")
        self.modbus_regs[j] = int(round(v)) & 0xFFFF

    def _set_mlong(self, i: float, v: float) -> None:
        j = int(i)
        if not 0 <= j < self.n_modbus - 1:
            raise BasicRuntimeError(f"MODBUS_LONG index {j} out of range 0..{self.n_modbus - 2}")
        iv = int(round(v)) & 0xFFFFFFFF
        self.modbus_regs[j] = iv & 0xFFFF
        self.modbus_regs[j + 1] = iv >> 16

    def _set_op(self, i: float, v: float) -> None:
        j = int(i)
        if not 0 <= j < self.n_outputs:
            raise BasicRuntimeError(f"OP({j}) out of range 0..{self.n_outputs - 1}")
        self.outputs[j] = 1 if v else 0
        self._io_version += 1

    # -- motion ----------------------------------------------------------------------------------
    def _op_move(self, t: _Task, kind: int, vals: tuple, axis: float | None, nxt: int) -> int:
        if axis is not None:
            group = (self._axis(axis),)
        else:
            group = t.group
        if kind <= _PTREL:
            n = vals[0]
            ni = round(n)
            if ni < 1:
                raise BasicRuntimeError(f"MOVE_PT tick count must be >= 1, got {format_number(n)}")
            vals = vals[1:]
            k = len(vals)
            if k > len(group):
                raise BasicRuntimeError(f"{k} values for a group of {len(group)} axes")
            for v in vals:
                if not -MAX_POS <= v <= MAX_POS:
                    raise BasicRuntimeError(f"position {format_number(v)} out of range +-{MAX_POS:g}")
            spec = (kind, group if k == len(group) else group[:k], vals, ni)
        elif kind == _MDELAY:
            ni = int(round(vals[0] * 1e-3 / self.servo_period))
            if vals[0] < 0:
                raise BasicRuntimeError("MOVE_DELAY time must be >= 0")
            if ni == 0:
                return nxt
            spec = (kind, group[:1], (), ni)
        else:
            k = len(vals)
            if k > len(group):
                raise BasicRuntimeError(f"{k} values for a group of {len(group)} axes")
            for v in vals:
                if not -MAX_POS <= v <= MAX_POS:
                    raise BasicRuntimeError(f"position {format_number(v)} out of range +-{MAX_POS:g}")
            b = group[0]
            sp = self._par[_SPEED][b]
            if not sp > 0:
                raise BasicRuntimeError(f"SPEED of axis {b} must be > 0 for MOVE")
            spec = (kind, group if k == len(group) else group[:k], vals,
                    (sp, self._par[_ACCEL][b], self._par[_DECEL][b]))
        if self._latched:
            return nxt
        q = self._queues.get(spec[1][0])
        if q is None:
            q = self._queues[spec[1][0]] = _Queue(spec[1][0])
        if len(q.pending) >= self.buffer_capacity:
            if t.online:
                raise BasicRuntimeError("motion buffer full")
            t.state = _BUF
            t.stash = spec
            t.queue = q
            t.pc = nxt
            return _STOP
        self._enqueue(q, spec)
        return nxt

    def _enqueue(self, q: _Queue, spec: tuple) -> None:
        q.pending.append(spec)
        if q.active is None:
            self._start_next(q, self.tick)

    def _axes_free(self, axes: tuple[int, ...], q: _Queue) -> bool:
        own = self._owner
        for a in axes:
            o = own[a]
            if o is not None and o is not q:
                return False
        return True

    def _start_next(self, q: _Queue, s: int) -> None:
        """Activate pending moves of ``q`` starting at boundary ``s`` (zero-length ones complete at once)."""
        while q.active is None and q.pending:
            spec = q.pending[0]
            if not self._axes_free(spec[1], q):
                if q not in self._blocked_qs:
                    self._blocked_qs.append(q)
                return
            q.pending.popleft()
            if q in self._blocked_qs:
                self._blocked_qs.remove(q)
            self._activate(q, spec, s)

    def _activate(self, q: _Queue, spec: tuple, s: int) -> None:
        kind, axes, vals, extra = spec
        pos = self._pos
        p0 = [pos[a] for a in axes]
        if kind == _PTABS or kind == _PTREL:
            n = extra
            if kind == _PTABS:
                p1 = vals
            else:
                p1 = [p + float(d) for p, d in zip(p0, vals)]
            log = self._pt_log.get(axes)
            if log is None:
                log = self._pt_log[axes] = [[], [], [], [], array("d")]
            idx = len(log[0])
            log[0].append(s)
            log[1].append(n)
            log[2].append(n)
            log[3].append((idx, p0))  # not chained: the segment starts from p0, not the previous target
            log[4].extend(p1)
            seg = [kind, s, s + n, axes, p0, p1, n, (log, idx), None]
        elif kind == _MDELAY:
            seg = [kind, s, s + extra, axes, p0, p0, extra, None, None]
        else:
            if kind == _LINABS:
                p1 = [float(v) for v in vals]
            else:
                p1 = [p + float(d) for p, d in zip(p0, vals)]
            dist = math.sqrt(sum((b - a) * (b - a) for a, b in zip(p0, p1)))
            if dist == 0.0:
                return  # nothing to do; the next move starts at once
            prof = _trapezoid(dist, *extra, self.servo_period)
            n = prof[-1]
            rec = [s, n, n, axes, p0, p1, prof]
            self._trap_log.append(rec)
            seg = [kind, s, s + n, axes, p0, p1, n, rec, prof]
        own = self._owner
        for a in axes:
            own[a] = q
        q.active = seg
        self._busy.append(q)

    def _finish(self, q: _Queue) -> None:
        seg = q.active
        pos, own = self._pos, self._owner
        for a, v in zip(seg[3], seg[5]):
            pos[a] = v
            own[a] = None
        q.active = None
        self._busy.remove(q)

    def _motion_to(self, k: int) -> None:
        """Run the motion engine up to boundary ``k`` (process every segment end <= k in time order)."""
        busy = self._busy
        while busy:
            if len(busy) == 1:
                q = busy[0]
                e = q.active[2]
                if e > k:
                    break
            else:
                q = min(busy, key=lambda b: b.active[2])
                e = q.active[2]
                if e > k:
                    break
            pend = q.pending
            if pend:
                seg = q.active
                spec = pend[0]
                if seg[0] <= _PTREL and spec[0] <= _PTREL and (spec[1] is seg[3] or spec[1] == seg[3]):
                    # PT segment followed by a PT segment on the same axes: chain without releasing them
                    pend.popleft()
                    axes = seg[3]
                    p0 = seg[5]
                    p1 = spec[2] if spec[0] == _PTABS else [a + float(d) for a, d in zip(p0, spec[2])]
                    n = spec[3]
                    log = seg[7][0]
                    idx = len(log[0])
                    log[0].append(e)
                    log[1].append(n)
                    log[2].append(n)
                    log[4].extend(p1)
                    q.active = [spec[0], e, e + n, axes, p0, p1, n, (log, idx), None]
                    continue
            self._finish(q)
            self._start_next(q, e)
            if self._blocked_qs:
                for bq in list(self._blocked_qs):
                    self._start_next(bq, e)

    def _seg_pos(self, seg: list, j: int) -> list[float]:
        """Positions of the axes of active segment ``seg`` after ``j`` ticks (0 <= j <= n)."""
        kind = seg[0]
        p0, p1, n = seg[4], seg[5], seg[6]
        if kind == _MDELAY:
            return list(p0)
        if kind <= _PTREL:
            f = j / n
            g = 1 - f
            return [a * g + b * f for a, b in zip(p0, p1)]
        f = float(_trap_frac(seg[8], np.array([j], dtype=np.int64))[0])
        g = 1 - f
        return [a * g + b * f for a, b in zip(p0, p1)]

    def _cur_pos(self, a: int) -> float:
        q = self._owner[a]
        if q is None:
            return self._pos[a]
        seg = q.active
        j = self.tick - seg[1]
        if j <= 0:
            return seg[4][seg[3].index(a)]
        return self._seg_pos(seg, j)[seg[3].index(a)]

    def _cut(self, q: _Queue) -> None:
        """Stop the active segment of ``q`` now, holding the current position."""
        seg = q.active
        if seg is None:
            return
        j = max(0, min(self.tick - seg[1], seg[6]))
        p = self._seg_pos(seg, j) if j > 0 else list(seg[4])
        seg[5] = p  # finish at the cut position
        ref = seg[7]
        if seg[0] <= _PTREL:
            log, idx = ref
            log[2][idx] = j
        elif seg[0] != _MDELAY:
            ref[2] = j
        self._finish(q)
        self._version += 1

    def _clear_pending(self, q: _Queue) -> None:
        q.pending.clear()
        if q in self._blocked_qs:
            self._blocked_qs.remove(q)

    def _cancel_queue(self, q: _Queue, mode: int) -> None:
        if mode in (1, 2, 3):
            self._clear_pending(q)
        if mode in (0, 2, 3):
            self._cut(q)
            if mode == 0:
                self._start_next(q, self.tick)
        self._version += 1

    def _rapidstop(self, mode: int) -> None:
        if mode not in (0, 1, 2, 3):
            raise BasicRuntimeError(f"RAPIDSTOP mode {mode} must be 0..3")
        if self.estop_tick is None:
            self.estop_tick = self.tick
        for q in list(self._queues.values()):
            self._cancel_queue(q, mode)
        if mode in (2, 3) and self.rapidstop_latch:
            self._latched = True
            for t in self._tasks.values():
                if t.state == _BUF:
                    t.stash = None

    def _cancel_axis(self, ax: int, mode: int) -> None:
        if mode not in (0, 1, 2, 3):
            raise BasicRuntimeError(f"CANCEL mode {mode} must be 0..3")
        qs = []
        if self._owner[ax] is not None:
            qs.append(self._owner[ax])
        q = self._queues.get(ax)
        if q is not None and q not in qs:
            qs.append(q)
        for q in qs:
            self._cancel_queue(q, mode)

    def _axis_idle(self, a: int) -> bool:
        if self._owner[a] is not None:
            return False
        for q in self._queues.values():
            for spec in q.pending:
                if a in spec[1]:
                    return False
        return True

    def _group_idle(self, group: tuple[int, ...]) -> bool:
        own = self._owner
        for a in group:
            if own[a] is not None:
                return False
        for q in self._queues.values():
            for spec in q.pending:
                axes = spec[1]
                for a in group:
                    if a in axes:
                        return False
        return True

    def _group_loaded(self, group: tuple[int, ...]) -> bool:
        q = self._queues.get(group[0])
        return q is None or not q.pending

    def _motion_busy(self) -> bool:
        if self._busy:
            return True
        return any(q.pending for q in self._queues.values())

    # -- scheduler -------------------------------------------------------------------------------
    def _err_at(self, t: _Task, pc: int, exc: BaseException) -> BasicError:
        unit = t.unit
        ins = unit.code[pc] if 0 <= pc < len(unit.code) else None
        line, col = (ins.line, ins.col) if ins is not None else (1, 1)
        if isinstance(exc, BasicRuntimeError):
            msg = str(exc)
        elif isinstance(exc, ZeroDivisionError):
            msg = "division by zero"
        elif isinstance(exc, OverflowError):
            msg = "numeric overflow"
        elif isinstance(exc, ValueError):
            msg = f"invalid value ({exc})"
        else:
            msg = f"run-time error ({type(exc).__name__}: {exc})"
        fname = "<online>" if t.online else self._program.filename
        return BasicError(fname, max(line, 1), max(col, 1), msg)

    def _exec(self, t: _Task, budget: int, online: bool = False) -> None:
        """Run task ``t`` until it blocks, ends or used ``budget`` statements."""
        self._execs += 1
        pc = t.pc
        try:
            while budget > 0:
                code = t.code
                pc = t.pc
                while budget > 0:
                    budget -= 1
                    npc = code[pc](t)
                    if npc < 0:
                        break
                    pc = npc
                else:
                    t.pc = pc
                    return
                if npc == _STOP:
                    return
                # _RELOAD: t.code / t.pc changed
        except (_Halt, BasicError):
            raise
        except Exception as exc:  # run-time error in the program: located, task stopped
            err = self._err_at(t, pc, exc)
            if not online:
                self._end_task(t)
            t.state = _DEAD
            raise err from None

    def _wake_ready(self, t: _Task) -> bool:
        """Re-check a blocked task's condition; make it READY (pushing a stashed move) if satisfied."""
        st = t.state
        if st == _DELAY:
            if self.tick < t.wake:
                return False
        elif st == _BUF:
            q = t.queue
            if t.stash is not None:
                if len(q.pending) >= self.buffer_capacity:
                    return False
                if not self._latched:
                    self._enqueue(q, t.stash)
            t.stash = None
        elif st == _IDLE:
            if not self._group_idle(t.group):
                return False
        elif st == _UNTIL:
            try:
                ok = t.cond(t, t.L)
            except Exception as exc:
                err = self._err_at(t, t.pc - 1, exc)
                self._end_task(t)
                raise err from None
            if not ok:
                t.wake = self._execs  # known false until another statement runs
                t.kf_io = self._io_version  # (I/O-only conditions: until an input or output changes)
                return False
            t.cond = None
        elif st == _LOADED:
            if not self._group_loaded(t.group):
                return False
        t.state = _READY
        return True

    def _run_tasks(self, blocked_only: bool = False) -> None:
        self._run_list(self._order, blocked_only)

    def _run_list(self, tasks: list[_Task], blocked_only: bool = False) -> None:
        """One scheduler pass over ``tasks`` (in order) at the current boundary."""
        budget = self.statements_per_tick
        cap = self.buffer_capacity
        for t in tasks:
            st = t.state
            if st != _READY:
                if st == _BUF:  # hot path of streamed moves
                    stash = t.stash
                    if stash is not None:
                        q = t.queue
                        if len(q.pending) >= cap:
                            continue
                        if not self._latched:
                            q.pending.append(stash)
                            if q.active is None:
                                self._start_next(q, self.tick)
                        t.stash = None
                    t.state = _READY
                elif st == _DEAD or (st == _UNTIL and t.cond_io and t.kf_io == self._io_version):
                    continue
                elif not self._wake_ready(t):
                    continue
            elif blocked_only:
                continue
            self._exec(t, budget)

    def _apply_inputs(self) -> None:
        ev = self._in_events
        i = self._in_idx
        while i < len(ev) and ev[i][0] <= self.tick:
            _, n, st = ev[i]
            self.inputs[n] = st
            i += 1
        if i != self._in_idx:
            self._in_idx = i
            self._io_version += 1

    def _next_event(self, run_mode: bool) -> int | None:
        """Earliest boundary after the current one at which something can happen (None: nothing will)."""
        tick = self.tick
        ev: int | None = None
        if self._in_idx < len(self._in_events):
            ev = self._in_events[self._in_idx][0]
        need_motion = run_mode
        cap = self.buffer_capacity
        for t in self._order:
            st = t.state
            if st == _READY:
                return tick + 1
            if st == _DELAY:
                if ev is None or t.wake < ev:
                    ev = t.wake
            elif st == _BUF:
                if t.stash is None or len(t.queue.pending) < cap:
                    return tick + 1
                need_motion = True
            elif st == _IDLE:
                if self._group_idle(t.group):
                    return tick + 1
                need_motion = True
            elif st == _LOADED:
                if self._group_loaded(t.group):
                    return tick + 1
                need_motion = True
            elif st == _UNTIL:
                if t.cond_dep >= 2:
                    return tick + 1
                if t.cond_dep == 0 and (t.wake == self._execs or (t.cond_io and t.kf_io == self._io_version)):
                    continue  # known false: nothing it depends on changed since it was evaluated
                try:
                    ok = t.cond(t, t.L)
                except Exception:
                    return tick + 1  # reported when the task re-checks
                if ok:
                    return tick + 1
                if t.cond_dep == 1:
                    need_motion = True
        busy = self._busy
        if need_motion and busy:
            e = busy[0].active[2]
            for q in busy:
                if q.active[2] < e:
                    e = q.active[2]
            if ev is None or e < ev:
                ev = e
        if ev is not None and ev <= tick:
            ev = tick + 1
        return ev

    def _stream(self, end: int) -> bool:
        """Fast-forward streamed PT segments; True if it advanced at least one boundary.

        Called where :meth:`_advance_to` would ask :meth:`_next_event`, i.e. right after the tasks ran at
        the current boundary.  It applies while exactly one queue is busy, one task waits for that motion
        (blocked on the queue's full buffer with a stashed move, or in ``WAIT IDLE`` / ``WAIT LOADED``)
        and every other task is either in a ``WAIT UNTIL`` on digital I/O only that is known false
        (nothing changed the I/O since it was evaluated) or in a ``DELAY`` that expires later.  In that
        state the next event is the end of the active segment (unless a scripted input or a DELAY comes
        first, or ``end``): at that boundary the motion engine chains the next pending PT segment, and the
        scheduler skips the other tasks and wakes the waiting one if it can (a blocked move takes the freed
        slot), which then runs until it blocks again.  This loop does exactly that, boundary by boundary,
        and stops (leaving the rest to the generic loop) as soon as the state no longer qualifies: the
        waiting task did anything but wait again, the I/O or the set of tasks changed (the tasks after the
        waiting one then get their pass first, as in the generic scheduler), the next segment is not a
        chainable PT segment, or its end is not before the next scripted input / DELAY expiry or lies
        beyond ``end``.
        """
        q = self._busy[0]
        seg = q.active
        if seg[0] > _PTREL or seg[2] <= self.tick:
            return False
        order = self._order
        iov = self._io_version
        cap = self.buffer_capacity
        pend = q.pending
        t0 = None
        i0 = 0
        lim = end
        for i, t in enumerate(order):
            st = t.state
            if st == _BUF or st == _IDLE or st == _LOADED:
                if t0 is not None:
                    return False
                t0 = t
                i0 = i
            elif st == _UNTIL:
                if not (t.cond_io and t.kf_io == iov):
                    return False
            elif st == _DELAY:
                if t.wake <= lim:
                    lim = t.wake - 1
            elif st != _DEAD:
                return False
        if t0 is None or self._recheck:
            return False
        if t0.state == _BUF and (t0.queue is not q or t0.stash is None or len(pend) < cap):
            return False
        if self._in_idx < len(self._in_events):
            k = self._in_events[self._in_idx][0]
            if k <= lim:
                lim = k - 1
        axes = seg[3]
        log = seg[7][0]
        starts = log[0]
        a_s, a_n, a_l, x_p = starts.append, log[1].append, log[2].append, log[4].extend
        after = order[i0 + 1:]
        busy = self._busy
        budget = self.statements_per_tick
        wake = self._wake_ready
        popleft, push = pend.popleft, pend.append
        advanced = False
        while True:
            e = seg[2]
            if e > lim or not pend:
                break
            spec = pend[0]
            kind = spec[0]
            if kind > _PTREL or not (spec[1] is axes or spec[1] == axes):
                break
            # motion engine at boundary e (as _motion_to): chain the next PT segment on the same axes
            popleft()
            p0 = seg[5]
            p1 = spec[2] if kind == _PTABS else [a + float(d) for a, d in zip(p0, spec[2])]
            n = spec[3]
            idx = len(starts)
            a_s(e)
            a_n(n)
            a_l(n)
            x_p(p1)
            seg = [kind, e, e + n, axes, p0, p1, n, (log, idx), None]
            q.active = seg
            self.tick = e
            # the tasks at boundary e (as _run_tasks): the others are skipped; the waiting task wakes if
            # it can (a blocked move takes the freed slot) and runs until it blocks again
            self._ran_tick = e
            advanced = True
            t = t0
            if t.state == _BUF:
                push(t.stash)
                t.stash = None
                t.state = _READY
            elif not wake(t):
                continue  # still waiting (nothing changed)
            # run the task (as _exec)
            self._execs += 1
            left = budget
            pc = t.pc
            try:
                while left > 0:
                    code = t.code
                    pc = t.pc
                    while left > 0:
                        left -= 1
                        npc = code[pc](t)
                        if npc < 0:
                            break
                        pc = npc
                    else:
                        t.pc = pc
                        break
                    if npc == _STOP:
                        break
                    # _RELOAD: t.code / t.pc changed
            except (_Halt, BasicError):
                raise
            except Exception as exc:  # run-time error in the program: located, task stopped
                err = self._err_at(t, pc, exc)
                self._end_task(t)
                t.state = _DEAD
                raise err from None
            if self._io_version != iov or self._order is not order:
                if after:
                    self._run_list(after)
                break
            st = t.state
            if st == _BUF:
                if t.stash is None or t.queue is not q or len(pend) < cap:
                    break
            elif st != _IDLE and st != _LOADED:
                break
            if q.active is not seg or len(busy) != 1 or self._latched:
                break
        return advanced

    def _guarded(self, end: int, run_mode: bool, stop_when_waiting: bool) -> str:
        """:meth:`_advance_to` with any unexpected exception reported as a BasicError."""
        try:
            return self._advance_to(end, run_mode, stop_when_waiting)
        except BasicError:
            raise
        except Exception as exc:  # pragma: no cover - defensive: never leak a traceback to callers
            self._kill_all_tasks()
            raise BasicError(self._program.filename, 1, 1,
                             f"simulator error at tick {self.tick}: {type(exc).__name__}: {exc}") from exc

    def _advance_to(self, end: int, run_mode: bool, stop_when_waiting: bool) -> str:
        self._execs += 1  # the host may have changed TABLE / MODBUS_REG / inputs since the last call
        self._io_version += 1
        while True:
            if self._recheck and self._ran_tick == self.tick:
                # an external change (set_input, online command) at a boundary the tasks already ran:
                # let blocked tasks re-check their conditions at this same boundary
                self._recheck = False
                if self._order:
                    try:
                        self._run_tasks(blocked_only=True)
                    except _Halt:
                        self._trace_cache = None
                        if run_mode:
                            return "halted"
            if self._ran_tick != self.tick:
                self._ran_tick = self.tick
                self._recheck = False
                if self._in_idx < len(self._in_events):
                    self._apply_inputs()
                if self._order:
                    try:
                        self._run_tasks()
                    except _Halt:
                        self._trace_cache = None
                        if run_mode:
                            return "halted"
            if run_mode:
                if self._halted:
                    return "halted"
                if not self._tasks and not self._busy and not self._motion_busy():
                    return "finished"
            if self.tick >= end:
                return "timeout" if (run_mode and self.running) else "running"
            if self._fast and len(self._busy) == 1 and not self._latched:
                try:
                    if self._stream(end):
                        continue  # the tasks ran at the new boundary: carry on as after _run_tasks
                except _Halt:
                    self._trace_cache = None
                    if run_mode:
                        return "halted"
                    continue
            nxt = self._next_event(run_mode)
            if nxt is None:
                if run_mode and stop_when_waiting and not self._motion_busy():
                    return "waiting"
                nxt = end
            if nxt > end:
                nxt = end
            self._motion_to(nxt)
            self.tick = nxt

    # -- trace rendering -------------------------------------------------------------------------
    def _render(self) -> Trace:
        """Build the trace from the segment logs (numpy, whole segments at a time)."""
        rows = self.tick + 1
        nax = self.axes
        full = tuple(range(nax))
        arr = np.empty((rows, nax), dtype=np.float64)
        rowm = np.zeros(rows, dtype=bool)  # rows written for every axis
        cellm: np.ndarray | None = None  # per-cell marks, only once a write covers some axes only

        def mark(rsel: Any, axes: tuple[int, ...]) -> None:
            nonlocal cellm
            if axes == full:
                rowm[rsel] = True
                if cellm is not None:
                    cellm[rsel] = True
                return
            if cellm is None:
                cellm = np.zeros((rows, nax), dtype=bool)
                cellm[rowm] = True
            rr = np.arange(rsel.start, rsel.stop) if isinstance(rsel, slice) else np.asarray(rsel)
            cellm[rr[:, None], np.asarray(axes, dtype=np.int64)[None, :]] = True

        arr[0] = self._init_pos
        rowm[0] = True
        for tk, a, v in self._set_log:
            r = tk + 1
            if r < rows:
                arr[r, a] = v
                mark([r], (a,)) if nax > 1 else mark(slice(r, r + 1), full)
        last = rows - 1
        for axes, log in self._pt_log.items():
            if not log[0]:
                continue
            S = np.asarray(log[0], dtype=np.int64)
            Nn = np.asarray(log[1], dtype=np.int64)
            Lc = np.asarray(log[2], dtype=np.int64)
            Le = np.clip(np.minimum(Lc, last - S), 0, None)
            tot = int(Le.sum())
            if tot == 0:
                continue
            k = len(axes)
            P1 = np.array(log[4], dtype=np.float64).reshape(-1, k)
            P0 = np.empty_like(P1)
            P0[1:] = P1[:-1]  # a chained segment starts at the target of the previous one
            for i, p0 in log[3]:
                P0[i] = p0  # not chained to the previous segment of this log
            n0 = int(Nn[0])
            contiguous = len(S) == 1 or bool((S[1:] == S[:-1] + Le[:-1]).all())
            if contiguous and axes == full and bool((Le == n0).all()) and bool((Nn == n0).all()):
                # common case: back-to-back whole segments of one length on all axes: compute in place
                jj = np.arange(1, n0 + 1, dtype=np.int64)
                f3 = (jj / n0)[None, :, None]
                r0 = int(S[0]) + 1
                rsel = slice(r0, r0 + tot)
                g3 = 1 - f3
                out = arr[rsel].reshape(len(S), n0, k)
                # in chunks of segments: a small temporary stays in cache (and needs no fresh pages)
                step = max(1, 8192 // (n0 * k))
                tmp = np.empty((min(step, len(S)), n0, k), dtype=np.float64)
                for c0 in range(0, len(S), step):
                    c1 = min(len(S), c0 + step)
                    o = out[c0:c1]
                    np.multiply(P0[c0:c1, None, :], g3, out=o)
                    tc = tmp[:c1 - c0]
                    np.multiply(P1[c0:c1, None, :], f3, out=tc)
                    o += tc
                mark(rsel, full)
                continue
            idx = np.repeat(np.arange(len(S)), Le)
            j = np.arange(tot, dtype=np.int64) - np.repeat(np.cumsum(Le) - Le, Le) + 1
            f = (j / Nn[idx])[:, None]
            vals = P0[idx] * (1 - f) + P1[idx] * f
            r = S[idx] + j
            rsel2: Any = slice(int(r[0]), int(r[-1]) + 1) if contiguous else r
            if axes == full:
                arr[rsel2] = vals
            else:
                rr = np.arange(rsel2.start, rsel2.stop) if contiguous else r
                arr[rr[:, None], np.asarray(axes, dtype=np.int64)[None, :]] = vals
            mark(rsel2, axes)
        for rec in self._trap_log:
            s, n, Lc, axes, p0, p1, prof = rec
            Le = max(0, min(Lc, last - s))
            if Le == 0:
                continue
            j = np.arange(1, Le + 1, dtype=np.int64)
            f = _trap_frac(prof, j)[:, None]
            vals = np.asarray(p0)[None, :] * (1 - f) + np.asarray(p1)[None, :] * f
            if axes == full:
                arr[s + 1:s + 1 + Le] = vals
            else:
                arr[(s + j)[:, None], np.asarray(axes, dtype=np.int64)[None, :]] = vals
            mark(slice(s + 1, s + 1 + Le), axes)
        if cellm is None:
            # rows nothing wrote hold the previous row
            holes = np.diff(np.concatenate(([0], (~rowm).view(np.int8), [0])))
            for a, b in zip(np.flatnonzero(holes == 1).tolist(), np.flatnonzero(holes == -1).tolist()):
                arr[a:b] = arr[a - 1]
            dpos = arr
        else:
            # forward fill per cell: every unset cell holds the last set value of its axis
            idx2 = np.where(cellm, np.arange(0, rows * nax, nax, dtype=np.int64)[:, None], 0)
            np.maximum.accumulate(idx2, axis=0, out=idx2)
            idx2 += np.arange(nax, dtype=np.int64)[None, :]
            dpos = arr.ravel()[idx2]
        return Trace(
            ticks=np.arange(rows, dtype=np.int64),
            dpos=dpos,
            units=np.asarray(self._par[_UNITS], dtype=np.float64),
            servo_period=self.servo_period,
            timed_out=False,
            console=list(self.console),
            estop_tick=self.estop_tick,
            console_ticks=list(self.console_ticks),
            stop_reason="running",
        )


# ---------------------------------------------------------------------------------------------
def _trapezoid(dist: float, speed: float, accel: float, decel: float, ts: float) -> tuple:
    """Trapezoidal/triangular profile for ``dist`` units.

    Returns ``(ts, a, d, vp, t_a, t_c, t_d, T, D, s_a, n)`` with ``a``/``d`` possibly ``inf``
    (ACCEL/DECEL <= 0 means instantaneous), ``vp`` the peak speed (units/s), phase durations in
    seconds, ``T`` total duration, ``s_a`` the distance at the end of acceleration and ``n`` the
    number of servo ticks ``ceil(T / ts)``.
    """
    a = accel if accel > 0 else math.inf
    d = decel if decel > 0 else math.inf
    v = speed
    da = 0.0 if math.isinf(a) else v * v / (2 * a)
    dd = 0.0 if math.isinf(d) else v * v / (2 * d)
    if da + dd <= dist:
        vp = v
        t_c = (dist - da - dd) / v
    else:
        if math.isinf(a):
            vp = math.sqrt(2 * dist * d)
        elif math.isinf(d):
            vp = math.sqrt(2 * dist * a)
        else:
            vp = math.sqrt(2 * dist * a * d / (a + d))
        t_c = 0.0
    t_a = 0.0 if math.isinf(a) else vp / a
    t_d = 0.0 if math.isinf(d) else vp / d
    T = t_a + t_c + t_d
    s_a = 0.0 if math.isinf(a) else 0.5 * a * t_a * t_a
    x = T / ts - 1e-9
    n = max(1, int(math.ceil(x))) if x < 2.0 ** 62 else 2 ** 62  # absurd profiles never end
    return (ts, a, d, vp, t_a, t_c, t_d, T, dist, s_a, n)


def _trap_frac(prof: tuple, j: np.ndarray) -> np.ndarray:
    """Fraction of the distance covered after ``j`` ticks (exactly 1.0 from tick n on)."""
    ts, a, d, vp, t_a, t_c, t_d, T, D, s_a, n = prof
    t = j * ts
    with np.errstate(all="ignore"):
        acc = 0.5 * a * t * t if not math.isinf(a) else np.zeros_like(t)
        cru = s_a + vp * (t - t_a)
        rem = np.maximum(T - t, 0.0)
        dec = D - (0.5 * d * rem * rem if not math.isinf(d) else 0.0)
        s = np.where(t <= t_a, acc, np.where(t <= t_a + t_c, cru, dec))
        f = np.clip(s / D, 0.0, 1.0)
    f = np.where(j >= n, 1.0, f)
    return f


def controller_for(robot: Any, servo_period: float | None = None) -> "SimulatedController":
    """A SimulatedController set up as a robot file says: enough axes for its axis map (at least 8),
    its servo period (s) and motion buffer.  ``servo_period`` overrides the robot's."""
    ctl = robot.controller
    n_axes = max(8, max((m.axis for m in robot.motors), default=0) + 1)
    return SimulatedController(axes=n_axes,
                               servo_period=ctl.servo_period_s if servo_period is None else servo_period,
                               buffer_capacity=ctl.motion_buffer)
