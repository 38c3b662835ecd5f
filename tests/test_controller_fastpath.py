"""The fast-forward loop for streamed PT moves and the fused TABLE-run reads change nothing observable.

Every program here runs twice: as is (fast path allowed) and with the private ``_fast`` flag off (the
generic event loop only); the traces, console output and tick stamps must be identical, tick for tick.
"""

from __future__ import annotations

import numpy as np
import pytest

from hil.controller import SimulatedController
from hil.zbasic import BasicError

ROWS = 40
AXES = 4


def _table_line() -> str:
    vals = [((r * 7 + a * 13) % 29) - 14 + 0.25 * a for r in range(ROWS) for a in range(AXES)]
    return "TABLE(0, " + ", ".join(f"{v:g}" for v in vals) + ")"


def _stream_program(watch: str, loop: str = "for", after: str = "") -> str:
    args = ", ".join(f"TABLE(i*{AXES}+{a})" for a in range(AXES))
    if loop == "for":
        body = [f"  FOR i = 0 TO {ROWS - 1}", f"    MOVE_PTABS(3, {args})", "  NEXT i"]
    else:  # the generated program's shape
        zargs = ", ".join(f"TABLE(zi + {a})" if a else "TABLE(zi)" for a in range(AXES))
        body = ["  i = 0", f"  WHILE i < {ROWS}", f"    zi = 0 + i * {AXES}", f"    MOVE_PTABS(3, {zargs})",
                "    i = i + 1", "  WEND"]
    return "\n".join([
        "BASE(0,1,2,3)",
        _table_line(),
        "RUNTASK 1, watch",
        "MERGE = ON",
        "FOR c = 1 TO 3",
        *body,
        "NEXT c",
        'PRINT "streamed", DPOS(0), DPOS(3)',  # right after the streaming loop: the buffer is still full
        after,
        "WAIT IDLE",
        'PRINT "idle", DPOS(0)',
        "END",
        "SUB watch()",
        *watch.split("\n"),
        "END SUB",
        "",
    ])


def _run(src: str, fast: bool, *, cap: int = 8, seconds: float = 1.0, inputs=None, spt: int = 1000,
         spy: list | None = None):
    c = SimulatedController(axes=AXES, buffer_capacity=cap)
    c.statements_per_tick = spt
    c._fast = fast
    if spy is not None:
        orig = c._stream

        def counting(end):
            t0 = c.tick
            r = orig(end)
            if r:
                spy.append(c.tick - t0)
            return r

        c._stream = counting
    c.load(src, "fast.bas")
    tr = c.run(seconds=seconds, inputs=inputs)
    return tr


def _same(a, b) -> None:
    assert np.array_equal(a.ticks, b.ticks)
    assert np.array_equal(a.dpos, b.dpos)
    assert a.console == b.console
    assert a.console_ticks == b.console_ticks
    assert a.stop_reason == b.stop_reason
    assert a.estop_tick == b.estop_tick
    assert a.timed_out == b.timed_out


WATCH_PRINT = "\n".join([
    "  WAIT UNTIL IN(1) = ON",
    '  PRINT "in1", DPOS(0)',
    "  WAIT UNTIL IN(0) = ON",
    "  RAPIDSTOP(2)",
])


@pytest.mark.parametrize("loop", ["for", "while"])
@pytest.mark.parametrize("cap", [1, 3, 8, 128])
def test_stream_with_input_mid_stream_and_print_after_loop_matches_generic(loop, cap):
    src = _stream_program(WATCH_PRINT, loop)
    spy: list[int] = []
    fast = _run(src, True, cap=cap, inputs=[(0.137, 1, 1)], spy=spy)
    slow = _run(src, False, cap=cap, inputs=[(0.137, 1, 1)])
    _same(fast, slow)
    assert sum(spy) > 100  # the fast path did the streaming
    ticks = {text.split()[0]: tk for text, tk in zip(fast.console, fast.console_ticks)}
    assert ticks["in1"] == 137
    # the PRINT after the loop runs when the last move entered the buffer (cap moves wait behind the
    # executing one), WAIT IDLE ends with the last segment
    assert ticks["streamed"] == max(0, 3 * (3 * ROWS - 1 - cap))
    assert ticks["idle"] == 3 * 3 * ROWS
    assert fast.stop_reason == "waiting"


def test_estop_input_mid_stream_matches_generic():
    src = _stream_program(WATCH_PRINT)
    inputs = [(0.05, 1, 1), (0.2113, 0, 1)]
    fast = _run(src, True, inputs=inputs)
    slow = _run(src, False, inputs=inputs)
    _same(fast, slow)
    assert fast.estop_tick == 211
    assert np.all(fast.dpos[212:] == fast.dpos[212])


@pytest.mark.parametrize("watch", [
    "  DELAY(17)\n  PRINT \"d\", DPOS(1)\n  DELAY(40)\n  PRINT \"d2\"",  # a DELAY expiring mid-stream
    "  WAIT UNTIL OP(2) = ON\n  PRINT \"op\", DPOS(2)",  # the streaming task changes an output
    "  WAIT IDLE\n  PRINT \"w idle\"",  # a second waiting task: generic path
    "  WAIT UNTIL c > 2\n  PRINT \"c\"",  # a condition on a variable: generic path
])
def test_other_tasks_match_generic(watch):
    src = _stream_program(watch, after="OP(2, ON)")
    src = src.replace("    MOVE_PTABS(3,", "    IF i = 17 THEN OP(2, ON)\n    MOVE_PTABS(3,", 1)
    fast = _run(src, True, cap=5, inputs=[(0.1, 1, 1)])
    slow = _run(src, False, cap=5, inputs=[(0.1, 1, 1)])
    _same(fast, slow)


@pytest.mark.parametrize("spt", [3, 7, 1000])
def test_statement_budget_and_time_limit_match_generic(spt):
    src = _stream_program(WATCH_PRINT, "while")
    for seconds in (0.05, 0.2001, 0.3):
        fast = _run(src, True, cap=4, seconds=seconds, spt=spt, inputs=[(0.09, 1, 1)])
        slow = _run(src, False, cap=4, seconds=seconds, spt=spt, inputs=[(0.09, 1, 1)])
        _same(fast, slow)


def test_incremental_api_with_set_input_matches_generic():
    src = _stream_program(WATCH_PRINT)
    out = []
    for fast in (True, False):
        c = SimulatedController(axes=AXES, buffer_capacity=6)
        c._fast = fast
        c.load(src, "fast.bas")
        c.start()
        log = []
        for k, dt in enumerate([0.0, 0.013, 0.05, 0.001, 0.07, 0.2, 0.3]):
            c.advance(dt)
            if k == 3:
                c.set_input(1, 1)
            log.append((c.tick, c.dpos(0), c.dpos(3), len(c.console)))
        out.append((log, c.trace))
    assert out[0][0] == out[1][0]
    _same(out[0][1], out[1][1])


def test_move_pt_relative_and_varying_ticks_match_generic():
    src = "\n".join([
        "BASE(0,1)",
        "TABLE(0, 1, -2, 3, 0.5, -1, 2, 4, -3)",
        "RUNTASK 1, w",
        "FOR i = 0 TO 60",
        "  MOVE_PT(1 + (i MOD 3), TABLE((i MOD 4) * 2), TABLE((i MOD 4) * 2 + 1))",
        "NEXT i",
        'PRINT "x"',
        "WAIT LOADED",
        'PRINT "loaded", DPOS(0)',
        "WAIT IDLE",
        "END",
        "SUB w()",
        "  WAIT UNTIL IN(3) = ON",
        '  PRINT "in3"',
        "END SUB",
    ])
    for cap in (1, 2, 10):
        _same(_run(src, True, cap=cap, inputs=[(0.031, 3, 1)]), _run(src, False, cap=cap, inputs=[(0.031, 3, 1)]))


# -- fused reads of TABLE runs --------------------------------------------------------------------------
def _console(src: str, table_size: int = 64) -> list[str]:
    c = SimulatedController(axes=4, table_size=table_size)
    c.load(src, "t.bas")
    return c.run(seconds=0.01).console


def test_table_run_reads_match_single_reads():
    vals = ", ".join(str(v * 1.5 - 7) for v in range(20))
    for base in ("0", "3", "2.5", "-0.5", "i", "i * 2 + 1", "0.7 + i"):
        fused = _console(f"i = 2\nTABLE(0, {vals})\n"
                         f"PRINT TABLE({base} + 0); TABLE({base} + 1); TABLE({base} + 2); TABLE({base} - 1 + 4)")
        single = _console(f"i = 2\nTABLE(0, {vals})\n"
                          f"PRINT TABLE({base} + 0); TABLE({base} + 1)+0; TABLE({base} + 2)+0; TABLE({base} + 3)+0")
        assert fused == single, base


@pytest.mark.parametrize("base, bad", [("62", 64), ("-2", -2), ("-1.5", -1)])
def test_table_run_out_of_range_reports_the_first_bad_entry(base, bad):
    src = f"TABLE(0, 1, 2, 3)\nMOVE_PTABS(2, TABLE({base}), TABLE({base} + 1), TABLE({base} + 2))\n"
    c = SimulatedController(axes=4, table_size=64)
    c.load(src, "t.bas")
    with pytest.raises(BasicError, match=f"t.bas:2:1: TABLE index {bad} out of range"):
        c.run(seconds=0.01)


@pytest.mark.parametrize("limit", [40, 101, 150, 233])
def test_the_statement_limit_stops_the_fast_path_on_the_generic_paths_tick(limit):
    """The work limit is checked at every boundary the generic loop visits; the fast path stops at the
    boundary where the count reaches it, not at the end of its stretch of segments."""
    src = _stream_program("WAIT UNTIL IN(0) = ON")
    runs = []
    for fast in (False, True):
        c = SimulatedController(axes=AXES, buffer_capacity=8)
        c._fast = fast
        c.load(src, "fast.bas")
        c.statement_limit = limit
        tr = c.run(seconds=5.0)
        runs.append((tr.stop_reason, int(tr.ticks[-1]), c._statements))
    assert runs[0] == runs[1] and runs[0][0] == "work_limit"
