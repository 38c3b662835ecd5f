"""The paper's figure families (issue 2, item 6), rendered with matplotlib's Agg backend.

Figures (:data:`FIGURES`):

- ``paths``: foot paths of the three trajectories in one axes (paper Fig. 12);
- ``displacement``: x and foot height against time (Fig. 11);
- ``velocity``: vx and vy (Figs. 13-14);
- ``acceleration``: ax and ay (Fig. 15); the knots are sampled from both sides,
  so a jump (the cubic's "impact") shows as a vertical step;
- ``joints``: hip θ1 and knee θ2 of the left-hind leg, the paper's leg (Figs. 17, 19);
- ``joint-velocity``: their angular velocities ``J⁻¹·v`` (Figs. 18, 20);
- ``motors``: the eight crank angles over two cycles for one trajectory and gait.

Output is PNG or SVG by the file's suffix, byte-identical from run to run (no
dates, no software stamp, a fixed SVG hash salt).  Nothing is displayed and
pyplot is never used: figures are plain :class:`matplotlib.figure.Figure`
objects, so nothing global is left behind.
"""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # before anything could import pyplot; no display is ever needed

import matplotlib.style  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from codegen.errors import ParameterError  # noqa: E402
from codegen.fileio import atomic_write  # noqa: E402
from codegen.motion.gait import Gait, gait_track, get_gait  # noqa: E402
from codegen.motion.kinematics import solve_leg  # noqa: E402
from codegen.analysis.metrics import one_sided  # noqa: E402
from codegen.model.robot import Leg, Robot  # noqa: E402
from codegen.motion.trajectory import KINDS, Samples, Trajectory, TrajectoryParams, make  # noqa: E402

#: Figure names accepted by :func:`figure`, :func:`render_figure` and :func:`save_figure`.
FIGURES: tuple[str, ...] = (
    "paths", "displacement", "velocity", "acceleration", "joints", "joint-velocity", "motors",
)

#: Output formats by file suffix.
FORMATS: dict[str, str] = {".png": "png", ".svg": "svg"}

#: The leg the paper derives (math.md §4); the joint figures show it.
PAPER_LEG = "LH"

_SIZE_IN = (8.0, 5.0)
_DPI = 120
_COLORS = {"quintic": "#1f77b4", "cycloid": "#ff7f0e", "cubic": "#2ca02c"}
_LEG_COLORS = {"LF": "#1f77b4", "RF": "#d62728", "LH": "#2ca02c", "RH": "#9467bd"}
_RC = {
    "svg.hashsalt": "zmc-gait",
    "svg.fonttype": "path",
    "figure.dpi": _DPI,
    "savefig.dpi": _DPI,
    "axes.grid": True,
    "grid.alpha": 0.35,
    "legend.fontsize": 9,
    "legend.framealpha": 0.9,
    "axes.titlesize": 11,
    "figure.titlesize": 12,
}
_METADATA = {"png": {"Software": None}, "svg": {"Date": None, "Creator": None}}


# ----------------------------------------------------------------------------- sampling


def format_for(path: str | Path) -> str:
    """``png`` or ``svg`` from a file's suffix (case-insensitive); ParameterError otherwise."""
    suffix = Path(path).suffix.lower()
    try:
        return FORMATS[suffix]
    except KeyError:
        raise ParameterError(
            f"plot file {str(path)!r} must end in {' or '.join(FORMATS)}, got suffix {suffix or '(none)'!r}"
        ) from None


def cycle_samples(traj: Trajectory, n: int = 1201) -> Samples:
    """Samples over one cycle [0, T] for plotting, s and mm.

    The swing and the stance are sampled separately and each ends in the
    one-sided limits at its knots (0+, Tsw-, Tsw+, T-), so a discontinuity at
    a seam appears as a vertical step at that time.
    """
    p = traj.params
    pieces = []
    for t0, t1 in ((0.0, p.t_swing), (p.t_swing, p.period)):
        k = max(3, int(round(n * (t1 - t0) / p.period)))
        inner = traj.sample(np.linspace(t0, t1, k)[1:-1])
        pieces += [one_sided(traj, np.array([t0]), +1), inner, one_sided(traj, np.array([t1]), -1)]
    return Samples(*(np.concatenate([getattr(s, f) for s in pieces]) for f in Samples.__dataclass_fields__))


def joint_rates(robot: Robot, leg: Leg, samples: Samples) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Joint angles and their analytic rates of one leg: ``(theta1, theta2, dtheta1, dtheta2)``.

    Angles in radians (leg's own frame), rates in rad/s from ``dθ/dt = J⁻¹·v``
    with the two-link Jacobian of math.md §3; a mirrored leg sees ``vx`` negated.
    """
    sol = solve_leg(robot, leg, samples.x, samples.y, samples.t)
    l1, l2 = robot.leg.thigh_mm, robot.leg.shank_mm
    t1, t12 = sol.theta1, sol.theta1 + sol.theta2
    vx = -samples.vx if leg.mirror_x else samples.vx
    vy = samples.vy
    # J = [[-l1 s1 - l2 s12, -l2 s12], [l1 c1 + l2 c12, l2 c12]],  det = l1 l2 sin θ2
    j11 = -l1 * np.sin(t1) - l2 * np.sin(t12)
    j12 = -l2 * np.sin(t12)
    j21 = l1 * np.cos(t1) + l2 * np.cos(t12)
    j22 = l2 * np.cos(t12)
    det = j11 * j22 - j12 * j21
    return sol.theta1, sol.theta2, (j22 * vx - j12 * vy) / det, (-j21 * vx + j11 * vy) / det


# ----------------------------------------------------------------------------- figures


def _describe(p: TrajectoryParams) -> str:
    return f"S = {p.step:g} mm, H = {p.lift:g} mm, T = {p.period:g} s, duty {p.duty:g}"


def _kinds(params: TrajectoryParams) -> list[tuple[str, Trajectory]]:
    return [(kind, make(kind, params)) for kind in KINDS]


def _label(traj: Trajectory) -> str:
    return traj.label or traj.name


def _phases(ax: Axes, p: TrajectoryParams, first: bool) -> None:
    """Shade the swing and mark touchdown on a time axis."""
    ax.axvspan(0.0, p.t_swing, color="0.5", alpha=0.08, lw=0, label="swing" if first else None)
    ax.axvline(p.t_swing, color="0.3", lw=0.8, ls=":")
    ax.set_xlim(0.0, p.period)


def _two_rows(title: str) -> tuple[Figure, Axes, Axes]:
    fig = Figure(figsize=_SIZE_IN, dpi=_DPI, layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    fig.suptitle(title)
    return fig, top, bottom


def _fig_paths(params: TrajectoryParams) -> Figure:
    fig = Figure(figsize=_SIZE_IN, dpi=_DPI, layout="tight")
    ax = fig.subplots()
    for kind, tr in _kinds(params):
        s = tr.sample(np.linspace(0.0, params.period, 2001))
        ax.plot(s.x, s.y + params.h1, color=_COLORS.get(kind), lw=1.8, label=_label(tr))
    ax.axhline(0.0, color="0.25", lw=1.2, label="ground")
    ax.plot([0.0], [0.0], "o", color="black", ms=7, label="lift-off (x = 0)", zorder=5)
    ax.plot([params.step], [0.0], "v", color="black", ms=8, label=f"touchdown (x = S = {params.step:g})",
            zorder=5)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x, forward (mm)")
    ax.set_ylabel("foot height above ground (mm)")
    ax.set_title(f"Foot paths over one cycle ({_describe(params)})")
    ax.legend(loc="lower center", ncol=3)
    return fig


def _fig_time(params: TrajectoryParams, what: str) -> Figure:
    spec = {
        "displacement": ("Foot displacement", ("x", "x (mm)"), ("y", "height above ground (mm)")),
        "velocity": ("Foot velocity", ("vx", "vx (mm/s)"), ("vy", "vy (mm/s)")),
        "acceleration": ("Foot acceleration, knots from both sides",
                         ("ax", "ax (mm/s²)"), ("ay", "ay (mm/s²)")),
    }[what]
    title, (fx, lx), (fy, ly) = spec
    fig, top, bottom = _two_rows(f"{title} ({_describe(params)})")
    for kind, tr in _kinds(params):
        s = cycle_samples(tr)
        y = getattr(s, fy) + (params.h1 if fy == "y" else 0.0)
        top.plot(s.t, getattr(s, fx), color=_COLORS.get(kind), lw=1.6, label=_label(tr))
        bottom.plot(s.t, y, color=_COLORS.get(kind), lw=1.6, label=_label(tr))
        if what == "acceleration":  # the one-sided values at lift-off and touchdown: the "impact"
            knots = np.isin(s.t, (0.0, params.t_swing, params.period))
            top.plot(s.t[knots], getattr(s, fx)[knots], "o", color=_COLORS.get(kind), ms=4)
            bottom.plot(s.t[knots], y[knots], "o", color=_COLORS.get(kind), ms=4)
    for i, ax in enumerate((top, bottom)):
        _phases(ax, params, i == 0)
    top.set_ylabel(lx)
    bottom.set_ylabel(ly)
    bottom.set_xlabel("time in cycle t (s)")
    fig.legend(*top.get_legend_handles_labels(), loc="outside lower center", ncol=4)
    return fig


def _fig_joints(params: TrajectoryParams, robot: Robot, rates: bool) -> Figure:
    leg = robot.leg_by_name(PAPER_LEG)
    if rates:
        title, unit = f"{PAPER_LEG} joint angular velocity, J⁻¹·v", "deg/s"
        names = ("hip dθ1/dt", "knee dθ2/dt")
    else:
        title, unit = f"{PAPER_LEG} joint angles", "deg"
        names = ("hip θ1", "knee θ2")
    fig, top, bottom = _two_rows(f"{title} ({_describe(params)})")
    for kind, tr in _kinds(params):
        s = cycle_samples(tr)
        th1, th2, w1, w2 = joint_rates(robot, leg, s)
        a, b = (w1, w2) if rates else (th1, th2)
        top.plot(s.t, np.degrees(a), color=_COLORS.get(kind), lw=1.6, label=_label(tr))
        bottom.plot(s.t, np.degrees(b), color=_COLORS.get(kind), lw=1.6, label=_label(tr))
    for i, ax in enumerate((top, bottom)):
        _phases(ax, params, i == 0)
    top.set_ylabel(f"{names[0]} ({unit})")
    bottom.set_ylabel(f"{names[1]} ({unit})")
    bottom.set_xlabel("time in cycle t (s)")
    fig.legend(*top.get_legend_handles_labels(), loc="outside lower center", ncol=4)
    return fig


def _fig_motors(params: TrajectoryParams, robot: Robot, kind: str, gait: Gait) -> Figure:
    tr = make(kind, params)
    t = np.linspace(0.0, 2.0 * params.period, 1601)
    track = gait_track(robot, tr, gait, t)
    deg = np.degrees(track.motor_angles(robot))
    fig, top, bottom = _two_rows(
        f"Motor crank angles, {_label(tr)}, {gait.name} ({_describe(params)})")
    for col, m in enumerate(robot.motors):
        ax = top if m.joint == "hip" else bottom
        ax.plot(t, deg[:, col], color=_LEG_COLORS.get(m.leg), lw=1.5,
                ls="-" if m.leg in ("LF", "RH") else "--", label=f"{m.name} (axis {m.axis})")
    top.set_ylabel("thigh motor θh (deg)")
    bottom.set_ylabel("shank motor θk (deg)")
    bottom.set_xlabel("time t (s)")
    bottom.set_xlim(0.0, 2.0 * params.period)
    for ax in (top, bottom):
        ax.axvline(params.period, color="0.3", lw=0.8, ls=":")
    handles, labels = top.get_legend_handles_labels()
    more_h, more_l = bottom.get_legend_handles_labels()
    fig.legend(handles + more_h, labels + more_l, loc="outside right center", fontsize=8)
    return fig


def figure(
    name: str,
    params: TrajectoryParams,
    robot: Robot,
    kind: str = "quintic",
    gait: str | Gait = "trot",
) -> Figure:
    """Build one figure of :data:`FIGURES`.

    ``kind`` and ``gait`` choose the trajectory and gait of the ``motors``
    figure; the other figures always show the three trajectory kinds side by side.
    """
    if name not in FIGURES:
        raise ParameterError(f"figure must be one of {', '.join(FIGURES)}, got {name!r}")
    g = get_gait(gait) if isinstance(gait, str) else gait
    if kind not in KINDS:
        make(kind, params)  # raises the one-line error naming the kinds
    with matplotlib.style.context("default"), matplotlib.rc_context(_RC):
        if name == "paths":
            return _fig_paths(params)
        if name in ("displacement", "velocity", "acceleration"):
            return _fig_time(params, name)
        if name in ("joints", "joint-velocity"):
            return _fig_joints(params, robot, rates=name == "joint-velocity")
        return _fig_motors(params, robot, kind, g)


def figure_bytes(fig: Figure, fmt: str) -> bytes:
    """Render a figure to PNG or SVG bytes, deterministically."""
    if fmt not in _METADATA:
        raise ParameterError(f"format must be one of {', '.join(_METADATA)}, got {fmt!r}")
    buf = io.BytesIO()
    with matplotlib.style.context("default"), matplotlib.rc_context(_RC):
        fig.savefig(buf, format=fmt, dpi=_DPI, metadata=_METADATA[fmt])
    return buf.getvalue()


def render_figure(
    name: str,
    params: TrajectoryParams,
    robot: Robot,
    fmt: str,
    kind: str = "quintic",
    gait: str | Gait = "trot",
) -> bytes:
    """Build and render one figure to ``png`` or ``svg`` bytes."""
    return figure_bytes(figure(name, params, robot, kind, gait), fmt)


def save_figure(
    name: str,
    params: TrajectoryParams,
    robot: Robot,
    path: str | Path,
    kind: str = "quintic",
    gait: str | Gait = "trot",
) -> None:
    """Render one figure and write it atomically to ``path`` (``.png`` or ``.svg``)."""
    fmt = format_for(path)  # refuse a bad suffix before any work
    atomic_write(Path(path), render_figure(name, params, robot, fmt, kind, gait))
