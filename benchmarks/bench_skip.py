"""Benchmark: the periodic skip against every tick simulated, on generated programs (run by hand).

    python benchmarks/bench_skip.py            # 10,000 programs
    python benchmarks/bench_skip.py 20000      # more

Each program (``tests/skip_programs.py``: counters, TICKS, inputs, side tasks writing TABLE, VR and
MODBUS_REG, nested conditions) runs twice, every tick simulated and with the skip; the verdict, final
state, console and expanded trace must be equal.  Prints the count, how many the skip was used on,
how many the proof refused statically (and why), the verdicts of both kinds, every mismatch (with
the program), and the CPU time of the two kinds of run.  Exit status 1 if anything differs.  The
programs are hypothesis-generated with a fixed seed (derandomized): the same every run.
"""

from __future__ import annotations

import collections
import os
import sys
import time

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path[:0] = [ROOT, os.path.join(ROOT, "tests")]

from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402

import skip_programs as sp  # noqa: E402


def main(argv: list[str]) -> int:
    n = int(argv[1]) if len(argv) > 1 else 10_000
    stats: collections.Counter = collections.Counter()
    refused: collections.Counter = collections.Counter()
    cpu = {"full": 0.0, "skip": 0.0}
    bad: list[tuple[str, str]] = []

    @settings(max_examples=n, derandomize=True, deadline=None, database=None, phases=(Phase.generate,),
              suppress_health_check=list(HealthCheck))
    @given(sp.cases())
    def one(case: sp.Case) -> None:
        t0 = time.process_time()
        full = sp.run_case(case, False)
        t1 = time.process_time()
        fast = sp.run_case(case, True)
        t2 = time.process_time()
        cpu["full"] += t1 - t0
        cpu["skip"] += t2 - t1
        stats["programs"] += 1
        stats["skipped"] += fast.skipped
        stats["errors"] += full.error is not None
        stats["failed"] += bool(full.verdict) and not full.verdict[0]
        if fast.refusal is not None:
            refused[fast.refusal.split(" ", 1)[1]] += 1  # the reason without its location
        diff = sp.mismatch(full, fast)
        if diff is not None:
            bad.append((diff, case.source))
            stats["wrong verdicts"] += full.verdict != fast.verdict or full.error != fast.error
        if stats["programs"] % 1000 == 0:
            print(f"  {stats['programs']} programs, {len(bad)} mismatches", file=sys.stderr, flush=True)

    one()
    p = stats["programs"]
    print(f"programs run with and without the skip: {p}")
    print(f"  skip used (periods repeated):          {stats['skipped']}")
    print(f"  skip refused by the proof before run:  {sum(refused.values())}"
          + "".join(f"\n      {k}: {v}" for k, v in refused.most_common()))
    print(f"  verdicts: {p - stats['failed'] - stats['errors']} pass, {stats['failed']} fail, "
          f"{stats['errors']} run-time errors")
    print(f"  CPU: every tick {cpu['full']:.1f} s, with the skip {cpu['skip']:.1f} s")
    print(f"mismatches: {len(bad)} (of them different verdicts or errors: {stats['wrong verdicts']})")
    for diff, src in bad[:5]:
        print(f"--- {diff}\n{src}")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))
