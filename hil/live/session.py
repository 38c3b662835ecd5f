"""One live view of one run: the web server, the feed once the program has loaded, and the runners
that feed it (the simulator's paced, stepwise run; a link's DPOS samples).

The simulator runs in the caller's thread and never waits for the page: it pushes a sample every
``step_ticks`` servo ticks and sleeps only to keep to ``speed`` × real time (0 = as fast as it can).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from codegen.pulses import PulseTable
from codegen.robot import Robot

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
        """Show the final report (a :class:`hil.validate.Report`)."""
        if self._feed is None:
            return
        checks = [LiveCheck(c.name, "pass" if c.passed else "fail", c.detail,
                            None if c.tick is None else int(c.tick)) for c in report.checks]
        failed = sum(not c.passed for c in report.checks)
        verdict = "PASS" if report.passed else "FAIL"
        self._feed.finish(checks, f"{verdict}: {len(checks)} checks, {len(checks) - failed} passed, {failed} failed")

    def close(self) -> None:
        self.server.stop()

    # --------------------------------------------------------------------------- the simulator
    def sim_runner(self, speed: float = 1.0, step_ticks: int = 10, source: str = "hil sim") -> Any:
        """A runner for :func:`hil.sim.simulate_program`: paced at ``speed`` × real time, feeding the view."""
        if not (speed >= 0 and np.isfinite(speed)):
            raise ValueError("speed must be a finite number >= 0")

        def run(controller: Any, seconds: float, inputs: Any, ctx: Any) -> Any:
            plan, decoder = plan_for(ctx.robot, ctx.table, controller.axes, source, step_ticks)
            feed = self.attach(plan)
            tracker = TableTracker(ctx.table, ctx.cycles, plan.labels) if ctx.table is not None else None
            units = np.ones(len(plan.axes))
            feed.set_status(state="running")
            wall0, tick0, sp = time.monotonic(), controller.tick, controller.servo_period
            steps = controller.run_stepwise(seconds, inputs, step_ticks=step_ticks)
            while True:
                try:
                    tick = next(steps)
                except StopIteration as end:
                    trace = end.value
                    break
                units = np.array([controller.param("UNITS", a) for a in plan.axes])
                _sample(feed, tracker, decoder, controller, plan.axes, units, tick)
                if speed > 0:
                    lag = wall0 + (tick - tick0) * sp / speed - time.monotonic()
                    if lag > 0:
                        time.sleep(lag)
            _sample(feed, tracker, decoder, controller, plan.axes, units, controller.tick)
            if tracker is not None:
                feed.set_check(tracker.finish())
            feed.set_status(state=f"run ended ({trace.stop_reason}); validating")
            return trace

        return run


def _sample(feed: LiveFeed, tracker: TableTracker | None, decoder: FootDecoder, controller: Any,
            axes: tuple[int, ...], units: np.ndarray, tick: int) -> None:
    pos = np.array([[controller.dpos(a) for a in axes]]) * units
    ticks = np.array([tick], dtype=np.int64)
    planned = None
    if tracker is not None:
        feed.set_check(tracker.observe(ticks, pos))
        planned = tracker.planned(ticks)
    feed.push(ticks, pos, planned=planned, feet={k: v for k, v in decoder.feet(pos).items()})
