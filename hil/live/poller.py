"""Live samples of a controller someone else drives: ``sim serve`` (the served simulator) and the
DPOS samples ``hil serial`` takes from a controller over a link.

:class:`ServedPoller` reads the served controller's DPOS every :data:`POLL_S` seconds on its own
thread, under the server's lock, without advancing its time (the transports do that).  A reset (a
new upload) starts the controller's clock again; the view's time goes on (an offset is added).
:class:`LinkSamples` takes the samples a link client read anyway (``on_sample``) and shows them with
the live local replay's positions as the plan.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from .feed import LiveCheck, LiveFeed
from .session import LiveSession, plan_for

__all__ = ["LinkSamples", "POLL_S", "ServedPoller", "link_view"]

#: Seconds between two reads of a served controller.
POLL_S = 0.02


class ServedPoller:
    """Feeds ``session`` from the controller of a :class:`hil.link.server.LinkServer` (see module)."""

    def __init__(self, session: LiveSession, server: Any, robot: Any, source: str = "sim serve") -> None:
        self.session, self.server, self.robot = session, server, robot
        ctl = server.c
        plan, self.decoder = plan_for(robot, None, ctl.axes, source, step_ticks=max(1, int(POLL_S / ctl.servo_period)))
        self.feed: LiveFeed = session.attach(plan)
        self._stop = threading.Event()
        self._offset = 0
        self._last: int | None = None
        self._thread = threading.Thread(target=self._loop, name="zmc-gait-live-poll", daemon=True)

    def start(self) -> "ServedPoller":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)

    def poll_once(self) -> None:
        """Read the served controller once and push a sample if its time moved."""
        axes = self.feed.plan.axes
        with self.server.lock:
            c = self.server.c
            tick = int(c.tick)
            pos = [c.dpos(a) * c.param("UNITS", a) for a in axes]
            state = "running" if c.running else "idle"
            err = getattr(self.server, "task_error", None)
        if self._last is not None and tick + self._offset < self._last:
            self._offset = self._last  # the controller was reset: keep the view's time going
        t = tick + self._offset
        if t != self._last:
            p = np.array([pos])
            self.feed.push(np.array([t]), p, feet=self.decoder.feet(p))
            self._last = t
        self.feed.set_status(state=state, link=err or "serving")
        if err:
            self.feed.set_check(LiveCheck("program", "fail", err))

    def _loop(self) -> None:
        while not self._stop.wait(POLL_S):
            try:
                self.poll_once()
            except Exception as exc:  # noqa: BLE001 - a view must never take the server down
                self.feed.set_status(state="view error", link=f"{type(exc).__name__}: {str(exc)[:120]}")


class LinkSamples:
    """Shows the DPOS samples a link client takes (``hil serial``), the live local replay as the plan."""

    def __init__(self, session: LiveSession, robot: Any, table: Any, n_axes: int, source: str) -> None:
        plan, self.decoder = plan_for(robot, table, n_axes, source, step_ticks=1)
        self.feed = session.attach(plan)
        self.feed.set_status(state="uploading", link="connecting")

    def sample(self, tick: int, dpos: Any, replayed: Any, link: str) -> None:
        """One sample: ``tick`` (controller, or the matched replay tick), DPOS of every axis (indexed by
        axis number), the local replay's DPOS at that tick (or None); ``link`` the link's state."""
        axes = self.feed.plan.axes
        p = np.array([[dpos[a] if a < len(dpos) else np.nan for a in axes]], dtype=np.float64)
        pl = None
        if replayed is not None:
            pl = np.array([[replayed[a] if a < len(replayed) else np.nan for a in axes]], dtype=np.float64)
        self.feed.push(np.array([int(tick)]), p, planned=pl, feet=self.decoder.feet(np.nan_to_num(p)))
        self.feed.set_status(state="sampling", link=link)


def link_view(session: LiveSession, program: Any, pulses: Any, robot: Any, source: str) -> LinkSamples:
    """The live view of ``hil serial PROGRAM``: the program's table (if any) gives the axes and feet."""
    from codegen.model.robotfile import robot_for
    from codegen.program.bundle import load_bundle

    bundle = load_bundle(program, pulses_path=pulses, check_program_hash=False)
    robot = robot_for(robot, bundle.manifest)
    table = bundle.table
    n = max((m.axis for m in robot.motors), default=0) + 1
    return LinkSamples(session, robot, table, n, source)
