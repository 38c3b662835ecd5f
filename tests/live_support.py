"""Helpers of the live-view tests: a `hil sim --live` run in a subprocess, and headless Chromium."""

from __future__ import annotations

import os
import queue
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")


def need_browser() -> None:
    """Skip without Chromium/ChromeDriver/selenium outside CI; in CI their absence is a failure."""
    missing = [name for name, ok in (("chromium", CHROMIUM), ("chromedriver", CHROMEDRIVER)) if not ok]
    try:
        import selenium  # noqa: F401
    except ImportError:
        missing.append("selenium")
    if missing:
        if os.environ.get("CI"):
            pytest.fail(f"CI must have {', '.join(missing)} (.ci/run installs Debian's chromium and chromium-driver)")
        pytest.skip(f"needs {', '.join(missing)}")


class LiveRun:
    """``zmc-gait ARGS...`` (with ``--live``) in a subprocess; ``url`` once it listens."""

    def __init__(self, *args: str | Path, cwd: Path | None = None) -> None:
        self.proc = subprocess.Popen([sys.executable, "-c", "import cli; cli.entry()", *map(str, args)],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cwd)
        self.lines: queue.Queue[str] = queue.Queue()
        self.stderr: list[str] = []
        threading.Thread(target=self._drain, daemon=True).start()
        self.url = self._wait_url(30.0)

    def _drain(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.stderr.append(line)
            self.lines.put(line)

    def _wait_url(self, timeout: float) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                if self.proc.poll() is not None:
                    break
                continue
            if line.startswith("live view: http"):
                return line.split(": ", 1)[1].strip()
        self.kill()
        raise AssertionError(f"no live view URL; stderr: {''.join(self.stderr)[-2000:]}")

    def wait(self, timeout: float = 60.0) -> tuple[int, str]:
        out, _ = self.proc.communicate(timeout=timeout)
        return self.proc.returncode, out

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate(timeout=10)


def chromium(tmp: Path):
    """A headless Chromium driven by selenium (Debian's chromium and chromedriver; no network)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--disable-quic", f"--user-data-dir={tmp / 'chromium-profile'}", "--window-size=1400,1000"):
        opts.add_argument(flag)
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)


JS_LAST_TIME = """
const d = window.Bokeh && Bokeh.documents && Bokeh.documents[0];
const s = d && d.get_model_by_name('positions');
if (!s || s.data.t.length === 0) return null;
return s.data.t[s.data.t.length - 1];
"""
JS_CHECKS = """
const d = window.Bokeh && Bokeh.documents && Bokeh.documents[0];
const c = d && d.get_model_by_name('checks');
return c ? c.text : '';
"""


def poll(driver, script: str, until, timeout: float):
    """Run ``script`` in the page until ``until(value)``; the last value (None on time-out)."""
    end = time.monotonic() + timeout
    value = None
    while time.monotonic() < end:
        value = driver.execute_script(script)
        if until(value):
            return value
        time.sleep(0.1)
    return None
