"""Benchmark (by hand): the Modbus TCP server's round trips with and without hostile company.

    python benchmarks/bench_modbus_tcp.py [--requests 2000]

One client reads one holding register ``--requests`` times, one request in flight (pymodbus'
own ModbusTcpClient), first alone (the baseline), then in the same run while (a) a client that
floods requests and never reads its replies and (b) 500 idle connections are open. Prints the
round trips per second of each and the ratio to the baseline: the server's fairness in figures.
"""

from __future__ import annotations

import argparse
import socket
import struct
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hil.link.modbus_tcp import ModbusTcpServer  # noqa: E402
from hil.link.server import LinkServer  # noqa: E402


def round_trips(port: int, n: int) -> float:
    """Round trips per second of ``n`` single-register reads."""
    from pymodbus.client import ModbusTcpClient

    client = ModbusTcpClient("127.0.0.1", port=port, timeout=2.0, retries=0)
    assert client.connect()
    try:
        t0 = time.perf_counter()
        for _ in range(n):
            assert not client.read_holding_registers(0, count=1, device_id=1).isError()
        return n / (time.perf_counter() - t0)
    finally:
        client.close()


def hog(port: int) -> socket.socket:
    """A client that sends a burst of 125-register reads and never reads a reply."""
    s = socket.create_connection(("127.0.0.1", port))
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    s.setblocking(False)
    burst = b"".join(struct.pack(">HHHBBHH", i & 0xFFFF, 0, 6, 1, 3, 0, 125) for i in range(50000))
    sent, deadline = 0, time.monotonic() + 2.0
    while sent < len(burst) and time.monotonic() < deadline:
        try:
            sent += s.send(burst[sent:])
        except BlockingIOError:
            time.sleep(0.01)
    return s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--requests", type=int, default=2000)
    n = ap.parse_args().requests
    with ModbusTcpServer(LinkServer(), max_clients=1000).start() as ep:
        base = round_trips(ep.port, n)
        h = hog(ep.port)
        with_hog = round_trips(ep.port, n)
        idle = [socket.create_connection(("127.0.0.1", ep.port)) for _ in range(500)]
        crowded = round_trips(ep.port, n)
        for s in [h, *idle]:
            s.close()
        assert ep.alive
    print(f"{'clients':<44}{'round trips/s':>14}{'x alone':>9}")
    for name, v in (("one client alone (baseline)", base), ("with a client that never reads", with_hog),
                    ("... and 500 idle connections", crowded)):
        print(f"{name:<44}{v:>14,.0f}{v / base:>9.2f}")


if __name__ == "__main__":
    main()
