"""The live view in a real browser (headless Chromium) while `hil sim --live` runs."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from conftest import run_cli
from live_support import JS_CHECKS, JS_LAST_TIME, LiveRun, chromium, need_browser, poll


@pytest.fixture(scope="module")
def trot(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("live")
    prog = out / "trot.bas"
    r = run_cli("generate", "-o", prog, "--cycles", "60")  # 61 s at 1x: still running while the page loads
    assert r.returncode == 0, r.stderr
    return prog


@pytest.fixture(scope="module")
def tampered(trot: Path) -> Path:
    """The trot with one TABLE value changed: the program plays another row on one axis."""
    out = trot.parent / "tampered"
    out.mkdir()
    text = trot.read_text()
    line = [ln for ln in text.splitlines() if ln.startswith("TABLE(")][1]  # rows a few ticks into the cycle
    head, first = line.split(",")[:2]
    bad = line.replace(f"{head},{first},", f"{head},{int(first) + 300},", 1)
    for suffix in (".pulses.csv", ".manifest.json"):
        (out / f"trot{suffix}").write_bytes(trot.with_name(f"trot{suffix}").read_bytes())
    (out / "trot.bas").write_text(text.replace(line, bad))
    return out / "trot.bas"


@pytest.fixture
def browser(tmp_path):
    need_browser()
    driver = chromium(tmp_path)
    driver.set_page_load_timeout(30)
    driver.set_script_timeout(60)  # a loaded CI machine renders slowly
    yield driver
    driver.quit()


def test_traces_grow_while_the_program_runs(trot, browser):
    run = LiveRun("hil", "sim", trot, "--live", "0", "--speed", "1")
    try:
        browser.get(run.url)
        first = poll(browser, JS_LAST_TIME, lambda v: v is not None and v > 0.3, 20)
        assert first is not None, "no samples on the page"
        time.sleep(1.5)
        later = browser.execute_script(JS_LAST_TIME)
        assert later > first + 0.5, (first, later)
        assert run.proc.poll() is None, "the run should still be going at 1x real time"
    finally:
        run.kill()


def test_an_injected_fault_shows_as_a_failed_check_while_it_runs(tampered, browser):
    run = LiveRun("hil", "sim", tampered, "--live", "0", "--speed", "1")
    try:
        browser.get(run.url)
        text = poll(browser, JS_CHECKS, lambda v: "check-fail" in (v or ""), 20)
        assert text is not None, "no failed check on the page"
        assert "table_tracking" in text and "axis" in text
        assert run.proc.poll() is None, "the failure must show while the program still runs"
    finally:
        run.kill()


def test_a_closed_page_does_not_stop_the_run(trot, browser):
    run = LiveRun("hil", "sim", trot, "--live", "0", "--speed", "8")
    browser.get(run.url)
    assert poll(browser, JS_LAST_TIME, lambda v: v is not None, 20) is not None
    browser.quit()
    code, out = run.wait(60)
    assert code == 0, "".join(run.stderr)
    assert "0 failed" in out


def test_the_final_report_stays_on_the_page_with_hold(trot, browser):
    run = LiveRun("hil", "sim", trot, "--live", "0", "--speed", "0", "--hold")
    try:
        assert poll_lines(run, "holding the page", 60)
        browser.get(run.url)
        text = poll(browser, JS_CHECKS, lambda v: "final report" in (v or ""), 20)
        assert text is not None and "check-fail" not in text and "segment_ends" in text
    finally:
        run.kill()


def poll_lines(run: LiveRun, needle: str, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if any(needle in line for line in run.stderr):
            return True
        time.sleep(0.1)
    return False
