"""The live view's parts without a browser: the feed, the live tracking check, the paced runner."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request

import numpy as np
import pytest

from codegen.program import render
from codegen.errors import ParameterError
from codegen.fileio import atomic_write_many
from codegen.motion.gait import get_gait
from codegen.model.robot import default_robot
from codegen.motion.trajectory import TrajectoryParams
from hil.live.feed import LiveFeed, LivePlan
from hil.live.server import parse_address, window_csv
from hil.live.session import LiveSession
from hil.live.tracker import TableTracker
from hil.sim import simulate_program
from hil.validate import locate_table

pytest.importorskip("bokeh")


@pytest.fixture(scope="module")
def trot(tmp_path_factory):
    robot = default_robot()
    prog = render.generate(robot, "quintic", TrajectoryParams(h1=robot.leg.h1), get_gait("trot"),
                           template="trot", cycles=2)
    path = tmp_path_factory.mktemp("live") / "trot.bas"
    atomic_write_many(prog.files(path))
    return path


@pytest.fixture(scope="module")
def full_run(trot):
    return simulate_program(trot, full_trace=True)


def _plan(n: int = 2) -> LivePlan:
    return LivePlan(tuple(range(n)), tuple(f"axis {i}" for i in range(n)), 0.001)


def test_a_reader_that_fell_behind_gets_the_newest_samples_and_the_count_it_missed():
    feed = LiveFeed(_plan(), capacity=100)
    for k in range(0, 250, 10):
        feed.push(np.arange(k, k + 10), np.ones((10, 2)) * k)
    snap = feed.since(0)
    assert snap.seq == 250 and snap.dropped == 150
    assert snap.ticks.tolist() == list(range(150, 250))


def test_a_reader_asking_for_a_window_skips_older_samples():
    feed = LiveFeed(_plan(), capacity=1000)
    feed.push(np.arange(300), np.zeros((300, 2)))
    snap = feed.since(0, limit=50)
    assert snap.ticks[0] == 250 and snap.dropped == 250


def test_the_producer_is_not_held_up_by_a_reader_holding_no_lock():
    feed = LiveFeed(_plan(), capacity=10)
    done = threading.Event()

    def produce():
        for k in range(10_000):
            feed.push(np.array([k]), np.zeros((1, 2)))
        done.set()

    t = threading.Thread(target=produce)
    t.start()
    t.join(10)
    assert done.is_set() and feed.seq == 10_000


def test_the_window_csv_holds_replayed_and_planned_columns_per_axis_number():
    feed = LiveFeed(LivePlan((3, 7), ("a", "b"), 0.001), capacity=100)
    feed.push(np.array([1000, 1010]), np.array([[1.0, 2.0], [3.0, 4.0]]), planned=np.array([[1.0, np.nan]] * 2))
    text = window_csv(feed, 0.0, 1.005, [1])
    assert text.splitlines() == ["time_s,tick,replayed_axis7,planned_axis7", "1,1000,2,"]


def _samples(run, every: int = 10):
    q = run.trace.pulses()[:, [list(range(run.trace.dpos.shape[1])).index(a) for a in run.table.axes]]
    ticks = run.trace.ticks
    keep = np.arange(0, ticks.size, every)
    return ticks[keep], q[keep]


def test_tracking_finds_the_table_start_the_validator_finds(full_run):
    tracker = TableTracker(full_run.table, full_run.cycles, tuple(map(str, full_run.table.axes)))
    ticks, q = _samples(full_run)
    tracker.observe(ticks, q)
    final = tracker.finish()
    q_all = full_run.trace.pulses()[:, list(full_run.table.axes)]
    assert final.state == "pass", final.detail
    assert final.tick == locate_table(q_all, full_run.table).t0


def test_tracking_fails_at_the_first_sample_of_a_changed_axis_naming_it(full_run):
    tracker = TableTracker(full_run.table, full_run.cycles, tuple(f"axis {a}" for a in full_run.table.axes))
    ticks, q = _samples(full_run)
    t0 = locate_table(full_run.trace.pulses()[:, list(full_run.table.axes)], full_run.table).t0
    q = q.copy()
    late = ticks > t0 + 200
    q[late, 4] += 1.0  # one pulse on axis 4 from 200 ticks into the table on
    check = tracker.observe(ticks, q)
    assert check.state == "fail"
    assert check.tick == int(ticks[late][0])
    assert "axis 4" in check.detail and "expected" in check.detail


def test_tracking_stays_pending_until_the_table_starts(full_run):
    tracker = TableTracker(full_run.table, full_run.cycles, ("x",) * len(full_run.table.axes))
    ticks, q = _samples(full_run)
    assert tracker.observe(ticks[:3], q[:3]).state == "pending"


@pytest.mark.parametrize("speed", [0.0, 500.0], ids=["at-once", "stepwise"])
def test_the_live_run_replays_the_same_trace_and_verdict_as_the_plain_run(trot, full_run, speed):
    session = LiveSession(port=0)
    session.start()
    try:
        live = simulate_program(trot, full_trace=True, runner=session.sim_runner(speed=speed))
    finally:
        session.close()
    assert live.report.passed == full_run.report.passed
    assert [(c.name, c.passed) for c in live.report.checks] == [(c.name, c.passed) for c in full_run.report.checks]
    np.testing.assert_array_equal(live.trace.ticks, full_run.trace.ticks)
    np.testing.assert_array_equal(live.trace.dpos, full_run.trace.dpos)


def test_a_stepwise_live_run_of_many_cycles_ends_where_the_plain_run_ends(tmp_path):
    robot = default_robot()
    prog = render.generate(robot, "quintic", TrajectoryParams(h1=robot.leg.h1), get_gait("trot"),
                           template="trot", cycles=40)
    path = tmp_path / "trot40.bas"
    atomic_write_many(prog.files(path))
    plain = simulate_program(path)
    session = LiveSession(port=0)
    session.start()
    try:
        live = simulate_program(path, runner=session.sim_runner(speed=1e3))
    finally:
        session.close()
    assert live.trace.ticks[-1] == plain.trace.ticks[-1]
    assert live.report.passed and plain.report.passed


def test_the_page_and_its_export_are_served_locally(trot):
    session = LiveSession(port=0)
    url = session.start()
    try:
        simulate_program(trot, runner=session.sim_runner(speed=0))
        page = urllib.request.urlopen(url, timeout=30).read().decode()
        assert "/static/js/bokeh" in page and "cdn." not in page  # BokehJS from this server, not a CDN
        png = urllib.request.urlopen(url + "export.png?t0=0&t1=5&axes=0,1", timeout=60).read()
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
    finally:
        session.close()


@pytest.mark.parametrize("text", ["99999", "host:", "x:1e3", ":-1"])
def test_a_bad_live_address_is_refused_naming_the_form(text):
    with pytest.raises(ParameterError, match=r"\[HOST:\]PORT"):
        parse_address(text)


def test_a_live_address_defaults_to_loopback():
    assert parse_address("0") == ("127.0.0.1", 0)
    assert parse_address("0.0.0.0:8000") == ("0.0.0.0", 8000)


def _export_rows(url: str) -> list[str]:
    """The held samples of axis 0 as CSV lines ([] while the run has not begun: HTTP 503)."""
    try:
        return urllib.request.urlopen(url + "export.csv?t0=0&t1=1e9&axes=0", timeout=30).read().decode().splitlines()
    except urllib.error.HTTPError as exc:
        if exc.code == 503:
            return []
        raise


def test_hil_serial_live_shows_the_samples_beside_the_local_replay(trot):
    from live_support import LiveRun

    serve = subprocess.Popen([sys.executable, "-c", "import cli; cli.entry()", "sim", "serve", "--tcp", "0"],
                             stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        port = serve.stdout.readline().strip()
        run = LiveRun("hil", "serial", trot, "--port", port, "--live", "0", "--hold", "--no-progress")
        try:
            end = time.monotonic() + 60
            while time.monotonic() < end and not any("holding the page" in ln for ln in run.stderr):
                time.sleep(0.2)
            rows = _export_rows(run.url)
            assert rows[0] == "time_s,tick,replayed_axis0,planned_axis0"
            assert len(rows) > 100
            sampled = [r.split(",") for r in rows[1:] if r.split(",")[3]]
            assert sampled and all(abs(float(a) - float(b)) < 1e-3 for _, _, a, b in sampled)  # ?*DPOS prints 4 decimals
        finally:
            run.kill()
    finally:
        serve.kill()
        serve.communicate(timeout=10)


def test_sim_serve_live_shows_the_served_controller(trot):
    from live_support import LiveRun

    run = LiveRun("sim", "serve", "--tcp", "0", "--program", trot, "--run", "--live", "0")
    try:
        end = time.monotonic() + 30
        rows = []
        while time.monotonic() < end and len(rows) < 20:
            rows = _export_rows(run.url)
            time.sleep(0.2)
        assert len(rows) >= 20
        ticks = [int(r.split(",")[1]) for r in rows[1:]]
        assert ticks == sorted(ticks)
    finally:
        run.kill()
