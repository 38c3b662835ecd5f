"""Benchmark (by hand): ZGL/1 upload throughput as a fraction of the line's capacity.

    python benchmarks/bench_link.py [--baud 115200] [--transport pty|zmcsim] [--dt 0.01 0.001]

The simulated controller paces its bytes at the line rate in both directions (10 bits per
byte, so capacity = baud / 10 bytes per second) on a real pseudo-terminal; the program is the
generated trot. For each program it uploads with the sliding window (default 16 frames) and
with stop-and-wait (window 1) in the same run, each with whole program lines packed into
frames of up to 480 bytes (the default) and with one program line per frame (the classic
line-by-line download), and prints:

  transfer  payload bytes / (first data frame .. last ACK) / capacity
  overall   payload bytes / (hello .. commit reply, including the controller compiling) / capacity
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from codegen.motion.gait import get_gait  # noqa: E402
from codegen.program.render import generate  # noqa: E402
from codegen.model.robot import default_robot  # noqa: E402
from codegen.motion.trajectory import TrajectoryParams  # noqa: E402
from hil.link import sim  # noqa: E402
from hil.link.client import LinkClient  # noqa: E402
from hil.link.server import LinkServer, PtyServer  # noqa: E402


def program(dt: float) -> bytes:
    robot = default_robot()
    return generate(robot, "quintic", TrajectoryParams(h1=robot.leg.h1), get_gait("trot"), dt=dt).bas.encode()


def bench(data: bytes, baud: int, window: int, transport: str, pack: bool) -> tuple[float, float, float]:
    server = LinkServer()
    if transport == "pty":
        ep = PtyServer(server, baud=baud).start()
        url = ep.device
    else:
        name = f"bench{window}{time.monotonic_ns()}"
        ep = sim.create(name, baud=baud)
        url = f"zmcsim://{name}"
    try:
        with LinkClient(url, baud=baud, timeout=0.5) as link:
            r = link.upload(data, window=window, pack_lines=pack)
    finally:
        ep.stop()
    cap = baud / 10.0
    return r.bytes / r.transfer_seconds / cap, r.bytes / r.seconds / cap, r.transfer_seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baud", type=int, default=115200)
    ap.add_argument("--transport", choices=["pty", "zmcsim"], default="pty")
    ap.add_argument("--dt", type=float, nargs="+", default=[0.01, 0.001])
    ap.add_argument("--window", type=int, default=16)
    a = ap.parse_args()
    print(f"line {a.baud} baud = {a.baud / 10:.0f} B/s capacity, transport {a.transport}")
    print(f"{'program':<24}{'bytes':>8}{'lines':>7}  {'mode':<30}{'transfer':>9}{'overall':>9}{'seconds':>9}")
    for dt in a.dt:
        data = program(dt)
        nlines = data.count(b"\n")
        modes = ((a.window, True, f"window {a.window}"), (1, True, "stop-and-wait"),
                 (a.window, False, f"window {a.window}, 1 line/frame"), (1, False, "stop-and-wait, 1 line/frame"))
        for w, pack, label in modes:
            tr, ov, secs = bench(data, a.baud, w, a.transport, pack)
            print(f"{'trot dt=' + str(dt) + ' s':<24}{len(data):>8}{nlines:>7}  {label:<30}"
                  f"{tr:>9.3f}{ov:>9.3f}{secs:>9.2f}")


if __name__ == "__main__":
    main()
