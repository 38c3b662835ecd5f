"""Gaits: per-leg phase offsets plus a duty factor (math.md §5).

A leg with offset ``phi`` (fraction of T) is at local time ``(t - phi·T) mod T``,
swing first.  :func:`gait_track` samples the foot of all four legs and solves
the eight motor angles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ParameterError
from .kinematics import LegSolution, solve_leg
from .robot import LEG_NAMES, Robot
from .trajectory import Samples, Trajectory


@dataclass(frozen=True)
class Gait:
    """A gait: phase offset per leg (fractions of T, in LF RF LH RH order) and its usual duty factor."""

    name: str
    offsets: tuple[float, float, float, float]
    duty: float
    description: str = ""

    def offset(self, leg: str) -> float:
        return self.offsets[LEG_NAMES.index(leg)]


#: The table of common gaits.
GAITS: dict[str, Gait] = {
    g.name: g
    for g in (
        Gait("trot", (0.0, 0.5, 0.5, 0.0), 0.5, "diagonal pairs LF+RH and RF+LH half a cycle apart"),
        Gait("pace", (0.0, 0.5, 0.0, 0.5), 0.5, "lateral pairs LF+LH and RF+RH half a cycle apart"),
        Gait("bound", (0.0, 0.0, 0.5, 0.5), 0.5, "front pair and hind pair half a cycle apart"),
        Gait("walk", (0.25, 0.75, 0.0, 0.5), 0.75, "one leg at a time: LH, LF, RH, RF"),
    )
}


def get_gait(name: str) -> Gait:
    try:
        return GAITS[name]
    except KeyError:
        raise ParameterError(f"gait must be one of {', '.join(GAITS)}, got {name!r}") from None


@dataclass(frozen=True)
class GaitTrack:
    """Foot samples and motor solutions of all four legs at the times ``t`` (s)."""

    gait: Gait
    t: np.ndarray
    feet: dict[str, Samples]
    legs: dict[str, LegSolution]

    def motor_angles(self, robot: Robot) -> np.ndarray:
        """Crank angles (radians, each leg's own frame) as an array (n, 8) ordered by axis number."""
        out = np.empty((self.t.size, len(robot.motors)))
        for col, m in enumerate(robot.motors):
            sol = self.legs[m.leg]
            out[:, col] = sol.motor_hip if m.joint == "hip" else sol.motor_knee
        return out


def leg_times(t: np.ndarray, offset: float, period: float) -> np.ndarray:
    """Local time of a leg with phase ``offset``: ``(t - offset·T) mod T``, s."""
    return np.mod(np.asarray(t, dtype=float) - offset * period, period)


def gait_track(
    robot: Robot, trajectory: Trajectory, gait: Gait, t: np.ndarray, *, derivatives: bool = True
) -> GaitTrack:
    """Foot track and motor angles of all four legs at times ``t`` (s).

    With ``derivatives=False`` only positions are evaluated (the feet's velocity,
    acceleration and jerk arrays are then empty), the fast path for pulse tables.
    """
    t = np.asarray(t, dtype=float)
    period = trajectory.params.period
    feet: dict[str, Samples] = {}
    legs: dict[str, LegSolution] = {}
    empty = np.empty(0)
    for leg in robot.legs:
        local = leg_times(t, gait.offset(leg.name), period)
        if derivatives:
            s = trajectory.sample(local)
            s = Samples(t, s.x, s.y, s.vx, s.vy, s.ax, s.ay, s.jx, s.jy)
        else:
            x, y = trajectory.position(local)
            s = Samples(t, x, y, empty, empty, empty, empty, empty, empty)
        feet[leg.name] = s
        legs[leg.name] = solve_leg(robot, leg, s.x, s.y, t)
    return GaitTrack(gait, t, feet, legs)
