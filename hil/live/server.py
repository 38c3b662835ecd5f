"""The live view's web server: a Bokeh server on its own thread and event loop, local by default.

BokehJS is served by the server itself (no asset from the network: benches are often offline).
``/export.csv`` and ``/export.png`` return the held samples of a time window (``t0``, ``t1`` in
simulated seconds) for the chosen axes (``axes=0,2,5``, column indexes): the page's save button.
The server never waits for a browser: a slow page skips frames (:mod:`hil.live.page`), a closed one
is dropped by Bokeh when its session expires.
"""

from __future__ import annotations

import asyncio
import io
import logging
import threading
from functools import partial
from typing import Any, Callable

import numpy as np

from codegen.errors import ParameterError

from .feed import LiveFeed

__all__ = ["LiveServer", "parse_address", "window_csv", "window_png"]

#: Seconds :meth:`LiveServer.start` waits for the server thread to listen.
START_TIMEOUT_S = 20.0


def parse_address(text: str) -> tuple[str, int]:
    """``[HOST:]PORT`` to ``(host, port)``; host defaults to 127.0.0.1, port 0 picks a free one."""
    host, _, port = text.rpartition(":")
    host = host.strip("[]") or "127.0.0.1"
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ParameterError(f"--live must be [HOST:]PORT with PORT an integer in 0..65535 (0 picks a free "
                             f"port), got {text[:60]!r}")
    return host, int(port)


def window_csv(feed: LiveFeed, t0: float, t1: float, axes: list[int]) -> str:
    """The window's samples as CSV: ``time_s, tick``, then per chosen column the replayed and planned
    positions (and MPOS where the controller reports it), pulses; an empty cell is no value."""
    snap = feed.window(t0, t1)
    header, cols = ["time_s", "tick"], [snap.ticks * feed.plan.servo_period, snap.ticks.astype(np.float64)]
    for i in axes:
        a = feed.plan.axes[i]
        header += [f"replayed_axis{a}", f"planned_axis{a}"]
        cols += [snap.pos[:, i], snap.planned[:, i]]
        if snap.mpos is not None:
            header.append(f"mpos_axis{a}")
            cols.append(snap.mpos[:, i])
    lines = [",".join(header)]
    for r in np.column_stack(cols).tolist() if snap.ticks.size else []:
        lines.append(",".join("" if v != v else f"{v:.9g}" for v in r))
    return "\n".join(lines) + "\n"


def window_png(feed: LiveFeed, t0: float, t1: float, axes: list[int]) -> bytes:
    """The window drawn with matplotlib (positions, deviation, foot paths) as PNG bytes."""
    from matplotlib.figure import Figure

    snap = feed.window(t0, t1)
    t = snap.ticks * feed.plan.servo_period
    fig = Figure(figsize=(11, 7), dpi=100, layout="constrained")
    ax1, ax2 = fig.add_subplot(2, 2, (1, 2)), fig.add_subplot(2, 2, 3)
    ax3 = fig.add_subplot(2, 2, 4)
    for i in axes:
        line, = ax1.plot(t, snap.pos[:, i], label=feed.plan.labels[i])
        ax1.plot(t, snap.planned[:, i], "--", color=line.get_color(), linewidth=0.8)
        err = snap.pos[:, i] - (snap.mpos[:, i] if snap.mpos is not None else snap.planned[:, i])
        ax2.plot(t, err, color=line.get_color())
    ax1.set(title="axis position: replayed (solid), planned (dashed)", xlabel="simulated time, s", ylabel="pulses")
    if axes:
        ax1.legend(fontsize=7, ncol=4)
    ax2.set(title="DPOS - MPOS" if snap.mpos is not None else "replayed - planned", xlabel="simulated time, s",
            ylabel="pulses")
    planned = {name: (x, y) for name, x, y in feed.plan.planned_feet}
    for name, (x, y) in snap.feet.items():
        line, = ax3.plot(x, y, label=name)
        if name in planned:
            ax3.plot(planned[name][0], planned[name][1], "--", color=line.get_color(), linewidth=0.8)
    ax3.set(title="foot path: replayed (solid), planned (dashed)", xlabel="x, mm", ylabel="y, mm")
    ax3.set_aspect("equal", adjustable="datalim")
    if snap.feet:
        ax3.legend(fontsize=7)
    fig.suptitle(f"zmc-gait live · {feed.plan.source} · {t0:.3f}-{t1:.3f} s")
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def _export_handler(feed_of: Callable[[], LiveFeed | None]) -> Any:
    from tornado.web import RequestHandler

    class ExportHandler(RequestHandler):
        def get(self, ext: str) -> None:
            feed = feed_of()
            if feed is None:
                self.set_status(503)
                self.finish("no run yet")
                return
            try:
                t0 = float(self.get_argument("t0", "0"))
                t1 = float(self.get_argument("t1", "1e18"))
                text = self.get_argument("axes", "")
                axes = [int(a) for a in text.split(",") if a != ""]
                if any(not 0 <= a < len(feed.plan.axes) for a in axes) or not np.isfinite([t0]).all():
                    raise ValueError
            except ValueError:
                self.set_status(400)
                self.finish("t0, t1 must be numbers (s), axes column indexes 0..n-1 separated by commas")
                return
            if ext == "csv":
                self.set_header("Content-Type", "text/csv; charset=utf-8")
                body: Any = window_csv(feed, t0, t1, axes)
            else:
                self.set_header("Content-Type", "image/png")
                body = window_png(feed, t0, t1, axes)
            self.set_header("Content-Disposition", f'attachment; filename="zmc-gait-live.{ext}"')
            self.finish(body)

    return ExportHandler


class LiveServer:
    """A Bokeh server for the live page on a background thread (see the module docstring).

    Args:
        feed_of: gives the current feed (None until the program has loaded).
        host, port: where to listen (port 0 picks a free port).
        window_s: seconds of simulated time each page shows.
    """

    def __init__(self, feed_of: Callable[[], LiveFeed | None], host: str = "127.0.0.1", port: int = 0,
                 window_s: float = 5.0) -> None:
        self.feed_of, self.host, self.port, self.window_s = feed_of, host, port, window_s
        self.url: str | None = None
        self._loop: Any = None
        self._error: BaseException | None = None
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="zmc-gait-live", daemon=True)

    def start(self) -> str:
        """Start listening; the page's URL.  Raises :class:`ParameterError` if it cannot listen."""
        for name in ("bokeh", "tornado"):
            logging.getLogger(name).setLevel(logging.ERROR)  # the library never prints
        self._thread.start()
        if not self._ready.wait(START_TIMEOUT_S):
            raise ParameterError(f"--live: the web server did not start within {START_TIMEOUT_S:g} s")
        if self._error is not None:
            raise ParameterError(f"--live {self.host}:{self.port}: cannot listen there "
                                 f"({self._error.__class__.__name__}: {str(self._error)[:120]}); "
                                 f"choose another port, or 0 for a free one")
        assert self.url is not None
        return self.url

    def _serve(self) -> None:
        try:
            asyncio.set_event_loop(asyncio.new_event_loop())
            from bokeh.application import Application
            from bokeh.application.handlers.function import FunctionHandler
            from bokeh.server.server import BaseServer
            from bokeh.server.tornado import BokehTornado
            from bokeh.server.util import bind_sockets
            from tornado.httpserver import HTTPServer
            from tornado.ioloop import IOLoop

            from .page import build_document

            sockets, port = bind_sockets(self.host, self.port)
            hostport = f"[{self.host}]:{port}" if ":" in self.host else f"{self.host}:{port}"
            origins = sorted({hostport, f"localhost:{port}", f"127.0.0.1:{port}"})
            app = Application(FunctionHandler(partial(build_document, feed_of=self.feed_of,
                                                      window_s=self.window_s)))
            tornado_app = BokehTornado({"/": app}, extra_websocket_origins=origins,
                                       extra_patterns=[(r"/export\.(csv|png)", _export_handler(self.feed_of))])
            http = HTTPServer(tornado_app)
            http.add_sockets(sockets)
            self._loop = IOLoop.current()
            BaseServer(self._loop, tornado_app, http).start()
            self.url = f"http://{hostport}/"
        except BaseException as exc:  # reported by start() as one line
            self._error = exc
            self._ready.set()
            return
        self._ready.set()
        self._loop.start()

    def stop(self) -> None:
        """Stop the server thread (bounded wait)."""
        if self._loop is not None:
            self._loop.add_callback(self._loop.stop)
            self._thread.join(5.0)
