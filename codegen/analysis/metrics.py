"""Figures of merit of a foot trajectory (issue 2, item 5; math.md §2, §5, §7).

:func:`trajectory_metrics` measures one trajectory over one gait cycle;
:func:`compare_all` measures the three kinds with the same parameters.  The
result, :class:`Metrics`, has exactly the fields of ``zmc-gait compare``'s JSON
output, in that order.  Units: mm, mm/s, mm/s², mm/s³, mm².

Extremes are taken over a dense grid of samples, over the one-sided limits at
every knot or seam (so a jump in acceleration is seen from both sides), and,
for piecewise-quintic axes, at the roots of each segment's derivative
polynomials (the exact interior extremes).
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import astuple, dataclass, fields

import numpy as np

from codegen.errors import ParameterError
from codegen.motion.trajectory import KINDS, PiecewiseQuintic, Samples, Trajectory, TrajectoryParams, make

#: Unit of every numeric field of :class:`Metrics`.
UNITS: dict[str, str] = {
    "x_min": "mm",
    "x_max": "mm",
    "lift": "mm",
    "backswing": "mm",
    "retraction": "mm",
    "peak_speed_x": "mm/s",
    "peak_speed_y": "mm/s",
    "peak_accel_x": "mm/s^2",
    "peak_accel_y": "mm/s^2",
    "peak_jerk_x": "mm/s^3",
    "peak_jerk_y": "mm/s^3",
    "liftoff_accel_x": "mm/s^2",
    "liftoff_accel_y": "mm/s^2",
    "touchdown_accel_x": "mm/s^2",
    "touchdown_accel_y": "mm/s^2",
    "seam_accel_jump": "mm/s^2",
    "envelope_area": "mm^2",
    "body_speed_no_slip": "mm/s",
    "body_speed_paper": "mm/s",
}

#: Relative size of the step (fraction of T) used to take one-sided limits.
_EPS = 1e-9


@dataclass(frozen=True)
class Metrics:
    """Metrics of one trajectory over one gait cycle (units in :data:`UNITS`).

    ``liftoff_accel_*`` and ``touchdown_accel_*`` are magnitudes of the foot's
    acceleration just after lift-off (t = 0+) and just before touchdown
    (t = Tsw-, the swing side): the paper's "impact".
    """

    trajectory: str
    x_min: float  #: mm, over the whole cycle
    x_max: float  #: mm, over the whole cycle
    lift: float  #: mm, max y above the ground (y = -h1)
    backswing: float  #: mm, how far x goes below its lift-off value 0 during the swing
    retraction: float  #: mm, max x during the swing minus x at touchdown
    peak_speed_x: float  #: mm/s, max |vx|
    peak_speed_y: float  #: mm/s, max |vy|
    peak_accel_x: float  #: mm/s², max |ax|
    peak_accel_y: float  #: mm/s², max |ay|
    peak_jerk_x: float  #: mm/s³, max |jx|
    peak_jerk_y: float  #: mm/s³, max |jy|
    liftoff_accel_x: float  #: mm/s², |ax(0+)|
    liftoff_accel_y: float  #: mm/s², |ay(0+)|
    touchdown_accel_x: float  #: mm/s², |ax(Tsw-)|
    touchdown_accel_y: float  #: mm/s², |ay(Tsw-)|
    seam_accel_jump: float  #: mm/s², max |a(seam+) - a(seam-)| over both seams and axes
    envelope_area: float  #: mm², area inside the closed foot path
    body_speed_no_slip: float  #: mm/s, S / (duty·T)
    body_speed_paper: float  #: mm/s, S / T (the paper's figure)

    def to_dict(self) -> dict[str, str | float]:
        """The metrics as a dict with the JSON keys, in field order."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


#: Field names of :class:`Metrics` in order: the JSON keys and the CSV header.
KEYS: tuple[str, ...] = tuple(f.name for f in fields(Metrics))


def one_sided(traj: Trajectory, t: np.ndarray, side: int) -> Samples:
    """Samples at the one-sided limits ``t+`` (side = +1) or ``t-`` (side = -1).

    Evaluates the analytic derivatives a tiny step ``δ = side·1e-9·T`` away and
    removes the first-order term (``a(t±) = a(t+δ) - j(t+δ)·δ``, likewise for
    position and velocity), so a trajectory whose pieces are smooth gives its
    limits to about ``1e-18·T²·snap``.  Jerk, whose derivative is not sampled,
    is extrapolated from ``t+δ`` and ``t+2δ`` (``2·j(t+δ) - j(t+2δ)``).
    """
    if side not in (1, -1):
        raise ParameterError(f"side must be +1 or -1, got {side!r}")
    t = np.asarray(t, dtype=float)
    d = side * _EPS * traj.params.period
    s = traj.sample(t + d)
    s2 = traj.sample(t + 2 * d)
    return Samples(
        t,
        s.x - s.vx * d, s.y - s.vy * d,
        s.vx - s.ax * d, s.vy - s.ay * d,
        s.ax - s.jx * d, s.ay - s.jy * d,
        2 * s.jx - s2.jx, 2 * s.jy - s2.jy,
    )


def _breakpoints(traj: Trajectory) -> np.ndarray:
    """Times in [0, T] where a trajectory's pieces may meet, s."""
    p = traj.params
    tsw = p.t_swing
    times = {0.0, tsw / 4, tsw / 2, 3 * tsw / 4, tsw, p.period}
    for axis in _quintic_axes(traj):
        times.update(k.t for k in axis.knots)
    return np.array(sorted(times))


def _quintic_axes(traj: Trajectory) -> list[PiecewiseQuintic]:
    return [a for a in (getattr(traj, "x_axis", None), getattr(traj, "y_axis", None))
            if isinstance(a, PiecewiseQuintic)]


def _critical_times(traj: Trajectory) -> np.ndarray:
    """Interior extremes of position, velocity, acceleration and jerk of piecewise-quintic axes, s.

    Roots of the first to fourth derivative of every segment, real and inside it.
    Kinds without polynomial segments contribute nothing (the dense grid covers them).
    """
    P = np.polynomial.polynomial
    out: list[float] = []
    for axis in _quintic_axes(traj):
        bounds = [k.t for k in axis.knots]
        for c, t0, t1 in zip(axis.coeffs, bounds[:-1], bounds[1:]):
            d = t1 - t0
            for m in range(1, 5):
                der = np.trim_zeros(P.polyder(c, m), "b")
                if der.size < 2 or not np.any(der):
                    continue
                r = P.polyroots(der)
                real = r[np.abs(r.imag) <= 1e-9 * max(1.0, d)].real
                out.extend((t0 + real[(real > 0) & (real < d)]).tolist())
    return np.array(out, dtype=float)


def _concat(parts: list[Samples]) -> Samples:
    return Samples(*(np.concatenate([getattr(s, f.name) for s in parts]) for f in fields(Samples)))


def envelope_area(traj: Trajectory, n: int = 20000) -> float:
    """Area inside the closed foot path over one cycle, mm² (shoelace over ``n`` samples)."""
    if n < 3:
        raise ParameterError(f"n must be >= 3, got {n!r}")
    t = np.arange(n) * (traj.params.period / n)
    s = traj.sample(t)
    x, y = s.x, s.y + traj.params.h1  # shift y to the ground: same area, less cancellation
    return float(abs(0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)))


def trajectory_metrics(traj: Trajectory, n: int = 20000) -> Metrics:
    """Measure one trajectory over one cycle using ``n`` dense samples (see module docstring)."""
    if int(n) != n or n < 100:
        raise ParameterError(f"n must be an integer >= 100, got {n!r}")
    n = int(n)
    p = traj.params
    T, tsw = p.period, p.t_swing
    dense = traj.sample(np.arange(n) * (T / n))
    bp = _breakpoints(traj)
    after, before = one_sided(traj, bp, +1), one_sided(traj, bp, -1)
    crit = traj.sample(np.mod(_critical_times(traj), T))
    everything = _concat([dense, after, before, crit])
    # the one-sided samples keep the time they are limits at; count t = Tsw- as swing, t = Tsw+ not
    swing_mask = np.concatenate([
        dense.t < tsw, bp < tsw, (bp > 0) & (bp <= tsw), crit.t < tsw,
    ])
    x_swing = everything.x[swing_mask]

    def peak(values: np.ndarray) -> float:
        return float(np.max(np.abs(values)))

    lo = one_sided(traj, np.array([0.0]), +1)
    td = one_sided(traj, np.array([tsw]), -1)
    # seams: lift-off (0+ against T-) and touchdown (Tsw+ against Tsw-)
    plus = one_sided(traj, np.array([0.0, tsw]), +1)
    minus = one_sided(traj, np.array([T, tsw]), -1)
    jump = max(peak(plus.ax - minus.ax), peak(plus.ay - minus.ay))
    x_td = float(td.x[0])
    return Metrics(
        trajectory=traj.name,
        x_min=float(np.min(everything.x)),
        x_max=float(np.max(everything.x)),
        lift=float(np.max(everything.y) + p.h1),
        backswing=max(0.0, float(-np.min(x_swing))),
        retraction=max(0.0, float(np.max(x_swing)) - x_td),
        peak_speed_x=peak(everything.vx),
        peak_speed_y=peak(everything.vy),
        peak_accel_x=peak(everything.ax),
        peak_accel_y=peak(everything.ay),
        peak_jerk_x=peak(everything.jx),
        peak_jerk_y=peak(everything.jy),
        liftoff_accel_x=abs(float(lo.ax[0])),
        liftoff_accel_y=abs(float(lo.ay[0])),
        touchdown_accel_x=abs(float(td.ax[0])),
        touchdown_accel_y=abs(float(td.ay[0])),
        seam_accel_jump=jump,
        envelope_area=envelope_area(traj, n),
        body_speed_no_slip=p.step / (p.duty * T),
        body_speed_paper=p.step / T,
    )


def compare_all(params: TrajectoryParams, n: int = 20000) -> list[Metrics]:
    """Metrics of every registered kind (quintic, cycloid, cubic) with the same parameters."""
    return [trajectory_metrics(make(kind, params), n) for kind in KINDS]


# ----------------------------------------------------------------------------- formats

#: Table row labels: (field, label).
_LABELS: tuple[tuple[str, str], ...] = (
    ("x_min", "x min"),
    ("x_max", "x max"),
    ("lift", "lift"),
    ("backswing", "backswing"),
    ("retraction", "retraction"),
    ("peak_speed_x", "peak |vx|"),
    ("peak_speed_y", "peak |vy|"),
    ("peak_accel_x", "peak |ax|"),
    ("peak_accel_y", "peak |ay|"),
    ("peak_jerk_x", "peak |jx|"),
    ("peak_jerk_y", "peak |jy|"),
    ("liftoff_accel_x", "lift-off |ax|"),
    ("liftoff_accel_y", "lift-off |ay|"),
    ("touchdown_accel_x", "touchdown |ax|"),
    ("touchdown_accel_y", "touchdown |ay|"),
    ("seam_accel_jump", "seam accel jump"),
    ("envelope_area", "envelope area"),
    ("body_speed_no_slip", "body speed, no slip"),
    ("body_speed_paper", "body speed, paper S/T"),
)


def _cell(v: float) -> str:
    """A table cell: 2 decimals, tiny round-off shown as 0.00 (never -0.00)."""
    text = f"{v:.2f}"
    return "0.00" if text == "-0.00" else text


def format_table(metrics: list[Metrics]) -> str:
    """Aligned text table: one row per metric (with its unit), one column per trajectory."""
    header = ["metric", "unit", *(m.trajectory for m in metrics)]
    rows = [[label, UNITS[key], *(_cell(getattr(m, key)) for m in metrics)] for key, label in _LABELS]
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]

    def line(cells: list[str]) -> str:
        left = [c.ljust(w) for c, w in zip(cells[:2], widths[:2])]
        right = [c.rjust(w) for c, w in zip(cells[2:], widths[2:])]
        return "  ".join(left + right).rstrip()

    rule = "  ".join("-" * w for w in widths)
    return "\n".join([line(header), rule, *(line(r) for r in rows)]) + "\n"


def to_csv(metrics: list[Metrics]) -> str:
    """CSV: header = :data:`KEYS`, one row per trajectory, floats by ``repr``."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(KEYS)
    for m in metrics:
        w.writerow([v if isinstance(v, str) else repr(float(v)) for v in astuple(m)])
    return buf.getvalue()


def to_json(metrics: list[Metrics]) -> str:
    """JSON: a list of objects with exactly the keys :data:`KEYS`, in that order."""
    return json.dumps([m.to_dict() for m in metrics], indent=2) + "\n"
