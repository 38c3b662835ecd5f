"""Foot trajectories of one leg over one gait cycle, in the leg frame (math.md §2).

Every trajectory kind implements one small interface, :class:`Trajectory`:
``sample(t)`` takes an array of times in seconds (any real value; the cycle
repeats with period ``T``) and returns a :class:`Samples` with position (mm),
velocity (mm/s), acceleration (mm/s²) and jerk (mm/s³) per axis, all from
analytic derivatives.  A new kind (an ellipse, a Bezier) is one new subclass
registered in :data:`KINDS`.

Time inside the cycle runs swing first: the swing lasts ``Tsw = (1 - duty)·T``,
the stance ``Tst = duty·T``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import ClassVar

import numpy as np

from codegen.errors import ParameterError

#: Hip height above the foot at rest for the paper's robot, mm (math.md §1).
H1_PAPER = 200.0 * math.sqrt(3.0)


@dataclass(frozen=True)
class TrajectoryParams:
    """Parameters of a foot trajectory.

    Lengths in mm, times in s, accelerations in mm/s².  ``h1`` is the hip height
    above the foot at rest (the ground is at ``y = -h1``).
    """

    step: float = 50.0  #: S, stride length of the foot relative to the hip
    lift: float = 20.0  #: H, foot lift at the top of the swing
    period: float = 1.0  #: T, gait cycle
    duty: float = 0.5  #: beta, stance fraction of the cycle
    backswing: float = 15.0  #: S_b, backward motion right after lift-off (quintic)
    retraction: float = 15.0  #: S_r, overshoot pulled back before touchdown (quintic)
    a1: float = 0.0  #: x acceleration at the end of the backswing (quintic)
    a2: float = 0.0  #: x acceleration at the end of the forward swing (quintic)
    b1: float = -20.0  #: y acceleration at the apex (quintic)
    h1: float = H1_PAPER

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ParameterError(f"{f.name} must be a finite number, got {value!r}")
        positive = {"step": "step", "period": "period", "h1": "h1"}
        for name in positive:
            if getattr(self, name) <= 0:
                raise ParameterError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if self.lift < 0:
            raise ParameterError(f"lift must be >= 0, got {self.lift!r}")
        if not 0.0 < self.duty < 1.0:
            raise ParameterError(f"duty must be inside (0, 1), got {self.duty!r}")
        for name in ("backswing", "retraction"):
            if getattr(self, name) < 0:
                raise ParameterError(f"{name} must be >= 0 mm, got {getattr(self, name)!r}")
        if self.lift >= self.h1:
            raise ParameterError(f"lift must be < hip height h1={self.h1!r}, got {self.lift!r}")

    @property
    def t_swing(self) -> float:
        """Swing duration Tsw = (1 - duty)·T, s."""
        return (1.0 - self.duty) * self.period

    @property
    def t_stance(self) -> float:
        """Stance duration Tst = duty·T, s."""
        return self.duty * self.period

    def with_(self, **changes: float) -> "TrajectoryParams":
        """A copy with some parameters changed (validated again)."""
        return replace(self, **changes)


@dataclass(frozen=True)
class Samples:
    """Foot samples: times (s), positions (mm) and their analytic derivatives."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    jx: np.ndarray
    jy: np.ndarray


@dataclass(frozen=True)
class Knot:
    """A boundary condition of a quintic segment: time (s), position, velocity, acceleration."""

    t: float
    p: float
    v: float = 0.0
    a: float = 0.0


def quintic_coefficients(ka: Knot, kb: Knot) -> np.ndarray:
    """Coefficients ``c0..c5`` (in powers of ``tau = t - ka.t``) of the quintic from ka to kb (math.md §2.1)."""
    d = kb.t - ka.t
    if not d > 0:
        raise ParameterError(f"knot times must increase, got {ka.t!r} then {kb.t!r}")
    s = kb.p - ka.p
    va, vb, aa, ab = ka.v, kb.v, ka.a, kb.a
    return np.array(
        [
            ka.p,
            va,
            aa / 2.0,
            (20 * s - (8 * vb + 12 * va) * d - (3 * aa - ab) * d**2) / (2 * d**3),
            (-30 * s + (14 * vb + 16 * va) * d + (3 * aa - 2 * ab) * d**2) / (2 * d**4),
            (12 * s - 6 * (vb + va) * d + (ab - aa) * d**2) / (2 * d**5),
        ]
    )


class PiecewiseQuintic:
    """One trajectory axis as a chain of quintic segments through knots (math.md §2.1)."""

    def __init__(self, knots: list[Knot]) -> None:
        if len(knots) < 2:
            raise ParameterError("a piecewise quintic needs at least two knots")
        self.knots = tuple(knots)
        self.starts = np.array([k.t for k in knots[:-1]])
        self.end = knots[-1].t
        self.coeffs = np.stack([quintic_coefficients(a, b) for a, b in zip(knots[:-1], knots[1:])])
        # derivative coefficient tables, one row per segment, lowest power first
        powers = np.arange(6)
        self._d1 = self.coeffs[:, 1:] * powers[1:]
        self._d2 = self._d1[:, 1:] * powers[1:5]
        self._d3 = self._d2[:, 1:] * powers[1:4]

    def _segments(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        seg = np.searchsorted(self.starts, t, side="right") - 1
        np.clip(seg, 0, len(self.starts) - 1, out=seg)
        return seg, t - self.starts[seg]

    def position(self, t: np.ndarray) -> np.ndarray:
        """Position only (the hot path of pulse generation)."""
        seg, tau = self._segments(np.asarray(t, dtype=float))
        return _horner(self.coeffs[seg], tau)

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity, acceleration, jerk at times ``t`` inside [first knot, last knot]."""
        seg, tau = self._segments(np.asarray(t, dtype=float))
        return (
            _horner(self.coeffs[seg], tau),
            _horner(self._d1[seg], tau),
            _horner(self._d2[seg], tau),
            _horner(self._d3[seg], tau),
        )


def _horner(c: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Evaluate per-sample polynomials ``c[i, :]`` (lowest power first) at ``tau[i]``."""
    out = c[:, -1].copy()
    for k in range(c.shape[1] - 2, -1, -1):
        out *= tau
        out += c[:, k]
    return out


class Trajectory:
    """Interface of a foot trajectory kind: one class per kind, registered in :data:`KINDS`."""

    name: ClassVar[str] = ""
    label: ClassVar[str] = ""

    def __init__(self, params: TrajectoryParams) -> None:
        self.params = params

    def phase_time(self, t: np.ndarray) -> np.ndarray:
        """Time inside the cycle, ``t mod T`` in [0, T), s."""
        return np.mod(np.asarray(t, dtype=float), self.params.period)

    def sample(self, t: np.ndarray) -> Samples:
        """Sample the foot at times ``t`` (s); the cycle repeats with period T."""
        raise NotImplementedError

    def position(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Foot position ``(x, y)`` only, mm; kinds may override this cheaper path."""
        s = self.sample(t)
        return s.x, s.y


class BionicQuintic(Trajectory):
    """The paper's piecewise quintic with backswing and retraction (math.md §2.2)."""

    name = "quintic"
    label = "bionic quintic"

    def __init__(self, params: TrajectoryParams) -> None:
        super().__init__(params)
        p = params
        tsw, T, h1 = p.t_swing, p.period, p.h1
        self.x_axis = PiecewiseQuintic(
            [
                Knot(0.0, 0.0),
                Knot(tsw / 4, -p.backswing, 0.0, p.a1),
                Knot(3 * tsw / 4, p.step + p.retraction, 0.0, p.a2),
                Knot(tsw, p.step),
                Knot(T, 0.0),
            ]
        )
        self.y_axis = PiecewiseQuintic(
            [
                Knot(0.0, -h1),
                Knot(tsw / 2, -(h1 - p.lift), 0.0, p.b1),
                Knot(tsw, -h1),
                Knot(T, -h1),
            ]
        )

    def sample(self, t: np.ndarray) -> Samples:
        t = np.asarray(t, dtype=float)
        tc = self.phase_time(t)
        x, vx, ax, jx = self.x_axis.evaluate(tc)
        y, vy, ay, jy = self.y_axis.evaluate(tc)
        return Samples(t, x, y, vx, vy, ax, ay, jx, jy)

    def position(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tc = self.phase_time(t)
        return self.x_axis.position(tc), self.y_axis.position(tc)


class _PhaseCurve(Trajectory):
    """A baseline written as a function of the duty-0.5 phase ``r = t/T`` (math.md §2.3, §2.4).

    For other duty factors the swing ``[0, Tsw]`` is mapped linearly onto
    ``r in [0, 1/2]`` and the stance onto ``[1/2, 1]``; derivatives follow by the
    chain rule (``dr/dt`` is constant on each phase).
    """

    def _x(self, r: np.ndarray, swing: np.ndarray) -> tuple[np.ndarray, ...]:
        raise NotImplementedError

    def _y(self, r: np.ndarray, swing: np.ndarray) -> tuple[np.ndarray, ...]:
        raise NotImplementedError

    def sample(self, t: np.ndarray) -> Samples:
        p = self.params
        t = np.asarray(t, dtype=float)
        tc = self.phase_time(t)
        swing = tc < p.t_swing
        rate = np.where(swing, 0.5 / p.t_swing, 0.5 / p.t_stance)  # dr/dt, 1/s
        r = np.where(swing, tc * (0.5 / p.t_swing), 0.5 + (tc - p.t_swing) * (0.5 / p.t_stance))
        x, dx, ddx, dddx = self._x(r, swing)
        y, dy, ddy, dddy = self._y(r, swing)
        return Samples(
            t, x, y,
            dx * rate, dy * rate,
            ddx * rate**2, ddy * rate**2,
            dddx * rate**3, dddy * rate**3,
        )


class CompositeCycloid(_PhaseCurve):
    """The composite cycloid baseline (math.md §2.3), derivatives with respect to r."""

    name = "cycloid"
    label = "composite cycloid"

    def _x(self, r, swing):
        S = self.params.step
        k = 4 * np.pi
        u = 2 * r - np.sin(k * r) / (2 * np.pi)
        du = 2 - 2 * np.cos(k * r)
        ddu = 2 * k * np.sin(k * r)
        dddu = 2 * k * k * np.cos(k * r)
        sign = np.where(swing, 1.0, -1.0)
        x = np.where(swing, S * u, 2 * S - S * u)
        return x, sign * S * du, sign * S * ddu, sign * S * dddu

    def _y(self, r, swing):
        H, h1 = self.params.lift, self.params.h1
        k = 8 * np.pi
        w = 2 * r - np.sin(k * r) / (4 * np.pi)
        dw = 2 - 2 * np.cos(k * r)
        ddw = 2 * k * np.sin(k * r)
        dddw = 2 * k * k * np.cos(k * r)
        rising = swing & (r <= 0.25)
        falling = swing & (r > 0.25)
        sign = np.where(rising, 1.0, np.where(falling, -1.0, 0.0))
        y = np.where(rising, -h1 + 2 * H * w, np.where(falling, -h1 + 2 * H - 2 * H * w, -h1))
        return y, sign * 2 * H * dw, sign * 2 * H * ddw, sign * 2 * H * dddw


def _poly(coeffs_high_first: list[float], r: np.ndarray) -> tuple[np.ndarray, ...]:
    """A polynomial in r and its first three derivatives."""
    p = np.poly1d(coeffs_high_first)
    return p(r), p.deriv(1)(r), p.deriv(2)(r), p.deriv(3)(r)


class CubicPolynomial(_PhaseCurve):
    """The cubic polynomial baseline (math.md §2.4)."""

    name = "cubic"
    label = "cubic polynomial"

    def _x(self, r, swing):
        S = self.params.step
        sw = _poly([-16 * S, 12 * S, 0.0, 0.0], r)
        st = _poly([16 * S, -36 * S, 24 * S, -4 * S], r)
        return tuple(np.where(swing, a, b) for a, b in zip(sw, st))

    def _y(self, r, swing):
        H, h1 = self.params.lift, self.params.h1
        up = _poly([-128 * H, 48 * H, 0.0, -h1], r)
        down = _poly([128 * H, -144 * H, 48 * H, 4 * (h1 - H) - 5 * h1], r)
        ground = (np.full_like(r, -h1), np.zeros_like(r), np.zeros_like(r), np.zeros_like(r))
        rising = swing & (r <= 0.25)
        return tuple(
            np.where(rising, a, np.where(swing, b, g)) for a, b, g in zip(up, down, ground)
        )


#: Registered trajectory kinds by CLI name.
KINDS: dict[str, type[Trajectory]] = {
    cls.name: cls for cls in (BionicQuintic, CompositeCycloid, CubicPolynomial)
}


def make(kind: str, params: TrajectoryParams) -> Trajectory:
    """Build a trajectory of the named kind (``quintic``, ``cycloid``, ``cubic``)."""
    try:
        cls = KINDS[kind]
    except KeyError:
        raise ParameterError(
            f"trajectory must be one of {', '.join(KINDS)}, got {kind!r}"
        ) from None
    return cls(params)


#: Most samples :func:`sample_times` hands out (a CSV of that many rows is ~100 MB).
MAX_SAMPLES = 1_000_000


def sample_times(period: float, dt: float, cycles: float = 1.0) -> np.ndarray:
    """Sample times ``k·dt`` for ``k = 0 .. round(cycles·T/dt) - 1``, s.

    Raises :class:`ParameterError` for a non-positive ``dt`` or ``cycles`` and
    for more than :data:`MAX_SAMPLES` samples (a tiny ``dt`` would otherwise
    exhaust memory).
    """
    if not (math.isfinite(dt) and dt > 0):
        raise ParameterError(f"dt must be > 0 s, got {dt!r}")
    if not (math.isfinite(cycles) and cycles > 0):
        raise ParameterError(f"cycles must be > 0, got {cycles!r}")
    count = cycles * period / dt
    if not count < MAX_SAMPLES + 0.5:
        raise ParameterError(
            f"dt={dt!r} s gives {count:.4g} samples over {cycles!r} cycle(s) of T={period!r} s; "
            f"at most {MAX_SAMPLES} are allowed (raise dt or lower cycles)"
        )
    n = int(round(count))
    if n < 1:
        raise ParameterError(f"dt={dt!r} s is longer than {cycles!r} cycle(s) of T={period!r} s")
    return np.arange(n) * dt
