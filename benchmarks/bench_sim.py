"""Benchmark: simulated seconds per wall second of the simulated ZMC432 (run by hand).

    python benchmarks/bench_sim.py                 # synthetic 10 s eight-axis trot
    python benchmarks/bench_sim.py PROGRAM.bas     # any program (e.g. the generated trot)
    python benchmarks/bench_sim.py --hil           # the whole `hil sim` (issue 10 targets, see below)

``--hil`` measures the whole ``hil sim`` (load the bundle, parse, run, validate) of the generated
8-axis 1 ms trot with ``--cycles 0`` (endless), in this process:

* marginal speed at 10 s = (12 s - 8 s) / (cpu(12 s) - cpu(8 s)) (and, beside it, the secant from
  2 s to 10 s, which includes the cycles simulated before the state is proved periodic) and at 600 s =
  (600 s - 10 s) / (cpu(600 s) - cpu(10 s)), CPU time of this process, best of 9 interleaved runs; beside it the same simulated
  time rendered by the numpy baseline below (target >= 2000x real time);
* peak memory of a one-hour ``zmc-gait hil sim --seconds 3600`` in a child process (ru_maxrss),
  beside a child that only imports the same modules (target <= 200 MB);
* start-up: wall time of a child that imports the CLI and compiles a one-line program (the lark
  grammar included), beside a bare ``python -c pass`` (target < 0.3 s).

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

from codegen.model.robot import default_robot  # noqa: E402
from hil.controller import controller_for  # noqa: E402
from hil.sim import StartRelease  # noqa: E402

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
        # the built-in robot's controller (its EtherCAT bus included), releasing a generated program's
        # start flag at its banner as hil sim does (contract C1)
        c = controller_for(default_robot())
        c.print_hook = StartRelease(c, None)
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


def _generated_trot(out: str) -> str:
    """The generated trot with --cycles 0, written as a bundle; returns the .bas path."""
    from codegen.program import render
    from codegen.program.bundle import write_bundle
    from codegen.motion.gait import get_gait
    from codegen.motion.trajectory import TrajectoryParams

    robot = default_robot()
    prog = render.generate(robot, "quintic", TrajectoryParams(h1=robot.leg.h1), get_gait("trot"),
                           template="trot", cycles=0)
    bas = os.path.join(out, "trot.bas")
    write_bundle(bas, prog.bas, prog.csv, prog.manifest_json)
    return bas


def _child_wall(code: str, repeats: int = 5) -> float:
    import subprocess

    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
        best = min(best, time.perf_counter() - t0)
    return best


def _child_maxrss_mb(code: str) -> float:
    import subprocess

    out = subprocess.run([sys.executable, "-c", code + "\nimport resource, sys\n"
                          "sys.stdout.write(str(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss))"],
                         check=True, cwd=ROOT, capture_output=True, text=True).stdout
    return int(out.strip().splitlines()[-1]) / 1024.0


def hil_main() -> int:
    import tempfile

    from hil.sim import simulate_program

    with tempfile.TemporaryDirectory() as d:
        bas = _generated_trot(d)
        simulate_program(bas, seconds=2.0)  # warm (imports, caches)

        def once(seconds: float) -> tuple[float, object]:
            t0 = time.process_time()  # CPU time of this process: robust on a shared, loaded machine
            res = simulate_program(bas, seconds=seconds)
            dt = time.process_time() - t0
            assert res.report.passed, [c.detail for c in res.report.failures]
            return dt, res

        best = {2.0: math.inf, 8.0: math.inf, 10.0: math.inf, 12.0: math.inf, 600.0: math.inf}
        results: dict[float, object] = {}
        for _ in range(9):  # interleaved, best of 9 each
            for sec in best:
                dt, results[sec] = once(sec)
                best[sec] = min(best[sec], dt)
        w2, w10, w600 = best[2.0], best[10.0], best[600.0]
        r10, r600 = results[10.0], results[600.0]
        vals = table_values()
        base = min(baseline(vals) for _ in range(7)) / (CYCLES * ROWS * SEG_TICKS * 0.001)  # s per simulated s
        m10 = (10.0 - 2.0) / max(w10 - w2, 1e-4)  # (a difference below 0.1 ms is below the clock's resolution)
        d10 = (12.0 - 8.0) / max(best[12.0] - best[8.0], 1e-4)
        m600 = (600.0 - 10.0) / max(w600 - w10, 1e-4)
        print("whole hil sim of the generated 8-axis 1 ms trot, --cycles 0 (load, parse, run, validate):")
        print(f"  CPU: 2 s {w2 * 1e3:.1f} ms, 10 s {w10 * 1e3:.1f} ms, 600 s {w600 * 1e3:.1f} ms (best of 9)")
        print(f"  stored ticks: 10 s {len(r10.trace.ticks)}, 600 s {len(r600.trace.ticks)} "
              f"(repeats {r600.trace.repeats})")
        print(f"  marginal speed at 10 s:  {d10:,.0f}x real time (12 s vs 8 s){' (at least)' if best[12.0] - best[8.0] < 1e-4 else ''}; "
              f"from 2 s to 10 s: {m10:,.0f}x")
        print(f"  marginal speed at 600 s: {m600:,.0f}x real time"
              + (" (at least: 600 s cost no more than 10 s)" if w600 - w10 < 1e-4 else ""))
        print(f"  numpy baseline (render only, same ticks): {1 / base:,.0f}x real time")
        prelude = f"import sys; sys.path.insert(0, {ROOT!r})\n"
        run_hour = prelude + f"import cli\ntry:\n    cli.entry(['hil', 'sim', {bas!r}, '--seconds', '3600'])\n" \
                             "except SystemExit:\n    pass"
        imports = prelude + "import cli, hil.sim, hil.validate, hil.controller, codegen.program.bundle, codegen.program.pulses"
        rss_hour = _child_maxrss_mb(run_hour)
        rss_base = _child_maxrss_mb(imports)
        print(f"  peak memory, one-hour hil sim: {rss_hour:.0f} MB (imports alone: {rss_base:.0f} MB)")
    start = _child_wall(f"import sys; sys.path.insert(0, {ROOT!r})\nimport cli\nfrom hil import sim\n"
                        "from hil.zbasic import compile_source\ncompile_source('PRINT 1', 'x.bas')")
    bare = _child_wall("pass")
    print(f"  start-up (import cli + hil.sim, compile a one-line program): {start * 1e3:.0f} ms "
          f"(bare interpreter {bare * 1e3:.0f} ms)")
    return 0


ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")


def main(argv: list[str]) -> int:
    if len(argv) > 1 and argv[1] == "--hil":
        return hil_main()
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
