"""The live feed: what a running replay hands to the live view, thread-safe and never blocking the run.

The producer (the simulator's paced runner, or a link's DPOS sampler) calls :meth:`LiveFeed.push`
with samples; the view's sessions, on the web server's thread, call :meth:`LiveFeed.since` with the
last sequence number they have shown.  A session that falls behind (a slow or paused browser) gets
the samples still held and skips the rest: frames are dropped, never the producer's samples, and the
producer never waits for a reader.  The feed holds the last :attr:`LiveFeed.capacity` samples.

Positions are pulses, times servo ticks (seconds = tick · ``servo_period``).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["LiveCheck", "LiveFeed", "LivePlan", "LiveSnapshot"]


@dataclass(frozen=True)
class LivePlan:
    """What the view shows besides the samples: axes, the planned table, the planned foot paths.

    Attributes:
        axes: controller axis numbers, one per sample column.
        labels: a label per axis (``"LF hip (axis 0)"``).
        servo_period: seconds per tick.
        source: what produces the samples (``"hil sim"``, ``"hil serial --via zmotion"``, ...).
        planned_feet: per leg, ``(name, x_mm, y_mm)`` of the planned foot path over one cycle.
        legs: per leg, ``(name, hip_column, knee_column)`` into the sample columns.
        sample_ticks: ticks between samples (about; sets the page's window in samples).
    """

    axes: tuple[int, ...]
    labels: tuple[str, ...]
    servo_period: float
    source: str = "hil sim"
    planned_feet: tuple[tuple[str, tuple[float, ...], tuple[float, ...]], ...] = ()
    legs: tuple[tuple[str, int, int], ...] = ()
    sample_ticks: int = 10


@dataclass(frozen=True)
class LiveCheck:
    """One check as the view shows it: ``state`` is ``"pending"``, ``"pass"`` or ``"fail"``."""

    name: str
    state: str
    detail: str
    tick: int | None = None


@dataclass
class LiveSnapshot:
    """New samples and the current status, as :meth:`LiveFeed.since` returns them."""

    seq: int  # sequence number of the last sample returned (pass it to the next call)
    ticks: np.ndarray  # int64 (n,)
    pos: np.ndarray  # float64 (n, axes), replayed positions, pulses
    planned: np.ndarray  # float64 (n, axes), planned positions, pulses (NaN where none)
    mpos: np.ndarray | None  # float64 (n, axes), measured positions where the controller reports them
    feet: dict[str, tuple[np.ndarray, np.ndarray]]  # leg -> replayed foot x, y (mm) of these samples
    dropped: int  # samples this reader missed (it fell behind by more than the capacity)
    status: dict[str, Any] = field(default_factory=dict)


class LiveFeed:
    """A bounded, thread-safe store of live samples and status (see the module docstring)."""

    def __init__(self, plan: LivePlan, capacity: int = 120_000) -> None:
        if capacity < 1:
            raise ValueError("capacity must be >= 1")
        self.plan = plan
        self.capacity = int(capacity)
        n = len(plan.axes)
        self._lock = threading.Lock()
        self._ticks = np.zeros(self.capacity, dtype=np.int64)
        self._pos = np.full((self.capacity, n), np.nan)
        self._planned = np.full((self.capacity, n), np.nan)
        self._mpos = np.full((self.capacity, n), np.nan)
        self._has_mpos = False
        self._feet = {name: np.full((self.capacity, 2), np.nan) for name, _, _ in plan.legs}
        self._seq = 0  # samples pushed so far
        self._checks: dict[str, LiveCheck] = {}
        self._status: dict[str, Any] = {"state": "starting", "time_s": 0.0}
        self._final: list[LiveCheck] | None = None
        self._version = 0  # bumps on every status or check change

    # --------------------------------------------------------------------------- producer side
    def push(self, ticks: np.ndarray, pos: np.ndarray, planned: np.ndarray | None = None,
             mpos: np.ndarray | None = None, feet: dict[str, np.ndarray] | None = None) -> None:
        """Append samples (``ticks`` (n,), ``pos`` (n, axes) pulses; optional planned, measured, feet)."""
        ticks = np.atleast_1d(np.asarray(ticks, dtype=np.int64))
        pos = np.atleast_2d(np.asarray(pos, dtype=np.float64))
        n = ticks.size
        if n == 0:
            return
        if n > self.capacity:  # keep the newest
            cut = n - self.capacity
            ticks, pos = ticks[cut:], pos[cut:]
            planned = None if planned is None else np.atleast_2d(planned)[cut:]
            mpos = None if mpos is None else np.atleast_2d(mpos)[cut:]
            feet = None if feet is None else {k: v[cut:] for k, v in feet.items()}
            n = ticks.size
        with self._lock:
            idx = (self._seq + np.arange(n)) % self.capacity
            self._ticks[idx] = ticks
            self._pos[idx] = pos
            self._planned[idx] = np.nan if planned is None else planned
            if mpos is not None:
                self._mpos[idx] = mpos
                self._has_mpos = True
            for name, arr in self._feet.items():
                arr[idx] = np.nan if feet is None or name not in feet else feet[name]
            self._seq += n
            self._status["time_s"] = float(ticks[-1]) * self.plan.servo_period

    def set_check(self, check: LiveCheck) -> None:
        """Show ``check`` as decided so far (replaces the one of the same name)."""
        with self._lock:
            if self._checks.get(check.name) != check:
                self._checks[check.name] = check
                self._version += 1

    def set_status(self, **values: Any) -> None:
        """Set status fields shown on the page (``state``, ``link``, ``note``, ...)."""
        with self._lock:
            self._status.update(values)
            self._version += 1

    def finish(self, checks: list[LiveCheck], summary: str) -> None:
        """The run is over: ``checks`` are the final report's, ``summary`` its one-line verdict."""
        with self._lock:
            self._final = list(checks)
            self._status.update(state="finished", summary=summary)
            self._version += 1

    # --------------------------------------------------------------------------- reader side
    @property
    def seq(self) -> int:
        """Samples pushed so far."""
        with self._lock:
            return self._seq

    def since(self, seq: int, limit: int | None = None) -> LiveSnapshot:
        """Samples after sequence number ``seq`` (at most the newest ``limit``), and the status."""
        with self._lock:
            first = max(seq, self._seq - self.capacity)
            if limit is not None:
                first = max(first, self._seq - limit)
            dropped = first - seq if seq < first else 0
            idx = np.arange(first, self._seq) % self.capacity
            feet = {name: (arr[idx, 0].copy(), arr[idx, 1].copy()) for name, arr in self._feet.items()}
            return LiveSnapshot(self._seq, self._ticks[idx].copy(), self._pos[idx].copy(),
                                self._planned[idx].copy(), self._mpos[idx].copy() if self._has_mpos else None,
                                feet, dropped, self._status_locked())

    def window(self, t0_s: float, t1_s: float) -> LiveSnapshot:
        """The held samples with ``t0_s <= time <= t1_s`` (for saving what a page shows)."""
        snap = self.since(0)
        t = snap.ticks * self.plan.servo_period
        keep = (t >= t0_s) & (t <= t1_s)
        snap.ticks, snap.pos, snap.planned = snap.ticks[keep], snap.pos[keep], snap.planned[keep]
        snap.mpos = None if snap.mpos is None else snap.mpos[keep]
        snap.feet = {k: (x[keep], y[keep]) for k, (x, y) in snap.feet.items()}
        return snap

    def status(self) -> dict[str, Any]:
        """The status fields, the checks and (once finished) the final report."""
        with self._lock:
            return self._status_locked()

    def _status_locked(self) -> dict[str, Any]:
        out = dict(self._status)
        out["checks"] = list(self._checks.values())
        out["final"] = None if self._final is None else list(self._final)
        out["version"] = self._version
        return out
