"""Benchmark: simulated seconds per wall second of the simulated ZMC432 (run by hand).

    python benchmarks/bench_sim.py                 # synthetic 10 s eight-axis trot
    python benchmarks/bench_sim.py PROGRAM.bas     # any program (e.g. the generated trot)

The synthetic program has the shape of the generated trot: set-up lines, a
``MOVEABS`` to zero, ``TABLE(0, ...)`` fill lines with 100 rows x 8 axes, ``MERGE = ON``,
10 cycles of 100 ``MOVE_PTABS(10, TABLE(i*8+0), ..., TABLE(i*8+7))`` (1000 moves of
10 ticks = 10 s at 1 ms), ``WAIT IDLE``, and an e-stop task in ``WAIT UNTIL IN(0) = ON``.
The baseline is a plain numpy evaluation of the same piecewise-linear interpolation.
"""

from __future__ import annotations

import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from hil.controller import SimulatedController  # noqa: E402

AXES = 8
ROWS = 100
CYCLES = 10
SEG_TICKS = 10


def table_values() -> np.ndarray:
    """(ROWS, AXES) pulse targets of one gait cycle: a smooth closed curve per axis."""
    k = np.arange(ROWS)[:, None]
    ax = np.arange(AXES)[None, :]
    phase = np.where(ax % 2 == 0, 0.0, math.pi)
    return np.round(2000 * np.sin(2 * math.pi * k / ROWS + phase) + 300 * ax)


def synthetic_program() -> str:
    vals = table_values()
    lines = [
        "' synthetic eight-axis trot for the benchmark",
        "BASE(" + ",".join(str(a) for a in range(AXES)) + ")",
        "ATYPE = " + ",".join(["1"] * AXES),
        "UNITS = " + ",".join(["1"] * AXES),
        "SPEED = " + ",".join(["200000"] * AXES),
        "ACCEL = " + ",".join(["2000000"] * AXES),
        "DECEL = " + ",".join(["2000000"] * AXES),
        "RUNTASK 1, estop",
        "MOVEABS(" + ",".join(["0"] * AXES) + ")",
        "WAIT IDLE",
    ]
    flat = vals.reshape(-1)
    for start in range(0, flat.size, 80):
        chunk = flat[start:start + 80]
        lines.append(f"TABLE({start}, " + ", ".join(f"{v:.0f}" for v in chunk) + ")")
    lines += [
        "MOVEABS(" + ", ".join(f"TABLE({a})" for a in range(AXES)) + ")",
        "WAIT IDLE",
        "MERGE = ON",
        f"FOR c = 1 TO {CYCLES}",
        f"  FOR i = 0 TO {ROWS - 1}",
        f"    MOVE_PTABS({SEG_TICKS}, " + ", ".join(f"TABLE(i*{AXES}+{a})" for a in range(AXES)) + ")",
        "  NEXT i",
        "NEXT c",
        "WAIT IDLE",
        "PRINT \"done\"",
        "END",
        "",
        "SUB estop()",
        "  WAIT UNTIL IN(0) = ON",
        "  RAPIDSTOP(2)",
        "END SUB",
    ]
    return "\r\n".join(lines) + "\r\n"


def baseline(vals: np.ndarray) -> float:
    """Wall time of a numpy-only render of the same 1000 linear segments (seconds)."""
    t0 = time.perf_counter()
    targets = np.tile(vals, (CYCLES, 1))  # (1000, 8)
    starts = np.vstack([targets[-1:] * 0 + vals[-1], targets[:-1]])
    f = (np.arange(1, SEG_TICKS + 1) / SEG_TICKS)[None, :, None]
    out = starts[:, None, :] * (1 - f) + targets[:, None, :] * f
    out = out.reshape(-1, AXES)
    t1 = time.perf_counter()
    assert out.shape == (CYCLES * ROWS * SEG_TICKS, AXES)
    return t1 - t0


def bench(source: str, seconds: float, repeats: int) -> tuple[float, float, float, float, float, str]:
    """Best load s, best run s (wall, incl. trace), median run s, best run CPU s, simulated s, stop reason."""
    best_load = best_run = best_cpu = math.inf
    runs = []
    sim_s = 0.0
    reason = ""
    for _ in range(repeats):
        c = SimulatedController(axes=AXES, servo_period=0.001)
        t0 = time.perf_counter()
        c.load(source, "bench.bas")
        t1 = time.perf_counter()
        p1 = time.process_time()
        tr = c.run(seconds=seconds)
        t2 = time.perf_counter()
        p2 = time.process_time()
        best_load = min(best_load, t1 - t0)
        best_run = min(best_run, t2 - t1)
        best_cpu = min(best_cpu, p2 - p1)
        runs.append(t2 - t1)
        sim_s = (tr.ticks[-1]) * tr.servo_period
        reason = tr.stop_reason
    return best_load, best_run, sorted(runs)[len(runs) // 2], best_cpu, sim_s, reason


def main(argv: list[str]) -> int:
    if len(argv) > 1:
        with open(argv[1], encoding="utf-8") as fh:
            src = fh.read()
        name = argv[1]
    else:
        src = synthetic_program()
        name = "synthetic trot (1000 x MOVE_PTABS(10, ...), 8 axes, 1 ms)"
    repeats = 15
    load_s, run_s, med_s, cpu_s, sim_s, reason = bench(src, seconds=12.0, repeats=repeats)
    base_s = min(baseline(table_values()) for _ in range(repeats))
    print(f"program:              {name}")
    print(f"simulated time:       {sim_s:.3f} s ({int(round(sim_s / 0.001))} ticks, stop: {reason})")
    print(f"load (parse+compile): {load_s * 1e3:.2f} ms (best of {repeats})")
    print(f"run + trace:          {run_s * 1e3:.2f} ms best, {med_s * 1e3:.2f} ms median, "
          f"{cpu_s * 1e3:.2f} ms CPU (of {repeats})")
    print(f"speed:                {sim_s / run_s:,.0f}x real time (best run), {sim_s / med_s:,.0f}x (median), "
          f"{sim_s / (run_s + load_s):,.0f}x including load")
    print(f"numpy baseline:       {base_s * 1e3:.3f} ms ({sim_s / base_s:,.0f}x real time)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))
