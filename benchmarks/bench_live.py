"""Benchmark: what the live view costs the simulator (run by hand from the repository root).

    python benchmarks/bench_live.py [--cycles 60] [--repeat 5]

Generates the 8-axis 1 ms trot with ``--cycles N`` and replays it with ``hil.sim.simulate_program``
three ways, best of ``--repeat`` interleaved runs each, in this process:

* ``plain``: the ordinary run (the baseline);
* ``live, nobody watching``: ``--live`` at ``--speed 0`` (as fast as it can), the web server running,
  no browser connected -- the case the target is set for (ratio plain / live >= 0.5);
* ``live, one page open``: the same with a page's frame callback pulling every 100 ms, done here by a
  reader thread that calls ``LiveFeed.since`` like a session (no browser in a benchmark);
* ``live, paced mode unpaced``: the stepwise run that ``--speed`` > 0 uses (a sample every 10 ticks,
  every tick simulated), with no sleeping: the fastest ``--speed`` the view can keep up with.

Prints wall seconds, simulated seconds per wall second and the ratio against ``plain``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from timing import best_of  # noqa: E402  benchmarks/timing.py
from codegen.program import render  # noqa: E402
from codegen.fileio import atomic_write_many  # noqa: E402
from codegen.motion.gait import get_gait  # noqa: E402
from codegen.model.robot import default_robot  # noqa: E402
from codegen.motion.trajectory import TrajectoryParams  # noqa: E402
from hil.live.session import LiveSession  # noqa: E402
from hil.sim import simulate_program  # noqa: E402


def _program(folder: Path, cycles: int) -> Path:
    robot = default_robot()
    prog = render.generate(robot, "quintic", TrajectoryParams(h1=robot.leg.h1), get_gait("trot"),
                           template="trot", cycles=cycles)
    path = folder / "trot.bas"
    atomic_write_many(prog.files(path))
    return path


def _reader(session: LiveSession, stop: threading.Event) -> None:
    seq = 0
    while not stop.is_set():
        feed = session.feed
        if feed is not None:
            seq = feed.since(seq, limit=500).seq
        time.sleep(0.1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, default=60)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        prog = _program(Path(tmp), args.cycles)
        session = LiveSession(port=0)
        session.start()
        plain = lambda: simulate_program(prog)  # noqa: E731
        live = lambda: simulate_program(prog, runner=session.sim_runner(speed=0))  # noqa: E731

        def watched() -> object:
            stop = threading.Event()
            t = threading.Thread(target=_reader, args=(session, stop), daemon=True)
            t.start()
            try:
                return live()
            finally:
                stop.set()
                t.join()

        stepwise = lambda: simulate_program(prog, runner=session.sim_runner(speed=1e9))  # noqa: E731
        runs = (("plain", plain), ("live, nobody watching", live), ("live, one page open", watched),
                ("live, paced mode unpaced", stepwise))
        results: dict[str, list[float]] = {name: [] for name, _ in runs}
        sim_s = 0.0
        for _ in range(args.repeat):
            for name, fn in runs:
                wall, res = best_of(fn, 1)
                assert res.report.passed, res.report
                results[name].append(wall)
                sim_s = res.trace.ticks[-1] * res.trace.servo_period
        session.close()
    base = min(results["plain"])
    print(f"8-axis 1 ms trot, {args.cycles} cycles, {sim_s:.1f} s simulated, best of {args.repeat}")
    for name, walls in results.items():
        w = min(walls)
        print(f"  {name:24s} {w:7.3f} s wall  {sim_s / w:8.0f}x real time  ratio {base / w:5.2f}")


if __name__ == "__main__":
    main()
