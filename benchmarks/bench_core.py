"""Benchmark (run by hand): trajectory sampling + IK + linkage for all eight motors.

1 ms sampling over 10 cycles of the paper's quintic trot, through the library
(`gait_track(...).motor_angles`), against a bare numpy evaluation of the same
polynomials and formulas written inline here, in the same process.  Prints the
best-of-N wall times and their ratio (target: library within 2x of bare).

    python benchmarks/bench_core.py
"""

from __future__ import annotations

import math

import numpy as np

from codegen.motion.gait import gait_track, get_gait
from codegen.model.robot import default_robot
from codegen.motion.trajectory import TrajectoryParams, make, quintic_coefficients, Knot
from timing import best_of  # benchmarks/timing.py


def library(robot, traj, gait, t):
    return gait_track(robot, traj, gait, t, derivatives=False).motor_angles(robot)


def bare(t, p, robot):
    """The same math with no structure: Horner per segment, IK, linkage, for 4 legs."""
    T, tsw, h1 = p.period, p.t_swing, p.h1
    xk = [Knot(0, 0), Knot(tsw / 4, -p.backswing, 0, p.a1), Knot(3 * tsw / 4, p.step + p.retraction, 0, p.a2),
          Knot(tsw, p.step), Knot(T, 0)]
    yk = [Knot(0, -h1), Knot(tsw / 2, -(h1 - p.lift), 0, p.b1), Knot(tsw, -h1), Knot(T, -h1)]
    xc = np.stack([quintic_coefficients(a, b) for a, b in zip(xk[:-1], xk[1:])])
    yc = np.stack([quintic_coefficients(a, b) for a, b in zip(yk[:-1], yk[1:])])
    xs = np.array([k.t for k in xk[:-1]])
    ys = np.array([k.t for k in yk[:-1]])
    L1 = L2 = 200.0
    a, b, a1, b1, c = 111.5, 165.0, 65.0, 130.0, 65.0
    out = np.empty((t.size, 8))
    for i, (off, mirror) in enumerate(((0.0, True), (0.5, True), (0.5, False), (0.0, False))):
        tl = np.mod(t - off * T, T)
        si = np.searchsorted(xs, tl, side="right") - 1
        tau = tl - xs[si]
        cc = xc[si]
        x = ((((cc[:, 5] * tau + cc[:, 4]) * tau + cc[:, 3]) * tau + cc[:, 2]) * tau + cc[:, 1]) * tau + cc[:, 0]
        si = np.searchsorted(ys, tl, side="right") - 1
        tau = tl - ys[si]
        cc = yc[si]
        y = ((((cc[:, 5] * tau + cc[:, 4]) * tau + cc[:, 3]) * tau + cc[:, 2]) * tau + cc[:, 1]) * tau + cc[:, 0]
        if mirror:
            x = -x
        A, B, C = 2 * L1 * x, 2 * L1 * y, x * x + y * y + L1 * L1 - L2 * L2
        th1 = 2 * np.arctan((B - np.sqrt(A * A + B * B - C * C)) / (A + C))
        th2 = np.arctan2(y - L1 * np.sin(th1), x - L1 * np.cos(th1)) - th1
        beta = th1 + 2 * math.pi / 3
        gamma = th2 - math.pi / 3
        out[:, 2 * i] = -np.arctan2(a * np.sin(beta), b - a * np.cos(beta))
        phi = np.arctan2(c * np.sin(gamma), L1 - c * np.cos(gamma))
        om = -beta + phi
        out[:, 2 * i + 1] = np.arctan2(a1 * np.sin(om), b1 - a1 * np.cos(om))
    return out


def best(fn, repeat=15):
    return best_of(fn, repeat)[0]


def main() -> None:
    robot = default_robot()
    p = TrajectoryParams()
    traj = make("quintic", p)
    gait = get_gait("trot")
    t = np.arange(10_000) * 0.001  # 1 ms over 10 cycles
    ref = bare(t, p, robot)
    got = library(robot, traj, gait, t)
    assert np.allclose(ref, got, atol=1e-9), np.abs(ref - got).max()
    tb = best(lambda: bare(t, p, robot))
    tl = best(lambda: library(robot, traj, gait, t))
    print(f"samples: {t.size} x 8 motors")
    print(f"bare numpy : {tb * 1e3:8.2f} ms")
    print(f"zmc-gait   : {tl * 1e3:8.2f} ms")
    print(f"ratio      : {tl / tb:8.2f}x  (target <= 2x)")


if __name__ == "__main__":
    main()
