"""Live checks and decoding for the live view: the planned position at any tick, the table-tracking
check as it is decided, and the foot each leg really makes.

:class:`TableTracker` follows a replay sample by sample (samples every few ticks, not every tick).
It finds the tick ``t0`` at which the table starts (a start tick between two samples whose plan
explains at least half the axes at the later sample and again at the next one: two samples on one
planned path are no coincidence of an approach move), then compares every sample
up to the end of the played cycles with the table linearly interpolated at that tick (a
``MOVE_PTABS`` segment moves linearly in ticks).  The first sample off the plan by more than
:data:`TRACK_TOL_PULSES` decides the check: failed, naming axis, motor, tick, expected and actual.
The run's verdict is still :func:`hil.validate.validate` on the whole trace; this check shows, while
the program runs, whether it is going the planned way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from codegen.errors import ParameterError
from codegen.kinematics import motors_to_foot
from codegen.pulses import PulseTable, pulses_to_angles
from codegen.robot import Leg, Robot

from .feed import LiveCheck

__all__ = ["TRACK_TOL_PULSES", "FootDecoder", "TableTracker", "planned_feet"]

#: A sample this far from the interpolated table (pulses) is off the plan: any whole-pulse change is seen.
TRACK_TOL_PULSES = 1e-3
NAME = "table_tracking"


@dataclass
class _Found:
    t0: int
    end: int | None  # first tick after the played cycles (None: endless)


class TableTracker:
    """The live ``table_tracking`` check of one replay (see the module docstring).

    Args:
        table: the pulse table, columns in the order of the samples.
        cycles: cycles the program plays (0 or None: endless, checked while it runs).
        labels: a label per column for messages (``"RH knee (axis 7)"``).
    """

    def __init__(self, table: PulseTable, cycles: int | None, labels: tuple[str, ...]) -> None:
        self.table = table
        self.cycles = int(cycles or 0)
        self.labels = labels
        self._pos = table.positions.astype(np.float64)
        self._pending: list[_Found] = []  # starts that explained the last sample
        self._last_tick: int | None = None
        self._found: _Found | None = None
        self._failed: LiveCheck | None = None
        self._compared = 0
        self._worst = 0.0

    # --------------------------------------------------------------------------- plan
    def planned(self, ticks: np.ndarray) -> np.ndarray:
        """Planned positions (pulses) at ``ticks``; NaN before the table starts and after its cycles."""
        ticks = np.asarray(ticks, dtype=np.int64)
        out = np.full((ticks.size, self._pos.shape[1]), np.nan)
        if self._found is None:
            return out
        return self._plan_from(self._found, ticks, out)

    def _plan_from(self, found: _Found, ticks: np.ndarray, out: np.ndarray) -> np.ndarray:
        rel = ticks - found.t0
        inside = rel >= 0
        if found.end is not None:
            inside &= ticks <= found.end
        if not inside.any():
            return out
        cyc = self.table.cycle_ticks
        u = np.where(rel[inside] == 0, 0, (rel[inside] - 1) % cyc + 1)  # tick cycle_ticks is the closing row
        tt = self.table.ticks.astype(np.float64)
        out[inside] = np.column_stack([np.interp(u, tt, self._pos[:, c]) for c in range(self._pos.shape[1])])
        return out

    # --------------------------------------------------------------------------- check
    def observe(self, ticks: np.ndarray, pos: np.ndarray) -> LiveCheck:
        """Take new samples (``ticks`` (n,), ``pos`` (n, columns) pulses); the check as decided now."""
        for k, p in zip(np.asarray(ticks, dtype=np.int64).tolist(), np.atleast_2d(pos)):
            if self._failed is not None:
                break
            self._observe_one(int(k), p)
        return self.check()

    def check(self) -> LiveCheck:
        """The check as decided so far."""
        if self._failed is not None:
            return self._failed
        if self._found is None:
            return LiveCheck(NAME, "pending", "waiting for the table to start")
        state = "pending"
        detail = (f"table started at tick {self._found.t0}; {self._compared} samples on the plan so far "
                  f"(worst {self._worst:.2g} pulse)")
        return LiveCheck(NAME, state, detail, self._found.t0)

    def finish(self) -> LiveCheck:
        """The run is over: the check's final state (pass when the table was found and never left)."""
        if self._failed is not None:
            return self._failed
        if self._found is None:
            return LiveCheck(NAME, "fail", "no sample followed the table (it never started, or most axes left the plan at once)")
        return LiveCheck(NAME, "pass", f"table started at tick {self._found.t0}; all {self._compared} samples "
                                       f"on the plan (worst {self._worst:.2g} pulse)", self._found.t0)

    def _observe_one(self, tick: int, p: np.ndarray) -> None:
        if self._found is None:
            self._found = self._confirm(tick, p)
            if self._found is None:
                self._pending = self._starts_explaining(tick, p)
                self._last_tick = tick
                return
        if self._found.end is not None and tick > self._found.end:
            return
        self._compare(tick, p)

    def _matches(self, cand: _Found, tick: int, p: np.ndarray) -> int:
        exp = self._plan_from(cand, np.array([tick]), np.full((1, p.size), np.nan))[0]
        return int((np.abs(exp - p) <= TRACK_TOL_PULSES).sum())

    def _starts_explaining(self, tick: int, p: np.ndarray) -> list[_Found]:
        """Start ticks since the previous sample whose plan explains at least half the axes at ``tick``."""
        lo = tick if self._last_tick is None else self._last_tick
        need = (p.size + 1) // 2
        scored = [(self._matches(c, tick, p), c) for c in map(self._candidate, range(lo, tick + 1))]
        return [c for m, c in sorted(scored, key=lambda mc: (-mc[0], -mc[1].t0)) if m >= need]

    def _confirm(self, tick: int, p: np.ndarray) -> _Found | None:
        """The pending start that explains at least half the axes again at this later sample."""
        need = (p.size + 1) // 2
        best = max(((self._matches(c, tick, p), c.t0, c) for c in self._pending if c.t0 < tick),
                   default=None, key=lambda mtc: mtc[:2])
        return best[2] if best is not None and best[0] >= need else None

    def _candidate(self, t0: int) -> _Found:
        return _Found(t0, t0 + self.cycles * self.table.cycle_ticks if self.cycles else None)

    def _compare(self, tick: int, p: np.ndarray) -> None:
        assert self._found is not None
        exp = self._plan_from(self._found, np.array([tick]), np.full((1, p.size), np.nan))[0]
        err = np.abs(p - exp)
        self._compared += 1
        self._worst = max(self._worst, float(np.max(err)))
        bad = np.flatnonzero(err > TRACK_TOL_PULSES)
        if bad.size:
            c = int(bad[0])
            self._failed = LiveCheck(
                NAME, "fail",
                f"{self.labels[c]} at tick {tick}: expected {exp[c]:.6g}, actual {p[c]:.6g} pulses "
                f"(table started at tick {self._found.t0})", tick)


class FootDecoder:
    """Pulses of the sample columns to each leg's foot (x, y), mm, in the trajectory frame."""

    def __init__(self, robot: Robot, axes: tuple[int, ...]) -> None:
        self.robot = robot
        self.axes = axes
        col_of = {a: i for i, a in enumerate(axes)}
        self.legs: list[tuple[Leg, int, int]] = [
            (leg, col_of[leg.hip.axis], col_of[leg.knee.axis]) for leg in robot.legs
            if leg.hip.axis in col_of and leg.knee.axis in col_of]
        self._motor_col = [col_of.get(m.axis) for m in robot.motors]

    def feet(self, pos: np.ndarray) -> dict[str, np.ndarray]:
        """``{leg: (n, 2) foot x, y}``; NaN where a position does not decode to a foot."""
        pos = np.atleast_2d(np.asarray(pos, dtype=np.float64))
        full = np.zeros((pos.shape[0], len(self._motor_col)))
        for i, c in enumerate(self._motor_col):
            if c is not None:
                full[:, i] = pos[:, c]
        ang = pulses_to_angles(self.robot, full)
        mi = {m.axis: i for i, m in enumerate(self.robot.motors)}
        out: dict[str, np.ndarray] = {}
        for leg, _, _ in self.legs:
            try:
                x, y = motors_to_foot(self.robot, leg, ang[:, mi[leg.hip.axis]], ang[:, mi[leg.knee.axis]])
                out[leg.name] = np.column_stack([x, y])
            except (ParameterError, ValueError):
                out[leg.name] = np.full((pos.shape[0], 2), np.nan)
        return out


def planned_feet(decoder: FootDecoder, table: PulseTable, samples_per_row: int = 4) -> dict[str, np.ndarray]:
    """Each leg's planned foot path over one cycle (the table interpolated ``samples_per_row`` per row)."""
    tt = table.ticks.astype(np.float64)
    u = np.linspace(0.0, tt[-1], (table.rows - 1) * samples_per_row + 1)
    pos = np.column_stack([np.interp(u, tt, table.positions[:, c].astype(np.float64))
                           for c in range(table.positions.shape[1])])
    return decoder.feet(pos)
