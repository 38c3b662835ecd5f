"""The live page: one Bokeh document per browser session, fed from a :class:`~hil.live.feed.LiveFeed`.

Every :data:`FRAME_MS` the session's callback takes the samples it has not shown yet (at most one
window of them: a session that fell behind skips frames, the run never waits) and streams them into
its data sources with a rolling window.  Pause stops the streaming for this page only; the save
button asks the server (``/export.csv``, ``/export.png``) for the window shown, with the axes chosen.
"""

from __future__ import annotations

import html
from typing import Any

from .feed import LiveCheck, LiveFeed

__all__ = ["FRAME_MS", "build_document"]

#: Milliseconds between frames (10 frames a second).
FRAME_MS = 100
#: Frames between refreshes of the status line (simulated time) when nothing else changed.
STATUS_EVERY = 3
_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
           "#bcbd22", "#17becf")

_SAVE_JS = """
const t0 = pos.x_range.start, t1 = pos.x_range.end;
const axes = pick.active.join(',');
for (const ext of ['csv', 'png']) {
  const a = document.createElement('a');
  a.href = `/export.${ext}?t0=${t0}&t1=${t1}&axes=${axes}`;
  a.download = `zmc-gait-live.${ext}`;
  document.body.appendChild(a); a.click(); a.remove();
}
"""


def _color(i: int) -> str:
    return _COLORS[i % len(_COLORS)]


def checks_html(checks: list[LiveCheck]) -> str:
    """The checks as an HTML table (state coloured; detail escaped)."""
    colour = {"pass": "#1a7f37", "fail": "#cf222e", "pending": "#6e7781"}
    rows = "".join(
        f'<tr class="check check-{c.state}" data-name="{html.escape(c.name)}">'
        f'<td>{html.escape(c.name)}</td><td style="color:{colour.get(c.state, "#000")};font-weight:bold">'
        f'{c.state.upper()}</td><td>{"" if c.tick is None else c.tick}</td><td>{html.escape(c.detail)}</td></tr>'
        for c in checks)
    return ('<table class="checks" style="border-collapse:collapse;font:13px monospace">'
            '<tr><th align="left">check</th><th align="left">state</th><th align="left">tick</th>'
            f'<th align="left">detail</th></tr>{rows}</table>')


def status_html(status: dict[str, Any], dropped: int) -> str:
    """The status line: state, simulated time, link, dropped frames, the final summary."""
    parts = [f'<b id="state">{html.escape(str(status.get("state", "")))}</b>',
             f'simulated time <span id="simtime">{float(status.get("time_s", 0.0)):.3f}</span> s']
    if status.get("link"):
        parts.append(f'link: <span id="link">{html.escape(str(status["link"]))}</span>')
    if dropped:
        parts.append(f"{dropped} samples skipped by this page (it fell behind)")
    if status.get("summary"):
        parts.append(f'<span id="summary">{html.escape(str(status["summary"]))}</span>')
    return " &nbsp;·&nbsp; ".join(parts)


class _Page:
    """The models of one session's document and its frame callback."""

    def __init__(self, doc: Any, feed: LiveFeed, window_s: float) -> None:
        from bokeh.layouts import column, row
        from bokeh.models import Button, CheckboxGroup, ColumnDataSource, CustomJS, Div, Toggle
        from bokeh.plotting import figure

        self.doc, self.feed = doc, feed
        plan = feed.plan
        n = len(plan.axes)
        self.window = max(1, int(round(window_s / (plan.servo_period * plan.sample_ticks))))
        self.seq = max(0, feed.seq - self.window)
        self.version = -1
        cols: dict[str, list] = {"t": []}
        for i in range(n):
            cols.update({f"a{i}": [], f"p{i}": [], f"e{i}": []})
        self.src = ColumnDataSource(cols, name="positions")
        self.pos = figure(title="axis position: replayed (line) over planned (wide pale band), pulses", height=320,
                          sizing_mode="stretch_width", x_axis_label="simulated time, s", y_axis_label="pulses",
                          output_backend="canvas")
        self.pos.x_range.follow, self.pos.x_range.follow_interval = "end", window_s
        self.err = figure(title=self._error_title(), height=220, sizing_mode="stretch_width",
                          x_range=self.pos.x_range, x_axis_label="simulated time, s", y_axis_label="pulses")
        self.lines: list[list[Any]] = []
        for i, label in enumerate(plan.labels):
            c = _color(i)
            p = self.pos.line("t", f"p{i}", source=self.src, color=c, line_width=6, line_alpha=0.25)
            a = self.pos.line("t", f"a{i}", source=self.src, color=c, legend_label=label)
            e = self.err.line("t", f"e{i}", source=self.src, color=c)
            self.lines.append([a, p, e])
        self.pos.legend.click_policy = "hide"
        self.pos.legend.label_text_font_size = "9pt"
        self.feet_fig = figure(title="foot path per leg: replayed (solid) over planned (dashed), mm",
                               height=320, width=420, match_aspect=True, x_axis_label="x, mm",
                               y_axis_label="y, mm")
        self.feet_src: dict[str, Any] = {}
        planned = {name: (x, y) for name, x, y in plan.planned_feet}
        for j, (name, _, _) in enumerate(plan.legs):
            c = _color(j)
            if name in planned:
                self.feet_fig.line(list(planned[name][0]), list(planned[name][1]), color=c, line_dash="dashed")
            s = ColumnDataSource({"x": [], "y": []})
            self.feet_fig.line("x", "y", source=s, color=c, legend_label=name)
            self.feet_src[name] = s
        labels = list(plan.labels)
        self.pick = CheckboxGroup(labels=labels, active=list(range(n)), name="axes")
        self.pick.on_change("active", self._on_pick)
        self.pause = Toggle(label="Pause view", button_type="default", name="pause")
        self.pause.on_change("active", self._on_pause)
        save = Button(label="Save window (CSV + PNG)", name="save")
        save.js_on_click(CustomJS(args={"pos": self.pos, "pick": self.pick}, code=_SAVE_JS))
        self.status = Div(text="", name="status", height=24, sizing_mode="stretch_width")
        self.checks = Div(text="", name="checks")
        head = Div(text=f"<h3 style='margin:4px 0'>zmc-gait live · {html.escape(plan.source)}</h3>")
        side = column(self.pause, save, Div(text="<b>axes</b>"), self.pick, width=220)
        doc.add_root(column(head, self.status, row(column(self.pos, self.err, sizing_mode="stretch_width"),
                                                    side, sizing_mode="stretch_width"),
                            row(self.feet_fig, self.checks), sizing_mode="stretch_width"))
        doc.title = "zmc-gait live"
        self.dropped = 0
        self.frames = 0
        self.frame()
        doc.add_periodic_callback(self.frame, FRAME_MS)

    def _error_title(self) -> str:
        return ("following error DPOS - MPOS, pulses" if self.feed.since(self.feed.seq).mpos is not None
                else "replayed - planned, pulses (this controller reports no MPOS)")

    def _on_pick(self, attr: str, old: list[int], new: list[int]) -> None:
        for i, group in enumerate(self.lines):
            for r in group:
                r.visible = i in new

    def _on_pause(self, attr: str, old: bool, new: bool) -> None:
        self.pause.label = "Resume view" if new else "Pause view"
        if not new:  # resume at the newest window: what was missed while paused is dropped, not replayed
            self.seq = max(self.seq, self.feed.seq - self.window)

    def frame(self) -> None:
        """Stream what is new (skipped while paused); refresh status and checks when they changed."""
        snap = self.feed.since(self.seq, limit=self.window)
        if not self.pause.active and snap.ticks.size:
            self.dropped += snap.dropped
            t = (snap.ticks * self.feed.plan.servo_period).tolist()
            new: dict[str, list] = {"t": t}
            err = (snap.pos - snap.mpos) if snap.mpos is not None else (snap.pos - snap.planned)
            for i in range(snap.pos.shape[1]):
                new[f"a{i}"] = snap.pos[:, i].tolist()
                new[f"p{i}"] = snap.planned[:, i].tolist()
                new[f"e{i}"] = err[:, i].tolist()
            self.src.stream(new, rollover=self.window)
            for name, (x, y) in snap.feet.items():
                if name in self.feet_src:
                    self.feet_src[name].stream({"x": x.tolist(), "y": y.tolist()}, rollover=self.window)
            self.seq = snap.seq
        st = snap.status
        self.frames += 1
        if st["version"] != self.version or (not self.pause.active and self.frames % STATUS_EVERY == 0):
            self.status.text = status_html(st, self.dropped)  # a Div change re-lays the page: not every frame
        if st["version"] != self.version:
            self.version = st["version"]
            shown = st["final"] if st["final"] is not None else st["checks"]
            self.checks.text = ("<b>final report</b>" if st["final"] is not None else "<b>checks so far</b>") + \
                checks_html(shown)


def build_document(doc: Any, feed_of: Any, window_s: float) -> None:
    """Fill a session's document; ``feed_of()`` gives the feed, or None while the program still loads."""
    from bokeh.models import Div

    feed = feed_of()
    if feed is not None:
        _Page(doc, feed, window_s)
        return
    wait = Div(text="waiting for the program to load ...", name="status")
    doc.add_root(wait)

    def poll() -> None:
        f = feed_of()
        if f is not None:
            doc.remove_periodic_callback(cb)
            doc.clear()
            _Page(doc, f, window_s)

    cb = doc.add_periodic_callback(poll, FRAME_MS)
