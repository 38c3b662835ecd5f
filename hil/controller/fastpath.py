"""The streaming fast path: fast-forwards a program that streams PT segments, segment by segment.

:meth:`StreamMixin._stream` has exactly the tick semantics of the generic event loop of
:mod:`hil.controller.scheduler` (``tests/test_controller_fastpath.py`` checks it tick for tick
against the generic path, ``SimulatedController._fast = False``); it only skips the work the
generic loop would do for nothing in the common streamed state.  It runs the waiting task through
the scheduler's own :meth:`~hil.controller.scheduler.SchedulerMixin._exec` (no copy of that loop).
"""

from __future__ import annotations

from typing import Any

from .planner import _PTABS, _PTREL, Segment
from .scheduler import _BUF, _DEAD, _DELAY, _IDLE, _LOADED, _READY, _UNTIL

__all__ = ["StreamMixin"]


class StreamMixin:
    """The fast path of :class:`hil.controller.SimulatedController`."""

    def _stream(self, end: int) -> bool:
        """Fast-forward streamed PT segments; True if it advanced at least one boundary.

        Called where :meth:`_advance_to` would ask :meth:`_next_event`, i.e. right after the tasks ran at
        the current boundary.  It applies while exactly one queue is busy, one task waits for that motion
        (blocked on the queue's full buffer with a stashed move, or in ``WAIT IDLE`` / ``WAIT LOADED``)
        and every other task is either in a ``WAIT UNTIL`` on digital I/O only that is known false
        (nothing changed the I/O since it was evaluated) or in a ``DELAY`` that expires later
        (:meth:`_stream_entry`).  In that state the next event is the end of the active segment (unless a
        scripted input or a DELAY comes first, or ``end``): at that boundary the motion engine chains the
        next pending PT segment, and the scheduler skips the other tasks and wakes the waiting one if it
        can (a blocked move takes the freed slot), which then runs until it blocks again.
        :meth:`_stream_loop` does exactly that, boundary by boundary, and stops (leaving the rest to the
        generic loop) as soon as the state no longer qualifies: the waiting task did anything but wait
        again, the I/O or the set of tasks changed (the tasks after the waiting one then get their pass
        first, as in the generic scheduler), the next segment is not a chainable PT segment, its end is
        not before the next scripted input / DELAY expiry or lies beyond ``end``, or the statement limit
        was reached (the generic loop stops there, at this boundary).
        """
        entry = self._stream_entry(end)
        if entry is None:
            return False
        t0, i0, lim = entry
        return self._stream_loop(t0, self._order[i0 + 1:], lim)

    def _stream_entry(self, end: int) -> tuple[Any, int, int] | None:
        """The task waiting for the one busy queue, its index in the task order and the last boundary the
        loop may reach (before the next DELAY expiry or scripted input, at most ``end``); None when the
        state does not qualify."""
        q = self._busy[0]
        seg = q.active
        if seg.kind > _PTREL or seg.end <= self.tick:
            return None
        iov = self._io_version
        t0 = None
        i0 = 0
        lim = end
        for i, t in enumerate(self._order):
            st = t.state
            if st == _BUF or st == _IDLE or st == _LOADED:
                if t0 is not None:
                    return None
                t0 = t
                i0 = i
            elif st == _UNTIL:
                if not (t.cond_io and t.kf_io == iov):
                    return None
            elif st == _DELAY:
                if t.wake <= lim:
                    lim = t.wake - 1
            elif st != _DEAD:
                return None
        if t0 is None or self._recheck:
            return None
        if t0.state == _BUF and (t0.queue is not q or t0.stash is None or len(q.pending) < self.buffer_capacity):
            return None
        if self._in_idx < len(self._in_events):
            k = self._in_events[self._in_idx][0]
            if k <= lim:
                lim = k - 1
        return t0, i0, lim

    def _stream_loop(self, t0: Any, after: list, lim: int) -> bool:
        """Chain PT segments and run the waiting task ``t0`` at each boundary up to ``lim`` (see :meth:`_stream`)."""
        q = self._busy[0]
        seg = q.active
        order = self._order
        iov = self._io_version
        cap = self.buffer_capacity
        pend = q.pending
        axes = seg.axes
        log = seg.log
        starts = log.starts
        a_s, a_n, a_l, x_p = starts.append, log.counts.append, log.ran.append, log.targets.extend
        busy = self._busy
        budget = self.statements_per_tick
        wake, run = self._wake_ready, self._exec
        popleft, push = pend.popleft, pend.append
        advanced = False
        while True:
            e = seg.end
            if e > lim or not pend:
                break
            spec = pend[0]
            kind = spec[0]
            if kind > _PTREL or not (spec[1] is axes or spec[1] == axes):
                break
            # motion engine at boundary e (as _motion_to): chain the next PT segment on the same axes
            popleft()
            p0 = seg.p1
            p1 = spec[2] if kind == _PTABS else [a + float(d) for a, d in zip(p0, spec[2])]
            n = spec[3]
            idx = len(starts)
            a_s(e)
            a_n(n)
            a_l(n)
            x_p(p1)
            seg = Segment(kind, e, e + n, axes, p0, p1, n, log, idx, None)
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
            run(t, budget)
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
            if q.active is not seg or len(busy) != 1 or self._latched or self._statements >= self.statement_limit:
                break
        return advanced
