"""Benchmark (run by hand): `zmc-gait track` on docs/track-example.csv against a bare FK of the plan.

The example is 10 s of the left-hind foot at 200 Hz (2100 rows).  The baseline,
in the same process, is one evaluation of the planned foot path at every
measured point (pulse interpolation, decode, inverse linkage, FK: the least any
comparison with the plan must compute).  Prints best-of-N wall times and the
ratios (alignment = coarse FFT match + least_squares with a Kabsch solve per
evaluation; parse = reading the CSV; leg check = the alignment repeated against the table's other
legs, which `zmc-gait track` runs to refuse a recording of another leg).

    python benchmarks/bench_track.py
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from codegen.analysis import track as tk
from codegen.fileio import atomic_write_many
from codegen.motion.gait import get_gait
from codegen.motion.kinematics import motors_to_foot
from codegen.program.render import generate
from codegen.model.robot import default_robot
from codegen.motion.trajectory import TrajectoryParams
from timing import best_of  # benchmarks/timing.py

EXAMPLE = Path(__file__).resolve().parent.parent / "docs" / "track-example.csv"


def bare_fk(plan: tk.PlannedPath, tau: np.ndarray) -> np.ndarray:
    """The planned foot at plan times ``tau`` straight from the table: interpolate, decode, linkage, FK."""
    seg = np.mod(tau, plan.period) / (plan.dt_ticks * plan.servo_period)
    row = np.minimum(seg.astype(np.int64), plan.pulses.shape[0] - 2)
    p = plan.pulses[row] + (plan.pulses[row + 1] - plan.pulses[row]) * (seg - row)[:, None]
    leg = plan.robot.leg_by_name(plan.leg)
    th, tk_ = (p[:, j] / (m.direction * m.pulses_per_radian) + np.radians(m.zero_offset_deg)
               for j, m in enumerate((leg.hip, leg.knee)))
    return np.column_stack(motors_to_foot(plan.robot, leg, th, tk_))


def main(repeat: int = 7) -> None:
    with tempfile.TemporaryDirectory() as d:
        prog = generate(default_robot(), "quintic", TrajectoryParams(), get_gait("trot"), template="trot",
                        cycles=10, dt=0.01, leg="LH", allow_violations=False, strict=True)
        atomic_write_many(prog.files(Path(d) / "trot.bas"))
        plan, others = tk.load_plans(Path(d) / "trot.bas", "LH")
    text = EXAMPLE.read_text()
    t_parse, measured = best_of(lambda: tk.read_measured(text), repeat)
    tau = measured.t - measured.t[0]
    t_fk, _ = best_of(lambda: bare_fk(plan, tau), repeat * 10)
    t_align, _ = best_of(lambda: tk.align(plan, measured), repeat)
    t_track, result = best_of(lambda: tk.track(plan, measured), repeat)
    t_legs, checked = best_of(lambda: tk.track(plan, measured, others=others), repeat)
    assert checked.trusted and checked.overall == result.overall  # the leg check changes no figure
    n = measured.t.size
    print(f"track on {EXAMPLE.name}: {n} points, {len(result.cycles)} cycles, "
          f"RMS deviation {result.overall.rms_d:.3f} mm")
    print(f"{'what':<34}{'best, ms':>10}{'x bare FK':>11}")
    for name, t in (("bare FK of the plan (baseline)", t_fk), ("parse the CSV", t_parse),
                    ("align (time, clock, frame)", t_align), ("track (align + report)", t_track),
                    (f"track + leg check ({len(others)} other legs)", t_legs),
                    ("parse + track + leg check", t_parse + t_legs)):
        print(f"{name:<34}{t * 1e3:>10.2f}{t / t_fk:>11.1f}")
    print(f"throughput (zmc-gait track: parse + track + leg check): {n / (t_parse + t_legs):,.0f} points/s "
          f"({np.ptp(measured.t) / (t_parse + t_legs):.0f}x the recording's duration)")


if __name__ == "__main__":
    main()
