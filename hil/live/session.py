"""One live view of one run: the web server, the feed once the program has loaded, and the runners
that feed it (the simulator's paced, stepwise run; a link's DPOS samples).

The simulator runs in the caller's thread and never waits for the page: it pushes a sample every
``step_ticks`` servo ticks and sleeps only to keep to ``speed`` × real time (0 = as fast as it can).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from codegen.program.pulses import PulseTable
from codegen.model.robot import Robot

from .feed import LiveCheck, LiveFeed, LivePlan
from .server import LiveServer
from .tracker import FootDecoder, TableTracker, planned_feet

__all__ = ["LiveSession", "plan_for"]


def plan_for(robot: Robot, table: PulseTable | None, n_axes: int, source: str,
             step_ticks: int = 10) -> tuple[LivePlan, FootDecoder]:
    """The live plan of a run: the table's axes (else the robot's motors the controller has)."""
    motors = {m.axis: m for m in robot.motors}
    if table is not None:
        axes = tuple(table.axes)
    else:
        axes = tuple(sorted(a for a in motors if a < n_axes))
    labels = tuple(f"{motors[a].name} (axis {a})" if a in motors else f"axis {a}" for a in axes)
    decoder = FootDecoder(robot, axes)
    feet = planned_feet(decoder, table) if table is not None else {}
    pf = tuple((name, tuple(xy[:, 0].tolist()), tuple(xy[:, 1].tolist()))
               for name, xy in feet.items())
    legs = tuple((leg.name, h, k) for leg, h, k in decoder.legs)
    plan = LivePlan(axes, labels, robot.controller.servo_period_s, source, pf, legs, step_ticks)
    return plan, decoder


class LiveSession:
    """The live view of one run (see the module docstring)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0, window_s: float = 5.0) -> None:
        self._feed: LiveFeed | None = None
        self.server = LiveServer(lambda: self._feed, host, port, window_s)

    def start(self) -> str:
        """Start the web server; the page's URL."""
        return self.server.start()

    @property
    def feed(self) -> LiveFeed | None:
        return self._feed

    def attach(self, plan: LivePlan) -> LiveFeed:
        """Begin showing a run with this plan."""
        self._feed = LiveFeed(plan)
        return self._feed

    def finish(self, report: Any) -> None:
        """Show the final report (a :class:`hil.validate.Report`, or a ``hil serial`` report)."""
        if self._feed is None:
            return
        checks = []
        for c in report.checks:
            tick = getattr(c, "tick", None)  # the link's checks carry no tick
            checks.append(LiveCheck(c.name, "pass" if c.passed else "fail", c.detail,
                                    None if tick is None else int(tick)))
        failed = sum(not c.passed for c in report.checks)
        verdict = "PASS" if report.passed else "FAIL"
        self._feed.finish(checks, f"{verdict}: {len(checks)} checks, {len(checks) - failed} passed, {failed} failed")

    def close(self) -> None:
        self.server.stop()

    # --------------------------------------------------------------------------- the simulator
    def sim_runner(self, speed: float = 1.0, step_ticks: int = 10, source: str = "hil sim") -> Any:
        """A runner for :func:`hil.sim.simulate_program`: paced at ``speed`` × real time, feeding the view.

        A sample is taken every ``step_ticks`` ticks, and the run simulates every tick (no periodic
        skip).  At ``speed`` 0 (as fast as it can) the run is the plain one and the view gets its
        samples from the trace when it ends (:func:`_run_at_once`).
        """
        if not (speed >= 0 and np.isfinite(speed)):
            raise ValueError("speed must be a finite number >= 0")

        def run(controller: Any, seconds: float, inputs: Any, ctx: Any) -> Any:
            plan, decoder = plan_for(ctx.robot, ctx.table, controller.axes, source, step_ticks)
            feed = self.attach(plan)
            tracker = TableTracker(ctx.table, ctx.cycles, plan.labels) if ctx.table is not None else None
            sampler = _Sampler(feed, tracker, decoder, controller, plan.axes)
            feed.set_status(state="running")
            if speed == 0:
                return _run_at_once(controller, seconds, inputs, sampler, feed, tracker, step_ticks)
            controller.set_period(None)  # every tick simulated: the periodic skip never spans a live run's steps
            wall0, tick0, sp = time.monotonic(), controller.tick, controller.servo_period
            steps = controller.run_stepwise(seconds, inputs, step_ticks=step_ticks)
            while True:
                try:
                    tick = next(steps)
                except StopIteration as end:
                    trace = end.value
                    break
                sampler.take(tick)
                lag = wall0 + (tick - tick0) * sp / speed - time.monotonic()
                if lag > 0:
                    time.sleep(lag)
            sampler.take(controller.tick)
            return _ended(trace, sampler, feed, tracker)

        return run


#: Samples are handed to the feed (and checked) at least this often (s of wall time).
FLUSH_S = 0.05


def _run_at_once(controller: Any, seconds: float, inputs: Any, sampler: "_Sampler", feed: LiveFeed,
                 tracker: TableTracker | None, step_ticks: int) -> Any:
    """``--speed 0``: the plain run in one go (periodic skip and all), then its trace to the view.

    Nobody can watch a run that takes a fraction of a second; this way the live view costs it nothing.
    The samples are the trace's stored rows every ``step_ticks`` ticks (a skipped span shows as a gap).
    """
    trace = controller.run(seconds=seconds, inputs=inputs)
    rows = np.arange(0, trace.ticks.size, step_ticks)
    cols = [list(range(trace.dpos.shape[1])).index(a) for a in sampler.axes]
    pos = trace.dpos[np.ix_(rows, cols)] * trace.units[cols]
    sampler.take_many(trace.ticks[rows], pos)
    return _ended(trace, sampler, feed, tracker)


def _ended(trace: Any, sampler: "_Sampler", feed: LiveFeed, tracker: TableTracker | None) -> Any:
    sampler.flush()
    if tracker is not None:
        feed.set_check(tracker.finish())
    feed.set_status(state=f"run ended ({trace.stop_reason}); validating")
    return trace


class _Sampler:
    """Collects DPOS samples between steps and hands them to the feed in batches (numpy per batch)."""

    def __init__(self, feed: LiveFeed, tracker: TableTracker | None, decoder: FootDecoder, controller: Any,
                 axes: tuple[int, ...]) -> None:
        self.feed, self.tracker, self.decoder, self.controller, self.axes = feed, tracker, decoder, controller, axes
        self.ticks: list[int] = []
        self.pos: list[list[float]] = []
        self.last = time.monotonic()

    def take(self, tick: int) -> None:
        c = self.controller
        if self.ticks and self.ticks[-1] == tick:
            return
        self.ticks.append(tick)
        self.pos.append([c.dpos(a) for a in self.axes])
        if time.monotonic() - self.last >= FLUSH_S:
            self.flush()

    def take_many(self, ticks: np.ndarray, pos: np.ndarray) -> None:
        """Hand a block of samples (pulses) to the feed at once."""
        self.flush()
        self._hand(np.asarray(ticks, dtype=np.int64), np.asarray(pos, dtype=np.float64))

    def flush(self) -> None:
        self.last = time.monotonic()
        if not self.ticks:
            return
        units = np.array([self.controller.param("UNITS", a) for a in self.axes])
        ticks = np.array(self.ticks, dtype=np.int64)
        pos = np.array(self.pos) * units
        self.ticks, self.pos = [], []
        self._hand(ticks, pos)

    def _hand(self, ticks: np.ndarray, pos: np.ndarray) -> None:
        planned = None
        if self.tracker is not None:
            self.feed.set_check(self.tracker.observe(ticks, pos))
            planned = self.tracker.planned(ticks)
        self.feed.push(ticks, pos, planned=planned, feet=self.decoder.feet(pos))
