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
from codegen.motion.kinematics import motors_to_foot
from codegen.program.pulses import PulseTable, crank_angles, table_at_offsets
from codegen.model.robot import Leg, Robot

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
        out = np.full((ticks.size, self.table.positions.shape[1]), np.nan)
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
        out[inside] = table_at_offsets(self.table, u)
        return out

    # --------------------------------------------------------------------------- check
    def observe(self, ticks: np.ndarray, pos: np.ndarray) -> LiveCheck:
        """Take new samples (``ticks`` (n,), ``pos`` (n, columns) pulses); the check as decided now."""
        ticks = np.asarray(ticks, dtype=np.int64)
        pos = np.atleast_2d(np.asarray(pos, dtype=np.float64))
        i = 0
        while self._found is None and self._failed is None and i < ticks.size:
            self._observe_one(int(ticks[i]), pos[i])
            i += 1
        if self._found is not None and self._failed is None and i < ticks.size:
            self._compare_block(ticks[i:], pos[i:])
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
        self._compare(tick, p)

    def _matches(self, starts: np.ndarray, tick: int, p: np.ndarray) -> np.ndarray:
        """For each start tick, how many axes its plan explains at ``tick`` (starts <= tick)."""
        if starts.size == 0:
            return np.zeros(0, dtype=np.int64)
        cyc = self.table.cycle_ticks
        rel = tick - starts
        u = np.where(rel == 0, 0, (rel - 1) % cyc + 1)
        ok = np.abs(table_at_offsets(self.table, u) - p[None, :]) <= TRACK_TOL_PULSES
        if self.cycles:  # past the played cycles a start explains nothing
            ok &= (rel <= self.cycles * cyc)[:, None]
        return ok.sum(axis=1)

    def _starts_explaining(self, tick: int, p: np.ndarray) -> list[_Found]:
        """Start ticks since the previous sample whose plan explains at least half the axes at ``tick``."""
        lo = tick if self._last_tick is None else self._last_tick
        starts = np.arange(lo, tick + 1, dtype=np.int64)
        m = self._matches(starts, tick, p)
        keep = np.flatnonzero(m >= (p.size + 1) // 2)
        order = sorted(keep.tolist(), key=lambda j: (-int(m[j]), -int(starts[j])))
        return [self._candidate(int(starts[j])) for j in order]

    def _confirm(self, tick: int, p: np.ndarray) -> _Found | None:
        """The pending start that explains at least half the axes again at this later sample."""
        cands = [c for c in self._pending if c.t0 < tick]
        if not cands:
            return None
        m = self._matches(np.array([c.t0 for c in cands], dtype=np.int64), tick, p)
        j = max(range(len(cands)), key=lambda k: (int(m[k]), cands[k].t0))
        return cands[j] if m[j] >= (p.size + 1) // 2 else None

    def _candidate(self, t0: int) -> _Found:
        return _Found(t0, t0 + self.cycles * self.table.cycle_ticks if self.cycles else None)

    def _compare(self, tick: int, p: np.ndarray) -> None:
        self._compare_block(np.array([tick]), p[None, :])

    def _compare_block(self, ticks: np.ndarray, pos: np.ndarray) -> None:
        """Compare samples with the plan up to the end of the played cycles; the first one off fails."""
        found = self._found
        assert found is not None
        if found.end is not None:
            keep = ticks <= found.end
            ticks, pos = ticks[keep], pos[keep]
        if ticks.size == 0:
            return
        exp = self._plan_from(found, ticks, np.full(pos.shape, np.nan))
        err = np.abs(pos - exp)
        off = err > TRACK_TOL_PULSES
        rows = np.flatnonzero(off.any(axis=1))
        upto = ticks.size if rows.size == 0 else int(rows[0]) + 1
        self._compared += upto
        self._worst = max(self._worst, float(err[:upto].max()))
        if rows.size:
            r = int(rows[0])
            c = int(np.flatnonzero(off[r])[0])
            self._failed = LiveCheck(
                NAME, "fail",
                f"{self.labels[c]} at tick {int(ticks[r])}: expected {exp[r, c]:.6g}, actual {pos[r, c]:.6g} "
                f"pulses (table started at tick {found.t0})", int(ticks[r]))


class FootDecoder:
    """Pulses of the sample columns to each leg's foot (x, y), mm, in the trajectory frame."""

    def __init__(self, robot: Robot, axes: tuple[int, ...]) -> None:
        self.robot = robot
        self.axes = axes
        col_of = {a: i for i, a in enumerate(axes)}
        self.legs: list[tuple[Leg, int, int]] = [
            (leg, col_of[leg.hip.axis], col_of[leg.knee.axis]) for leg in robot.legs
            if leg.hip.axis in col_of and leg.knee.axis in col_of]

    def feet(self, pos: np.ndarray) -> dict[str, np.ndarray]:
        """``{leg: (n, 2) foot x, y}``; NaN where a position does not decode to a foot."""
        pos = np.atleast_2d(np.asarray(pos, dtype=np.float64))
        out: dict[str, np.ndarray] = {}
        for leg, hip, knee in self.legs:
            try:
                ang = crank_angles(self.robot, (leg.hip.axis, leg.knee.axis), pos[:, [hip, knee]])
                x, y = motors_to_foot(self.robot, leg, ang[:, 0], ang[:, 1])
                out[leg.name] = np.column_stack([x, y])
            except (ParameterError, ValueError):
                out[leg.name] = np.full((pos.shape[0], 2), np.nan)
        return out


def planned_feet(decoder: FootDecoder, table: PulseTable) -> dict[str, np.ndarray]:
    """Each leg's planned foot path over one cycle, at every servo tick of the table."""
    return decoder.feet(table_at_offsets(table, np.arange(table.cycle_ticks + 1)))
