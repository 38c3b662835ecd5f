"""Trace recording: what the motion planner logs while it runs, and the DPOS trace rendered from it.

The planner never writes per-tick rows.  It appends one entry per segment to a :class:`PtLog`
(PT segments, one log per axes tuple) or a :class:`TrapRecord` (MOVE/MOVEABS profiles), and
every DPOS/MPOS assignment to ``_set_log``; :meth:`TraceMixin._render` turns those into the
(ticks, axes) array with numpy, whole segments at a time, only when the trace is asked for.
"""

from __future__ import annotations

from array import array
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hil.zbasic import names as N

from .profile import trap_frac as _trap_frac

__all__ = ["PtLog", "Trace", "TraceMixin", "TrapRecord"]

_UNITS = N.PID["UNITS"]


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
        repeats: periods the simulator skipped (:mod:`hil.controller.periodic`), as ``(row, period, count)``:
            after row ``row`` the ``period`` rows up to it repeat ``count`` more times in the real run, and
            those rows are *not* stored (``ticks`` then jumps).  Empty for a full trace; :meth:`expanded`
            gives the full one.  Row-indexed fields (``estop_tick``) count stored rows.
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
    repeats: tuple[tuple[int, int, int], ...] = ()

    @property
    def skipped_rows(self) -> int:
        """Rows of the real run not stored (the repeated periods)."""
        return sum(p * m for _r, p, m in self.repeats)

    def expanded(self) -> "Trace":
        """The full trace: every repeated period written out (memory: rows x axes x 8 bytes)."""
        if not self.repeats:
            return self
        parts, last = [], 0
        for r, p, m in self.repeats:
            parts.append(self.dpos[last:r + 1])
            parts.append(np.tile(self.dpos[r - p + 1:r + 1], (m, 1)))
            last = r + 1
        parts.append(self.dpos[last:])
        dpos = np.concatenate(parts)
        est = self.estop_tick
        if est is not None:
            est = est + sum(p * m for r, p, m in self.repeats if r < est)
        return Trace(np.arange(dpos.shape[0], dtype=np.int64), dpos, self.units, self.servo_period, self.timed_out,
                     list(self.console), est, list(self.console_ticks), self.stop_reason, ())

    def pulses(self) -> np.ndarray:
        """Commanded positions in pulses: ``dpos * units`` (float64, shape (n, axes))."""
        return self.dpos * self.units

    @property
    def times(self) -> np.ndarray:
        """Row times in seconds."""
        return self.ticks * self.servo_period

    def save(self, path: str) -> None:
        """Write the (full, :meth:`expanded`) trace to a ``.npz`` file (no pickles)."""
        if self.repeats:
            self.expanded().save(path)
            return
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


class PtLog:
    """The PT segments run on one axes tuple, in start order (flat lists: appended in the hot loop).

    Attributes:
        starts: boundary tick at which each segment started.
        counts: tick count ``n`` of each segment.
        ran: ticks each segment actually ran (``n``, or fewer when it was cut by RAPIDSTOP/CANCEL).
        breaks: ``(index, start position)`` of the segments not chained to the previous one.
        targets: flat end positions, ``len(axes)`` per segment (user units).
    """

    __slots__ = ("starts", "counts", "ran", "breaks", "targets")

    def __init__(self) -> None:
        self.starts: list[int] = []
        self.counts: list[int] = []
        self.ran: list[int] = []
        self.breaks: list[tuple[int, list[float]]] = []
        self.targets = array("d")


class TrapRecord:
    """One MOVE/MOVEABS segment: start tick, tick count, ticks run (cut), axes, start/end positions, profile."""

    __slots__ = ("start", "n", "ran", "axes", "p0", "p1", "prof")

    def __init__(self, start: int, n: int, axes: tuple[int, ...], p0: list[float], p1: list[float],
                 prof: tuple) -> None:
        self.start = start
        self.n = n
        self.ran = n
        self.axes = axes
        self.p0 = p0
        self.p1 = p1
        self.prof = prof


def _hold_unwritten(arr: np.ndarray, rowm: np.ndarray, cellm: np.ndarray | None) -> np.ndarray:
    """Rows (``cellm`` None: whole rows marked in ``rowm``) or cells nothing wrote hold the last
    written value of their axis (in place for whole rows; a new array per cell)."""
    if cellm is None:
        holes = np.diff(np.concatenate(([0], (~rowm).view(np.int8), [0])))
        for a, b in zip(np.flatnonzero(holes == 1).tolist(), np.flatnonzero(holes == -1).tolist()):
            arr[a:b] = arr[a - 1]
        return arr
    rows, nax = arr.shape
    idx2 = np.where(cellm, np.arange(0, rows * nax, nax, dtype=np.int64)[:, None], 0)
    np.maximum.accumulate(idx2, axis=0, out=idx2)
    idx2 += np.arange(nax, dtype=np.int64)[None, :]
    return arr.ravel()[idx2]


class TraceMixin:
    """Renders the trace of a :class:`hil.controller.SimulatedController` from its segment logs."""

    def _render(self) -> Trace:
        """Build the trace from the segment logs (numpy, whole segments at a time)."""
        reps = self._repeats
        rows = self._stored_row(self.tick) + 1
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
            r = self._stored_row(tk) + 1
            if r < rows:
                arr[r, a] = v
                mark([r], (a,)) if nax > 1 else mark(slice(r, r + 1), full)
        last = rows - 1
        for axes, log in self._pt_log.items():
            if not log.starts:
                continue
            S = self._stored_rows(np.asarray(log.starts, dtype=np.int64))
            Nn = np.asarray(log.counts, dtype=np.int64)
            Lc = np.asarray(log.ran, dtype=np.int64)
            Le = np.clip(np.minimum(Lc, last - S), 0, None)
            tot = int(Le.sum())
            if tot == 0:
                continue
            k = len(axes)
            P1 = np.array(log.targets, dtype=np.float64).reshape(-1, k)
            P0 = np.empty_like(P1)
            P0[1:] = P1[:-1]  # a chained segment starts at the target of the previous one
            for i, p0 in log.breaks:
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
            s, Lc, axes, p0, p1, prof = self._stored_row(rec.start), rec.ran, rec.axes, rec.p0, rec.p1, rec.prof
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
        dpos = _hold_unwritten(arr, rowm, cellm)
        ticks = np.arange(rows, dtype=np.int64)
        for b, p, m in reps:  # b is a real tick: after the first repeat its stored row is smaller
            ticks[self._stored_row(b) + 1:] += p * m
        return Trace(
            ticks=ticks,
            dpos=dpos,
            units=np.asarray(self._par[_UNITS], dtype=np.float64),
            servo_period=self.servo_period,
            timed_out=False,
            console=list(self.console),
            estop_tick=None if self.estop_tick is None else self._stored_row(self.estop_tick),
            console_ticks=list(self.console_ticks),
            stop_reason="running",
            repeats=tuple((self._stored_row(b), p, m) for b, p, m in reps),
        )

    def _stored_row(self, tick: int) -> int:
        """The stored trace row of boundary ``tick`` (ticks inside a skipped span map to its last stored row)."""
        r = tick
        for b, p, m in self._repeats:
            if tick > b:
                r -= min(p * m, tick - b)
        return r

    def _stored_rows(self, ticks: np.ndarray) -> np.ndarray:
        """:meth:`_stored_row` of an int64 array."""
        if not self._repeats:
            return ticks
        out = ticks.copy()
        for b, p, m in self._repeats:
            out -= np.clip(ticks - b, 0, p * m)
        return out

