"""Benchmark (run by hand): generate the trot program at 1 ms sampling.

Times the whole library path (``codegen.program.render.generate``: pulse table, checks,
TABLE lines, template, manifest) against a baseline in the same process: the
bare numpy computation of the same pulse table (``gait_track`` motor angles and
the rounding to pulses) with nothing else.  Prints best-of-N wall times, their
ratio, and the program's size.

    python benchmarks/bench_generate.py [--repeat N]
"""

from __future__ import annotations

import argparse

import numpy as np

from codegen.motion.gait import gait_track, get_gait
from codegen.program.render import generate
from codegen.model.robot import default_robot
from codegen.motion.trajectory import TrajectoryParams, make
from timing import best_of  # benchmarks/timing.py


def best(fn, repeat: int) -> tuple[float, object]:
    return best_of(fn, repeat)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--dt", type=float, default=0.001)
    args = ap.parse_args()
    robot = default_robot()
    gait = get_gait("trot")
    params = TrajectoryParams(h1=robot.leg.h1)
    traj = make("quintic", params)
    n = int(round(params.period / args.dt))
    t = np.arange(n + 1) * args.dt
    scale = np.array([m.direction * m.pulses_per_radian for m in robot.motors])

    def bare() -> np.ndarray:
        angles = gait_track(robot, traj, gait, t, derivatives=False).motor_angles(robot)
        return np.rint(angles * scale).astype(np.int64)

    def library():
        return generate(robot, "quintic", params, gait, template="trot", cycles=10, dt=args.dt)

    bare()
    library()  # warm up (template compilation, imports)
    t_bare, table = best(bare, args.repeat)
    t_lib, prog = best(library, args.repeat)
    bas = prog.bas
    assert np.array_equal(prog.table.positions, table), "library and baseline tables differ"
    print(f"trot program, quintic, dt = {args.dt} s: {prog.table.rows} rows x {len(prog.table.axes)} axes")
    print(f"  baseline (bare numpy pulse table): {1e3 * t_bare:8.2f} ms")
    print(f"  generate (table+checks+render):    {1e3 * t_lib:8.2f} ms   ({t_lib / t_bare:.1f}x baseline)")
    print(f"  program: {len(bas.encode('ascii'))} bytes, {bas.count(chr(10))} lines, "
          f"{sum(1 for line in bas.splitlines() if line.startswith('TABLE('))} TABLE lines")
    print(f"  pulses.csv: {len(prog.csv)} bytes; manifest: {len(prog.manifest_json)} bytes")
    print(f"  best of {args.repeat}")


if __name__ == "__main__":
    main()
