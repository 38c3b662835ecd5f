"""Benchmark (by hand): the cost of the Zmotion Ethernet protocol layer of ``sim serve --zmotion-eth``.

    python benchmarks/bench_zmotion_eth.py [--calls 300] [--repeat 5]

Two ratios, each against a baseline measured in the same run:

* ``direct``: one ``ZMC_DirectCommand`` of 15 TABLE values (what ``upload --via zmotion`` sends
  to read the table back) answered through :class:`hil.link.zmotion_eth.EthSession` (frame parse,
  reply cache, reply build), against the same command run by ``LinkServer.online`` alone;
* ``checksum``: the ZAR text checksum (:func:`hil.link.zar.text_checksum`, numpy) of a 1 MiB
  program text, against the packer's byte loop written in plain Python.

No sockets and no vendor library: the real library's own waits (it polls) dominate any real
round trip and are not ours to measure here.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from timing import best_of  # noqa: E402  benchmarks/timing.py
from hil.link import zmotion_eth as ze  # noqa: E402
from hil.link.server import LinkServer  # noqa: E402
from hil.link.zar import text_checksum  # noqa: E402

COMMAND = "?" + " ".join(f"TABLE({i})" for i in range(15))


def _loop_checksum(text: bytes) -> int:
    h = 0
    for b in text:
        h = (h * 5 + (b - 256 if b > 127 else b)) & 0xFFFFFFFF
    return h


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--calls", type=int, default=300, help="commands per timing")
    ap.add_argument("--repeat", type=int, default=5, help="timings; the best is kept")
    a = ap.parse_args()
    link = LinkServer()
    service = ze.ZmotionEthService(link)
    session = service.session("udp")
    frames = [ze.vendor_request(ze.CMD_DIRECT, seq, COMMAND.encode() + b"\x00") for seq in range(a.calls)]

    def via_protocol() -> bytes:
        session.replies.clear()
        out = b""
        for f in frames:
            out = session.datagram(f, 0.0)
        return out

    def baseline() -> str:
        out = ""
        for _ in range(a.calls):
            out = link.online(COMMAND)
        return out

    t_base = t_proto = float("inf")
    for _ in range(a.repeat):  # interleaved, so a busy machine slows both alike
        tb, text = best_of(baseline, 1)
        tp, reply = best_of(via_protocol, 1)
        t_base, t_proto = min(t_base, tb), min(t_proto, tp)
    assert reply[18:] == text.encode(), "the protocol answered something else"
    print(f"direct   {a.calls} x DirectCommand of 15 TABLE values: online {t_base / a.calls * 1e6:.1f} us, "
          f"through the protocol {t_proto / a.calls * 1e6:.1f} us a call, ratio {t_proto / t_base:.2f}")

    program = (b'PRINT "zmc-gait: the quick brown fox"\nMOVE_PTABS(10, TABLE(1), TABLE(2))\n' * 20000)[:1 << 20]
    t_loop, h_loop = best_of(lambda: _loop_checksum(program), 1)
    t_np, h_np = best_of(lambda: text_checksum(program), a.repeat)
    assert h_loop == h_np, "the vectorised checksum differs from the loop"
    print(f"checksum 1 MiB text: loop {t_loop * 1e3:.0f} ms, numpy {t_np * 1e3:.1f} ms, "
          f"speed-up {t_loop / t_np:.0f}x (same value 0x{h_np:08x})")


if __name__ == "__main__":
    main()
